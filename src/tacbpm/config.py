"""Typed training configuration (the schema and defaults; tyro turns it into CLI flags).

Configs turn into rsl_rl's dict only at the runner boundary (:func:`ppo_train_dict`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

VARIANTS = (
    "main",
    "frozen-decoder",
    "no-tactile",
    "single-scale",
    "action-residual",
    "pretrained-actor",
    "scratch",
    "scratch-plain",
)
"""The downstream methods and baselines (``tacbpm-train --variant``; see ``tacbpm.runners.variants``)."""
Variant = Literal[VARIANTS]


@dataclass(kw_only=True)
class AgentCfg:
    """PPO agent: rollout, optimization and network settings.

    The defaults are the teacher settings (docs/training.md): horizon 16, adaptive learning rate
    around 5e-4, five epochs, four minibatches. The paper's distillation/downstream settings (horizon 8,
    Adam 3e-4 fixed, minibatches of 32768 samples, five epochs) are the ``*_paper`` presets (``tacbpm/presets``).
    """

    num_steps_per_env: int = 16
    """Rollout horizon: control steps per environment per iteration."""
    max_iterations: int = 1500
    """Train until this many iterations in total (a resumed run counts the earlier ones)."""
    max_env_steps: int = 0
    """Stop once this many environment steps were collected in total (0: no budget)."""
    save_interval: int = 50
    """Iterations between checkpoints (one is always written at the end)."""
    max_wall_time: float = 0.0
    """Stop (and checkpoint) once this many seconds have passed in this process (0: no limit); for
    chaining time-limited jobs with --resume."""
    learning_rate: float = 5.0e-4
    """Adam learning rate (initial value under the adaptive schedule)."""
    schedule: Literal["fixed", "adaptive"] = "adaptive"
    """Learning-rate schedule: fixed, or adapted to keep the policy KL near ``desired_kl``."""
    desired_kl: float = 0.016
    """Target KL divergence per update of the adaptive schedule."""
    num_learning_epochs: int = 5
    """Passes over each rollout."""
    num_mini_batches: int = 4
    """Minibatches per epoch (rsl_rl's convention; ignored when ``mini_batch_size`` is set)."""
    mini_batch_size: int = 0
    """Samples per minibatch, the paper's convention (0: use ``num_mini_batches``); must divide the batch."""
    clip_param: float = 0.2
    """PPO ratio clip."""
    gamma: float = 0.99
    """Discount factor."""
    lam: float = 0.95
    """GAE lambda."""
    value_loss_coef: float = 1.0
    """Weight of the value loss."""
    entropy_coef: float = 0.002
    """Weight of the entropy bonus."""
    max_grad_norm: float = 1.0
    """Gradient-norm clip."""
    reward_scale: float = 1.0
    """Factor on the rewards the learner sees (value targets and advantages); logs keep the task's units."""
    clipped_value_loss: bool = True
    """rsl_rl's clipped value loss (the value may move by at most ``clip_param`` per update and sample)."""
    actor_hidden_dims: tuple[int, ...] = (512, 256, 128)
    """Hidden layer sizes of the policy MLP."""
    critic_hidden_dims: tuple[int, ...] = (512, 256, 128)
    """Hidden layer sizes of the value MLP."""
    activation: str = "elu"
    """Activation of both MLPs."""
    init_std: float = 0.2
    """Initial action standard deviation (actions are normalized joint targets in [-1, 1]; 0.2 is about
    0.2 rad on a finger joint, a jitter the grasp survives)."""
    torch_compile_mode: Literal["default", "max-autotune-no-cudagraphs"] | None = None
    """rsl_rl's ``torch.compile`` of the PPO actor and critic (fewer kernel launches per update on a GPU; the
    first iterations compile); None: eager."""
    actor_class: Literal["target_residual", "mlp"] = "target_residual"
    """Policy mean: previous servo target + MLP (teachers; starts by holding the grasp), or a plain MLP
    (the raw-action baseline)."""
    latent_init_std_ratio: float = 0.5
    """Residual-latent variants: initial σ of Δz as a fraction of the prior's mean σ."""
    latent_action_std: float = 0.05
    """Residual-latent variants: the small fixed σ of the executed joint targets (normalized units)."""
    actor_obs: tuple[str, ...] = ("student", "goal", "privileged")
    """Observation groups of the policy (teachers see the privileged object state)."""
    critic_obs: tuple[str, ...] = ("critic",)
    """Observation groups of the value function."""

    def batch_size(self, num_envs: int) -> int:
        """Samples per rollout of ``num_envs`` environments."""
        return self.num_steps_per_env * num_envs

    def resolved_mini_batches(self, num_envs: int) -> int:
        """Minibatches per epoch for ``num_envs`` environments (from ``mini_batch_size`` when set)."""
        if self.mini_batch_size > 0:
            return self.batch_size(num_envs) // self.mini_batch_size
        return self.num_mini_batches

    def validate(self, num_envs: int) -> None:
        """Reject impossible values with a message naming the field.

        Args:
            num_envs: Environments one policy collects from (a partition in the eight-teacher mode).

        Raises:
            ValueError: On the first invalid field (a non-finite number first, :func:`tacbpm_tasks.check_finite`).
        """
        from tacbpm_tasks import check_finite

        check_finite(self, "agent", what="agent")
        batch = self.batch_size(num_envs)
        checks = [
            (self.num_steps_per_env >= 1, "agent.num_steps_per_env", "must be >= 1"),
            (self.max_iterations >= 1, "agent.max_iterations", "must be >= 1"),
            (self.max_env_steps >= 0, "agent.max_env_steps", "must be >= 0"),
            (self.save_interval >= 1, "agent.save_interval", "must be >= 1"),
            (self.max_wall_time >= 0, "agent.max_wall_time", "must be >= 0 (0: no limit)"),
            (self.learning_rate > 0, "agent.learning_rate", "must be > 0"),
            (self.desired_kl > 0, "agent.desired_kl", "must be > 0"),
            (self.num_learning_epochs >= 1, "agent.num_learning_epochs", "must be >= 1"),
            (0 < self.gamma <= 1, "agent.gamma", "must be in (0, 1]"),
            (0 <= self.lam <= 1, "agent.lam", "must be in [0, 1]"),
            (self.clip_param > 0, "agent.clip_param", "must be > 0"),
            (self.init_std > 0, "agent.init_std", "must be > 0"),
            (self.reward_scale > 0, "agent.reward_scale", "must be > 0"),
            (
                len(self.actor_hidden_dims) > 0 and min(self.actor_hidden_dims) > 0,
                "agent.actor_hidden_dims",
                "needs positive layer sizes",
            ),
            (
                len(self.critic_hidden_dims) > 0 and min(self.critic_hidden_dims) > 0,
                "agent.critic_hidden_dims",
                "needs positive layer sizes",
            ),
        ]
        if self.mini_batch_size > 0:
            checks.append(
                (
                    self.mini_batch_size <= batch,
                    "agent.mini_batch_size",
                    f"({self.mini_batch_size}) is larger than the batch ({batch} = {num_envs} envs x "
                    f"{self.num_steps_per_env} steps)",
                ),
            )
            checks.append(
                (
                    batch % self.mini_batch_size == 0,
                    "agent.mini_batch_size",
                    f"({self.mini_batch_size}) must divide the batch ({batch})",
                )
            )
        else:
            checks.append(
                (
                    1 <= self.num_mini_batches <= batch,
                    "agent.num_mini_batches",
                    f"({self.num_mini_batches}) must be between 1 and the batch size ({batch})",
                )
            )
        for ok, key, why in checks:
            if not ok:
                raise ValueError(f"invalid agent config: {key} {why}")


def actor_dict(agent: AgentCfg, env: object) -> dict:
    """rsl_rl model config of the policy (class passed as an object)."""
    from rsl_rl.models import MLPModel
    from rsl_rl.modules.distribution import GaussianDistribution

    from tacbpm.models.target_residual import TargetResidualMLPModel, newest_target_slice

    cfg = {
        "class_name": MLPModel,
        "hidden_dims": list(agent.actor_hidden_dims),
        "activation": agent.activation,
        "obs_normalization": True,
        "distribution_cfg": {"class_name": GaussianDistribution, "init_std": agent.init_std, "std_type": "log"},
    }
    if agent.actor_class == "target_residual":
        cfg["class_name"] = TargetResidualMLPModel
        cfg["offset_slice"] = newest_target_slice(env.obs_layout["student"], env.num_actions)
        relative = getattr(env, "relative_joint_mask", None)
        if relative is not None and bool(relative.any()):
            cfg["offset_mask"] = [not bool(r) for r in relative]
    return cfg


def ppo_train_dict(agent: AgentCfg, env: object, *, num_envs: int | None = None, run_name: str = "") -> dict:
    """The rsl_rl ``OnPolicyRunner`` configuration dict for ``agent`` on ``env`` (classes passed as objects).

    ``num_envs`` overrides the environment's count (a partition of the eight-teacher mode).
    """
    num_envs = env.num_envs if num_envs is None else num_envs
    from rsl_rl.algorithms import PPO
    from rsl_rl.models import MLPModel

    from tacbpm.logging.mcap_log import McapLogWriter

    return {
        "num_steps_per_env": agent.num_steps_per_env,
        "save_interval": agent.save_interval,
        "obs_groups": {"actor": list(agent.actor_obs), "critic": list(agent.critic_obs)},
        "algorithm": {
            "class_name": PPO,
            "learning_rate": agent.learning_rate,
            "schedule": agent.schedule,
            "desired_kl": agent.desired_kl,
            "num_learning_epochs": agent.num_learning_epochs,
            "num_mini_batches": agent.resolved_mini_batches(num_envs),
            "clip_param": agent.clip_param,
            "gamma": agent.gamma,
            "lam": agent.lam,
            "value_loss_coef": agent.value_loss_coef,
            "entropy_coef": agent.entropy_coef,
            "max_grad_norm": agent.max_grad_norm,
            "use_clipped_value_loss": agent.clipped_value_loss,
            "optimizer": "adam",
        },
        "actor": actor_dict(agent, env),
        "critic": {
            "class_name": MLPModel,
            "hidden_dims": list(agent.critic_hidden_dims),
            "activation": agent.activation,
            "obs_normalization": True,
        },
        "logger": {"class_name": McapLogWriter},
        "check_for_nan": True,
        "reward_scale": agent.reward_scale,
        "run_name": run_name,
        "torch_compile_mode": agent.torch_compile_mode,
    }
