"""Residual-latent actor: PPO picks Δz; the environment executes decoder(h, μ_prior(h) + Δz).

The gradient path, and why the policy distribution is over the pair (Δz, a)
---------------------------------------------------------------------------
If PPO's log-probability were only that of the sampled Δz, the surrogate loss would not depend on the
decoder at all (it acts after sampling), and "finetuning the decoder" would silently do nothing. This
actor therefore defines one policy distribution over (Δz, a):

    π(Δz, a | h, g) = N(Δz; μ_Δ(h, g), σ_z) · N(a; decoder(h, μ_prior(h) + Δz), σ_a)

with a small fixed σ_a. Exploration stays in latent space (σ_z is learned, σ_a is tiny), the
environment receives only ``a`` (see :class:`LatentActionEnv`), and the a-term of the log-probability
carries the policy gradient into the decoder. rsl_rl stores and steps the same action tensor, so the
algorithm sees ``num_actions = latent_dim + num_joints``; the KL of the adaptive learning-rate schedule
sums both terms. ``frozen_decoder=True`` is the same with the decoder's ``requires_grad`` off.

The prior network and the state normalizer (and a taxel prior's taxel encoder) come from the prior bundle
and are frozen: no gradient, and :meth:`update_normalization` (which rsl_rl's PPO calls after every update)
does not touch them. The Δz head starts at zero (the initial policy is the prior) with its std set relative
to the prior's σ.
"""

from __future__ import annotations

import copy

import torch
import torch.nn as nn
from rsl_rl.env import VecEnv
from rsl_rl.modules import MLP, HiddenState
from tensordict import TensorDict
from torch.distributions import Normal

from tacbpm.models._common import FeedForwardModel, scale_last_layer
from tacbpm.models.latent_controller import LatentController
from tacbpm.wrappers import EnvWrapper


class ResidualLatentActor(FeedForwardModel):
    """rsl_rl-compatible actor (the ``MLPModel`` interface PPO uses) over (Δz, a)."""

    def __init__(
        self,
        obs: TensorDict,
        obs_groups: dict[str, list[str]],
        obs_set: str,
        output_dim: int,
        *,
        controller: LatentController,
        hidden_dims: tuple[int, ...] = (512, 256, 128),
        activation: str = "elu",
        init_std_ratio: float = 0.5,
        action_std: float = 0.05,
        frozen_decoder: bool = False,
    ) -> None:
        """Build the Δz policy around a distilled controller.

        Args:
            obs: Example observations (needs ``student`` and ``goal``, and ``student_taxels`` for a taxel prior).
            obs_groups: rsl_rl observation sets; the actor's set must be the controller's groups and ``goal``
                (``[student, goal]``, or ``[student, student_taxels, goal]`` for a taxel prior).
            obs_set: This model's set (``actor``).
            output_dim: ``latent_dim + num_joints``.
            controller: The distilled latent controller (its normalizer and prior are frozen here).
            hidden_dims: Hidden layers of the Δz policy MLP.
            activation: Activation of the policy MLP.
            init_std_ratio: Initial σ_z as a fraction of the prior's mean σ on ``obs``.
            action_std: The fixed σ_a of the executed joint targets (normalized units).
            frozen_decoder: Keep the decoder fixed (the strict-reuse ablation).
        """
        super().__init__()
        groups = obs_groups[obs_set]
        if groups != [*controller.obs_groups, "goal"]:
            raise ValueError(f"the residual-latent actor reads {[*controller.obs_groups, 'goal']}, got {groups}")
        z, a = controller.latent_dim, controller.dims["action"]
        if output_dim != z + a:
            raise ValueError(f"output_dim must be latent_dim + num_joints = {z + a}, got {output_dim}")
        self.latent_dim, self.num_joints = z, a
        self.obs_groups = groups
        controller = copy.deepcopy(controller)
        self.normalizer = controller.normalizer
        self.taxel_normalizer = controller.taxel_normalizer
        self.taxel_encoder = controller.taxel_encoder
        self.prior = controller.prior
        self.decoder = controller.decoder
        self._controller_cfg = controller.cfg
        self._features = controller.normalize  # the same (registered, frozen) modules
        self._state_of = controller.state_of
        for module in (self.normalizer, self.taxel_normalizer, self.taxel_encoder, self.prior):
            if module is not None:
                module.requires_grad_(False)
        self.decoder.requires_grad_(not frozen_decoder)
        self.frozen_decoder = frozen_decoder
        in_dim = controller.h_dim + obs["goal"].shape[-1]
        self.policy = MLP(in_dim, z, list(hidden_dims), activation)
        scale_last_layer(self.policy, 0.0)
        with torch.no_grad():
            # the controller may still be on the CPU (a loaded checkpoint, moved by ``.to(device)`` after
            # construction) while ``obs`` lives on the env's device
            home = next(self.prior.parameters()).device
            prior_std = self._prior(self._h(obs.to(home)))[1].exp().mean().item()
        self.log_std_z = nn.Parameter(
            torch.full((z,), float(torch.tensor(init_std_ratio * prior_std, device="cpu").log()))
        )
        self.register_buffer("action_std", torch.tensor(float(action_std), device="cpu"))
        self._cache: dict[str, torch.Tensor] = {}

    # ------------------------------------------------------------------ pieces
    def _h(self, obs: TensorDict) -> torch.Tensor:
        with torch.no_grad():
            return self._features(self._state_of(obs))

    def _prior(self, h: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        with torch.no_grad():
            mu, log_std = self.prior(h).chunk(2, dim=-1)
            return mu, log_std.clamp(self._controller_cfg.log_std_min, self._controller_cfg.log_std_max)

    def _decode(self, h: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        return self.decoder(torch.cat((h, z), dim=-1))

    @property
    def std_z(self) -> torch.Tensor:
        """Current σ_z, (latent_dim,)."""
        return self.log_std_z.exp()

    # ------------------------------------------------------------------ rsl_rl model interface
    def forward(
        self,
        obs: TensorDict,
        masks: torch.Tensor | None = None,
        hidden_state: HiddenState = None,
        stochastic_output: bool = False,
    ) -> torch.Tensor:
        """(Δz, a): sampled when ``stochastic_output``, else (μ_Δ, decoder(h, μ_prior + μ_Δ))."""
        h = self._h(obs)
        mu_prior = self._prior(h)[0]
        mu_dz = self.policy(torch.cat((h, obs["goal"]), dim=-1))
        self._cache = {"h": h, "mu_prior": mu_prior, "mu_dz": mu_dz}
        if not stochastic_output:
            return torch.cat((mu_dz, self._decode(h, mu_prior + mu_dz)), dim=-1)
        dz = mu_dz + self.std_z * torch.randn_like(mu_dz)
        a_mean = self._decode(h, mu_prior + dz)
        self._cache["a_mean"] = a_mean
        a = a_mean + self.action_std * torch.randn_like(a_mean)
        return torch.cat((dz, a), dim=-1)

    def get_output_log_prob(self, outputs: torch.Tensor) -> torch.Tensor:
        """Log π(Δz, a) of stored outputs; the decoder is evaluated at the stored Δz (its gradient path)."""
        c = self._cache
        dz, a = outputs[..., : self.latent_dim], outputs[..., self.latent_dim :]
        c["a_mean"] = self._decode(c["h"], c["mu_prior"] + dz)
        return Normal(c["mu_dz"], self.std_z).log_prob(dz).sum(-1) + Normal(c["a_mean"], self.action_std).log_prob(
            a
        ).sum(-1)

    @property
    def output_distribution_params(self) -> tuple[torch.Tensor, ...]:
        """(μ_Δ, σ_z, decoder mean at the last evaluated Δz, σ_a) for the KL of the adaptive schedule."""
        c = self._cache
        std_z = self.std_z.expand_as(c["mu_dz"])
        return c["mu_dz"], std_z, c["a_mean"], self.action_std.expand_as(c["a_mean"])

    def get_kl_divergence(self, old: tuple[torch.Tensor, ...], new: tuple[torch.Tensor, ...]) -> torch.Tensor:
        """KL(old ‖ new) of the pair distribution: the Δz term plus the a term."""
        kl_z = torch.distributions.kl_divergence(Normal(old[0], old[1]), Normal(new[0], new[1])).sum(-1)
        kl_a = torch.distributions.kl_divergence(Normal(old[2], old[3]), Normal(new[2], new[3])).sum(-1)
        return kl_z + kl_a

    @property
    def output_entropy(self) -> torch.Tensor:
        """Entropy of the pair distribution (Δz term + the constant a term)."""
        n = self._cache["mu_dz"].shape[0]
        ent_z = Normal(torch.zeros_like(self.std_z), self.std_z).entropy().sum()
        ent_a = Normal(torch.zeros_like(self.action_std), self.action_std).entropy() * self.num_joints
        return (ent_z + ent_a).expand(n)

    @property
    def output_std(self) -> torch.Tensor:
        """σ_z and σ_a (for logging)."""
        return torch.cat((self.std_z, self.action_std.expand(self.num_joints)))

    @property
    def output_mean(self) -> torch.Tensor:
        """μ_Δ of the last forward pass."""
        return self._cache["mu_dz"]

    def update_normalization(self, obs: TensorDict) -> None:
        """No-op: the state normalizer of the prior is frozen."""

    def executed_latent(self, actions: torch.Tensor) -> torch.Tensor:
        """z_task = μ_prior(h) + Δz of the last forward pass and ``actions`` (for the latent t-SNE)."""
        return self._cache["mu_prior"] + actions[..., : self.latent_dim]


class LatentActionEnv(EnvWrapper):
    """Forward only the joint-target part of (Δz, a) actions to the wrapped environment."""

    def __init__(self, env: VecEnv, latent_dim: int) -> None:
        super().__init__(env)
        self.latent_dim = latent_dim
        self.num_actions = latent_dim + env.num_actions

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        """Step with the joint targets ``actions[:, latent_dim:]``."""
        return self.env.step(actions[:, self.latent_dim :])
