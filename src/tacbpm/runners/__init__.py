"""Training runners (rsl_rl runner pattern)."""

from tacbpm.runners.ppo_runner import PpoRunner

__all__ = ["PpoRunner"]
