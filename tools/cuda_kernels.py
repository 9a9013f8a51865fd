"""Compile a scene's Warp kernels for a CUDA architecture on a machine without a GPU.

Warp compiles each module when one of its kernels first runs; on a fresh GPU machine the in-hand
scene's modules take minutes of that machine's time before the first step. This tool builds the
scene on the CPU, takes the modules its first steps loaded, compiles each for ``--arch`` through
Warp's bundled NVRTC (``warp.compile_aot_module``) and copies the binaries and their metadata to
``--out``, laid out as Warp's kernel cache. On the GPU machine, copy that folder's contents into
``$WARP_CACHE_PATH/<warp version>/`` (tools/gpu_runs.sh does) and Warp loads them instead of
compiling: its load lines then say "(cached)". A module whose hash differs there (other options, a
different Warp) is compiled as usual, so a stale folder costs nothing but its transfer.

    python tools/cuda_kernels.py --arch 90 --out .cache/cuda-kernels      # H100 / H200 (sm_90)
"""

from __future__ import annotations

import argparse
import shutil
import sys
import time
from pathlib import Path

import torch
import warp as wp
from warp._src.context import user_modules

import tacbpm_tasks


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--arch", type=int, default=90, help="CUDA compute capability ×10 (90: Hopper)")
    parser.add_argument("--task", default="InHandAnyPose")
    parser.add_argument("--object", default="sphere_0.5")
    parser.add_argument("--out", default=".cache/cuda-kernels")
    args = parser.parse_args()

    env = tacbpm_tasks.make(args.task, object=args.object, num_envs=2, device="cpu")
    for _ in range(2):
        env.step(torch.zeros(env.num_envs, env.num_actions))
    used = [m for m in list(user_modules.values()) if m.execs]
    out = Path(args.out)
    shutil.rmtree(out, ignore_errors=True)
    cache = Path(wp.config.kernel_cache_dir)
    t0 = time.perf_counter()
    for module in used:
        for path in wp.compile_aot_module(module, arch=args.arch, use_ptx=False):
            path = Path(path)
            dest = out / path.parent.relative_to(cache)
            dest.mkdir(parents=True, exist_ok=True)
            shutil.copy2(path, dest)
            for meta in path.parent.glob("*.meta"):
                shutil.copy2(meta, dest)
    size = sum(f.stat().st_size for f in out.rglob("*") if f.is_file())
    print(
        f"{len(used)} modules compiled for sm_{args.arch} in {time.perf_counter() - t0:.0f} s "
        f"-> {out} ({size / 2**20:.1f} MiB)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
