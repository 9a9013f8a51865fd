"""K teachers as one batched actor-critic give the parameters of K independent rsl_rl PPO updates."""

import io
from types import SimpleNamespace

import pytest
import torch
from rsl_rl.algorithms import PPO
from tensordict import TensorDict

from tacbpm.algorithms.batched_ppo import BatchedActorCritic, BatchedPPO, strided, unstrided
from tacbpm.config import AgentCfg, ppo_train_dict

K, N, T, A = 3, 12, 8, 22
LAYOUT = {"student": {"q": slice(0, 66), "u": slice(66, 132), "tactile_force": slice(132, 147)}}
DIMS = {"student": 147, "goal": 4, "privileged": 51}


def fake_obs(gen):
    groups = {g: torch.randn(N, d, generator=gen) for g, d in DIMS.items()}
    groups["critic"] = torch.cat(list(groups.values()), -1)
    return TensorDict(groups, batch_size=[N])


def build(seed=0):
    """K rsl_rl PPOs (one per strided partition) and the batched PPO with the same initial weights."""
    torch.manual_seed(seed)
    agent = AgentCfg(num_steps_per_env=T, num_mini_batches=2, num_learning_epochs=2, actor_hidden_dims=(32, 16))
    agent.critic_hidden_dims = (32, 16)
    env = SimpleNamespace(num_envs=N // K, num_actions=A, obs_layout=LAYOUT, relative_joint_mask=None)
    obs = fake_obs(torch.Generator().manual_seed(1))
    algs = []
    for p in range(K):
        cfg = ppo_train_dict(agent, env)
        cfg["multi_gpu"] = None
        algs.append(PPO.construct_algorithm(obs[p::K], env, cfg, "cpu"))
    actor_cfg = ppo_train_dict(agent, env)["actor"]
    model = BatchedActorCritic(
        K,
        actor_groups=["student", "goal", "privileged"],
        critic_groups=["critic"],
        obs=obs,
        num_actions=A,
        hidden_dims=agent.actor_hidden_dims,
        init_std=agent.init_std,
        offset=("student", actor_cfg["offset_slice"], None),
    )
    for p, alg in enumerate(algs):
        model.load_teacher(p, alg.actor.state_dict(), alg.critic.state_dict())
    batched = BatchedPPO(
        model,
        num_envs=N,
        num_steps=T,
        num_actions=A,
        learning_rate=agent.learning_rate,
        num_learning_epochs=agent.num_learning_epochs,
        num_mini_batches=agent.num_mini_batches,
        clip_param=agent.clip_param,
        gamma=agent.gamma,
        lam=agent.lam,
        value_loss_coef=agent.value_loss_coef,
        entropy_coef=agent.entropy_coef,
        max_grad_norm=agent.max_grad_norm,
        use_clipped_value_loss=True,
        schedule="adaptive",
        desired_kl=agent.desired_kl,
        device="cpu",
    )
    return algs, batched


def test_strided_views_round_trip():
    x = torch.arange(12 * 2).view(12, 2)
    y = strided(x, 3)
    assert y.shape == (3, 4, 2) and y[1, 2].tolist() == x[7].tolist()
    assert torch.equal(unstrided(y), x)


def test_the_batched_means_and_values_are_the_teachers():
    algs, batched = build()
    obs = fake_obs(torch.Generator().manual_seed(5))
    m = batched.model
    mean = unstrided(m.mean(strided(m.actor_input(obs), K)))
    value = unstrided(m.value(strided(m.critic_input(obs), K)))
    for p, alg in enumerate(algs):
        assert torch.allclose(mean[p::K], alg.actor(obs[p::K]), atol=1e-6)
        assert torch.allclose(value[p::K], alg.critic(obs[p::K]), atol=1e-6)


def test_two_updates_equal_k_independent_rsl_rl_ppo_updates(monkeypatch):
    algs, batched = build()
    gen = torch.Generator().manual_seed(3)
    perms = []
    real_randperm = torch.randperm

    def recorded_randperm(n, *a, **kw):  # the same minibatches for both: the batched PPO draws K in teacher order
        if not perms:
            raise AssertionError("more permutations drawn than prepared")
        return perms.pop(0)

    monkeypatch.setattr(torch, "randperm", recorded_randperm)
    for _ in range(2):  # two iterations: rollout, returns, update
        obs = fake_obs(gen)
        for _ in range(T):
            # the rsl_rl teachers act; the batched PPO records the same transitions
            actions = torch.empty(N, A)
            for p, alg in enumerate(algs):
                actions[p::K] = alg.act(obs[p::K])
            batched.act(obs)
            with torch.no_grad():  # record the rsl_rl teachers' sampled actions instead of our own draws
                batched.actions[batched.step] = actions
                mean, std = batched.mean[batched.step], batched.std[batched.step]
                batched.log_prob[batched.step] = torch.distributions.Normal(mean, std).log_prob(actions).sum(-1)
            rewards = torch.randn(N, generator=gen)
            dones = (torch.rand(N, generator=gen) < 0.1).long()
            time_outs = torch.rand(N, generator=gen) < 0.05
            nxt = fake_obs(gen)
            for p, alg in enumerate(algs):
                alg.process_env_step(nxt[p::K], rewards[p::K], dones[p::K], {"time_outs": time_outs[p::K]})
            batched.process_env_step(nxt, rewards, dones, {"time_outs": time_outs})
            obs = nxt
        for alg in algs:
            alg.compute_returns(obs[algs.index(alg) :: K])
        batched.compute_returns(obs)
        size = T * (N // K)
        teacher_perms = [real_randperm(size, generator=gen) for _ in range(K)]
        perms.extend(teacher_perms)  # consumed by the K rsl_rl updates, one each
        losses = [alg.update() for alg in algs]
        perms.extend(teacher_perms)  # and again by the batched update
        batched_losses = batched.update()
        for p, loss in enumerate(losses):
            for key in ("value", "surrogate", "entropy"):  # rsl_rl's names, one (K,) tensor each
                assert batched_losses[key][p].item() == pytest.approx(loss[key], abs=1e-5), key
    for p, alg in enumerate(algs):
        actor, critic = batched.model.teacher_state(p)
        for key, value in alg.actor.state_dict().items():
            assert torch.allclose(actor[key].float(), value.float(), atol=1e-5), (p, key)
        for key, value in alg.critic.state_dict().items():
            assert torch.allclose(critic[key].float(), value.float(), atol=1e-5), (p, key)
        assert batched.learning_rate[p] == pytest.approx(alg.learning_rate)
        ours, theirs = batched.teacher_optimizer_state(p), alg.optimizer.state_dict()
        assert sorted(ours["state"]) == sorted(theirs["state"])  # the same parameters, in rsl_rl's order
        for i, st in theirs["state"].items():
            for key in ("exp_avg", "exp_avg_sq"):
                assert torch.allclose(ours["state"][i][key], st[key], rtol=1e-3, atol=1e-7), (p, i, key)


def rollout(batched, gen):
    """One rollout of random transitions into ``batched`` (its own sampled actions)."""
    obs = fake_obs(gen)
    for _ in range(T):
        batched.act(obs)
        dones = (torch.rand(N, generator=gen) < 0.1).long()
        rewards, time_outs = torch.randn(N, generator=gen), torch.rand(N, generator=gen) < 0.05
        obs = fake_obs(gen)
        batched.process_env_step(obs, rewards, dones, {"time_outs": time_outs})
    batched.compute_returns(obs)


def test_a_resumed_update_continues_exactly():
    """save -> load into a fresh BatchedPPO: the next update gives the same parameters and rates."""
    _, first = build()
    rollout(first, torch.Generator().manual_seed(7))
    first.update()
    buf = io.BytesIO()
    torch.save(first.save(), buf)  # through a file, as a resume
    buf.seek(0)
    saved = torch.load(buf, weights_only=False)
    _, second = build(seed=1)  # other initial weights: everything must come from the state
    assert second.load(saved)  # rsl_rl's contract: True, the iteration is restored too
    assert second.learning_rate == first.learning_rate
    for alg in (first, second):
        torch.manual_seed(11)
        rollout(alg, torch.Generator().manual_seed(8))
        alg.update()
    for (name, a), b in zip(first.model.state_dict().items(), second.model.state_dict().values(), strict=True):
        assert torch.equal(a, b), name
    assert second.learning_rate == first.learning_rate
    # the optimizer reads the live per-teacher rates (a view of ``lr``), not the copies a load leaves behind
    second.lr.mul_(0.5)
    assert [float(g["lr"]) for g in second.optimizer.param_groups] == second.learning_rate
