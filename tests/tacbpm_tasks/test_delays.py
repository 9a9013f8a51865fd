"""Latency (``randomization.*_delay``): what the policy reads is the undelayed signal of k steps before, an episode
never reads the one before it, and a delayed action is the plain one k steps later."""

import pytest
import torch

import tacbpm_tasks
from tacbpm_tasks.config import TaxelCfg
from tacbpm_tasks.mdp.delays import DelayLine

STEPS = 8


def test_a_delay_line_returns_each_worlds_value_from_its_delay_ago_and_a_fill_starts_it_over():
    line = DelayLine(3, 1, max_delay=3, device="cpu")
    line.delay.copy_(torch.tensor([0, 1, 3]))
    line.fill(torch.ones(3, dtype=torch.bool), torch.full((3, 1), -1.0))
    out = [line(torch.full((3, 1), float(t))).squeeze(-1).tolist() for t in range(5)]
    assert out == [[0, -1, -1], [1, 0, -1], [2, 1, -1], [3, 2, 0], [4, 3, 1]]
    line.fill(torch.tensor([False, False, True]), torch.full((3, 1), 9.0))  # world 2's episode starts
    assert line(torch.full((3, 1), 5.0)).squeeze(-1).tolist() == [5, 4, 9]


def make(**randomization):
    cfg = tacbpm_tasks.load_env_cfg("InHandAnyPose", objects=("sphere_0.5",), num_envs=2, device="cpu", seed=3)
    cfg.tactile.taxels = TaxelCfg()
    for key, value in randomization.items():
        setattr(cfg.randomization, key, value)
    return tacbpm_tasks.make_from_cfg(cfg)


def actions(env):
    g = torch.Generator().manual_seed(0)
    return [0.3 * (2 * torch.rand(env.num_envs, env.num_actions, generator=g) - 1) for _ in range(STEPS)]


def newest(env, obs, term):
    """The newest frame of ``term`` in the student history, (N, dim)."""
    sl = env.obs_layout["student"][term]
    return obs["student"][:, sl].view(env.num_envs, env.cfg.observation.history, -1)[:, -1]


@pytest.fixture(scope="module")
def plain():
    env = make()
    seq = [env.get_observations().clone()]
    targets = [env.joint_target.clone()]
    for a in actions(env):
        obs, _, done, _ = env.step(a)
        assert not done.any()
        seq.append(obs.clone())
        targets.append(env.joint_target.clone())
    return env, seq, targets


def test_delayed_observations_are_the_plain_ones_of_k_steps_before(plain):
    env0, seq, _ = plain
    env = make(obs_delay=(2, 2), tactile_delay=(1, 1), taxel_delay=(3, 3))
    assert env.latency.as_tensor().tolist() == [[2, 1, 3, 0]] * 2
    got = [env.get_observations().clone()]
    for a in actions(env):
        obs, _, done, _ = env.step(a)
        assert not done.any()
        got.append(obs.clone())
    for t in range(len(got)):
        for term, k in (("q", 2), ("u", 0), ("tactile_force", 1), ("tactile_position", 1)):
            want = newest(env0, seq[max(0, t - k)], term)  # before the episode had k steps: its first frame
            assert torch.equal(newest(env, got[t], term), want), (term, t)
        assert torch.equal(got[t]["student_taxels"], seq[max(0, t - 3)]["student_taxels"]), t
        assert torch.equal(got[t]["privileged"], seq[t]["privileged"])  # the teacher's state is not delayed
    assert seq[-1]["student_taxels"].abs().sum() > 0  # the grids saw contact: the comparison is not of zeros
    for term in ("q", "tactile_force"):  # the signals moved step to step: a wrong delay would not compare equal
        assert all(not torch.equal(newest(env0, seq[t], term), newest(env0, seq[t + 1], term)) for t in range(STEPS))


def test_a_reset_world_reads_its_own_episode_from_its_first_step(plain):
    env = make(obs_delay=(3, 3), tactile_delay=(2, 2))
    for a in actions(env)[:4]:
        env.step(a)
    mask = torch.tensor([True, False])
    obs = env.reset_worlds(mask).clone()
    first = env.normalize_joint(env.joint_pos)
    assert torch.equal(newest(env, obs, "q")[0], first[0])  # world 0: its new episode's first frame at once
    assert not torch.equal(newest(env, obs, "q")[1], first[1])  # world 1 goes on reading 3 steps late
    obs, *_ = env.step(torch.zeros(2, env.num_actions))
    assert torch.equal(newest(env, obs, "q")[0], first[0])  # still its first frame, not the last episode's


def test_a_delayed_action_sets_the_targets_the_plain_one_set_k_steps_before(plain):
    _, _, targets = plain
    env = make(action_delay=(2, 2))
    got = [env.joint_target.clone()]
    for a in actions(env):
        env.step(a)
        got.append(env.joint_target.clone())
    for t in range(len(got)):
        want = targets[0] if t < 2 else targets[t - 2]  # the start targets held until the first action arrives
        assert torch.allclose(got[t], want, atol=1e-6), t


def test_delays_are_drawn_per_world_within_their_range_and_off_by_default():
    env = tacbpm_tasks.make("InHandAnyPose", object="sphere_0.5", num_envs=64, seed=1)
    assert not env.latency.active and not env.latency.lines and "delays" not in env.snapshot()
    cfg = tacbpm_tasks.load_env_cfg("InHandAnyPose", objects=("sphere_0.5",), num_envs=64, device="cpu", seed=1)
    cfg.randomization.obs_delay = (1, 3)
    env = tacbpm_tasks.make_from_cfg(cfg)
    drawn = env.snapshot()["delays"][:, 0]
    assert set(drawn.tolist()) == {1, 2, 3}
    for bad in ((2, 1), (-1, 0), (0, 21), (0.5, 1)):
        cfg.randomization.obs_delay = bad
        with pytest.raises(ValueError, match="randomization.obs_delay needs whole control steps"):
            cfg.validate()


def test_the_delay_flags_parse_and_survive_a_checkpoints_config():
    from tacbpm.cli.train import parse_args
    from tacbpm.config_io import env_cfg_from_dict, to_plain

    flags = ["--env.randomization.obs-delay", "0", "2", "--env.randomization.action-delay", "1", "1"]
    args = parse_args(["--preset", "teacher_sphere", *flags])
    again = env_cfg_from_dict(to_plain(args.env), what="the run's config")
    assert again.randomization.obs_delay == (0, 2) and again.randomization.action_delay == (1, 1)
    again.validate()
