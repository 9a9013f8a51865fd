"""Environment classes (rsl_rl ``VecEnv``)."""

from tacbpm_tasks.envs.base import TactileHandEnv
from tacbpm_tasks.envs.in_hand_any_pose import InHandAnyPoseEnv, make_in_hand_env_cfg

__all__ = ["InHandAnyPoseEnv", "TactileHandEnv", "make_in_hand_env_cfg"]
