"""Several PPO specialists trained in one simulation, one per strided partition of the worlds.

World ``i`` holds object ``i % K`` and belongs to teacher ``i % K`` (the strided layout the distillation
uses too). Each teacher is an ordinary rsl_rl ``PPO`` (actor-critic, rollout storage, optimizer) built
on a view of its partition and updated only on its partition's samples; one ``env.step`` advances
all of them. Eight 1024-world teachers thus share one 8192-world GPU simulation instead of eight runs.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import torch
from rsl_rl.algorithms import PPO
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from tacbpm.config import AgentCfg, ppo_train_dict
from tacbpm.distributed import init_distributed, report_checksum
from tacbpm.files import atomic_save, read_checkpoint
from tacbpm.logging.mcap_log import McapLogWriter
from tacbpm.models.model_cfg import serialize_model_cfg
from tacbpm.runners.checkpoint import check_signature, env_signature, rng_state, set_rng_state
from tacbpm.runners.progress import (
    EpisodeReturns,
    ProgressBar,
    budget_exhausted,
    env_episode_log,
    perf_scalars,
    warn_nonfinite_actions,
    write_scalars,
)


class PartitionEnv(VecEnv):
    """A ``VecEnv``-shaped view of some worlds of an environment (sizes and observations only)."""

    def __init__(self, env: VecEnv, ids: torch.Tensor) -> None:
        self.env, self.ids = env, ids
        self.num_envs = len(ids)
        self.num_actions = env.num_actions
        self.max_episode_length = env.max_episode_length
        self.episode_length_buf = env.episode_length_buf[ids]
        self.device = env.device
        self.cfg = env.cfg

    def get_observations(self) -> TensorDict:
        """Observations of the partition's worlds."""
        return self.env.get_observations()[self.ids]

    def step(self, actions: torch.Tensor) -> tuple:
        """Not stepped on its own: the runner steps the whole environment."""
        raise NotImplementedError("partitions are stepped through the full environment")


class MultiTeacherRunner:
    """Train one PPO teacher per object of ``env.cfg.scene.objects`` (strided partitions)."""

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
        k = len(self.names)
        if env.num_envs % k:
            raise ValueError(f"{env.num_envs} worlds do not split evenly over {k} teachers")
        self.ids = [torch.arange(p, env.num_envs, k, device=env.device) for p in range(k)]
        obs = env.get_observations()
        self.multi_gpu = init_distributed(device)
        """rsl_rl's multi-GPU dict under torchrun (each teacher averages its gradients over ranks), else None."""
        self.algs: list[PPO] = []
        for p, ids in enumerate(self.ids):
            view = PartitionEnv(env, ids)
            cfg = ppo_train_dict(agent, env, num_envs=len(ids), run_name=self.names[p])
            cfg["multi_gpu"] = self.multi_gpu
            self.algs.append(PPO.construct_algorithm(obs[ids], view, cfg, device))
            self.obs_groups = cfg["obs_groups"]
            self.actor_cfg = serialize_model_cfg(cfg["actor"])
        self.writer: McapLogWriter | None = None
        self.env_steps = 0
        self.current_learning_iteration = 0
        """Next iteration to run."""
        self._warned_nan = False

    def learn(self, max_iterations: int, max_env_steps: int = 0, max_wall_time: float = 0.0) -> None:
        """Train all teachers until ``max_iterations`` in total (or the env-step budget)."""
        wall_start = time.time()
        env, T = self.env, self.agent.num_steps_per_env
        if self.log_dir is not None:
            self.writer = McapLogWriter(self.log_dir)
            self.writer.store_config(env.cfg, self.run_config)
        for alg in self.algs:
            alg.train_mode()
            if self.multi_gpu is not None:
                alg.broadcast_parameters()  # every rank starts from rank 0's networks
        obs = env.get_observations().to(self.device)
        parts = [obs[ids] for ids in self.ids]
        k = len(self.names)
        returns = EpisodeReturns(env.num_envs, self.device, partitions=k)
        scale = self.agent.reward_scale
        bar = ProgressBar(
            total=max_iterations, initial=self.current_learning_iteration, desc="teachers", enabled=self.progress
        )
        it = self.current_learning_iteration - 1
        try:
            for it in range(self.current_learning_iteration, max_iterations):
                if budget_exhausted(
                    env_steps=self.env_steps,
                    max_env_steps=max_env_steps,
                    wall_start=wall_start,
                    max_wall_time=max_wall_time,
                ):
                    break
                start = time.time()
                with torch.inference_mode():
                    for _ in range(T):
                        actions = torch.empty(env.num_envs, env.num_actions, device=self.device)
                        for alg, ids, part in zip(self.algs, self.ids, parts, strict=True):
                            actions[ids] = alg.act(part)
                        obs, rewards, dones, extras = env.step(actions.to(env.device))
                        obs, rewards, dones = obs.to(self.device), rewards.to(self.device), dones.to(self.device)
                        returns.step(obs, rewards, dones)
                        time_outs = extras["time_outs"].to(self.device)
                        for p, (alg, ids) in enumerate(zip(self.algs, self.ids, strict=True)):
                            parts[p] = obs[ids]
                            alg.process_env_step(
                                parts[p], rewards[ids] * scale, dones[ids], {"time_outs": time_outs[ids]}
                            )
                    collect_time = time.time() - start
                    start = time.time()
                    for alg, part in zip(self.algs, parts, strict=True):
                        alg.compute_returns(part)
                losses = [alg.update() for alg in self.algs]
                learn_time = time.time() - start
                self.env_steps += T * env.num_envs
                self.current_learning_iteration = it + 1
                scalars = self._log(it, collect_time, learn_time, losses, returns)
                bar.update(
                    fps=scalars["Perf/total_fps"],
                    reward=scalars.get("Train/mean_reward"),
                    success=scalars.get("Attempts/success_rate"),
                    env_steps=self.env_steps,
                )
                if self.log_dir is not None and (it + 1) % self.agent.save_interval == 0:
                    self.save(os.path.join(self.log_dir, f"model_{it}.pt"))
            if self.log_dir is not None and it >= 0:
                self.save(os.path.join(self.log_dir, f"model_{it}.pt"))
        finally:
            bar.close()
            if self.writer is not None:
                self.writer.stop()
        if self.multi_gpu is not None:
            report_checksum(torch.nn.ModuleList([alg.get_policy() for alg in self.algs]))

    def _log(
        self, it: int, collect_time: float, learn_time: float, losses: list[dict], returns: EpisodeReturns
    ) -> dict[str, float]:
        """Per-teacher (``Teacher/<object>/...``) and overall scalars of this iteration, written to the log."""
        k = len(self.names)
        ret_total, ret_parts = returns.pop()
        env_total, env_parts = env_episode_log(self.env, k)
        scalars: dict[str, float] = {}
        for p, name in enumerate(self.names):
            prefix = f"Teacher/{name}"
            for key, v in losses[p].items():
                scalars[f"{prefix}/Loss/{key}"] = v
            scalars[f"{prefix}/Loss/learning_rate"] = self.algs[p].learning_rate
            scalars[f"{prefix}/Policy/mean_std"] = self.algs[p].get_policy().output_std.mean().item()
            for key, v in {**ret_parts[p], **env_parts[p]}.items():
                scalars[f"{prefix}/{key}"] = v
        scalars.update(ret_total)
        scalars.update(env_total)
        scalars.update(
            perf_scalars(self.agent.num_steps_per_env * self.env.num_envs, collect_time, learn_time, self.env_steps)
        )
        self._warned_nan = warn_nonfinite_actions(scalars, self._warned_nan)
        write_scalars(self.writer, scalars, it)
        return scalars

    # ------------------------------------------------------------------ checkpoints
    def _common(self) -> dict:
        return {
            "iter": self.current_learning_iteration - 1,
            "env_steps": self.env_steps,
            "config": self.run_config,
            "signature": env_signature(self.env),
            "obs_groups": self.obs_groups,
            "actor_cfg": self.actor_cfg,
            "env_state": self.env.state_dict() if hasattr(self.env, "state_dict") else {},
        }

    def save(self, path: str) -> None:
        """Write the resumable run checkpoint and, next to it, one PPO checkpoint per teacher."""
        common = self._common()
        payload = dict(
            common,
            kind="multi_teacher",
            teachers={n: a.save() for n, a in zip(self.names, self.algs, strict=True)},
            rng=rng_state(self.env),
        )
        atomic_save(payload, path)
        for name, alg in zip(self.names, self.algs, strict=True):
            atomic_save(dict(alg.save(), **common, kind="ppo", teacher=name), Path(path).parent / f"teacher_{name}.pt")
        if self.writer is not None:
            self.writer.save_model(path, common["iter"])

    def load(self, path: str, *, resume: bool = True) -> None:
        """Restore a ``save`` checkpoint (all teachers).

        Raises:
            ValueError: If it is not a multi-teacher checkpoint of this task and teacher set.
        """
        payload = read_checkpoint(path, map_location=self.device)
        if payload.get("kind") != "multi_teacher":
            raise ValueError(f"{path} is not a multi-teacher checkpoint")
        if list(payload["teachers"]) != self.names:
            raise ValueError(f"{path} has teachers {list(payload['teachers'])}, this run {self.names}")
        check_signature(payload["signature"], env_signature(self.env), path=Path(path).name)
        for name, alg in zip(self.names, self.algs, strict=True):
            alg.load(payload["teachers"][name], None, True)
        if resume:
            self.current_learning_iteration = int(payload["iter"]) + 1
            self.env_steps = int(payload["env_steps"])
            if hasattr(self.env, "load_state_dict"):
                self.env.load_state_dict(payload.get("env_state", {}))
            set_rng_state(payload["rng"], self.env)
