"""Offscreen frames and videos of an environment: MuJoCo's renderer on the simulated scene itself.

Newton's MuJoCo solver compiles the scene into a MuJoCo model (``env.scene.solver.mj_model``: the hand, the
object, the ground); :class:`VideoRenderer` poses it from a world's joint coordinates and draws, on top:

- axis triads (x red, y green, z blue) on the object and on the goal, so both orientations can be seen on
  any object, spheres included; the goal as a translucent copy of the object beside it (in-hand), or at the
  goal pose (Grasp-to-AnyPose); the commanded axis as an arrow (AxisRotation);
- the force each pad applies to the object as an arrow at its contact point, its length growing with the
  logarithm of the force (``ARROW_PER_LOG_N``, stated in the overlay), only where the pad reports contact;
- per-pad force bars and text lines (the caller's, e.g. the rotation error and the success counts);
- with taxel grids on (``tactile.taxels``), the five grids beside each world: pressure heat maps with the pads'
  shear arrows (:func:`tacbpm_tasks.taxel_image.taxel_panel`).

The camera looks down at the object, close enough that the hand fills the view (``IN_HAND_DISTANCE``); the
in-hand goal ghost sits just beside the object, to its right on screen (at the same depth, so both are the
same size). ``hand_alpha`` < 1 makes the hand translucent, so an object held inside the fingers stays visible.

Rendering needs an OpenGL context: set ``MUJOCO_GL=egl`` before anything imports ``mujoco`` (``tacbpm-play
--video`` does); EGL runs on NVIDIA GPUs and, through Mesa's software renderer, on CPU machines.
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from tacbpm_tasks.envs.base import TactileHandEnv

TRIAD_COLORS = ((0.95, 0.15, 0.15, 1.0), (0.1, 0.8, 0.2, 1.0), (0.2, 0.4, 1.0, 1.0))
"""Colours of the x, y and z axes of the object and goal triads (RGBA)."""
GOAL_RGBA = (0.2, 0.85, 0.35, 0.35)
"""The goal ghost's colour (translucent green)."""
HAND_RGBA = (0.6, 0.6, 0.62, 1.0)
"""Colour of a hand geom its file draws fully transparent (a collision geom meant to be hidden)."""
CONTACT_RGBA = (1.0, 0.45, 0.05, 1.0)
"""Colour of the contact-force arrows."""
OBJECT_ALPHA = 0.4
"""Opacity of the object (its triad stays visible inside it)."""
GHOST_GAP = 0.02
"""Gap [m] between the object and its in-hand goal ghost (centres a longest side + the gap apart)."""
IN_HAND_DISTANCE = 0.26
"""Camera distance [m] to the point between the object and its ghost (in-hand tasks)."""
CAMERA_AZIMUTH, CAMERA_ELEVATION = 135.0, -40.0
"""Camera azimuth and elevation [deg] (looking down onto the palm and the fingers)."""
ARROW_PER_LOG_N = 0.02
"""Contact arrow length [m] per unit of ln(1 + F / 1 N): 1 N -> 1.4 cm, 10 N -> 4.8 cm, 100 N -> 9.2 cm."""
BAR_MAX_N = 10.0
"""Pad force [N] that fills a force bar."""
PAD_LETTERS = ("T", "I", "M", "R", "L")


def quat_xyzw_to_mat(q: np.ndarray) -> np.ndarray:
    """Rotation matrix of a unit quaternion (x, y, z, w), shape (3, 3)."""
    x, y, z, w = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def ghost_offset(longest_side: float, direction: tuple[float, float, float] = (0.0, 0.0, 1.0)) -> np.ndarray:
    """Where the in-hand goal ghost is drawn relative to the object [m]: along ``direction``, just clear of it."""
    return np.asarray(direction, dtype=np.float64) * (float(longest_side) + GHOST_GAP)


def camera_right(azimuth: float) -> tuple[float, float, float]:
    """The screen's right in the world of a MuJoCo free camera at ``azimuth`` [deg] (horizontal)."""
    a = math.radians(azimuth)
    return (math.sin(a), -math.cos(a), 0.0)


def contact_arrow_length(force: float) -> float:
    """Arrow length [m] of a pad force [N]: logarithmic, so 0.5 N and 150 N both stay legible."""
    return ARROW_PER_LOG_N * math.log1p(max(force, 0.0))


class VideoRenderer:
    """Frames of some worlds of an environment, side by side (see the module docstring)."""

    def __init__(
        self,
        env: TactileHandEnv,
        *,
        worlds: tuple[int, ...] = (0,),
        width: int = 480,
        height: int = 360,
        hand_alpha: float = 1.0,
        taxels: bool = True,
    ) -> None:
        """A MuJoCo renderer on the environment's compiled scene.

        Args:
            env: The environment (any registered task).
            worlds: Worlds to show, side by side.
            width: Width [px] of each world's view (the taxel panel comes on top of it).
            height: Height [px].
            hand_alpha: Opacity of the hand (1: opaque; e.g. 0.4 to see an object inside the fingers).
            taxels: Draw the taxel grids beside each world when the environment has them.

        Raises:
            ValueError: For a world the environment does not have.
            RuntimeError: If no OpenGL context can be made (see the module docstring).
        """
        import mujoco

        bad = [w for w in worlds if not 0 <= w < env.num_envs]
        if bad:
            raise ValueError(f"worlds {bad} do not exist ({env.num_envs} worlds)")
        if not 0.0 <= hand_alpha <= 1.0:
            raise ValueError(f"hand_alpha must be in [0, 1], got {hand_alpha}")
        self.env, self.worlds, self.width, self.height = env, tuple(worlds), width, height
        self.hand_alpha = hand_alpha
        self.taxels = taxels and env.tactile_taxels is not None
        """Whether the frames carry the taxel panels."""
        self.model = env.scene.solver.mj_model
        self.data = mujoco.MjData(self.model)
        try:
            self.renderer = mujoco.Renderer(self.model, height, width)
        except Exception as err:  # the GL back-end raises its own types
            raise RuntimeError(
                f"no OpenGL context for offscreen rendering ({err}); set MUJOCO_GL=egl before importing mujoco"
            ) from err
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.camera.azimuth, self.camera.elevation = CAMERA_AZIMUTH, CAMERA_ELEVATION
        table = env.cfg.scene.table
        self.camera.distance = 1.6 if table.enabled else IN_HAND_DISTANCE
        self.model.vis.headlight.ambient[:] = 0.45  # a brighter headlight (rendering only)
        self.model.vis.headlight.diffuse[:] = 0.6
        self._free_quat = [
            int(self.model.jnt_qposadr[j]) + (3 if self.model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE else 0)
            for j in range(self.model.njnt)
            if self.model.jnt_type[j] in (mujoco.mjtJoint.mjJNT_FREE, mujoco.mjtJoint.mjJNT_BALL)
        ]
        obj_geoms = [g for g in range(self.model.ngeom) if self._geom_is_object(g)]
        self._object_geoms = obj_geoms
        """MuJoCo geoms of the object (for the goal ghost)."""
        self._hand_geoms = {g for g in range(self.model.ngeom) if self._geom_is_hand(g)}
        """MuJoCo geoms of the hand (and arm): what ``hand_alpha`` makes translucent."""
        self.option = mujoco.MjvOption()
        """What is drawn: every geom group that holds a part of the hand or the object, whatever groups the file
        uses (MuJoCo draws groups 0-2 by default; hand files often keep collision geoms in 3 or 4)."""
        for g in {int(self.model.geom_group[g]) for g in (*self._hand_geoms, *obj_geoms)}:
            if 0 <= g < len(self.option.geomgroup):
                self.option.geomgroup[g] = 1
        if not self._hand_geoms:
            warnings.warn("the compiled scene has no geoms of the hand: the video shows the object only", stacklevel=2)

    def _geom_is_hand(self, g: int) -> bool:
        body = int(self.model.geom_bodyid[g])
        return body != 0 and not self._geom_is_object(g)  # body 0: the world (ground, table)

    def _geom_is_object(self, g: int) -> bool:
        name = self.model.geom(g).name or ""
        body = self.model.body(int(self.model.geom_bodyid[g])).name or ""
        return "object" in body.split("/")[-1] or name.startswith("object")

    # ------------------------------------------------------------------ one frame
    def render(self, text: list[list[str]] | None = None, *, contacts: bool = True, triads: bool = True) -> np.ndarray:
        """The current state of every shown world, side by side, (height, width × worlds, 3) uint8.

        Args:
            text: Per shown world, the lines written in its top-left corner.
            contacts: Draw the contact-force arrows (they need the live contact sensor, not a replay).
            triads: Draw the object's and the goal's axis triads.
        """
        text = text or [[] for _ in self.worlds]
        views = [self._render_world(w, text[i], contacts, triads) for i, w in enumerate(self.worlds)]
        return np.concatenate(views, axis=1)

    def _render_world(self, w: int, lines: list[str], contacts: bool, triads: bool) -> np.ndarray:
        import mujoco

        env, m, d = self.env, self.model, self.data
        qpos = env.scene.joint_q[w].detach().cpu().double().numpy().copy()
        for adr in self._free_quat:  # Newton's quaternions are (x, y, z, w), MuJoCo's (w, x, y, z)
            qpos[adr : adr + 4] = np.roll(qpos[adr : adr + 4], 1)
        d.qpos[:] = qpos[: m.nq]
        mujoco.mj_kinematics(m, d)
        obj = env.scene.body_q[w, env.obj_body].detach().cpu().double().numpy()
        size = float(env.object_longest_side[w])
        # look between the object and the goal ghost above it (the table's middle for the arm-hand)
        self.camera.lookat[:] = obj[:3] + 0.5 * ghost_offset(size, camera_right(CAMERA_AZIMUTH))
        if env.cfg.scene.table.enabled:
            self.camera.lookat[:] = np.array([*env.cfg.scene.table.center, env.cfg.scene.table.height + 0.15])
        self.renderer.update_scene(d, self.camera, self.option)
        scene = self.renderer.scene
        for i in range(scene.ngeom):  # a see-through object, so its triad shows inside it (and the hand)
            geom = scene.geoms[i]
            if geom.objtype != int(mujoco.mjtObj.mjOBJ_GEOM):
                continue
            if geom.objid in self._object_geoms:
                geom.rgba[3] = OBJECT_ALPHA
            elif geom.objid in self._hand_geoms:
                if geom.rgba[3] == 0.0:  # an invisible collision geom (rgba "0 0 0 0" in many hand files)
                    geom.rgba[:] = HAND_RGBA
                geom.rgba[3] *= self.hand_alpha
            geom.transparent = int(geom.rgba[3] < 1.0)  # drawn in the blended pass, after the opaque geoms
        if triads:
            self._triad(scene, obj[:3], quat_xyzw_to_mat(obj[3:]), 0.5 * size + 0.035)
        goal = self._goal_pose(w, obj)
        if goal is not None:
            self._ghost(scene, obj, *goal)
            if triads:
                self._triad(scene, goal[0], goal[1], 0.5 * size + 0.035)
        axis = getattr(env, "command_axis", None)
        if axis is not None:
            palm = quat_xyzw_to_mat(env.palm_quat[w].detach().cpu().double().numpy())
            tip = obj[:3] + palm @ axis[w].detach().cpu().double().numpy() * (0.5 * size + 0.05)
            self._arrow(scene, obj[:3], tip, (1.0, 0.85, 0.1, 1.0), 0.004)
        forces = self._contact_arrows(scene, w) if contacts else self.env.scene.tactile_force[w].detach().cpu().numpy()
        image = self._overlay(self.renderer.render(), lines, forces)
        if not self.taxels:
            return image
        from tacbpm_tasks.taxel_image import cell_size, taxel_panel

        grids = env.tactile_taxels[w].detach().cpu().numpy()
        panel = taxel_panel(grids, cell=cell_size(grids.shape[1], grids.shape[0], self.height, 2), columns=2)
        column = np.zeros((self.height, panel.shape[1], 3), np.uint8)
        column[: min(self.height, panel.shape[0])] = panel[: self.height]
        return np.concatenate((image, column), axis=1)

    def _goal_pose(self, w: int, obj: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """Where the goal is drawn (position, rotation matrix), world frame; None without an orientation goal."""
        env = self.env
        goal_quat = getattr(env, "goal_quat", None)
        if goal_quat is None or getattr(env, "command_axis", None) is not None:
            return None
        from tacbpm_tasks.mdp.quat import quat_mul

        if getattr(env, "goal_pos", None) is not None:  # Grasp-to-AnyPose: goal poses above the table
            pos = (env.table_origin + env.goal_pos[w]).detach().cpu().double().numpy()
            return pos, quat_xyzw_to_mat(goal_quat[w].detach().cpu().double().numpy())
        world_goal = quat_mul(env.palm_quat[w], goal_quat[w]).detach().cpu().double().numpy()
        size = float(env.object_longest_side[w])
        return obj[:3] + ghost_offset(size, camera_right(CAMERA_AZIMUTH)), quat_xyzw_to_mat(world_goal)

    # ------------------------------------------------------------------ scene additions
    @staticmethod
    def _add(scene: object) -> object | None:
        if scene.ngeom >= scene.maxgeom:
            return None
        scene.ngeom += 1
        return scene.geoms[scene.ngeom - 1]

    def _arrow(self, scene: object, start: np.ndarray, end: np.ndarray, rgba: tuple, width: float) -> None:
        import mujoco

        geom = self._add(scene)
        if geom is None:
            return
        mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_ARROW, np.zeros(3), np.zeros(3), np.eye(3).flatten(), rgba)
        mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_ARROW, width, start, end)

    def _triad(self, scene: object, pos: np.ndarray, rot: np.ndarray, length: float) -> None:
        for axis in range(3):
            self._arrow(scene, pos, pos + rot[:, axis] * length, TRIAD_COLORS[axis], 0.0045)

    def _ghost(self, scene: object, obj: np.ndarray, pos: np.ndarray, rot: np.ndarray) -> None:
        """A translucent copy of the object's geoms at (pos, rot)."""
        import mujoco

        body_rot = quat_xyzw_to_mat(obj[3:])
        for g in self._object_geoms:
            geom = self._add(scene)
            if geom is None:
                return
            local_pos = body_rot.T @ (self.data.geom_xpos[g] - obj[:3])
            local_rot = body_rot.T @ self.data.geom_xmat[g].reshape(3, 3)
            mujoco.mjv_initGeom(
                geom,
                int(self.model.geom_type[g]),
                self.model.geom_size[g],
                pos + rot @ local_pos,
                (rot @ local_rot).flatten(),
                np.asarray(GOAL_RGBA),
            )
            geom.dataid = int(self.model.geom_dataid[g])

    def _contact_arrows(self, scene: object, w: int) -> np.ndarray:
        """Arrows for the pads that report contact; returns the reported pad forces [N]."""
        sc = self.env.scene
        n = self.env.num_pads
        reported = sc.tactile_force[w].detach().cpu().numpy()
        points = sc.sensor.position_matrix.numpy().reshape(self.env.num_envs, n, -1, 3)[w, :, 0]
        raw = sc.raw_pad_force[w].detach().cpu().numpy()
        for p in range(n):
            if reported[p] <= 0.0:
                continue
            direction = -raw[p] / max(float(np.linalg.norm(raw[p])), 1e-9)  # the force on the object
            start = points[p].astype(np.float64)
            self._arrow(scene, start, start + direction * contact_arrow_length(float(reported[p])), CONTACT_RGBA, 0.004)
        return reported

    # ------------------------------------------------------------------ 2-D overlay
    def _overlay(self, image: np.ndarray, lines: list[str], forces: np.ndarray) -> np.ndarray:
        from PIL import Image, ImageDraw

        img = Image.fromarray(image)
        draw = ImageDraw.Draw(img)
        text = [*lines, f"arrows: {ARROW_PER_LOG_N * 100:.0f} cm x ln(1 + F/N)"]
        for i, line in enumerate(text):
            draw.text((8, 6 + 14 * i), line, fill=(255, 255, 255), stroke_width=2, stroke_fill=(0, 0, 0))
        # per-pad force bars, bottom left
        x0, y0, bar_h = 8, self.height - 12, 50
        for p, (letter, f) in enumerate(zip(PAD_LETTERS, forces, strict=False)):
            x = x0 + 16 * p
            draw.rectangle([x, y0 - bar_h, x + 10, y0], outline=(200, 200, 200))
            fill = int(bar_h * min(float(f), BAR_MAX_N) / BAR_MAX_N)
            if fill > 0:
                draw.rectangle([x, y0 - fill, x + 10, y0], fill=CONTACT_RGBA_255)
            draw.text((x + 1, y0 + 1), letter, fill=(255, 255, 255))
        draw.text((x0 + 16 * len(PAD_LETTERS) + 4, y0 - bar_h), f"{BAR_MAX_N:.0f} N", fill=(220, 220, 220))
        return np.asarray(img)

    def close(self) -> None:
        """Free the GL context."""
        self.renderer.close()


CONTACT_RGBA_255 = tuple(int(255 * c) for c in CONTACT_RGBA[:3])


def status_lines(env: TactileHandEnv, w: int, counts: dict[str, int] | None = None) -> list[str]:
    """What world ``w`` is doing, in words: the object, the step, the task's error and the outcome counts.

    In-hand: rotation error and the goal's angle; AxisRotation: the command and the rotation about it;
    Grasp-to-AnyPose: the keypoint error and the goals reached. ``counts``: successes, time-outs, drops.
    """
    from tacbpm_tasks.names import AXIS_COMMANDS

    lines = [
        f"world {w}: {env.object_specs[int(env.world_object[w])].name}",
        f"step {int(env.episode_length_buf[w])} / {env.max_episode_length}",
    ]
    if getattr(env, "command_axis", None) is not None:
        angle = math.degrees(float(env.signed_angle[w]))
        lines.append(f"command {AXIS_COMMANDS[int(env.command[w])]}: {angle:.0f} deg about it")
    elif getattr(env, "kp_dist", None) is not None:
        lines.append(f"keypoint error {100 * float(env.kp_dist[w]):.1f} cm, goals {int(env.goals_reached[w])}")
    elif getattr(env, "rot_err", None) is not None:
        tol = float(env.curriculum.world_tolerance()[w])
        lines.append(f"rotation error {float(env.rot_err[w]):.2f} rad (< {tol:.2f} wins)")
        lines.append(f"goal angle {float(env.goal_angle[w]):.2f} rad")
    if counts is not None:
        s, t, d = (counts.get(k, 0) for k in ("success", "time_out", "drop"))
        lines.append(f"successes {s}  time-outs {t}  drops {d}")
    return lines


def write_video(path: str | Path, frames: list[np.ndarray], fps: float) -> Path:
    """Write frames (H, W, 3) uint8 as ``.mp4`` (H.264 through imageio-ffmpeg) or ``.gif`` (Pillow).

    Raises:
        ValueError: For another file type or no frames.
    """
    path = Path(path)
    if not frames:
        raise ValueError(f"no frames to write to {path}")
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix.lower() == ".gif":
        from PIL import Image

        images = [Image.fromarray(f) for f in frames]
        images[0].save(path, save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0)
        return path
    if path.suffix.lower() != ".mp4":
        raise ValueError(f"video files are .mp4 or .gif, got {path.name}")
    import imageio.v2 as imageio

    with imageio.get_writer(path, fps=fps, codec="libx264", quality=7, macro_block_size=8) as writer:
        for frame in frames:
            writer.append_data(frame)
    return path
