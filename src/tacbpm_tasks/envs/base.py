"""The tactile hand environment: an rsl_rl ``VecEnv`` over a replicated Newton scene.

Tasks subclass :class:`TactileHandEnv` and supply the goal observation, the task state update
(errors, success) and the goal draws; everything else — actions, tactile history, randomization,
drops, time-outs, goal attempts, non-finite recovery and the episode statistics — is shared.

The step has fixed shapes and never reads the device from the host: every world is processed every
step, resets blend freshly drawn states into the done worlds with ``torch.where``, and what finished
episodes and attempts measured is summed on the device (:meth:`TactileHandEnv.pop_episode_log` reads
it once per iteration).
"""

from __future__ import annotations

import warnings
from abc import abstractmethod

import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from tacbpm_tasks.assets.hand import default_hand
from tacbpm_tasks.assets.objects import get_object
from tacbpm_tasks.config import EnvCfg, resolve_device
from tacbpm_tasks.mdp import events
from tacbpm_tasks.mdp import observations as obs_terms
from tacbpm_tasks.mdp.actions import JointTargetAction
from tacbpm_tasks.mdp.delays import Latency
from tacbpm_tasks.mdp.episode_stats import EpisodeStats
from tacbpm_tasks.mdp.grasps import load_grasps
from tacbpm_tasks.mdp.rewards import make_reward_terms
from tacbpm_tasks.sim.kinematics import PalmFrame
from tacbpm_tasks.sim.scene import Scene

IN_HAND_PENALTY_WEIGHTS = {
    "object_pos_drift": -10.0,
    "action_l2": -0.005,
    "action_rate_l2": -0.02,
    "posture_l2": -0.005,
    "torque_l2": -0.05,
    "work": -0.05,
    "object_drop": -50.0,
}
"""Penalties the in-hand tasks (InHandAnyPose, AxisRotation) add after their own terms: position drift, actions,
posture, torque, work and drops (terms in ``tacbpm_tasks.mdp.rewards``)."""


class TactileHandEnv(VecEnv):
    """Palm-up hand manipulating one object per world, with tactile fingertips."""

    def __init__(self, cfg: EnvCfg) -> None:
        """Build the scene, apply start-up randomization, capture the step graph and reset every world.

        The order: the reward terms (:meth:`_make_rewards`, before any simulation work), scene, buffers and
        terms (:meth:`_build_scene`, :meth:`_make_buffers`, :meth:`_make_terms`), calibration and start-up
        randomization, the captured step, the task's state (:meth:`_setup_task`), then the first reset of every
        world.

        Raises:
            ValueError: For invalid config values, unknown reward terms, objects or devices.
        """
        cfg.validate()
        self.cfg = cfg
        self.device = resolve_device(cfg.scene.device)
        self._make_rewards()
        self.rng = torch.Generator(device=self.device)
        self.rng.manual_seed(cfg.scene.seed)
        self._build_scene()
        self._make_buffers()
        self._make_terms()
        self._update_kinematics()
        events.apply_calibration(self)
        events.randomize_startup(self)
        self.grasp_table = events.GraspTable(self._load_grasp_caches(), self.num_actions, self.device)
        """Stable initial grasps of every object, on the device."""
        if cfg.sim.use_graph:
            self.scene.capture()
        self._update_kinematics()
        self.object_start_pos = self.object_pos.clone()
        """Object position [m] at the start of each episode, palm frame, (N, 3)."""
        self._setup_task()
        self._reset_envs(torch.ones(self.num_envs, dtype=torch.bool, device=self.device))
        self._obs = self._compute_observations()

    # ------------------------------------------------------------------ construction
    def _make_rewards(self) -> None:
        """The weighted reward terms of the config (:func:`~tacbpm_tasks.mdp.rewards.make_reward_terms`).

        Raises:
            ValueError: Naming an unknown term or parameter, and the known ones.
        """
        terms = self.cfg.reward_terms()
        funcs = make_reward_terms(terms)
        self._reward_names = list(funcs)
        self._reward_funcs = list(funcs.values())
        self._reward_weights = torch.tensor([terms[n].weight for n in funcs], device=self.device)

    def _build_scene(self) -> None:
        """The robot, the distinct objects, their strided assignment to worlds and the simulated :attr:`scene`."""
        cfg = self.cfg
        self.hand = cfg.scene.robot if cfg.scene.robot is not None else default_hand()
        names = list(dict.fromkeys(cfg.scene.objects))
        self.object_specs = [get_object(n) for n in names]
        N = cfg.scene.num_envs
        world_object = [names.index(cfg.scene.objects[i % len(cfg.scene.objects)]) for i in range(N)]
        self.scene = Scene(
            hand=self.hand,
            objects=self.object_specs,
            world_objects=torch.tensor(world_object, device="cpu").numpy(),
            sim=cfg.sim,
            tactile=cfg.tactile,
            device=self.device,
            seed=cfg.scene.seed,
            table=cfg.scene.table,
        )
        self.world_object = torch.tensor(world_object, device=self.device)
        """Index into ``object_specs`` per world (strided layout), shape (N,)."""

    def _make_buffers(self) -> None:
        """Sizes, joint limits and indices, per-world object properties, action/target buffers and episode state."""
        dev, hl, wl = self.device, self.scene.hand_layout, self.scene.layout
        N = self.num_envs = self.cfg.scene.num_envs
        J = self.num_actions = len(hl.joint_dofs)
        self.num_pads = len(hl.fingertip_bodies)
        self.max_episode_length = self.cfg.termination.episode_length
        self.episode_length_buf = torch.zeros(N, dtype=torch.long, device=dev)
        self.goal_steps = torch.zeros(N, dtype=torch.long, device=dev)
        """Control steps since the current goal was drawn, (N,)."""
        self.hand_coords = torch.tensor(hl.joint_coords, device=dev)
        self.hand_dofs = torch.tensor(hl.joint_dofs, device=dev)
        self.lower = torch.tensor(hl.lower, device=dev)
        self.upper = torch.tensor(hl.upper, device=dev)
        self._to_unit = (2.0 / (self.upper - self.lower), -1.0 - 2.0 * self.lower / (self.upper - self.lower))
        """(scale, offset) of :meth:`normalize_joint`: one fused multiply-add per call."""
        self.nominal_q = torch.tensor(hl.nominal_q, device=dev)
        self.nominal_norm = self.normalize_joint(self.nominal_q).expand(N, -1)
        self.effort_limit = torch.tensor(hl.effort_limit, device=dev)
        pj = hl.passive
        self.passive_coords = None if pj is None else torch.tensor(pj.coords, device=dev)
        """Coordinates of the passive joints (no action drives them; ``HandSpec.passive_joints``), or ``None``."""
        self._posture_coords = self.hand_coords if pj is None else torch.cat((self.hand_coords, self.passive_coords))
        """Every hand coordinate :meth:`set_hand_posture` writes: actuated, then passive."""
        if pj is not None:
            self._passive_map = (torch.tensor(pj.map, device=dev).T, torch.tensor(pj.offset, device=dev))
            """(actuated -> passive coefficients (J, P), offsets (P,)): where a start posture puts them."""
            lo, hi = torch.tensor(pj.lower, device=dev), torch.tensor(pj.upper, device=dev)
            self._passive_limits, self._passive_unit = (lo, hi), (2.0 / (hi - lo), -1.0 - 2.0 * lo / (hi - lo))
        self.obj_coord, self.obj_dof, self.obj_body = wl.object_coord, wl.object_dof, wl.object_body
        self.fingertip_body_idx = torch.tensor(hl.fingertip_bodies, device=dev)

        # per-world object properties (before randomization)
        spec_t = lambda attr: torch.tensor([getattr(s, attr) for s in self.object_specs], device=dev)  # noqa: E731
        self.object_scale = torch.ones(N, device=dev)
        self.object_mass = spec_t("mass")[self.world_object]
        self.object_friction = spec_t("friction")[self.world_object]
        self.object_longest_side = spec_t("longest_side")[self.world_object]
        self.is_sphere = torch.tensor([s.family == "sphere" for s in self.object_specs], device=dev)[self.world_object]
        """Whether each world's object is a sphere (its orientation at reset is arbitrary), (N,)."""

        # action, target and history buffers
        self.actions = torch.zeros(N, J, device=dev)
        self.prev_actions = torch.zeros(N, J, device=dev)
        self.joint_target = self.nominal_q.repeat(N, 1)
        """Smoothed servo targets u [rad] sent during the last step, shape (N, J)."""
        self._hist: dict[str, torch.Tensor] = {}
        """History buffers of the student state, one per frame term, (N, history, dim); made at the first reset."""
        self.obs_layout: dict[str, dict[str, slice]] = {"student": {}}
        """Channel slices of each observation group, e.g. ``obs_layout['student']['tactile_force']``."""
        taxels = self.cfg.tactile.taxels
        if taxels is not None:
            self.obs_layout["student_taxels"] = {"taxels": slice(0, self.num_pads * taxels.rows * taxels.cols * 3)}
        self.success = torch.zeros(N, dtype=torch.bool, device=dev)
        self.dropped = torch.zeros(N, dtype=torch.bool, device=dev)
        self.stats = EpisodeStats(N, dev)
        """Sums of what finished episodes and attempts measured (read by :meth:`pop_episode_log`)."""
        self._nonfinite_count = torch.zeros((), dtype=torch.long, device=dev)
        self.latency = Latency(self.cfg.randomization, N, dev)
        """Per-world observation, tactile, taxel and action delays (``randomization.*_delay``; none by default)."""
        self._taxel_obs: torch.Tensor | None = None
        """The taxel grids as the policy reads them (delayed by ``taxel_delay``), (N, pads * rows * cols * 3)."""

    def _make_terms(self) -> None:
        """The palm-frame kinematics, the action term and the episode sums of the reward terms.

        Raises:
            ValueError: If ``action.relative_joints`` names joints the robot does not have.
        """
        cfg, dev = self.cfg, self.device
        self.kinematics = PalmFrame(
            self.scene,
            palm_frame=torch.tensor(self.scene.hand_layout.palm_frame, device="cpu"),
            fingertip_bodies=self.fingertip_body_idx,
            joint_coords=self.hand_coords,
            joint_dofs=self.hand_dofs,
            unit=self._to_unit,
            effort_limit=self.effort_limit,
        )
        """The palm-frame state of hand and object after each step (one Warp kernel, :meth:`_update_kinematics`)."""
        joint_names = list(self.hand.joint_names)
        unknown = sorted(set(cfg.action.relative_joints) - set(joint_names))
        if unknown:
            raise ValueError(f"invalid env config: action.relative_joints {unknown} are not joints of the robot")
        self.relative_joint_mask = torch.tensor([n in cfg.action.relative_joints for n in joint_names], device=dev)
        """Joints driven by target increments (an arm), (J,)."""
        self.action_term = JointTargetAction(
            cfg.action, lower=self.lower, upper=self.upper, relative_mask=self.relative_joint_mask
        )
        self._episode_sums = torch.zeros(self.num_envs, len(self._reward_names), device=dev)
        """Weighted reward terms summed over the current episode, (N, terms)."""

    # ------------------------------------------------------------------ task hooks
    def _setup_task(self) -> None:
        """Create the task's state (goals, commands, accumulators, curricula); nothing by default.

        Called once by the constructor after the scene, the buffers, the start-up randomization (e.g.
        ``object_scale``) and the first kinematics exist, and before the first reset, which calls the other
        hooks (:meth:`_initial_states`, :meth:`_reset_task`, :meth:`_frame_terms`, :meth:`_task_observation`).
        """

    @abstractmethod
    def _task_observation(self) -> torch.Tensor:
        """The ``goal`` group, (N, goal_dim)."""

    @abstractmethod
    def _reset_task(self, mask: torch.Tensor) -> None:
        """Episode start of the masked worlds (after their state was reset): first goals/commands, task state.

        Fixed shapes: write with ``torch.where(mask, new, old)``, never index by the mask.
        """

    def _next_goal(self, mask: torch.Tensor) -> None:
        """A new goal for the masked worlds while their episode goes on (a goal reached or timed out).

        Tasks whose goals continue past success (``termination.continue_after_success``) override this.
        """

    @abstractmethod
    def _update_task(self) -> None:
        """Task state after a physics step: errors, ``self.success`` (the current goal is reached)."""

    def _on_attempts(self, attempt_end: torch.Tensor, success: torch.Tensor) -> None:
        """The goal attempts that ended this step (``success``: reached), (N,) bool each; e.g. for a curriculum.

        An attempt ends when its goal is reached or abandoned: a drop, the goal's time-out, the episode's
        end or a physics reset.
        """

    def _task_extras(self) -> dict[str, torch.Tensor]:
        """Task-specific per-world tensors for ``extras`` (taken before the done worlds are reset)."""
        return {}

    def _episode_metrics(self) -> dict[str, torch.Tensor]:
        """Per-world values at episode end, averaged over finished episodes in the log (``Metrics/<name>``)."""
        return {}

    def _log_state(self) -> dict[str, torch.Tensor]:
        """Per-world state averaged over the worlds of a partition when the log is read (e.g. curricula)."""
        return {}

    def _frame_terms(self) -> dict[str, torch.Tensor]:
        """The per-frame channels of the student state, in order; each is kept for ``observation.history`` frames."""
        return {
            "q": obs_terms.joint_pos_norm(self),
            "u": obs_terms.joint_target_norm(self),
            "tactile_force": obs_terms.tactile_force(self),
            "tactile_position": obs_terms.tactile_position(self),
        }

    def _privileged_observation(self) -> torch.Tensor:
        """The ``privileged`` group (teacher-only state), (N, dim).

        A hand with passive joints adds their positions (normalized over their limits): the student state leaves
        them out (a real hand's coupled joints often have no encoder), the teacher may know them.
        """
        terms = [obs_terms.object_state(self), obs_terms.object_properties(self), obs_terms.fingertip_poses(self)]
        if self.passive_coords is not None:
            scale, offset = self._passive_unit
            terms.append(torch.addcmul(offset, self.scene.joint_q[:, self.passive_coords], scale))
        return torch.cat(terms, -1)

    def _initial_states(self) -> tuple[torch.Tensor, ...]:
        """Fresh start states for every world: q, u [rad] (N, J), object position, orientation, world frame."""
        return events.in_hand_initial_states(self)

    # ------------------------------------------------------------------ VecEnv
    def get_observations(self) -> TensorDict:
        """Current observations (the groups ``student``, ``goal``, ``object_cue``, ``privileged``, ``critic``).

        With ``tactile.taxels`` also ``student_taxels``: the current taxel grids (:attr:`tactile_taxels`, flattened).
        """
        return self._obs

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        """Apply normalized joint targets in [-1, 1] for one control period (see the module docstring)."""
        if actions.shape != (self.num_envs, self.num_actions):
            raise ValueError(f"actions must have shape {(self.num_envs, self.num_actions)}, got {tuple(actions.shape)}")
        self.prev_actions = self.actions
        actions = self.latency.delayed("action", "action", actions.to(self.device))
        self.actions, self.joint_target, bad_actions = self.action_term(actions, self.joint_target)
        self.scene.joint_target_q[:, self.hand_coords] = self.joint_target
        events.apply_pushes(self)
        self.scene.step()
        overflow = self.scene.take_overflow()
        self.episode_length_buf += 1
        self.goal_steps += 1

        nonfinite = self._update_kinematics(detect_blowups=True)
        self._nonfinite_count += nonfinite.sum()
        self._update_task()
        self.success &= ~nonfinite
        self.dropped = self._detect_drops() & ~nonfinite & ~self.success
        terms = torch.stack([f(self) for f in self._reward_funcs], dim=-1) * self._reward_weights
        terms = torch.nan_to_num(terms, nan=0.0, posinf=0.0, neginf=0.0).masked_fill(nonfinite[:, None], 0.0)
        self._episode_sums += terms
        reward = terms.sum(-1)

        t = self.cfg.termination
        continuing = t.continue_after_success
        terminated = self.dropped | nonfinite | (self.success & (not continuing))
        time_out = (self.episode_length_buf >= self.max_episode_length) & ~terminated
        done = terminated | time_out
        if continuing:  # a reached or expired goal is replaced by the next one; the episode goes on
            expired = (self.goal_steps >= t.goal_timeout) & ~self.success if t.goal_timeout > 0 else None
            new_goal = (self.success if expired is None else self.success | expired) & ~done
            attempt_end = done | new_goal
        else:
            attempt_end = done
        self._on_attempts(attempt_end, self.success & attempt_end)

        extras: dict = {
            "time_outs": time_out,
            "success": self.success.clone(),
            "drop": self.dropped.clone(),
            "nonfinite": nonfinite,
            "episode_length": self.episode_length_buf.clone(),
            **self._task_extras(),
        }
        self._push_frame()
        self._record_episodes(done, time_out, nonfinite, bad_actions, attempt_end, overflow)
        if continuing:
            self._next_goal(new_goal)
            self.goal_steps.masked_fill_(new_goal, 0)
        self._reset_envs(done)
        self._obs = self._compute_observations()
        return self._obs, reward, done.long(), extras

    # ------------------------------------------------------------------ episode statistics
    def _record_episodes(
        self,
        done: torch.Tensor,
        time_out: torch.Tensor,
        nonfinite: torch.Tensor,
        bad_actions: torch.Tensor,
        attempt_end: torch.Tensor,
        overflow: tuple[torch.Tensor, torch.Tensor],
    ) -> None:
        """Add what ended this step to :attr:`stats` (device only) and clear the finished episodes' sums."""
        d = done.float()
        channels = {
            "episodes": d,
            "attempts": attempt_end.float(),
            "attempt_success": (self.success & attempt_end).float(),
            "end/success": (self.success & done).float(),
            "end/drop": (self.dropped & done).float(),
            "end/time_out": (time_out & done).float(),
            "end/nonfinite": (nonfinite & done).float(),
            "episode/episode_length": self.episode_length_buf * d,
            "count/nonfinite_actions": bad_actions.float(),
            "count/constraint_overflow": overflow[0].float(),
            "count/contact_overflow": overflow[1].float(),
        }
        ended = self._episode_sums * d[:, None]
        for j, name in enumerate(self._reward_names):
            channels[f"reward/{name}"] = ended[:, j]
        for name, value in self._episode_metrics().items():
            channels[f"episode/{name}"] = torch.nan_to_num(value.float()) * d
        self.stats.add(channels)
        self._episode_sums.masked_fill_(done[:, None], 0.0)

    def pop_episode_log(self, partitions: int = 1) -> tuple[dict[str, float], list[dict[str, float]]]:
        """Scalars of the episodes and attempts finished since the last call, then reset (one host read).

        Args:
            partitions: Also report per strided partition (world ``i`` in partition ``i % partitions``; the
                teacher partitions of the eight-teacher mode).

        Returns:
            (all worlds, one dict per partition). Keys: ``Episode_Reward/<term>`` (mean episode sum),
            ``Episode_Termination/{success,drop,time_out}`` (fractions of finished episodes),
            ``Episode_Termination/nonfinite`` (physics resets), ``Metrics/episode_length`` and the task's
            ``Metrics/*``, ``Attempts/success_rate`` (goals reached / goals attempted), ``Attempts/count``,
            ``Actions/nonfinite`` (non-finite action entries), ``Physics/constraint_overflow`` (world-steps whose
            physics needed more constraint rows than ``sim.njmax``: contacts were dropped),
            ``Physics/contact_overflow`` (world-steps of physics steps whose contacts outgrew the shared contact
            buffers, ``sim.nconmax`` or the collision pipeline's: contacts were dropped) and the task's state
            (e.g. ``Curriculum/*``).
        """
        sums = self.stats.pop(partitions)
        state = {k: v.view(-1, partitions).mean(0).cpu() for k, v in self._log_state().items()}
        if not sums:
            return {}, [{} for _ in range(partitions)]

        def scalars(s: dict[str, torch.Tensor], st: dict[str, torch.Tensor]) -> dict[str, float]:
            out: dict[str, float] = {k: float(v) for k, v in st.items()}
            episodes, attempts = float(s["episodes"]), float(s["attempts"])
            out["Attempts/count"] = attempts
            out["Episode_Termination/nonfinite"] = float(s["end/nonfinite"])
            out["Actions/nonfinite"] = float(s["count/nonfinite_actions"])
            out["Physics/constraint_overflow"] = float(s["count/constraint_overflow"])
            out["Physics/contact_overflow"] = float(s["count/contact_overflow"])
            if attempts > 0:
                out["Attempts/success_rate"] = float(s["attempt_success"]) / attempts
            if episodes > 0:
                for name, value in s.items():
                    kind, _, key = name.partition("/")
                    if kind == "reward":
                        out[f"Episode_Reward/{key}"] = float(value) / episodes
                    elif kind == "end" and key != "nonfinite":
                        out[f"Episode_Termination/{key}"] = float(value) / episodes
                    elif kind == "episode":
                        out[f"Metrics/{key}"] = float(value) / episodes
            return out

        total = scalars({k: v.sum() for k, v in sums.items()}, {k: v.mean() for k, v in state.items()})
        parts = [
            scalars({k: v[p] for k, v in sums.items()}, {k: v[p] for k, v in state.items()}) for p in range(partitions)
        ]
        return total, parts

    # ------------------------------------------------------------------ helpers
    @property
    def tactile(self) -> tuple[torch.Tensor, torch.Tensor]:
        """(pad forces [N] (N, pads), contact positions [m] in each pad's frame (N, pads, 3)), thumb first.

        Both are zero on a pad below the contact threshold: the force says whether the position is valid.
        """
        return self.scene.tactile_force, self.scene.tactile_position

    @property
    def tactile_taxels(self) -> torch.Tensor | None:
        """Taxel grids [N] of every pad, (N, pads, rows, cols, 3), thumb first; ``None`` without ``tactile.taxels``.

        Channels: normal pressure (>= 0), then the tangential force on the pad along the grid's row axis and
        across it, in the pad's grid frame (:class:`~tacbpm_tasks.config.TaxelCfg`). Zero on a pad that reports
        no contact (:attr:`tactile`'s force is zero).
        """
        return self.scene.tactile_taxels

    @property
    def taxel_grid(self) -> tuple[int, int, int] | None:
        """(pads, rows, cols) of the taxel grids (:attr:`tactile_taxels`); ``None`` without ``tactile.taxels``."""
        taxels = self.cfg.tactile.taxels
        return None if taxels is None else (self.num_pads, taxels.rows, taxels.cols)

    def snapshot(self) -> dict[str, torch.Tensor]:
        """What a recording (``tacbpm-play --record``) and the viewer keep of the current step, live tensors.

        ``joint_q`` (N, coords) [rad], ``joint_targets`` (N, J) [rad], ``object_pose`` (N, 7) position [m] and
        quaternion (xyzw) in the world, ``tactile_force`` (N, pads) [N], ``tactile_position`` (N, pads, 3) [m],
        ``goal`` (N, goal_dim) as the policy reads it, ``goal_orientation`` (N, 4) where the task has a goal
        orientation, ``taxels`` (N, pads, rows, cols, 3) [N] with taxel grids, ``delays`` (N, 4) each world's
        (obs, tactile, taxel, action) delay [control steps] when any ``randomization.*_delay`` is on. The frames are
        the simulation's own (undelayed); a dry run delays them as the policy read them (``delays``).
        """
        out = {
            "joint_q": self.scene.joint_q,
            "joint_targets": self.joint_target,
            "object_pose": torch.cat((self.object_pos, self.object_quat), -1),
            "tactile_force": self.scene.tactile_force,
            "tactile_position": self.scene.tactile_position,
            "goal": self.get_observations()["goal"],
        }
        if getattr(self, "goal_quat", None) is not None:
            out["goal_orientation"] = self.goal_quat
        if self.tactile_taxels is not None:
            out["taxels"] = self.tactile_taxels
        if self.latency.active:
            out["delays"] = self.latency.as_tensor()
        return out

    def show_snapshot(self, frame: dict) -> None:
        """Put a recorded step's goal orientation, pad forces and grids back (what a replay's video draws).

        ``frame`` holds :meth:`snapshot`'s arrays (numpy or torch); entries this environment has no place for
        (another grid, no goal orientation) are left out.
        """
        places = {
            "tactile_force": self.scene.tactile_force,
            "goal_orientation": getattr(self, "goal_quat", None),
            "taxels": self.tactile_taxels,
        }
        for key, place in places.items():
            if key in frame and place is not None:
                value = torch.as_tensor(frame[key], dtype=torch.float32, device=self.device)
                if value.shape == place.shape:
                    place.copy_(value)

    @property
    def joint_armature(self) -> torch.Tensor:
        """Rotor armature [kg·m²] of each actuated joint (the dominant inertia of a geared servo), (J,)."""
        return events.model_view(self, "joint_armature")[0, self.hand_dofs]

    def normalize_joint(self, q: torch.Tensor) -> torch.Tensor:
        """Map joint values [rad] to [-1, 1] over the joint limits."""
        scale, offset = self._to_unit
        return torch.addcmul(offset, q, scale)

    def _update_kinematics(self, *, detect_blowups: bool = False) -> torch.Tensor | None:
        """Cache the palm-frame state that observations and rewards read (see :class:`PalmFrameState`).

        With ``detect_blowups`` (right after the physics) first find the worlds whose physics produced
        non-finite values or joint speeds above ``sim.kinematics.MAX_SANE_VELOCITY`` and return them, (N,) bool;
        every non-finite value is zeroed and those worlds' joint velocities with it, so no NaN reaches a
        reduction before the reset rewrites them. Done for all worlds in the same kernel, without asking
        whether any is bad: the host never waits here.
        """
        k, bad = self.kinematics(self.joint_target, detect=detect_blowups)
        self.palm_pos, self.palm_quat = k.palm_pos, k.palm_quat
        self.object_pos, self.object_quat = k.object_pos, k.object_quat
        self.object_linvel, self.object_angvel = k.object_linvel, k.object_angvel
        self.fingertip_pos, self.fingertip_quat = k.fingertip_pos, k.fingertip_quat
        self.joint_pos, self.joint_pos_norm = k.joint_pos, k.joint_pos_norm
        self.joint_vel, self.joint_torque = k.joint_vel, k.joint_torque
        return bad

    @property
    def nonfinite_resets(self) -> int:
        """Worlds reset because their physics produced non-finite or runaway values (since start)."""
        return int(self._nonfinite_count)

    def _detect_drops(self) -> torch.Tensor:
        t = self.cfg.termination
        return (self.object_pos[:, 2] < -t.drop_height) | (self.object_pos[:, :2].norm(dim=-1) > t.max_distance)

    def _compute_observations(self) -> TensorDict:
        student = torch.cat([h.flatten(1) for h in self._hist.values()], dim=-1)
        goal = self._task_observation()
        cue = obs_terms.object_longest_side(self)
        privileged = self._privileged_observation()
        critic = torch.cat((student, goal, privileged), -1)
        groups = {"student": student, "goal": goal, "object_cue": cue, "privileged": privileged, "critic": critic}
        if self._taxel_obs is not None:
            groups["student_taxels"] = self._taxel_obs
        return TensorDict(groups, batch_size=[self.num_envs], device=self.device)

    def _push_frame(self, fill: torch.Tensor | None = None) -> None:
        """Append the newest frame to every world's history.

        With ``fill``, write it into every slot of the masked worlds instead (episode start), others unchanged.
        The frame is what the policy reads: each term late by its world's delay (:attr:`latency`), and so are the
        taxel grids.
        """
        frame = self._frame_terms()
        if self.latency.active:
            frame = {k: self.latency.delayed(k, self.latency.kind_of(k), v, fill) for k, v in frame.items()}
        if self.tactile_taxels is not None:  # without a taxel delay: the view of the reported grids itself
            self._taxel_obs = self.latency.delayed("taxels", "taxel", obs_terms.tactile_taxels(self), fill)
        if not self._hist:
            H, start = self.cfg.observation.history, 0
            for key, value in frame.items():
                self._hist[key] = torch.zeros(self.num_envs, H, value.shape[-1], device=self.device)
                self.obs_layout["student"][key] = slice(start, start + H * value.shape[-1])
                start += H * value.shape[-1]
        for key, buf in self._hist.items():
            new = frame[key].unsqueeze(1)
            if fill is None:
                buf.copy_(torch.cat((buf[:, 1:], new), dim=1))
            else:
                buf.copy_(torch.where(fill[:, None, None], new.expand_as(buf), buf))

    # ------------------------------------------------------------------ resets
    def _load_grasp_caches(self) -> list:
        caches = []
        for spec in self.object_specs:
            cache = load_grasps(spec.name, self.hand) if self.cfg.use_grasp_cache else None
            if cache is None and self.cfg.use_grasp_cache:
                robot = "" if self.cfg.scene.robot is None else " --robot <your HandSpec YAML>"
                warnings.warn(
                    f"no grasp cache for '{spec.name}' with this hand; `tacbpm-grasps --objects '{spec.name}'{robot}` "
                    "makes one. Until then episodes start by dropping the object onto the palm",
                    stacklevel=3,
                )
            caches.append(cache)
        return caches

    def set_hand_posture(self, q: torch.Tensor, mask: torch.Tensor | None = None) -> None:
        """Put the actuated joints at ``q`` [rad] (N, J), the passive ones where their couplings put them.

        In the masked worlds (``None``: all); the physics state only (a reset of the worlds follows).
        """
        jq, coords = self.scene.joint_q, self._posture_coords
        if self.passive_coords is not None:
            coefficients, offset = self._passive_map
            q = torch.cat((q, torch.clamp(torch.addmm(offset, q, coefficients), *self._passive_limits)), -1)
        jq[:, coords] = q if mask is None else torch.where(mask[:, None], q, jq[:, coords])

    def _reset_envs(self, mask: torch.Tensor) -> None:
        """Start new episodes in the masked worlds (every world is written; the others keep their values)."""
        sc, m = self.scene, mask[:, None]
        q, u, pos, quat = self._initial_states()
        self.set_hand_posture(q, mask)
        obj = slice(self.obj_coord, self.obj_coord + 7)
        sc.joint_q[:, obj] = torch.where(m, torch.cat((pos, quat), -1), sc.joint_q[:, obj])
        sc.joint_qd.masked_fill_(m, 0.0)
        sc.joint_target_q[:, self.hand_coords] = torch.where(m, u, sc.joint_target_q[:, self.hand_coords])
        sc.reset_worlds(mask)
        self.joint_target = torch.where(m, u, self.joint_target)
        start_actions = torch.where(self.relative_joint_mask, 0.0, self.normalize_joint(u))
        self.actions = torch.where(m, start_actions, self.actions)
        self.prev_actions = torch.where(m, start_actions, self.prev_actions)
        self.episode_length_buf.masked_fill_(mask, 0)
        self.goal_steps.masked_fill_(mask, 0)
        if self.latency.active:  # this episode's delays; its buffers start full of its first values
            self.latency.draw(mask, self.rng)
            self.latency.delayed("action", "action", start_actions, fill=mask)
        self._update_kinematics()
        self.object_start_pos = torch.where(m, self.object_pos, self.object_start_pos)
        self._reset_task(mask)
        self._push_frame(fill=mask)

    def reset_worlds(self, mask: torch.Tensor) -> TensorDict:
        """Reset the worlds of ``mask`` (N,) now, outside a step (the viewer's reset); returns the observations."""
        self._reset_envs(mask)
        self._obs = self._compute_observations()
        return self._obs

    # ------------------------------------------------------------------ randomization
    @property
    def _joint_ke(self) -> torch.Tensor:
        """Servo stiffness of each actuated joint per world (randomized), (N, J)."""
        return events.model_view(self, "joint_target_ke")[:, self.hand_dofs]

    @property
    def _joint_kd(self) -> torch.Tensor:
        """Servo damping of each actuated joint per world (randomized), (N, J)."""
        return events.model_view(self, "joint_target_kd")[:, self.hand_dofs]

    def _model_view(self, name: str) -> torch.Tensor:
        """Torch view of a per-DOF/per-body/per-shape model array, reshaped to (N, per_world, ...)."""
        return events.model_view(self, name)

    # ------------------------------------------------------------------ state for checkpoints
    def state_dict(self) -> dict:
        """Environment state that a resumed run must continue from (curricula)."""
        return {}

    def load_state_dict(self, state: dict) -> None:
        """Restore :meth:`state_dict`."""
