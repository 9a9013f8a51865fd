"""The tactile hand environment: an rsl_rl ``VecEnv`` over a replicated Newton scene.

Tasks subclass :class:`TactileHandEnv` and supply the goal observation, the task state update
(errors, success) and the goal resets; everything else — actions, tactile history, randomization,
drops, time-outs, non-finite recovery and logging — is shared.
"""

from __future__ import annotations

import math
import warnings
from abc import abstractmethod

import newton
import numpy as np
import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from tacbpm_tasks.assets.hand import default_hand
from tacbpm_tasks.assets.objects import get_object
from tacbpm_tasks.config import EnvCfg
from tacbpm_tasks.mdp import observations as obs_terms
from tacbpm_tasks.mdp.grasps import GraspCache, load_grasps
from tacbpm_tasks.mdp.quat import quat_conj, quat_mul, quat_rotate, quat_rotate_inv, random_quat
from tacbpm_tasks.mdp.rewards import REWARD_TERMS
from tacbpm_tasks.sim.scene import Scene, resolve_device

MAX_SANE_VELOCITY = 1.0e3
"""Joint speeds [rad/s or m/s] above this count as a physics blow-up, like non-finite values."""


class TactileHandEnv(VecEnv):
    """Palm-up hand manipulating one object per world, with tactile fingertips."""

    def __init__(self, cfg: EnvCfg) -> None:
        """Build the scene, apply start-up randomization, capture the step graph and reset every world.

        Raises:
            ValueError: For invalid config values, unknown objects or devices.
        """
        cfg.validate()
        self.cfg = cfg
        self.device = resolve_device(cfg.scene.device)
        self.rng = torch.Generator(device=self.device)
        self.rng.manual_seed(cfg.scene.seed)
        self.hand = cfg.scene.robot if cfg.scene.robot is not None else default_hand()
        names = list(dict.fromkeys(cfg.scene.objects))
        self.object_specs = [get_object(n) for n in names]
        N = cfg.scene.num_envs
        self.world_object = torch.tensor([names.index(cfg.scene.objects[i % len(cfg.scene.objects)]) for i in range(N)])
        """Index into ``object_specs`` per world (strided layout), shape (N,)."""
        self.scene = Scene(
            hand=self.hand,
            objects=self.object_specs,
            world_objects=self.world_object.numpy(),
            sim=cfg.sim,
            tactile=cfg.tactile,
            device=self.device,
            seed=cfg.scene.seed,
            table=cfg.scene.table,
        )
        self.world_object = self.world_object.to(self.device)
        hl, wl = self.scene.hand_layout, self.scene.layout
        dev = self.device
        self.num_envs = N
        self.num_actions = len(hl.joint_dofs)
        self.num_pads = len(hl.fingertip_bodies)
        self.max_episode_length = cfg.termination.episode_length
        self.episode_length_buf = torch.zeros(N, dtype=torch.long, device=dev)
        self.hand_coords = torch.tensor(hl.joint_coords, device=dev)
        self.hand_dofs = torch.tensor(hl.joint_dofs, device=dev)
        self.lower = torch.tensor(hl.lower, device=dev)
        self.upper = torch.tensor(hl.upper, device=dev)
        self.nominal_q = torch.tensor(hl.nominal_q, device=dev)
        self.nominal_norm = self.normalize_joint(self.nominal_q).expand(N, -1)
        self.effort_limit = torch.tensor(hl.effort_limit, device=dev)
        self.obj_coord, self.obj_dof, self.obj_body = wl.object_coord, wl.object_dof, wl.object_body
        self.fingertip_body_idx = torch.tensor(hl.fingertip_bodies, device=dev)
        self.palm_pos = self.scene.body_q[:, hl.palm_body, :3]
        """Palm position [m], world frame, (N, 3) (a view of the simulation state)."""
        self.palm_quat = self.scene.body_q[:, hl.palm_body, 3:]
        """Palm orientation (x, y, z, w), world frame, (N, 4) (a view of the simulation state)."""
        joint_names = list(self.hand.joint_names)
        unknown = sorted(set(cfg.action.relative_joints) - set(joint_names))
        if unknown:
            raise ValueError(f"invalid env config: action.relative_joints {unknown} are not joints of the robot")
        self.relative_joint_mask = torch.tensor([n in cfg.action.relative_joints for n in joint_names], device=dev)
        """Joints driven by target increments (an arm), (J,)."""
        self._any_relative = bool(cfg.action.relative_joints)

        # per-world object properties (before randomization)
        spec_t = lambda attr: torch.tensor([getattr(s, attr) for s in self.object_specs], device=dev)  # noqa: E731
        self.object_scale = torch.ones(N, device=dev)
        self.object_mass = spec_t("mass")[self.world_object]
        self.object_friction = spec_t("friction")[self.world_object]
        self.object_longest_side = spec_t("longest_side")[self.world_object]
        self._is_sphere = torch.tensor([s.family == "sphere" for s in self.object_specs], device=dev)[self.world_object]

        # action, target and history buffers
        J = self.num_actions
        self.actions = torch.zeros(N, J, device=dev)
        self.prev_actions = torch.zeros(N, J, device=dev)
        self.joint_target = self.nominal_q.repeat(N, 1)
        """Smoothed servo targets u [rad] sent during the last step, shape (N, J)."""
        self._hist: dict[str, torch.Tensor] = {}
        """History buffers of the student state, one per frame term, (N, history, dim); made at the first reset."""
        self.obs_layout: dict[str, dict[str, slice]] = {"student": {}}
        """Channel slices of each observation group, e.g. ``obs_layout['student']['tactile_force']``."""

        self._reward_terms = [(n, REWARD_TERMS[n], w) for n, w in cfg.reward.items() if w != 0.0]
        self._episode_sums = {n: torch.zeros(N, device=dev) for n, _, _ in self._reward_terms}
        self.success = torch.zeros(N, dtype=torch.bool, device=dev)
        self.dropped = torch.zeros(N, dtype=torch.bool, device=dev)
        self._nonfinite_count = torch.zeros((), dtype=torch.long, device=dev)

        self._apply_calibration()
        self._randomize_startup()
        self._grasps = self._load_grasp_caches()
        if cfg.sim.use_graph:
            self.scene.capture()
        self._update_kinematics()
        self.object_start_pos = self.object_pos.clone()
        """Object position [m] at the start of each episode, palm frame, (N, 3)."""
        self._reset_envs(torch.ones(N, dtype=torch.bool, device=dev))
        self._obs = self._compute_observations()

    # ------------------------------------------------------------------ task hooks
    @abstractmethod
    def _task_observation(self) -> torch.Tensor:
        """The ``goal`` group, (N, goal_dim)."""

    @abstractmethod
    def _reset_task(self, mask: torch.Tensor) -> None:
        """New goals/commands for the masked worlds (called after their state was reset)."""

    @abstractmethod
    def _update_task(self) -> None:
        """Task state after a physics step: errors, ``self.success`` (terminal success flags)."""

    def _task_extras(self) -> dict[str, torch.Tensor]:
        """Task-specific per-world tensors for ``extras`` (taken before the done worlds are reset)."""
        return {}

    def _success_ends_episode(self) -> bool:
        """Whether ``self.success`` terminates an episode (else the task moves on to a next goal)."""
        return True

    def _frame_terms(self) -> dict[str, torch.Tensor]:
        """The per-frame channels of the student state, in order; each is kept for ``observation.history`` frames."""
        return {
            "q": obs_terms.joint_pos_norm(self),
            "u": obs_terms.joint_target_norm(self),
            "tactile_force": obs_terms.tactile_force(self),
            "tactile_position": obs_terms.tactile_position(self),
        }

    def _privileged_observation(self) -> torch.Tensor:
        """The ``privileged`` group (teacher-only state), (N, dim)."""
        return torch.cat(
            (obs_terms.object_state(self), obs_terms.object_properties(self), obs_terms.fingertip_poses(self)), -1
        )

    def _task_log(self, done: torch.Tensor) -> dict[str, float]:
        """Task-specific scalars for ``extras['log']`` on steps where episodes end."""
        return {}

    # ------------------------------------------------------------------ VecEnv
    def get_observations(self) -> TensorDict:
        """Current observations (the groups ``student``, ``goal``, ``object_cue``, ``privileged``, ``critic``)."""
        return self._obs

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        """Apply normalized joint targets in [-1, 1] for one control period (see the class docstring)."""
        if actions.shape != (self.num_envs, self.num_actions):
            raise ValueError(f"actions must have shape {(self.num_envs, self.num_actions)}, got {tuple(actions.shape)}")
        a = torch.nan_to_num(actions.to(self.device), nan=0.0).clamp(-1.0, 1.0)
        self.prev_actions = self.actions
        self.actions = a
        target = self.lower + 0.5 * (a + 1.0) * (self.upper - self.lower)
        alpha = self.cfg.action.ema
        smoothed = alpha * target + (1.0 - alpha) * self.joint_target
        if self._any_relative:
            increment = self.joint_target + a * self.cfg.action.relative_step
            increment = torch.maximum(torch.minimum(increment, self.upper), self.lower)
            smoothed = torch.where(self.relative_joint_mask, increment, smoothed)
        self.joint_target = smoothed
        self.scene.joint_target_q[:, self.hand_coords] = self.joint_target
        self._apply_pushes()
        self.scene.step()
        self.episode_length_buf += 1

        nonfinite = self._detect_blowups()
        self._update_kinematics()
        self._update_task()
        self.success &= ~nonfinite
        self.dropped = self._detect_drops() & ~nonfinite & ~self.success
        reward = torch.zeros(self.num_envs, device=self.device)
        for name, func, weight in self._reward_terms:
            term = torch.nan_to_num(func(self), nan=0.0, posinf=0.0, neginf=0.0) * weight
            term = torch.where(nonfinite, 0.0, term)
            self._episode_sums[name] += term
            reward += term
        terminated = (self.success & self._success_ends_episode()) | self.dropped | nonfinite
        time_out = (self.episode_length_buf >= self.max_episode_length) & ~terminated
        done = terminated | time_out

        extras: dict = {
            "time_outs": time_out,
            "success": self.success.clone(),
            "drop": self.dropped.clone(),
            "nonfinite": nonfinite,
            "episode_length": self.episode_length_buf.clone(),
            "log": {},
            **self._task_extras(),
        }
        self._push_frame()
        if done.any():
            extras["log"] = self._episode_log(done, time_out, nonfinite)
            self._reset_envs(done)
        self._obs = self._compute_observations()
        return self._obs, reward, done.long(), extras

    # ------------------------------------------------------------------ helpers
    def normalize_joint(self, q: torch.Tensor) -> torch.Tensor:
        """Map joint values [rad] to [-1, 1] over the joint limits."""
        return 2.0 * (q - self.lower) / (self.upper - self.lower) - 1.0

    def _update_kinematics(self) -> None:
        """Cache the quantities observations and rewards read (palm frame)."""
        sc = self.scene
        self.joint_pos = sc.joint_q[:, self.hand_coords]
        """Joint positions [rad], (N, J)."""
        self.joint_pos_norm = self.normalize_joint(self.joint_pos)
        """Joint positions normalized to [-1, 1] (no observation noise), (N, J)."""
        self.joint_vel = sc.joint_qd[:, self.hand_dofs]
        """Joint velocities [rad/s], (N, J)."""
        ke = self._joint_ke
        kd = self._joint_kd
        torque = ke * (self.joint_target - self.joint_pos) - kd * self.joint_vel
        self.joint_torque = torch.maximum(torch.minimum(torque, self.effort_limit), -self.effort_limit)
        """Servo torques [N·m] of the PD law with its torque limit, (N, J)."""
        obj = sc.body_q[:, self.obj_body]
        qinv = quat_conj(self.palm_quat)
        self.object_pos = quat_rotate(qinv, obj[:, :3] - self.palm_pos)
        """Object position [m], palm frame, (N, 3)."""
        self.object_quat = quat_mul(qinv, obj[:, 3:])
        """Object orientation (x, y, z, w), palm frame, (N, 4)."""
        twist = sc.body_qd[:, self.obj_body]
        self.object_linvel = quat_rotate_inv(self.palm_quat, twist[:, :3])
        self.object_angvel = quat_rotate_inv(self.palm_quat, twist[:, 3:])
        tips = sc.body_q[:, self.fingertip_body_idx]
        q5 = qinv.unsqueeze(1).expand(-1, self.num_pads, -1)
        self.fingertip_pos = quat_rotate(q5, tips[..., :3] - self.palm_pos.unsqueeze(1))
        self.fingertip_quat = quat_mul(q5, tips[..., 3:])

    def _detect_blowups(self) -> torch.Tensor:
        sc = self.scene
        finite = torch.isfinite(sc.joint_q).all(-1) & torch.isfinite(sc.joint_qd).all(-1)
        finite &= torch.isfinite(sc.body_q).flatten(1).all(-1) & torch.isfinite(sc.tactile_force).all(-1)
        sane = sc.joint_qd.abs().amax(-1) < MAX_SANE_VELOCITY
        bad = ~(finite & sane)
        # Keep NaNs out of every reduction until the reset rewrites these worlds. Done for all worlds
        # without asking whether any is bad: finite values pass unchanged, and the host never waits here.
        for t in (sc.joint_q, sc.joint_qd, sc.body_q, sc.body_qd, sc.tactile_force, sc.tactile_position):
            torch.nan_to_num_(t, nan=0.0, posinf=0.0, neginf=0.0)
        sc.joint_qd.masked_fill_(bad[:, None], 0.0)
        self._nonfinite_count += bad.sum()
        return bad

    @property
    def nonfinite_resets(self) -> int:
        """Worlds reset because their physics produced non-finite or runaway values (since start)."""
        return int(self._nonfinite_count)

    def _detect_drops(self) -> torch.Tensor:
        t = self.cfg.termination
        return (self.object_pos[:, 2] < -t.drop_height) | (self.object_pos[:, :2].norm(dim=-1) > t.max_distance)

    def _episode_log(self, done: torch.Tensor, time_out: torch.Tensor, nonfinite: torch.Tensor) -> dict:
        log = {}
        for name, total in self._episode_sums.items():
            log[f"Episode_Reward/{name}"] = total[done].mean()
            total[done] = 0.0
        n = done.sum()
        log["Episode_Termination/success"] = (self.success & done).sum() / n
        log["Episode_Termination/drop"] = (self.dropped & done).sum() / n
        log["Episode_Termination/time_out"] = (time_out & done).sum() / n
        log["Episode_Termination/nonfinite"] = (nonfinite & done).sum().float()
        log["Metrics/episode_length"] = self.episode_length_buf[done].float().mean()
        log.update(self._task_log(done))
        return log

    def _compute_observations(self) -> TensorDict:
        student = torch.cat([h.flatten(1) for h in self._hist.values()], dim=-1)
        goal = self._task_observation()
        cue = obs_terms.object_longest_side(self)
        privileged = self._privileged_observation()
        critic = torch.cat((student, goal, privileged), -1)
        return TensorDict(
            {"student": student, "goal": goal, "object_cue": cue, "privileged": privileged, "critic": critic},
            batch_size=[self.num_envs],
            device=self.device,
        )

    def _push_frame(self, fill: torch.Tensor | None = None) -> None:
        """Append the newest frame to every world's history.

        With ``fill``, write it into every slot of the masked worlds only instead (episode start).
        """
        frame = self._frame_terms()
        if not self._hist:
            H, start = self.cfg.observation.history, 0
            for key, value in frame.items():
                self._hist[key] = torch.zeros(self.num_envs, H, value.shape[-1], device=self.device)
                self.obs_layout["student"][key] = slice(start, start + H * value.shape[-1])
                start += H * value.shape[-1]
        for key, buf in self._hist.items():
            if fill is None:
                buf[:] = torch.cat((buf[:, 1:], frame[key].unsqueeze(1)), dim=1)
            else:
                buf[fill] = frame[key][fill].unsqueeze(1).expand(-1, buf.shape[1], -1)

    # ------------------------------------------------------------------ resets
    def _load_grasp_caches(self) -> list[GraspCache | None]:
        caches = []
        for spec in self.object_specs:
            cache = load_grasps(spec.name, self.hand.joint_names) if self.cfg.use_grasp_cache else None
            if cache is None and self.cfg.use_grasp_cache:
                warnings.warn(
                    f"no grasp cache for '{spec.name}' with this hand (tools/make_grasps.py makes one); "
                    "episodes start by dropping the object onto the palm",
                    stacklevel=3,
                )
            caches.append(cache)
        return caches

    def _initial_states(self, ids: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """Hand joints, servo targets, object position and orientation (world frame) for worlds ``ids``.

        The in-hand start: a cached stable grasp (palm frame) per object, with noise, or a palm drop.
        """
        n, dev, g = len(ids), self.device, self.rng
        q = self.nominal_q.repeat(n, 1)
        u = q.clone()
        pos = torch.zeros(n, 3, device=dev)
        quat = random_quat(n, generator=g, device=dev)
        pos[:, 0] = 0.01
        pos[:, 2] = 0.5 * self.object_longest_side[ids] + 0.01
        for k, cache in enumerate(self._grasps):
            sel = (self.world_object[ids] == k).nonzero().squeeze(-1)
            if cache is None or len(sel) == 0:
                continue
            pick = torch.randint(len(cache), (len(sel),), generator=g, device=dev)
            q[sel] = torch.as_tensor(cache.joint_q, device=dev)[pick]
            u[sel] = torch.as_tensor(cache.joint_target, device=dev)[pick]
            pos[sel] = torch.as_tensor(cache.object_pos, device=dev)[pick] * self.object_scale[ids[sel], None]
            quat[sel] = torch.as_tensor(cache.object_quat, device=dev)[pick]
        r = self.cfg.randomization
        q = q + (torch.rand(q.shape, generator=g, device=dev) * 2 - 1) * r.reset_joint_noise
        q = torch.maximum(torch.minimum(q, self.upper), self.lower)
        pos = pos + (torch.rand(pos.shape, generator=g, device=dev) * 2 - 1) * r.reset_object_noise
        sphere = self._is_sphere[ids]
        quat[sphere] = random_quat(int(sphere.sum()), generator=g, device=dev)  # a sphere's pose is arbitrary
        return q, u, self.palm_pos[ids] + quat_rotate(self.palm_quat[ids], pos), quat_mul(self.palm_quat[ids], quat)

    def _reset_envs(self, mask: torch.Tensor) -> None:
        ids = mask.nonzero().squeeze(-1)
        if len(ids) == 0:
            return
        sc = self.scene
        q, u, pos, quat = self._initial_states(ids)
        jq, jqd = sc.joint_q[ids], sc.joint_qd[ids]
        jq[:, self.hand_coords] = q
        jq[:, self.obj_coord : self.obj_coord + 3] = pos
        jq[:, self.obj_coord + 3 : self.obj_coord + 7] = quat
        jqd[:] = 0.0
        sc.joint_q[ids], sc.joint_qd[ids] = jq, jqd
        sc.joint_target_q[ids[:, None], self.hand_coords] = u
        sc.reset_worlds(mask)
        self.joint_target[ids] = u
        self.actions[ids] = torch.where(self.relative_joint_mask, 0.0, self.normalize_joint(u))
        self.prev_actions[ids] = self.actions[ids]
        self.episode_length_buf[ids] = 0
        self._update_kinematics()
        self.object_start_pos[ids] = self.object_pos[ids]
        self._reset_task(mask)
        self._push_frame(fill=mask)

    # ------------------------------------------------------------------ randomization
    @property
    def _joint_ke(self) -> torch.Tensor:
        return self._model_view("joint_target_ke")[:, self.hand_dofs]

    @property
    def _joint_kd(self) -> torch.Tensor:
        return self._model_view("joint_target_kd")[:, self.hand_dofs]

    def _model_view(self, name: str) -> torch.Tensor:
        """Torch view of a per-DOF/per-body/per-shape model array, reshaped to (N, per_world, ...)."""
        import warp as wp

        t = wp.to_torch(getattr(self.scene.model, name))
        per_world = {
            "joint_target_ke": self.scene.layout.dofs_per_world,
            "joint_target_kd": self.scene.layout.dofs_per_world,
            "body_mass": self.scene.layout.bodies_per_world,
            "body_inv_mass": self.scene.layout.bodies_per_world,
            "body_inertia": self.scene.layout.bodies_per_world,
            "body_inv_inertia": self.scene.layout.bodies_per_world,
            "body_com": self.scene.layout.bodies_per_world,
        }.get(name, self.scene.layout.shapes_per_world)
        n = self.num_envs * per_world
        return t[:n].view(self.num_envs, per_world, *t.shape[1:])

    def _apply_calibration(self) -> None:
        """Servo gains from ``cfg.calibration`` (per joint name), before any randomization scales them."""
        if not self.cfg.calibration:
            return
        import yaml

        servo = (yaml.safe_load(open(self.cfg.calibration).read()) or {}).get("servo", {})  # noqa: SIM115
        unknown = sorted(set(servo) - set(self.hand.joint_names))
        if unknown:
            raise ValueError(f"calibration {self.cfg.calibration}: joints {unknown} are not in the hand")
        ke, kd = self._model_view("joint_target_ke"), self._model_view("joint_target_kd")
        for j, name in enumerate(self.hand.joint_names):
            if name in servo:
                ke[:, self.hand_dofs[j]] = float(servo[name]["kp"])
                kd[:, self.hand_dofs[j]] = float(servo[name]["kd"])
        self.scene.notify(int(newton.ModelFlags.JOINT_DOF_PROPERTIES))

    def _uniform(self, lo_hi: tuple[float, float], *shape: int) -> torch.Tensor:
        lo, hi = lo_hi
        return lo + (hi - lo) * torch.rand(*shape, generator=self.rng, device=self.device)

    def _randomize_startup(self) -> None:
        """Per-world physical properties: object scale/mass/friction, servo gains, gravity, pad gains."""
        r, N, flags = self.cfg.randomization, self.num_envs, 0
        trivial = lambda rng: rng[0] == rng[1] == 1.0  # noqa: E731
        shapes = list(self.scene.layout.object_shapes)
        if not trivial(r.object_scale) or not trivial(r.object_mass):
            s = self._uniform(r.object_scale, N)
            m = self._uniform(r.object_mass, N)
            self.object_scale = s
            self.object_longest_side = self.object_longest_side * s
            scale, tf = self._model_view("shape_scale"), self._model_view("shape_transform")
            radius = self._model_view("shape_collision_radius")
            scale[:, shapes] *= s[:, None, None]
            tf[:, shapes, :3] *= s[:, None, None]
            radius[:, shapes] *= s[:, None]
            mass_factor = s**3 * m
            self.object_mass = self.object_mass * mass_factor
            b = self.obj_body
            self._model_view("body_mass")[:, b] *= mass_factor
            self._model_view("body_inv_mass")[:, b] /= mass_factor
            self._model_view("body_inertia")[:, b] *= (mass_factor * s**2)[:, None, None]
            self._model_view("body_inv_inertia")[:, b] /= (mass_factor * s**2)[:, None, None]
            self._model_view("body_com")[:, b] *= s[:, None]
            flags |= int(newton.ModelFlags.SHAPE_PROPERTIES | newton.ModelFlags.BODY_INERTIAL_PROPERTIES)
        if not trivial(r.object_friction):
            f = self._uniform(r.object_friction, N)
            self.object_friction = self.object_friction * f
            self._model_view("shape_material_mu")[:, shapes] *= f[:, None]
            flags |= int(newton.ModelFlags.SHAPE_PROPERTIES)
        if not trivial(r.actuator_gain):
            g = self._uniform(r.actuator_gain, N, self.num_actions)
            ke, kd = self._model_view("joint_target_ke"), self._model_view("joint_target_kd")
            ke[:, self.hand_dofs] *= g
            kd[:, self.hand_dofs] *= g
            flags |= int(newton.ModelFlags.JOINT_DOF_PROPERTIES)
        if r.gravity_magnitude != (9.81, 9.81) or r.gravity_tilt > 0.0:
            mag = self._uniform(r.gravity_magnitude, N)
            tilt = torch.rand(N, generator=self.rng, device=self.device) * r.gravity_tilt
            phi = torch.rand(N, generator=self.rng, device=self.device) * 2 * math.pi
            grav = torch.stack((tilt.sin() * phi.cos(), tilt.sin() * phi.sin(), -tilt.cos()), -1) * mag[:, None]
            self.scene.model.set_gravity(grav.cpu().numpy().astype(np.float32))
            flags |= int(newton.ModelFlags.MODEL_PROPERTIES)
        self.scene.pad_gains[:] = self._uniform(self.cfg.tactile.gain_range, N, self.num_pads)
        if flags:
            self.scene.notify(flags)

    def _apply_pushes(self) -> None:
        r = self.cfg.randomization
        if r.push_probability <= 0.0 or r.push_velocity <= 0.0:
            return
        hit = torch.rand(self.num_envs, generator=self.rng, device=self.device) < r.push_probability
        dv = (torch.rand(self.num_envs, 3, generator=self.rng, device=self.device) * 2 - 1) * r.push_velocity
        self.scene.joint_qd[:, self.obj_dof : self.obj_dof + 3] += dv * hit[:, None]

    # ------------------------------------------------------------------ state for checkpoints
    def state_dict(self) -> dict:
        """Environment state that a resumed run must continue from (curricula)."""
        return {}

    def load_state_dict(self, state: dict) -> None:
        """Restore :meth:`state_dict`."""
