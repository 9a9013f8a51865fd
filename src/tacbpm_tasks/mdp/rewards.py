"""Reward terms: pure functions ``f(env, **params) -> Tensor (num_envs,)``, named after what they measure.

Weights and parameters live in the environment config (``cfg.reward``: name -> weight, or name ->
``RewardTermCfg(weight, params)`` whose ``params`` are keyword arguments of the function here, e.g.
``object_rot_dist_inv: {weight: 0.5, params: {eps: 0.2}}``); each weighted term is summed into the
reward and logged per episode as ``Episode_Reward/<name>``. The environment builds its terms with
:func:`make_reward_terms`, which checks every configured name and parameter against :data:`REWARD_TERMS`
(the config itself is schema only). This module imports nothing of the package at run time.
"""

from __future__ import annotations

import functools
import inspect
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING

import torch

if TYPE_CHECKING:
    from tacbpm_tasks.config import RewardTermCfg
    from tacbpm_tasks.envs.base import TactileHandEnv


def object_rot_dist_inv(env: TactileHandEnv, eps: float = 0.1) -> torch.Tensor:
    """1 / (orientation error to the goal [rad] + eps)."""
    return 1.0 / (env.rot_err + eps)


def object_rot_progress(env: TactileHandEnv) -> torch.Tensor:
    """Decrease of the orientation error [rad] during the last control step."""
    return env.prev_rot_err - env.rot_err


def goal_reached(env: TactileHandEnv) -> torch.Tensor:
    """1 on the step the orientation error falls below the success tolerance."""
    return env.success.float()


def object_pos_drift(env: TactileHandEnv) -> torch.Tensor:
    """Distance [m] of the object from its position at the start of the episode."""
    return (env.object_pos - env.object_start_pos).norm(dim=-1)


def action_l2(env: TactileHandEnv) -> torch.Tensor:
    """Squared norm of the normalized action."""
    return env.actions.square().sum(-1)


def action_rate_l2(env: TactileHandEnv) -> torch.Tensor:
    """Squared norm of the change of the normalized action since the last step."""
    return (env.actions - env.prev_actions).square().sum(-1)


def posture_l2(env: TactileHandEnv) -> torch.Tensor:
    """Squared distance of the normalized joint positions from the nominal posture."""
    return (env.joint_pos_norm - env.nominal_norm).square().sum(-1)


def torque_l2(env: TactileHandEnv) -> torch.Tensor:
    """Squared servo torques [N²·m²]."""
    return env.joint_torque.square().sum(-1)


def work(env: TactileHandEnv) -> torch.Tensor:
    """Mechanical power of the servos |τ·q̇| [W]."""
    return (env.joint_torque * env.joint_vel).abs().sum(-1)


def object_drop(env: TactileHandEnv) -> torch.Tensor:
    """1 on the step the object falls (height or distance termination)."""
    return env.dropped.float()


def axis_rot_vel(env: TactileHandEnv, clip: float = 3.0) -> torch.Tensor:
    """Object angular velocity about the commanded axis [rad/s], clipped to ±clip."""
    return (env.object_angvel * env.command_axis).sum(-1).clamp(-clip, clip)


def axis_perp_rot_vel(env: TactileHandEnv) -> torch.Tensor:
    """Norm of the object angular velocity orthogonal to the commanded axis [rad/s]."""
    w = env.object_angvel
    along = (w * env.command_axis).sum(-1, keepdim=True) * env.command_axis
    return (w - along).norm(dim=-1)


def object_lin_vel_l2(env: TactileHandEnv) -> torch.Tensor:
    """Squared linear velocity of the object [m²/s²]."""
    return env.object_linvel.square().sum(-1)


def object_ang_vel_l2(env: TactileHandEnv) -> torch.Tensor:
    """Squared angular velocity of the object [rad²/s²]."""
    return env.object_angvel.square().sum(-1)


def fingertip_approach(env: TactileHandEnv) -> torch.Tensor:
    """Decrease [m] of the closest-so-far mean fingertip-to-object distance in the last step (grasp task)."""
    return env.approach_progress


def object_lift(env: TactileHandEnv) -> torch.Tensor:
    """Increase [m] of the highest-so-far object height above its start, up to ``grasp.lift_height`` (grasp task)."""
    return env.lift_progress


def keypoint_progress(env: TactileHandEnv) -> torch.Tensor:
    """Decrease [m] of the smallest-so-far max object-to-goal keypoint distance in the last step (grasp task)."""
    return env.keypoint_progress


def table_contact(env: TactileHandEnv, threshold: float = 0.5) -> torch.Tensor:
    """1 while an ``avoid_contact_bodies`` body (arm link, palm) presses on the table with > ``threshold`` [N]."""
    force = env.scene.table_contact_force
    if force is None:
        return torch.zeros(env.num_envs, device=env.device)
    return (force.norm(dim=-1) > threshold).any(-1).float()


REWARD_TERMS = {
    f.__name__: f
    for f in (
        object_rot_dist_inv,
        object_rot_progress,
        goal_reached,
        object_pos_drift,
        action_l2,
        action_rate_l2,
        posture_l2,
        torque_l2,
        work,
        object_drop,
        axis_rot_vel,
        axis_perp_rot_vel,
        object_lin_vel_l2,
        object_ang_vel_l2,
        fingertip_approach,
        object_lift,
        keypoint_progress,
        table_contact,
    )
}
"""Every reward term by name; a task's config picks terms and weights from these."""


def reward_term_params(name: str) -> dict[str, float]:
    """The parameters of term ``name`` with their defaults (its keyword arguments after ``env``)."""
    params = list(inspect.signature(REWARD_TERMS[name]).parameters.values())[1:]
    return {p.name: p.default for p in params}


def check_reward_terms(terms: Mapping[str, Mapping[str, float]]) -> None:
    """Check term names and parameter names against :data:`REWARD_TERMS`.

    That the values are numbers is the config's schema (``EnvCfg.validate``).

    Args:
        terms: Term name -> its configured parameters.

    Raises:
        ValueError: Naming the first unknown term (``reward.<term>``) or parameter (``reward.<term>.params.<p>``).
    """
    for name, params in terms.items():
        if name not in REWARD_TERMS:
            raise ValueError(f"reward.{name} is not a reward term ({', '.join(REWARD_TERMS)})")
        known = reward_term_params(name)
        for key in params:
            if key not in known:
                takes = ", ".join(known) or "none"
                raise ValueError(f"reward.{name}.params.{key} is not a parameter of {name} (parameters: {takes})")


def make_reward_terms(terms: Mapping[str, RewardTermCfg]) -> dict[str, Callable[[TactileHandEnv], torch.Tensor]]:
    """The weighted terms of a config as functions of the env, their parameters bound; weight 0 leaves a term out.

    Every entry is checked first (:func:`check_reward_terms`), a disabled one too: a misspelt term is an error
    whatever its weight.

    Args:
        terms: Term name -> weight and parameters (``EnvCfg.reward_terms()``), in the order the terms are summed.

    Returns:
        Term name -> ``f(env) -> Tensor (num_envs,)``, in the order of ``terms``.

    Raises:
        ValueError: ``invalid env config: reward.<term> is not a reward term (<the known terms>)``, or naming the
            parameter (``reward.<term>.params.<p>``).
    """
    try:
        check_reward_terms({name: term.params for name, term in terms.items()})
    except ValueError as err:
        raise ValueError(f"invalid env config: {err}") from None
    return {
        name: functools.partial(REWARD_TERMS[name], **term.params) for name, term in terms.items() if term.weight != 0.0
    }
