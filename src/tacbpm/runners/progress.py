"""Per-iteration bookkeeping shared by the runners: episode statistics and the progress bar."""

from __future__ import annotations

import sys
import time
import warnings

import torch
from tqdm import tqdm

from tacbpm.algorithms.batched_ppo import check_partitions


class EpisodeReturns:
    """Returns and lengths of finishing episodes and a finiteness check, kept on the device.

    ``step`` is called once per control step and never reads the device from the host; ``pop`` reads the
    sums once per iteration, per strided partition (world ``i`` in partition ``i % partitions``).
    """

    def __init__(self, num_envs: int, device: str | torch.device, partitions: int = 1) -> None:
        check_partitions(num_envs, partitions, "strided partitions")
        self.partitions = partitions
        self._ret = torch.zeros(num_envs, device=device)
        self._len = torch.zeros(num_envs, device=device)
        self._sums = torch.zeros(3, num_envs, device=device)
        """Finished episodes' returns, lengths and count per world since the last pop."""
        self._nonfinite = torch.zeros((), dtype=torch.long, device=device)

    def step(self, obs: object, rewards: torch.Tensor, dones: torch.Tensor) -> None:
        """Account one step's rewards (N,) and dones (N,); count non-finite rewards and observations."""
        self._nonfinite += (~torch.isfinite(rewards)).sum()
        for value in obs.values():
            self._nonfinite += (~torch.isfinite(value)).sum()
        self._ret += rewards
        self._len += 1.0
        done = dones.bool()
        self._sums += torch.stack((self._ret, self._len, torch.ones_like(self._ret))) * done
        self._ret.masked_fill_(done, 0.0)
        self._len.masked_fill_(done, 0.0)

    def pop(self) -> tuple[dict[str, float], list[dict[str, float]]]:
        """(all worlds, per partition) ``Train/mean_reward`` and ``Train/mean_episode_length`` since the last pop.

        Raises:
            RuntimeError: If a reward or an observation was not finite (the environment should never emit one).
        """
        k = self.partitions
        sums = torch.cat((self._sums.view(3, -1, k).sum(1), self._nonfinite.expand(1, k).float())).cpu()
        self._sums.zero_()
        if sums[3, 0] > 0:
            raise RuntimeError(f"{int(sums[3, 0])} non-finite rewards or observations in this iteration")

        def scalars(ret: float, length: float, count: float) -> dict[str, float]:
            if count == 0:
                return {}
            return {"Train/mean_reward": ret / count, "Train/mean_episode_length": length / count}

        total = scalars(*(float(v) for v in sums[:3].sum(1)))
        return total, [scalars(*(float(v) for v in sums[:3, p])) for p in range(k)]


def env_episode_log(env: object, partitions: int = 1) -> tuple[dict[str, float], list[dict[str, float]]]:
    """The environment's episode statistics since the last call (its ``pop_episode_log``), or none."""
    pop = getattr(env, "pop_episode_log", None)
    if pop is None:
        return {}, [{} for _ in range(partitions)]
    return pop(partitions)


ENV_WARNINGS = {
    "Actions/nonfinite": "the policy emitted {n} non-finite action entries in one iteration; the environment sent "
    "them as mid-range (NaN) or range-end (±inf) targets ('Actions/nonfinite' in the log counts them)",
    "Physics/constraint_overflow": "{n} world-steps in one iteration needed more constraint rows than the solver "
    "allocates (env.sim.njmax): MuJoCo-Warp dropped the rest, so those contacts were missing. Raise env.sim.njmax "
    "or leave it unset ('Physics/constraint_overflow' in the log counts them)",
    "Physics/contact_overflow": "{n} world-steps in one iteration had more contacts than the shared contact buffers "
    "hold (MuJoCo-Warp's env.sim.nconmax per world, or the collision pipeline's estimate): the rest were dropped. "
    "Raise env.sim.nconmax or leave it unset ('Physics/contact_overflow' in the log counts them)",
}
"""Environment counters that warn (once per run and counter) when an iteration's count is not zero."""


def warn_env_counts(scalars: dict[str, float], warned: frozenset[str]) -> frozenset[str]:
    """Warn for each of :data:`ENV_WARNINGS` this iteration counts and ``warned`` lacks; returns the warned keys."""
    for key, message in ENV_WARNINGS.items():
        count = scalars.get(key, 0.0)
        if count > 0 and key not in warned:
            warnings.warn(message.format(n=int(count)), RuntimeWarning, stacklevel=2)
            warned |= {key}
    return warned


def perf_scalars(steps: int, collect_time: float, learn_time: float, env_steps: int) -> dict[str, float]:
    """Throughput and timing scalars of one iteration of ``steps`` environment steps."""
    return {
        "Perf/total_fps": steps / max(collect_time + learn_time, 1e-9),
        "Perf/collection_time": collect_time,
        "Perf/learning_time": learn_time,
        "Perf/env_steps": env_steps,
    }


def write_scalars(writer: object | None, scalars: dict[str, float], it: int) -> None:
    """Log every scalar of iteration ``it`` and flush (a no-op without a writer, e.g. on non-zero ranks)."""
    if writer is None:
        return
    for tag, value in scalars.items():
        writer.add_scalar(tag, value, it)
    writer.flush()


class ProgressBar:
    """tqdm bar over iterations: env-steps/s, mean reward, success rate and ETA.

    Disabled (``--no-progress``, logs, CI), it prints one plain line every ``print_every`` iterations instead.
    """

    def __init__(self, *, total: int, initial: int, desc: str, enabled: bool = True, print_every: int = 10) -> None:
        self.enabled, self.print_every, self.it, self.total, self.desc = enabled, print_every, initial, total, desc
        self.start = time.time()
        self.bar = tqdm(
            total=total,
            initial=initial,
            desc=desc,
            unit="it",
            disable=not enabled,
            file=sys.stdout,
            dynamic_ncols=True,
            mininterval=0.5,
        )

    def update(self, *, fps: float, reward: float | None, success: float | None, env_steps: int) -> None:
        """Advance by one iteration and show its numbers."""
        post = {"steps/s": f"{fps:,.0f}", "env-steps": f"{env_steps:,}"}
        if reward is not None:
            post["reward"] = f"{reward:.2f}"
        if success is not None:
            post["success"] = f"{success:.1%}"
        self.bar.set_postfix(post, refresh=False)
        self.bar.update(1)
        self.it += 1
        if not self.enabled and self.print_every and self.it % self.print_every == 0:
            text = " ".join(f"{k}={v}" for k, v in post.items())
            print(f"[{self.desc}] it {self.it}/{self.total} {text} ({time.time() - self.start:.0f} s)", flush=True)

    def close(self) -> None:
        """Finish the bar."""
        self.bar.close()
