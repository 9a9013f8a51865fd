"""Cached stable in-hand grasps (``objects/grasps/<object>.npz``), written by ``tools/make_grasps.py``."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tacbpm_tasks.assets._paths import asset_root


@dataclass(frozen=True)
class GraspCache:
    """Stable initial states of one object in one hand, palm frame."""

    joint_q: np.ndarray
    """Joint positions [rad], shape (G, num_joints)."""
    joint_target: np.ndarray
    """Servo targets [rad] that hold the grasp, shape (G, num_joints)."""
    object_pos: np.ndarray
    """Object position [m] in the palm frame, shape (G, 3)."""
    object_quat: np.ndarray
    """Object orientation (x, y, z, w) in the palm frame, shape (G, 4)."""
    joint_names: tuple[str, ...]
    """Joint order of the arrays (a cache only applies to the hand it was made for)."""
    hold_rate: float
    """Fraction of candidates that held for the whole validation window when the cache was made."""

    def __len__(self) -> int:
        return len(self.joint_q)


def grasp_path(object_name: str) -> Path:
    """Where the cache of ``object_name`` lives."""
    return asset_root() / "objects" / "grasps" / f"{object_name}.npz"


def load_grasps(object_name: str, joint_names: tuple[str, ...]) -> GraspCache | None:
    """The cache of ``object_name`` for a hand with ``joint_names``, or None if there is none for it."""
    path = grasp_path(object_name)
    if not path.is_file():
        return None
    data = np.load(path)
    names = tuple(str(n) for n in data["joint_names"])
    if names != tuple(joint_names):
        return None
    return GraspCache(
        joint_q=data["joint_q"].astype(np.float32),
        joint_target=data["joint_target"].astype(np.float32),
        object_pos=data["object_pos"].astype(np.float32),
        object_quat=data["object_quat"].astype(np.float32),
        joint_names=names,
        hold_rate=float(data["hold_rate"]),
    )


def save_grasps(path: Path, cache: GraspCache) -> None:
    """Write a cache (float32, compressed: a few kB per object)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(
        path,
        joint_q=cache.joint_q.astype(np.float32),
        joint_target=cache.joint_target.astype(np.float32),
        object_pos=cache.object_pos.astype(np.float32),
        object_quat=cache.object_quat.astype(np.float32),
        joint_names=np.array(cache.joint_names),
        hold_rate=np.float32(cache.hold_rate),
    )
