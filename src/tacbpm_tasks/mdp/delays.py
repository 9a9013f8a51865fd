"""Latency: what the policy reads and what its actions set, late by whole control steps, per world.

A real hand's encoders, tactile arrays and servo bus each deliver late. :class:`DelayLine` keeps the last
``max_delay + 1`` values of one signal per world in a ring buffer on the device and returns each world's value
from ``delay`` steps ago: a write and a gather per step, fixed shapes, no host read. :class:`Latency` holds the
env's lines (``randomization.obs_delay``, ``tactile_delay``, ``taxel_delay``, ``action_delay``), draws each
world's delays at its reset and fills that world's buffers with its first value, so an episode never reads the
one before it. With every range ``(0, 0)`` (the default) no line exists and the step is unchanged.
"""

from __future__ import annotations

import torch

from tacbpm_tasks.config import RandomizationCfg

TACTILE_TERMS = ("tactile_force", "tactile_position")
"""Frame terms delayed by ``tactile_delay``; every other frame term of the student state by ``obs_delay``, except
:data:`OWN_TERMS`."""
OWN_TERMS = ("u",)
"""Frame terms never delayed: the previous servo targets are the controller's own commands, which it knows at once
on the hardware (``DeployRuntime`` keeps them itself), and the exported graph smooths its next target from the
newest of them, as the simulation does from the target it sent."""


class DelayLine:
    """One signal, (N, dim), delayed per world by ``delay`` (N,) control steps (0 .. ``max_delay``)."""

    def __init__(self, num_envs: int, dim: int, max_delay: int, device: str | torch.device) -> None:
        self.size = max_delay + 1
        self.buf = torch.zeros(num_envs, self.size, dim, device=device)
        """The last ``size`` values per world; slot :attr:`head` holds the newest."""
        self.head = 0
        """Slot of the newest value (a host counter: the same in every world)."""
        self.delay = torch.zeros(num_envs, dtype=torch.long, device=device)
        """Each world's delay [control steps]."""
        self._rows = torch.arange(num_envs, device=device)

    def __call__(self, value: torch.Tensor) -> torch.Tensor:
        """Push this step's ``value`` (N, dim); returns each world's value from ``delay`` steps ago."""
        self.head = (self.head + 1) % self.size
        self.buf[:, self.head] = value
        return self.read()

    def read(self) -> torch.Tensor:
        """Each world's value from ``delay`` steps before the newest, (N, dim)."""
        return self.buf[self._rows, (self.head - self.delay) % self.size]

    def fill(self, mask: torch.Tensor, value: torch.Tensor) -> None:
        """Every slot of the masked worlds becomes ``value`` (episode start): their next reads are of this episode."""
        self.buf.copy_(torch.where(mask[:, None, None], value[:, None].expand_as(self.buf), self.buf))


class Latency:
    """The env's delay lines, made on first use with each signal's width; nothing at all when no delay is on."""

    def __init__(self, cfg: RandomizationCfg, num_envs: int, device: str | torch.device) -> None:
        self.ranges = {
            "obs": cfg.obs_delay,
            "tactile": cfg.tactile_delay,
            "taxel": cfg.taxel_delay,
            "action": cfg.action_delay,
        }
        self.num_envs, self.device = num_envs, device
        self.lines: dict[str, DelayLine] = {}
        self.delay = {kind: torch.zeros(num_envs, dtype=torch.long, device=device) for kind in self.ranges}
        """Each world's current delay per kind [control steps], (N,) each."""

    @property
    def active(self) -> bool:
        """Whether any delay range is above zero."""
        return any(hi > 0 for _, hi in self.ranges.values())

    def kind_of(self, term: str) -> str | None:
        """The delay a student frame term takes: ``tactile``, ``obs``, or none (:data:`OWN_TERMS`)."""
        return None if term in OWN_TERMS else "tactile" if term in TACTILE_TERMS else "obs"

    def _line(self, name: str, kind: str | None, dim: int) -> DelayLine | None:
        if kind is None or self.ranges[kind][1] == 0:
            return None
        if name not in self.lines:
            self.lines[name] = DelayLine(self.num_envs, dim, self.ranges[kind][1], self.device)
            self.lines[name].delay = self.delay[kind]
        return self.lines[name]

    def draw(self, mask: torch.Tensor, rng: torch.Generator) -> None:
        """New delays for the masked worlds, uniform over each range (a range of zeros draws nothing)."""
        for kind, (lo, hi) in self.ranges.items():
            if hi > 0:
                new = torch.randint(lo, hi + 1, (self.num_envs,), generator=rng, device=self.device)
                self.delay[kind].copy_(torch.where(mask, new, self.delay[kind]))

    def delayed(
        self, name: str, kind: str | None, value: torch.Tensor, fill: torch.Tensor | None = None
    ) -> torch.Tensor:
        """``value`` (N, dim) as the policy gets it (the line named ``name``, delayed as ``kind``).

        With ``fill`` (episode start) the masked worlds' buffers are set to ``value`` and nothing is pushed: the
        masked worlds get ``value``, the others what they read at the last step.
        """
        line = self._line(name, kind, value.shape[-1])
        if line is None:
            return value
        if fill is not None:
            line.fill(fill, value)
            return line.read()
        return line(value)

    def as_tensor(self) -> torch.Tensor:
        """Each world's (obs, tactile, taxel, action) delay, (N, 4) [control steps] (what a recording keeps)."""
        return torch.stack([self.delay[k] for k in ("obs", "tactile", "taxel", "action")], -1)
