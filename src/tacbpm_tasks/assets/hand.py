"""Hand descriptions: the default 22-DoF tactile hand and user-supplied MJCF/URDF hands."""

from __future__ import annotations

import dataclasses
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
    """Actuated joints (one per motor), in action order: a position servo drives each, with the file's own gains
    and force range where it gives them. Every other hinge or slider of the file is passive (see
    ``passive_joints``)."""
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
    passive_joints: tuple[str, ...] = ()
    """Joints of the file that no motor drives and nothing couples, left to move freely (a compliant finger joint,
    a passive wrist). Joints the file couples (a fixed tendon, an ``<equality>`` joint or tendon constraint, a URDF
    ``<mimic>``) are passive without being listed. Passive joints are simulated as the file says, are not part of
    the action or the student state, start each episode where their coupling puts them (their file posture when
    nothing couples them) and are in the teacher's privileged state. An unlisted joint that nothing couples is
    made passive with a warning: list it here to say that is meant, or in ``joint_names`` to drive it."""
    default_armature: float | None = None
    """Rotor inertia [kg·m²] for joints the file gives none (URDF has no armature); ``None``: keep the file's and
    warn for an actuated joint without one."""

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
        both = sorted(set(self.joint_names) & set(self.passive_joints))
        if both:
            raise ValueError(
                f"HandSpec: {', '.join(both)} in both joint_names and passive_joints; a joint is one or the other"
            )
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
        """Number of actuated joints (the action size; passive joints not counted)."""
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
    passive: PassiveJoints | None = None
    """The hand's passive joints; ``None``: it has none."""


@dataclass(frozen=True)
class PassiveJoints:
    """The joints no action drives, and where a start posture of the actuated joints puts them.

    Each passive position is affine in the actuated ones, ``q_passive = map @ q_actuated + offset``, from the
    file's linear couplings (URDF mimic, MJCF joint equality, fixed-tendon equality), solved in turn; a joint
    nothing determines keeps its file posture (a zero row). Exact for the couplings a file states as linear.
    """

    names: tuple[str, ...]
    """Leaf names, file order."""
    coords: tuple[int, ...]
    """Coordinate index per passive joint (template-local)."""
    dofs: tuple[int, ...]
    """DOF index per passive joint (template-local)."""
    lower: tuple[float, ...]
    """Lower limits [rad]."""
    upper: tuple[float, ...]
    """Upper limits [rad]."""
    map: tuple[tuple[float, ...], ...]
    """(passive, actuated) coefficients of the start posture."""
    offset: tuple[float, ...]
    """Constant term [rad] per passive joint."""
    coupled_by: tuple[str, ...]
    """What holds each joint: ``mimic``, ``joint equality``, ``tendon``, ``tendon equality`` or ``free``."""


def _fingertip_positions(builder: newton.ModelBuilder, spec: HandSpec, start: int = 0) -> object:
    """Fingertip body origins [m] in the builder's world frame at the file's zero posture, (5, 3)."""
    import numpy as np

    tips = [_find_unique(builder.body_label, n, "fingertip body", start) for n in spec.fingertip_bodies]
    poses = _body_poses(builder)
    return np.array([poses[t][:3] for t in tips])


def _body_poses(builder: newton.ModelBuilder) -> list:
    """Every body's pose (x, y, z, qx, qy, qz, qw) in the builder's world frame at its joint positions.

    From forward kinematics: importers differ in what they leave in ``builder.body_q`` (Newton's URDF importer
    leaves every link at the origin).
    """
    import newton

    model = builder.finalize(device="cpu")
    state = model.state()
    newton.eval_fk(model, model.joint_q, model.joint_qd, state)
    return [tuple(float(v) for v in pose) for pose in state.body_q.numpy()]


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
    (across the palm), z = x × y: out of the palm of a right hand. The origin is on the palm surface: the centre
    of the palm body's collision geometry across x and y, its outermost point along z (the body's origin when
    it has no shape). Look at the hand mounted with it (``tacbpm-play --robot <yaml> --policy hold``); for a
    left hand flip y and z.
    """
    import newton
    import numpy as np
    import warp as wp
    from scipy.spatial.transform import Rotation

    scratch = newton.ModelBuilder()
    _load_file(scratch, spec.resolved_path(), wp.transform_identity())
    palm = 0 if spec.palm_body is None else _find_unique(scratch.body_label, spec.palm_body, "palm body")
    pose = wp.transform(*_body_poses(scratch)[palm])
    inv = wp.transform_inverse(pose)
    tips = np.array([list(wp.transform_point(inv, wp.vec3(*p))) for p in _fingertip_positions(scratch, spec)])
    x = tips[1:].mean(0)
    x /= np.linalg.norm(x)
    across = tips[4] - tips[1]
    y = across - (across @ x) * x
    y /= np.linalg.norm(y)
    z = np.cross(x, y)
    axes = np.stack((x, y, z), axis=1)
    points = _shape_points(scratch, [s for s in range(scratch.shape_count) if scratch.shape_body[s] == palm], z)
    origin = np.zeros(3)
    if points:  # the palm surface: centre of the geometry across the palm, its top along z
        local = np.array(points) @ axes
        origin = axes @ np.array([*(0.5 * (local[:, :2].min(0) + local[:, :2].max(0))), local[:, 2].max()])
    qx, qy, qz, qw = Rotation.from_matrix(axes).as_quat()
    return (*(round(float(v), 6) for v in origin), *(round(float(v), 6) for v in (qx, qy, qz, qw)))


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


def _shape_points(builder: newton.ModelBuilder, shapes: list[int], outward: object = None) -> list:
    """Points on the collision geometry of ``shapes``, in their body's frame.

    Box corners, capsule and cylinder axis ends, sphere centres and mesh vertices; round shapes' points are pushed
    by their radius along ``outward`` (a unit vector in the body frame; ``None``: not pushed).
    """
    import newton
    import numpy as np
    import warp as wp

    push = np.zeros(3) if outward is None else np.asarray(outward, dtype=float)
    points = []
    for s in shapes:
        tf = wp.transform(*builder.shape_transform[s])
        scale = np.asarray(builder.shape_scale[s], dtype=float)
        kind = int(builder.shape_type[s])
        if kind == int(newton.GeoType.SPHERE):
            local, pad = [np.zeros(3)], scale[0]
        elif kind in (int(newton.GeoType.CAPSULE), int(newton.GeoType.CYLINDER)):
            local = [np.array([0.0, 0.0, scale[1]]), np.array([0.0, 0.0, -scale[1]])]
            pad = scale[0] if kind == int(newton.GeoType.CAPSULE) else 0.0
        elif kind == int(newton.GeoType.BOX):
            local, pad = [np.array([x, y, z]) * scale for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], 0.0
        elif kind in (int(newton.GeoType.MESH), int(newton.GeoType.CONVEX_MESH)):
            local, pad = list(np.asarray(builder.shape_source[s].vertices, dtype=float) * scale), 0.0
        else:
            continue
        points += [np.asarray(wp.transform_point(tf, wp.vec3(*v)), dtype=float) + pad * push for v in local]
    return points


def _distal_end(builder: newton.ModelBuilder, body: int) -> tuple[float, ...]:
    """A pad frame for a fingertip without a pad shape: its collision geometry's farthest point along the finger.

    The finger's direction is from the body's origin (its joint) towards the centre of its shapes (the body's
    x axis when they sit on the origin); the frame keeps the body's orientation.
    """
    import numpy as np

    shapes = [s for s in range(builder.shape_count) if builder.shape_body[s] == body]
    if not shapes:
        raise ValueError(f"fingertip body '{_leaf(builder.body_label[body])}' has no collision shape to sense with")
    centres = np.array([list(builder.shape_transform[s])[:3] for s in shapes])
    d = centres.mean(0)
    d = d / np.linalg.norm(d) if np.linalg.norm(d) > 1e-6 else np.array([1.0, 0.0, 0.0])
    points = _shape_points(builder, shapes, d)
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
        root_to_frame = wp.transform(*_body_poses(scratch)[palm]) * wp.transform(palm_frame[:3], palm_frame[3:])
        xform = up * wp.transform_inverse(root_to_frame)
    _load_file(builder, path, xform)
    if spec.palm_frame is not None:
        _check_palm_frame(builder, spec, body_start, spec.mount_height)
    return palm_frame


def _named_joint(builder: newton.ModelBuilder, name: str, field: str, joint_start: int) -> int:
    """The joint ``name`` of ``HandSpec.<field>``, with an error that names the field and the fix."""
    try:
        return _find_unique(builder.joint_label, name, "joint", joint_start)
    except ValueError as err:
        raise ValueError(f"HandSpec.{field}: {err}; correct the name or leave it out") from None


def _resolve_joints(builder: newton.ModelBuilder, spec: HandSpec, joint_start: int) -> tuple[list, ...]:
    """Find the actuated joints, make them position servos and read their limits.

    Returns:
        (dofs, coords, lower, upper, effort limits), one entry per joint of ``spec.joint_names``.

    Raises:
        ValueError: A joint that is missing, not 1-DoF or without finite limits.
    """
    import newton

    dofs, coords, lower, upper, effort = [], [], [], [], []
    for name in spec.joint_names:
        j = _named_joint(builder, name, "joint_names", joint_start)
        if int(builder.joint_type[j]) not in _HINGES:
            raise ValueError(f"HandSpec.joint_names: joint '{name}' is not a 1-DoF hinge or slider")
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
        if builder.joint_armature[d] <= 0.0 and spec.default_armature is not None:
            builder.joint_armature[d] = spec.default_armature
        if builder.joint_armature[d] <= 0.0:
            warnings.warn(
                f"joint '{name}' has no armature; servo hands need their rotor inertia (MJCF 'armature', "
                "HandSpec.default_armature for a URDF), and light links without it can fail to hold contacts in MuJoCo",
                stacklevel=4,
            )
    return dofs, coords, lower, upper, effort


_HINGES = (1, 0)
"""``newton.JointType`` REVOLUTE and PRISMATIC: the 1-DoF joints a hand's fingers have."""


def _attr(builder: newton.ModelBuilder, key: str) -> list:
    """A MuJoCo custom attribute's values (``mujoco:...``), empty when the file has none."""
    attr = builder.custom_attributes.get(key)
    return list(attr.values) if attr is not None and attr.values is not None else []


def _couplings(builder: newton.ModelBuilder) -> tuple[list, dict[int, str]]:
    """The file's linear joint couplings as equations ``sum(c * q[joint]) = rhs``, and what couples each joint.

    Returns:
        (equations as ``({joint: coefficient}, rhs, kind)``, {joint: kind} for every coupled joint).
    """
    eqs: list[tuple[dict[int, float], float, str]] = []
    coupled: dict[int, str] = {}
    for j, leader in enumerate(builder.joint_mimic_joint):  # URDF <mimic>: q = offset + multiplier * q[leader]
        if leader >= 0:
            offset, multiplier = builder.joint_mimic_coeffs[j]
            eqs.append(({j: 1.0, leader: -float(multiplier)}, float(offset), "mimic"))
    for f, lead, c0, c1, on in zip(
        builder.constraint_mimic_joint0,
        builder.constraint_mimic_joint1,
        builder.constraint_mimic_coef0,
        builder.constraint_mimic_coef1,
        builder.constraint_mimic_enabled,
        strict=True,
    ):  # MJCF <equality><joint>: q[follower] = coef0 + coef1 * q[leader]
        if on:
            eqs.append(({f: 1.0, lead: -float(c1)}, float(c0), "joint equality"))
    adr, num = _attr(builder, "mujoco:tendon_joint_adr"), _attr(builder, "mujoco:tendon_joint_num")
    tj, tc = _attr(builder, "mujoco:tendon_joint"), _attr(builder, "mujoco:tendon_coef")
    tendons = [{int(tj[a + i]): float(tc[a + i]) for i in range(n)} for a, n in zip(adr, num, strict=True)]
    for terms in tendons:
        coupled.update({j: "tendon" for j in terms})
    for t1, t2, poly, on in zip(
        _attr(builder, "mujoco:equality_constraint_tendon1"),
        _attr(builder, "mujoco:equality_constraint_tendon2"),
        _attr(builder, "mujoco:equality_constraint_polycoef"),
        _attr(builder, "mujoco:equality_constraint_enabled"),
        strict=True,
    ):  # <equality><tendon>: length(t1) - its qpos0 length = poly(the same of t2), its linear part
        if t1 is None or t1 < 0 or not on:
            continue
        terms = dict(tendons[t1])
        for j, c in (tendons[t2] if t2 is not None and t2 >= 0 else {}).items():
            terms[j] = terms.get(j, 0.0) - float(poly[1]) * c
        q0 = sum(c * float(builder.joint_q[builder.joint_q_start[j]]) for j, c in terms.items())  # the file's posture
        eqs.append((terms, float(poly[0]) + q0, "tendon equality"))
    for terms, _rhs, kind in eqs:
        coupled.update({j: kind for j in terms})
    return eqs, coupled


def _resolve_passive(
    builder: newton.ModelBuilder, spec: HandSpec, joint_start: int, coords: list
) -> PassiveJoints | None:
    """The hand's other hinges and sliders: passive, as the file simulates them (see ``HandSpec.passive_joints``).

    Raises:
        ValueError: If ``spec.passive_joints`` names a joint the file does not have (or not a hinge or slider).
    """
    import numpy as np

    listed = {_named_joint(builder, n, "passive_joints", joint_start) for n in spec.passive_joints}
    joints = range(joint_start, builder.joint_count)
    order = {j: coords.index(builder.joint_q_start[j]) for j in joints if builder.joint_q_start[j] in coords}
    """Actuated joint -> its action index."""
    passive = [j for j in joints if int(builder.joint_type[j]) in _HINGES and j not in order]
    wrong = sorted(_leaf(builder.joint_label[j]) for j in listed - set(passive))
    if wrong:
        raise ValueError(f"HandSpec.passive_joints: {', '.join(wrong)} not a hinge or slider of the hand")
    if not passive:
        return None
    eqs, coupled = _couplings(builder)
    free = [_leaf(builder.joint_label[j]) for j in passive if j not in coupled and j not in listed]
    if free:
        warnings.warn(
            f"the hand file's joints {', '.join(free)} have no motor in HandSpec.joint_names and nothing couples them: "
            "they move freely. List them in HandSpec.passive_joints if that is meant, in joint_names to drive them",
            stacklevel=4,
        )
    J = len(coords)
    known = {j: (np.eye(J)[order[j]], 0.0) for j in order}  # joint -> (coefficients on the actuated q, constant)
    progress = True
    while progress:  # solve each equation that has one unknown passive joint left, until none does
        progress = False
        for terms, rhs, _kind in eqs:
            unknown = [j for j in terms if j not in known]
            if len(unknown) != 1 or unknown[0] not in passive or abs(terms[unknown[0]]) < 1e-12:
                continue
            u = unknown[0]
            row, const = np.zeros(J), float(rhs)
            for j, c in terms.items():
                if j != u:
                    row, const = row - c * known[j][0], const - c * known[j][1]
            known[u] = (row / terms[u], const / terms[u])
            progress = True
    dofs = [builder.joint_qd_start[j] for j in passive]
    for d in dofs:
        if builder.joint_armature[d] <= 0.0 and spec.default_armature is not None:
            builder.joint_armature[d] = spec.default_armature
    rows, offsets = [], []
    for j in passive:
        if j in known:
            rows.append(known[j][0])
            offsets.append(known[j][1])
        else:  # nothing determines it: its file posture, within its limits
            d = builder.joint_qd_start[j]
            q = float(builder.joint_q[builder.joint_q_start[j]])
            rows.append(np.zeros(J))
            offsets.append(min(max(q, float(builder.joint_limit_lower[d])), float(builder.joint_limit_upper[d])))
    return PassiveJoints(
        names=tuple(_leaf(builder.joint_label[j]) for j in passive),
        coords=tuple(builder.joint_q_start[j] for j in passive),
        dofs=tuple(dofs),
        lower=tuple(float(builder.joint_limit_lower[d]) for d in dofs),
        upper=tuple(float(builder.joint_limit_upper[d]) for d in dofs),
        map=tuple(tuple(float(v) for v in r) for r in rows),
        offset=tuple(offsets),
        coupled_by=tuple(coupled.get(j, "free") for j in passive),
    )


def _warn_tendon_motors(builder: newton.ModelBuilder) -> None:
    """Warn about the file's motors that pull tendons: the actions are joint targets, so nothing commands them."""
    import newton

    tendon = int(newton.solvers.SolverMuJoCo.TrnType.TENDON)
    names = [
        lbl or f"#{i}"
        for i, (t, lbl) in enumerate(
            zip(_attr(builder, "mujoco:actuator_trntype"), _attr(builder, "mujoco:actuator_label"), strict=False)
        )
        if int(t) == tendon
    ]
    if names:
        warnings.warn(
            f"the hand file's motors {', '.join(names)} drive tendons; the tasks' actions are joint targets, so these "
            "hold their control at 0. Put a position actuator on a joint of each coupling instead",
            stacklevel=5,
        )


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
        ValueError: If a joint, fingertip body or pad shape named in ``spec`` is not in the file.
    """
    body_start, shape_start, joint_start = builder.body_count, builder.shape_count, builder.joint_count
    palm_frame = _mount_hand(builder, spec, body_start)
    dofs, coords, lower, upper, effort = _resolve_joints(builder, spec, joint_start)
    passive = _resolve_passive(builder, spec, joint_start, coords)
    _warn_tendon_motors(builder)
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
    if passive is not None:  # where the couplings put them at the nominal posture
        for c, row, b in zip(passive.coords, passive.map, passive.offset, strict=True):
            builder.joint_q[c] = builder.joint_target_q[c] = b + sum(a * q for a, q in zip(row, nominal, strict=True))
        q0, d0 = builder.joint_q_start[joint_start], builder.joint_qd_start[joint_start]
        passive = dataclasses.replace(
            passive, coords=tuple(c - q0 for c in passive.coords), dofs=tuple(d - d0 for d in passive.dofs)
        )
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
        passive=passive,
    )
