#!/bin/bash
# The GPU runs behind the GPU numbers of docs/results.md, one stage per call of a time-limited GPU job
# (each stage ends well inside 10 minutes; a stage that stops is continued by running it again).
#
#   bash tools/gpu_runs.sh bench 1024,8192 [STEPS]   # tools/bench_env.py -> $OUT/bench.json; with .base/ (an
#                                                   # earlier commit's src/ and tools/) also $OUT/bench_base.json
#   bash tools/gpu_runs.sh physics 8192 [STEPS]      # the physics-setting variants of $PHYSICS_VARIANTS
#   bash tools/gpu_runs.sh ab SECONDS [VARIANTS]     # tools/ab_teacher.py: teacher A/B rows -> $OUT/teachers.md;
#                                                   # goes on from .resume/ab_state.tar (carry .resume) when a
#                                                   # lease ended mid-variant: copy $OUT/ab_state.tar there
#   bash tools/gpu_runs.sh train SECONDS             # sphere_0.5 teacher, resumes if a run exists
#   bash tools/gpu_runs.sh teachers SECONDS          # the eight-teacher preset (preset teachers_spheres), resumable
#                                                   # across machines: the newest checkpoint (~57 MB), config and
#                                                   # logs come back as $OUT/teachers_state.tar.part-* (15 MiB
#                                                   # pieces); copy them into .resume/teachers/ and carry that
#                                                   # folder alone in a later call (64 MiB per call). SECONDS is
#                                                   # training time: leave ~150 s of the call for start and save.
#                                                   # Every 100th iteration's teachers come back as slim files
#                                                   # ($OUT/curve_it<it>.tar) for tools/teacher_curve.py
#   bash tools/gpu_runs.sh pipeline SECONDS          # tacbpm-pipeline --preset fast (priors, downstream, tables) on
#                                                   # TEACHERS_DIR's teachers, else this machine's finished teachers
#                                                   # run's, else zoo/teachers_spheres (they travel with the state;
#                                                   # SECONDS bounds all of a call's stages); its state comes
#                                                   # back as $OUT/pipeline_state.tar.part-* (tools/run_state.py):
#                                                   # copy them into .resume/pipeline/ and carry that folder alone
#                                                   # in a later call. PIPELINE_PRESET, DEVICE: e.g. tiny, cpu
#   bash tools/gpu_runs.sh eval EPISODES             # tacbpm-eval of the latest teacher checkpoint
#   bash tools/gpu_runs.sh eval-teachers EPISODES    # each teacher_<object>.pt of the eight-teacher run on its
#                                                   # object -> $OUT/teachers.md (one row per scale)
#
# Environment: OUT (where results go, default ./gpu_out), RUNS (run folders, default /tmp/runs),
# TEACHERS_ARGS (flags added to a new teachers run, e.g. --env.curriculum.no-enabled; a resume keeps its config),
# BENCH_ARGS (flags added to bench_env.py, e.g. --compile default), BENCH_PROFILE (profiled steps, default 20; 0
# skips), BENCH_TEACHERS (world counts of the eight-teacher row, default 8192; empty skips it: a short bench),
# WARP_CACHE_PATH (kernel cache, default /tmp/wcache), COMMIT (recorded in the A/B rows). Stage the
# packages first with ../shared/device/gpu-bundle's parts (the last one writes /tmp/gpu-env.sh) and
# carry .cache/cuda-kernels.tar.xz (tools/cuda_kernels.py, 1.6 MiB; or the 22 MiB folder .cache/cuda-kernels): the
# scenes' kernels precompiled for sm_90, so the GPU does not spend minutes compiling them (Warp's load lines say
# "(cached)" when they were used).
set -uo pipefail
OUT=${OUT:-$PWD/gpu_out}
RUNS=${RUNS:-/tmp/runs}
export WARP_CACHE_PATH=${WARP_CACHE_PATH:-/tmp/wcache} PYTHONUNBUFFERED=1
mkdir -p "$OUT" "$RUNS"
if [ -f .cache/cuda-kernels.tar.xz ] || [ -d .cache/cuda-kernels ]; then
  cache="$WARP_CACHE_PATH/$(python3 -c 'import warp; print(warp.config.version)')"
  mkdir -p "$cache"
  if [ -f .cache/cuda-kernels.tar.xz ]; then tar xJf .cache/cuda-kernels.tar.xz -C "$cache"
  else cp -rn .cache/cuda-kernels/. "$cache/"; fi
  echo "kernel cache: $(ls "$cache" | wc -l) modules"
fi
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader | tee -a "$OUT/gpu.txt"

latest_run() { ls -d "$RUNS"/InHandAnyPose/*_gpu/ 2>/dev/null | sort | tail -1; }  # the sphere_0.5 teacher's
teachers_run() { ls -d "$RUNS"/InHandAnyPose/*_teachers/ 2>/dev/null | sort | tail -1; }
# a run's checkpoints by iteration number (model_99.pt before model_350.pt), and the last of them
ckpts() { ls "$1"/model_*.pt 2>/dev/null | awk -F'model_' '{split($NF, a, "."); print a[1], $0}' | sort -n | cut -d' ' -f2-; }
latest_ckpt() { ckpts "$1" | tail -1; }
# the call's files other than tars (logs, tables, results of earlier stages in the same call) into
# $OUT/logs.tar, so that the state's pieces, run tars and curve points fit the 8 files a call brings back (a
# ninth is left behind: a lost piece of a state is a lost state); every stage that returns a state calls it
fit_out() {
  local others=()
  mapfile -t others < <(cd "$OUT" && ls | grep -v '\.tar$\|\.tar\.part-')  # tars (states, runs, curve points) stay
  [ ${#others[@]} -eq 0 ] || (cd "$OUT" && tar -rf logs.tar -- "${others[@]}" && rm -rf -- "${others[@]}")
}
loads() { echo "module loads: $(grep -c '(compiled)' "$1") compiled, $(grep -c '(cached)' "$1") cached"; }
PHYSICS_VARIANTS=${PHYSICS_VARIANTS:-"base:;njmax256:njmax=256;both:njmax=256,ground_plane=false;sub8:njmax=256,ground_plane=false,substeps=8;sub6:njmax=256,ground_plane=false,substeps=6;tol1e-6:njmax=256,tolerance=1e-6"}

case "${1:-}" in
  bench)
    python tools/bench_env.py --device cuda:0 --worlds "${2:-1024,8192}" --steps "${3:-100}" --profile "${BENCH_PROFILE-20}" \
      --train-iterations 3 --teachers "${BENCH_TEACHERS-8192}" ${BENCH_ARGS:-} --out "$OUT/bench.json" 2>&1 | tee "$OUT/bench.log"
    loads "$OUT/bench.log"
    if [ -d .base/src ]; then  # the same benchmark at an earlier commit, in the same call on the same card
      PYTHONPATH="/tmp/site:$PWD/.base/src" TACBPM_ASSETS="$PWD" python .base/tools/bench_env.py --device cuda:0 \
        --worlds "${2:-1024,8192}" --steps "${3:-100}" --profile 20 --train-iterations 3 \
        --out "$OUT/base/bench.json" > /tmp/bench_base.log 2>&1
      tail -n 4 /tmp/bench_base.log; mv "$OUT/base/bench.json" "$OUT/bench_base.json" 2>/dev/null
    fi
    ;;
  physics)
    python tools/bench_env.py --device cuda:0 --worlds "${2:-8192}" --steps "${3:-50}" --variants "$PHYSICS_VARIANTS" --hold 1024 \
      --out "$OUT/bench_physics.json" > /tmp/bench_physics.log 2>&1
    grep -v "^Module\|^Warp\|^   " /tmp/bench_physics.log | tail -n 8
    ;;
  ab)
    python -m tools.ab_teacher --device cuda:0 --root "$RUNS/ab" --out "$OUT" --max-seconds "${2:-480}" \
      ${3:+--only "$3"} ${COMMIT:+--commit "$COMMIT"} --state .resume/ab_state.tar 2>&1 | tee -a "$OUT/ab.log"
    fit_out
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
  teachers)
    secs=${2:-420}
    if [ -z "$(teachers_run)" ] && ls .resume/teachers/teachers_state.tar.part-* >/dev/null 2>&1; then
      cat .resume/teachers/teachers_state.tar.part-* | tar -x -C "$RUNS" && echo "restored $(teachers_run)"
    fi
    run=$(teachers_run)
    if [ -n "$run" ]; then
      python -m tacbpm.cli.train --resume "$run" --agent.max-wall-time "$secs" --no-progress 2>&1 | tee -a "$OUT/teachers.log"
    else
      python -m tacbpm.cli.train --preset teachers_spheres --device cuda:0 --agent.max-wall-time "$secs" \
        --log-root "$RUNS" --no-progress ${TEACHERS_ARGS:-} 2>&1 | tee "$OUT/teachers.log"
    fi
    run=$(teachers_run)
    rel=${run#"$RUNS"/}
    fit_out
    (cd "$RUNS" && tar -c "$rel"config*.yaml "$rel"log*.mcap "${rel}$(basename "$(latest_ckpt "$run")")") \
      | split -b 15M - "$OUT/teachers_state.tar.part-"
    # the learning curve's points: the teachers of every CURVE_EVERY-th iteration as slim files
    # ($OUT/curve_it<it>.tar, ~5 MB), as many as the return limits leave room for (8 files, 64 MiB in
    # all); the others go back with a later call on this machine
    every=${CURVE_EVERY:-100}
    mkdir -p "$RUNS/curve"
    for ck in $(ckpts "$run"); do
      it=$(basename "$ck" .pt); it=${it#model_}
      (( (it + 1) % every == 0 )) && [ ! -e "$RUNS/curve/it$it.sent" ] || continue
      [ -e "$RUNS/curve/curve_it$it.tar" ] || { python tools/zoo.py teachers "$ck" "$RUNS/curve/it$it" \
        && tar -cf "$RUNS/curve/curve_it$it.tar" -C "$RUNS/curve" "it$it"; } || continue
      used=$(du -cb "$OUT" | tail -1 | cut -f1); size=$(stat -c %s "$RUNS/curve/curve_it$it.tar")
      if (( $(ls "$OUT" | wc -l) < 8 && used + size < 63 * 1024 * 1024 )); then
        cp "$RUNS/curve/curve_it$it.tar" "$OUT/" && touch "$RUNS/curve/it$it.sent"
      else
        echo "curve_it$it.tar waits for the next call (return limits)"
      fi
    done
    ls -la "$OUT"
    ;;
  eval-teachers)  # on the machine that trained them: every save writes the teacher_<object>.pt files
    run=$(teachers_run)
    shopt -s nullglob
    files=("$run"teacher_*.pt)
    [ -n "$run" ] && [ ${#files[@]} -gt 0 ] || { echo "no teacher_<object>.pt here: run the teachers stage first" >&2; exit 2; }
    spec=""; objs=""
    for f in "${files[@]}"; do o=$(basename "$f" .pt); o=${o#teacher_}; spec+="$o:$f|"; objs+="$o,"; done
    python -m tacbpm.cli.eval --table transfer --runs "teachers=${spec%|}" --objects "${objs%,}" \
      --episodes "${2:-1000}" --num-envs 1000 --device cuda:0 --name teachers --out "$OUT" 2>&1 | tee "$OUT/eval_teachers.log"
    cat "$OUT/teachers.md"
    fit_out
    ;;
  pipeline)  # tacbpm-pipeline --preset fast on trained teachers: SECONDS of stages per call
    secs=${2:-420}
    P="$RUNS/pipeline"
    resume=${RESUME:-.resume}/pipeline
    if [ ! -e "$P/pipeline.yaml" ] && ls "$resume"/pipeline_state.tar.part-* >/dev/null 2>&1; then
      python tools/run_state.py unpack "$resume" "$RUNS" --name pipeline_state
    fi
    if [ ! -d "$P/teachers" ]; then  # the teachers travel with the state, so every machine distills the same
      run=$(teachers_run)
      rm -rf "$P/teachers.tmp" && mkdir -p "$P/teachers.tmp"
      if [ -n "${TEACHERS_DIR:-}" ]; then
        python tools/zoo.py teachers "$TEACHERS_DIR" "$P/teachers.tmp"  # slim: they travel with every state
      elif [ -n "$run" ] && python -c "import sys; from pathlib import Path; from tacbpm.runs import run_finished; sys.exit(not run_finished(Path(sys.argv[1])))" "$run"; then
        python tools/zoo.py teachers "$(latest_ckpt "$run")" "$P/teachers.tmp"  # this machine's finished run
      elif [ -n "$run" ]; then
        echo "the teachers run $run has not finished: finish it or set TEACHERS_DIR" >&2; exit 2
      else
        python tools/zoo.py teachers zoo/teachers_spheres "$P/teachers.tmp"
      fi || { echo "no teacher_<object>.pt for the pipeline" >&2; rm -rf "$P/teachers.tmp"; exit 2; }
      mv "$P/teachers.tmp" "$P/teachers"
    fi
    # one deadline for the call's stages (the backstop keeps the pack below, should a stage overrun it)
    timeout $((secs + 240)) python -m tacbpm.cli.pipeline --preset "${PIPELINE_PRESET:-fast}" \
      --device "${DEVICE:-cuda:0}" --out "$P" --max-seconds "$secs" --teachers "$P/teachers" 2>&1 \
      | tee -a "$OUT/pipeline.log"
    fit_out
    python tools/run_state.py pack "$P" "$OUT" --name pipeline_state
    ls -la "$OUT"
    ;;
  eval)
    run=$(latest_run)
    ckpt=$(latest_ckpt "$run")
    python -m tacbpm.cli.eval --checkpoint "$ckpt" --objects sphere_0.5 --episodes "${2:-1000}" \
      --num-envs 1000 --device cuda:0 --out "$OUT" 2>&1 | tee "$OUT/eval.log"
    ;;
  *)
    echo "usage: $0 bench WORLDS [STEPS] | physics WORLDS [STEPS] | ab SECONDS [VARIANTS] | train SECONDS | teachers SECONDS | eval-teachers EPISODES | pipeline SECONDS | eval EPISODES" >&2
    exit 2 ;;
esac
