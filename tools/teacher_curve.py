r"""Evaluation success against training minutes: a teacher's checkpoints evaluated with the protocol, one curve.

Each checkpoint (``model_<it>.pt`` of one run) is evaluated like ``tacbpm-eval`` (1000 attempts, goals uniform on
SO(3), success within 0.2 rad, seed 0) and placed at the training minutes its run had spent by then
(collection + update time summed over iterations, from the run's MCAP logs). Evaluated checkpoints are cached
in ``<out>.csv`` (rerunning adds only the missing ones); the figure is ``<out>.png``. Reference points
(e.g. an earlier commit's teacher) are drawn as single markers.

    python tools/teacher_curve.py --log results/ab/njmax256 --label "recipe, njmax 256 (H100)" \
        --checkpoints runs/ab/njmax256/InHandAnyPose/<run>/model_{99,199,299,350}.pt \
        --point "2c4b137 (H200)=7.8:0.683:0.029" --object sphere_0.5 --out results/ab/curve
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

FIELDS = ("label", "checkpoint", "iteration", "env_steps", "train_min", "attempts", "success", "success_ci")


def minutes_at(scalars: dict[str, dict[int, float]], iteration: int) -> float:
    """Training minutes (collection + update) of iterations ``0 .. iteration``."""
    times = (scalars.get("Perf/collection_time", {}), scalars.get("Perf/learning_time", {}))
    return sum(v for series in times for it, v in series.items() if it <= iteration) / 60.0


def load_rows(path: Path) -> list[dict]:
    if not path.is_file():
        return []
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def save_rows(path: Path, rows: list[dict]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=FIELDS)
        writer.writeheader()
        writer.writerows(rows)


def evaluate(checkpoint: Path, obj: str, episodes: int, num_envs: int, device: str) -> dict:
    from tacbpm.cli.eval import EvalArgs, evaluate_row

    return evaluate_row(str(checkpoint), obj, EvalArgs(episodes=episodes, num_envs=num_envs, device=device), seed=0)


def parse_point(text: str) -> tuple[str, float, float, float]:
    """``label=minutes:success:ci`` -> (label, minutes, success, ci)."""
    label, _, values = text.rpartition("=")
    minutes, success, ci = (float(v) for v in values.split(":"))
    return label, minutes, success, ci


def plot(rows: list[dict], points: list[tuple[str, float, float, float]], out: Path, title: str) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.2, 3.4))
    for label in dict.fromkeys(r["label"] for r in rows):
        mine = sorted((r for r in rows if r["label"] == label), key=lambda r: float(r["train_min"]))
        xs = [float(r["train_min"]) for r in mine]
        ys = [100 * float(r["success"]) for r in mine]
        es = [100 * float(r["success_ci"]) for r in mine]
        ax.errorbar(xs, ys, yerr=es, marker="o", capsize=3, label=label)
    for label, minutes, success, ci in points:
        ax.errorbar([minutes], [100 * success], yerr=[100 * ci], marker="s", capsize=3, linestyle="none", label=label)
    ax.axhline(90, color="grey", linewidth=0.8, linestyle="--")
    ax.set_xlabel("training minutes (collection + update)")
    ax.set_ylabel("eval success [%]")
    ax.set_ylim(0, 100)
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--checkpoints",
        default="",
        help="comma list of model_<it>.pt of one run, or of an eight-teacher run's teacher_<object>.pt files "
        "(tools/zoo.py teachers), each evaluated on its own object",
    )
    parser.add_argument("--log", required=True, help="the run folder with its log*.mcap (the minutes come from it)")
    parser.add_argument("--label", required=True, help="curve label; '{object}' is replaced by the teacher's object")
    parser.add_argument("--point", action="append", default=[], help="reference marker: label=minutes:success:ci")
    parser.add_argument("--object", default="sphere_0.5", help="object of checkpoints that do not name their teacher")
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--num-envs", type=int, default=1000)
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--out", default="results/ab/curve", help="<out>.csv and <out>.png")
    args = parser.parse_args()

    from tacbpm.checkpoints import read_checkpoint
    from tacbpm.logging.mcap_log import read_run_scalars

    out = Path(args.out)
    rows = load_rows(out.with_suffix(".csv"))
    scalars = read_run_scalars(args.log)
    if not scalars:
        raise SystemExit(f"--log {args.log}: no log*.mcap with scalars there")
    for path in (Path(p) for p in args.checkpoints.split(",") if p):
        payload = read_checkpoint(path)
        iteration, obj = int(payload["iter"]), payload.get("teacher", args.object)
        label = args.label.replace("{object}", obj)
        if any(r["label"] == label and int(r["iteration"]) == iteration for r in rows):
            continue
        summary = evaluate(path, obj, args.episodes, args.num_envs, args.device)
        rows.append(
            {
                "label": label,
                "checkpoint": path.name,
                "iteration": iteration,
                "env_steps": int(payload.get("env_steps", 0)),
                "train_min": f"{minutes_at(scalars, iteration):.4f}",
                "attempts": summary["attempts"],
                "success": summary["success"],
                "success_ci": summary["success_ci"],
            }
        )
        save_rows(out.with_suffix(".csv"), rows)  # after every checkpoint: a stopped run keeps its rows
        minutes = float(rows[-1]["train_min"])
        print(f"{label} {path.name}: {100 * summary['success']:.1f} % at {minutes:.2f} min", flush=True)
    points = [parse_point(p) for p in args.point]
    objects = sorted({r["label"] for r in rows}) if "{object}" in args.label else [args.object]
    what = ", ".join(objects) if len(objects) < 3 else "per teacher"
    title = f"{what}: {args.episodes} attempts per point, SO(3) goals, 0.2 rad"
    print(f"wrote {plot(rows, points, out.with_suffix('.png'), title)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
