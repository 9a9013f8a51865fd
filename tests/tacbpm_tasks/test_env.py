"""InHandAnyPose on CPU: shapes, heterogeneous worlds, terminations and non-finite recovery."""

import math

import pytest
import torch
import warp as wp

import tacbpm_tasks
from tacbpm_tasks.assets import tacbpm_hand_constants as hc
from tacbpm_tasks.mdp.quat import quat_angle, quat_conj, quat_mul


@pytest.fixture(scope="module")
def env():
    return tacbpm_tasks.make("InHandAnyPose", object="sphere_0.5,sphere_1.0", num_envs=4, seed=3)


def hold(env):
    """Actions that keep the current servo targets."""
    return env.normalize_joint(env.joint_target).clone()


STUDENT_DIMS = {"InHandAnyPose": 192, "AxisRotation": 192, "GraspAnyPose": 3 * (2 * 29 + 7 + 4 * 3 + 5 + 15)}
"""The paper's 192-D in-hand state; the arm-hand state adds palm pose and object keypoints to 29 joints."""


@pytest.mark.parametrize("task", tacbpm_tasks.list_tasks())
def test_every_registered_task_builds_resets_and_steps(task):
    env = tacbpm_tasks.make(task, num_envs=4)
    J, P, H = len(env.hand.joint_names), len(hc.FINGERTIP_BODIES), env.cfg.observation.history
    assert env.num_actions == J == (29 if task == "GraspAnyPose" else len(hc.JOINT_NAMES))
    g = torch.Generator().manual_seed(0)
    for _ in range(50):
        obs, rew, done, extras = env.step(torch.rand(4, J, generator=g) * 2 - 1)
        assert rew.shape == (4,) and done.shape == (4,) and extras["time_outs"].shape == (4,)
        assert torch.isfinite(rew).all()
    frame = sum(s.stop - s.start for s in env.obs_layout["student"].values()) // H
    assert obs["student"].shape == (4, H * frame) and obs["student"].shape[1] == STUDENT_DIMS[task]
    assert obs["object_cue"].shape == (4, 1)
    extra_privileged = 14 if task == "GraspAnyPose" else 0  # object and goal pose on the table
    assert obs["privileged"].shape == (4, 13 + 3 + 7 * P + extra_privileged)
    assert obs["critic"].shape[1] == obs["student"].shape[1] + obs["goal"].shape[1] + obs["privileged"].shape[1]
    for value in obs.values():
        assert torch.isfinite(value).all()


def test_student_layout_and_goal_quaternion(env):
    obs = env.get_observations()
    layout = env.obs_layout["student"]
    assert [k for k in layout] == ["q", "u", "tactile_force", "tactile_position"]
    assert layout["tactile_force"] == slice(132, 147) and layout["tactile_position"] == slice(147, 192)
    q_newest = obs["student"][:, layout["q"]].view(4, 3, 22)[:, -1]
    assert torch.allclose(q_newest, env.normalize_joint(env.joint_pos), atol=1e-6)
    goal = obs["goal"]
    assert goal.shape == (4, 4) and (goal[:, 3] >= 0).all()
    assert torch.allclose(goal.norm(dim=-1), torch.ones(4), atol=1e-5)


def test_student_history_shifts_every_step(env):
    layout = env.obs_layout["student"]
    before = env.get_observations()["student"].clone()
    obs, _, done, _ = env.step(hold(env))
    kept = done == 0
    for key in ("q", "u", "tactile_force", "tactile_position"):
        old = before[:, layout[key]].view(4, 3, -1)
        new = obs["student"][:, layout[key]].view(4, 3, -1)
        assert torch.equal(new[kept, :2], old[kept, 1:]), key  # frames t-1, t become t-2, t-1
    newest_q = obs["student"][:, layout["q"]].view(4, 3, -1)[:, -1]
    assert torch.allclose(newest_q, env.normalize_joint(env.joint_pos), atol=1e-6)


def test_strided_heterogeneous_objects(env):
    assert env.world_object.tolist() == [0, 1, 0, 1]
    cue = env.get_observations()["object_cue"].squeeze(-1)
    assert cue.tolist() == pytest.approx([0.04, 0.08, 0.04, 0.08])


def test_sphere_leaving_the_hand_triggers_the_drop_termination(env):
    sc = env.scene
    # put world 0's sphere beside the hand: it falls past the palm
    sc.joint_q[0, env.obj_coord : env.obj_coord + 3] = env.palm_pos[0] + torch.tensor([0.0, 0.2, 0.02])
    sc.joint_qd[0] = 0.0
    sc.reset_worlds(torch.tensor([True, False, False, False]))
    dropped = False
    for _ in range(20):
        _, rew, done, extras = env.step(hold(env))
        if extras["drop"][0]:
            dropped = True
            assert done[0] == 1 and not extras["time_outs"][0]
            assert rew[0] < -10.0  # the fall penalty
            break
    assert dropped
    assert env.episode_length_buf[0] == 0  # reset into a new episode
    assert env.object_pos[0, 2] > -env.cfg.termination.drop_height


def test_in_training_a_reached_goal_draws_the_next_and_the_episode_goes_on(env):
    env.pop_episode_log()
    env.goal_quat[1] = env.object_quat[1]
    length = int(env.episode_length_buf[1])
    old_goal = env.goal_quat[1].clone()
    _, rew, done, extras = env.step(hold(env))
    assert extras["success"][1] and done[1] == 0  # a success, and no episode end
    assert int(env.episode_length_buf[1]) == length + 1 and int(env.goal_steps[1]) == 0
    assert not torch.allclose(env.goal_quat[1], old_goal)  # the next goal is drawn ...
    assert env.rot_err[1] > env.curriculum.world_tolerance()[1]  # ... beyond the tolerance
    assert rew[1] > 0.5 * env.cfg.reward["goal_reached"]  # the bonus was paid on the success step
    total, _ = env.pop_episode_log()
    assert total["Attempts/count"] >= 1 and total["Attempts/success_rate"] > 0


def test_in_the_evaluation_setting_success_ends_the_attempt():
    env = tacbpm_tasks.make("InHandAnyPose", object="sphere_0.5", num_envs=2, seed=2, play=True)
    assert env.max_episode_length == env.cfg.termination.goal_timeout == 100
    env.goal_quat[0] = env.object_quat[0]
    _, _, done, extras = env.step(hold(env))
    assert extras["success"][0] and done[0] == 1 and not extras["time_outs"][0]
    assert env.episode_length_buf[0] == 0  # a new attempt started
    total, _ = env.pop_episode_log()
    assert total["Episode_Termination/success"] == 1.0 and total["Attempts/count"] == 1


def test_success_per_attempt_counts_abandoned_goals_as_failures():
    """1 of 4 attempts reaches its goal, 3 goals time out: 0.25, not the 1.0 of "finished episodes"."""
    env = tacbpm_tasks.make("InHandAnyPose", object="sphere_0.5", num_envs=4, seed=4)
    env.pop_episode_log()
    env.goal_quat[0] = env.object_quat[0]
    far = torch.tensor([1.0, 0.0, 0.0, 0.0])  # half a turn away
    env.goal_quat[1:] = quat_mul(far.expand(3, 4), env.object_quat[1:])
    env.goal_steps[1:] = env.cfg.termination.goal_timeout - 1
    _, _, done, extras = env.step(hold(env))
    assert done.sum() == 0 and extras["success"].tolist() == [True, False, False, False]
    assert (env.goal_steps == 0).all()  # four new goals
    total, _ = env.pop_episode_log()
    assert total["Attempts/count"] == 4 and total["Attempts/success_rate"] == 0.25
    assert "Episode_Termination/success" not in total  # no episode ended


def test_time_out_at_the_episode_cap(env):
    env.episode_length_buf[3] = env.max_episode_length - 1
    env.goal_quat[3] = quat_mul(torch.tensor([1.0, 0.0, 0.0, 0.0]), env.object_quat[3])
    env.goal_steps[3] = 0
    _, _, done, extras = env.step(hold(env))
    assert not extras["success"][3] and not extras["drop"][3]  # held still, half a turn from the goal
    assert extras["time_outs"][3] and done[3] == 1 and env.episode_length_buf[3] == 0


def test_non_finite_world_is_reset_and_counted_not_propagated(env):
    before = env.nonfinite_resets
    env.pop_episode_log()
    length_3 = int(env.episode_length_buf[3])
    env.scene.joint_qd[2, 0] = float("nan")
    obs, rew, done, extras = env.step(hold(env))
    assert extras["nonfinite"].tolist() == [False, False, True, False]
    assert done[2] == 1 and rew[2] == 0.0
    assert env.pop_episode_log()[0]["Episode_Termination/nonfinite"] == 1.0
    assert env.nonfinite_resets == before + 1
    for value in obs.values():
        assert torch.isfinite(value).all()
    assert not done[3] and int(env.episode_length_buf[3]) == length_3 + 1  # world 3 carried on untouched
    _, rew, _, extras = env.step(hold(env))
    assert torch.isfinite(rew).all() and not extras["nonfinite"].any()


def test_bad_actions_are_rejected_or_sanitized_and_counted(env):
    with pytest.raises(ValueError, match="actions must have shape"):
        env.step(torch.zeros(4, 21))
    env.pop_episode_log()
    a = hold(env)
    a[0, 0] = float("nan")
    a[2, :3] = float("inf")
    obs, *_ = env.step(a)
    assert torch.isfinite(obs["student"]).all()
    assert env.pop_episode_log()[0]["Actions/nonfinite"] == 4


def test_curriculum_goal_angle_is_bounded(env):
    env._reset_task(torch.ones(4, dtype=torch.bool))
    angle = quat_angle(quat_mul(env.goal_quat, quat_conj(env.object_quat)))
    assert (angle <= env.curriculum.world_max_angle() + 1e-4).all()
    assert (angle >= env.curriculum.world_tolerance()).all()
    assert (env.curriculum.max_angle < math.pi).all()  # training starts with small goals


def test_domain_randomization_applies_per_world_and_stays_finite():
    cfg = tacbpm_tasks.load_env_cfg("InHandAnyPose", objects=("sphere_0.5",), num_envs=4, seed=7)
    r = cfg.randomization
    r.object_scale, r.object_mass, r.object_friction, r.actuator_gain = (0.8, 1.2), (0.8, 1.2), (0.7, 1.3), (0.8, 1.2)
    r.gravity_magnitude, r.gravity_tilt, r.push_probability, r.push_velocity = (9.0, 10.5), 0.2, 0.5, 0.2
    cfg.observation.joint_noise = 0.01
    cfg.tactile.force_noise_rel, cfg.tactile.position_noise, cfg.tactile.dropout = 0.05, 0.001, 0.05
    cfg.tactile.gain_range = (0.9, 1.1)
    env = tacbpm_tasks.make_from_cfg(cfg)
    s = env.object_scale
    assert len(set(s.tolist())) == 4 and ((s >= 0.8) & (s <= 1.2)).all()
    radius = env._model_view("shape_scale")[:, env.scene.layout.object_shapes[0], 0]
    assert torch.allclose(radius, 0.02 * s, atol=1e-6)  # sphere_0.5: 2 cm radius x scale
    mass = env._model_view("body_mass")[:, env.obj_body]
    assert torch.allclose(mass, env.object_mass, rtol=1e-5) and not torch.allclose(mass, torch.full((4,), 0.02))
    assert torch.allclose(env.get_observations()["object_cue"].squeeze(-1), 0.04 * s, atol=1e-6)
    gravity = torch.as_tensor(env.scene.model.gravity.numpy()[:4])
    assert ((gravity.norm(dim=-1) >= 9.0) & (gravity.norm(dim=-1) <= 10.5)).all()
    for _ in range(20):
        obs, rew, _, _ = env.step(env.normalize_joint(env.joint_target))
        assert torch.isfinite(rew).all() and all(torch.isfinite(v).all() for v in obs.values())


def held_sphere_log(steps: int = 3, **sim: object) -> tuple[object, dict[str, float]]:
    """Two sphere_0.5 worlds with the given ``sim`` settings, and the episode log of ``steps`` held steps."""
    cfg = tacbpm_tasks.load_env_cfg("InHandAnyPose", objects=("sphere_0.5",), num_envs=2, device="cpu")
    for key, value in sim.items():
        setattr(cfg.sim, key, value)
    small = tacbpm_tasks.make_from_cfg(cfg)
    small.pop_episode_log()
    for _ in range(steps):
        small.step(hold(small))
    return small, small.pop_episode_log()[0]


def test_constraint_rows_past_njmax_are_counted_and_warned(env):
    """MuJoCo-Warp drops constraint rows past ``sim.njmax`` silently; the env counts the worlds it happened in."""
    from tacbpm.runners.progress import warn_env_counts

    env.pop_episode_log()
    for _ in range(3):
        env.step(hold(env))
    clean = env.pop_episode_log()[0]
    assert clean["Physics/constraint_overflow"] == 0.0 and clean["Physics/contact_overflow"] == 0.0
    assert not any(flags.any() for flags in env.scene.take_overflow())
    small, scalars = held_sphere_log(njmax=4)  # a sphere held in the hand needs far more rows than this
    assert small.scene.njmax == 4
    assert scalars["Physics/constraint_overflow"] == 6.0  # both worlds, every step
    with pytest.warns(RuntimeWarning, match="env.sim.njmax"):
        warned = warn_env_counts(scalars, frozenset())
    assert warned == {"Physics/constraint_overflow"}
    assert warn_env_counts(scalars, warned) == warned  # once per run


def test_contacts_past_nconmax_are_counted_and_warned():
    """Contacts past the solver's buffer are dropped; every world of such a step is counted (the buffer is shared)."""
    from tacbpm.runners.progress import warn_env_counts

    _, scalars = held_sphere_log(nconmax=1)  # a held sphere touches the palm and several fingers
    assert scalars["Physics/contact_overflow"] == 6.0  # both worlds, every step
    with pytest.warns(RuntimeWarning, match="env.sim.nconmax"):
        assert warn_env_counts(scalars, frozenset()) >= {"Physics/contact_overflow"}


def test_overflow_in_any_substep_is_counted():
    """The solver's overflow bits hold its latest physics step only; one early in a control step still counts."""
    import mujoco_warp

    cfg = tacbpm_tasks.load_env_cfg("InHandAnyPose", objects=("sphere_0.5",), num_envs=2, device="cpu")
    cfg.sim.use_graph = False  # so the wrapped solver step below runs at every substep
    env = tacbpm_tasks.make_from_cfg(cfg)
    scene, calls = env.scene, []
    real_step = scene.solver.step

    def step_overflowing_first_substep(*args, **kwargs):
        real_step(*args, **kwargs)
        if len(calls) % scene.sim_cfg.substeps == 0:  # world 1 overflows in the first substep only
            wp.to_torch(scene.observables.overflow)[1] |= int(mujoco_warp.OverflowType.NEFC)
        calls.append(1)

    scene.solver.step = step_overflowing_first_substep
    env.pop_episode_log()
    for _ in range(2):
        env.step(hold(env))
    assert len(calls) == 2 * scene.sim_cfg.substeps
    scalars = env.pop_episode_log()[0]
    assert scalars["Physics/constraint_overflow"] == 2.0 and scalars["Physics/contact_overflow"] == 0.0


def test_setup_task_runs_before_the_first_reset():
    from tacbpm_tasks.envs.in_hand_any_pose import InHandAnyPoseEnv

    class OrderedEnv(InHandAnyPoseEnv):
        def _setup_task(self):
            self.calls = ["setup"]
            self.setup_saw_history = bool(self._hist)  # no reset has pushed a frame yet
            self.resets = torch.zeros(self.num_envs)
            super()._setup_task()

        def _reset_task(self, mask):
            self.calls.append("reset")
            self.resets += mask.float()
            super()._reset_task(mask)

        def _task_observation(self):
            self.calls.append("observe")
            return torch.cat((super()._task_observation(), self.resets[:, None]), -1)

    env = OrderedEnv(tacbpm_tasks.load_env_cfg("InHandAnyPose", num_envs=2))
    assert env.calls[:3] == ["setup", "reset", "observe"] and not env.setup_saw_history
    assert env.get_observations()["goal"][:, -1].tolist() == [1.0, 1.0]  # the first reset saw the task's state
