"""tacbpm_tasks: Newton environments for tactile in-hand manipulation.

    import tacbpm_tasks
    env = tacbpm_tasks.make("InHandAnyPose", object="sphere_0.5", num_envs=8, device="cpu")
    obs = env.get_observations()                      # TensorDict
    obs, rew, done, extras = env.step(actions)        # rsl_rl VecEnv contract

Importing this package does no simulation work; Newton and Warp load when an environment is made.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from tacbpm_tasks.assets.hand import HandSpec, default_hand, load_hand_spec, propose_palm_frame
from tacbpm_tasks.assets.mesh_objects import mesh_object
from tacbpm_tasks.assets.objects import ObjectSpec, get_object, list_objects
from tacbpm_tasks.config import (
    CONSECUTIVE_CAP,
    EnvCfg,
    RewardTermCfg,
    TaxelCfg,
    check_finite,
    consecutive_goals_setting,
    evaluation_setting,
    resolve_device,
    upgrade_env_dict,
)
from tacbpm_tasks.contract import CommandEnv, TaskEnv
from tacbpm_tasks.names import AXIS_COMMANDS, MULTI_OBJECTS, SPHERE_TEACHER_OBJECTS, resolve_objects
from tacbpm_tasks.registry import get_task, list_tasks, load_env_cfg
from tacbpm_tasks.taxel_image import taxel_panel

if TYPE_CHECKING:
    from tacbpm_tasks.envs.base import TactileHandEnv

__version__ = "0.1.0"
__all__ = [
    "AXIS_COMMANDS",
    "CONSECUTIVE_CAP",
    "MULTI_OBJECTS",
    "SPHERE_TEACHER_OBJECTS",
    "CommandEnv",
    "EnvCfg",
    "HandSpec",
    "ObjectSpec",
    "PlayViewer",
    "RewardTermCfg",
    "TaskEnv",
    "TaxelCfg",
    "VideoRenderer",
    "__version__",
    "check_finite",
    "consecutive_goals_setting",
    "default_hand",
    "evaluation_setting",
    "get_object",
    "get_task",
    "list_objects",
    "list_tasks",
    "load_env_cfg",
    "load_hand_spec",
    "make",
    "make_from_cfg",
    "mesh_object",
    "propose_palm_frame",
    "resolve_device",
    "resolve_objects",
    "status_lines",
    "taxel_panel",
    "upgrade_env_dict",
    "write_video",
]


def make(
    task: str,
    *,
    object: str | ObjectSpec | None = None,
    num_envs: int = 8,
    device: str = "cpu",
    seed: int = 0,
    robot: HandSpec | None = None,
    play: bool = False,
) -> TactileHandEnv:
    """Build a registered environment.

    Args:
        task: Task id (see :func:`list_tasks`).
        object: A catalog object, a mesh file (``my_mug.obj``, or :func:`mesh_object` for its scale, mass and
            friction; or ``ObjectSpec.from_mesh(...)``), a comma-separated list (strided over worlds), ``multi``
            (the paper's five-object set)
            or ``spheres`` (the eight teacher scales). ``None``: the task's default.
        num_envs: Number of parallel worlds.
        device: ``cpu`` or ``cuda:N``.
        seed: Seed of every random draw of the environment.
        robot: A user robot (``HandSpec``); ``None`` is the task's default (the 22-DoF tactile hand, or
            the arm-hand for GraspAnyPose).
        play: Evaluation setting (:func:`evaluation_setting`: no curriculum, goals on all of SO(3) at the
            final tolerance, one goal per episode).

    Raises:
        KeyError: Unknown task or object.
        ValueError: Invalid option values (e.g. ``num_envs < 1``, a bad device).
    """
    entry = get_task(task)
    if isinstance(object, ObjectSpec):
        object = object.name
    objects = entry.default_objects if object is None else resolve_objects(object)
    for name in objects:
        get_object(name)  # clear error for unknown names before any simulation work
    cfg = load_env_cfg(task, objects=objects, num_envs=num_envs, device=device, seed=seed, play=play)
    if robot is not None:
        cfg.scene.robot = robot
    return make_from_cfg(cfg)


def make_from_cfg(cfg: EnvCfg) -> TactileHandEnv:
    """Build the environment described by a full config (``cfg.task`` picks the class).

    Raises:
        KeyError: Unknown task or object.
        ValueError: Invalid config values, or an object of a family the task does not take.
    """
    entry = get_task(cfg.task)
    for name in cfg.scene.objects:
        family = get_object(name).family
        if entry.object_families is not None and family not in entry.object_families:
            raise ValueError(
                f"{cfg.task} takes objects of the families {list(entry.object_families)}; "
                f"'{name}' is a {family} (tacbpm_tasks.list_objects() lists the catalog)"
            )
    cfg.validate()
    _check_kernel_cache()
    return entry.env_class(cfg)


def _check_kernel_cache() -> None:
    """A ``WARP_CACHE_PATH`` that cannot be written is named before Warp fails to compile into it.

    Raises:
        PermissionError: If the folder (or the nearest existing one above it) is not writable.
    """
    import os
    from pathlib import Path

    cache = os.environ.get("WARP_CACHE_PATH")
    if not cache:
        return
    existing = next(p for p in (Path(cache), *Path(cache).parents) if p.exists())
    if not (existing.is_dir() and os.access(existing, os.W_OK | os.X_OK)):
        raise PermissionError(
            f"WARP_CACHE_PATH={cache}: {existing} is not a writable folder (Warp keeps its compiled kernels "
            "there): point WARP_CACHE_PATH at a writable folder, or unset it"
        )


_LAZY = {
    "PlayViewer": "tacbpm_tasks.viewer",
    "VideoRenderer": "tacbpm_tasks.video",
    "status_lines": "tacbpm_tasks.video",
    "write_video": "tacbpm_tasks.video",
}
"""Members imported on first use: the viewer (viser, Newton's viewer) and the offscreen video renderer."""


def __getattr__(name: str) -> object:
    """The lazy members of ``_LAZY``."""
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'tacbpm_tasks' has no attribute '{name}'")
