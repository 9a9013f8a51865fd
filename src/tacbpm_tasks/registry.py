"""Task registry: task id -> environment class and config factory."""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import dataclass

from tacbpm_tasks.config import EnvCfg


@dataclass(frozen=True)
class TaskEntry:
    """A registered task."""

    env_class: type
    """The environment class (a ``TactileHandEnv`` subclass)."""
    cfg_factory: Callable[..., EnvCfg]
    """``factory(*, objects, num_envs, device, seed, play) -> EnvCfg``."""
    default_objects: tuple[str, ...]
    """Objects used when none are given."""
    description: str
    object_families: tuple[str, ...] | None = None
    """Object families the task can use (``None``: any); others are refused when the env is made."""


_REGISTRY: dict[str, TaskEntry] = {}


def register_task(task_id: str, entry: TaskEntry) -> None:
    """Add a task.

    Raises:
        ValueError: If ``task_id`` is already registered.
    """
    if task_id in _REGISTRY:
        raise ValueError(f"task '{task_id}' is already registered")
    _REGISTRY[task_id] = entry


def list_tasks() -> list[str]:
    """Registered task ids."""
    _ensure_registered()
    return sorted(_REGISTRY)


def get_task(task_id: str) -> TaskEntry:
    """Registry entry of ``task_id``.

    Raises:
        KeyError: If the task is unknown (the message lists the known ones).
    """
    _ensure_registered()
    if task_id not in _REGISTRY:
        raise KeyError(f"unknown task '{task_id}'; registered tasks: {', '.join(sorted(_REGISTRY))}")
    return _REGISTRY[task_id]


def load_env_cfg(task_id: str, **kwargs: object) -> EnvCfg:
    """A fresh (deep-copied) config of ``task_id`` from its factory."""
    entry = get_task(task_id)
    return copy.deepcopy(entry.cfg_factory(**kwargs))


def _ensure_registered() -> None:
    from tacbpm_tasks import tasks  # noqa: F401  (explicit task list, imported on first use)
