"""Live 3-D view of an environment in the browser, built on Newton's ``ViewerViser``.

Shows the visible worlds (one, or a grid of a few) with the hand, the object, the goal orientation as a
translucent ghost above the object, and each fingertip's contact force as an arrow at its contact point
(length ∝ force). The side panel has Newton's pause/step/reset plus our controls: world selection, the
policy source (trained / zero / random), the axis command (AxisRotation) and live plots of the success
rate and the five pad forces. Transforms are updated each control step from the simulation state; shape
meshes are uploaded once.
"""

from __future__ import annotations

import newton
import numpy as np
import torch
import warp as wp

from tacbpm_tasks.envs.base import TactileHandEnv

POLICY_MODES = ("trained", "hold", "zero", "random")
"""Action sources: the loaded policy, the current servo targets held, zero actions, uniform random actions."""
GHOST_OFFSET = (0.0, 0.0, 0.13)
"""Where the goal ghost is drawn relative to the object [m] (beside it, so both stay visible)."""
FORCE_SCALE = 0.03
"""Arrow length per newton of pad force [m/N]."""
PAD_NAMES = ("thumb", "index", "middle", "ring", "little")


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
        self._show_worlds()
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

    def _gui(self, ui: object) -> None:
        changed, world = ui.slider_int("world", self.world, 0, self.env.num_envs - 1)
        if changed:
            self.world = int(world)
            self._show_worlds()
        ui.text(f"object: {self.env.object_specs[int(self.env.world_object[self.world])].name}")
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
        self._draw_contacts(worlds, offsets)
        forces = env.scene.tactile_force[self.world].cpu().numpy()
        for name, f in zip(PAD_NAMES, forces, strict=False):
            v.log_scalar(f"tactile/{name} [N]", float(f))
        if success_rate is not None:
            v.log_scalar("success rate", float(success_rate))
        v.end_frame()

    def _draw_goals(self, worlds: list[int], offsets: np.ndarray | None) -> None:
        env = self.env
        if getattr(env, "goal_quat", None) is None:
            return
        from tacbpm_tasks.mdp.quat import quat_mul, quat_rotate

        goal_pos = getattr(env, "goal_pos", None)  # Grasp-to-AnyPose: a goal pose above the table
        for w in worlds:
            if goal_pos is not None:
                base = (env.table_origin + goal_pos[w]).cpu()
                goal = env.goal_quat[w].cpu()
            else:  # in-hand: the goal orientation (palm frame), drawn beside the object
                base = env.scene.body_q[w, env.obj_body, :3].cpu() + torch.tensor(GHOST_OFFSET)
                goal = quat_mul(env.palm_quat[w].cpu(), env.goal_quat[w].cpu())
            if offsets is not None:
                base = base + torch.as_tensor(offsets[w], dtype=torch.float32)
            for i, (geo, scale, local, src) in enumerate(self._ghost_parts[int(env.world_object[w])]):
                p = base + quat_rotate(goal, torch.tensor(local[:3], dtype=torch.float32))
                q = quat_mul(goal, torch.tensor(local[3:], dtype=torch.float32))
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
        shown = sc.tactile_force.cpu().numpy() > 0
        starts, ends = [], []
        for w in worlds:
            off = offsets[w] if offsets is not None else np.zeros(3)
            for p in range(n_pad):
                if shown[w, p]:
                    start = points[w, p] + off
                    starts.append(start)
                    ends.append(start - FORCE_SCALE * force[w, p])  # the force the pad applies to the object
        if starts:
            self.viewer.log_arrows(
                "/contacts",
                wp.array(np.asarray(starts, dtype=np.float32), dtype=wp.vec3),
                wp.array(np.asarray(ends, dtype=np.float32), dtype=wp.vec3),
                (1.0, 0.3, 0.1),
                width=0.005,
            )
        else:
            self.viewer.log_arrows("/contacts", None, None, (1.0, 0.3, 0.1), hidden=True)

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
