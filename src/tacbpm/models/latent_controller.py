"""The TacBPM latent controller: encoder q(z | h, g, cue), prior p(z | h) and decoder a = π(h, z).

``h`` is the empirically normalized tactile-proprioceptive state (the ``student`` group); the three
networks are independent MLPs (the paper's MLP-concatenation setting): no shared trunk, so freezing
the prior and finetuning the decoder downstream cannot change the prior through shared weights.
The controller is saved as one *prior bundle* with its normalizer, configuration and the name lists
needed to check it against an environment.

With ``LatentCfg.tactile = "taxels"`` the controller also reads the taxel grids (the ``student_taxels``
group, the current frame): :class:`TaxelEncoder`, one small CNN shared by the five pads, turns each pad's
normalized grid into a few features that join ``h``. The grids and their encoder are part of the *state*
(like the normalizer): the encoder, the prior and the decoder all read the same ``h``, and downstream the
taxel encoder is frozen with the prior. The controller's input is then one tensor, the student state
followed by the flattened grids (:meth:`LatentController.state_of` builds it from observations).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Literal

import torch
import torch.nn as nn
from rsl_rl.modules import MLP, EmpiricalNormalization
from rsl_rl.utils import resolve_nn_activation

from tacbpm.checkpoints import BUNDLE_FORMAT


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
    tactile: Literal["pads", "taxels"] = "pads"
    """What of touch the networks read: ``pads``, the student state's five magnitudes and contact points (the
    paper); ``taxels``, those and the taxel grids (``student_taxels``, the env's ``tactile.taxels``) through
    :class:`TaxelEncoder`."""
    taxel_channels: tuple[int, ...] = (16, 32)
    """Output channels of the taxel encoder's 3×3 convolutions (the first keeps the grid size, the others halve it)."""
    taxel_features: int = 16
    """Features per pad the taxel encoder adds to ``h``."""

    @classmethod
    def from_plain(cls, values: Mapping) -> LatentCfg:
        """Rebuild from a stored dict (lists back to tuples)."""
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in values.items()})


class TaxelEncoder(nn.Module):
    """One CNN shared by the pads: grids (..., pads, rows, cols, 3) -> features (..., pads · features).

    Each pad's grid (pressure, shear along the rows, shear along the columns) goes through 3×3 convolutions
    (stride 1, then 2) and a linear layer over the flattened map, so the features keep where on the pad the
    load sits; the pads share the weights (a pad is a pad) and their features are concatenated thumb first.
    """

    def __init__(self, grid: tuple[int, int, int], channels: tuple[int, ...], features: int, activation: str) -> None:
        super().__init__()
        self.grid, self.features = tuple(grid), features
        layers, c_in = [], 3
        for i, c in enumerate(channels):
            layers += [nn.Conv2d(c_in, c, 3, stride=1 if i == 0 else 2, padding=1), resolve_nn_activation(activation)]
            c_in = c
        self.conv = nn.Sequential(*layers, nn.Flatten())
        with torch.no_grad():
            flat = self.conv(torch.zeros(1, 3, *self.grid[1:], device="cpu")).shape[-1]  # a new module is on the CPU
        self.head = nn.Linear(flat, features)

    @property
    def out_dim(self) -> int:
        """Features over all pads."""
        return self.grid[0] * self.features

    def forward(self, grid: torch.Tensor) -> torch.Tensor:
        """Features of every pad, (..., pads · features)."""
        lead = grid.shape[:-4]
        x = grid.reshape(-1, *self.grid[1:], 3).permute(0, 3, 1, 2)
        return self.head(self.conv(x)).reshape(*lead, self.out_dim)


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
        taxel_grid: tuple[int, int, int] | None = None,
    ) -> None:
        """Build the three MLPs (and with ``cfg.tactile == "taxels"`` the taxel encoder).

        Args:
            state_dim: Size of the student state (192 for the paper's hand).
            goal_dim: Size of the task observation the encoder reads.
            cue_dim: Size of the object cue the encoder reads (longest side).
            action_dim: Number of joint targets the decoder outputs.
            cfg: Network sizes.
            zero_channels: (start, stop) slices of the input (state, then grids) zeroed *before* normalization
                (the no-tactile prior zeroes the tactile channels).
            taxel_grid: (pads, rows, cols) of the taxel grids; required with ``cfg.tactile == "taxels"``.

        Raises:
            ValueError: For ``taxels`` without a grid, or a grid with ``pads``.
        """
        super().__init__()
        if (cfg.tactile == "taxels") != (taxel_grid is not None):
            raise ValueError(
                f"latent tactile '{cfg.tactile}' with taxel grid {taxel_grid}: 'taxels' needs the environment's "
                "taxel grids (env.tactile.taxels) and 'pads' takes none"
            )
        self.cfg = cfg
        grid = [int(v) for v in taxel_grid] if taxel_grid is not None else None
        self.dims = {"state": state_dim, "goal": goal_dim, "cue": cue_dim, "action": action_dim, "taxels": grid}
        self.zero_channels = [tuple(c) for c in (zero_channels or [])]
        self.normalizer = EmpiricalNormalization(state_dim)
        self.taxel_normalizer = EmpiricalNormalization(3) if grid else None
        """Per-channel statistics of the grids (pressure, two shears), shared by every taxel of every pad."""
        self.taxel_encoder = (
            TaxelEncoder(grid, cfg.taxel_channels, cfg.taxel_features, cfg.activation) if grid else None
        )
        h_dim = self.h_dim = state_dim + (self.taxel_encoder.out_dim if grid else 0)
        """Size of ``h``: the normalized state and the taxel features."""
        z, hidden = cfg.latent_dim, list(cfg.hidden_dims)
        self.encoder = MLP(h_dim + goal_dim + cue_dim, 2 * z, hidden, cfg.activation)
        self.prior = MLP(h_dim, 2 * z, hidden, cfg.activation)
        self.decoder = MLP(h_dim + z, action_dim, hidden, cfg.activation)

    @classmethod
    def from_spec(cls, latent_cfg: Mapping, dims: Mapping, zero_channels: list | None) -> LatentController:
        """An untrained controller of a stored architecture (a bundle's or a checkpoint's ``latent_cfg``/``dims``)."""
        return cls(
            state_dim=dims["state"],
            goal_dim=dims["goal"],
            cue_dim=dims["cue"],
            action_dim=dims["action"],
            cfg=LatentCfg.from_plain(latent_cfg),
            zero_channels=zero_channels,
            taxel_grid=dims.get("taxels"),
        )

    @property
    def obs_groups(self) -> list[str]:
        """The observation groups the state is made of (:meth:`state_of`)."""
        return ["student", "student_taxels"] if self.taxel_encoder is not None else ["student"]

    @property
    def input_dim(self) -> int:
        """Size of the controller's input: the student state, then the flattened grids."""
        grid = self.dims["taxels"]
        return self.dims["state"] + (grid[0] * grid[1] * grid[2] * 3 if grid else 0)

    def state_of(self, obs: Mapping[str, torch.Tensor]) -> torch.Tensor:
        """The controller's input from observations: ``student`` (and ``student_taxels``, flattened grids).

        Raises:
            KeyError: Naming a missing group (the environment has no taxel grids on).
        """
        missing = [g for g in self.obs_groups if g not in obs]
        if missing:
            raise KeyError(f"the latent controller reads {self.obs_groups}; the observations lack {missing}")
        if self.taxel_encoder is None:
            return obs["student"]
        return torch.cat((obs["student"], obs["student_taxels"]), dim=-1)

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

    def _grids(self, state: torch.Tensor) -> torch.Tensor:
        return state[..., self.dims["state"] :].unflatten(-1, (*self.dims["taxels"], 3))

    def normalize(self, state: torch.Tensor) -> torch.Tensor:
        """h: the masked, empirically normalized student state (and the features of the normalized grids)."""
        state = self.mask_state(state)
        h = self.normalizer(state[..., : self.dims["state"]])
        if self.taxel_encoder is None:
            return h
        return torch.cat((h, self.taxel_encoder(self.taxel_normalizer(self._grids(state)))), dim=-1)

    def update_normalizer(self, state: torch.Tensor) -> None:
        """Accumulate normalization statistics of a batch (B, input_dim) (distillation only; frozen afterwards)."""
        state = self.mask_state(state)
        self.normalizer.update(state[..., : self.dims["state"]])
        if self.taxel_normalizer is not None:
            self.taxel_normalizer.update(self._grids(state).reshape(-1, 3))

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
        from tacbpm.checkpoints import read_checkpoint

        payload = read_checkpoint(path, map_location=map_location)
        if payload.get("format") != BUNDLE_FORMAT:
            raise ValueError(f"{path} is not a tacbpm prior bundle (expected format {BUNDLE_FORMAT})")
        model = cls.from_spec(payload["latent_cfg"], payload["dims"], payload.get("zero_channels"))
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
