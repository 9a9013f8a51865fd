"""The evaluation protocol: a fixed number of randomized attempts per row, batched over worlds.

Each world runs ``ceil(attempts / num_envs)`` episodes in order and the first ``attempts`` episodes
(world-major within each round) are counted, so every attempt is counted once and short episodes are not
over-represented. The policy is deterministic, the environment in its evaluation setting (goals uniform
on SO(3), 0.2 rad tolerance, no curriculum). Success ends an episode; a drop or the time-out is a
failure; Steps† counts a failed attempt at the episode cap.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from tacbpm.eval.stats import mean_ci, rate_ci, wilson_interval


@dataclass
class Attempts:
    """Per-attempt outcomes of one evaluation row."""

    success: np.ndarray
    """Success flags, (attempts,)."""
    drop: np.ndarray
    """Drop flags, (attempts,)."""
    length: np.ndarray
    """Episode length [control steps], (attempts,)."""
    initial_error: np.ndarray
    """Orientation error at the episode start [rad], (attempts,)."""
    final_error: np.ndarray
    """Orientation error at the episode end [rad], (attempts,)."""
    cap: int
    """Episode cap (Steps† of a failed attempt)."""

    @property
    def steps_dagger(self) -> np.ndarray:
        """Steps†: the episode length of a success, the cap for a failure."""
        return np.where(self.success, self.length, self.cap)

    @property
    def rotation_progress(self) -> np.ndarray:
        """Fraction of the initial orientation error removed, (e0 − e_end) / e0."""
        return (self.initial_error - self.final_error) / np.maximum(self.initial_error, 1e-6)

    def summary(self) -> dict[str, float]:
        """Rates with the paper's normal-approximation 95 % CI, a Wilson interval, Steps† with 1.96·s/√n."""
        n, k = len(self.success), int(self.success.sum())
        steps, steps_ci = mean_ci(self.steps_dagger)
        progress, progress_ci = mean_ci(self.rotation_progress)
        low, high = wilson_interval(k, n)
        return {
            "attempts": n,
            "success": k / n,
            "success_ci": rate_ci(k, n),
            "success_wilson_low": low,
            "success_wilson_high": high,
            "steps": steps,
            "steps_ci": steps_ci,
            "drop": float(self.drop.mean()),
            "drop_ci": rate_ci(int(self.drop.sum()), n),
            "rotation_progress": progress,
            "rotation_progress_ci": progress_ci,
        }


def collect_episodes(
    env: VecEnv, policy: Callable[[TensorDict], torch.Tensor], attempts: int, keys: tuple[str, ...]
) -> dict[str, np.ndarray]:
    """Per-episode values of ``extras[key]`` at episode end for ``attempts`` episodes (see the module docstring).

    Also records ``initial_rot_err``: ``env.rot_err`` at each episode's start. ``env`` must be freshly
    reset (every world at the start of an episode), e.g. just built.
    """
    n = env.num_envs
    rounds = math.ceil(attempts / n)
    done_count = torch.zeros(n, dtype=torch.long, device=env.device)
    names = (*keys, "initial_rot_err")
    records: dict[str, list] = {k: [[] for _ in range(n)] for k in names}
    e0 = env.rot_err.clone()
    obs = env.get_observations()
    with torch.inference_mode():
        while int(done_count.min()) < rounds:
            obs, _, dones, extras = env.step(policy(obs))
            finished = (dones.bool() & (done_count < rounds)).nonzero().squeeze(-1).tolist()
            values = {k: extras[k].float().cpu().numpy() for k in keys}
            e0_np = e0.cpu().numpy()
            for w in finished:
                for k in keys:
                    records[k][w].append(values[k][w])
                records["initial_rot_err"][w].append(e0_np[w])
            done_count += dones.long()
            e0 = torch.where(dones.bool(), env.rot_err, e0)  # the error at the start of the new episodes
    order = [(r, w) for r in range(rounds) for w in range(n)][:attempts]
    return {k: np.array([v[w][r] for r, w in order]) for k, v in records.items()}


def evaluate(env: VecEnv, policy: Callable[[TensorDict], torch.Tensor], attempts: int) -> Attempts:
    """Run ``attempts`` In-Hand-to-AnyPose episodes of a deterministic ``policy`` (obs -> joint targets)."""
    rec = collect_episodes(env, policy, attempts, ("success", "drop", "nonfinite", "episode_length", "rot_err"))
    return Attempts(
        success=rec["success"] > 0,
        drop=(rec["drop"] > 0) | (rec["nonfinite"] > 0),
        length=rec["episode_length"].astype(int),
        initial_error=rec["initial_rot_err"],
        final_error=rec["rot_err"],
        cap=int(env.max_episode_length),
    )


@dataclass
class GoalRuns:
    """Per-episode outcomes of the consecutive-goals protocol (:func:`evaluate_consecutive`)."""

    goals: np.ndarray
    """Goals reached in a row in each episode, (episodes,), 0 … ``cap``."""
    end: np.ndarray
    """Why each episode ended: ``drop``, ``goal_timeout`` or ``cap``, (episodes,)."""
    cap: int
    """Goals after which an episode ends as a full success."""

    def summary(self) -> dict[str, float | str]:
        """Mean consecutive goals with 1.96·s/√n, their distribution, and the share of episodes with a goal.

        ``any_goal`` is Isaac Lab's rate (episodes that reached at least one goal); ``goals_p10`` … ``p90`` and
        ``at_cap`` describe the distribution, ``goals`` lists every episode's count (for the CSV).
        """
        n = len(self.goals)
        mean, ci = mean_ci(self.goals)
        k_any = int((self.goals > 0).sum())
        p10, median, p90 = np.percentile(self.goals, [10, 50, 90])
        ends = {reason: float((self.end == reason).mean()) for reason in ("drop", "goal_timeout", "cap")}
        return {
            "episodes": n,
            "consecutive": mean,
            "consecutive_ci": ci,
            "goals_p10": float(p10),
            "goals_median": float(median),
            "goals_p90": float(p90),
            "at_cap": ends["cap"],
            "any_goal": k_any / n,
            "any_goal_ci": rate_ci(k_any, n),
            "end_drop": ends["drop"],
            "end_goal_timeout": ends["goal_timeout"],
            "cap": self.cap,
            "goals": " ".join(str(int(g)) for g in self.goals),
        }


def evaluate_consecutive(
    env: VecEnv, policy: Callable[[TensorDict], torch.Tensor], episodes: int, *, goal_timeout: int, cap: int
) -> GoalRuns:
    """Consecutive goals as OpenAI (Dactyl) and DexPBT count them, batched over worlds like :func:`evaluate`.

    ``env`` is in :func:`tacbpm_tasks.consecutive_goals_setting` (goals continue past success, no time-out of
    its own) and freshly reset. Each episode counts the goals reached in a row until the object drops (or its
    physics blows up), a goal is not reached within ``goal_timeout`` control steps, or ``cap`` goals are
    reached; the protocol then resets the world itself (:meth:`TaskEnv.reset_worlds`). Each world runs
    ``ceil(episodes / num_envs)`` episodes; the first ``episodes`` (world-major within a round) are counted.
    """
    n = env.num_envs
    rounds = math.ceil(episodes / n)
    goals = torch.zeros(n, dtype=torch.long, device=env.device)
    since = torch.zeros_like(goals)  # control steps into the current goal
    counted = torch.zeros_like(goals)
    records: list[list[tuple[int, str]]] = [[] for _ in range(n)]
    obs = env.get_observations()
    with torch.inference_mode():
        while int(counted.min()) < rounds:
            obs, _, dones, extras = env.step(policy(obs))
            success, dones = extras["success"].bool(), dones.bool()
            goals += success.long()
            since = torch.where(success, 0, since + 1)
            timed_out = (since >= goal_timeout) & ~dones
            capped = (goals >= cap) & ~dones
            ended = dones | timed_out | capped
            if bool(ended.any()):
                for w in (ended & (counted < rounds)).nonzero().squeeze(-1).tolist():
                    why = "cap" if bool(goals[w] >= cap) else ("drop" if bool(dones[w]) else "goal_timeout")
                    records[w].append((int(goals[w]), why))
                counted += ended.long()
                restart = timed_out | capped  # a drop was reset by the env's own step
                if bool(restart.any()):
                    obs = env.reset_worlds(restart)
                goals.masked_fill_(ended, 0)
                since.masked_fill_(ended, 0)
    order = [records[w][r] for r in range(rounds) for w in range(n)][:episodes]
    return GoalRuns(goals=np.array([g for g, _ in order]), end=np.array([e for _, e in order]), cap=cap)


def evaluate_axis(env: VecEnv, policy: Callable[[TensorDict], torch.Tensor], attempts: int) -> dict[str, float]:
    """Axis-rotation row (one object, one command) with 95 % CIs.

    Mean signed/total/perpendicular angle [deg], drop rate, and the real-robot success rate
    (> 180° about the commanded axis within 20 s, no drop).
    """
    rec = collect_episodes(
        env, policy, attempts, ("signed_angle", "total_angle", "perp_angle", "drop", "nonfinite", "axis_success")
    )
    dropped = (rec["drop"] > 0) | (rec["nonfinite"] > 0)
    out = {"attempts": attempts}
    for key in ("signed_angle", "total_angle", "perp_angle"):
        out[key], out[f"{key}_ci"] = mean_ci(np.degrees(rec[key]))
    k = int(dropped.sum())
    out["drop"], out["drop_ci"] = k / attempts, rate_ci(k, attempts)
    ok = int(((rec["axis_success"] > 0) & ~dropped).sum())
    out["success"], out["success_ci"] = ok / attempts, rate_ci(ok, attempts)
    return out


def grasp_summary(
    success: np.ndarray, pos_err_cm: np.ndarray, rot_err_deg: np.ndarray, *, cap_cm: float, cap_deg: float
) -> dict[str, float]:
    """Table V row from per-attempt outcomes: success rate, position [cm] and rotation [deg] errors.

    A failed attempt counts as the caps; every error is capped. Rates and means with the paper's 95 % CI.
    """
    success = np.asarray(success, dtype=bool)
    pos = np.where(success, np.minimum(pos_err_cm, cap_cm), cap_cm)
    rot = np.where(success, np.minimum(rot_err_deg, cap_deg), cap_deg)
    n, k = len(success), int(success.sum())
    out = {"attempts": n, "success": k / n, "success_ci": rate_ci(k, n)}
    out["pos_err_cm"], out["pos_err_cm_ci"] = mean_ci(pos)
    out["rot_err_deg"], out["rot_err_deg_ci"] = mean_ci(rot)
    return out


def evaluate_grasp(env: VecEnv, policy: Callable[[TensorDict], torch.Tensor], attempts: int) -> dict[str, float]:
    """Grasp-to-AnyPose row (one object): success rate, errors [cm, deg] and drops with 95 % CIs.

    ``attempts`` episodes of one goal each (the env in its evaluation setting,
    ``grasp.continue_after_success=False``); errors are those at the step the goal was reached.
    """
    rec = collect_episodes(env, policy, attempts, ("success", "drop", "nonfinite", "pos_err_cm", "rot_err_deg"))
    out = grasp_summary(
        rec["success"] > 0,
        rec["pos_err_cm"],
        rec["rot_err_deg"],
        cap_cm=env.cfg.grasp.error_cap_cm,
        cap_deg=env.cfg.grasp.error_cap_deg,
    )
    dropped = (rec["drop"] > 0) | (rec["nonfinite"] > 0)
    out["drop"], out["drop_ci"] = float(dropped.mean()), rate_ci(int(dropped.sum()), attempts)
    return out
