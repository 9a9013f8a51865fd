"""Latent t-SNE: sphere-prior latent samples vs the latents a downstream policy executes (the paper's Fig. 4).

    python tools/latent_tsne.py --prior runs/.../prior.pt --policy block_03=runs/.../model_999.pt --out tsne.png

Prior samples: z ~ p(z | h) on the states of the eight teacher spheres while the prior mean drives the hand.
Executed latents: z_task = μ_prior(h) + Δz of the downstream policy on its own object, deterministic.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np
import torch

import tacbpm_tasks
from tacbpm.checkpoints import read_checkpoint
from tacbpm.config_io import env_cfg_from_dict
from tacbpm.eval.plots import plot_latent_tsne
from tacbpm.eval.policy import checkpoint_config
from tacbpm.models.latent_controller import LatentController
from tacbpm.models.model_cfg import build_model


def prior_samples(prior: str, steps: int, num_envs: int, device: str) -> np.ndarray:
    controller, _ = LatentController.load_bundle(prior, map_location=device)
    cfg = env_cfg_from_dict(checkpoint_config(prior)["env"], what=prior)
    cfg.scene.num_envs, cfg.scene.device = num_envs, device
    tacbpm_tasks.evaluation_setting(cfg)
    env = tacbpm_tasks.make_from_cfg(cfg)
    obs, out = env.get_observations(), []
    with torch.inference_mode():
        for _ in range(steps):
            h = controller.normalize(controller.state_of(obs))
            mu, log_std = controller.prior_params(h)
            out.append((mu + log_std.exp() * torch.randn_like(mu)).cpu().numpy())
            obs, *_ = env.step(controller.decode(h, mu).clamp(-1, 1))
    return np.concatenate(out)


def executed_latents(checkpoint: str, steps: int, num_envs: int, device: str) -> np.ndarray:
    payload = read_checkpoint(checkpoint, map_location=device)
    if payload.get("config", {}).get("variant") not in ("main", "frozen-decoder", "no-tactile", "single-scale"):
        raise SystemExit(f"{checkpoint} is not a residual-latent policy")
    cfg = env_cfg_from_dict(payload["config"]["env"], what=checkpoint)
    cfg.scene.num_envs, cfg.scene.device = num_envs, device
    tacbpm_tasks.evaluation_setting(cfg)
    env = tacbpm_tasks.make_from_cfg(cfg)
    obs = env.get_observations()
    groups = {"actor": list(payload["obs_groups"]["actor"])}
    actor = build_model(payload["actor_cfg"], obs, groups, "actor", payload["signature"]["num_actions"], device)
    actor.load_state_dict(payload["actor_state_dict"])
    out = []
    with torch.inference_mode():
        for _ in range(steps):
            action = actor(obs)
            out.append(actor.executed_latent(action).cpu().numpy())
            obs, *_ = env.step(action[:, actor.latent_dim :])
    return np.concatenate(out)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--prior", required=True)
    parser.add_argument("--policy", required=True, help="label=checkpoint,...")
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--num-envs", type=int, default=64)
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--out", default="tsne.png")
    args = parser.parse_args()
    prior = prior_samples(args.prior, args.steps, args.num_envs, args.device)
    task = {
        label: executed_latents(path, args.steps, args.num_envs, args.device)
        for label, path in (item.split("=", 1) for item in args.policy.split(","))
    }
    print(f"wrote {plot_latent_tsne(prior, task, args.out)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
