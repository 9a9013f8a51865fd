"""tacbpm: tactile-conditioned behavior priors (TacBPM) for dexterous in-hand reorientation.

The method: configs, PPO and distillation runners, the latent controller, MCAP logging, evaluation and
the command-line tools. It sees environments only through rsl_rl's ``VecEnv`` contract and never imports
a simulator; ``tacbpm_tasks`` provides the Newton environments.
"""

__version__ = "0.1.0"
__all__ = ["__version__"]
