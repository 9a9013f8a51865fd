"""``VecEnv`` wrappers that change what the policy sees or sends, and pass everything else through."""

from __future__ import annotations

import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict


class EnvWrapper(VecEnv):
    """Passes sizes, episode counters, the config and any other attribute through to the wrapped environment."""

    def __init__(self, env: VecEnv) -> None:
        self.env = env
        self.num_envs, self.num_actions = env.num_envs, env.num_actions
        self.max_episode_length, self.device, self.cfg = env.max_episode_length, env.device, env.cfg

    @property
    def episode_length_buf(self) -> torch.Tensor:
        """The wrapped environment's episode lengths."""
        return self.env.episode_length_buf

    @episode_length_buf.setter
    def episode_length_buf(self, value: torch.Tensor) -> None:
        self.env.episode_length_buf = value

    def get_observations(self) -> TensorDict:
        """The wrapped environment's observations."""
        return self.env.get_observations()

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        """Step the wrapped environment."""
        return self.env.step(actions)

    def __getattr__(self, name: str) -> object:
        if name == "env":
            raise AttributeError(name)
        return getattr(self.env, name)
