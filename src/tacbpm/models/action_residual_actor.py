"""Action-space residual baseline: PPO adds a joint-space residual to the prior's decoded action.

a = decoder(h, μ_prior(h)) + r(h, g), with the prior, decoder and normalizer frozen and the residual
head initialized at zero (the initial policy is the prior's action). A plain Gaussian policy over the
22-D joint targets, so PPO explores in joint space — the contrast to the residual-latent actor.
"""

from __future__ import annotations

import copy

import torch
import torch.nn as nn
from rsl_rl.modules import MLP, HiddenState
from tensordict import TensorDict
from torch.distributions import Normal

from tacbpm.models._common import FeedForwardModel, scale_last_layer
from tacbpm.models.latent_controller import LatentController


class ActionResidualActor(FeedForwardModel):
    """rsl_rl-compatible Gaussian actor whose mean is the frozen prior action plus a learned residual."""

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
        init_std: float = 0.2,
    ) -> None:
        """Build the residual head around a frozen controller (see the module docstring)."""
        super().__init__()
        want = [*controller.obs_groups, "goal"]
        if obs_groups[obs_set] != want:
            raise ValueError(f"the action-residual actor reads {want}, got {obs_groups[obs_set]}")
        if output_dim != controller.dims["action"]:
            raise ValueError(f"output_dim must be {controller.dims['action']}, got {output_dim}")
        self.obs_groups = obs_groups[obs_set]
        self.controller = copy.deepcopy(controller)
        self.controller.requires_grad_(False)
        in_dim = controller.h_dim + obs["goal"].shape[-1]
        self.residual = MLP(in_dim, output_dim, list(hidden_dims), activation)
        scale_last_layer(self.residual, 0.0)
        self.log_std = nn.Parameter(torch.full((output_dim,), float(torch.tensor(init_std, device="cpu").log())))
        self._dist: Normal | None = None

    def forward(
        self,
        obs: TensorDict,
        masks: torch.Tensor | None = None,
        hidden_state: HiddenState = None,
        stochastic_output: bool = False,
    ) -> torch.Tensor:
        """Mean: prior action + residual; sampled when ``stochastic_output``."""
        with torch.no_grad():
            h = self.controller.normalize(self.controller.state_of(obs))
            base = self.controller.decode(h, self.controller.prior_params(h)[0])
        mean = base + self.residual(torch.cat((h, obs["goal"]), dim=-1))
        self._dist = Normal(mean, self.log_std.exp().expand_as(mean))
        return self._dist.sample() if stochastic_output else mean

    def get_output_log_prob(self, outputs: torch.Tensor) -> torch.Tensor:
        """Log-probability of stored actions."""
        return self._dist.log_prob(outputs).sum(-1)

    @property
    def output_distribution_params(self) -> tuple[torch.Tensor, ...]:
        """(mean, std)."""
        return self._dist.mean, self._dist.stddev

    def get_kl_divergence(self, old: tuple[torch.Tensor, ...], new: tuple[torch.Tensor, ...]) -> torch.Tensor:
        """KL(old ‖ new)."""
        return torch.distributions.kl_divergence(Normal(*old), Normal(*new)).sum(-1)

    @property
    def output_entropy(self) -> torch.Tensor:
        """Entropy per sample."""
        return self._dist.entropy().sum(-1)

    @property
    def output_std(self) -> torch.Tensor:
        """Action std."""
        return self.log_std.exp()

    @property
    def output_mean(self) -> torch.Tensor:
        """Mean of the last forward pass."""
        return self._dist.mean

    def update_normalization(self, obs: TensorDict) -> None:
        """No-op: the prior's normalizer is frozen."""
