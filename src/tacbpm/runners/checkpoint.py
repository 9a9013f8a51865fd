"""What a runner's checkpoint holds besides the networks: the environment's signature and its checks, RNG state.

The checkpoint format itself (kinds, integrity, the newest readable one of a run) is :mod:`tacbpm.checkpoints`;
atomic writes are :mod:`tacbpm.files`.
"""

from __future__ import annotations

import random

import numpy as np
import torch
from rsl_rl.env import VecEnv


def env_signature(env: VecEnv) -> dict:
    """What a checkpoint must agree with to be loaded into ``env``: task, action size, observation sizes."""
    obs = env.get_observations()
    cfg = env.cfg
    return {
        "task": getattr(cfg, "task", None),
        "num_actions": int(env.num_actions),
        "obs_dims": {k: int(v.shape[-1]) for k, v in obs.items()},
        "joint_names": list(getattr(getattr(env, "hand", None), "joint_names", ())),
    }


def check_signature(saved: dict, current: dict, *, groups: list[str] | None = None, path: str = "checkpoint") -> None:
    """Raise a clear error when a checkpoint does not fit the environment.

    Args:
        saved: Signature stored in the checkpoint.
        current: Signature of the environment (:func:`env_signature`).
        groups: Observation groups the checkpoint's networks read; ``None``: all saved groups.
        path: Checkpoint name for the message.

    Raises:
        ValueError: On a different task, action size, joint list or observation size.
    """
    if saved.get("task") != current.get("task"):
        raise ValueError(f"{path} was trained on task '{saved.get('task')}', not '{current.get('task')}'")
    if saved["num_actions"] != current["num_actions"]:
        raise ValueError(f"{path} has {saved['num_actions']} actions, the environment {current['num_actions']}")
    if saved.get("joint_names") and current.get("joint_names") and saved["joint_names"] != current["joint_names"]:
        raise ValueError(f"{path} was trained on a hand with other joints ({saved['joint_names'][:3]}...)")
    for group in groups if groups is not None else saved["obs_dims"]:
        want, have = saved["obs_dims"].get(group), current["obs_dims"].get(group)
        if want != have:
            raise ValueError(f"{path}: observation group '{group}' has {want} dims, the environment gives {have}")


def rng_state(env: VecEnv | None = None) -> dict:
    """Every random stream a run draws from (torch CPU/CUDA, numpy, python, the environment's generator)."""
    state = {"torch": torch.get_rng_state(), "numpy": np.random.get_state(), "python": random.getstate()}
    if torch.cuda.is_available():
        state["cuda"] = torch.cuda.get_rng_state_all()
    if env is not None:
        state["env"] = env.rng.get_state()
    return state


def set_rng_state(state: dict, env: VecEnv | None = None) -> None:
    """Restore :func:`rng_state`.

    Generator states are CPU byte tensors whatever device the checkpoint was loaded onto (``map_location``).
    """
    state = {k: v.cpu() if isinstance(v, torch.Tensor) else v for k, v in state.items()}
    if "cuda" in state:
        state["cuda"] = [s.cpu() for s in state["cuda"]]
    torch.set_rng_state(state["torch"])
    np.random.set_state(state["numpy"])
    random.setstate(state["python"])
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])
    if env is not None and "env" in state:
        env.rng.set_state(state["env"])


def seed_everything(seed: int) -> None:
    """Seed torch, numpy and python (the environment seeds its own generator from its config)."""
    torch.manual_seed(seed)
    np.random.seed(seed)
    random.seed(seed)
