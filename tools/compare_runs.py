r"""Are two trees of runs bit-identical? Every tensor of every checkpoint, matched by its place in the tree.

For refactors that must not change what training computes: make the same runs with the code before and
after (e.g. the commands of ``tests/tacbpm/data/checkpoints_f302a6a/README.md`` in a worktree of each commit)
and compare. Run folders are matched by their log root (``<root>/<name>/<task>/<stamp>``: the stamps differ);
within a checkpoint every tensor is compared with ``torch.equal`` (weights, optimizer, normalizers, RNG streams,
the curriculum), and the entries, iteration and step counts too. The run config (paths, command lines) is
left out.

    python tools/compare_runs.py /tmp/fx_before /tmp/fx_after       # exit 1 on any difference
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Iterator
from pathlib import Path

import torch

from tacbpm.checkpoints import read_checkpoint

SKIPPED = ("config", "meta")
"""Checkpoint entries that name paths and command lines rather than what was computed."""


def tensors(payload: object, prefix: str = "") -> Iterator[tuple[str, torch.Tensor]]:
    """(dotted key, tensor) of every tensor in ``payload`` (nested dicts and lists), ``SKIPPED`` entries left out."""
    if isinstance(payload, torch.Tensor):
        yield prefix, payload
    elif isinstance(payload, dict):
        for key, value in payload.items():
            if key not in SKIPPED:
                yield from tensors(value, f"{prefix}.{key}" if prefix else str(key))
    elif isinstance(payload, (list, tuple)):
        for k, value in enumerate(payload):
            yield from tensors(value, f"{prefix}[{k}]")


def run_folders(root: Path) -> dict[str, Path]:
    """Run folders below ``root`` (those holding a checkpoint) by their path without the final stamp."""
    runs = {}
    for folder in sorted({p.parent for p in root.rglob("*.pt")}):
        key = str(folder.parent.relative_to(root))
        if key in runs:
            raise ValueError(f"{root}: two runs under {key}; give trees with one run per log root")
        runs[key] = folder
    return runs


def compare(a: Path, b: Path) -> tuple[int, list[str]]:
    """The number of tensors compared and the differences (one line each) between the trees ``a`` and ``b``."""
    runs_a, runs_b = run_folders(a), run_folders(b)
    problems = [f"only in {a if k in runs_a else b}: {k}" for k in sorted(runs_a.keys() ^ runs_b.keys())]
    count = 0
    for key in sorted(runs_a.keys() & runs_b.keys()):
        files_a = {p.name for p in runs_a[key].glob("*.pt")}
        files_b = {p.name for p in runs_b[key].glob("*.pt")}
        problems += [f"{key}: {name} in one tree only" for name in sorted(files_a ^ files_b)]
        for name in sorted(files_a & files_b):
            pa, pb = read_checkpoint(runs_a[key] / name), read_checkpoint(runs_b[key] / name)
            problems += [f"{key}/{name}: entry {k} in one only" for k in sorted(pa.keys() ^ pb.keys())]
            ta, tb = dict(tensors(pa)), dict(tensors(pb))
            problems += [f"{key}/{name}: {t} in one only" for t in sorted(ta.keys() ^ tb.keys())]
            for t in sorted(ta.keys() & tb.keys()):
                count += 1
                if ta[t].shape != tb[t].shape or ta[t].dtype != tb[t].dtype or not torch.equal(ta[t], tb[t]):
                    problems.append(f"{key}/{name}: {t} differs")
            problems += [
                f"{key}/{name}: {field} {pa.get(field)} != {pb.get(field)}"
                for field in ("iter", "env_steps")
                if pa.get(field) != pb.get(field)
            ]
    return count, problems


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("a", type=Path)
    parser.add_argument("b", type=Path)
    args = parser.parse_args(argv)
    count, problems = compare(args.a, args.b)
    for line in problems:
        print(line)
    print(f"{count} tensors compared, {len(problems)} differences")
    return 1 if problems or not count else 0


if __name__ == "__main__":
    sys.exit(main())
