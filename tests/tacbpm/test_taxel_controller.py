"""The taxel latent controller (``LatentCfg.tactile = "taxels"``): the grids through a shared per-pad CNN."""

import pytest
import torch
from tensordict import TensorDict

from tacbpm.algorithms.distillation import DistillCfg, LatentDistillation
from tacbpm.models.latent_controller import LatentCfg, LatentController, TaxelEncoder
from tacbpm.models.residual_latent_actor import ResidualLatentActor

GRID = (5, 4, 3)  # pads, rows, cols
TAXELS = 5 * 4 * 3 * 3
SMALL = LatentCfg(hidden_dims=(64, 32), latent_dim=4, tactile="taxels", taxel_channels=(4, 8), taxel_features=3)


def make(zero=None, cfg=SMALL):
    return LatentController(
        state_dim=12, goal_dim=4, cue_dim=1, action_dim=3, cfg=cfg, zero_channels=zero, taxel_grid=GRID
    )


def obs(n=6, seed=0):
    g = torch.Generator().manual_seed(seed)
    grids = torch.rand(n, *GRID, 3, generator=g)
    return TensorDict(
        {
            "student": torch.randn(n, 12, generator=g),
            "student_taxels": grids.flatten(1),
            "goal": torch.randn(n, 4, generator=g),
            "object_cue": torch.rand(n, 1, generator=g),
        },
        batch_size=[n],
    )


def test_the_state_is_the_student_then_the_grids_and_h_carries_their_features():
    model, o = make(), obs()
    state = model.state_of(o)
    assert model.obs_groups == ["student", "student_taxels"]
    assert state.shape == (6, model.input_dim) == (6, 12 + TAXELS)
    assert torch.equal(state[:, 12:], o["student_taxels"])
    h = model.normalize(state)
    assert h.shape == (6, model.h_dim) == (6, 12 + 5 * 3)
    assert model.act_prior(state).shape == (6, 3)
    # leading dims of a rollout (T, n, ·) go through the same way
    assert torch.allclose(model.normalize(state.view(2, 3, -1)).view(6, -1), h, atol=1e-6)
    with pytest.raises(KeyError, match="student_taxels"):
        model.state_of({"student": o["student"]})


def test_the_pads_share_one_encoder_and_a_pad_feature_moves_only_with_its_grid():
    enc = TaxelEncoder(GRID, (4, 8), 3, "elu")
    grids = torch.rand(2, *GRID, 3)
    base = enc(grids).view(2, 5, 3)
    swapped = grids[:, [1, 0, 2, 3, 4]]
    assert torch.allclose(enc(swapped).view(2, 5, 3), base[:, [1, 0, 2, 3, 4]], atol=1e-6)
    moved = grids.clone()
    moved[:, 3, 0, 0, 0] += 1.0  # press one taxel of pad 3
    diff = (enc(moved).view(2, 5, 3) - base).abs().sum(-1)
    assert (diff[:, 3] > 0).all() and (diff[:, [0, 1, 2, 4]] == 0).all()


def test_where_on_the_pad_the_load_sits_changes_the_action():
    model, o = make(), obs(n=1)
    grids = torch.zeros(1, *GRID, 3)
    grids[0, 0, 0, 0, 0] = 1.0
    a = model.act_prior(torch.cat((o["student"], grids.flatten(1)), -1))
    grids = torch.zeros(1, *GRID, 3)
    grids[0, 0, 3, 2, 0] = 1.0  # the same load at the opposite corner
    b = model.act_prior(torch.cat((o["student"], grids.flatten(1)), -1))
    assert not torch.allclose(a, b)


def test_the_no_tactile_mask_zeroes_the_grids_before_their_statistics():
    model = make(zero=[(8, 12), (12, 12 + TAXELS)])
    state = model.state_of(obs())
    other = state.clone()
    other[:, 12:] = torch.rand_like(other[:, 12:]) * 5
    assert torch.equal(model.act_prior(state), model.act_prior(other))
    model.update_normalizer(state)
    assert (model.taxel_normalizer._mean == 0).all()


def test_per_channel_statistics_of_the_grids():
    model = make()
    o = obs(n=64)
    grids = o["student_taxels"].view(64, *GRID, 3)
    grids[..., 0] *= 4.0  # pressure larger than the shears
    model.update_normalizer(model.state_of(o))
    mean = model.taxel_normalizer.mean
    assert mean.shape == (3,)
    assert torch.allclose(mean, grids.reshape(-1, 3).mean(0), atol=1e-5)


def test_a_grid_only_teacher_is_learnt_by_the_taxel_student_and_not_by_the_pads_student():
    """The label depends only on where pad 0 is pressed: the pads state cannot tell, the grids can."""

    def teacher_batch(n, gen):
        rows = torch.randint(0, GRID[1], (n,), generator=gen)
        grids = torch.zeros(n, *GRID, 3)
        grids[torch.arange(n), 0, rows, 1, 0] = 1.0
        label = torch.stack((rows.float() / 3 - 0.5, torch.zeros(n), torch.zeros(n)), -1)
        return torch.randn(n, 12, generator=gen) * 0.1, grids.flatten(1), label

    def distill(cfg, grid):
        torch.manual_seed(0)
        model = LatentController(state_dim=12, goal_dim=4, cue_dim=1, action_dim=3, cfg=cfg, taxel_grid=grid)
        dcfg = DistillCfg(num_steps_per_env=4, latent=cfg, learning_rate=3e-3, mini_batch_size=256, smoothness=0.0)
        alg = LatentDistillation(model, dcfg, num_envs=64, device="cpu")
        gen = torch.Generator().manual_seed(1)
        for _ in range(40):
            for _step in range(dcfg.num_steps_per_env):
                s, t, label = teacher_batch(64, gen)
                state = torch.cat((s, t), -1) if grid else s
                alg.record(state, torch.zeros(64, 4), torch.ones(64, 1), label, torch.zeros(64))
            losses = alg.update()
        return losses["action_mse"]

    pads = distill(LatentCfg(hidden_dims=(64, 32), latent_dim=4), None)
    taxels = distill(SMALL, GRID)
    assert pads > 0.08  # the label's variance (rows 0..3 -> -0.5..0.5) is 0.139: the pads state knows nothing
    assert taxels < 0.25 * pads


def test_bundle_round_trip_and_the_architecture_checks(tmp_path):
    model = make()
    model.update_normalizer(model.state_of(obs(n=32)))
    model.save_bundle(tmp_path / "prior.pt", {"obs_dims": {}})
    loaded, _ = LatentController.load_bundle(tmp_path / "prior.pt")
    state = model.state_of(obs(seed=3))
    assert loaded.dims["taxels"] == list(GRID)
    assert torch.equal(loaded.act_prior(state), model.act_prior(state))
    with pytest.raises(ValueError, match="'taxels' needs the environment's taxel grids"):
        LatentController(state_dim=12, goal_dim=4, cue_dim=1, action_dim=3, cfg=SMALL)
    with pytest.raises(ValueError, match="'pads' takes none"):
        LatentController(state_dim=12, goal_dim=4, cue_dim=1, action_dim=3, cfg=LatentCfg(), taxel_grid=GRID)


def test_the_residual_latent_actor_reads_the_grids_and_keeps_their_encoder_frozen():
    model, o = make(), obs()
    with pytest.raises(ValueError, match="reads \\['student', 'student_taxels', 'goal'\\]"):
        ResidualLatentActor(o, {"actor": ["student", "goal"]}, "actor", 4 + 3, controller=model, hidden_dims=(32,))
    actor = ResidualLatentActor(
        o, {"actor": ["student", "student_taxels", "goal"]}, "actor", 4 + 3, controller=model, hidden_dims=(32,)
    )
    assert all(not p.requires_grad for p in actor.taxel_encoder.parameters())
    out = actor(o, stochastic_output=True).detach()  # PPO's stored actions
    actor.get_output_log_prob(out).sum().backward()
    assert all(p.grad is None for p in actor.taxel_encoder.parameters())
    assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in actor.decoder.parameters())
    # the Δz head starts at zero: the deterministic action is the prior's decoded mean
    mean = actor(o)[:, 4:]
    assert torch.allclose(mean, model.act_prior(model.state_of(o)), atol=1e-6)
