"""Shared by the asset generators: write their output, or with ``--check`` fail if the committed files differ."""

from __future__ import annotations

import sys
from pathlib import Path


def write_or_check(files: dict[Path, str], *, check: bool, tool: str) -> int:
    """Write ``files`` (path -> text), or with ``check`` report the stale ones; returns the exit code."""
    stale = [p for p, text in files.items() if not p.is_file() or p.read_text() != text]
    if check:
        for p in stale:
            print(f"{p} is out of date: run python tools/{tool}", file=sys.stderr)
        return 1 if stale else 0
    for p, text in files.items():
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text)
        print(f"wrote {p}")
    return 0
