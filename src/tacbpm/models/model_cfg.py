"""rsl_rl model configs stored in checkpoints (class names instead of class objects) and rebuilt from them."""

from __future__ import annotations

import copy

import torch
from rsl_rl.models import MLPModel
from rsl_rl.modules.distribution import GaussianDistribution
from tensordict import TensorDict

from tacbpm.models.action_residual_actor import ActionResidualActor
from tacbpm.models.latent_controller import LatentController
from tacbpm.models.residual_latent_actor import ResidualLatentActor
from tacbpm.models.target_residual import TargetResidualMLPModel

_CLASSES = {
    c.__name__: c
    for c in (MLPModel, TargetResidualMLPModel, GaussianDistribution, ResidualLatentActor, ActionResidualActor)
}
_CONTROLLER = "__latent_controller__"


def serialize_model_cfg(cfg: dict) -> dict:
    """A model config dict with classes replaced by their names (storable with ``torch.save``/YAML)."""
    out = {k: v for k, v in cfg.items() if not isinstance(v, LatentController)}
    out = copy.deepcopy(out)
    for key, value in cfg.items():
        if isinstance(value, LatentController):
            # architecture only: the weights (possibly finetuned) are in the model's state dict
            out[key] = {
                _CONTROLLER: {
                    "latent_cfg": {k: list(v) if isinstance(v, tuple) else v for k, v in value.cfg.__dict__.items()},
                    "dims": dict(value.dims),
                    "zero_channels": [list(c) for c in value.zero_channels],
                }
            }
    for key, value in list(out.items()):
        if isinstance(value, type):
            out[key] = value.__name__
        elif isinstance(value, dict):
            out[key] = serialize_model_cfg(value)
    return out


def _resolve(cfg: dict) -> dict:
    out = copy.deepcopy(cfg)
    for key, value in list(out.items()):
        if isinstance(value, dict) and _CONTROLLER in value:
            spec = value[_CONTROLLER]
            out[key] = LatentController.from_spec(spec["latent_cfg"], spec["dims"], spec["zero_channels"])
            continue
        if key == "class_name" and isinstance(value, str):
            if value not in _CLASSES:
                raise ValueError(f"unknown model class '{value}' in checkpoint")
            out[key] = _CLASSES[value]
        elif isinstance(value, dict):
            out[key] = _resolve(value)
    return out


def build_model(
    cfg: dict, obs: TensorDict, obs_groups: dict[str, list[str]], obs_set: str, output_dim: int, device: str
) -> torch.nn.Module:
    """Rebuild an rsl_rl model from a (serialized) config."""
    kwargs = _resolve(cfg)
    cls = kwargs.pop("class_name")
    return cls(obs, obs_groups, obs_set, output_dim, **kwargs).to(device)
