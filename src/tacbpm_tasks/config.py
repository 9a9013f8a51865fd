"""Typed environment configuration: the schema and the defaults (tyro turns it into CLI flags)."""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass, field, fields, is_dataclass

import torch

from tacbpm_tasks.assets.hand import HandSpec


def resolve_device(device: str) -> str:
    """Validate a device string for both torch and Warp.

    Raises:
        ValueError: If the string is malformed or names a device this machine does not have.
    """
    try:
        dev = torch.device(device)
    except RuntimeError as err:
        raise ValueError(f"bad device '{device}': {err}") from None
    if dev.type == "cpu":
        return "cpu"
    if dev.type != "cuda":
        raise ValueError(f"bad device '{device}': use 'cpu' or 'cuda:N'")
    index = dev.index or 0
    if not torch.cuda.is_available() or index >= torch.cuda.device_count():
        n = torch.cuda.device_count()
        have = "use --device cpu" if n == 0 else f"use cpu or cuda:0 … cuda:{n - 1}"
        raise ValueError(f"device '{device}' requested but CUDA has {n} device(s) here ({have})")
    return f"cuda:{index}"


def check_finite(cfg: object, prefix: str = "", *, what: str) -> None:
    """Reject a config holding a NaN or an infinity anywhere, naming the number's dotted path.

    Walks dataclass fields, dict entries and tuple items (``reward.<term>.weight``, ``tactile.taxels.pitch``,
    ``agent.learning_rate``). Run it before the range rules: ``inf`` passes ``> 0`` and ``nan`` fails every
    comparison, so those would pass nonsense or blame another field. The method's configs use it too.

    Raises:
        ValueError: ``invalid <what> config: <path> must be a finite number (got nan)``.
    """
    for path, value in _floats(cfg, prefix):
        if not math.isfinite(value):
            raise ValueError(f"invalid {what} config: {path} must be a finite number (got {value})")


def _floats(obj: object, path: str) -> Iterator[tuple[str, float]]:
    """Every float of a config with its dotted path (ints and bools cannot be non-finite)."""
    if is_dataclass(obj) and not isinstance(obj, type):
        for f in fields(obj):
            yield from _floats(getattr(obj, f.name), f"{path}.{f.name}" if path else f.name)
    elif isinstance(obj, dict):
        for key, value in obj.items():
            yield from _floats(value, f"{path}.{key}" if path else str(key))
    elif isinstance(obj, list | tuple):
        for i, value in enumerate(obj):
            yield from _floats(value, f"{path}[{i}]")
    elif isinstance(obj, float):
        yield path, obj


@dataclass(kw_only=True)
class TableCfg:
    """A static table in every world (the arm-hand task); its top is the task's reference height."""

    enabled: bool = False
    """Add the table (the in-hand tasks have none)."""
    center: tuple[float, float] = (0.6, 0.0)
    """Centre (x, y) [m] of the table top in the world frame (the robot base is at the origin)."""
    half_size: tuple[float, float] = (0.35, 0.5)
    """Half extents (x, y) [m] of the table top."""
    height: float = 0.4
    """Height [m] of the table top above the ground."""
    thickness: float = 0.04
    """Thickness [m] of the table top (a box)."""
    friction: float = 0.8
    """Friction coefficient of the table surface."""


@dataclass(kw_only=True)
class SceneCfg:
    """What is simulated and where."""

    num_envs: int = 8
    """Number of parallel worlds."""
    objects: tuple[str, ...] = ("sphere_0.5",)
    """Catalog objects; world ``i`` holds ``objects[i % len(objects)]`` (strided layout)."""
    robot: HandSpec | None = None
    """Hand to load; ``None`` is the default 22-DoF tactile hand."""
    device: str = "cpu"
    """Simulation and tensor device (``cpu`` or ``cuda:N``)."""
    seed: int = 0
    """Seed of every random draw of the environment (resets, goals, randomization, sensor noise)."""
    table: TableCfg = field(default_factory=TableCfg)
    """Table (arm-hand task)."""


@dataclass(kw_only=True)
class SimCfg:
    """Physics stepping (MuJoCo-Warp through Newton)."""

    control_dt: float = 0.05
    """Control period [s] (20 Hz, the rate of the real hand)."""
    substeps: int = 10
    """Physics steps per control step (even, so swapped state buffers keep their identity); 200 Hz."""
    solver_iterations: int = 20
    """Newton-solver iterations of MuJoCo per physics step."""
    ls_iterations: int = 20
    """Line-search iterations per solver iteration."""
    impratio: float = 10.0
    """Frictional-to-normal impedance ratio (high values make rolling contacts less slippery)."""
    contact_gap: float = 0.005
    """Contact detection gap [m]; Newton's default of 0.1 m makes far shapes zero-force contacts."""
    use_graph: bool = True
    """Capture the control step (substeps, contact sensing, tactile kernel) as one graph."""
    ground_plane: bool = True
    """Add a ground plane (nothing rests on it in the in-hand tasks: a dropped object is detected by height)."""
    tolerance: float | None = None
    """MuJoCo solver tolerance (early exit of the Newton iterations); None: Newton's default."""
    ls_tolerance: float | None = None
    """MuJoCo line-search tolerance; None: Newton's default."""
    njmax: int | None = None
    """Constraint rows per world MuJoCo-Warp allocates; None: Newton's worst-case estimate."""
    nconmax: int | None = None
    """Contact points per world MuJoCo-Warp allocates; None: Newton's estimate."""


@dataclass(kw_only=True)
class TaxelCfg:
    """A pressure and shear grid on every fingertip pad (``TactileCfg.taxels``), laid in the pad's frame.

    The grid is flat: ``rows`` × ``cols`` taxels ``pitch`` apart, centred at ``center``, facing out along
    ``normal``, rows counted along ``row_axis``. The defaults cover the palmar cap of the default hand's pad
    spheres (pad frame at the sphere's centre, +z palmar, +x along the finger), 15 × 10.5 mm; hands made by
    ``tools/make_hand.py`` (``robots/leap16_hand``) share these axes. Contacts are projected onto the grid
    along its normal (:mod:`tacbpm_tasks.sim.taxels`).
    """

    rows: int = 10
    """Taxels along ``row_axis``."""
    cols: int = 7
    """Taxels across it (along ``normal`` × ``row_axis``)."""
    pitch: float = 1.5e-3
    """Distance [m] between neighbouring taxel centres."""
    center: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Centre [m] of the grid in the pad's frame."""
    normal: tuple[float, float, float] = (0.0, 0.0, 1.0)
    """Outward normal of the grid in the pad's frame (normalized when used)."""
    row_axis: tuple[float, float, float] = (1.0, 0.0, 0.0)
    """Direction in the pad's frame along which the row index grows (made orthogonal to ``normal``)."""
    blur: float = 1.0e-3
    """Gaussian std [m] of a point contact's footprint (the skin spreads a load over about one pitch)."""
    skin_radius: float = 9.3e-3
    """Curvature radius [m] of the pad in the Hertz footprint radius a = sqrt(skin_radius · depth): deeper
    contacts press a wider patch (std² = blur² + a²/4). 0: every footprint has the std ``blur``."""
    # the sensor model: the faults of a real array, after the pad model (all off by default)
    dead_fraction: float = 0.0
    """Share of taxels that read zero, drawn per world, pad and taxel at each reset of the world."""
    crosstalk: float = 0.0
    """Share of each taxel's reading that leaks to each of its four neighbours (<= 0.2); the leak stays on the
    grid (an edge taxel keeps what would leave it), so a pad's summed reading is conserved."""
    rise_steps: float = 0.0
    """Hysteresis: time constant [control steps] of a taxel's first-order lag while its reading grows (0: none)."""
    fall_steps: float = 0.0
    """Time constant [control steps] of the lag while its reading falls (0: none; slower than rise in most skins)."""
    saturation: float = 0.0
    """Largest reading [N] of a taxel channel: pressure in [0, saturation], shear in ±saturation (0: none)."""
    resolution: float = 0.0
    """Quantization step [N] of every channel (0: none), applied after the saturation."""

    @property
    def sensor_faults(self) -> bool:
        """Whether any of the sensor model's effects is on."""
        effects = (self.dead_fraction, self.crosstalk, self.rise_steps, self.fall_steps, self.saturation)
        return any(v > 0 for v in (*effects, self.resolution))

    def validate(self, prefix: str = "tactile.taxels") -> None:
        """Reject impossible grids with a message naming the field.

        Raises:
            ValueError: On the first invalid field.
        """
        n = math.sqrt(sum(v * v for v in self.normal))
        r = math.sqrt(sum(v * v for v in self.row_axis))
        dot = sum(a * b for a, b in zip(self.normal, self.row_axis, strict=True))
        checks = [
            (self.rows >= 1 and self.cols >= 1, "rows", "and cols must be >= 1"),
            (self.pitch > 0.0, "pitch", "must be > 0"),
            (self.blur > 0.0, "blur", "must be > 0"),
            (self.skin_radius >= 0.0, "skin_radius", "must be >= 0"),
            (n > 1e-9, "normal", "must not be zero"),
            (r > 1e-9 and n > 1e-9 and abs(dot) < 0.999 * n * r, "row_axis", "must not be zero or along normal"),
            (0.0 <= self.dead_fraction < 1.0, "dead_fraction", "must be in [0, 1)"),
            (0.0 <= self.crosstalk <= 0.2, "crosstalk", "must be in [0, 0.2]"),
            (self.rise_steps >= 0.0, "rise_steps", "must be >= 0"),
            (self.fall_steps >= 0.0, "fall_steps", "must be >= 0"),
            (self.saturation >= 0.0, "saturation", "must be >= 0"),
            (self.resolution >= 0.0, "resolution", "must be >= 0"),
        ]
        for ok, key, why in checks:
            if not ok:
                raise ValueError(f"invalid env config: {prefix}.{key} {why}")


@dataclass(kw_only=True)
class TactileCfg:
    """Tactile pad model applied to the simulated fingertip contacts."""

    smoothing: float = 0.5
    """EMA weight of the newest reading (1.0: no smoothing)."""
    threshold: float = 0.1
    """Smoothed force [N] below which a pad reports no contact (force and position zero)."""
    force_noise: float = 0.0
    """Additive force noise std [N]."""
    force_noise_rel: float = 0.0
    """Multiplicative force noise std (fraction of the reading)."""
    position_noise: float = 0.0
    """Contact-position noise std [m]."""
    dropout: float = 0.0
    """Probability per step and pad of a zero reading."""
    gain_range: tuple[float, float] = (1.0, 1.0)
    """Per-world, per-pad sensitivity factor, drawn at start-up."""
    taxels: TaxelCfg | None = None
    """A pressure and shear grid per pad (``env.tactile_taxels``, the ``student_taxels`` observation group);
    ``None``: the five magnitudes and contact points only (the paper's setting)."""


@dataclass(kw_only=True)
class ActionCfg:
    """Normalized absolute joint targets in [-1, 1], mapped to the joint limits, then smoothed."""

    ema: float = 0.6
    """EMA weight of the new target (1.0: no smoothing); u is the smoothed target sent to the servos."""
    relative_joints: tuple[str, ...] = ()
    """Joints driven by target increments instead (an arm): u += a · relative_step, within the joint limits."""
    relative_step: float = 0.05
    """Largest target increment [rad] per control step of a relative joint (a = ±1)."""


@dataclass(kw_only=True)
class ObservationCfg:
    """Observation history and noise."""

    history: int = 3
    """Frames in the student state (the paper uses 3: a 192-D state for the default hand)."""
    joint_noise: float = 0.0
    """Joint-position observation noise std [rad]."""


@dataclass(kw_only=True)
class TerminationCfg:
    """Episode ends and goal attempts: success, drop, time-outs."""

    success_tolerance: float = 0.2
    """Orientation error [rad] that counts as success (the evaluation value)."""
    continue_after_success: bool = True
    """Training: a reached goal gives its bonus, the next goal is drawn and the episode goes on (it ends on a
    drop or at ``episode_length``). Off (the evaluation setting): success ends the episode."""
    goal_timeout: int = 100
    """Control steps one goal may take (5 s at 20 Hz, the paper's Steps† cap; 0: no limit). While goals
    continue, an unreached goal is then abandoned (a failed attempt) and the next one drawn; the
    evaluation setting caps each episode (one attempt) at this length."""
    drop_height: float = 0.03
    """Object below the palm surface by this much [m] counts as dropped."""
    max_distance: float = 0.15
    """Object farther than this from the palm centre [m] counts as dropped."""
    episode_length: int = 400
    """Control steps until time-out (20 s at 20 Hz: several goals' worth while goals continue)."""


@dataclass(kw_only=True)
class CurriculumCfg:
    """Goal-angle curriculum, advanced by the success rate per attempt (one goal); shared by every method.

    Read by InHandAnyPose only; AxisRotation and GraspAnyPose ignore it. Not refused for them: the evaluation
    setting (:func:`evaluation_setting`) switches it off for every task.
    """

    enabled: bool = True
    """Off: goals uniform on SO(3) with the final tolerance (the evaluation setting)."""
    start_angle: float = 0.8
    """Initial maximum goal angle [rad] from the starting orientation."""
    max_angle: float = math.pi
    """Largest goal angle [rad]; at pi goals are uniform on SO(3)."""
    angle_step: float = 0.2
    """Increase [rad] per advancement."""
    start_tolerance: float = 0.4
    """Initial success tolerance [rad]; shrinks to the termination tolerance as the angle grows."""
    success_rate: float = 0.6
    """Success rate per attempt since the last decision that widens the goal angle by ``angle_step``."""
    retreat_rate: float = 0.0
    """Success rate per attempt below which a decision narrows the goal angle again (0: never)."""
    window: int = 200
    """Fewest finished attempts per decision."""
    attempts_per_world: float = 1.0
    """Finished attempts per world of the partition per decision (the window grows with the world count)."""
    per_object: bool = False
    """One curriculum per object of the scene (the strided teacher partitions), else one for all worlds."""


DELAYS = ("obs_delay", "tactile_delay", "taxel_delay", "action_delay")
"""The latency ranges of :class:`RandomizationCfg`, in control steps."""
MAX_DELAY = 20
"""The longest delay a range may reach [control steps] (1 s at 20 Hz)."""


@dataclass(kw_only=True)
class RandomizationCfg:
    """Domain randomization; each group is switchable. Physical properties are drawn per world at start-up."""

    object_scale: tuple[float, float] = (1.0, 1.0)
    """Object scale factor range (sizes, mass ∝ scale³)."""
    object_mass: tuple[float, float] = (1.0, 1.0)
    """Extra mass factor range."""
    object_friction: tuple[float, float] = (1.0, 1.0)
    """Object friction factor range."""
    actuator_gain: tuple[float, float] = (1.0, 1.0)
    """Servo stiffness/damping factor range (per world and joint)."""
    gravity_magnitude: tuple[float, float] = (9.81, 9.81)
    """Gravity magnitude range [m/s²]."""
    gravity_tilt: float = 0.0
    """Largest tilt [rad] of gravity away from -z."""
    push_probability: float = 0.0
    """Probability per control step and world of a push on the object."""
    push_velocity: float = 0.0
    """Largest velocity change [m/s] of a push."""
    reset_joint_noise: float = 0.02
    """Joint-position noise [rad] added to cached grasps at reset."""
    reset_object_noise: float = 0.001
    """Object-position noise [m] added to cached grasps at reset."""
    obs_delay: tuple[int, int] = (0, 0)
    """Delay [control steps] of the joint positions the policy reads (and of a task's other measured frame terms,
    e.g. the grasp task's palm pose and keypoints), drawn per world at each reset, uniform over the range with both
    ends included; ``(0, 0)``: none. The previous targets are the controller's own and never late; privileged and
    critic-only state is not delayed (:mod:`tacbpm_tasks.mdp.delays`)."""
    tactile_delay: tuple[int, int] = (0, 0)
    """Delay [control steps] of the pad forces and contact positions the policy reads, drawn like ``obs_delay``
    (tactile arrays usually lag the encoders)."""
    taxel_delay: tuple[int, int] = (0, 0)
    """Delay [control steps] of the taxel grids (``student_taxels``), drawn like ``obs_delay``."""
    action_delay: tuple[int, int] = (0, 0)
    """Delay [control steps] between the policy's action and the servo targets it sets, drawn like ``obs_delay``;
    during the first steps of an episode the hand holds its start targets."""


@dataclass(kw_only=True)
class AxisCommandCfg:
    """Command sampling of the AxisRotation task (``--env.command.*``).

    Read by AxisRotation only. InHandAnyPose and GraspAnyPose refuse values other than these defaults
    (:meth:`EnvCfg.validate`); their saved configs drop the section when loaded (:func:`upgrade_env_dict`).
    """

    switch_every: float = 0.0
    """Seconds between command switches within an episode (0: one command per episode)."""
    fixed_command: int = -1
    """Command index (0..5 = +x, -x, +y, -y, +z, -z) used by every world (evaluation rows); -1: random."""


@dataclass(kw_only=True)
class GraspCfg:
    """Grasp-to-AnyPose settings (``--env.grasp.*``). Positions are relative to the table top centre.

    Read by GraspAnyPose only. InHandAnyPose and AxisRotation refuse values other than these defaults
    (:meth:`EnvCfg.validate`); their saved configs drop the section when loaded (:func:`upgrade_env_dict`).
    """

    keypoint_offset: float = 0.05
    """Distance [m] of the three off-centre keypoints from the object origin along its axes (times the scale)."""
    goal_tolerance: float = 0.05
    """Largest object-to-goal keypoint distance [m] that counts as reaching the goal."""
    goal_low: tuple[float, float, float] = (-0.15, -0.2, 0.12)
    """Lower corner [m] of the goal workspace (x, y from the table centre, z above the table top)."""
    goal_high: tuple[float, float, float] = (0.05, 0.2, 0.35)
    """Upper corner [m] of the goal workspace."""
    goal_step: float = 0.15
    """Largest translation [m] from one goal to the next after a success (within the workspace)."""
    goal_max_angle: float = math.pi
    """Largest goal rotation [rad] away from the object's lying orientation (pi: any orientation)."""
    place_low: tuple[float, float] = (-0.12, -0.12)
    """Lower corner (x, y) [m] of the initial object placement on the table, from the table centre."""
    place_high: tuple[float, float] = (0.05, 0.12)
    """Upper corner (x, y) [m] of the initial object placement."""
    lift_height: float = 0.1
    """Height [m] above its resting height at which the lift reward saturates."""
    error_cap_cm: float = 20.0
    """Position error [cm] counted for a failed episode (and the cap of every error)."""
    error_cap_deg: float = 20.0
    """Rotation error [deg] counted for a failed episode (and the cap of every error)."""


BUILTIN_TASKS = ("InHandAnyPose", "AxisRotation", "GraspAnyPose")
"""The task ids this package registers (a user's own task may read any section)."""
TASK_SECTIONS = {"command": "AxisRotation", "grasp": "GraspAnyPose"}
"""Config sections read by one built-in task only; the other built-in tasks refuse non-default values."""


@dataclass(kw_only=True)
class RewardTermCfg:
    """One reward term with parameters: ``name: {weight: w, params: {...}}`` in YAML (``name: w``: the weight alone)."""

    weight: float
    """Factor of the term in the reward (0 disables the term)."""
    params: dict[str, float] = field(default_factory=dict)
    """Keyword arguments of the term's function (e.g. ``eps`` of ``object_rot_dist_inv``); others keep its defaults."""


@dataclass(kw_only=True)
class EnvCfg:
    """Everything that defines one environment instance."""

    task: str
    """Registered task id (see ``tacbpm_tasks.list_tasks()``)."""
    scene: SceneCfg = field(default_factory=SceneCfg)
    sim: SimCfg = field(default_factory=SimCfg)
    tactile: TactileCfg = field(default_factory=TactileCfg)
    action: ActionCfg = field(default_factory=ActionCfg)
    observation: ObservationCfg = field(default_factory=ObservationCfg)
    reward: dict[str, float | RewardTermCfg] = field(default_factory=dict)
    """Reward term name -> weight, or -> :class:`RewardTermCfg` (weight and parameters); terms and their
    parameters in ``tacbpm_tasks.mdp.rewards``, 0 disables a term."""
    termination: TerminationCfg = field(default_factory=TerminationCfg)
    curriculum: CurriculumCfg = field(default_factory=CurriculumCfg)
    randomization: RandomizationCfg = field(default_factory=RandomizationCfg)
    command: AxisCommandCfg = field(default_factory=AxisCommandCfg)
    """AxisRotation's commands (the other built-in tasks refuse non-default values)."""
    grasp: GraspCfg = field(default_factory=GraspCfg)
    """GraspAnyPose's goals, placements and errors (the other built-in tasks refuse non-default values)."""
    calibration: str | None = None
    """Calibration YAML (``tacbpm-calibrate --kind servo``): its fitted servo gains replace the hand file's."""
    use_grasp_cache: bool = True
    """Start episodes from the committed stable-grasp cache (objects/grasps/); off: from a palm drop."""

    def reward_terms(self) -> dict[str, RewardTermCfg]:
        """Every entry of :attr:`reward` as a :class:`RewardTermCfg` (a plain weight has no parameters), in order."""
        return {
            name: term if isinstance(term, RewardTermCfg) else RewardTermCfg(weight=term)
            for name, term in self.reward.items()
        }

    def validate(self) -> None:
        """Reject impossible values with a message naming the field.

        Every number must be finite (checked first: ``inf`` passes ``> 0`` and ``nan`` fails every comparison,
        so the range rules would pass nonsense or blame another field; a NaN reward weight switched its term off).

        Raises:
            ValueError: On the first invalid field.
        """
        check_finite(self, what="env")
        checks = [
            (self.scene.num_envs >= 1, "scene.num_envs", "must be >= 1"),
            (len(self.scene.objects) >= 1, "scene.objects", "needs at least one object"),
            (self.sim.control_dt > 0, "sim.control_dt", "must be > 0"),
            (self.sim.substeps >= 2 and self.sim.substeps % 2 == 0, "sim.substeps", "must be even and >= 2"),
            (self.sim.solver_iterations >= 1, "sim.solver_iterations", "must be >= 1"),
            (0.0 < self.tactile.smoothing <= 1.0, "tactile.smoothing", "must be in (0, 1]"),
            (self.tactile.threshold >= 0.0, "tactile.threshold", "must be >= 0"),
            (0.0 <= self.tactile.dropout < 1.0, "tactile.dropout", "must be in [0, 1)"),
            (0.0 < self.action.ema <= 1.0, "action.ema", "must be in (0, 1]"),
            (self.observation.history >= 1, "observation.history", "must be >= 1"),
            (self.termination.episode_length >= 1, "termination.episode_length", "must be >= 1"),
            (self.termination.success_tolerance > 0, "termination.success_tolerance", "must be > 0"),
            (
                0.0 < self.curriculum.start_angle <= self.curriculum.max_angle <= math.pi + 1e-6,
                "curriculum.start_angle",
                "needs 0 < start_angle <= max_angle <= pi",
            ),
            (self.curriculum.window >= 1, "curriculum.window", "must be >= 1"),
            (self.curriculum.attempts_per_world >= 0, "curriculum.attempts_per_world", "must be >= 0"),
            (
                0.0 <= self.curriculum.retreat_rate < self.curriculum.success_rate <= 1.0,
                "curriculum.retreat_rate",
                "needs 0 <= retreat_rate < success_rate <= 1",
            ),
            (self.termination.goal_timeout >= 0, "termination.goal_timeout", "must be >= 0"),
            (-1 <= self.command.fixed_command <= 5, "command.fixed_command", "must be -1 or a command index 0..5"),
            (self.command.switch_every >= 0, "command.switch_every", "must be >= 0"),
            (0.0 <= self.randomization.push_probability <= 1.0, "randomization.push_probability", "must be in [0, 1]"),
            (self.action.relative_step > 0, "action.relative_step", "must be > 0"),
            (self.grasp.goal_tolerance > 0, "grasp.goal_tolerance", "must be > 0"),
            (self.grasp.keypoint_offset > 0, "grasp.keypoint_offset", "must be > 0"),
            (
                all(lo <= hi for lo, hi in zip(self.grasp.goal_low, self.grasp.goal_high, strict=True)),
                "grasp.goal_low",
                "must be <= grasp.goal_high in every coordinate",
            ),
            (
                all(lo <= hi for lo, hi in zip(self.grasp.place_low, self.grasp.place_high, strict=True)),
                "grasp.place_low",
                "must be <= grasp.place_high in every coordinate",
            ),
            (all(h > 0 for h in self.scene.table.half_size), "scene.table.half_size", "must be > 0"),
        ]
        names = ("object_scale", "object_mass", "object_friction", "actuator_gain", "gravity_magnitude")
        ranges = {f"randomization.{n}": getattr(self.randomization, n) for n in names}
        ranges["tactile.gain_range"] = self.tactile.gain_range
        checks += [(0.0 < lo <= hi, key, "needs 0 < low <= high") for key, (lo, hi) in ranges.items()]
        for name in DELAYS:
            lo, hi = getattr(self.randomization, name)
            ok = all(isinstance(v, int) and not isinstance(v, bool) for v in (lo, hi)) and 0 <= lo <= hi <= MAX_DELAY
            checks.append((ok, f"randomization.{name}", f"needs whole control steps 0 <= low <= high <= {MAX_DELAY}"))
        for ok, key, why in checks:
            if not ok:
                raise ValueError(f"invalid env config: {key} {why}")
        if self.tactile.taxels is not None:
            self.tactile.taxels.validate()
        self._validate_reward()
        self._validate_task_sections()
        resolve_device(self.scene.device)

    def _validate_task_sections(self) -> None:
        """A built-in task refuses settings in another built-in task's section (:data:`TASK_SECTIONS`).

        Raises:
            ValueError: Naming the first field that differs from its default (``grasp.goal_tolerance``).
        """
        if self.task not in BUILTIN_TASKS:
            return
        for section, reader in TASK_SECTIONS.items():
            value = getattr(self, section)
            default = type(value)()
            changed = [f.name for f in fields(value) if getattr(value, f.name) != getattr(default, f.name)]
            if self.task != reader and changed:
                raise ValueError(
                    f"invalid env config: {section}.{changed[0]} is read by {reader} only ({self.task} ignores the "
                    f"{section} section: leave it at its defaults)"
                )

    def _validate_reward(self) -> None:
        """Each reward entry is a weight or a :class:`RewardTermCfg` whose parameters are numbers.

        Term and parameter names are checked where the terms are built, at env construction
        (``tacbpm_tasks.mdp.rewards.make_reward_terms``): the schema knows no reward functions.

        Raises:
            ValueError: Naming the entry (``reward.<term>``) or the parameter (``reward.<term>.params.<name>``).
        """
        for name, term in self.reward.items():
            weight = term.weight if isinstance(term, RewardTermCfg) else term
            if isinstance(weight, bool) or not isinstance(weight, int | float):
                raise ValueError(f"invalid env config: reward.{name} must be a weight or RewardTermCfg(weight, params)")
        for name, term in self.reward_terms().items():
            for key, value in term.params.items():
                if isinstance(value, bool) or not isinstance(value, int | float):
                    raise ValueError(f"invalid env config: reward.{name}.params.{key} must be a number, got {value!r}")


def evaluation_setting(cfg: EnvCfg) -> EnvCfg:
    """Turn ``cfg`` into the evaluation protocol's setting (in place; also returned).

    Goals on all of SO(3) at the final tolerance (no curriculum) and one goal per episode: success ends
    it, and where goals have a time-out (In-Hand-to-AnyPose: 100 steps) that is the episode cap.
    Training and evaluation differ only here.
    """
    cfg.curriculum.enabled = False
    cfg.termination.continue_after_success = False
    if cfg.termination.goal_timeout > 0:
        cfg.termination.episode_length = cfg.termination.goal_timeout
    return cfg


CONSECUTIVE_TOLERANCE = 0.1
"""Success tolerance [rad] of the consecutive-goals protocol (OpenAI's Dactyl, DexPBT, Isaac Lab's in-hand task)."""
CONSECUTIVE_CAP = 50
"""Goals after which a consecutive-goals episode ends as a full success (OpenAI, DexPBT)."""


def consecutive_goals_setting(
    cfg: EnvCfg, *, tolerance: float = CONSECUTIVE_TOLERANCE, cap: int = CONSECUTIVE_CAP
) -> int:
    """Turn ``cfg`` into the consecutive-goals protocol's setting (in place); returns the per-goal time-out.

    Goals on all of SO(3) (no curriculum) at ``tolerance``; a reached goal is followed by the next one in the
    same episode. The episode ends at a drop, at a goal not reached within the time-out (the protocol ends
    it: the env's own time-out would draw the next goal instead), or after ``cap`` goals (the env's episode
    is sized so its time-out never comes first).

    Raises:
        ValueError: For a task whose goals have no time-out (``termination.goal_timeout`` 0: not a reorientation
            to goals, e.g. Axis-Conditioned Rotation).
    """
    timeout = cfg.termination.goal_timeout
    if timeout <= 0:
        raise ValueError(f"the consecutive-goals protocol needs goals with a time-out; task {cfg.task} has none")
    cfg.curriculum.enabled = False
    cfg.termination.continue_after_success = True
    cfg.termination.success_tolerance = tolerance
    cfg.termination.goal_timeout = 0
    cfg.termination.episode_length = cap * timeout + 1
    return timeout


def upgrade_env_dict(data: dict) -> dict:
    """A saved environment config (plain dict) of an earlier version, in the current schema (a copy).

    Before goals continued past success, ``grasp.continue_after_success`` was the arm-hand task's switch
    and every In-Hand-to-AnyPose episode was one goal of ``termination.episode_length`` steps. A built-in
    task's saved config drops the sections of other tasks (:data:`TASK_SECTIONS`): it never read them, and
    their defaults may have changed since.
    """
    import copy

    data = copy.deepcopy(data)
    term = data.setdefault("termination", {})
    grasp = data.get("grasp", {})
    if "continue_after_success" in grasp:
        term.setdefault("continue_after_success", grasp.pop("continue_after_success"))
    if "goal_timeout" not in term:
        in_hand = data.get("task") == "InHandAnyPose"
        term["goal_timeout"] = term.get("episode_length", 100) if in_hand else 0
        term.setdefault("continue_after_success", data.get("task") == "GraspAnyPose")
    if data.get("task") in BUILTIN_TASKS:
        for section, reader in TASK_SECTIONS.items():
            if data["task"] != reader:
                data.pop(section, None)
    return data
