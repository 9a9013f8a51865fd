import math

import pytest
import torch
from tensordict import TensorDict

from tacbpm.algorithms.distillation import DistillCfg, LatentDistillation
from tacbpm.models.latent_controller import LatentCfg, LatentController, check_bundle_fits, diag_gaussian_kl
from tacbpm.models.target_residual import TargetResidualMLPModel

SMALL = LatentCfg(hidden_dims=(64, 32), latent_dim=4)


def make(zero=None):
    return LatentController(state_dim=12, goal_dim=4, cue_dim=1, action_dim=3, cfg=SMALL, zero_channels=zero)


def test_shapes_and_deterministic_actions():
    model = make()
    s, g, c = torch.randn(5, 12), torch.randn(5, 4), torch.rand(5, 1)
    h = model.normalize(s)
    mu, log_std = model.encode(h, g, c)
    assert mu.shape == log_std.shape == (5, 4)
    assert model.decode(h, mu).shape == (5, 3)
    assert torch.equal(model.act_encoder(s, g, c), model.decode(h, mu))
    assert torch.equal(model.act_prior(s), model.decode(h, model.prior_params(h)[0]))
    assert (log_std <= SMALL.log_std_max).all() and (log_std >= SMALL.log_std_min).all()


def test_kl_of_known_gaussians_matches_closed_form():
    # q = N(1, 0.5^2), p = N(0, 1): log(1 / 0.5) + (0.25 + 1) / 2 - 1/2
    kl = diag_gaussian_kl(torch.tensor([1.0]), torch.tensor([math.log(0.5)]), torch.tensor([0.0]), torch.tensor([0.0]))
    assert kl.item() == pytest.approx(math.log(2.0) + 0.625 - 0.5, abs=1e-6)
    ref = torch.distributions.kl_divergence(torch.distributions.Normal(0.3, 0.2), torch.distributions.Normal(-0.1, 0.7))
    ours = diag_gaussian_kl(
        torch.tensor([0.3]), torch.tensor([0.2]).log(), torch.tensor([-0.1]), torch.tensor([0.7]).log()
    )
    assert ours.item() == pytest.approx(ref.item(), rel=1e-5)


def test_no_tactile_zeroes_exactly_those_channels_before_normalization():
    model = make(zero=[(8, 12)])
    s = torch.randn(3, 12) + 5.0
    masked = model.mask_state(s)
    assert (masked[:, 8:] == 0).all() and torch.equal(masked[:, :8], s[:, :8])
    model.update_normalizer(s)
    assert (model.normalizer._mean[0, 8:] == 0).all()  # statistics never see the tactile values


def test_smoothness_term_does_not_link_across_a_reset():
    model = make()
    alg = LatentDistillation(model, DistillCfg(num_steps_per_env=2, latent=SMALL), num_envs=2, device="cpu")
    state = torch.randn(2, 2, 12)
    state[1, 0] += 100.0  # env 0 jumps between t=0 and t=1 ...
    keep = torch.tensor([[1.0, 1.0], [0.0, 1.0]])  # ... because it was reset in between
    goal, cue, label = torch.zeros(2, 2, 4), torch.zeros(2, 2, 1), torch.zeros(2, 2, 3)
    with torch.no_grad():
        mu = model.encode(model.normalize(state), goal, cue)[0]
        expected = (mu[1, 1] - mu[0, 1]).square().sum()  # only env 1 contributes
        smooth = alg.losses(state, goal, cue, label, keep, beta=0.0)["smoothness"]
    assert smooth.item() == pytest.approx(expected.item(), rel=1e-5)
    # record() builds that mask from the dones
    alg.record(state[0], goal[0], cue[0], label[0], dones=torch.tensor([1, 0]))
    alg.record(state[1], goal[1], cue[1], label[1], dones=torch.tensor([0, 0]))
    assert alg.keep[1].tolist() == [0.0, 1.0]


def test_distillation_reduces_action_error_on_a_fixed_teacher():
    torch.manual_seed(0)
    model = make()
    cfg = DistillCfg(num_steps_per_env=8, latent=SMALL, learning_rate=3e-3, mini_batch_size=64, smoothness=0.0)
    alg = LatentDistillation(model, cfg, num_envs=32, device="cpu")
    w = torch.randn(12 + 4, 3) * 0.3  # the synthetic teacher: a fixed linear map of state and goal
    first = None
    for _ in range(15):
        for _step in range(cfg.num_steps_per_env):
            s, g = torch.randn(32, 12), torch.randn(32, 4)
            alg.record(s, g, torch.ones(32, 1), torch.cat((s, g), -1) @ w, torch.zeros(32))
        losses = alg.update()
        first = losses["action_mse"] if first is None else first
    assert losses["action_mse"] < 0.5 * first


def test_bundle_round_trips_and_rejects_other_dimensions(tmp_path):
    model = make(zero=[(8, 12)])
    model.update_normalizer(torch.randn(50, 12) * 3 + 1)
    meta = {
        "task": "InHandAnyPose",
        "num_actions": 3,
        "obs_dims": {"student": 12, "goal": 4},
        "joint_names": ["a", "b", "c"],
    }
    model.save_bundle(tmp_path / "prior.pt", meta)
    loaded, meta2 = LatentController.load_bundle(tmp_path / "prior.pt")
    s, g, c = torch.randn(4, 12), torch.randn(4, 4), torch.rand(4, 1)
    assert torch.equal(loaded.act_encoder(s, g, c), model.act_encoder(s, g, c))
    assert torch.equal(loaded.act_prior(s), model.act_prior(s))
    assert loaded.zero_channels == [(8, 12)]
    check_bundle_fits(meta2, meta)
    with pytest.raises(ValueError, match="'student' has 12 dims in the bundle, 13"):
        check_bundle_fits(meta2, {**meta, "obs_dims": {"student": 13, "goal": 4}})
    with pytest.raises(ValueError, match="another hand"):
        check_bundle_fits(meta2, {**meta, "joint_names": ["x", "y", "z"]})
    torch.save({"x": 1}, tmp_path / "other.pt")
    with pytest.raises(ValueError, match="not a tacbpm prior bundle"):
        LatentController.load_bundle(tmp_path / "other.pt")


def test_target_residual_actor_starts_at_the_previous_target():
    obs = TensorDict({"student": torch.rand(6, 20) * 2 - 1, "goal": torch.randn(6, 4)}, batch_size=[6])
    groups = {"actor": ["student", "goal"]}
    dist = {"class_name": "GaussianDistribution", "init_std": 0.5, "std_type": "log"}
    from rsl_rl.modules.distribution import GaussianDistribution

    dist["class_name"] = GaussianDistribution
    actor = TargetResidualMLPModel(
        obs, groups, "actor", 5, offset_slice=(15, 20), hidden_dims=[32], distribution_cfg=dist
    )
    mean = actor(obs)
    assert torch.allclose(mean, obs["student"][:, 15:20], atol=0.05)
    mean.sum().backward()
    assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in actor.mlp.parameters())
    with pytest.raises(ValueError, match="offset slice"):
        TargetResidualMLPModel(obs, groups, "actor", 4, offset_slice=(15, 20), hidden_dims=[32])
    # joints driven by target increments (an arm) get no previous-target offset: they start at zero
    mask = [True, True, True, False, False]
    arm = TargetResidualMLPModel(
        obs, groups, "actor", 5, offset_slice=(15, 20), offset_mask=mask, hidden_dims=[32], distribution_cfg=dist
    )
    mean = arm(obs)
    assert torch.allclose(mean[:, :3], obs["student"][:, 15:18], atol=0.05)
    assert mean[:, 3:].abs().max() < 0.05 and obs["student"][:, 18:20].abs().max() > 0.2
    with pytest.raises(ValueError, match="offset mask"):
        TargetResidualMLPModel(obs, groups, "actor", 5, offset_slice=(15, 20), offset_mask=[True], hidden_dims=[32])
