"""Several PPO specialists trained in one simulation, one per strided partition of the worlds.

World ``i`` holds object ``i % K`` and belongs to teacher ``i % K`` (the strided layout the distillation
uses too). The K teachers are one batched actor-critic (:class:`~tacbpm.algorithms.batched_ppo.BatchedPPO`):
each has its own networks, normalizers, action std, learning rate and Adam state and is updated only on its
own samples, but all K act and learn in the same kernels; one ``env.step`` advances all of them. Every
checkpoint also writes ``teacher_<object>.pt`` files in rsl_rl's layout that load one by one.
"""

from __future__ import annotations

from pathlib import Path

import torch
from rsl_rl.env import VecEnv
from rsl_rl.utils import resolve_class
from tensordict import TensorDict

from tacbpm.algorithms.batched_ppo import BatchedActorCritic, BatchedPPO, teacher_optimizer_state, teacher_state
from tacbpm.checkpoints import read_checkpoint
from tacbpm.config import AgentCfg, ppo_train_dict
from tacbpm.distributed import broadcast_module, init_distributed, report_checksum
from tacbpm.files import atomic_save
from tacbpm.models.model_cfg import serialize_model_cfg
from tacbpm.runners.checkpoint import check_signature, env_signature
from tacbpm.runners.loop import RolloutLoop

LOSS_NAMES = ("value", "surrogate", "entropy")
PPO_SETTINGS = (
    "learning_rate",
    "num_learning_epochs",
    "num_mini_batches",
    "clip_param",
    "gamma",
    "lam",
    "value_loss_coef",
    "entropy_coef",
    "max_grad_norm",
    "use_clipped_value_loss",
    "schedule",
    "desired_kl",
)
"""The rsl_rl PPO settings (``ppo_train_dict``'s ``algorithm`` entries) the batched teachers take."""


def split_checkpoint(payload: dict, *, optimizer: bool = True) -> dict[str, dict]:
    """A multi-teacher run checkpoint (``model_<it>.pt``) as one rsl_rl PPO checkpoint per teacher.

    These are the ``teacher_<object>.pt`` files every save writes; from an older ``model_<it>.pt`` they give
    that iteration's teachers (``tools/zoo.py teachers``). ``optimizer=False`` leaves out the Adam state.

    Raises:
        ValueError: If ``payload`` is not a batched multi-teacher checkpoint.
    """
    if payload.get("kind") != "multi_teacher" or "batched" not in payload:
        raise ValueError(f"not a batched multi-teacher checkpoint (kind {payload.get('kind')!r})")
    common = {key: v for key, v in payload.items() if key not in ("kind", "teachers", "batched", "rng")}
    names, batched = list(payload["teachers"]), payload["batched"]
    out = {}
    for t, name in enumerate(names):
        actor, critic = teacher_state(batched["model"], t, len(names))
        out[name] = dict(common, actor_state_dict=actor, critic_state_dict=critic, kind="ppo", teacher=name)
        if optimizer:
            out[name]["optimizer_state_dict"] = teacher_optimizer_state(batched["optimizer"], t)
    return out


class MultiTeacherRunner(RolloutLoop):
    """Train one PPO teacher per object of ``env.cfg.scene.objects`` (strided partitions, one batched network)."""

    partition_prefix = "Teacher"

    def __init__(
        self,
        env: VecEnv,
        agent: AgentCfg,
        *,
        log_dir: str | None,
        device: str = "cpu",
        run_config: dict | None = None,
        progress: bool = True,
    ) -> None:
        self.env, self.agent, self.device = env, agent, device
        self.log_dir = log_dir
        self.run_config = run_config or {}
        self.progress = progress
        self.names = list(dict.fromkeys(env.cfg.scene.objects))
        self.partition_names = tuple(self.names)
        self.progress_name = "teachers"
        k = len(self.names)
        if env.num_envs % k:
            raise ValueError(f"{env.num_envs} worlds do not split evenly over {k} teachers")
        obs = env.get_observations()
        self.multi_gpu = init_distributed(device)
        """rsl_rl's multi-GPU dict under torchrun (gradients and KL averaged over ranks), else None."""
        cfg = ppo_train_dict(agent, env, num_envs=env.num_envs // k)
        self.obs_groups = {"actor": list(agent.actor_obs), "critic": list(agent.critic_obs)}
        self.actor_cfg = serialize_model_cfg(cfg["actor"])
        actor_spec = dict(cfg["actor"])
        offset = None
        if "offset_slice" in actor_spec:
            offset = ("student", tuple(actor_spec["offset_slice"]), actor_spec.get("offset_mask"))
        model = BatchedActorCritic(
            k,
            actor_groups=self.obs_groups["actor"],
            critic_groups=self.obs_groups["critic"],
            obs=obs,
            num_actions=env.num_actions,
            hidden_dims=agent.actor_hidden_dims,
            init_std=agent.init_std,
            offset=offset,
        )
        if tuple(agent.critic_hidden_dims) != tuple(agent.actor_hidden_dims):
            raise ValueError("the eight-teacher mode needs agent.critic_hidden_dims == agent.actor_hidden_dims")
        # each teacher starts from rsl_rl's own initialization of its models
        actor_class, actor_kw = resolve_class(cfg["actor"])
        critic_class, critic_kw = resolve_class(cfg["critic"])
        for t in range(k):
            part = obs[t::k]
            actor = actor_class(part, self.obs_groups, "actor", env.num_actions, **actor_kw)
            critic = critic_class(part, self.obs_groups, "critic", 1, **critic_kw)
            model.load_teacher(t, actor.state_dict(), critic.state_dict())
        self.alg = BatchedPPO(
            model,
            num_envs=env.num_envs,
            num_steps=agent.num_steps_per_env,
            num_actions=env.num_actions,
            device=device,
            distributed=self.multi_gpu is not None,
            **{key: cfg["algorithm"][key] for key in PPO_SETTINGS},  # one teacher's rsl_rl settings
        )
        self.env_steps = 0
        self.current_learning_iteration = 0
        """Next iteration to run."""

    # ------------------------------------------------------------------ the loop's hooks (runners/loop.py)
    @property
    def num_steps(self) -> int:
        """Control steps per world and iteration."""
        return self.agent.num_steps_per_env

    @property
    def save_interval(self) -> int:
        """Iterations between checkpoints."""
        return self.agent.save_interval

    def begin(self) -> None:
        """Open the log; every rank starts from rank 0's networks."""
        self.open_log()
        if self.multi_gpu is not None:
            broadcast_module(self.alg.model)

    def end(self, *, aborted: bool) -> None:
        """Close the log; under torchrun print the parameter checksum the distributed test compares."""
        self.close_log()
        if self.multi_gpu is not None and not aborted:
            report_checksum(self.alg.model)

    def act(self, obs: TensorDict) -> torch.Tensor:
        """Every world's action from its teacher."""
        return self.alg.act(obs)

    def record(self, obs: TensorDict, rewards: torch.Tensor, dones: torch.Tensor, extras: dict) -> None:
        """The step's rewards (scaled for the learner), dones and time-outs."""
        self.alg.process_env_step(rewards * self.agent.reward_scale, dones, extras["time_outs"].to(self.device))

    def end_rollout(self, obs: TensorDict) -> None:
        """Returns and advantages per teacher."""
        self.alg.compute_returns(obs)

    def update(self) -> torch.Tensor:
        """One batched PPO update of all teachers; mean losses (K, 3)."""
        return self.alg.update()

    def loss_scalars(self, losses: torch.Tensor) -> dict[str, float]:
        """``Teacher/<object>/Loss/*`` and ``Teacher/<object>/Policy/mean_std`` (one host read)."""
        scalars: dict[str, float] = {}
        values, stds = losses.tolist(), self.alg.model.std().mean(-1).flatten().tolist()
        rates = self.alg.learning_rate  # one host read
        for p, name in enumerate(self.names):
            prefix = f"Teacher/{name}"
            for key, v in zip(LOSS_NAMES, values[p], strict=True):
                scalars[f"{prefix}/Loss/{key}"] = v
            scalars[f"{prefix}/Loss/learning_rate"] = rates[p]
            scalars[f"{prefix}/Policy/mean_std"] = stds[p]
        return scalars

    # ------------------------------------------------------------------ checkpoints
    def save(self, path: str) -> None:
        """Write the resumable run checkpoint and, next to it, one PPO checkpoint per teacher (without RNG streams)."""
        header = self.checkpoint_header()
        rng = header.pop("rng")
        payload = dict(header, obs_groups=self.obs_groups, actor_cfg=self.actor_cfg)
        payload.update(kind="multi_teacher", teachers=self.names, batched=self.alg.state_dict())
        atomic_save(dict(payload, rng=rng), path)
        for name, teacher in split_checkpoint(payload).items():
            atomic_save(teacher, Path(path).parent / f"teacher_{name}.pt")
        if self.writer is not None:
            self.writer.save_model(path, payload["iter"])

    def load(self, path: str, *, resume: bool = True) -> None:
        """Restore a ``save`` checkpoint (all teachers).

        Checkpoints of the earlier one-PPO-per-teacher layout load too (their networks; the optimizer starts
        fresh).

        Raises:
            ValueError: If it is not a multi-teacher checkpoint of this task and teacher set.
        """
        payload = read_checkpoint(path, map_location=self.device)
        if payload.get("kind") != "multi_teacher":
            raise ValueError(f"{path} is not a multi-teacher checkpoint")
        teachers = list(payload["teachers"])
        if teachers != self.names:
            raise ValueError(f"{path} has teachers {teachers}, this run {self.names}")
        check_signature(payload["signature"], env_signature(self.env), path=Path(path).name)
        if "batched" in payload:
            self.alg.load_state_dict(payload["batched"])
        else:
            for t, name in enumerate(self.names):
                saved = payload["teachers"][name]
                self.alg.model.load_teacher(t, saved["actor_state_dict"], saved["critic_state_dict"])
        if resume:
            self.restore_header(payload)
