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


@pytest.fixture(scope="session")
def tiny_run(tmp_path_factory) -> Path:
    """One tiny sphere_0.5 teacher run (4 worlds, 2 iterations of 4 steps, a checkpoint per iteration), trained
    once per test session and shared: tests copy it before changing anything in it."""
    from tacbpm.cli import train as train_cli

    root = tmp_path_factory.mktemp("tiny_run")
    argv = ["--task", "InHandAnyPose", "--object", "sphere_0.5", "--device", "cpu", "--no-progress"]
    argv += ["--num-envs", "4", "--agent.num-steps-per-env", "4", "--agent.save-interval", "1"]
    assert train_cli.main([*argv, "--max-iterations", "2", "--log-root", str(root)]) == 0
    (run,) = (root / "InHandAnyPose").iterdir()
    return run
