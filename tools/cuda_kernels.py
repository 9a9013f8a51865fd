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
    size = sum(f.stat().st_size for f in out.rglob("*") if f.is_file())
    packed = pack(out)
    print(
        f"{len(used)} modules of {', '.join(names)} compiled for sm_{args.arch} in {time.perf_counter() - t0:.0f} s "
        f"-> {out} ({size / 2**20:.1f} MiB), {packed} ({packed.stat().st_size / 2**20:.1f} MiB)"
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
