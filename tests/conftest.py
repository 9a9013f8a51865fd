"""Shared test setup: one Warp kernel cache for the whole run, quiet Warp, small CPU scenes."""

from __future__ import annotations

import os
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# Kernels compile on first use (minutes on 2 cores); every test and subprocess reuses this cache.
os.environ.setdefault("WARP_CACHE_PATH", str(ROOT / ".cache" / "warp"))
# Offscreen OpenGL for the video tests (Mesa's EGL on CPU machines); read when mujoco is first imported.
os.environ.setdefault("MUJOCO_GL", "egl")

import pytest  # noqa: E402
import warp as wp  # noqa: E402

wp.config.quiet = True


@pytest.fixture(scope="session")
def repo_root() -> Path:
    return ROOT
