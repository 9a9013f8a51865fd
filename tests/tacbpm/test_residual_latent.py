"""Residual-latent downstream PPO: frozen prior and normalizer, decoder finetuning, variant checks."""

import pytest
import torch

import tacbpm_tasks
from tacbpm.config import AgentCfg
from tacbpm.models.latent_controller import LatentCfg, LatentController
from tacbpm.runners import PpoRunner
from tacbpm.runners.checkpoint import env_signature
from tacbpm.runners.layout import tactile_slices
from tacbpm.runners.variants import build_downstream

SMALL = LatentCfg(hidden_dims=(64, 64), latent_dim=16)


@pytest.fixture(scope="module")
def env():
    return tacbpm_tasks.make("InHandAnyPose", object="sphere_0.5", num_envs=4, seed=2)


def make_bundle(env, path, *, no_tactile=False, teachers=("sphere_0.3", "sphere_0.5"), joint_names=None):
    obs = env.get_observations()
    model = LatentController(
        state_dim=obs["student"].shape[-1],
        goal_dim=4,
        cue_dim=1,
        action_dim=env.num_actions,
        cfg=SMALL,
        zero_channels=tactile_slices(env) if no_tactile else None,
    )
    states = obs["student"].repeat(8, 1)
    model.update_normalizer(states + torch.randn_like(states))
    meta = {**env_signature(env), "no_tactile": no_tactile, "teachers": dict.fromkeys(teachers, "x")}
    if joint_names is not None:
        meta["joint_names"] = joint_names
    model.save_bundle(path, meta)
    return path


def runner_for(env, variant, prior, **agent_kw):
    agent = AgentCfg(
        num_steps_per_env=4,
        num_mini_batches=2,
        num_learning_epochs=2,
        actor_hidden_dims=(64, 64),
        critic_hidden_dims=(64, 64),
        **agent_kw,
    )
    run_env, cfg, hook = build_downstream(variant, env, agent, prior=str(prior), pretrained=None)
    runner = PpoRunner(run_env, cfg, log_dir=None, progress=False)
    hook(runner)
    return runner


def snapshot(module):
    return {k: v.detach().clone() for k, v in module.state_dict().items()}


@pytest.mark.parametrize("variant", ["main", "frozen-decoder"])
def test_prior_and_normalizer_stay_frozen_and_the_decoder_learns_only_under_main(env, tmp_path, variant):
    prior = make_bundle(env, tmp_path / "prior.pt")
    runner = runner_for(env, variant, prior)
    actor = runner.alg.get_policy()
    before = {name: snapshot(getattr(actor, name)) for name in ("normalizer", "prior", "decoder", "policy")}
    runner.learn(max_iterations=3)
    after = {name: snapshot(getattr(actor, name)) for name in ("normalizer", "prior", "decoder", "policy")}
    for name in ("normalizer", "prior"):
        for key in before[name]:
            assert torch.equal(before[name][key], after[name][key]), f"{name}.{key} changed"
    decoder_changed = any(not torch.equal(before["decoder"][k], after["decoder"][k]) for k in before["decoder"])
    assert decoder_changed == (variant == "main")
    assert any(not torch.equal(before["policy"][k], after["policy"][k]) for k in before["policy"])
    grads = [p.grad for p in actor.decoder.parameters()]
    if variant == "main":  # the last PPO minibatch left its gradient on the decoder
        assert all(g is not None for g in grads) and sum(g.abs().sum() for g in grads) > 0
    else:
        assert all(g is None for g in grads)
    assert all(p.grad is None for p in actor.prior.parameters())


def test_initial_policy_is_the_prior_and_only_joint_targets_reach_the_env(env, tmp_path):
    prior = make_bundle(env, tmp_path / "prior.pt")
    controller, _ = LatentController.load_bundle(prior)
    runner = runner_for(env, "main", prior)
    obs = env.get_observations()
    actions = runner.alg.get_policy()(obs)  # deterministic
    assert actions.shape == (4, 16 + 22) and runner.env.num_actions == 38
    assert torch.allclose(actions[:, :16], torch.zeros(4, 16))  # Δz head starts at zero
    assert torch.allclose(actions[:, 16:], controller.act_prior(obs["student"]), atol=1e-6)
    std_z = runner.alg.get_policy().std_z
    assert std_z.shape == (16,) and (std_z < 1.0).all()  # relative to the prior's sigma, not rsl_rl's 1.0


def test_no_tactile_prior_sees_zeros_in_exactly_the_tactile_channels(env, tmp_path):
    prior = make_bundle(env, tmp_path / "prior_nt.pt", no_tactile=True)
    runner = runner_for(env, "no-tactile", prior)
    actor = runner.alg.get_policy()
    layout = env.obs_layout["student"]
    obs = env.get_observations().clone()
    obs["student"][:, layout["tactile_force"]] = 5.0
    obs["student"][:, layout["tactile_position"]] = 0.01
    masked = LatentController.load_bundle(prior)[0].mask_state(obs["student"])
    assert (masked[:, 132:192] == 0).all()
    assert torch.equal(masked[:, :132], obs["student"][:, :132])
    out_a = actor(obs)
    obs["student"][:, 132:192] = -7.0  # anything in the tactile channels: same action
    assert torch.equal(actor(obs), out_a)
    # the critic learns without tactile too: its input (student state first) has the same channels zeroed
    seen = runner.env.get_observations()
    raw = env.get_observations()
    assert (seen["critic"][:, 132:192] == 0).all() and raw["critic"][:, 132:147].abs().sum() > 0
    assert torch.equal(seen["critic"][:, :132], raw["critic"][:, :132])
    assert torch.equal(seen["critic"][:, 192:], raw["critic"][:, 192:])
    assert torch.equal(seen["student"], raw["student"])  # the actor masks its own input (checked above)
    for name in ("main", "scratch"):  # other variants' critics keep tactile
        other = runner_for(env, name, make_bundle(env, tmp_path / "prior_t.pt"))
        assert torch.equal(other.env.get_observations()["critic"], raw["critic"])


def test_variant_checks(env, tmp_path):
    tactile = make_bundle(env, tmp_path / "t.pt")
    no_tactile = make_bundle(env, tmp_path / "nt.pt", no_tactile=True)
    other_hand = make_bundle(env, tmp_path / "h.pt", joint_names=[f"j{i}" for i in range(22)])
    agent = AgentCfg()
    with pytest.raises(ValueError, match="needs --prior"):
        build_downstream("main", env, agent, prior=None, pretrained=None)
    with pytest.raises(ValueError, match="needs a prior distilled with --no-tactile"):
        build_downstream("no-tactile", env, agent, prior=str(tactile), pretrained=None)
    with pytest.raises(ValueError, match="needs a tactile prior"):
        build_downstream("main", env, agent, prior=str(no_tactile), pretrained=None)
    with pytest.raises(ValueError, match="another hand"):
        build_downstream("main", env, agent, prior=str(other_hand), pretrained=None)
    with pytest.raises(ValueError, match="single-scale needs a prior of one teacher"):
        build_downstream("single-scale", env, agent, prior=str(tactile), pretrained=None)
    with pytest.raises(ValueError, match="needs --pretrained"):
        build_downstream("pretrained-actor", env, agent, prior=None, pretrained=None)


def test_action_residual_and_scratch_act_in_joint_space(env, tmp_path):
    prior = make_bundle(env, tmp_path / "prior.pt")
    controller, _ = LatentController.load_bundle(prior)
    runner = runner_for(env, "action-residual", prior)
    obs = env.get_observations()
    assert torch.allclose(runner.alg.get_policy()(obs), controller.act_prior(obs["student"]), atol=1e-6)
    scratch = runner_for(env, "scratch", prior)
    assert scratch.env.num_actions == 22
    assert scratch.cfg["obs_groups"]["actor"] == ["student", "goal"]
    # scratch has the teachers' action head: its initial mean holds the previous targets (the grasp)
    policy = scratch.alg.get_policy()
    assert type(policy).__name__ == "TargetResidualMLPModel"
    held = env.normalize_joint(env.joint_target)
    assert torch.allclose(policy(obs), held, atol=0.05)
    plain = runner_for(env, "scratch-plain", prior).alg.get_policy()
    assert type(plain).__name__ == "MLPModel"


def test_the_actor_runs_its_prior_on_the_controllers_device_at_construction(env, tmp_path, monkeypatch):
    """``tacbpm-eval`` builds the actor from a checkpoint's controller, still on the CPU, with the env's (CUDA)
    observations, and moves it after: the prior's σ at construction must be taken on the controller's device (the
    H200 smoke's eval failed there, ``results/campaign/logs/gpu-smoke_69eb445_followup``). On a CPU-only machine both
    devices are the CPU, so the test records where the observations were moved before the prior read them."""
    from tensordict import TensorDict

    from tacbpm.models.residual_latent_actor import ResidualLatentActor

    controller = LatentController.load_bundle(make_bundle(env, tmp_path / "prior.pt"))[0]
    obs = env.get_observations()
    moved: list[torch.device] = []
    to = TensorDict.to

    def recording_to(self, *args, **kwargs):
        moved.append(torch.device(args[0]) if args else kwargs.get("device"))
        return to(self, *args, **kwargs)

    monkeypatch.setattr(TensorDict, "to", recording_to)
    groups = {"actor": [*controller.obs_groups, "goal"]}
    actor = ResidualLatentActor(
        obs, groups, "actor", controller.latent_dim + env.num_actions, controller=controller, hidden_dims=(32,)
    )
    assert moved == [next(controller.prior.parameters()).device]
    assert torch.isfinite(actor.log_std_z).all()
