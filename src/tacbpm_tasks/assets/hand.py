"""Hand descriptions: the default 22-DoF tactile hand and user-supplied MJCF/URDF hands."""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from tacbpm_tasks.assets import tacbpm_hand_constants as hand_consts
from tacbpm_tasks.assets._paths import asset_root, read_yaml

if TYPE_CHECKING:
    import newton

NUM_FINGERTIPS = 5
"""The tactile state has one pad per finger (thumb, index, middle, ring, little)."""


@dataclass(frozen=True, kw_only=True)
class HandSpec:
    """A hand the environments can load: a file plus the names that define its action and tactile spaces.

    Observation and action sizes follow these lists, so any MJCF or URDF hand with five fingertips works.
    """

    path: str
    """MJCF (``.xml``) or URDF (``.urdf``) file. A relative path is taken from the working directory, like every
    other path (stored absolute); one that is not there is looked up under the asset root (the built-in hands,
    ``robots/...``)."""
    joint_names: tuple[str, ...]
    """Actuated joints, in action order."""
    fingertip_bodies: tuple[str, ...]
    """The five fingertip bodies, thumb first."""
    pad_shapes: tuple[str, ...] | None = None
    """Pad shape per fingertip; contact positions are reported in the pad's frame. ``None``: shapes named
    ``*pad*`` on each fingertip body, else the fingertip body's own frame serves as the pad frame."""
    palm_body: str | None = None
    """Root body of the hand (for the palm frame); ``None``: the first body in the file."""
    nominal_q: tuple[float, ...] | None = None
    """Relaxed posture [rad] per joint; ``None``: the middle of each joint's range."""
    default_kp: float = 3.0
    """Servo stiffness [N·m/rad] for joints the file gives no position gain."""
    default_kd: float = 0.1
    """Servo damping [N·m·s/rad] for joints the file gives no position gain."""
    palm_frame: tuple[float, ...] | None = None
    """The palm frame the tasks use — origin at the palm surface's centre, z out of the palm, x towards the
    fingers — in the palm body's frame: (x, y, z [m], qx, qy, qz, qw). When given, the hand is mounted so that
    this frame faces up at ``mount_height``, whatever the file's root frame (``propose_palm_frame`` suggests
    one from the fingertips). ``None``: the file's root frame is that palm frame (the generated hands)."""
    mount_height: float = 0.3
    """Height [m] above the ground of the palm frame (of the file's root frame without ``palm_frame``)."""
    avoid_contact_bodies: tuple[str, ...] = ()
    """Bodies whose contact with the table is sensed and penalized (tasks with a table)."""

    def __post_init__(self) -> None:
        if not Path(self.path).is_absolute() and Path(self.path).is_file():  # the user's file, from here
            object.__setattr__(self, "path", str(Path(self.path).resolve()))
        if len(self.fingertip_bodies) != NUM_FINGERTIPS:
            raise ValueError(
                f"HandSpec.fingertip_bodies needs {NUM_FINGERTIPS} bodies (thumb first), "
                f"got {len(self.fingertip_bodies)}"
            )
        if len(set(self.joint_names)) != len(self.joint_names) or not self.joint_names:
            raise ValueError("HandSpec.joint_names must be a non-empty list without duplicates")
        if self.pad_shapes is not None and len(self.pad_shapes) != NUM_FINGERTIPS:
            raise ValueError(f"HandSpec.pad_shapes needs {NUM_FINGERTIPS} names, got {len(self.pad_shapes)}")
        if self.nominal_q is not None and len(self.nominal_q) != len(self.joint_names):
            raise ValueError(f"HandSpec.nominal_q has {len(self.nominal_q)} values for {len(self.joint_names)} joints")
        if self.palm_frame is not None:
            if len(self.palm_frame) != 7:
                raise ValueError("HandSpec.palm_frame needs (x, y, z, qx, qy, qz, qw)")
            norm = sum(v * v for v in self.palm_frame[3:]) ** 0.5
            if abs(norm - 1.0) > 1e-3:
                raise ValueError(f"HandSpec.palm_frame's quaternion has norm {norm:.4f}, not 1")

    @property
    def num_joints(self) -> int:
        """Number of actuated joints (the action size)."""
        return len(self.joint_names)

    def resolved_path(self) -> Path:
        """Absolute path of the hand file.

        Raises:
            FileNotFoundError: If the file does not exist.
        """
        path = Path(self.path)
        if not path.is_absolute():
            path = asset_root() / path
        if not path.is_file():
            where = str(path) if Path(self.path).is_absolute() else f"{Path(self.path).resolve()} nor {path}"
            raise FileNotFoundError(f"hand description not found: {where}")
        return path


def load_hand_spec(path: str | Path) -> HandSpec:
    """A ``HandSpec`` from a YAML file of its fields; a relative ``path`` in it is taken from the YAML's folder.

    Raises:
        FileNotFoundError: If the YAML file does not exist.
        ValueError: If it is not a mapping of HandSpec fields (the message names the problem).
    """
    file = Path(path)
    if not file.is_file():
        raise FileNotFoundError(f"hand spec not found: {file}")
    fields = read_yaml(file)
    if not isinstance(fields, dict) or "path" not in fields:
        raise ValueError(f"{file}: expected a mapping of HandSpec fields with at least 'path'")
    hand = Path(fields["path"])
    fields["path"] = str(hand if hand.is_absolute() else (file.parent / hand).resolve())
    fields = {k: tuple(v) if isinstance(v, list) else v for k, v in fields.items()}
    try:
        return HandSpec(**fields)
    except TypeError as err:
        raise ValueError(f"{file}: {err}") from None


def default_hand() -> HandSpec:
    """The 22-DoF tactile hand generated by ``tools/make_hand.py``."""
    return HandSpec(
        path=hand_consts.MJCF_PATH,
        joint_names=hand_consts.JOINT_NAMES,
        fingertip_bodies=hand_consts.FINGERTIP_BODIES,
        pad_shapes=hand_consts.PAD_SHAPES,
        palm_body=hand_consts.PALM_BODY,
        nominal_q=hand_consts.NOMINAL_Q,
    )


def default_arm_hand() -> HandSpec:
    """The arm-hand embodiment generated by ``tools/make_arm_hand.py``: 29 joints, hand first."""
    import dataclasses

    from tacbpm_tasks.assets import tacbpm_arm_hand_constants as arm_consts

    return dataclasses.replace(
        default_hand(),
        path=arm_consts.MJCF_PATH,
        joint_names=arm_consts.JOINT_NAMES,
        nominal_q=arm_consts.NOMINAL_Q,
        mount_height=0.4,
        avoid_contact_bodies=arm_consts.TABLE_CONTACT_BODIES,
    )


def _leaf(label: str) -> str:
    """Last component of a Newton label (``hand/worldbody/palm/index_pip`` -> ``index_pip``)."""
    return label.rsplit("/", 1)[-1]


def _find_unique(labels: list[str], name: str, kind: str, start: int = 0) -> int:
    """Index of the entry whose leaf label is ``name``; clear errors for missing or ambiguous names."""
    hits = [i for i in range(start, len(labels)) if _leaf(labels[i]) == name or labels[i] == name]
    if not hits:
        known = sorted({_leaf(lbl) for lbl in labels[start:]})
        raise ValueError(f"{kind} '{name}' not found in the hand file; it has: {', '.join(known)}")
    if len(hits) > 1:
        raise ValueError(f"{kind} '{name}' matches {len(hits)} entries; use the full label")
    return hits[0]


@dataclass(frozen=True)
class HandLayout:
    """Indices of one loaded hand inside a single-world template builder."""

    joint_dofs: tuple[int, ...]
    """DOF index per action joint (template-local)."""
    joint_coords: tuple[int, ...]
    """Coordinate index per action joint (template-local)."""
    fingertip_bodies: tuple[int, ...]
    """Body index per fingertip (template-local)."""
    pad_shapes: tuple[int, ...]
    """Shape index giving the pad frame per fingertip, or -1 to use the fingertip body frame."""
    palm_body: int
    """Body index of the palm (template-local)."""
    palm_frame: tuple[float, ...]
    """The tasks' palm frame in the palm body's frame (x, y, z, qx, qy, qz, qw)."""
    pad_offsets: tuple[tuple[float, ...], ...]
    """Per fingertip, the pad frame in the fingertip body's frame (x, y, z, qx, qy, qz, qw): the pad shape's
    transform, or, without pad shapes, the distal end of the fingertip's collision geometry."""
    lower: tuple[float, ...]
    """Joint lower limits [rad], action order."""
    upper: tuple[float, ...]
    """Joint upper limits [rad], action order."""
    nominal_q: tuple[float, ...]
    """Nominal posture [rad], action order."""
    effort_limit: tuple[float, ...]
    """Servo torque limits [N·m], action order."""
    avoid_contact_bodies: tuple[int, ...] = ()
    """Body indices (template-local) of ``HandSpec.avoid_contact_bodies``."""


def _fingertip_positions(builder: newton.ModelBuilder, spec: HandSpec, start: int = 0) -> object:
    """Fingertip body origins [m] in the builder's world frame at the file's zero posture, (5, 3)."""
    import numpy as np

    tips = [_find_unique(builder.body_label, n, "fingertip body", start) for n in spec.fingertip_bodies]
    return np.array([list(builder.body_q[t])[:3] for t in tips])


def _check_palm_frame(builder: newton.ModelBuilder, spec: HandSpec, start: int, height: float) -> None:
    """The mounted hand's fingers must lie ahead of the palm (+x), not along its normal (z).

    Raises:
        ValueError: If ``spec.palm_frame`` does not fit the fingertips.
    """
    tips = _fingertip_positions(builder, spec, start)[1:]  # the four fingers, the thumb left out
    ahead = float(tips[:, 0].mean())
    up = float(tips[:, 2].mean() - height)
    if ahead < 0.02:
        raise ValueError(
            f"HandSpec.palm_frame: its x axis does not point towards the fingers (fingertips {ahead:+.3f} m along it); "
            f"tacbpm_tasks.propose_palm_frame(spec) suggests {propose_palm_frame(spec)}"
        )
    if abs(up) > ahead:
        raise ValueError(
            f"HandSpec.palm_frame: its z axis runs along the fingers (fingertips {up:+.3f} m along it, {ahead:+.3f} m "
            f"ahead); tacbpm_tasks.propose_palm_frame(spec) suggests {propose_palm_frame(spec)}"
        )


def propose_palm_frame(spec: HandSpec) -> tuple[float, ...]:
    """A palm frame for ``spec`` from its geometry at the file's zero posture (for ``HandSpec.palm_frame``).

    x points from the palm body towards the four fingertips, y from the index towards the little fingertip
    (across the palm), z = x × y: out of the palm of a right hand. The origin is the palm body's. Look at the
    hand mounted with it (``tacbpm-play --robot <yaml> --policy hold``); for a left hand flip y and z.
    """
    import newton
    import numpy as np
    import warp as wp
    from scipy.spatial.transform import Rotation

    scratch = newton.ModelBuilder()
    _load_file(scratch, spec.resolved_path(), wp.transform_identity())
    palm = 0 if spec.palm_body is None else _find_unique(scratch.body_label, spec.palm_body, "palm body")
    pose = wp.transform(*scratch.body_q[palm])
    inv = wp.transform_inverse(pose)
    tips = np.array([list(wp.transform_point(inv, wp.vec3(*p))) for p in _fingertip_positions(scratch, spec)])
    x = tips[1:].mean(0)
    x /= np.linalg.norm(x)
    across = tips[4] - tips[1]
    y = across - (across @ x) * x
    y /= np.linalg.norm(y)
    z = np.cross(x, y)
    qx, qy, qz, qw = Rotation.from_matrix(np.stack((x, y, z), axis=1)).as_quat()
    return (0.0, 0.0, 0.0, *(round(float(v), 6) for v in (qx, qy, qz, qw)))


def _load_file(builder: newton.ModelBuilder, path: Path, xform: object) -> None:
    """Import an MJCF or URDF hand, fixed base, no self-collisions.

    Raises:
        ValueError: If the file is not well-formed XML (a truncated or hand-edited file), naming it and where.
    """
    from xml.etree.ElementTree import ParseError

    try:
        if path.suffix.lower() == ".urdf":
            builder.add_urdf(str(path), xform=xform, floating=False, enable_self_collisions=False)
        else:
            builder.add_mjcf(str(path), xform=xform, floating=False, enable_self_collisions=False)
    except ParseError as err:
        line, column = err.position
        raise ValueError(
            f"{path}: not well-formed XML at line {line}, column {column + 1} ({str(err).split(':')[0]}); "
            "fix or regenerate the file"
        ) from None


def _distal_end(builder: newton.ModelBuilder, body: int) -> tuple[float, ...]:
    """A pad frame for a fingertip without a pad shape: its collision geometry's farthest point along the finger.

    The finger's direction is from the body's origin (its joint) towards the centre of its shapes (the body's
    x axis when they sit on the origin); the frame keeps the body's orientation.
    """
    import newton
    import numpy as np
    import warp as wp

    shapes = [s for s in range(builder.shape_count) if builder.shape_body[s] == body]
    if not shapes:
        raise ValueError(f"fingertip body '{_leaf(builder.body_label[body])}' has no collision shape to sense with")
    centres = np.array([list(builder.shape_transform[s])[:3] for s in shapes])
    d = centres.mean(0)
    d = d / np.linalg.norm(d) if np.linalg.norm(d) > 1e-6 else np.array([1.0, 0.0, 0.0])
    points = []
    for s in shapes:
        tf = wp.transform(*builder.shape_transform[s])
        scale = np.asarray(builder.shape_scale[s], dtype=float)
        kind = int(builder.shape_type[s])
        if kind == int(newton.GeoType.SPHERE):
            local = [np.zeros(3)]
            pad = scale[0]
        elif kind in (int(newton.GeoType.CAPSULE), int(newton.GeoType.CYLINDER)):
            local = [np.array([0.0, 0.0, scale[1]]), np.array([0.0, 0.0, -scale[1]])]
            pad = scale[0] if kind == int(newton.GeoType.CAPSULE) else 0.0
        elif kind == int(newton.GeoType.BOX):
            local = [np.array([x, y, z]) * scale for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]
            pad = 0.0
        elif kind in (int(newton.GeoType.MESH), int(newton.GeoType.CONVEX_MESH)):
            local = list(np.asarray(builder.shape_source[s].vertices, dtype=float) * scale)
            pad = 0.0
        else:
            continue
        for v in local:
            points.append(np.asarray(wp.transform_point(tf, wp.vec3(*v)), dtype=float) + pad * d)
    if not points:
        raise ValueError(f"fingertip body '{_leaf(builder.body_label[body])}': no shape type a pad can be found on")
    tip = max(points, key=lambda p: float(p @ d))
    return (*(float(v) for v in tip), 0.0, 0.0, 0.0, 1.0)


def _mount_hand(builder: newton.ModelBuilder, spec: HandSpec, body_start: int) -> tuple[float, ...]:
    """Load the hand file palm up at ``spec.mount_height`` (the palm frame, if given, on the mount).

    Returns:
        The palm frame (pos xyz, quat xyzw) in the palm body's frame.
    """
    import newton
    import warp as wp

    path = spec.resolved_path()
    palm_frame = tuple(spec.palm_frame) if spec.palm_frame is not None else (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)
    up = wp.transform((0.0, 0.0, spec.mount_height), wp.quat_identity())
    if spec.palm_frame is None:
        xform = up  # the file's root frame is the palm frame
    else:  # root such that palm body * palm frame = up: root = up * (root->palm * palm frame)^-1
        scratch = newton.ModelBuilder()
        _load_file(scratch, path, wp.transform_identity())
        palm = 0 if spec.palm_body is None else _find_unique(scratch.body_label, spec.palm_body, "palm body")
        root_to_frame = wp.transform(*scratch.body_q[palm]) * wp.transform(palm_frame[:3], palm_frame[3:])
        xform = up * wp.transform_inverse(root_to_frame)
    _load_file(builder, path, xform)
    if spec.palm_frame is not None:
        _check_palm_frame(builder, spec, body_start, spec.mount_height)
    return palm_frame


def _resolve_joints(builder: newton.ModelBuilder, spec: HandSpec, joint_start: int) -> tuple[list, ...]:
    """Find the actuated joints, make them position servos and read their limits.

    Returns:
        (dofs, coords, lower, upper, effort limits), one entry per joint of ``spec.joint_names``.

    Raises:
        ValueError: A joint that is missing, not 1-DoF or without finite limits, or a movable joint not listed.
    """
    import newton

    dofs, coords, lower, upper, effort = [], [], [], [], []
    revolute = {int(newton.JointType.REVOLUTE), int(newton.JointType.PRISMATIC)}
    for name in spec.joint_names:
        j = _find_unique(builder.joint_label, name, "joint", joint_start)
        if int(builder.joint_type[j]) not in revolute:
            raise ValueError(f"joint '{name}' is not a 1-DoF hinge or slider")
        d = builder.joint_qd_start[j]
        dofs.append(d)
        coords.append(builder.joint_q_start[j])
        lower.append(float(builder.joint_limit_lower[d]))
        upper.append(float(builder.joint_limit_upper[d]))
        if not upper[-1] > lower[-1] or abs(upper[-1]) > 1e5:
            raise ValueError(f"joint '{name}' needs finite limits (got [{lower[-1]}, {upper[-1]}])")
        if builder.joint_target_ke[d] <= 0.0:
            builder.joint_target_ke[d] = spec.default_kp
            builder.joint_target_kd[d] = spec.default_kd
        builder.joint_target_mode[d] = int(newton.JointTargetMode.POSITION)
        effort.append(float(builder.joint_effort_limit[d]))
        if builder.joint_armature[d] <= 0.0:
            warnings.warn(
                f"joint '{name}' has no armature; servo hands need their rotor inertia (MJCF 'armature'), "
                "and light links without it can fail to hold contacts in MuJoCo",
                stacklevel=4,
            )
    movable = [
        _leaf(builder.joint_label[j])
        for j in range(joint_start, builder.joint_count)
        if int(builder.joint_type[j]) in revolute and builder.joint_qd_start[j] not in dofs
    ]
    if movable:
        raise ValueError(f"the hand file has joints not in HandSpec.joint_names: {', '.join(movable)}")
    return dofs, coords, lower, upper, effort


def _resolve_pads(builder: newton.ModelBuilder, spec: HandSpec, tips: tuple[int, ...], shape_start: int) -> tuple:
    """The pad shape of each fingertip body: named in ``spec.pad_shapes``, else its shape named ``*pad*`` (-1: none).

    Raises:
        ValueError: If a named pad shape is missing or not attached to its fingertip body.
    """
    if spec.pad_shapes is not None:
        pads = tuple(_find_unique(builder.shape_label, n, "pad shape", shape_start) for n in spec.pad_shapes)
        for name, pad, tip in zip(spec.pad_shapes, pads, tips, strict=True):
            if builder.shape_body[pad] != tip:
                raise ValueError(f"pad shape '{name}' is not attached to its fingertip body")
        return pads
    return tuple(
        next(
            (
                s
                for s in range(shape_start, builder.shape_count)
                if builder.shape_body[s] == tip and "pad" in _leaf(builder.shape_label[s]).lower()
            ),
            -1,
        )
        for tip in tips
    )


def add_hand(builder: newton.ModelBuilder, spec: HandSpec) -> HandLayout:
    """Load ``spec`` into ``builder`` (palm up, fixed base) and resolve its names to indices.

    Raises:
        ValueError: If a joint, fingertip body or pad shape named in ``spec`` is not in the file, or the
            file's hand has other actuated joints that are not listed.
    """
    body_start, shape_start, joint_start = builder.body_count, builder.shape_count, builder.joint_count
    palm_frame = _mount_hand(builder, spec, body_start)
    dofs, coords, lower, upper, effort = _resolve_joints(builder, spec, joint_start)
    tips = tuple(_find_unique(builder.body_label, n, "fingertip body", body_start) for n in spec.fingertip_bodies)
    pads = _resolve_pads(builder, spec, tips, shape_start)
    palm = (
        body_start
        if spec.palm_body is None
        else _find_unique(builder.body_label, spec.palm_body, "palm body", body_start)
    )
    avoid = tuple(_find_unique(builder.body_label, n, "body", body_start) for n in spec.avoid_contact_bodies)
    nominal = (
        spec.nominal_q
        if spec.nominal_q is not None
        else tuple(0.5 * (lo + hi) for lo, hi in zip(lower, upper, strict=True))
    )
    for c, q in zip(coords, nominal, strict=True):
        builder.joint_q[c] = q
        builder.joint_target_q[c] = q
    offsets = tuple(
        tuple(float(v) for v in builder.shape_transform[pad]) if pad >= 0 else _distal_end(builder, tip)
        for pad, tip in zip(pads, tips, strict=True)
    )
    return HandLayout(
        joint_dofs=tuple(d - builder.joint_qd_start[joint_start] for d in dofs),
        joint_coords=tuple(c - builder.joint_q_start[joint_start] for c in coords),
        fingertip_bodies=tuple(t - body_start for t in tips),
        pad_shapes=tuple(p - shape_start if p >= 0 else -1 for p in pads),
        palm_body=palm - body_start,
        palm_frame=palm_frame,
        pad_offsets=offsets,
        lower=tuple(lower),
        upper=tuple(upper),
        nominal_q=tuple(float(q) for q in nominal),
        effort_limit=tuple(effort),
        avoid_contact_bodies=tuple(b - body_start for b in avoid),
    )
