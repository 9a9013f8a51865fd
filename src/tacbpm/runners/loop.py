"""The training iteration every runner shares: rollout, update, budgets, checkpoints, logging.

PPO (one policy), the K batched teachers and the distillation are algorithms with one interface (rsl_rl's);
:class:`RolloutLoop` runs them, saves and loads them, and the runners keep only what they build and report.
One iteration reads the device once (the episode statistics, in :meth:`RolloutLoop.log`), besides what
the update itself needs.
"""

from __future__ import annotations

import sys
import time
from abc import ABC, abstractmethod
from pathlib import Path

import torch
from tensordict import TensorDict

from tacbpm.checkpoints import read_checkpoint
from tacbpm.distributed import report_checksum
from tacbpm.files import atomic_save
from tacbpm.logging.mcap_log import McapLogWriter
from tacbpm.memory import device_card
from tacbpm.runners.budget import Budget
from tacbpm.runners.checkpoint import check_signature, env_signature, rng_state, set_rng_state
from tacbpm.runners.progress import (
    EpisodeReturns,
    ProgressBar,
    env_episode_log,
    perf_scalars,
    warn_env_counts,
    write_scalars,
)
from tacbpm.runners.stop import RunInterrupted, StopRequest


class RolloutLoop(ABC):
    """``learn``, checkpoints and logging on top of an algorithm with rsl_rl's interface.

    The algorithm (``alg``) is rsl_rl's PPO, the K batched teachers or the latent distillation; each has
    ``act``, ``process_env_step``, ``compute_returns``, ``update`` (-> its losses), ``save`` (-> dict),
    ``load(dict)``, ``train_mode``, ``get_policy`` and ``broadcast_parameters``, as rsl_rl's algorithms do.
    Subclasses set ``env``, ``alg``, ``device``, ``log_dir``, ``run_config``, ``num_steps``, ``save_interval``,
    ``progress`` (show the bar) and ``progress_name``, and implement :meth:`loss_scalars`; ``kind`` is their
    checkpoint kind (:data:`tacbpm.checkpoints.CHECKPOINT_KEYS`). ``partition_names`` (with ``partition_prefix``)
    adds per-partition scalars (``<prefix>/<name>/...``) for the strided teacher partitions; a checkpoint holds
    them as ``teachers`` and loads only into a run of the same teachers.
    """

    kind: str
    """The checkpoint kind this runner writes and loads."""
    partition_names: tuple[str, ...] = ()
    """Names of the strided partitions to report separately (none: all worlds together)."""
    partition_prefix: str = ""
    """Tag prefix of the per-partition scalars."""
    reward_scale: float = 1.0
    """Factor on the rewards the algorithm learns from (the logged returns are the environment's)."""
    distributed: bool = False
    """A torchrun job: rank 0's networks are broadcast at the start and a checksum printed at the end."""
    env_steps: int = 0
    """Environment steps collected so far (over resumes)."""
    current_learning_iteration: int = 0
    """Next iteration to run."""
    alg: object
    """The algorithm (rsl_rl's interface, see the class docstring)."""
    num_steps: int
    """Control steps per world and iteration."""
    save_interval: int
    """Iterations between checkpoints."""
    _warned: frozenset[str] = frozenset()
    """Environment counters already warned about (:func:`warn_env_counts`)."""
    _writer: McapLogWriter | None = None

    @abstractmethod
    def loss_scalars(self, losses: object) -> dict[str, float]:
        """The update's scalars (losses, learning rates, std) for the log."""

    def checkpoint_meta(self) -> dict:
        """What this runner's checkpoints hold besides the header and the algorithm's state."""
        return {}

    def signature_groups(self, payload: dict) -> list[str] | None:
        """Observation groups a loaded checkpoint must agree on with the environment (``None``: all it saved)."""
        return None

    def after_save(self, path: Path, payload: dict) -> None:
        """Files written next to a checkpoint (per-teacher files, the prior bundle); none by default."""
        return None

    # ------------------------------------------------------------------ the log
    @property
    def writer(self) -> object | None:
        """The MCAP log writer (``None`` on ranks > 0 and without a log folder)."""
        return self._writer

    def open_log(self) -> None:
        """Open the run's MCAP log in ``log_dir`` (if any) and store the run config in it."""
        if self.log_dir is not None:
            self._writer = McapLogWriter(self.log_dir)
            self._writer.store_config(self.env.cfg, self.run_config)

    def close_log(self, *, aborted: bool) -> None:
        """Finish the MCAP log (also when ``aborted``: an exception is on its way)."""
        if self._writer is not None:
            self._writer.stop()

    def begin(self) -> None:
        """Before the first iteration: training mode, rank 0's networks on every rank, then the log opened."""
        self.alg.train_mode()
        if self.distributed:
            self.alg.broadcast_parameters()
        self.open_log()

    def end(self, *, aborted: bool) -> None:
        """After the last iteration: close the log; under torchrun print the parameter checksum."""
        self.close_log(aborted=aborted)
        if self.distributed and not aborted:
            report_checksum(self.alg.get_policy())

    # ------------------------------------------------------------------ the checkpoint protocol
    def checkpoint_header(self) -> dict:
        """What every checkpoint holds besides the algorithm's state.

        The last iteration, env steps, run config, the env's signature and state (curriculum), the RNG streams, and
        the card it trained on (``torch.cuda.get_device_name``, ``CPU``): what a zoo entry records, never a flag.
        """
        return {
            "card": device_card(self.device),
            "iter": self.current_learning_iteration - 1,
            "env_steps": self.env_steps,
            "config": self.run_config,
            "signature": env_signature(self.env),
            "env_state": self.env.state_dict(),
            "rng": rng_state(self.env),
        }

    def restore_header(self, payload: dict) -> None:
        """Go on where ``payload`` stopped: the next iteration, its env steps, the env's state and RNG streams."""
        self.current_learning_iteration = int(payload["iter"]) + 1
        self.env_steps = int(payload.get("env_steps", 0))
        self.env.load_state_dict(payload.get("env_state", {}))
        if "rng" in payload:
            set_rng_state(payload["rng"], self.env)

    def save(self, path: str | Path, infos: dict | None = None) -> None:
        """Atomically write the algorithm's state, :meth:`checkpoint_header` and :meth:`checkpoint_meta`."""
        payload = {**self.alg.save(), **self.checkpoint_header(), **self.checkpoint_meta(), "kind": self.kind}
        if self.partition_names:
            payload["teachers"] = list(self.partition_names)
        if infos is not None:
            payload["infos"] = infos
        atomic_save(payload, path)
        self.after_save(Path(path), payload)
        if self.writer is not None:
            self.writer.save_model(str(path), payload["iter"])

    def load(
        self,
        path: str | Path,
        load_cfg: dict | None = None,
        strict: bool = True,
        map_location: str | None = None,
        *,
        resume: bool = True,
    ) -> dict:
        """Load a checkpoint of this runner's kind; with ``resume`` also the iteration, steps, curriculum and RNG.

        Returns:
            The checkpoint's ``infos`` (rsl_rl's runner contract), ``{}`` if none.

        Raises:
            ValueError: If the checkpoint is of another kind, another teacher set, task or dimensions.
        """
        payload = read_checkpoint(path, map_location=map_location or self.device)
        kind = payload.get("kind")
        if kind != self.kind:
            raise ValueError(f"{path} is a '{kind}' checkpoint; this run loads '{self.kind}' checkpoints")
        teachers = list(payload.get("teachers", ()))
        if teachers != list(self.partition_names):
            raise ValueError(f"{path} has teachers {teachers}, this run {list(self.partition_names)}")
        groups = self.signature_groups(payload)
        check_signature(payload["signature"], env_signature(self.env), groups=groups, path=Path(path).name)
        if load_cfg is None and not resume:  # the networks and the optimizer, not where the run stood
            load_cfg = {"actor": True, "critic": True, "optimizer": True, "iteration": False, "rnd": True}
        self.alg.load(payload, load_cfg, strict)
        if resume:
            self.restore_header(payload)
        return payload.get("infos") or {}

    # ------------------------------------------------------------------ the loop
    def learn(self, max_iterations: int, max_env_steps: int = 0, max_wall_time: float = 0.0) -> None:
        """Train until ``max_iterations`` iterations in total, ``max_env_steps`` steps or ``max_wall_time`` s.

        Raises:
            RunInterrupted: On SIGINT/SIGTERM, after the iteration in flight finished and was saved.
        """
        wall_start, env = time.time(), self.env
        budget = Budget(max_iterations, max_env_steps, max_wall_time)
        self.begin()
        obs = env.get_observations().to(self.device)
        returns = EpisodeReturns(env.num_envs, self.device, partitions=max(len(self.partition_names), 1))
        it0 = self.current_learning_iteration
        bar = ProgressBar(total=max_iterations, initial=it0, desc=self.progress_name, enabled=self.progress)
        last, saved = None, None  # the last iteration this call ran, and the last one saved
        try:
            with StopRequest() as stop:
                for it in range(self.current_learning_iteration, max_iterations):
                    if budget.stop_early(env_steps=self.env_steps, wall_start=wall_start):
                        break
                    scalars, obs = self.iteration(it, returns, obs)
                    last = it
                    bar.update(
                        fps=scalars["Perf/total_fps"],
                        reward=scalars.get("Train/mean_reward"),
                        success=scalars.get("Attempts/success_rate"),
                        env_steps=self.env_steps,
                    )
                    if self.log_dir is not None and (it + 1) % self.save_interval == 0:
                        saved = self._save_iteration(it)
                    signum = stop.agreed()
                    if signum is not None:
                        if self.log_dir is not None and saved != it:
                            saved = self._save_iteration(it)
                        raise RunInterrupted(signum, self._checkpoint_path(it) if self.log_dir else None)
            if self.log_dir is not None and last is not None and saved != last:  # unless just saved
                self._save_iteration(last)
        except BaseException:
            bar.close()
            try:
                self.end(aborted=True)
            except Exception as close_err:  # closing the log of a failing run (a full disk) must not hide why
                print(f"note: while stopping, also: {close_err}", file=sys.stderr)
            raise
        bar.close()
        self.end(aborted=False)

    def iteration(self, it: int, returns: EpisodeReturns, obs: TensorDict) -> tuple[dict[str, float], TensorDict]:
        """One rollout and update from ``obs``; returns the logged scalars and the last observations."""
        env = self.env
        start = time.time()
        with torch.inference_mode():
            for _ in range(self.num_steps):
                actions = self.alg.act(obs)
                obs, rewards, dones, extras = env.step(actions.to(env.device))
                obs, rewards, dones = obs.to(self.device), rewards.to(self.device), dones.to(self.device)
                returns.step(obs, rewards, dones)
                self.alg.process_env_step(obs, rewards * self.reward_scale, dones, extras)
            collect_time = time.time() - start
            start = time.time()
            self.alg.compute_returns(obs)
        losses = self.alg.update()
        learn_time = time.time() - start
        self.env_steps += self.num_steps * env.num_envs
        self.current_learning_iteration = it + 1
        return self.log(it, collect_time, learn_time, losses, returns), obs

    def _checkpoint_path(self, it: int) -> Path:
        return Path(self.log_dir) / f"model_{it}.pt"

    def _save_iteration(self, it: int) -> int:
        self.save(str(self._checkpoint_path(it)))
        return it

    def log(
        self, it: int, collect_time: float, learn_time: float, losses: object, returns: EpisodeReturns
    ) -> dict[str, float]:
        """Write this iteration's scalars (the update's, returns, episode statistics, timing); returns them."""
        scalars = self.loss_scalars(losses)
        k = max(len(self.partition_names), 1)
        ret_total, ret_parts = returns.pop()
        env_total, env_parts = env_episode_log(self.env, k)
        for name, ret, part in zip(self.partition_names, ret_parts, env_parts, strict=False):
            for key, value in {**ret, **part}.items():
                scalars[f"{self.partition_prefix}/{name}/{key}"] = value
        scalars.update(ret_total)
        scalars.update(env_total)
        scalars.update(perf_scalars(self.num_steps * self.env.num_envs, collect_time, learn_time, self.env_steps))
        self._warned = warn_env_counts(scalars, self._warned)
        write_scalars(self.writer, scalars, it)
        return scalars
