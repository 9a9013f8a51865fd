"""A folder of runs as a few pieces that fit a time-limited GPU job's return limits, and back.

``pack`` writes ``<out>/<name>.tar.part-aa, -ab, ...`` (``--part-mib`` each) from ``root``: every YAML,
Markdown, CSV, JSON and ``teacher_<object>.pt`` file under it, and per run folder (one holding a
``config.yaml``) its configs, logs, ``prior.pt`` and newest checkpoint. A run that reached its budget travels
without its optimizer state (what evaluation and the next stage need, about a third of the size); an
unfinished one travels whole, so it resumes exactly. ``unpack`` restores the folder from the pieces.

    python tools/run_state.py pack /tmp/runs/pipeline $OUT --name pipeline_state
    python tools/run_state.py unpack .resume/pipeline /tmp/runs --name pipeline_state
"""

from __future__ import annotations

import argparse
import io
import sys
import tempfile
from pathlib import Path

import torch

from tacbpm.checkpoints import latest_checkpoint, read_checkpoint, without_optimizer
from tacbpm.runs import has_checkpoint, record_files, run_finished
from tacbpm.runs import pack as pack_tar
from tacbpm.runs import unpack as unpack_tar

SMALL = ("*.yaml", "*.md", "*.csv", "*.json", "teacher_*.pt")
"""Taken wherever they are under the root (teacher_<object>.pt: the teachers a pipeline distills)."""


def run_files(run: Path) -> list[Path]:
    """A run folder's configs, logs, prior and newest checkpoint."""
    files = [*record_files(run), *run.glob("prior.pt")]
    if has_checkpoint(run):
        files.append(latest_checkpoint(run))
    return files


def slim_checkpoint(path: Path) -> bytes:
    """A checkpoint's bytes without its optimizer state (about a third of the size)."""
    data = io.BytesIO()
    torch.save(without_optimizer(read_checkpoint(path)), data)
    return data.getvalue()


def pack(root: Path, out: Path, name: str, part_mib: int) -> list[Path]:
    """``root`` as ``<out>/<name>.tar.part-*``; returns the pieces."""
    runs = sorted(c.parent for c in root.rglob("config.yaml"))
    members: list[tuple[str, Path | bytes]] = []
    for pattern in SMALL:
        members += [(str(path.relative_to(root.parent)), path) for path in sorted(root.rglob(pattern))]
    for run in runs:
        finished = run_finished(run)
        for path in run_files(run):
            arcname = str(path.relative_to(root.parent))
            if path.name.startswith("model_") and finished:
                members.append((arcname, slim_checkpoint(path)))
            elif path.suffix != ".yaml":  # configs (and teacher files) went in with the small files
                members.append((arcname, path))
    with tempfile.TemporaryDirectory() as tmp:
        tar = pack_tar(Path(tmp) / "state.tar", members)
        data = tar.read_bytes()
    size = part_mib * 2**20
    out.mkdir(parents=True, exist_ok=True)
    pieces = []
    for k in range(0, max(len(data), 1), size):
        index = k // size
        piece = out / f"{name}.tar.part-{chr(97 + index // 26)}{chr(97 + index % 26)}"
        piece.write_bytes(data[k : k + size])
        pieces.append(piece)
    return pieces


def unpack(src: Path, dest: Path, name: str) -> None:
    """Restore what :func:`pack` wrote (the pieces in ``src``) under ``dest``."""
    pieces = sorted(src.glob(f"{name}.tar.part-*"))
    if not pieces:
        raise SystemExit(f"no {name}.tar.part-* in {src}")
    dest.mkdir(parents=True, exist_ok=True)
    unpack_tar(b"".join(p.read_bytes() for p in pieces), dest)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("pack", help="a folder of runs as pieces")
    p.add_argument("root")
    p.add_argument("out")
    p.add_argument("--name", default="state")
    p.add_argument("--part-mib", type=int, default=15)
    p = sub.add_parser("unpack", help="restore a packed folder")
    p.add_argument("src", help="folder with the pieces")
    p.add_argument("dest", help="where the packed folder goes (its parent)")
    p.add_argument("--name", default="state")
    args = parser.parse_args()
    if args.cmd == "pack":
        pieces = pack(Path(args.root), Path(args.out), args.name, args.part_mib)
        total = sum(p.stat().st_size for p in pieces)
        print(f"packed {args.root}: {len(pieces)} pieces, {total / 2**20:.1f} MiB")
    else:
        unpack(Path(args.src), Path(args.dest), args.name)
        print(f"unpacked into {args.dest}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
