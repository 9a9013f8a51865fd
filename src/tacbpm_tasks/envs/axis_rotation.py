"""Axis-Conditioned Rotation: rotate the held object about one of six signed palm-frame axes.

The command (+x, −x, +y, −y, +z, −z of the palm frame; there is no object pose on the real hand) is
a signed unit vector in the ``goal`` group, drawn per episode and optionally switched every
``switch_every`` seconds. Per world the environment integrates, from orientation differences between
control steps (robust to wrap-around), the signed rotation about the commanded axis, the total rotation
and the rotation perpendicular to the axis; a switch resets these accumulators. The real-robot success
rule — more than 180° about the commanded axis within 20 s and no drop — is reported as ``extras['axis_success']``.
"""

from __future__ import annotations

import math

import torch

from tacbpm_tasks.config import EnvCfg, RandomizationCfg, SceneCfg, TerminationCfg
from tacbpm_tasks.envs.base import IN_HAND_PENALTY_WEIGHTS, TactileHandEnv
from tacbpm_tasks.mdp.quat import quat_conj, quat_mul
from tacbpm_tasks.names import AXIS_COMMANDS

AXIS_VECTORS = torch.tensor(
    [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=torch.float, device="cpu"
)
SUCCESS_ANGLE = math.pi
"""Signed rotation [rad] about the commanded axis that counts as a real-robot success (180°)."""

AXIS_REWARD_WEIGHTS = {
    "axis_rot_vel": 1.0,
    "axis_perp_rot_vel": -0.3,
    "object_lin_vel_l2": -0.5,
    **IN_HAND_PENALTY_WEIGHTS,
}
"""Default reward weights (terms in ``tacbpm_tasks.mdp.rewards``)."""


def rotation_vector(q: torch.Tensor) -> torch.Tensor:
    """Axis × angle (log map) of unit quaternions (x, y, z, w), the angle in [0, pi], shape (..., 3)."""
    q = torch.where(q[..., 3:] < 0.0, -q, q)
    v = q[..., :3]
    s = v.norm(dim=-1, keepdim=True)
    angle = 2.0 * torch.atan2(s, q[..., 3:])
    return torch.where(s > 1e-9, v / s.clamp_min(1e-12) * angle, 2.0 * v)


def make_axis_env_cfg(
    *,
    objects: tuple[str, ...] = ("block_03",),
    num_envs: int = 8,
    device: str = "cpu",
    seed: int = 0,
    play: bool = False,
) -> EnvCfg:
    """Axis-rotation config (episodes of 20 s = 400 control steps, the evaluation horizon).

    Randomization of object, contact, mass, actuation, observation noise, pushes and gravity is off by
    default (CPU tests) and switched on by the presets (``axis_rotation``); ``play`` has no effect on goals here.
    """
    del play
    return EnvCfg(
        task="AxisRotation",
        scene=SceneCfg(num_envs=num_envs, objects=tuple(objects), device=device, seed=seed),
        termination=TerminationCfg(episode_length=400, goal_timeout=0, continue_after_success=False),
        randomization=RandomizationCfg(),
        reward=dict(AXIS_REWARD_WEIGHTS),
    )


class AxisRotationEnv(TactileHandEnv):
    """Six signed axis commands with one policy; rewards commanded-axis angular velocity."""

    # ------------------------------------------------------------------ task hooks
    def _setup_task(self) -> None:
        """Command and accumulator buffers (from the base constructor, before the first reset)."""
        n, dev = self.num_envs, self.device
        self.command = torch.zeros(n, dtype=torch.long, device=dev)
        """Command index per world, (N,)."""
        self.command_axis = torch.zeros(n, 3, device=dev)
        """Commanded rotation axis, palm frame, (N, 3)."""
        self.signed_angle = torch.zeros(n, device=dev)
        """Rotation [rad] about the commanded axis since the command started, (N,)."""
        self.total_angle = torch.zeros(n, device=dev)
        """Total rotation [rad] since the command started, (N,)."""
        self.perp_angle = torch.zeros(n, device=dev)
        """Rotation [rad] perpendicular to the commanded axis since the command started, (N,)."""
        self.command_steps = torch.zeros(n, dtype=torch.long, device=dev)
        self._prev_quat = self.object_quat.clone()
        self._vectors = AXIS_VECTORS.to(dev)
        self.rot_err = torch.zeros(n, device=dev)  # no orientation goal in this task

    def _task_observation(self) -> torch.Tensor:
        return self.command_axis

    def _draw_commands(self, n: int) -> torch.Tensor:
        fixed = self.cfg.command.fixed_command
        if fixed >= 0:
            return torch.full((n,), fixed, dtype=torch.long, device=self.device)
        return torch.randint(len(AXIS_COMMANDS), (n,), generator=self.rng, device=self.device)

    def _reset_task(self, mask: torch.Tensor) -> None:
        self._start_command(mask)
        self.success = self.success & ~mask

    def set_command(self, mask: torch.Tensor, command: int) -> None:
        """Command ``command`` (an index of ``AXIS_COMMANDS``) in the worlds of ``mask`` (N,) from now on."""
        self._start_command(mask, torch.full((self.num_envs,), command, dtype=torch.long, device=self.device))

    def _start_command(self, mask: torch.Tensor, command: torch.Tensor | None = None) -> None:
        """A new command for the masked worlds (``command`` per world, else drawn) and cleared accumulators there."""
        new = self._draw_commands(self.num_envs) if command is None else command.to(self.device)
        self.command = torch.where(mask, new, self.command)
        self.command_axis = torch.where(mask[:, None], self._vectors[self.command], self.command_axis)
        for name in ("signed_angle", "total_angle", "perp_angle"):
            setattr(self, name, getattr(self, name).masked_fill(mask, 0.0))
        self.command_steps = self.command_steps.masked_fill(mask, 0)
        self._prev_quat = torch.where(mask[:, None], self.object_quat, self._prev_quat)

    def _update_task(self) -> None:
        delta = rotation_vector(quat_mul(self.object_quat, quat_conj(self._prev_quat)))
        self._prev_quat = self.object_quat.clone()
        along = (delta * self.command_axis).sum(-1)
        self.signed_angle = self.signed_angle + along
        self.total_angle = self.total_angle + delta.norm(dim=-1)
        self.perp_angle = self.perp_angle + (delta - along.unsqueeze(-1) * self.command_axis).norm(dim=-1)
        self.command_steps = self.command_steps + 1
        self.success = torch.zeros_like(self.success)  # commanded rotation never ends an episode
        every = self.cfg.command.switch_every
        if every > 0:
            self._start_command(self.command_steps >= round(every / self.cfg.sim.control_dt))

    def _task_extras(self) -> dict[str, torch.Tensor]:
        """Accumulators of the current command (before the done worlds reset) and the real-robot success rule."""
        within = self.command_steps.float() * self.cfg.sim.control_dt <= 20.0 + 1e-6
        return {
            "command": self.command.clone(),
            "signed_angle": self.signed_angle.clone(),
            "total_angle": self.total_angle.clone(),
            "perp_angle": self.perp_angle.clone(),
            "axis_success": (self.signed_angle > SUCCESS_ANGLE) & within,
            "rot_err": torch.zeros_like(self.signed_angle),
        }

    def _episode_metrics(self) -> dict[str, torch.Tensor]:
        return {"signed_angle": self.signed_angle, "total_angle": self.total_angle, "perp_angle": self.perp_angle}
