"""Learning curves (PNG) from runs' MCAP logs.

python tools/plot_curves.py --runs main=runs/InHandAnyPose/<a>,scratch=runs/InHandAnyPose/<b> --out curves.png
python tools/plot_curves.py --runs teachers=runs/.../<run> --tags Teacher/sphere_0.5/Attempts/success_rate --out t.png
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from tacbpm.eval.plots import DEFAULT_CURVES, plot_learning_curves


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", required=True, help="label=run_folder,... (a bare folder is its own label)")
    parser.add_argument("--out", default="curves.png")
    parser.add_argument("--tags", default=",".join(DEFAULT_CURVES), help="comma-separated scalar tags")
    parser.add_argument("--smoothing", type=int, default=5, help="moving-average window [iterations]")
    args = parser.parse_args()
    runs = dict(item.split("=", 1) if "=" in item else (Path(item).name, item) for item in args.runs.split(","))
    path = plot_learning_curves(runs, args.out, tags=tuple(args.tags.split(",")), smoothing=args.smoothing)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
