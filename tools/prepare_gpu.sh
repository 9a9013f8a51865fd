#!/bin/bash
# Everything a lease needs, made here before asking for a machine (no GPU needed; ~6 minutes on 2 cores):
#   .gpu/1..3                     the GPU bundle's parts (../shared/device/gpu-bundle, the project's pinned versions)
#   .whl/                         what tacbpm-play's viewer needs and the bundle lacks (viser, websockets, msgspec)
#   .cache/cuda-kernels.tar.xz    every scene's Warp kernels for sm_90 (tools/cuda_kernels.py)
# all ignored by git (.git/info/exclude, .gitignore). Then, from a clean, committed tree, the three calls of
# docs/campaign.md ("On a lent device machine"), back to back.
#
#   bash tools/prepare_gpu.sh            # from the repository root, with the project's .venv
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${GPU_PYTHON:-.venv/bin/python}
export WARP_CACHE_PATH=${WARP_CACHE_PATH:-$PWD/.cache/warp}
for p in /.gpu/ /.whl/; do grep -qxF "$p" .git/info/exclude 2>/dev/null || echo "$p" >> .git/info/exclude; done
GPU_PYTHON=$PY bash ../shared/device/gpu-bundle .gpu
version() { $PY -m pip show "$1" | sed -n 's/^Version: //p'; }
rm -rf .whl && python3 -m pip download -q --no-deps --only-binary=:all: --python-version 3.12 --implementation cp \
  --platform manylinux_2_28_x86_64 --platform manylinux_2_17_x86_64 --platform manylinux1_x86_64 -d .whl \
  "viser==$(version viser)" "websockets==$(version websockets)" "msgspec==$(version msgspec)"
$PY tools/cuda_kernels.py --arch 90 --out .cache/cuda-kernels
du -sh .gpu/* .whl .cache/cuda-kernels.tar.xz
