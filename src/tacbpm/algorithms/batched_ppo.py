"""K PPO teachers as one batched actor-critic: the eight sphere specialists in one set of kernels.

Teacher ``k`` owns the worlds ``k, k + K, k + 2K, ...`` (the strided layout), so a (N, D) batch is a free view
``(N // K, K, D)``; every network is a stack of K MLPs evaluated with batched matrix products. Each teacher
keeps its own observation normalizers, action std, adaptive learning rate (from its own KL), gradient-norm
clip and Adam state (one parameter group per teacher), and is updated only on its own samples; one backward
and one optimizer step per minibatch serve all K. The update is rsl_rl's ``PPO.update`` (clipped surrogate,
clipped value loss, entropy bonus, per-minibatch KL-adaptive learning rate, minibatches from one permutation
per update) applied to each teacher, so K rsl_rl ``PPO`` objects trained on the same samples end with the same
parameters (``tests/tacbpm/test_batched_ppo.py``).

Per-teacher weights convert to and from rsl_rl's ``MLPModel`` state dicts (:func:`teacher_state`, which reads a saved
state dict as well as the live model), so ``teacher_<object>.pt`` files keep loading one by one.
"""

from __future__ import annotations

import math

import torch
import torch.nn as nn
from tensordict import TensorDict

from tacbpm.checkpoints import teacher_optimizer_state, teacher_state
from tacbpm.distributed import average_gradients, broadcast_module, world_size

LOSS_NAMES = ("value", "surrogate", "entropy")
"""The mean losses :meth:`BatchedPPO.update` returns, one (K,) tensor each."""
PPO_SETTINGS = (
    "learning_rate",
    "num_learning_epochs",
    "num_mini_batches",
    "clip_param",
    "gamma",
    "lam",
    "value_loss_coef",
    "entropy_coef",
    "max_grad_norm",
    "use_clipped_value_loss",
    "schedule",
    "desired_kl",
)
"""The rsl_rl PPO settings (``ppo_train_dict``'s ``algorithm`` entries) the batched teachers take."""


def check_partitions(num_envs: int, k: int, what: str = "teachers") -> int:
    """Worlds per strided partition (world ``i`` belongs to partition ``i % k``).

    Raises:
        ValueError: If ``num_envs`` is not a multiple of ``k``.
    """
    if k < 1 or num_envs % k:
        raise ValueError(f"num_envs ({num_envs}) must be a multiple of the {k} {what}")
    return num_envs // k


def strided(x: torch.Tensor, k: int) -> torch.Tensor:
    """(N, ...) -> (K, N // K, ...): teacher ``k``'s rows ``k::K`` (a copy only for the transpose)."""
    return x.view(x.shape[0] // k, k, *x.shape[1:]).transpose(0, 1)


def unstrided(x: torch.Tensor) -> torch.Tensor:
    """(K, N // K, ...) -> (N, ...), the inverse of :func:`strided`."""
    return x.transpose(0, 1).reshape(-1, *x.shape[2:])


class StackedNormalizer(nn.Module):
    """K of rsl_rl's ``EmpiricalNormalization`` (same update rule and eps), buffers (K, 1, D)."""

    def __init__(self, k: int, dim: int, eps: float = 1e-2) -> None:
        super().__init__()
        self.eps = eps
        self.register_buffer("mean", torch.zeros(k, 1, dim))
        self.register_buffer("var", torch.ones(k, 1, dim))
        self.register_buffer("std", torch.ones(k, 1, dim))
        self.register_buffer("count", torch.zeros(k, 1, 1, dtype=torch.long))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Normalize (K, B, D)."""
        return (x - self.mean) / (self.std + self.eps)

    @torch.no_grad()
    def update(self, x: torch.Tensor) -> None:
        """Fold in a batch (K, B, D), teacher by teacher (rsl_rl's running mean and variance)."""
        n = torch.full_like(self.count, x.shape[1])
        var_x, mean_x = torch.var_mean(x, dim=1, unbiased=False, keepdim=True)
        if torch.distributed.is_initialized():  # combine the ranks' statistics, as rsl_rl's normalizer does
            local_mean = mean_x
            torch.distributed.all_reduce(n)
            mean_sum = mean_x * x.shape[1]
            torch.distributed.all_reduce(mean_sum)
            mean_x = mean_sum / n
            var_sum = x.shape[1] * (var_x + (local_mean - mean_x).square())
            torch.distributed.all_reduce(var_sum)
            var_x = var_sum / n
        self.count += n
        rate = n / self.count
        delta = mean_x - self.mean
        self.mean += rate * delta
        self.var += rate * (var_x - self.var + delta * (mean_x - self.mean))
        self.std = torch.sqrt(self.var)


class StackedMLP(nn.Module):
    """K MLPs of one shape (linear layers with ELU between them): per layer K weight leaves, stacked per call.

    Separate leaves let one Adam parameter group per teacher carry that teacher's learning rate.
    """

    def __init__(self, k: int, dims: list[int]) -> None:
        super().__init__()
        self.k, self.dims = k, dims
        self.weights = nn.ParameterList(
            [nn.Parameter(torch.zeros(dims[i + 1], dims[i])) for _ in range(k) for i in range(len(dims) - 1)]
        )
        self.biases = nn.ParameterList(
            [nn.Parameter(torch.zeros(dims[i + 1])) for _ in range(k) for i in range(len(dims) - 1)]
        )

    @property
    def num_layers(self) -> int:
        """Linear layers per MLP."""
        return len(self.dims) - 1

    def teacher_params(self, t: int) -> list[nn.Parameter]:
        """Teacher ``t``'s weights and biases, layer by layer (rsl_rl's ``MLP.parameters()`` order)."""
        L = self.num_layers
        return [p for i in range(L) for p in (self.weights[t * L + i], self.biases[t * L + i])]

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(K, B, in) -> (K, B, out)."""
        L = self.num_layers
        for i in range(L):
            w = torch.stack([self.weights[t * L + i] for t in range(self.k)])  # (K, out, in)
            b = torch.stack([self.biases[t * L + i] for t in range(self.k)])  # (K, out)
            x = torch.baddbmm(b.unsqueeze(1), x, w.transpose(1, 2))
            if i < L - 1:
                x = torch.nn.functional.elu(x)
        return x

    def load_teacher(self, t: int, state: dict[str, torch.Tensor], prefix: str = "mlp.") -> None:
        """Copy an rsl_rl ``MLP``'s weights (``mlp.0.weight``, ``mlp.2.weight``, ...) into teacher ``t``."""
        L = self.num_layers
        with torch.no_grad():
            for i in range(L):
                self.weights[t * L + i].copy_(state[f"{prefix}{2 * i}.weight"])
                self.biases[t * L + i].copy_(state[f"{prefix}{2 * i}.bias"])


class BatchedActorCritic(nn.Module):
    """K target-residual Gaussian actors and K critics (rsl_rl's ``MLPModel`` layout, ELU, log-std)."""

    def __init__(
        self,
        k: int,
        *,
        actor_groups: list[str],
        critic_groups: list[str],
        obs: TensorDict,
        num_actions: int,
        hidden_dims: tuple[int, ...],
        init_std: float,
        offset: tuple[str, tuple[int, int], list[bool] | None] | None,
    ) -> None:
        """K actors and critics (weights set by :meth:`load_teacher` or trained from zero).

        Args:
            k: Number of teachers.
            actor_groups: Observation groups of the actor (concatenated in this order).
            critic_groups: Observation groups of the critic.
            obs: Example observations (sizes).
            num_actions: Action size.
            hidden_dims: Hidden layer sizes of both MLPs.
            init_std: Initial action standard deviation.
            offset: Target-residual actor: (group, (start, stop), mask) of the previous target added to the
                mean; ``None``: a plain MLP mean.
        """
        super().__init__()
        self.k, self.actor_groups, self.critic_groups = k, list(actor_groups), list(critic_groups)
        actor_dim = sum(obs[g].shape[-1] for g in actor_groups)
        critic_dim = sum(obs[g].shape[-1] for g in critic_groups)
        self.actor_norm = StackedNormalizer(k, actor_dim)
        self.critic_norm = StackedNormalizer(k, critic_dim)
        self.actor = StackedMLP(k, [actor_dim, *hidden_dims, num_actions])
        self.critic = StackedMLP(k, [critic_dim, *hidden_dims, 1])
        self.log_std = nn.ParameterList(
            [nn.Parameter(torch.full((num_actions,), math.log(init_std))) for _ in range(k)]
        )
        self.offset_cols: tuple[int, int] | None = None
        """Columns of the actor input holding the previous target (target-residual actor), else None."""
        if offset is not None:
            group, (start, stop), _ = offset
            before = sum(obs[g].shape[-1] for g in actor_groups[: actor_groups.index(group)])
            self.offset_cols = (before + start, before + stop)
        mask = (
            torch.ones(num_actions, device="cpu")
            if offset is None or offset[2] is None
            else torch.tensor(offset[2], device="cpu").float()
        )
        self.register_buffer("offset_mask", mask, persistent=False)

    def teacher_params(self, t: int) -> tuple[list[nn.Parameter], list[nn.Parameter]]:
        """Teacher ``t``'s (actor parameters, critic parameters) in rsl_rl's ``parameters()`` order.

        The actor's log-std comes first, as in rsl_rl's ``MLPModel`` (its distribution is registered before
        its MLP), so teacher ``t``'s Adam state is an rsl_rl PPO optimizer state as it is.
        """
        return [self.log_std[t], *self.actor.teacher_params(t)], self.critic.teacher_params(t)

    def _cat(self, obs: TensorDict, groups: list[str]) -> torch.Tensor:
        return torch.cat([obs[g] for g in groups], dim=-1)

    def actor_input(self, obs: TensorDict) -> torch.Tensor:
        """Actor observations of every world, (N, D)."""
        return self._cat(obs, self.actor_groups)

    def critic_input(self, obs: TensorDict) -> torch.Tensor:
        """Critic observations of every world, (N, D)."""
        return self._cat(obs, self.critic_groups)

    def mean(self, actor_x: torch.Tensor) -> torch.Tensor:
        """Action means of (K, B, D) actor inputs (un-normalized), (K, B, A)."""
        out = self.actor(self.actor_norm(actor_x))
        if self.offset_cols is not None:
            start, stop = self.offset_cols
            out = out + actor_x[..., start:stop] * self.offset_mask
        return out

    def std(self) -> torch.Tensor:
        """Action standard deviation per teacher, (K, 1, A)."""
        log_std = torch.stack(list(self.log_std)).clamp(math.log(1e-6), math.log(1e6))  # rsl_rl's std range
        return log_std.exp().unsqueeze(1)

    def value(self, critic_x: torch.Tensor) -> torch.Tensor:
        """Values of (K, B, D) critic inputs, (K, B, 1)."""
        return self.critic(self.critic_norm(critic_x))

    def teacher_state(self, t: int) -> tuple[dict, dict]:
        """Teacher ``t`` as rsl_rl ``MLPModel`` state dicts (actor, critic)."""
        return teacher_state(self.state_dict(), t, self.k)

    def load_teacher(self, t: int, actor: dict, critic: dict) -> None:
        """Copy teacher ``t`` from rsl_rl ``MLPModel`` state dicts (actor, critic)."""
        self.actor.load_teacher(t, actor)
        self.critic.load_teacher(t, critic)
        with torch.no_grad():
            self.log_std[t].copy_(actor["distribution.log_std_param"])
            for state, norm in ((actor, self.actor_norm), (critic, self.critic_norm)):
                norm.mean[t].copy_(state["obs_normalizer._mean"])
                norm.var[t].copy_(state["obs_normalizer._var"])
                norm.std[t].copy_(state["obs_normalizer._std"])
                norm.count[t] = state["obs_normalizer.count"]


class BatchedPPO:
    """rsl_rl's PPO for K teachers at once on the strided partitions of one environment (see the module docstring).

    Rollout storage holds the concatenated actor and critic inputs of every world; ``update`` returns the
    per-teacher mean losses as one (K, 3) tensor (value, surrogate, entropy) and reads the device once per
    minibatch (the K KL values the learning rates adapt to).
    """

    def __init__(
        self,
        model: BatchedActorCritic,
        *,
        num_envs: int,
        num_steps: int,
        num_actions: int,
        learning_rate: float,
        num_learning_epochs: int,
        num_mini_batches: int,
        clip_param: float,
        gamma: float,
        lam: float,
        value_loss_coef: float,
        entropy_coef: float,
        max_grad_norm: float,
        use_clipped_value_loss: bool,
        schedule: str,
        desired_kl: float,
        device: str,
        distributed: bool = False,
    ) -> None:
        """The rsl_rl PPO settings of one teacher (shared by all K), the world count and the horizon.

        With ``distributed`` (torchrun), gradients, KL values and normalizer statistics are averaged over the
        ranks, so every rank keeps identical parameters.

        Raises:
            ValueError: If the worlds do not split into K strided partitions.
        """
        k = model.k
        check_partitions(num_envs, k)
        self.model, self.k, self.device = model.to(device), k, device
        self.lr = torch.full((k,), float(learning_rate), device=device)
        """Current learning rate per teacher, on the device: the KL rule updates it there and each Adam group
        reads its element (fused Adam takes a tensor learning rate), so an update never waits on the host."""
        groups = []
        for t in range(k):
            actor, critic = model.teacher_params(t)
            groups.append({"params": [*actor, *critic], "lr": self.lr[t]})
        self.optimizer = torch.optim.Adam(groups, lr=self.lr[0], fused=True)
        self.epochs, self.mini_batches = num_learning_epochs, num_mini_batches
        self.clip, self.gamma, self.lam = clip_param, gamma, lam
        self.value_coef, self.entropy_coef, self.max_grad_norm = value_loss_coef, entropy_coef, max_grad_norm
        self.clipped_value, self.schedule, self.desired_kl = use_clipped_value_loss, schedule, desired_kl
        self.distributed = distributed
        self._clip_groups: list[list[nn.Parameter]] | None = None  # built on the first update
        T, N, A = num_steps, num_envs, num_actions
        ax = model.actor_norm.mean.shape[-1]
        cx = model.critic_norm.mean.shape[-1]
        z = lambda *shape: torch.zeros(*shape, device=device)  # noqa: E731
        self.actor_x, self.critic_x = z(T, N, ax), z(T, N, cx)
        self.actions, self.mean, self.std = z(T, N, A), z(T, N, A), z(T, N, A)
        self.log_prob, self.values, self.rewards, self.dones = z(T, N), z(T, N), z(T, N), z(T, N)
        self.returns, self.advantages = z(T, N), z(T, N)
        self.step = 0

    # ------------------------------------------------------------------ rollout
    @torch.no_grad()
    def act(self, obs: TensorDict) -> torch.Tensor:
        """Sample actions for every world (each from its teacher) and record the transition's inputs, (N, A)."""
        m, k, t = self.model, self.k, self.step
        ax, cx = m.actor_input(obs), m.critic_input(obs)
        mean = unstrided(m.mean(strided(ax, k)))
        std = unstrided(m.std().expand(k, ax.shape[0] // k, -1))
        actions = torch.normal(mean, std)
        self.actor_x[t], self.critic_x[t], self.actions[t], self.mean[t], self.std[t] = ax, cx, actions, mean, std
        self.log_prob[t] = torch.distributions.Normal(mean, std).log_prob(actions).sum(-1)
        self.values[t] = unstrided(m.value(strided(cx, k))).squeeze(-1)
        return actions

    @torch.no_grad()
    def process_env_step(self, obs: TensorDict, rewards: torch.Tensor, dones: torch.Tensor, extras: dict) -> None:
        """Record the step's rewards (time-outs bootstrapped with the value, as rsl_rl does) and dones."""
        t, time_outs = self.step, extras["time_outs"].to(self.device)
        self.rewards[t] = rewards + self.gamma * self.values[t] * time_outs.float()
        self.dones[t] = dones.float()
        self.step += 1

    @torch.no_grad()
    def compute_returns(self, obs: TensorDict) -> None:
        """GAE returns and advantages; advantages normalized per teacher over its whole rollout."""
        m, k = self.model, self.k
        last = unstrided(m.value(strided(m.critic_input(obs), k))).squeeze(-1)
        advantage = torch.zeros_like(last)
        for t in reversed(range(self.step)):
            next_values = last if t == self.step - 1 else self.values[t + 1]
            not_done = 1.0 - self.dones[t]
            delta = self.rewards[t] + not_done * self.gamma * next_values - self.values[t]
            advantage = delta + not_done * self.gamma * self.lam * advantage
            self.returns[t] = advantage + self.values[t]
        adv = self._per_teacher(self.returns - self.values)  # (K, T * n)
        adv = (adv - adv.mean(1, keepdim=True)) / (adv.std(1, keepdim=True) + 1e-8)
        self.advantages = adv

    def _per_teacher(self, x: torch.Tensor) -> torch.Tensor:
        """(T, N, ...) storage -> (K, T * N // K, ...) in rsl_rl's flatten order of each teacher's own storage."""
        T, N = x.shape[:2]
        y = x.view(T, N // self.k, self.k, *x.shape[2:]).movedim(2, 0)
        return y.reshape(self.k, T * (N // self.k), *x.shape[2:])

    # ------------------------------------------------------------------ update
    def update(self) -> dict[str, torch.Tensor]:
        """PPO epochs over the rollout for all teachers; returns the mean losses (:data:`LOSS_NAMES`), (K,) each."""
        m, k = self.model, self.k
        data = [self._per_teacher(x) for x in (self.actor_x, self.critic_x, self.actions, self.mean, self.std)]
        ax, cx, actions, old_mean, old_std = data
        old_logp, old_values, returns = (self._per_teacher(x) for x in (self.log_prob, self.values, self.returns))
        advantages = self.advantages
        size = ax.shape[1]
        perms = torch.stack([torch.randperm(size, device=self.device) for _ in range(k)])  # one per teacher, as rsl_rl
        rows = torch.arange(k, device=self.device)[:, None]
        losses = torch.zeros(k, 3, device=self.device)
        for _ in range(self.epochs):
            for i in range(self.mini_batches):
                idx = perms[:, i * size // self.mini_batches : (i + 1) * size // self.mini_batches]

                def pick(x: torch.Tensor, idx: torch.Tensor = idx) -> torch.Tensor:
                    return x[rows, idx]  # (K, B, ...)

                mean = m.mean(pick(ax))
                std = m.std().expand_as(mean)
                dist = torch.distributions.Normal(mean, std)
                logp, entropy = dist.log_prob(pick(actions)).sum(-1), dist.entropy().sum(-1)
                values = m.value(pick(cx)).squeeze(-1)
                if self.schedule == "adaptive":
                    self._adapt_learning_rate(pick(old_mean), pick(old_std), mean, std)
                adv = pick(advantages)
                ratio = torch.exp(logp - pick(old_logp))
                clipped = torch.clamp(ratio, 1.0 - self.clip, 1.0 + self.clip)
                surrogate = torch.max(-adv * ratio, -adv * clipped).mean(1)
                ret, v_old = pick(returns), pick(old_values)
                if self.clipped_value:
                    v_clip = v_old + (values - v_old).clamp(-self.clip, self.clip)
                    value_loss = torch.max((values - ret).pow(2), (v_clip - ret).pow(2)).mean(1)
                else:
                    value_loss = (ret - values).pow(2).mean(1)
                entropy_mean = entropy.mean(1)
                loss = surrogate + self.value_coef * value_loss - self.entropy_coef * entropy_mean
                self.optimizer.zero_grad()
                loss.sum().backward()  # the teachers share no parameter: each gets its own gradient
                if self.distributed:
                    average_gradients(m.parameters())
                self._clip_gradients()
                self.optimizer.step()
                losses += torch.stack((value_loss, surrogate, entropy_mean), -1).detach()
        with torch.no_grad():
            m.actor_norm.update(ax)
            m.critic_norm.update(cx)
        self.step = 0
        return dict(zip(LOSS_NAMES, (losses / (self.epochs * self.mini_batches)).unbind(-1), strict=True))

    @torch.no_grad()
    def _clip_gradients(self) -> None:
        """``clip_grad_norm_`` of each teacher's actor and of its critic, for all 2K groups in a few launches.

        The same arithmetic as ``torch.nn.utils.clip_grad_norm_`` per group (total norm = the norm of the
        parameters' norms; coefficient max_norm / (norm + 1e-6), at most 1), which rsl_rl's PPO applies to the
        actor and to the critic: one multi-tensor norm over every gradient instead of 2K separate calls.
        """
        if self._clip_groups is None:  # the parameters that get gradients (clip_grad_norm_ skips the others)
            groups, index = [], []
            for t in range(self.k):
                for g, params in enumerate(self.model.teacher_params(t)):
                    groups.append([p for p in params if p.grad is not None])
                    index += [2 * t + g] * len(groups[-1])
            self._clip_groups = groups
            self._clip_index = torch.tensor(index, device=self.device)
        grads = [p.grad for params in self._clip_groups for p in params]
        norms = torch.stack(torch._foreach_norm(grads))
        total = torch.zeros(len(self._clip_groups), device=norms.device, dtype=norms.dtype)
        total = total.index_add(0, self._clip_index, norms.square()).sqrt()
        coef = (self.max_grad_norm / (total + 1e-6)).clamp(max=1.0)
        start = 0
        for g, params in enumerate(self._clip_groups):
            if params:
                torch._foreach_mul_(grads[start : start + len(params)], coef[g])
            start += len(params)

    @torch.no_grad()
    def _adapt_learning_rate(
        self, old_mean: torch.Tensor, old_std: torch.Tensor, mean: torch.Tensor, std: torch.Tensor
    ) -> None:
        """rsl_rl's rule per teacher, from that teacher's KL on this minibatch, evaluated on the device."""
        old, new = torch.distributions.Normal(old_mean, old_std), torch.distributions.Normal(mean, std)
        kl = torch.distributions.kl_divergence(old, new).sum(-1).mean(1)
        if self.distributed:
            torch.distributed.all_reduce(kl, op=torch.distributed.ReduceOp.SUM)
            kl /= world_size()
        lr = self.lr
        lower = (lr / 1.5).clamp_min(1e-5)
        higher = (lr * 1.5).clamp_max(1e-2)
        lr.copy_(
            torch.where(
                kl > self.desired_kl * 2.0, lower, torch.where((kl > 0.0) & (kl < self.desired_kl / 2.0), higher, lr)
            )
        )

    @property
    def learning_rate(self) -> list[float]:
        """Current learning rate per teacher (a host read)."""
        return self.lr.tolist()

    # ------------------------------------------------------------------ state
    def teacher_optimizer_state(self, t: int) -> dict:
        """Teacher ``t``'s Adam state as the state dict of an rsl_rl ``PPO`` optimizer (one group, rsl_rl order)."""
        return teacher_optimizer_state(self.optimizer.state_dict(), t)

    def state_dict(self) -> dict:
        """Everything a resume needs: the stacked model, the optimizer and the learning rates."""
        return {
            "model": self.model.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "learning_rate": list(self.learning_rate),
        }

    # ------------------------------------------------------------------ rsl_rl's algorithm interface
    @staticmethod
    def construct_algorithm(obs: TensorDict, env: object, cfg: dict, device: str, *, k: int) -> BatchedPPO:
        """K teachers from one teacher's rsl_rl configuration (``ppo_train_dict`` of one partition).

        Each teacher starts from rsl_rl's own initialization of its ``MLPModel`` actor and critic; with
        ``cfg["multi_gpu"]`` set (torchrun) gradients and statistics are averaged over the ranks.

        Raises:
            ValueError: If the actor and critic hidden sizes differ (one stacked layout serves both).
        """
        from rsl_rl.utils import resolve_class

        groups, spec = cfg["obs_groups"], cfg["actor"]
        if list(cfg["critic"]["hidden_dims"]) != list(spec["hidden_dims"]):
            raise ValueError("the eight-teacher mode needs agent.critic_hidden_dims == agent.actor_hidden_dims")
        offset = ("student", tuple(spec["offset_slice"]), spec.get("offset_mask")) if "offset_slice" in spec else None
        model = BatchedActorCritic(
            k,
            actor_groups=groups["actor"],
            critic_groups=groups["critic"],
            obs=obs,
            num_actions=env.num_actions,
            hidden_dims=tuple(spec["hidden_dims"]),
            init_std=spec["distribution_cfg"]["init_std"],
            offset=offset,
        )
        (actor_class, actor_kw), (critic_class, critic_kw) = resolve_class(spec), resolve_class(cfg["critic"])
        for t in range(k):
            actor = actor_class(obs[t::k], groups, "actor", env.num_actions, **actor_kw)
            critic = critic_class(obs[t::k], groups, "critic", 1, **critic_kw)
            model.load_teacher(t, actor.state_dict(), critic.state_dict())
        return BatchedPPO(
            model,
            num_envs=env.num_envs,
            num_steps=cfg["num_steps_per_env"],
            num_actions=env.num_actions,
            device=device,
            distributed=cfg.get("multi_gpu") is not None,
            **{key: cfg["algorithm"][key] for key in PPO_SETTINGS},
        )

    def train_mode(self) -> None:
        """Training mode of the networks."""
        self.model.train()

    def eval_mode(self) -> None:
        """Evaluation mode of the networks."""
        self.model.eval()

    def get_policy(self) -> nn.Module:
        """The batched actor-critic (all K teachers)."""
        return self.model

    def broadcast_parameters(self) -> None:
        """Rank 0's networks and statistics on every torchrun rank."""
        broadcast_module(self.model)

    def save(self) -> dict:
        """The checkpoint entries of the algorithm: ``batched`` (:meth:`state_dict`)."""
        return {"batched": self.state_dict()}

    def load(self, loaded_dict: dict, load_cfg: dict | None = None, strict: bool = True) -> bool:
        """Restore :meth:`save`; a checkpoint of the earlier one-PPO-per-teacher layout gives its networks.

        ``loaded_dict["teachers"]`` of that layout maps each teacher, in order, to its rsl_rl state dicts;
        the optimizer then starts fresh. Returns whether the iteration is to be restored (rsl_rl's contract).
        """
        if "batched" in loaded_dict:
            self.load_state_dict(loaded_dict["batched"])
        else:
            for t, saved in enumerate(loaded_dict["teachers"].values()):
                self.model.load_teacher(t, saved["actor_state_dict"], saved["critic_state_dict"])
        return True if load_cfg is None else bool(load_cfg.get("iteration"))

    def load_state_dict(self, state: dict) -> None:
        """Restore :meth:`state_dict`."""
        self.model.load_state_dict(state["model"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.lr.copy_(torch.as_tensor(state["learning_rate"], dtype=self.lr.dtype, device=self.lr.device))
        for t, group in enumerate(self.optimizer.param_groups):
            group["lr"] = self.lr[t]  # the loaded groups hold copies: read the live rates again
            group["fused"] = True  # also for a checkpoint of the earlier unfused optimizer, whose Adam steps
        for param, state_ in self.optimizer.state.items():  # were CPU tensors: fused Adam wants them on the device
            if "step" in state_:
                state_["step"] = state_["step"].to(device=param.device, dtype=torch.float32)
