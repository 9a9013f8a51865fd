#!/bin/bash
# The GPU runs behind the README's GPU numbers, one stage per call of a time-limited GPU job
# (each stage ends well inside 10 minutes; a run that stops is continued with --resume).
#
#   bash tools/gpu_runs.sh bench 1024,4096,8192      # tools/bench_env.py -> $OUT/bench.json
#   bash tools/gpu_runs.sh train 420                 # sphere_0.5 teacher, 8192 envs, 420 s, resumes if a run exists
#   bash tools/gpu_runs.sh eval 1000                 # tacbpm-eval of the latest teacher checkpoint
#
# Environment: OUT (where results go, default ./gpu_out), RUNS (run folders, default /tmp/runs),
# WARP_CACHE_PATH (kernel cache, default /tmp/wcache). Extra wheels in .whl/ are installed first: the
# device image lacks tyro and dacite (and tyro's docstring-parser, typeguard); fetch them here with
#   python3 -m pip download --no-deps --only-binary=:all: --python-version 3.12 --implementation cp \
#     --platform manylinux2014_x86_64 -d .whl tyro==1.0.17 dacite==1.9.2 docstring-parser==0.18.0 typeguard==4.7.0
# and carry .whl with the last part of ../shared/device/gpu-bundle's bundle. Carry .cache/cuda-kernels too
# (tools/cuda_kernels.py, ~10 MiB): the scene's kernels precompiled for sm_90, so the GPU does not spend
# minutes compiling them one by one (Warp's load lines say "(cached)" when they were used).
set -uo pipefail
OUT=${OUT:-$PWD/gpu_out}
RUNS=${RUNS:-/tmp/runs}
export WARP_CACHE_PATH=${WARP_CACHE_PATH:-/tmp/wcache} PYTHONUNBUFFERED=1
mkdir -p "$OUT" "$RUNS"
if ls .whl/*.whl >/dev/null 2>&1 && [ ! -f /tmp/site/.tacbpm-whl ]; then
  python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --target /tmp/site .whl/*.whl \
    && touch /tmp/site/.tacbpm-whl
fi
# CUDA kernels compiled ahead on a CPU machine (python tools/cuda_kernels.py --arch 90), carried with the bundle
if [ -d .cache/cuda-kernels ]; then
  cache="$WARP_CACHE_PATH/$(python3 -c 'import warp; print(warp.config.version)')"
  mkdir -p "$cache" && cp -rn .cache/cuda-kernels/. "$cache/" && echo "kernel cache: $(ls "$cache" | wc -l) modules"
fi
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader | tee -a "$OUT/gpu.txt"

latest_run() { ls -d "$RUNS"/InHandAnyPose/*/ 2>/dev/null | sort | tail -1; }
latest_ckpt() { ls "$1"/model_*.pt 2>/dev/null | sort -t_ -k2 -n | tail -1; }

case "${1:-}" in
  bench)
    python tools/bench_env.py --device cuda:0 --worlds "${2:-1024,4096,8192}" --steps "${3:-100}" --profile 20 \
      --train-iterations 3 --out "$OUT/bench.json" 2>&1 | tee "$OUT/bench.log"
    echo "module loads: $(grep -c '(compiled)' "$OUT/bench.log") compiled, $(grep -c '(cached)' "$OUT/bench.log") cached"
    ;;
  train)
    secs=${2:-420}
    run=$(latest_run)
    if [ -n "$run" ]; then
      python -m tacbpm.cli.train --resume "$run" --agent.max-wall-time "$secs" --no-progress 2>&1 | tee -a "$OUT/train.log"
    else
      python -m tacbpm.cli.train --preset teacher_sphere --object sphere_0.5 --device cuda:0 --name gpu \
        --agent.max-wall-time "$secs" --log-root "$RUNS" --no-progress 2>&1 | tee "$OUT/train.log"
    fi
    run=$(latest_run)
    cp "$(latest_ckpt "$run")" "$run/log.mcap" "$OUT/" && cp "$run"/config*.yaml "$OUT/" 2>/dev/null
    ls -la "$OUT"
    ;;
  eval)
    run=$(latest_run)
    ckpt=$(latest_ckpt "$run")
    python -m tacbpm.cli.eval --checkpoint "$ckpt" --objects sphere_0.5 --episodes "${2:-1000}" \
      --num-envs 1024 --device cuda:0 --out "$OUT" 2>&1 | tee "$OUT/eval.log"
    ;;
  *)
    echo "usage: $0 bench WORLDS [STEPS] | train SECONDS | eval EPISODES" >&2; exit 2 ;;
esac
