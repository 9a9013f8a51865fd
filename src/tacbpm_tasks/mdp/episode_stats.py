"""What finished episodes and attempts measured, summed per world on the device and read once per iteration.

The environment adds one row of channels per world every step (zeros where nothing ended) with a single
stacked add, so the step never reads anything back to the host; a runner calls :meth:`EpisodeStats.pop`
once per iteration, which reduces the sums per strided partition with one device-to-host copy.
"""

from __future__ import annotations

import torch


class EpisodeStats:
    """Per-world sums of named channels, shape (num_envs, channels), on the environment's device."""

    def __init__(self, num_envs: int, device: str) -> None:
        self.num_envs, self.device = num_envs, device
        self.names: list[str] = []
        """Channel names, in the order of the first :meth:`add`."""
        self._sums: torch.Tensor | None = None

    def add(self, values: dict[str, torch.Tensor]) -> None:
        """Add one step's values, each (num_envs,), already zero where nothing ended.

        Raises:
            ValueError: If the channels differ from the first call's.
        """
        if self._sums is None:
            self.names = list(values)
            self._sums = torch.zeros(self.num_envs, len(self.names), device=self.device)
        elif len(values) != len(self.names) or any(a != b for a, b in zip(values, self.names, strict=True)):
            raise ValueError(f"episode statistics channels changed: {list(values)} vs {self.names}")
        self._sums += torch.stack([values[n].to(torch.float32) for n in self.names], dim=-1)

    def pop(self, partitions: int = 1) -> dict[str, torch.Tensor]:
        """Sums since the last call per partition (world ``i`` in partition ``i % partitions``), then reset.

        Returns:
            Channel name -> CPU tensor of shape (partitions,).

        Raises:
            ValueError: If the worlds do not split evenly into ``partitions``.
        """
        if self._sums is None:
            return {}
        if partitions < 1 or self.num_envs % partitions:
            raise ValueError(f"{self.num_envs} worlds do not split into {partitions} strided partitions")
        reduced = self._sums.view(self.num_envs // partitions, partitions, -1).sum(0).cpu()
        with torch.inference_mode(self._sums.is_inference()):  # made inside a rollout's inference mode
            self._sums.zero_()
        return {name: reduced[:, j] for j, name in enumerate(self.names)}
