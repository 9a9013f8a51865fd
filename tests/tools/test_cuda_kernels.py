"""The ahead-of-time CUDA kernel cache is built on a machine without a GPU (slow: NVRTC compiles ~60 modules)."""

import subprocess
import sys

import pytest


@pytest.mark.slow
def test_cuda_kernels_writes_sm90_binaries_with_their_metadata(tmp_path, repo_root):
    out = tmp_path / "cuda-kernels"
    cmd = [sys.executable, "tools/cuda_kernels.py", "--arch", "90", "--out", str(out)]
    run = subprocess.run(cmd, cwd=repo_root, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr[-3000:]
    tactile = [d for d in out.iterdir() if d.name.startswith("wp_tacbpm_tasks.sim.tactile_")]
    assert len(tactile) == 1, sorted(d.name for d in out.iterdir())
    files = {f.suffixes[-1] for f in tactile[0].iterdir()}
    assert {".cubin", ".meta"} <= files
    assert len(list(out.glob("*/*.sm90.cubin"))) >= 40
    scenes = {d.name.split("_")[0] for d in out.iterdir()}
    assert any(d.name.startswith("wp_tacbpm_tasks.sim.taxels_") for d in out.iterdir()), scenes  # the grids too
    import tarfile

    with tarfile.open(tmp_path / "cuda-kernels.tar.xz") as tar:  # what a device call carries
        names = {m.name for m in tar if m.isfile()}
    assert names == {str(f.relative_to(out)) for f in out.rglob("*") if f.is_file()}
