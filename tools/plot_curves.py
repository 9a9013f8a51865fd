"""Learning curves (PNG) from runs' MCAP logs.

python tools/plot_curves.py --runs main=runs/InHandAnyPose/<a>,scratch=runs/InHandAnyPose/<b> --out curves.png
python tools/plot_curves.py --runs teachers=runs/.../<run> --tags Teacher/sphere_0.5/Attempts/success_rate --out t.png

``--csv table.csv --every 10`` also writes the tags' values at every 10th iteration, one column per run and tag.
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

from tacbpm.eval.plots import DEFAULT_CURVES, plot_learning_curves
from tacbpm.logging import read_run_scalars


def write_csv(runs: dict[str, str], tags: list[str], path: str, every: int) -> None:
    """The tags' values of every ``every``-th iteration (blank where a run did not log one), one column each."""
    series = {}
    for label, folder in runs.items():
        scalars = read_run_scalars(folder)
        for tag in tags:
            series[f"{label}:{tag}" if len(runs) > 1 else tag] = scalars.get(tag, {})
    iterations = sorted({it for values in series.values() for it in values if it % every == 0})
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["iteration", *series])
        for it in iterations:
            writer.writerow([it, *(f"{v[it]:.6g}" if it in v else "" for v in series.values())])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", required=True, help="label=run_folder,... (a bare folder is its own label)")
    parser.add_argument("--out", default="curves.png")
    parser.add_argument("--tags", default=",".join(DEFAULT_CURVES), help="comma-separated scalar tags")
    parser.add_argument("--smoothing", type=int, default=5, help="moving-average window [iterations]")
    parser.add_argument("--csv", default=None, help="also write the tags' values to this CSV")
    parser.add_argument("--every", type=int, default=1, help="CSV rows at every N-th iteration")
    args = parser.parse_args()
    if args.every < 1:
        parser.error("--every must be >= 1")
    runs = dict(item.split("=", 1) if "=" in item else (Path(item).name, item) for item in args.runs.split(","))
    path = plot_learning_curves(runs, args.out, tags=tuple(args.tags.split(",")), smoothing=args.smoothing)
    print(f"wrote {path}")
    if args.csv:
        write_csv(runs, args.tags.split(","), args.csv, args.every)
        print(f"wrote {args.csv}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
