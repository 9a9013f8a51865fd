"""Per-iteration bookkeeping shared by the runners: episode statistics and the progress bar."""

from __future__ import annotations

import statistics
import sys
import time

import torch
from tqdm import tqdm


def episode_scalars(ep_extras: list[dict]) -> dict[str, float]:
    """Mean of each ``extras['log']`` key over the steps of one iteration (rsl_rl's aggregation)."""
    out = {}
    for key in dict.fromkeys(k for info in ep_extras for k in info):
        values = []
        for info in ep_extras:
            if key not in info:
                continue
            v = info[key]
            v = v.detach().float().flatten().cpu() if isinstance(v, torch.Tensor) else torch.tensor([float(v)])
            values.append(v)
        if values:
            out[key if "/" in key else f"Episode/{key}"] = torch.cat(values).mean().item()
    return out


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


def budget_exhausted(*, env_steps: int, max_env_steps: int, wall_start: float, max_wall_time: float) -> bool:
    """Whether an env-step budget or a wall-time limit (0: none) has been reached."""
    if max_env_steps and env_steps >= max_env_steps:
        return True
    return bool(max_wall_time) and time.time() - wall_start > max_wall_time


def buffer_mean(buffer: object) -> float | None:
    """Mean of a deque of episode returns/lengths, or None if empty."""
    return statistics.mean(buffer) if len(buffer) > 0 else None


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
