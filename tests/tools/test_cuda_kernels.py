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


from tools import cuda_kernels as ck  # noqa: E402


def fake_module(cache, name, *, arch="sm90", when=None):
    """A module folder as Warp's kernel cache holds it (``wp_<name>_<hash>/`` with its .meta and binary)."""
    import os

    d = cache / f"wp_{name}_abc1234"
    d.mkdir(parents=True)
    (d / f"{d.name}.meta").write_text('{"shared_memory_bytes": {}}')
    (d / f"{d.name}.{arch}.cubin").write_bytes(name.encode() * 10)
    if when is not None:
        os.utime(d, (when, when))
    return d


def test_a_call_harvests_only_the_modules_it_compiled_and_archives_merge_without_duplicates(tmp_path, monkeypatch):
    """The first H200 smoke compiled 38 modules the CPU-built cache could not hold (CUDA-only solver and collision
    variants); the harvest packs what a call wrote into its cache, not what it unpacked there."""
    import time

    cache = tmp_path / "cache"
    start = time.time()
    fake_module(cache, "unpacked", when=start - 3600)  # from the carried archive: its folder keeps the old time
    fake_module(cache, "_tile_cholesky_factorize_block")
    fake_module(cache, "newton._src.sim.model")
    cpu = cache / "wp_cpu_only_abc1234"
    cpu.mkdir()
    (cpu / "wp_cpu_only_abc1234.o").write_bytes(b"x")  # a CPU module: nothing for the GPU cache
    assert ck.harvest(cache, start, tmp_path / "a.tar.xz") == 2
    arch, modules = ck.read_archive((tmp_path / "a.tar.xz").read_bytes(), "a")
    assert arch == "sm90" and sorted(modules) == [
        "wp__tile_cholesky_factorize_block_abc1234",
        "wp_newton._src.sim.model_abc1234",
    ]
    assert ck.harvest(cache, time.time() + 60, tmp_path / "none.tar.xz") == 0
    assert not (tmp_path / "none.tar.xz").exists()
    later = tmp_path / "later"
    fake_module(later, "newton._src.sim.model")
    fake_module(later, "mesh_triangle_contacts_to_reducer_kernel")
    ck.harvest(later, start, tmp_path / "b.tar.xz")
    merged = ck.merge((tmp_path / "a.tar.xz").read_bytes(), (tmp_path / "b.tar.xz").read_bytes())
    assert len(ck.read_archive(merged, "merged")[1]) == 3
    out = tmp_path / "cuda-kernels"
    fake_module(out, "_tile_cholesky_factorize_block")  # the CPU-built cache has this one already
    (tmp_path / "kernels").mkdir()
    (tmp_path / "kernels" / "sm90.tar.xz").write_bytes(merged)
    monkeypatch.setattr(ck, "HARVESTED", tmp_path / "kernels")
    assert ck.add_harvested(out, 90) == 2 and len(list(out.glob("*/*.sm90.cubin"))) == 3
    assert ck.add_harvested(out, 80) == 0  # no archive for that architecture


BAD_MEMBERS = {
    "../evil.meta": "is not a Warp module's file",
    "wp_x_1/wp_x_1.sm90.cubin": "lacks its metadata",
    "wp_x_1/run.sh": "is not a Warp module's file",
}


@pytest.mark.parametrize(("member", "problem"), BAD_MEMBERS.items())
def test_a_kernel_archive_with_anything_but_module_files_is_refused_by_name(tmp_path, member, problem):
    import io
    import tarfile

    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w:xz") as tar:
        info = tarfile.TarInfo(member)
        info.size = 1
        tar.addfile(info, io.BytesIO(b"x"))
    with pytest.raises(ValueError, match=problem):
        ck.read_archive(buf.getvalue(), "kernels.tar.xz")
    with pytest.raises(ValueError, match="not a readable tar.xz"):
        ck.read_archive(b"not an archive", "kernels.tar.xz")
