"""Live 3-D view of an environment in the browser, built on Newton's ``ViewerViser``.

Shows the visible worlds (one, or a grid of a few) with the hand, the object, the goal orientation as a
translucent ghost above the object, axis triads (x red, y green, z blue) on the object and on the goal so
both orientations can be seen (spheres included), and each fingertip's contact force as an arrow at its
contact point, its length logarithmic in the force (``tacbpm_tasks.video.contact_arrow_length``, stated in
the panel). The side panel has Newton's pause/step/reset, our controls (world selection, the policy source,
the axis command) and the selected world's numbers: rotation error, goal angle, step, successes,
time-outs and drops (the keypoint error for Grasp-to-AnyPose, the command for AxisRotation); live plots of
the success rate and the five pad forces; with taxel grids on, the selected world's five grids in the image
panel (pressure heat maps with each pad's shear arrow, :func:`tacbpm_tasks.taxel_image.taxel_panel`).
Newton's toggles that do not apply here (cloth, springs, particles, ...) are hidden. Transforms are updated
each control step; shape meshes are uploaded once.
"""

from __future__ import annotations

import warnings

import newton
import numpy as np
import torch
import warp as wp

from tacbpm_tasks.envs.base import TactileHandEnv
from tacbpm_tasks.taxel_image import taxel_panel
from tacbpm_tasks.video import (
    ARROW_PER_LOG_N,
    CONTACT_RGBA,
    TRIAD_COLORS,
    contact_arrow_length,
    ghost_offset,
    status_lines,
)

POLICY_MODES = ("trained", "hold", "zero", "random")
"""Action sources: the loaded policy, the current servo targets held, zero actions, uniform random actions."""
PAD_NAMES = ("thumb", "index", "middle", "ring", "little")
TRIAD_LINE_WIDTH = 0.04
"""Line width of the triads in Newton's viser units (100 × width = pixels on screen)."""
CONTACT_LINE_WIDTH = 0.05
"""Line width of the contact arrows (as ``TRIAD_LINE_WIDTH``)."""
HIDDEN_TOGGLES = (
    "wireframe",
    "show_contact_disks",
    "show_com",
    "show_particles",
    "show_springs",
    "show_triangles",
    "show_inertia_boxes",
)
"""Newton's visualization toggles that show nothing in these scenes (hidden from the panel)."""


def show_the_hand(scene: object) -> int:
    """Mark the hand's shapes visible where its file marks none of them so (returns how many were marked).

    Newton draws the shapes flagged ``VISIBLE``: an MJCF hand's visual geoms, or its geoms in MuJoCo's groups 0-2.
    A hand whose file keeps every geom in group 3 or 4 (collision only, a common convention) would be invisible in
    the viewer; its collision shapes are drawn instead. The flag only draws: the physics is unchanged.
    """
    model, layout = scene.model, scene.layout
    flags, bodies = model.shape_flags.numpy(), model.shape_body.numpy()
    objects = {w * layout.shapes_per_world + s for w in range(layout.num_envs) for s in layout.object_shapes}
    hand = [i for i in range(len(flags)) if bodies[i] >= 0 and i not in objects]
    visible = int(newton.ShapeFlags.VISIBLE)
    if not hand or any(int(flags[i]) & visible for i in hand):
        return 0
    flags[hand] |= visible
    model.shape_flags.assign(flags)
    return len(hand)


class PlayViewer:
    """Viser viewer of a :class:`TactileHandEnv`."""

    def __init__(
        self,
        env: TactileHandEnv,
        *,
        host: str = "127.0.0.1",
        port: int = 8080,
        worlds: int = 1,
        verbose: bool = True,
        has_policy: bool = True,
    ) -> None:
        """Start the web server and upload the scene.

        Args:
            env: The environment to show.
            host: Interface the server binds to.
            port: Port of the server.
            worlds: How many worlds to show side by side (from the selected one on).
            verbose: Print the URL.
            has_policy: Whether a trained policy is loaded (else the policy mode starts at ``zero``).
        """
        from newton.viewer import ViewerViser

        self.env = env
        self.viewer = ViewerViser(host=host, port=port, verbose=verbose, label="tacbpm-play")
        if show_the_hand(env.scene):
            warnings.warn(
                "the hand file marks none of its shapes visible (visual meshes, or geoms in MuJoCo's groups 0-2): "
                "the viewer draws its collision shapes",
                stacklevel=2,
            )
        self.viewer.set_model(env.scene.model)
        table = env.cfg.scene.table
        self.viewer.set_world_offsets((1.6, 1.6, 0.0) if table.enabled else (0.35, 0.35, 0.0))
        self.num_visible = max(1, min(worlds, env.num_envs))
        self.world = 0
        """First visible world (the one the GUI acts on)."""
        self.policy_mode = "trained" if has_policy else "hold"
        self.reset_requested = False
        self.command: int | None = None
        self._successes: list[float] = []
        self.counts = [{"success": 0, "time_out": 0, "drop": 0} for _ in range(env.num_envs)]
        """Episode outcomes per world (``record_outcome``), shown in the panel."""
        self._show_worlds()
        for name in HIDDEN_TOGGLES:
            handle = getattr(self.viewer, "_viewer_option_handles", {}).get(name)
            if handle is not None:
                handle.visible = False
        if table.enabled:  # the arm-hand scene: look at the table from the front left
            c = (*table.center, table.height)
            self.viewer.set_camera(wp.vec3(c[0] + 0.9, c[1] - 0.9, c[2] + 0.7), pitch=-30.0, yaw=135.0)
        else:
            palm = env.palm_pos[0].cpu().numpy()
            self.viewer.set_camera(wp.vec3(palm[0] + 0.32, palm[1] - 0.32, palm[2] + 0.28), pitch=-30.0, yaw=135.0)
        self.viewer.register_ui_callback(self._gui)
        self.viewer.set_reset_callback(self._request_reset)
        self._ghost_parts = self._object_parts()

    @property
    def url(self) -> str:
        """Address of the page."""
        return self.viewer.url

    def _show_worlds(self) -> None:
        self.viewer.set_visible_worlds(list(range(self.world, min(self.world + self.num_visible, self.env.num_envs))))

    def _request_reset(self) -> None:
        self.reset_requested = True

    def record_outcome(self, world: int, kind: str) -> None:
        """Count an episode's end of ``world``: ``success``, ``time_out`` or ``drop``."""
        self.counts[world][kind] += 1

    def _gui(self, ui: object) -> None:
        changed, world = ui.slider_int("world", self.world, 0, self.env.num_envs - 1)
        if changed:
            self.world = int(world)
            self._show_worlds()
        for line in status_lines(self.env, self.world, self.counts[self.world]):
            ui.text(line)
        ui.text(f"contact arrows: {100 * ARROW_PER_LOG_N:.0f} cm x ln(1 + F / 1 N)")
        ui.separator()
        for mode in POLICY_MODES:
            if ui.radio_button(f"policy: {mode}", self.policy_mode == mode):
                self.policy_mode = mode
        if ui.button("reset selected world"):
            self.reset_requested = True
        if hasattr(self.env, "command_axis"):
            from tacbpm_tasks.names import AXIS_COMMANDS

            ui.separator()
            for k, name in enumerate(AXIS_COMMANDS):
                if ui.radio_button(f"command {name}", int(self.env.command[self.world]) == k):
                    self.command = k

    # ------------------------------------------------------------------ per-step drawing
    def _object_parts(self) -> list[list[tuple[int, tuple, tuple, object]]]:
        """Per catalog object: (geo type, scale, local pose, mesh) of each part, for the ghost."""
        model = self.env.scene.model
        types, scales = model.shape_type.numpy(), model.shape_scale.numpy()
        xforms = model.shape_transform.numpy()
        per_world = self.env.scene.layout.shapes_per_world
        out = []
        for k in range(len(self.env.object_specs)):
            world = int((self.env.world_object == k).nonzero()[0, 0])
            parts = []
            for s in self.env.scene.layout.object_shapes:
                g = world * per_world + s
                if int(model.shape_flags.numpy()[g]) & int(newton.ShapeFlags.VISIBLE) == 0:
                    continue
                src = model.shape_source[g] if int(types[g]) == int(newton.GeoType.MESH) else None
                parts.append((int(types[g]), tuple(scales[g]), tuple(xforms[g]), src))
            out.append(parts)
        return out

    def render(self, sim_time: float, success_rate: float | None = None) -> None:
        """Draw the current state, the goal ghosts and the contact arrows, and update the plots."""
        v, env = self.viewer, self.env
        v.begin_frame(sim_time)
        v.log_state(env.scene.state_0)
        worlds = list(range(self.world, min(self.world + self.num_visible, env.num_envs)))
        offsets = v.world_offsets.numpy() if getattr(v, "world_offsets", None) is not None else None
        self._draw_goals(worlds, offsets)
        self._draw_triads(worlds, offsets)
        self._draw_contacts(worlds, offsets)
        forces = env.scene.tactile_force[self.world].cpu().numpy()
        for name, f in zip(PAD_NAMES, forces, strict=False):
            v.log_scalar(f"tactile/{name} [N]", float(f))
        if success_rate is not None:
            v.log_scalar("success rate", float(success_rate))
        if env.tactile_taxels is not None:
            grids = env.tactile_taxels[self.world].cpu().numpy()
            v.log_image(f"taxels (world {self.world})", taxel_panel(grids, cell=8))
        v.end_frame()

    def _goal_frames(self, worlds: list[int]) -> list[tuple[torch.Tensor, torch.Tensor] | None]:
        """Per world, where its goal is drawn: (position [m], orientation (x, y, z, w)), world frame."""
        env = self.env
        if getattr(env, "goal_quat", None) is None:
            return [None for _ in worlds]
        from tacbpm_tasks.mdp.quat import quat_mul

        goal_pos = getattr(env, "goal_pos", None)  # Grasp-to-AnyPose: a goal pose above the table
        out = []
        for w in worlds:
            if goal_pos is not None:
                out.append(((env.table_origin + goal_pos[w]).cpu(), env.goal_quat[w].cpu()))
            else:  # in-hand: the goal orientation (palm frame), drawn beside the object
                lift = torch.as_tensor(
                    ghost_offset(float(env.object_longest_side[w])), dtype=torch.float32, device="cpu"
                )
                base = env.scene.body_q[w, env.obj_body, :3].cpu() + lift
                out.append((base, quat_mul(env.palm_quat[w].cpu(), env.goal_quat[w].cpu())))
        return out

    def _draw_triads(self, worlds: list[int], offsets: np.ndarray | None) -> None:
        """x, y, z axes of the object and of its goal, in the colours of ``TRIAD_COLORS``."""
        from tacbpm_tasks.mdp.quat import quat_rotate

        env = self.env
        frames = []
        for w, goal in zip(worlds, self._goal_frames(worlds), strict=True):
            obj = env.scene.body_q[w, env.obj_body].cpu()
            length = 0.5 * float(env.object_longest_side[w]) + 0.05  # out of the (opaque) object
            off = (
                torch.as_tensor(offsets[w], dtype=torch.float32, device="cpu")
                if offsets is not None
                else torch.zeros(3, device="cpu")
            )
            frames.append((obj[:3] + off, obj[3:], length))
            if goal is not None:
                frames.append((goal[0] + off, goal[1], length))
        for axis, color in enumerate(TRIAD_COLORS):
            unit = torch.zeros(3, device="cpu")
            unit[axis] = 1.0
            starts = np.asarray([p.tolist() for p, _, _ in frames], dtype=np.float32)
            ends = np.asarray([(p + quat_rotate(q, unit) * n).tolist() for p, q, n in frames], dtype=np.float32)
            self.viewer.log_arrows(
                f"/triad/{'xyz'[axis]}",
                wp.array(starts, dtype=wp.vec3),
                wp.array(ends, dtype=wp.vec3),
                tuple(color[:3]),
                width=TRIAD_LINE_WIDTH,
            )

    def _draw_goals(self, worlds: list[int], offsets: np.ndarray | None) -> None:
        env = self.env
        from tacbpm_tasks.mdp.quat import quat_mul, quat_rotate

        for w, frame in zip(worlds, self._goal_frames(worlds), strict=True):
            if frame is None:
                continue
            base, goal = frame
            if offsets is not None:
                base = base + torch.as_tensor(offsets[w], dtype=torch.float32, device="cpu")
            for i, (geo, scale, local, src) in enumerate(self._ghost_parts[int(env.world_object[w])]):
                p = base + quat_rotate(goal, torch.tensor(local[:3], dtype=torch.float32, device="cpu"))
                q = quat_mul(goal, torch.tensor(local[3:], dtype=torch.float32, device="cpu"))
                xform = wp.array([wp.transform(wp.vec3(*p.tolist()), wp.quat(*q.tolist()))], dtype=wp.transform)
                self.viewer.log_shapes(
                    f"/goal/w{w}/part{i}",
                    geo,
                    scale,
                    xform,
                    colors=wp.array([wp.vec3(0.2, 0.85, 0.35)], dtype=wp.vec3),
                    geo_src=src,
                    opacities=wp.array([0.45], dtype=wp.float32),
                )

    def _draw_contacts(self, worlds: list[int], offsets: np.ndarray | None) -> None:
        sc = self.env.scene
        n_pad = self.env.num_pads
        points = sc.sensor.position_matrix.numpy().reshape(self.env.num_envs, n_pad, -1, 3)[:, :, 0]
        force = sc.raw_pad_force.cpu().numpy()
        reported = sc.tactile_force.cpu().numpy()
        starts, ends = [], []
        for w in worlds:
            off = offsets[w] if offsets is not None else np.zeros(3)
            for p in range(n_pad):
                if reported[w, p] > 0:  # the pad reports contact: its point is valid
                    start = points[w, p] + off
                    direction = -force[w, p] / max(float(np.linalg.norm(force[w, p])), 1e-9)  # force on the object
                    starts.append(start)
                    ends.append(start + direction * contact_arrow_length(float(reported[w, p])))
        if starts:
            self.viewer.log_arrows(
                "/contacts",
                wp.array(np.asarray(starts, dtype=np.float32), dtype=wp.vec3),
                wp.array(np.asarray(ends, dtype=np.float32), dtype=wp.vec3),
                tuple(CONTACT_RGBA[:3]),
                width=CONTACT_LINE_WIDTH,
            )
        else:
            self.viewer.log_arrows("/contacts", None, None, tuple(CONTACT_RGBA[:3]), hidden=True)

    def show_joint_q(self, joint_q: np.ndarray, sim_time: float) -> None:
        """Replay: set every world's joint coordinates, recompute body poses and draw."""
        sc = self.env.scene
        sc.joint_q[:] = torch.as_tensor(joint_q, dtype=sc.joint_q.dtype, device=sc.joint_q.device)
        newton.eval_fk(sc.model, sc.state_0.joint_q, sc.state_0.joint_qd, sc.state_0)
        self.env._update_kinematics()
        self.viewer.begin_frame(sim_time)
        self.viewer.log_state(sc.state_0)
        self.viewer.end_frame()

    def is_running(self) -> bool:
        """False once the viewer was closed."""
        return self.viewer.is_running()

    def should_step(self) -> bool:
        """False while paused (unless a single step was requested)."""
        return self.viewer.should_step()

    def close(self) -> None:
        """Stop the server."""
        self.viewer.close()
