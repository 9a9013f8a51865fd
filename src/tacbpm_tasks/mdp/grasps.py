"""Cached stable in-hand grasps of an object in a hand, written by ``tacbpm-grasps`` (``grasp_search.py``)."""

from __future__ import annotations

import dataclasses
import hashlib
import re
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from tacbpm_tasks.assets._paths import asset_root

if TYPE_CHECKING:
    from tacbpm_tasks.assets.hand import HandSpec


@dataclasses.dataclass(frozen=True)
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
    """Share of the cached grasps that held the object for 2 s started by the task's own reset (its noise, its
    servos), measured afresh once the cache was chosen (``tacbpm-grasps`` keeps a cache only at ≥ 0.9)."""

    def __len__(self) -> int:
        return len(self.joint_q)


REFERENCE = re.compile(r"""\b(?:file|filename|meshdir|assetdir)\s*=\s*["']([^"']+)["']""")
"""The attributes of an MJCF or URDF file that name other files or their folders (includes, meshes)."""


def hand_key(hand: HandSpec) -> str:
    """A short hash of everything that makes the hand's grasps.

    Its file, every file the file names (includes, meshes, found relative to the file, its ``meshdir``/``assetdir``
    or a ``package://`` path's tail), and the HandSpec's fields: an edited file, a changed mesh or another
    ``palm_frame`` give another key.
    """
    digest = hashlib.sha256()
    seen: set[Path] = set()

    def add(path: Path) -> None:
        if path in seen or not path.is_file():
            return
        seen.add(path)
        data = path.read_bytes()
        digest.update(path.name.encode() + b"\0" + data)
        if path.suffix.lower() not in (".xml", ".urdf", ".mjcf"):
            return
        names = REFERENCE.findall(data.decode(errors="replace"))
        dirs = [path.parent, *(path.parent / n for n in names if not Path(n).suffix)]
        for name in names:
            tail = name.split("://", 1)[1].split("/", 1)[-1] if "://" in name else name
            for base in dirs:
                if (base / tail).is_file():
                    add((base / tail).resolve())
                    break

    add(Path(hand.resolved_path()).resolve())
    defaults = {f.name: f.default for f in dataclasses.fields(hand)}
    fields = {k: v for k, v in vars(hand).items() if k != "path" and v != defaults[k]}  # a new field keeps old keys
    digest.update(repr(sorted(fields.items())).encode())
    return digest.hexdigest()[:12]


def grasp_path(object_name: str, hand: HandSpec | None = None) -> Path:
    """Where the grasp cache of an object in a hand lives.

    The default hand's caches of catalog objects are in the catalog (``objects/grasps/<object>.npz``); a
    mesh-file object's next to its mesh (``<stem>.grasps/``); a user hand's next to its file, under the file's
    name and :func:`hand_key` (``grasps/<file stem>-<key>/``): two hand files in one folder get two caches, and a
    cache made before the file (or a mesh it names, or its HandSpec) changed is not used.
    """
    from tacbpm_tasks.assets.hand import default_hand
    from tacbpm_tasks.assets.mesh_objects import is_mesh_object

    label = object_name
    if is_mesh_object(object_name):
        mesh = Path(object_name.split("?", 1)[0]).expanduser()
        label = f"{mesh.stem}-{hashlib.sha1(object_name.encode()).hexdigest()[:8]}"
    user_hand = hand is not None and Path(hand.resolved_path()) != Path(default_hand().resolved_path())
    if user_hand:
        file = Path(hand.resolved_path())
        return file.parent / "grasps" / f"{file.stem}-{hand_key(hand)}" / f"{label}.npz"
    if is_mesh_object(object_name):
        return mesh.parent / f"{mesh.stem}.grasps" / f"{label}.npz"
    return asset_root() / "objects" / "grasps" / f"{label}.npz"


def load_grasps(object_name: str, hand: HandSpec) -> GraspCache | None:
    """The cache of ``object_name`` for ``hand`` (its joint names must match), or None if there is none."""
    joint_names = tuple(hand.joint_names)
    path = grasp_path(object_name, hand)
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


def save_grasps(path: Path, cache: GraspCache) -> Path:
    """Write a cache (float32, compressed: a few kB per object); returns the path."""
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
    return path
