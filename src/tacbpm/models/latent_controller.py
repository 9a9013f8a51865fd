"""The TacBPM latent controller: encoder q(z | h, g, cue), prior p(z | h) and decoder a = π(h, z).

``h`` is the empirically normalized tactile-proprioceptive state (the ``student`` group); the three
networks are independent MLPs (the paper's MLP-concatenation setting): no shared trunk, so freezing
the prior and finetuning the decoder downstream cannot change the prior through shared weights.
The controller is saved as one *prior bundle* with its normalizer, configuration and the name lists
needed to check it against an environment.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import torch
import torch.nn as nn
from rsl_rl.modules import MLP, EmpiricalNormalization

BUNDLE_FORMAT = "tacbpm.prior_bundle/1"


@dataclass(kw_only=True)
class LatentCfg:
    """Sizes of the latent controller."""

    hidden_dims: tuple[int, ...] = (512, 256, 128)
    """Hidden layers of each of the three MLPs."""
    latent_dim: int = 16
    """Size of the diagonal-Gaussian latent."""
    activation: str = "elu"
    """MLP activation."""
    log_std_min: float = -5.0
    """Lower bound of the encoder/prior log standard deviations."""
    log_std_max: float = 1.0
    """Upper bound of the encoder/prior log standard deviations."""


def diag_gaussian_kl(
    mu_q: torch.Tensor, log_std_q: torch.Tensor, mu_p: torch.Tensor, log_std_p: torch.Tensor
) -> torch.Tensor:
    """KL(q ‖ p) of diagonal Gaussians per dimension, shape (..., latent_dim)."""
    var_q, var_p = torch.exp(2 * log_std_q), torch.exp(2 * log_std_p)
    return log_std_p - log_std_q + (var_q + (mu_q - mu_p).square()) / (2 * var_p) - 0.5


class LatentController(nn.Module):
    """Encoder, prior and decoder over the normalized student state."""

    def __init__(
        self,
        *,
        state_dim: int,
        goal_dim: int,
        cue_dim: int,
        action_dim: int,
        cfg: LatentCfg,
        zero_channels: list[tuple[int, int]] | None = None,
    ) -> None:
        """Build the three MLPs.

        Args:
            state_dim: Size of the student state (192 for the paper's hand).
            goal_dim: Size of the task observation the encoder reads.
            cue_dim: Size of the object cue the encoder reads (longest side).
            action_dim: Number of joint targets the decoder outputs.
            cfg: Network sizes.
            zero_channels: (start, stop) slices of the state zeroed *before* normalization (the no-tactile
                prior zeroes the tactile channels).
        """
        super().__init__()
        self.cfg = cfg
        self.dims = {"state": state_dim, "goal": goal_dim, "cue": cue_dim, "action": action_dim}
        self.zero_channels = [tuple(c) for c in (zero_channels or [])]
        self.normalizer = EmpiricalNormalization(state_dim)
        z, hidden = cfg.latent_dim, list(cfg.hidden_dims)
        self.encoder = MLP(state_dim + goal_dim + cue_dim, 2 * z, hidden, cfg.activation)
        self.prior = MLP(state_dim, 2 * z, hidden, cfg.activation)
        self.decoder = MLP(state_dim + z, action_dim, hidden, cfg.activation)

    @property
    def latent_dim(self) -> int:
        """Size of z."""
        return self.cfg.latent_dim

    def mask_state(self, state: torch.Tensor) -> torch.Tensor:
        """Zero the configured channels (no-tactile ablation) of raw student states."""
        if not self.zero_channels:
            return state
        state = state.clone()
        for start, stop in self.zero_channels:
            state[..., start:stop] = 0.0
        return state

    def normalize(self, state: torch.Tensor) -> torch.Tensor:
        """h: masked, empirically normalized student state."""
        return self.normalizer(self.mask_state(state))

    def update_normalizer(self, state: torch.Tensor) -> None:
        """Accumulate normalization statistics (distillation only; frozen afterwards)."""
        self.normalizer.update(self.mask_state(state))

    def _gaussian(self, out: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        mu, log_std = out.chunk(2, dim=-1)
        return mu, log_std.clamp(self.cfg.log_std_min, self.cfg.log_std_max)

    def encode(self, h: torch.Tensor, goal: torch.Tensor, cue: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Posterior mean and log-std, each (..., latent_dim)."""
        return self._gaussian(self.encoder(torch.cat((h, goal, cue), dim=-1)))

    def prior_params(self, h: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Prior mean and log-std, each (..., latent_dim)."""
        return self._gaussian(self.prior(h))

    def decode(self, h: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        """Normalized joint targets (..., action_dim)."""
        return self.decoder(torch.cat((h, z), dim=-1))

    def act_encoder(self, state: torch.Tensor, goal: torch.Tensor, cue: torch.Tensor) -> torch.Tensor:
        """Deterministic goal-conditioned action: decoder(h, μ_enc)."""
        h = self.normalize(state)
        return self.decode(h, self.encode(h, goal, cue)[0])

    def act_prior(self, state: torch.Tensor) -> torch.Tensor:
        """Deterministic goal-free action: decoder(h, μ_prior)."""
        h = self.normalize(state)
        return self.decode(h, self.prior_params(h)[0])

    # ------------------------------------------------------------------ bundle
    def save_bundle(self, path: str | Path, meta: dict) -> Path:
        """Write ``prior.pt``: weights (normalizer included), config and the metadata ``meta``.

        ``meta`` should hold the environment signature (task, joint names, student layout) so
        :meth:`load_bundle` users can reject a bundle that does not fit their environment.
        """
        from tacbpm.files import atomic_save

        payload = {
            "format": BUNDLE_FORMAT,
            "state_dict": self.state_dict(),
            "latent_cfg": asdict(self.cfg),
            "dims": self.dims,
            "zero_channels": self.zero_channels,
            "meta": meta,
        }
        return atomic_save(payload, path)

    @classmethod
    def load_bundle(cls, path: str | Path, map_location: str = "cpu") -> tuple[LatentController, dict]:
        """Rebuild a controller from ``prior.pt``; returns it and the bundle's metadata.

        Raises:
            ValueError: If the file is not a prior bundle.
        """
        from tacbpm.files import read_checkpoint

        payload = read_checkpoint(path, map_location=map_location)
        if payload.get("format") != BUNDLE_FORMAT:
            raise ValueError(f"{path} is not a tacbpm prior bundle (expected format {BUNDLE_FORMAT})")
        cfg = LatentCfg(**{k: tuple(v) if isinstance(v, list) else v for k, v in payload["latent_cfg"].items()})
        d = payload["dims"]
        model = cls(
            state_dim=d["state"],
            goal_dim=d["goal"],
            cue_dim=d["cue"],
            action_dim=d["action"],
            cfg=cfg,
            zero_channels=payload.get("zero_channels"),
        )
        model.load_state_dict(payload["state_dict"])
        return model, payload["meta"]


def check_bundle_fits(
    meta: dict, signature: dict, *, path: str = "prior bundle", groups: tuple[str, ...] = ("student", "goal")
) -> None:
    """Reject a bundle made for another robot or with other dimensions.

    ``groups`` are the observation groups that must match; downstream use (prior and decoder only) needs
    just ``student``, so a prior distilled on one task serves another with a different goal.

    Raises:
        ValueError: Naming the first mismatch.
    """
    if meta.get("joint_names") and signature.get("joint_names") and meta["joint_names"] != signature["joint_names"]:
        raise ValueError(f"{path} was distilled for another hand (joints {meta['joint_names'][:3]}...)")
    for key in ("num_actions",):
        if meta.get(key) != signature.get(key):
            raise ValueError(f"{path} has {key}={meta.get(key)}, the environment {signature.get(key)}")
    for group in groups:
        want, have = meta["obs_dims"].get(group), signature["obs_dims"].get(group)
        if want != have:
            raise ValueError(f"{path}: '{group}' has {want} dims in the bundle, {have} in the environment")
