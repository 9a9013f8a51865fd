"""Deterministic policies from checkpoints of every kind, for evaluation and play."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import torch
from tensordict import TensorDict

from tacbpm.checkpoints import BUNDLE_FORMAT, CHECKPOINT_KEYS, read_checkpoint
from tacbpm.models.latent_controller import LatentController, check_bundle_fits
from tacbpm.models.model_cfg import build_model
from tacbpm.runners.checkpoint import check_signature

LATENT_VARIANTS = ("main", "frozen-decoder", "no-tactile", "single-scale")


def checkpoint_config(path: str | Path) -> dict:
    """The run config stored in a PPO checkpoint or a prior bundle.

    Raises:
        ValueError: If ``path`` is not a (complete) tacbpm checkpoint.
    """
    payload = read_checkpoint(path, kinds=tuple(CHECKPOINT_KEYS))
    if payload.get("format") == BUNDLE_FORMAT:
        return payload["meta"].get("config", {})
    return payload.get("config", {})


def load_policy(
    path: str | Path, obs: TensorDict, signature: dict, device: str, *, bundle_mode: str = "encoder"
) -> tuple[Callable[[TensorDict], torch.Tensor], str]:
    """A deterministic ``policy(obs) -> joint targets`` from a checkpoint, and a short description.

    Accepts PPO checkpoints of teachers and of every downstream variant (``model_<it>.pt``,
    ``teacher_<object>.pt``) and prior bundles (``prior.pt``; ``bundle_mode`` ``encoder`` decodes the
    goal-conditioned posterior mean, ``prior`` the goal-free prior mean).

    Raises:
        ValueError: For a checkpoint of another kind, task, hand or dimensions.
    """
    payload = read_checkpoint(path, map_location=device)
    name = Path(path).name
    if payload.get("format") == BUNDLE_FORMAT:
        controller, meta = LatentController.load_bundle(path, map_location=device)
        check_bundle_fits(meta, signature, path=name)
        controller.to(device).eval()
        if bundle_mode == "prior":
            return (lambda o: controller.act_prior(controller.state_of(o)).clamp(-1, 1)), (
                "prior bundle: decoder(h, μ_prior)"
            )
        if bundle_mode != "encoder":
            raise ValueError(f"bundle_mode must be 'encoder' or 'prior', got '{bundle_mode}'")
        return (lambda o: controller.act_encoder(controller.state_of(o), o["goal"], o["object_cue"]).clamp(-1, 1)), (
            "prior bundle: decoder(h, μ_enc)"
        )
    kind = payload.get("kind")
    if kind == "multi_teacher":
        raise ValueError(f"{name} holds several teachers; evaluate one of the teacher_<object>.pt next to it")
    if kind != "ppo":
        raise ValueError(f"{name} is a '{kind}' checkpoint; evaluate a policy checkpoint or a prior bundle")
    variant = payload.get("config", {}).get("variant")
    groups = list(payload["obs_groups"]["actor"])
    saved = dict(payload["signature"])
    latent_dim = saved["num_actions"] - signature["num_actions"] if variant in LATENT_VARIANTS else 0
    check_signature({**saved, "num_actions": saved["num_actions"] - latent_dim}, signature, groups=groups, path=name)
    actor = build_model(payload["actor_cfg"], obs, {"actor": groups}, "actor", saved["num_actions"], device)
    actor.load_state_dict(payload["actor_state_dict"])
    actor.eval()
    zero_privileged = variant == "pretrained-actor"

    def policy(o: TensorDict) -> torch.Tensor:
        if zero_privileged:
            o = o.clone(recurse=False)
            o["privileged"] = torch.zeros_like(o["privileged"])
        return actor(o)[..., latent_dim:].clamp(-1.0, 1.0)

    return policy, f"PPO policy ({variant or 'teacher'})"
