"""Compile the scenes' Warp kernels for a CUDA architecture on a machine without a GPU.

Warp compiles each module when one of its kernels first runs; on a fresh GPU machine a scene's modules take
minutes of that machine's time before the first step. This tool builds each scene the product runs on the
CPU (``--scenes``, default all of :data:`SCENES`: the in-hand task with pads and with the taxel grids, the axis
task, the arm-hand grasp task), takes the modules their first steps loaded, compiles each for ``--arch``
through Warp's bundled NVRTC (``warp.compile_aot_module``) and copies the binaries and their metadata to
``--out``, laid out as Warp's kernel cache, and packs it as ``<out>.tar.xz`` (~1.6 MiB of ~22). On the GPU
machine, unpack that into ``$WARP_CACHE_PATH/<warp version>/`` and Warp loads them instead of compiling: its load
lines then say "(cached)" (the campaign's units list those that say "(compiled)", :func:`compiled_modules`). A
module whose hash differs there (other options, a different Warp) is compiled as usual, so a stale folder costs
nothing but its transfer.

A CPU run cannot name every module a CUDA run loads: on a GPU the MuJoCo-Warp solver takes its tiled Cholesky
and line-search kernels and the collision pipeline its CUDA narrow phases, and a module is loaded at each hash it
has while kernels are still being added to it. So every campaign call on a GPU packs the module folders Warp
compiled during it (:func:`harvest`, ``kernels.tar.xz`` beside its ``unit.json``), ``python -m tools.campaign
land`` merges them into ``results/campaign/kernels/sm<arch>.tar.xz`` (:func:`merge`), and this tool adds
those to what it compiles, so each lease compiles only what no earlier lease did (the first H200 smoke compiled 38
modules, 8 GPU-minutes' call spending ~4 of them on it: ``results/campaign/attempts.jsonl``).

    python tools/cuda_kernels.py --arch 90 --out .cache/cuda-kernels      # H100 / H200 (sm_90), every scene
    python tools/cuda_kernels.py --scenes in-hand,taxels                   # some of them
"""

from __future__ import annotations

import argparse
import re
import shutil
import sys
import time
from pathlib import Path

SCENES = {
    "in-hand": ("InHandAnyPose", "sphere_0.5", False),
    "taxels": ("InHandAnyPose", "sphere_0.5", True),
    "axis": ("AxisRotation", "sphere_0.5", False),
    "grasp": ("GraspAnyPose", "rubber_hammer", False),
}
"""Name -> (task, object, taxel grids on): the scenes whose modules the campaign's units load."""

LOAD_LINE = re.compile(r"Module (\S+) \w+ load on device '(cuda:\d+)' took [\d.]+ ms\s+\((\w+)\)")
"""Warp's line for a module loaded on a CUDA device: its name, the device, and ``cached`` or ``compiled``."""


HARVESTED = Path(__file__).resolve().parents[1] / "results" / "campaign" / "kernels"
"""Where the modules GPU calls compiled are kept, one ``sm<arch>.tar.xz`` per architecture."""
MODULE_FILE = re.compile(r"wp_[\w.]+/wp_[\w.]+\.(meta|(sm\d+)\.(cubin|ptx))")
"""A member of a kernel archive: a module folder's metadata or binary (``wp_<module>_<hash>/<file>``)."""


def new_modules(cache: Path, since: float) -> list[Path]:
    """The module folders holding CUDA binaries that Warp wrote into ``cache`` since ``since``.

    ``cache`` is Warp's kernel cache for one Warp version; these are what a call compiled (an unpacked archive
    keeps its folders' older times).
    """
    return sorted(
        d for d in cache.glob("wp_*") if d.is_dir() and d.stat().st_mtime >= since and any(d.glob("*.sm*.cubin"))
    )


def harvest(cache: Path, since: float, dest: Path) -> int:
    """Pack :func:`new_modules` as ``dest`` (tar.xz; none: no file); returns how many."""
    import tarfile

    modules = new_modules(cache, since)
    if modules:
        with tarfile.open(dest, "w:xz") as tar:
            for module in modules:
                for f in sorted(module.iterdir()):
                    if MODULE_FILE.fullmatch(f"{module.name}/{f.name}"):
                        tar.add(f, arcname=f"{module.name}/{f.name}")
    return len(modules)


def read_archive(data: bytes, what: str) -> tuple[str, dict[str, dict[str, bytes]]]:
    """A kernel archive's architecture (``sm90``) and its modules (folder -> file -> bytes), checked.

    Only module files (:data:`MODULE_FILE`), one architecture, every module with its metadata and a binary.

    Raises:
        ValueError: Naming ``what`` and the first member that is not so.
    """
    import io
    import tarfile

    modules: dict[str, dict[str, bytes]] = {}
    arches = set()
    try:
        with tarfile.open(fileobj=io.BytesIO(data), mode="r:xz") as tar:
            for m in tar.getmembers():
                if m.isdir():
                    continue
                match = MODULE_FILE.fullmatch(m.name)
                if not m.isfile() or not match:
                    raise ValueError(f"{what}: {m.name!r} is not a Warp module's file (wp_<module>/<file>.meta|.cubin)")
                if match.group(2):
                    arches.add(match.group(2))
                modules.setdefault(m.name.split("/")[0], {})[m.name.split("/")[1]] = tar.extractfile(m).read()
    except (tarfile.TarError, EOFError, OSError) as err:
        raise ValueError(f"{what}: not a readable tar.xz ({err})") from None
    if len(arches) != 1:
        raise ValueError(f"{what}: binaries for {sorted(arches) or 'no architecture'}, one architecture expected")
    for name, files in modules.items():
        if not any(f.endswith(".meta") for f in files) or not any(f.endswith((".cubin", ".ptx")) for f in files):
            raise ValueError(f"{what}: module {name} lacks its metadata or its binary")
    return arches.pop(), modules


def merge(*archives: bytes) -> bytes:
    """One archive of every module in ``archives`` (a module in several: the first's), as tar.xz bytes."""
    import io
    import tarfile

    merged: dict[str, dict[str, bytes]] = {}
    for i, data in enumerate(archives):
        for name, files in read_archive(data, f"archive {i}")[1].items():
            merged.setdefault(name, files)
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w:xz") as tar:
        for name in sorted(merged):
            for fname, content in sorted(merged[name].items()):
                info = tarfile.TarInfo(f"{name}/{fname}")
                info.size, info.mode = len(content), 0o644
                tar.addfile(info, io.BytesIO(content))
    return buf.getvalue()


def add_harvested(out: Path, arch: int) -> int:
    """Write the harvested modules for ``sm<arch>`` that ``out`` lacks into it; returns how many."""
    path = HARVESTED / f"sm{arch}.tar.xz"
    if not path.is_file():
        return 0
    _, modules = read_archive(path.read_bytes(), str(path))
    added = 0
    for name, files in modules.items():
        if (out / name).is_dir():
            continue
        (out / name).mkdir(parents=True)
        for fname, content in files.items():
            (out / name / fname).write_bytes(content)
        added += 1
    return added


def compiled_modules(log: str) -> list[str]:
    """The modules ``log`` (a run's output) says Warp compiled on a CUDA device rather than loaded cached."""
    return sorted({m.group(1) for m in LOAD_LINE.finditer(log) if m.group(3) == "compiled"})


def scene_modules(task: str, obj: str, taxels: bool) -> list:
    """The Warp modules two steps of ``task`` on ``obj`` (with the taxel grids if ``taxels``) load on the CPU."""
    import torch
    from warp._src.context import user_modules

    import tacbpm_tasks
    from tacbpm_tasks.config import TaxelCfg

    cfg = tacbpm_tasks.load_env_cfg(task, objects=(obj,), num_envs=2, device="cpu")
    if taxels:
        cfg.tactile.taxels = TaxelCfg()
    env = tacbpm_tasks.make_from_cfg(cfg)
    for _ in range(2):
        env.step(torch.zeros(env.num_envs, env.num_actions))
        env.reset_worlds(torch.ones(env.num_envs, dtype=torch.bool))  # the reset kernels (a step may reset none)
    return [m for m in list(user_modules.values()) if m.execs]


def main() -> int:
    import warp as wp

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--arch", type=int, default=90, help="CUDA compute capability x10 (90: Hopper)")
    parser.add_argument("--scenes", default=",".join(SCENES), help=f"comma list of {list(SCENES)}")
    parser.add_argument("--out", default=".cache/cuda-kernels")
    args = parser.parse_args()
    names = [s for s in args.scenes.split(",") if s]
    unknown = [s for s in names if s not in SCENES]
    if unknown:
        parser.error(f"unknown scenes {unknown}; known: {list(SCENES)}")

    used: dict[str, object] = {}
    for name in names:
        for module in scene_modules(*SCENES[name]):
            used.setdefault(module.name, module)
    out = Path(args.out)
    shutil.rmtree(out, ignore_errors=True)
    cache = Path(wp.config.kernel_cache_dir)
    t0 = time.perf_counter()
    for module in used.values():
        for path in wp.compile_aot_module(module, arch=args.arch, use_ptx=False):
            path = Path(path)
            dest = out / path.parent.relative_to(cache)
            dest.mkdir(parents=True, exist_ok=True)
            shutil.copy2(path, dest)
            for meta in path.parent.glob("*.meta"):
                shutil.copy2(meta, dest)
    compile_s = time.perf_counter() - t0
    harvested = add_harvested(out, args.arch)
    size = sum(f.stat().st_size for f in out.rglob("*") if f.is_file())
    packed = pack(out)
    print(
        f"{len(used)} modules of {', '.join(names)} compiled for sm_{args.arch} in {compile_s:.0f} s, {harvested} "
        f"more from GPU calls ({HARVESTED.name}/sm{args.arch}.tar.xz) -> {out} ({size / 2**20:.1f} MiB), {packed} "
        f"({packed.stat().st_size / 2**20:.1f} MiB)"
    )
    return 0


def pack(out: Path) -> Path:
    """``out`` as ``<out>.tar.xz``, what a device call carries (cubins compress about 13-fold).

    Members are relative to ``out``: on the GPU, ``tar xJf <out>.tar.xz -C $WARP_CACHE_PATH/<warp version>``.
    """
    import tarfile

    path = out.parent / f"{out.name}.tar.xz"
    with tarfile.open(path, "w:xz") as tar:
        for module in sorted(out.iterdir()):
            tar.add(module, arcname=module.name)
    return path


if __name__ == "__main__":
    sys.exit(main())
