"""The simulated scene: hand + object per world, replicated, stepped by MuJoCo-Warp through Newton.

One :class:`Scene` owns the Newton model, solver, collision pipeline, contact sensor and tactile
buffers, and exposes torch views that share memory with the simulation arrays (no copies, no host
round-trip on GPU). Stepping follows newton's examples: :meth:`simulate` runs the substeps, contact
sensing and the tactile kernel; :meth:`capture` records that as one graph (CUDA graph on GPU, a Warp
CPU graph on CPU); :meth:`step` replays it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import newton
import numpy as np
import torch
import warp as wp
from newton.sensors import SensorContact

from tacbpm_tasks.assets.hand import HandLayout, HandSpec, add_hand
from tacbpm_tasks.assets.objects import ObjectSpec, add_object_shapes
from tacbpm_tasks.config import SimCfg, TableCfg, TactileCfg, resolve_device
from tacbpm_tasks.sim.tactile import accumulate_overflow_kernel, advance_counter_kernel, tactile_update_kernel
from tacbpm_tasks.sim.taxels import (
    TaxelContacts,
    TaxelGrid,
    taxel_clear_kernel,
    taxel_finish_kernel,
    taxel_sensor_kernel,
    taxel_splat_kernel,
)

OBJECT_LABEL = "object"
TABLE_LABEL = "table"


@dataclass(frozen=True)
class WorldLayout:
    """Per-world sizes and template-local indices of the replicated scene."""

    num_envs: int
    coords_per_world: int
    dofs_per_world: int
    bodies_per_world: int
    shapes_per_world: int
    object_body: int
    """Template-local body index of the object."""
    object_coord: int
    """Template-local coordinate index of the object's free joint (pos xyz, quat xyzw)."""
    object_dof: int
    """Template-local DOF index of the object's free joint (v_com xyz, omega xyz, world frame)."""
    object_shapes: tuple[int, ...]
    """Template-local shape indices of the object's parts (variant rows when worlds differ)."""


class Scene:
    """Replicated hand-object worlds with tactile fingertips."""

    def __init__(
        self,
        *,
        hand: HandSpec,
        objects: list[ObjectSpec],
        world_objects: np.ndarray,
        sim: SimCfg,
        tactile: TactileCfg,
        device: str,
        seed: int,
        table: TableCfg | None = None,
    ) -> None:
        """Build, finalize and prepare the solver.

        Args:
            hand: The hand to load.
            objects: Distinct objects of the scene.
            world_objects: Index into ``objects`` per world, shape (num_envs,).
            sim: Physics stepping settings.
            tactile: Tactile pad model.
            device: ``cpu`` or ``cuda:N``.
            seed: Seed of the tactile noise stream.
            table: A static table per world (``enabled``); the hand's ``avoid_contact_bodies`` then get a
                contact sensor against it.
        """
        self.device = resolve_device(device)
        self.sim_cfg = sim
        self.tactile_cfg = tactile
        self.seed = seed
        self.frame_dt = sim.control_dt
        self.sim_dt = sim.control_dt / sim.substeps
        table_shape = self._build_model(hand, objects, len(world_objects), table)
        self._build_solver(objects, world_objects)
        pad_bodies = self._build_sensors(table_shape)
        self._make_tactile_buffers(pad_bodies)
        self._make_taxel_buffers(pad_bodies)
        self.njmax = int(self.solver.mjw_data.njmax)
        """Constraint rows per world the solver allocates (``SimCfg.njmax`` or Newton's estimate)."""
        self.state_0 = self.model.state()
        self.state_1 = self.model.state()
        self.control = self.model.control()
        newton.eval_fk(self.model, self.model.joint_q, self.model.joint_qd, self.state_0)
        self._make_views(len(self.hand_layout.fingertip_bodies))
        self.articulation_world = wp.to_torch(self.model.articulation_world).long().clamp_min(0)
        """World of each articulation (for masked forward kinematics), (articulation_count,)."""
        self.graph = None

    # ------------------------------------------------------------------ construction
    def _new_builder(self) -> newton.ModelBuilder:
        """An empty builder with MuJoCo's custom attributes and the configured contact gap."""
        builder = newton.ModelBuilder()
        newton.solvers.SolverMuJoCo.register_custom_attributes(builder)
        builder.rigid_gap = self.sim_cfg.contact_gap
        return builder

    def _build_model(self, hand: HandSpec, objects: list[ObjectSpec], num_envs: int, table: TableCfg | None) -> int:
        """One world's template (hand, optional table, object or its variants), replicated and finalized.

        Sets :attr:`hand_layout`, :attr:`layout` and :attr:`model`.

        Returns:
            The template-local shape index of the table (-1 without a table).
        """
        template = self._new_builder()
        self.hand_layout: HandLayout = add_hand(template, hand)
        table_shape = -1
        if table is not None and table.enabled:
            cfg = newton.ModelBuilder.ShapeConfig(mu=table.friction)
            top = wp.transform((*table.center, table.height - 0.5 * table.thickness), wp.quat_identity())
            hx, hy = table.half_size
            table_shape = template.add_shape_box(
                -1, xform=top, hx=hx, hy=hy, hz=0.5 * table.thickness, cfg=cfg, label=TABLE_LABEL
            )
        rest_z = hand.mount_height + 0.06
        obj_body = template.add_body(xform=wp.transform((0.02, 0.0, rest_z), wp.quat_identity()), label=OBJECT_LABEL)
        shapes_before = template.shape_count
        if len(objects) == 1:
            add_object_shapes(template, obj_body, objects[0])
        else:
            variants = []
            for spec in objects:
                vb = self._new_builder()
                b = vb.add_body(label=spec.name)
                add_object_shapes(vb, b, spec)
                variants.append(vb)
            template.add_body_variants(obj_body, variants, labels=[o.name for o in objects])
        obj_joint = [j for j in range(template.joint_count) if template.joint_child[j] == obj_body]
        self.layout = WorldLayout(
            num_envs=num_envs,
            coords_per_world=template.joint_coord_count,
            dofs_per_world=template.joint_dof_count,
            bodies_per_world=template.body_count,
            shapes_per_world=template.shape_count,
            object_body=obj_body,
            object_coord=template.joint_q_start[obj_joint[0]],
            object_dof=template.joint_qd_start[obj_joint[0]],
            object_shapes=tuple(range(shapes_before, template.shape_count)),
        )
        builder = newton.ModelBuilder()
        builder.replicate(template, num_envs)
        if self.sim_cfg.ground_plane:
            builder.add_ground_plane()
        self.model = builder.finalize(device=self.device)
        return table_shape

    def _build_solver(self, objects: list[ObjectSpec], world_objects: np.ndarray) -> None:
        """MuJoCo-Warp through Newton (elliptic cones, Newton solver), its overflow bits and per-world variants."""
        sim = self.sim_cfg
        optional = {
            k: v
            for k, v in (
                ("tolerance", sim.tolerance),
                ("ls_tolerance", sim.ls_tolerance),
                ("njmax", sim.njmax),
                ("nconmax", sim.nconmax),
            )
            if v is not None
        }
        self.solver = newton.solvers.SolverMuJoCo(
            self.model,
            use_mujoco_contacts=False,
            solver="newton",
            integrator="implicitfast",
            cone="elliptic",
            impratio=sim.impratio,
            iterations=sim.solver_iterations,
            ls_iterations=sim.ls_iterations,
            **optional,
        )
        # an unconverged line search in a hard contact step is harmless here: don't print it every step
        import mujoco_warp

        opt = self.solver.mjw_model.opt
        opt.warn_overflow = int(opt.warn_overflow) & ~int(mujoco_warp.OverflowType.LS_ITERATIONS)
        bits = newton.solvers.SolverMuJoCo.OverflowBits
        self._constraint_bits = int(mujoco_warp.OverflowType.NEFC | mujoco_warp.OverflowType.NJMAX_NNZ)
        self._contact_bits = int(bits.CONTACT_PIPELINE | bits.SOLVER_NCONMAX)
        if len(objects) > 1:
            bodies = self.layout.object_body + self.layout.bodies_per_world * np.arange(len(world_objects))
            # the solver compiles one MuJoCo model from world 0's layout, so select per world afterwards
            flags = self.model.select_body_variants(
                wp.array(world_objects.astype(np.int32), dtype=wp.int32, device=self.device),
                bodies=wp.array(bodies.astype(np.int32), dtype=wp.int32, device=self.device),
            )
            self.solver.notify_model_changed(flags)

    def _build_sensors(self, table_shape: int) -> list[int]:
        """Collision pipeline, the fingertip-object contact sensor, the table sensor and the solver observables.

        Returns:
            The global body index of every pad, world-major (row = world * pads + pad).
        """
        L, num_envs = self.layout, self.layout.num_envs
        self.pipeline = newton.CollisionPipeline(self.model)
        self.contacts = self.pipeline.contacts()
        B = L.bodies_per_world
        pad_bodies = [w * B + b for w in range(num_envs) for b in self.hand_layout.fingertip_bodies]
        self.sensor = SensorContact(
            self.model,
            sensing_bodies=pad_bodies,
            counterpart_bodies=[w * B + L.object_body for w in range(num_envs)],
            request_contact_attributes=False,
        )
        kinds = set(self.sensor.solver_observable_kinds)
        self.avoid_sensor = None
        avoid = self.hand_layout.avoid_contact_bodies
        if table_shape >= 0 and avoid:
            S = L.shapes_per_world
            self.avoid_sensor = SensorContact(
                self.model,
                sensing_bodies=[w * B + b for w in range(num_envs) for b in avoid],
                counterpart_shapes=[w * S + table_shape for w in range(num_envs)],
                request_contact_attributes=False,
            )
            kinds |= set(self.avoid_sensor.solver_observable_kinds)
        kinds.add(newton.solvers.SolverMuJoCo.ObservableKind.OVERFLOW)
        self.observables = self.solver.observables(kinds=kinds, contacts=self.contacts)
        self.overflow = wp.zeros(num_envs, dtype=wp.int32, device=self.device)
        """Per-world overflow bits of every physics step since the last :meth:`take_overflow` (OR of the solver's)."""
        return pad_bodies

    def _make_tactile_buffers(self, pad_bodies: list[int]) -> None:
        """Tactile filter state and outputs, world-major (row = world * pads + pad); pad frames from the hand layout."""
        n_pad, dev = len(self.hand_layout.fingertip_bodies), self.device
        offsets = [self.hand_layout.pad_offsets[p] for _ in range(self.layout.num_envs) for p in range(n_pad)]
        n_rows = self.layout.num_envs * n_pad
        self.pad_body = wp.array(np.asarray(pad_bodies, dtype=np.int32), dtype=wp.int32, device=dev)
        self.pad_offset = wp.array(np.asarray(offsets, dtype=np.float32), dtype=wp.transform, device=dev)
        self.pad_gain = wp.ones(n_rows, dtype=float, device=dev)
        self.tactile_step = wp.zeros(1, dtype=wp.int32, device=dev)
        self.tactile_force_state = wp.zeros(n_rows, dtype=float, device=dev)
        self.tactile_pos_state = wp.zeros(n_rows, dtype=wp.vec3, device=dev)
        self.tactile_force_out = wp.zeros(n_rows, dtype=float, device=dev)
        self.tactile_pos_out = wp.zeros(n_rows, dtype=wp.vec3, device=dev)

    def _make_taxel_buffers(self, pad_bodies: list[int]) -> None:
        """The taxel grids' frames, the shape-to-pad map and their buffers (``tactile.taxels``; none without)."""
        self.taxel_raw = self.taxel_out = None
        t = self.tactile_cfg.taxels
        if t is None:
            return
        n_pad, dev = len(self.hand_layout.fingertip_bodies), self.device
        z = np.asarray(t.normal, dtype=float) / np.linalg.norm(t.normal)
        x = np.asarray(t.row_axis, dtype=float)
        x = x - (x @ z) * z
        x /= np.linalg.norm(x)
        rot = np.stack((x, np.cross(z, x), z), axis=1)
        grid = wp.transform(wp.vec3(*t.center), wp.quat_from_matrix(wp.mat33(*rot.flatten().tolist())))
        frames = [
            wp.transform(*self.hand_layout.pad_offsets[p][:3], *self.hand_layout.pad_offsets[p][3:]) * grid
            for _ in range(self.layout.num_envs)
            for p in range(n_pad)
        ]
        self.taxel_frame = wp.array(np.asarray(frames, dtype=np.float32), dtype=wp.transform, device=dev)
        """Each pad row's grid frame in its fingertip body's frame (z: the grid's normal, x: its row axis)."""
        row_of_body = {b: r for r, b in enumerate(pad_bodies)}
        shape_body = self.model.shape_body.numpy()
        rows = np.array([row_of_body.get(int(b), -1) for b in shape_body], dtype=np.int32)
        self.shape_pad_row = wp.array(rows, dtype=wp.int32, device=dev)
        """Pad row of every shape on a fingertip body, -1 for the others, (shape_count,)."""
        n_rows = self.layout.num_envs * n_pad
        self.taxel_raw = wp.zeros((n_rows, t.rows * t.cols), dtype=wp.vec3, device=dev)
        self.taxel_out = wp.zeros((n_rows, t.rows * t.cols), dtype=wp.vec3, device=dev)
        self.taxel_alive = wp.ones((n_rows, t.rows * t.cols), dtype=float, device=dev)
        """1 for a working taxel, 0 for a dead one (``TaxelCfg.dead_fraction``, drawn at each world's reset)."""
        self.taxel_lag = wp.zeros((n_rows, t.rows * t.cols), dtype=wp.vec3, device=dev)
        """The sensor's hysteresis state [N] per pad row and taxel (cleared at each world's reset)."""
        self.taxel_leaked = wp.zeros((n_rows, t.rows * t.cols), dtype=wp.vec3, device=dev)
        self._taxel_rng = torch.Generator(device=self.device).manual_seed(self.seed + 104729)
        """The dead taxels' draws (their own stream: switching them on changes no other draw)."""
        self._make_taxel_structs()

    def _make_taxel_structs(self) -> None:
        """The taxel kernels' structs over the scene's arrays, built once.

        The arrays stay put, and the config's values are read here once, as the captured graph holds them anyway.
        """
        c, t = self.contacts, self.tactile_cfg.taxels
        self.taxel_contacts = TaxelContacts()
        """The contacts the splat kernel reads: Newton's, the solver's forces on them and the pads' sensor sums."""
        hit = self.taxel_contacts
        hit.count, hit.normal, hit.force = c.rigid_contact_count, c.rigid_contact_normal, self.observables.contact_f
        hit.shape0, hit.shape1 = c.rigid_contact_shape0, c.rigid_contact_shape1
        hit.point0, hit.point1 = c.rigid_contact_point0, c.rigid_contact_point1
        hit.offset0, hit.offset1 = c.rigid_contact_offset0, c.rigid_contact_offset1
        hit.pad_force, hit.pad_friction = self.sensor.force_matrix, self.sensor.force_matrix_friction
        self.taxel_grid = TaxelGrid()
        """The taxel grids, the shapes on each pad and the pad model they report through (``tactile.taxels``)."""
        grid, pad = self.taxel_grid, self.tactile_cfg
        grid.rows, grid.cols, grid.pitch, grid.blur, grid.skin_radius = t.rows, t.cols, t.pitch, t.blur, t.skin_radius
        grid.pad_body, grid.frame = self.pad_body, self.taxel_frame
        grid.shape_body, grid.shape_pad_row = self.model.shape_body, self.shape_pad_row
        grid.pads_per_world = len(self.hand_layout.fingertip_bodies)
        grid.bodies_per_world, grid.object_body = self.layout.bodies_per_world, self.layout.object_body
        grid.gain, grid.step, grid.seed = self.pad_gain, self.tactile_step, self.seed
        grid.force_noise, grid.force_noise_rel, grid.dropout = pad.force_noise, pad.force_noise_rel, pad.dropout
        lag_weight = lambda steps: 1.0 - math.exp(-1.0 / steps) if steps > 0 else 1.0  # noqa: E731
        grid.crosstalk, grid.rise, grid.fall = t.crosstalk, lag_weight(t.rise_steps), lag_weight(t.fall_steps)
        grid.saturation, grid.resolution = t.saturation, t.resolution
        grid.alive, grid.lag, grid.leaked = self.taxel_alive, self.taxel_lag, self.taxel_leaked

    # ------------------------------------------------------------------ torch views
    def _make_views(self, n_pad: int) -> None:
        N, L = self.layout.num_envs, self.layout
        self.joint_q = wp.to_torch(self.state_0.joint_q).view(N, L.coords_per_world)
        """Joint coordinates, shape (num_envs, coords_per_world); shares memory with the state."""
        self.joint_qd = wp.to_torch(self.state_0.joint_qd).view(N, L.dofs_per_world)
        """Joint velocities, shape (num_envs, dofs_per_world)."""
        self.body_q = wp.to_torch(self.state_0.body_q).view(N, L.bodies_per_world, 7)
        """Body poses (pos xyz, quat xyzw) [m], world frame, shape (num_envs, bodies_per_world, 7)."""
        self.body_qd = wp.to_torch(self.state_0.body_qd).view(N, L.bodies_per_world, 6)
        """Body twists (v_com, omega) [m/s, rad/s], world frame, shape (num_envs, bodies_per_world, 6)."""
        self.joint_target_q = wp.to_torch(self.control.joint_target_q).view(N, L.coords_per_world)
        """Servo position targets, coordinate layout, shape (num_envs, coords_per_world)."""
        self._overflow = wp.to_torch(self.overflow)
        self.tactile_force = wp.to_torch(self.tactile_force_out).view(N, n_pad)
        """Reported pad forces [N], shape (num_envs, 5)."""
        self.tactile_position = wp.to_torch(self.tactile_pos_out).view(N, n_pad, 3)
        """Reported contact positions [m] in each pad's frame, shape (num_envs, 5, 3)."""
        self.tactile_state_force = wp.to_torch(self.tactile_force_state).view(N, n_pad)
        self.tactile_state_position = wp.to_torch(self.tactile_pos_state).view(N, n_pad, 3)
        self.pad_gains = wp.to_torch(self.pad_gain).view(N, n_pad)
        self.tactile_taxels = None
        """Reported taxel grids (pressure, shear along the rows, shear across) [N] in each pad's grid frame,
        shape (num_envs, 5, rows, cols, 3); ``None`` without ``tactile.taxels``."""
        self.taxel_clean = None
        """The grids before gain, noise and dead-band [N], same shape; ``None`` without ``tactile.taxels``."""
        if self.taxel_out is not None:
            t = self.tactile_cfg.taxels
            self.tactile_taxels = wp.to_torch(self.taxel_out).view(N, n_pad, t.rows, t.cols, 3)
            self.taxel_clean = wp.to_torch(self.taxel_raw).view(N, n_pad, t.rows, t.cols, 3)
        """Per-pad sensitivity, shape (num_envs, 5); written by the randomization."""
        self.raw_pad_force = wp.to_torch(self.sensor.force_matrix).view(N, n_pad, -1, 3)[:, :, 0]
        """Net contact force [N] on each fingertip body from the object, world frame, shape (num_envs, 5, 3)."""
        self.table_contact_force = None
        """Net contact force [N] from the table on each ``avoid_contact_bodies`` body, world frame,
        shape (num_envs, n_avoid, 3); ``None`` without a table."""
        if self.avoid_sensor is not None:
            n_avoid = len(self.hand_layout.avoid_contact_bodies)
            self.table_contact_force = wp.to_torch(self.avoid_sensor.force_matrix).view(N, n_avoid, -1, 3)[:, :, 0]

    # ------------------------------------------------------------------ stepping
    def simulate(self) -> None:
        """One control period: substeps of collide + MuJoCo step, then contact sensing and the tactile kernel."""
        self.simulate_physics()
        self.simulate_sensing()

    def simulate_physics(self) -> None:
        """The substeps alone (collision detection and MuJoCo steps): the bare-physics part of :meth:`simulate`."""
        for _ in range(self.sim_cfg.substeps):
            self.pipeline.collide(self.state_0, self.contacts)
            self.solver.step(
                self.state_0, self.state_1, self.control, self.contacts, self.sim_dt, observables=self.observables
            )
            # the solver's bitmask holds its latest step only: keep every substep's
            wp.launch(
                accumulate_overflow_kernel,
                dim=self.overflow.shape[0],
                inputs=[self.observables.overflow],
                outputs=[self.overflow],
                device=self.device,
            )
            self.state_0, self.state_1 = self.state_1, self.state_0

    def simulate_sensing(self) -> None:
        """Contact sensor update and the tactile kernel for the current state."""
        t = self.tactile_cfg
        self.sensor.update(self.state_0, self.contacts, observables=self.observables)
        if self.avoid_sensor is not None:
            self.avoid_sensor.update(self.state_0, self.contacts, observables=self.observables)
        wp.launch(
            tactile_update_kernel,
            dim=self.tactile_force_out.shape[0],
            inputs=[
                self.sensor.force_matrix,
                self.sensor.force_matrix_friction,
                self.sensor.position_matrix,
                self.state_0.body_q,
                self.pad_body,
                self.pad_offset,
                self.pad_gain,
                self.tactile_step,
                t.smoothing,
                t.threshold,
                t.force_noise,
                t.force_noise_rel,
                t.position_noise,
                t.dropout,
                self.seed,
            ],
            outputs=[self.tactile_force_state, self.tactile_pos_state, self.tactile_force_out, self.tactile_pos_out],
            device=self.device,
        )
        if self.taxel_out is not None:
            self.simulate_taxels()
        wp.launch(advance_counter_kernel, dim=1, inputs=[self.tactile_step], device=self.device)

    def simulate_taxels(self) -> None:
        """The taxel grids from the current contacts (after the pad kernel, before the step counter advances)."""
        c, dev = self.contacts, self.device
        wp.launch(taxel_clear_kernel, dim=self.taxel_raw.shape, outputs=[self.taxel_raw], device=dev)
        wp.launch(
            taxel_splat_kernel,
            dim=c.rigid_contact_max,
            inputs=[self.taxel_contacts, self.taxel_grid, self.state_0.body_q],
            outputs=[self.taxel_raw],
            device=dev,
        )
        wp.launch(
            taxel_finish_kernel,
            dim=self.taxel_out.shape[0],
            inputs=[self.taxel_raw, self.tactile_force_out, self.taxel_grid],
            outputs=[self.taxel_out],
            device=dev,
        )
        if self.tactile_cfg.taxels.sensor_faults:
            self.taxel_sensor()

    def taxel_sensor(self) -> None:
        """The sensor model on the reported grids, in place (``TaxelCfg``'s faults; :func:`taxel_sensor_kernel`)."""
        wp.launch(
            taxel_sensor_kernel,
            dim=self.taxel_out.shape[0],
            inputs=[self.tactile_force_out, self.taxel_grid],
            outputs=[self.taxel_out],
            device=self.device,
        )

    def capture(self) -> None:
        """Record :meth:`simulate` as a graph (after one eager call has compiled every kernel)."""
        self.graph = self.record(self.simulate)
        self._overflow.zero_()  # what the recording passes met is not an env step's

    def record(self, fn: object) -> object:
        """Run ``fn`` once eagerly (compiling its kernels), then capture it as a graph and return the graph."""
        fn()
        with wp.ScopedCapture(device=self.device) as capture:
            fn()
        return capture.graph

    def take_overflow(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Worlds whose physics overflowed a buffer in some substep since the last call; clears.

        Returns:
            (constraints, contacts), each (num_envs,) bool. Constraints: MuJoCo-Warp dropped the rows past
            ``njmax`` (or Jacobian entries past ``njmax_nnz``) of that world. Contacts: the scene's contacts
            outgrew Newton's collision buffer (``rigid_contact_max``) or MuJoCo-Warp's (``nconmax`` per world);
            both buffers are shared by all worlds, so every world of such a step is flagged (which world lost
            contacts is not known). Either way contacts were missing from the physics.
        """
        constraints = (self._overflow & self._constraint_bits) != 0
        contacts = (self._overflow & self._contact_bits) != 0
        self._overflow.zero_()
        return constraints, contacts

    def step(self) -> None:
        """Advance one control period (graph replay when captured)."""
        if self.graph is not None:
            wp.capture_launch(self.graph)
        else:
            self.simulate()

    # ------------------------------------------------------------------ resets
    def reset_worlds(self, env_mask: torch.Tensor) -> None:
        """Make joint_q/joint_qd just written for the masked worlds take effect.

        Clears MuJoCo's warm-start and applied-force buffers of those worlds, recomputes their body
        poses by forward kinematics and clears their tactile filter state; other worlds are untouched.

        Args:
            env_mask: Bool tensor, shape (num_envs,).
        """
        mask = torch.cat([env_mask, env_mask.new_zeros(1)]).to(torch.bool)
        world_mask = wp.from_torch(mask.contiguous(), dtype=wp.bool)
        self.solver.reset(self.state_0, world_mask=world_mask, flags=0)
        art_mask = wp.from_torch(env_mask[self.articulation_world].contiguous(), dtype=wp.bool)
        newton.eval_fk(self.model, self.state_0.joint_q, self.state_0.joint_qd, self.state_0, mask=art_mask)
        m = env_mask[:, None]
        self.tactile_state_force.masked_fill_(m, 0.0)
        self.tactile_state_position.masked_fill_(m[..., None], 0.0)
        self.tactile_force.masked_fill_(m, 0.0)
        self.tactile_position.masked_fill_(m[..., None], 0.0)
        if self.tactile_taxels is not None:
            self.tactile_taxels.masked_fill_(m[..., None, None, None], 0.0)
            self._reset_taxel_sensor(env_mask)

    def _reset_taxel_sensor(self, env_mask: torch.Tensor) -> None:
        """A new dead-taxel mask and a cleared lag for the masked worlds (fixed shapes, no host read)."""
        t = self.tactile_cfg.taxels
        if not t.sensor_faults:
            return  # no mask, no lag: a reset costs the step nothing
        rows = env_mask.repeat_interleave(len(self.hand_layout.fingertip_bodies))[:, None]  # (pad rows, 1)
        wp.to_torch(self.taxel_lag).masked_fill_(rows[..., None], 0.0)
        if t.dead_fraction > 0.0:
            alive = wp.to_torch(self.taxel_alive)
            draw = torch.rand(alive.shape, generator=self._taxel_rng, device=self.device) >= t.dead_fraction
            alive.copy_(torch.where(rows, draw.float(), alive))

    def notify(self, flags: int) -> None:
        """Tell the solver that model properties changed (start-up randomization)."""
        self.solver.notify_model_changed(flags)
