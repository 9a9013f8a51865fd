"""A PPO actor whose mean is the servo target of the last step plus a learned correction.

With absolute joint-target actions, an MLP whose output starts near zero commands the middle of every
joint range, which opens the grasp and drops the object within a second; exploration then rarely sees
a held object. This actor reads the newest previous target u_{t-1} (normalized, from the ``student``
group) and outputs ``u_{t-1} + mlp(obs)``, with the last layer initialized near zero, so the initial
policy holds the grasp and PPO explores around it. The environment interface is unchanged (absolute
targets in [-1, 1]); the teachers use it, the raw-action baseline does not.
"""

from __future__ import annotations

import torch
from rsl_rl.models import MLPModel
from rsl_rl.modules import HiddenState
from tensordict import TensorDict

from tacbpm.models._common import scale_last_layer


class TargetResidualMLPModel(MLPModel):
    """``MLPModel`` with the previous servo target added to its output."""

    def __init__(
        self,
        obs: TensorDict,
        obs_groups: dict[str, list[str]],
        obs_set: str,
        output_dim: int,
        *,
        offset_group: str = "student",
        offset_slice: tuple[int, int],
        offset_mask: list[bool] | None = None,
        last_layer_scale: float = 0.01,
        **kwargs: object,
    ) -> None:
        """Build the MLP.

        Args:
            obs: Example observations.
            obs_groups: Observation sets (rsl_rl).
            obs_set: This model's set (``actor``).
            output_dim: Number of actions.
            offset_group: Observation group holding the previous target.
            offset_slice: (start, stop) of the newest normalized previous target inside that group.
            offset_mask: Per action, whether the previous target is added (``False`` for joints driven by
                target increments, such as an arm's); ``None``: every action.
            last_layer_scale: Factor on the initial weights of the output layer (small: start by holding).
            **kwargs: ``MLPModel`` arguments (hidden_dims, activation, obs_normalization, distribution_cfg).
        """
        super().__init__(obs, obs_groups, obs_set, output_dim, **kwargs)
        start, stop = offset_slice
        if stop - start != output_dim:
            raise ValueError(f"offset slice {offset_slice} has {stop - start} values for {output_dim} actions")
        self.offset_group = offset_group
        self.offset_slice = (int(start), int(stop))
        mask = (
            torch.ones(output_dim, device="cpu")
            if offset_mask is None
            else torch.tensor(offset_mask, dtype=torch.float, device="cpu")
        )
        if mask.shape != (output_dim,):
            raise ValueError(f"offset mask has {mask.numel()} entries for {output_dim} actions")
        self.register_buffer("offset_mask", mask, persistent=False)
        scale_last_layer(self.mlp, last_layer_scale)

    def forward(
        self,
        obs: TensorDict,
        masks: torch.Tensor | None = None,
        hidden_state: HiddenState = None,
        stochastic_output: bool = False,
    ) -> torch.Tensor:
        """Mean = previous target + MLP output; sampled when ``stochastic_output``."""
        start, stop = self.offset_slice
        offset = obs[self.offset_group][..., start:stop] * self.offset_mask
        out = self.mlp(self.get_latent(obs, masks, hidden_state)) + offset
        if self.distribution is not None:
            if stochastic_output:
                self.distribution.update(out)
                return self.distribution.sample()
            return self.distribution.deterministic_output(out)
        return out


def newest_target_slice(student_layout: dict, num_actions: int) -> tuple[int, int]:
    """Slice of the newest previous-target frame in the student state (the last frame of ``u``)."""
    u = student_layout["u"]
    stop = u.stop if isinstance(u, slice) else u[1]
    return (stop - num_actions, stop)
