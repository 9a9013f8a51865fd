"""What the method (``tacbpm``) may read of an environment: rsl_rl's ``VecEnv`` plus the members named here.

Every task of the registry satisfies :class:`TaskEnv` (``tests/tacbpm_tasks/test_env.py`` checks it), and
``tacbpm`` reads nothing else of an environment: ``tests/tacbpm/test_layers.py`` fails on any other attribute
it reads. Tasks with a command add :class:`CommandEnv`. A new task, or your own environment class, that
provides these members works with every runner and CLI of ``tacbpm``: training, distillation, evaluation, the
viewer and the export for the real hand.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol, runtime_checkable

if TYPE_CHECKING:
    import torch
    from tensordict import TensorDict

    from tacbpm_tasks.assets.hand import HandSpec
    from tacbpm_tasks.config import EnvCfg


@runtime_checkable
class TaskEnv(Protocol):
    """An environment as ``tacbpm`` uses it (rsl_rl's ``VecEnv`` contract, plus layout, state and hand)."""

    # rsl_rl's VecEnv
    num_envs: int
    """Parallel worlds."""
    num_actions: int
    """Action size: one normalized joint target per actuated joint (22 for the hand, 29 with the arm)."""
    max_episode_length: int
    """Control steps per episode."""
    episode_length_buf: torch.Tensor
    """Steps taken in each world's episode, shape (num_envs,)."""
    device: str
    """Torch device of every tensor the environment returns."""
    cfg: EnvCfg
    """The configuration it was built from."""

    def get_observations(self) -> TensorDict:
        """The current observation groups (``student``, ``goal``, ``object_cue``, ``privileged``, ``critic``)."""

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        """One control step of every world: observations, rewards (N,), dones (N,), extras."""

    # what the runners, the protocol and the CLIs read besides
    obs_layout: dict[str, dict[str, slice]]
    """Channel slices of each observation group, e.g. ``obs_layout['student']['tactile_force']``."""
    hand: HandSpec
    """The hand (joint and fingertip names)."""
    num_pads: int
    """Tactile pads (one per fingertip)."""
    lower: torch.Tensor
    """Lower joint limits [rad], shape (num_actions,)."""
    upper: torch.Tensor
    """Upper joint limits [rad], shape (num_actions,)."""
    effort_limit: torch.Tensor
    """Servo torque limits [N·m], shape (num_actions,)."""
    joint_armature: torch.Tensor
    """Joint armature [kg·m²], shape (num_actions,)."""
    hand_coords: torch.Tensor
    """Joint-coordinate indices of the hand's joints in the model, shape (num_actions,)."""
    joint_target: torch.Tensor
    """The servo targets being held [rad], shape (num_envs, num_actions)."""
    rot_err: torch.Tensor
    """Task progress the evaluation protocol reads [rad], shape (num_envs,): the rotation error to the goal
    (AxisRotation, which has none, reports zeros)."""
    rng: torch.Generator
    """The environment's own random stream (checkpointed with the run)."""
    tactile: tuple[torch.Tensor, torch.Tensor]
    """(pad forces [N] (num_envs, pads), contact positions [m] in each pad's frame (num_envs, pads, 3))."""
    tactile_taxels: torch.Tensor | None
    """Taxel grids [N], (num_envs, pads, rows, cols, 3); ``None`` without ``tactile.taxels``."""
    taxel_grid: tuple[int, int, int] | None
    """(pads, rows, cols) of :attr:`tactile_taxels`; ``None`` without grids."""

    def snapshot(self) -> dict[str, torch.Tensor]:
        """The current step as a recording keeps it (joints, targets, object pose, tactile, goal, grids)."""

    def show_snapshot(self, frame: dict) -> None:
        """Put a recorded step's goal orientation, pad forces and grids back, for drawing a replay."""

    def normalize_joint(self, q: torch.Tensor) -> torch.Tensor:
        """Joint positions [rad] -> normalized targets in [-1, 1]."""

    def reset_worlds(self, mask: torch.Tensor) -> TensorDict:
        """Reset the worlds of ``mask`` (N,) now, outside a step; returns the observations afterwards."""

    def state_dict(self) -> dict:
        """What a checkpoint keeps of the environment (curricula)."""

    def load_state_dict(self, state: dict) -> None:
        """Restore :meth:`state_dict`'s state."""

    def pop_episode_log(self, partitions: int = 1) -> tuple[dict[str, float], list[dict[str, float]]]:
        """Episode statistics since the last call (overall, and per strided partition)."""


@runtime_checkable
class CommandEnv(TaskEnv, Protocol):
    """A task that takes a command (AxisRotation's signed axis): the viewer's command buttons call it."""

    def set_command(self, mask: torch.Tensor, command: int) -> None:
        """Give the worlds of ``mask`` (num_envs,) command ``command`` (an index into the task's commands)."""
