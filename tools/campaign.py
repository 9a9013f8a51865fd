r"""The GPU campaign: the paper's results as a queue of units, each run and landed within one GPU call.

The queue is ``cfg/campaign/units.yaml``: ordered units, each with a name, a kind (what it runs), its GPU-minute
estimate (staging excluded) and what it lands. A unit is landed when its record ``results/campaign/<unit>.json``
is committed; ``next`` reads the repository (``git ls-files``), not a state file, so a lost call leaves the
unit first in the queue and it is simply run again. The queue's order is its dependency order: what a unit reads
(its ``teachers``, ``prior`` or ``pretrained`` file, the units named in its ``inputs``) is landed by earlier units.

Estimates follow what was measured: a landed record holds the unit's GPU minutes, and a unit not landed yet is
estimated at its YAML ``minutes`` times the mean measured/estimated ratio of the landed units of its kind (its
YAML ``minutes`` alone while none of its kind has landed). ``next --minutes-left`` and ``run --minutes-left`` use
that estimate; ``list`` shows it beside the YAML's and, for a landed unit, the minutes measured.

    python tools/campaign.py list                            # every unit, landed or not, estimated and measured
    python tools/campaign.py next                            # the first unit not landed (exit 1: none left)
    python tools/campaign.py run UNIT --out $OUT --commit C --minutes-left M     # on the GPU machine
    python tools/campaign.py land UNIT /work/.device/<call>  # what came back -> zoo/, results/, the ledger
    python tools/campaign.py land UNIT ../shared/campaign/UNIT             # a unit someone else ran
    python tools/campaign.py lost UNIT --card "NVIDIA H100 80GB HBM3" --commit C --minutes 4.2 --why "..."
    python tools/campaign.py ledger                          # rewrite results/campaign.md, tables.md, README's table

``run`` writes only to ``--out`` (at most 8 files: ``unit.json``, the log, the kind's artifacts and, where there is
room, ``kernels.tar.xz``: the Warp modules the call compiled, which ``land`` merges into
``results/campaign/kernels/`` for the next lease's kernel cache whatever the status), stops its
training at ``call_seconds`` less what its evaluation needs, and refuses to start when ``--minutes-left`` (the
GPU time the caller has left) is below the unit's estimate. ``unit.json`` holds the card, the commit, the GPU
minutes the unit took, its headline number and the commands it ran. ``land`` checks everything before it
writes anything: ``unit.json``'s fields, its card (an NVIDIA GPU's name as the device reports it, with a model
number: :func:`zoo.card_problem`), its device (a CUDA device) and commit (a hash of one of this repository's
commits, not a ref name), and each file the unit's kind lands (there, and read whole: checkpoints load, JSON
parses, tars read through). Every number read is finite (a NaN or Infinity in a JSON file is refused, naming the
file) and in its range (:data:`RANGES`: probabilities in [0, 1], a unit's GPU minutes in [0, 10]); a policy file is
of the kind, task, object and variant its unit lands (:func:`check_policy_identity`). Then it copies, records the
zoo files' SHA-256 in ``zoo/manifest.yaml``, regenerates ``results/campaign.md`` and README's results, and appends
the attempt to ``results/campaign/attempts.jsonl`` last; it prints every path it changed, to commit. A refusal is
one line (``campaign.py: error: ...``, exit 2) and leaves the repository as it was.

Kinds:

- ``ab``: one variant of ``cfg/ab/teachers.yaml`` through ``tools/ab_teacher.py`` (train to the variants' env-step
  budget, evaluate 1000 attempts) plus the checkpoints of ``curve`` iterations evaluated the same way;
  lands a row of ``results/ab/teachers.md``, the run's config and MCAP log, and its curve points.
- ``bench``: ``tools/bench_env.py`` at ``worlds``; lands ``results/bench_<card>_<commit>.json``.
- ``teachers``: sphere teachers of ``objects`` in one batched run (``tacbpm-train --preset teachers_spheres``),
  each to ``env_steps_per_teacher``, evaluated on its object (1000 attempts, the protocol), with the curve
  points of every ``curve_every``-th iteration as time allows; lands slim teachers in ``zoo/teachers_spheres/``
  with manifest entries, and rows of ``results/teachers.md``.
- ``prior``: a latent prior distilled from the zoo's teachers (``tacbpm-distill``, ``tactile: taxels`` for one that
  reads the taxel grids), evaluated on ``eval_objects`` (``tacbpm-eval --table``); lands ``zoo/priors/<unit>.pt``
  and ``results/campaign/<unit>/table.*``.
- ``downstream``: a downstream variant (``tacbpm-train --variant``, on the zoo's prior), evaluated on
  ``eval_objects``; lands the slim policy in ``zoo/downstream/<unit>.pt`` and its table.
- ``teacher``: one PPO teacher (``tacbpm-train --preset``, no variant; the arm-hand's), trained while the call
  allows, evaluated on ``eval_objects``; lands ``zoo/teachers/<unit>.pt`` and its table.

A ``resumable`` teacher or downstream unit trains to its ``iterations`` over as many calls as that takes: a call
that ends short records ``partial`` and lands the policy so far with the run's state
(``results/campaign/<unit>/state.tar``: config segments and the newest checkpoint, Adam state included) and its
zoo entry says ``partial``; the unit stays first in the queue, and its next call resumes that state
(``tacbpm-train --resume``: weights, Adam, normalizers, curriculum, RNG; the worlds start from a reset) until one
reaches the budget, lands the unit and removes the state from the tree. ``land`` refuses a call that did not go
past the landed state (one that started afresh).
- ``eval``: the landed zoo file of its one input unit (a prior or a policy), evaluated as ``method`` on
  ``eval_objects`` (``tacbpm-eval --table``); lands ``results/campaign/<unit>/table.*``.
- ``robustness``: ``tacbpm-eval --robustness`` of the landed zoo file of its one input unit on its one
  ``eval_objects`` entry (``perturbations``: some of them); lands ``results/campaign/<unit>/robustness.{md,csv,png}``.
- ``smoke``: ``tools/gpu_smoke.py``'s stages (``stages``: some of them), ``jobs`` at once; lands
  ``results/campaign/<unit>/smoke.{json,md}`` only when every stage passed (a failed run is an attempt).

A unit that needs what others land (the zoo's teachers, its prior, its inputs) refuses to start until they are
there.

What lands stays small, because every device call carries the tracked tree: zoo files are packed (int8 layers,
a downstream policy over its prior: docs/zoo.md), MCAP logs repacked, a teachers unit's logs left behind. Each
record holds the ``landed_bytes`` its landing added; ``list`` and ``land`` end with the tree's size now and
once the queue has landed (the YAML's ``landed_mb`` per kind, scaled by what landed units measured) and the
staging calls each needs (:func:`staging_calls`); a test keeps the end within the queue's ``staging_calls``.

Before asking for a machine, ``bash tools/prepare_gpu.sh`` makes what a lease carries (the bundle's parts, the
viewer's wheels, the kernel tarball; ~6 minutes here). On a lent device machine: stage
``../shared/device/gpu-bundle``'s parts, one call each, from a committed,
clean checkout (``git status --porcelain`` empty: the call's copy of the tree is then the commit), the last part
chained with the first unit and the kernel cache (``tools/cuda_kernels.py``: every scene's modules for sm_90,
carried packed as ``.cache/cuda-kernels.tar.xz``, 1.6 MB, unpacked into ``$WARP_CACHE_PATH/<warp version>``)::

    T0=$(date +%s); bash .gpu/3/stage.sh && python3 -m pip install -q --no-index --no-deps --no-compile
    --target /tmp/site .whl/*.whl && echo 'export WARP_CACHE_PATH=/tmp/warp-cache' >> /tmp/gpu-env.sh &&
    source /tmp/gpu-env.sh && mkdir -p $WARP_CACHE_PATH/1.19.0 && tar xJf .cache/cuda-kernels.tar.xz -C
    $WARP_CACHE_PATH/1.19.0 && python tools/campaign.py run gpu-smoke --out $OUT/gpu-smoke --commit <hash>
    --call-start $T0 --minutes-left M        (carry: .gpu/3, .cache/cuda-kernels.tar.xz, .whl)

``.whl`` holds what ``tacbpm-play``'s viewer needs and the bundle lacks (viser, websockets, msgspec, at the versions
this project's environment holds: ``tools/prepare_gpu.sh`` downloads them).

Later units on the warm machine need only ``T0=$(date +%s); source /tmp/gpu-env.sh && python tools/campaign.py
run UNIT --out $OUT/UNIT --commit <hash> --call-start $T0 ...``. ``--call-start`` makes the unit's deadline the
call's (staging counted) and its record's ``first_step_s`` the seconds from the call's start to the first training
iteration; ``compiled_modules`` lists what the kernel cache missed.

The queue's head is ``gpu-smoke`` (kind ``smoke``, ``tools/gpu_smoke.py``): every stage of the product at tiny
size on the card, each under its own time-out. It is a ``gate``: until it has landed (every stage passed), ``next``
picks nothing after it, and says how its last attempt ended.

Sibling tools (``zoo.py``, ``ab_teacher.py``, ``teacher_curve.py``) are loaded from their files
(:func:`sibling`): tools/ is no package, and nothing is put on ``sys.path``.
"""

from __future__ import annotations

import argparse
import csv
import functools
import hashlib
import importlib.util
import json
import math
import os
import shutil
import subprocess
import sys
import tarfile
import tempfile
import time
from collections.abc import Callable
from datetime import datetime, timezone
from pathlib import Path
from statistics import fmean
from types import ModuleType

import yaml

REPO = Path(__file__).resolve().parents[1]
"""The code: the tools and the package a unit runs."""
ROOT = Path(os.environ.get("TACBPM_CAMPAIGN_ROOT") or REPO)
"""The repository units land in (another one for tests): its zoo/, results/ and git history."""
QUEUE = REPO / "cfg" / "campaign" / "units.yaml"
RECORDS = ROOT / "results" / "campaign"
LEDGER = ROOT / "results" / "campaign.md"
TEACHERS_TABLE = ROOT / "results" / "teachers.md"
TABLES = ROOT / "results" / "tables.md"
AB_ROWS = ROOT / "results" / "ab" / "rows.jsonl"
STATE = "state.tar"
"""A resumable unit's run state between its calls (``results/campaign/<unit>/state.tar``: configs, checkpoint)."""
MAX_FILES = 8
"""Files a device call brings back from its output folder."""
CURVE_FIELDS = ("unit", "object", "iteration", "env_steps", "train_min", "attempts", "success", "success_ci")


class CampaignError(Exception):
    """A unit that cannot run or land as asked; main() prints it as one line and exits 2."""


@functools.cache
def sibling(name: str) -> ModuleType:
    """The tool ``tools/<name>.py`` as a module, loaded from its file once.

    The pieces this script takes from its siblings are functions on data it holds (the zoo's checks and manifest
    text, the A/B table, training minutes), used inside a landing that checks everything before it writes, so
    they are imported rather than run as commands; by path, because tools/ is no package and ``sys.path`` stays
    as it is, however this script itself was loaded.
    """
    spec = importlib.util.spec_from_file_location(f"tools.{name}", REPO / "tools" / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # before it runs, as an import does (dataclasses look their module up there)
    spec.loader.exec_module(module)
    return module


# ----------------------------------------------------------------------------------------------- the queue


def load_queue(path: Path | None = None) -> dict:
    """The queue (``cfg/campaign/units.yaml`` or ``$TACBPM_CAMPAIGN``), every unit checked: name, kind, minutes."""
    path = Path(path or os.environ.get("TACBPM_CAMPAIGN") or QUEUE)
    spec = yaml.safe_load(path.read_text())
    names = [u.get("name") for u in spec["units"]]
    dupes = sorted({n for n in names if names.count(n) > 1})
    if dupes:
        raise CampaignError(f"{path}: unit names {dupes} appear twice")
    earlier: dict[str, dict] = {}
    for unit in spec["units"]:
        if unit.get("kind") not in KINDS:
            raise CampaignError(
                f"{path}: unit {unit.get('name')!r} has kind {unit.get('kind')!r}; known: {list(KINDS)}"
            )
        if not isinstance(unit.get("minutes"), int | float) or unit["minutes"] <= 0:
            raise CampaignError(f"{path}: unit {unit['name']!r} needs minutes > 0 (its GPU estimate)")
        later = [n for n in unit.get("inputs", []) if n not in earlier]
        if later:
            raise CampaignError(f"{path}: unit {unit['name']!r} reads {later}, no unit before it in the queue")
        inputs = [earlier[n] for n in unit.get("inputs", [])]
        stages = unit.get("stages")
        if unit["kind"] == "smoke" and stages is not None:
            known = [s.name for s in sibling("gpu_smoke").STAGES]
            if not isinstance(stages, list) or not set(stages) <= set(known):
                raise CampaignError(f"{path}: smoke unit {unit['name']!r} has stages {stages!r}; a list of {known}")
        if unit["kind"] == "eval" and (
            len(inputs) != 1 or inputs[0]["kind"] not in ZOO_FOLDERS or not unit.get("method")
        ):
            raise CampaignError(
                f"{path}: eval unit {unit['name']!r} needs a method and one input, a unit of kind {list(ZOO_FOLDERS)}"
            )
        if unit["kind"] == "robustness" and (
            len(inputs) != 1 or inputs[0]["kind"] not in ZOO_FOLDERS or len(unit.get("eval_objects", [])) != 1
        ):
            raise CampaignError(
                f"{path}: robustness unit {unit['name']!r} needs one input, a unit of kind {list(ZOO_FOLDERS)}, and "
                "one eval_objects entry"
            )
        earlier[unit["name"]] = unit
    return spec


def get_unit(spec: dict, name: str) -> dict:
    for unit in spec["units"]:
        if unit["name"] == name:
            return unit
    raise CampaignError(f"no unit {name!r} in {QUEUE.name}; the queue: {[u['name'] for u in spec['units']]}")


def tracked(path: Path) -> bool:
    """Whether ``path`` is committed (in git's index) in this repository."""
    rel = path.resolve().relative_to(ROOT.resolve())
    result = subprocess.run(["git", "ls-files", "--error-unmatch", str(rel)], cwd=ROOT, capture_output=True)
    return result.returncode == 0


def landed(unit: dict) -> bool:
    return tracked(RECORDS / f"{unit['name']}.json")


def missing_inputs(unit: dict) -> list[str]:
    """What the unit reads that has not landed yet, repo-relative.

    Its teachers, prior or pretrained actor, and the record of each unit of its ``inputs`` (the landing that
    brings a unit's files writes its record).
    """
    inputs = [ROOT / unit[k] for k in ("teachers", "prior", "pretrained") if unit.get(k)]
    inputs += [RECORDS / f"{name}.json" for name in unit.get("inputs", [])]
    return [str(p.relative_to(ROOT)) for p in inputs if not p.exists()]


def estimates(spec: dict, records: dict[str, dict]) -> dict[str, float]:
    """Each unit's GPU-minute estimate, by name.

    Its YAML ``minutes`` times the mean measured/estimated ratio (``gpu_minutes`` over ``minutes``) of the landed
    units of its kind (those with one of ``records``); its YAML ``minutes`` while none of its kind has landed.
    """
    return scaled(spec, records, lambda u: u["minutes"], lambda r: r["gpu_minutes"])


def landed_mb(spec: dict, unit: dict) -> float:
    """What the unit's landing adds to the repository's tree, MB, by the YAML's ``landed_mb``.

    Its kind and variant's entry (``downstream/scratch``), else its kind's.
    """
    sizes = spec.get("landed_mb", {})
    return float(sizes.get(f"{unit['kind']}/{unit.get('variant')}", sizes.get(unit["kind"], 0.0)))


CALL_MB = 67.108864
"""What a device call carries (64 MiB), MB."""


def staging_calls(spec: dict, tree_mb: float) -> int | None:
    """The device calls that stage the GPU bundle beside a tree of ``tree_mb``; ``None``: it cannot stage.

    Parts are what a call leaves (gpu-bundle's rule, at most 60 MB); the kernel cache and the wheels the bundle
    lacks (``kernels_mb``, ``wheels_mb``) ride with the last part or, when they do not fit together, in one more
    call. ``None`` when a part would be under the 20 MB gpu-bundle takes.
    """
    part = min(60.0, CALL_MB - tree_mb - 3.0)
    if part < 20.0:
        return None
    bundle, kernels = float(spec["gpu_bundle_mb"]), float(spec["kernels_mb"]) + float(spec.get("wheels_mb", 0.0))
    calls = math.ceil(bundle / part)
    last = bundle - (calls - 1) * part
    return calls if tree_mb + last + kernels <= CALL_MB - 3.0 else calls + 1


def size_estimates(spec: dict, records: dict[str, dict]) -> dict[str, float]:
    """Each unit's landed-MB estimate, by name.

    :func:`landed_mb` scaled as :func:`estimates` scales minutes, by the ``landed_bytes`` the landed units of its
    kind measured.
    """
    measured = {n: r for n, r in records.items() if "landed_bytes" in r}
    return scaled(spec, measured, lambda u: landed_mb(spec, u), lambda r: r["landed_bytes"] / 1e6)


def scaled(
    spec: dict, records: dict[str, dict], estimate: Callable[[dict], float], measure: Callable[[dict], float]
) -> dict[str, float]:
    """``estimate(unit)`` times the mean ``measure(record) / estimate(unit)`` of the landed units of its kind."""
    ratios: dict[str, list[float]] = {}
    for unit in spec["units"]:
        if unit["name"] in records and estimate(unit) > 0:
            ratios.setdefault(unit["kind"], []).append(measure(records[unit["name"]]) / estimate(unit))
    return {u["name"]: estimate(u) * fmean(ratios.get(u["kind"], [1.0])) for u in spec["units"]}


def tree_bytes() -> int:
    """What every device call carries of the repository, bytes: its tracked and untracked-not-ignored files."""
    cmd = ["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"]  # as gpu-bundle counts
    names = subprocess.run(cmd, cwd=ROOT, capture_output=True, check=True).stdout
    return sum((ROOT / n).stat().st_size for n in names.decode().split("\0") if n and (ROOT / n).is_file())


def tree_outlook(spec: dict, records: dict[str, dict]) -> tuple[float, float]:
    """The tree's MB now, and once every unit not landed yet has landed (:func:`size_estimates`)."""
    now = tree_bytes() / 1e6
    sizes = size_estimates(spec, records)
    queued = [u for u in spec["units"] if u["name"] not in records]
    held = [RECORDS / u["name"] / STATE for u in queued]  # a partial unit's state and policy so far: its estimate
    held += [ROOT / "zoo" / zoo_file(u) for u in queued if u["kind"] in ZOO_FOLDERS]  # stands for them at the end
    transient = sum(p.stat().st_size for p in held if p.is_file()) / 1e6
    return now, now - transient + sum(sizes[u["name"]] for u in queued)


def next_unit(spec: dict, minutes_left: float | None = None) -> dict | None:
    """The first unit not landed yet whose inputs have landed and, with ``minutes_left``, whose estimate fits.

    The queue's order is its dependency order, so a lease's tail runs a later short unit (a bench) rather than
    nothing, and a unit whose inputs are still queued is never picked. The estimate is :func:`estimates`'.
    A ``gate`` unit (the GPU smoke) not landed yet holds every unit after it: it is the next one, or none is
    (``run`` of a later unit by name still runs it: the gate is the queue's order, not a lock).
    """
    minutes = estimates(spec, unit_records(spec)) if minutes_left is not None else {}
    for unit in spec["units"]:
        if landed(unit):
            continue
        fits = minutes_left is None or minutes[unit["name"]] <= minutes_left
        if not missing_inputs(unit) and fits:
            return unit
        if unit.get("gate"):
            return None
    return None


def gate_line(spec: dict) -> str | None:
    """What holds the queue: the first gate unit not landed, and how its last attempt ended (``None``: no gate)."""
    gate = next((u for u in spec["units"] if u.get("gate") and not landed(u)), None)
    if gate is None:
        return None
    tried = [a for a in read_jsonl(RECORDS / "attempts.jsonl") if a.get("unit") == gate["name"]]
    if not tried:
        return f"{gate['name']} gates the queue: next picks nothing after it until it has landed"
    last = tried[-1]
    return (
        f"{gate['name']} gates the queue: its last attempt ({last.get('status')} at {last.get('commit')} on "
        f"{last.get('card')}) said: {last.get('headline')}; next picks nothing after it until a fixed commit "
        "lands it"
    )


# ------------------------------------------------------------------------------------------- on the GPU


class Deadline:
    """Seconds left of the call, from when the unit started."""

    def __init__(self, seconds: float) -> None:
        self.end = time.time() + seconds

    def left(self) -> float:
        """Seconds until the deadline (negative past it)."""
        return self.end - time.time()


def sh(cmd: list[str], log: Path, *, timeout: float | None = None) -> None:
    """Run ``cmd`` with its output appended to ``log`` (and echoed); a non-zero exit is a CampaignError."""
    print("+", " ".join(cmd), flush=True)
    with open(log, "a") as f:
        f.write("+ " + " ".join(cmd) + "\n")
        f.flush()
        proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        assert proc.stdout is not None
        try:
            for line in proc.stdout:
                sys.stdout.write(line)
                f.write(line)
            proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            raise CampaignError(f"{cmd[2] if len(cmd) > 2 else cmd[0]} ran past {timeout:.0f} s") from None
    if proc.returncode:
        raise CampaignError(f"{' '.join(cmd[:4])} ... exited {proc.returncode} (see {log.name})")


def eval_protocol(checkpoint: Path, obj: str, device: str, attempts: int = 1000) -> dict:
    """``tacbpm-eval``'s summary of one checkpoint on one object (1000 attempts, SO(3), 0.2 rad, seed 0)."""
    from tacbpm.cli.eval import EvalArgs, evaluate_row

    args = EvalArgs(episodes=attempts, num_envs=min(attempts, 1000), device=device)
    return evaluate_row(str(checkpoint), obj, args, seed=0)


def run_ab(unit: dict, out: Path, ctx: dict) -> dict:
    from tacbpm.checkpoints import read_checkpoint
    from tacbpm.logging.mcap_log import read_run_scalars

    work = ctx["work"] / "ab"
    variants = str(REPO / unit.get("variants_file", "cfg/ab/teachers.yaml"))
    obj, attempts = ab_spec(variants)
    reserve = 45.0 * (1 + len(unit.get("curve", [])))  # evaluation time kept out of the training
    sh(
        [sys.executable, "tools/ab_teacher.py", "--variants", variants, "--only", unit["variant"],
         "--device", ctx["device"], "--root", str(work), "--out", str(work / "out"), "--commit", ctx["commit"],
         "--max-seconds", str(int(ctx["deadline"].left() - reserve + 90)), "--eval-reserve", "90"],
        ctx["log"], timeout=ctx["deadline"].left(),
    )  # fmt: skip
    rows = read_jsonl(work / "rows.jsonl")
    row = next((r for r in rows if r["variant"] == unit["variant"]), None)
    if row is None:
        raise CampaignError(f"{unit['variant']} did not reach its env-step budget in this call")
    (out / "row.json").write_text(json.dumps(row, indent=1))
    run = sibling("ab_teacher").variant_run(work / unit["variant"])  # the folder ab_teacher named
    scalars = read_run_scalars(run)
    points = []
    for it in unit.get("curve", []):
        ckpt = run / f"model_{it}.pt"
        if not ckpt.is_file() or ctx["deadline"].left() < 40:
            print(f"curve point {it}: {'no checkpoint' if not ckpt.is_file() else 'no time left'}")
            continue
        s = eval_protocol(ckpt, obj, ctx["device"], attempts)
        steps = int(read_checkpoint(ckpt).get("env_steps", 0))
        points.append(curve_point(unit["name"], obj, it, steps, scalars, s))
    write_curve(out / "curve.csv", points)
    pack_run(run, out / "run.tar", logs=True)
    s = row["summary"]
    return {
        "headline": f"{100 * s['success']:.1f} % ({s['attempts']} attempts) after {row['env_steps'] / 1e6:.1f} M "
        f"env steps, {row['train_seconds'] / 60:.1f} train min",
        "result": {"success": s["success"], "env_steps": row["env_steps"]},
    }


def ab_spec(variants: str) -> tuple[str, int]:
    """The A/B file's object and evaluation attempts."""
    from tacbpm.config_io import load_yaml

    spec = load_yaml(variants)
    return spec["object"], int(spec["eval_episodes"])


def curve_point(unit: str, obj: str, it: int, steps: int, scalars: dict, s: dict) -> dict:
    """One learning-curve point: iteration ``it`` (``steps`` env steps of this policy) and its evaluation ``s``."""
    return {
        "unit": unit, "object": obj, "iteration": it, "env_steps": steps,
        "train_min": round(sibling("teacher_curve").minutes_at(scalars, it), 3), "attempts": s["attempts"],
        "success": s["success"], "success_ci": s["success_ci"],
    }  # fmt: skip


def write_curve(path: Path, points: list[dict]) -> None:
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=CURVE_FIELDS)
        writer.writeheader()
        writer.writerows(points)


def run_bench(unit: dict, out: Path, ctx: dict) -> dict:
    worlds = ",".join(str(w) for w in unit["worlds"])
    sh(
        [sys.executable, "tools/bench_env.py", "--device", ctx["device"], "--worlds", worlds,
         "--steps", str(unit.get("steps", 30)), "--profile", "0", "--teachers", "",
         "--train-iterations", str(unit.get("train_iterations", 3)), *(["--taxels"] if unit.get("taxels") else []),
         "--out", str(out / "bench.json")],
        ctx["log"], timeout=ctx["deadline"].left(),
    )  # fmt: skip
    rows = json.loads((out / "bench.json").read_text())
    return {"headline": bench_headline(rows), "result": {}}


def bench_headline(rows: dict | list) -> str:
    rows = rows.get("rows", rows) if isinstance(rows, dict) else rows
    parts = []
    for r in rows:
        ratios = [f"{k} {r[k]:.2f}" for k in ("env_over_physics", "train_over_env") if isinstance(r.get(k), float)]
        label = f"{r.get('worlds')} worlds" + (f" {r['variant']}" if r.get("variant", "base") != "base" else "")
        if r.get("taxels") is not None:  # the taxel rows: the rate itself is the point
            ratios.insert(0, f"{r['env_steps_per_s']:.0f} env-steps/s")
        parts.append(f"{label}: " + ", ".join(ratios))
    return "; ".join(parts)


def teacher_substeps(unit: dict, ctx: dict) -> int:
    """The substeps the unit's rule picks: from the A/B rows landed in the repo or made on this machine."""
    rule = unit.get("substeps")
    if not isinstance(rule, dict):
        return int(rule or 10)
    rows = {}
    for path in (AB_ROWS, ctx["root"] / rule["from"] / "ab" / "rows.jsonl"):
        rows |= {r["variant"]: r for r in read_jsonl(path)}
    if rule["from"] not in rows or rule["base"] not in rows:
        print(f"substeps: no {rule['from']} row yet, so {rule['otherwise']}")
        return int(rule["otherwise"])
    gap = 100 * (rows[rule["base"]]["summary"]["success"] - rows[rule["from"]]["summary"]["success"])
    pick = rule["then"] if gap <= rule["within_points"] else rule["otherwise"]
    print(f"substeps: {rule['from']} is {gap:+.1f} points below {rule['base']}, so {pick}")
    return int(pick)


def new_run(unit: dict, ctx: dict) -> tuple[Path, list[str]]:
    """The unit's training run folder, and the flags (``--run-dir`` it, name, device, seed) every training takes.

    The folder is this tool's choice, ``<work>/runs/<stamp>_<unit>``, new at each start (a unit run again on the
    same machine trains afresh): the run is read where it was told to go, never searched for.
    """
    from tacbpm.config_io import run_dir_name

    run = ctx["work"] / "runs" / run_dir_name(unit["name"])
    return run, ["--run-dir", str(run), "--name", unit["name"], "--device", ctx["device"], "--seed", "0",
                 "--no-progress"]  # fmt: skip


def run_teachers(unit: dict, out: Path, ctx: dict) -> dict:
    from tacbpm.checkpoints import latest_checkpoint
    from tacbpm.logging.mcap_log import read_run_scalars

    objects, attempts = unit["objects"], int(unit.get("eval_attempts", 1000))
    substeps = teacher_substeps(unit, ctx)
    evals = 40.0 * len(objects)  # each teacher's final evaluation (1000 attempts) and the split
    budget = int(unit["env_steps_per_teacher"]) * len(objects)
    wall = int(ctx["deadline"].left() - evals - 60)  # the run's own start and final save inside the 60 s
    run, flags = new_run(unit, ctx)
    cmd = [sys.executable, "-m", "tacbpm.cli.train", "--preset", "teachers_spheres", "--teachers", ",".join(objects),
           "--env.scene.num-envs", str(unit["worlds"]), "--env.sim.substeps", str(substeps),
           "--agent.max-env-steps", str(budget), "--agent.max-wall-time", str(wall), *flags]  # fmt: skip
    sh(cmd, ctx["log"], timeout=ctx["deadline"].left())
    ckpt = latest_checkpoint(run)
    scalars = read_run_scalars(run)
    final = split_teachers(ckpt, out, ctx)
    rows, points = [], []
    for obj in objects:
        s = eval_protocol(out / f"teacher_{obj}.pt", obj, ctx["device"], attempts)
        steps = final["env_steps"] // len(objects)
        minutes = round(sibling("teacher_curve").minutes_at(scalars, final["iter"]), 3)
        rows.append({"object": obj, "env_steps": steps, "iteration": final["iter"], "train_min": minutes,
                     "summary": s, "substeps": substeps})  # fmt: skip
        points.append(curve_point(unit["name"], obj, final["iter"], steps, scalars, s))
    every = int(unit.get("curve_every", 0))
    for it in range(every - 1, final["iter"], every) if every else []:
        path = run / f"model_{it}.pt"
        if not path.is_file() or ctx["deadline"].left() < 30 * len(objects):
            continue
        tmp = ctx["work"] / f"curve_{it}"
        info = split_teachers(path, tmp, ctx)
        for obj in objects:
            s = eval_protocol(tmp / f"teacher_{obj}.pt", obj, ctx["device"], attempts)
            points.append(curve_point(unit["name"], obj, it, info["env_steps"] // len(objects), scalars, s))
    write_curve(out / "curve.csv", sorted(points, key=lambda p: (p["object"], p["iteration"])))
    (out / "rows.json").write_text(json.dumps(rows, indent=1))
    pack_run(run, out / "run.tar", logs=False)  # its configs: the logs (~15 MB a unit) do not land, nor come back
    short = ", ".join(f"{r['object']} {100 * r['summary']['success']:.1f} %" for r in rows)
    each = final["env_steps"] / len(objects) / 1e6
    return {
        "headline": f"{short} ({attempts} attempts each) after {each:.1f} M env steps each, {substeps} substeps",
        "result": {r["object"]: r["summary"]["success"] for r in rows},
    }


def split_teachers(ckpt: Path, out: Path, ctx: dict) -> dict:
    """``tools/zoo.py teachers``: the run checkpoint's teachers as slim ``teacher_<object>.pt`` files in ``out``."""
    from tacbpm.checkpoints import read_checkpoint

    sh([sys.executable, "tools/zoo.py", "teachers", str(ckpt), str(out)], ctx["log"])
    payload = read_checkpoint(ckpt)
    return {"iter": int(payload["iter"]), "env_steps": int(payload.get("env_steps", 0))}


def pack_run(run: Path, path: Path, *, logs: bool) -> None:
    """A run folder's config segments (and with ``logs`` its MCAP logs) as one tar.

    The logs are :func:`~tacbpm.logging.mcap_log.repack`-ed: the same records in half the bytes.
    """
    from tacbpm.logging.mcap_log import repack

    with tarfile.open(path, "w") as tar, tempfile.TemporaryDirectory() as tmp:
        for p in run.glob("config*.yaml"):
            tar.add(p, arcname=p.name)
        for p in run.glob("log*.mcap") if logs else []:
            tar.add(repack(p, Path(tmp) / p.name), arcname=p.name)


def eval_worlds(attempts: int, most: int = 8192) -> int:
    """Worlds that run ``attempts`` episodes in the fewest rounds of at most ``most`` worlds (the training's count).

    1024 attempts run once on 1024 worlds, not twice on 1000: the evaluation waits for every world's episodes of
    a round, so a second round doubles its time.
    """
    rounds = math.ceil(attempts / most)
    return math.ceil(attempts / rounds)


def eval_table(unit: dict, policies: dict[str, str], out: Path, ctx: dict) -> dict:
    """``tacbpm-eval --table <unit's table>`` of ``policies`` on the unit's ``eval_objects``; returns the CSV rows.

    ``policies`` maps a method to a checkpoint (or ``object:checkpoint|...``); the table goes to ``out``/table.md
    and .csv.
    """
    attempts = int(unit.get("eval_attempts", 1000))
    runs = ",".join(f"{m}={c}" for m, c in policies.items())
    cmd = [sys.executable, "-m", "tacbpm.cli.eval", "--table", unit.get("table", "transfer"), "--runs", runs,
           "--episodes", str(attempts), "--num-envs", str(eval_worlds(attempts)), "--device", ctx["device"],
           "--out", str(out), "--name", "table"]  # fmt: skip
    if unit.get("eval_objects"):
        cmd += ["--objects", ",".join(unit["eval_objects"])]
    sh(cmd, ctx["log"], timeout=ctx["deadline"].left())
    with open(out / "table.csv", newline="") as f:
        return list(csv.DictReader(f))


def table_headline(rows: list[dict], method: str) -> str:
    """What a table's CSV rows say of ``method``, in words.

    Table IV (a row per method, object and command): per object the macro-average signed angle over the commands
    and the mean drop rate; Table III (a row per method): success per object; Table II (a row per case): its Avg.
    rows' success; Table V (a row per object): success and errors per object.
    """
    if not rows:
        return "no rows"
    if "command" in rows[0]:  # axis
        mine = [r for r in rows if r["method"] == method]
        parts = []
        for obj in dict.fromkeys(r["object"] for r in mine):
            per = [r for r in mine if r["object"] == obj]
            angle, drop = (fmean(float(r[k]) for r in per) for k in ("signed_angle", "drop"))
            parts.append(f"{obj} {angle:.1f} deg signed ({len(per)} commands), drop {100 * drop:.1f} %")
        return ", ".join(parts)
    if "method" in rows[0]:  # transfer
        row = next(r for r in rows if r["method"] == method)
        return ", ".join(
            f"{k[: -len('_success')]} {100 * float(v):.1f} %" for k, v in row.items() if k.endswith("_success") and v
        )
    label = "case" if "case" in rows[0] else "object"  # methods as columns: sphere-generalist, grasp
    picked = [r for r in rows if r[label].endswith("Avg.")] or rows
    key, errors = f"{method}_success", ((f"{method}_pos_err_cm", "cm"), (f"{method}_rot_err_deg", "deg"))
    return ", ".join(
        f"{r[label]} {100 * float(r[key]):.1f} %" + "".join(f", {float(r[k]):.1f} {u}" for k, u in errors if k in r)
        for r in picked
        if r[key]
    )


def run_prior(unit: dict, out: Path, ctx: dict) -> dict:
    """A latent prior distilled from the zoo's teachers (``tacbpm-distill``), evaluated with the protocol."""
    from tacbpm.checkpoints import read_checkpoint

    wall = int(ctx["deadline"].left() - float(unit.get("eval_seconds", 240)) - 60)
    run, flags = new_run(unit, ctx)
    cmd = [sys.executable, "-m", "tacbpm.cli.distill", "--preset", unit.get("preset", "distill_paper"),
           "--teachers", str(ROOT / unit["teachers"]), "--num-envs", str(unit["worlds"]),
           "--max-iterations", str(unit["iterations"]), "--distill.max-wall-time", str(wall), *flags]  # fmt: skip
    cmd += ["--no-tactile"] if unit.get("no_tactile") else []
    cmd += ["--model.tactile", unit["tactile"]] if unit.get("tactile") else []  # taxels: the grids too
    cmd += ["--only", unit["only"]] if unit.get("only") else []  # the single-scale prior: one teacher's worlds
    sh(cmd, ctx["log"], timeout=ctx["deadline"].left())
    landed = zoo_copy(unit, run / "prior.pt", ctx, out / "prior.pt")
    meta = read_checkpoint(landed)["meta"]
    rows = eval_table(unit, {unit["name"]: str(landed)}, out, ctx)
    pack_run(run, out / "run.tar", logs=False)
    return {
        "headline": f"{table_headline(rows, unit['name'])} after {meta['iteration'] + 1} distillation iterations",
        "result": {"iterations": meta["iteration"] + 1, "env_steps": meta["env_steps"]},
    }


def run_policy(unit: dict, out: Path, ctx: dict) -> dict:
    """A PPO policy (``tacbpm-train``), slimmed and evaluated on ``eval_objects``.

    A downstream variant (on the zoo's prior unless scratch) or, for a teacher unit (no variant), a teacher of its
    preset, trained while the call allows. A ``resumable`` unit trains over several calls: a call that ends before
    the unit's ``iterations`` lands its policy as it is, with the run's state (:func:`pack_state`), as ``partial``;
    the next call resumes that state (``tacbpm-train --resume``: weights, Adam, normalizers, RNG), until a call
    reaches the budget and the unit lands. ``iterations_per_call`` caps what one call adds.
    """
    from tacbpm.checkpoints import latest_checkpoint, read_checkpoint

    wall = int(ctx["deadline"].left() - float(unit.get("eval_seconds", 60)) - 60)
    state = RECORDS / unit["name"] / STATE
    if unit.get("resumable") and state.is_file():  # read from the tree (the device machine has no git)
        run = unpack_state(state, unit, ctx)
        done = int(read_checkpoint(latest_checkpoint(run))["iter"]) + 1
        cmd = [sys.executable, "-m", "tacbpm.cli.train", "--resume", str(run), "--max-iterations",
               str(call_budget(unit, done)), "--agent.max-wall-time", str(wall), "--no-progress"]  # fmt: skip
        cmd += [a for key in ("prior", "pretrained") if unit.get(key) for a in (f"--{key}", str(ROOT / unit[key]))]
    else:
        preset = unit.get("preset", "downstream_paper")  # null: the task's defaults (tiny CPU runs)
        run, flags = new_run(unit, ctx)
        cmd = [sys.executable, "-m", "tacbpm.cli.train", *(["--preset", preset] if preset else []),
               "--object", unit["object"], *(["--variant", unit["variant"]] if unit.get("variant") else []),
               "--num-envs", str(unit["worlds"]), "--max-iterations", str(call_budget(unit, 0)),
               "--agent.max-wall-time", str(wall), *flags]  # fmt: skip
        for key in ("prior", "pretrained"):  # the prior bundle, or the teacher the pretrained-actor baseline finetunes
            if unit.get(key):
                cmd += [f"--{key}", str(ROOT / unit[key])]
    sh(cmd, ctx["log"], timeout=ctx["deadline"].left())
    ckpt = latest_checkpoint(run)
    landed = zoo_copy(unit, ckpt, ctx, out / "policy.pt")
    method = unit.get("variant") or unit["kind"]
    rows = eval_table(unit, {method: str(landed)}, out, ctx)
    pack_run(run, out / "run.tar", logs=False)
    payload = read_checkpoint(ckpt)
    steps, iterations = int(payload.get("env_steps", 0)), int(payload["iter"]) + 1
    result = {"checkpoint": ckpt.name, "env_steps": steps, "iterations": iterations}
    if unit.get("resumable") and iterations < int(unit["iterations"]):
        pack_state(run, ckpt, out / STATE)
        headline = f"{table_headline(rows, method)} after {iterations} of {unit['iterations']} iterations"
        return {"status": "partial", "headline": f"{headline}; the next call continues", "result": result}
    return {"headline": table_headline(rows, method), "result": result}


def call_budget(unit: dict, done: int) -> int:
    """The iterations a call trains to: the unit's ``iterations``, at most ``iterations_per_call`` past ``done``."""
    per_call = unit.get("iterations_per_call")
    return min(int(unit["iterations"]), done + int(per_call)) if per_call else int(unit["iterations"])


def pack_state(run: Path, checkpoint: Path, path: Path) -> None:
    """What a resumed call needs of a run, as one tar: its config segments and its newest checkpoint, whole."""
    with tarfile.open(path, "w") as tar:
        for p in [*run.glob("config*.yaml"), checkpoint]:
            tar.add(p, arcname=p.name)


def unpack_state(state: Path, unit: dict, ctx: dict) -> Path:
    """A landed ``state.tar`` as a run folder under the call's work folder (for ``--resume``); returns the folder."""
    from tacbpm.config_io import run_dir_name

    run = ctx["work"] / "runs" / run_dir_name(unit["name"])
    run.mkdir(parents=True)
    for name, data in tar_files(state).items():
        (run / name).write_bytes(data)
    print(f"resuming {unit['name']} from {state.relative_to(ROOT)}")
    return run


def zoo_copy(unit: dict, source: Path, ctx: dict, out: Path) -> Path:
    """``source`` as the unit's zoo file, copied to ``out``; returns the file to evaluate.

    ``tools/zoo.py slim`` packs it (a downstream policy over its prior: :func:`tacbpm.checkpoints.slim_policy`'s
    ``base``). The zoo file is written into a zoo layout under the unit's work folder
    (``zoo/downstream/<unit>.pt`` beside ``zoo/priors/<prior>.pt``), where it finds its prior as it will in the
    repository: the unit evaluates the file it lands.
    """
    zoo = ctx["work"] / "zoo"
    path = zoo / zoo_file(unit)
    path.parent.mkdir(parents=True, exist_ok=True)
    cmd = [sys.executable, "tools/zoo.py", "slim", str(source), str(path)]
    if unit["kind"] == "downstream" and unit.get("prior"):
        prior = zoo / Path(unit["prior"]).relative_to("zoo")
        prior.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(ROOT / unit["prior"], prior)
        cmd += ["--base", str(prior)]
    sh(cmd, ctx["log"])
    shutil.copy(path, out)
    return path


def run_eval(unit: dict, out: Path, ctx: dict) -> dict:
    """The zoo file its input unit landed (a prior or a policy), evaluated as its ``method`` on ``eval_objects``."""
    evaluated = f"zoo/{zoo_file(get_unit(ctx['spec'], unit['inputs'][0]))}"
    rows = eval_table(unit, {unit["method"]: str(ROOT / evaluated)}, out, ctx)
    return {"headline": table_headline(rows, unit["method"]), "result": {"evaluated": evaluated}}


def run_robustness(unit: dict, out: Path, ctx: dict) -> dict:
    """``tacbpm-eval --robustness`` of the zoo file its input unit landed, on its one ``eval_objects`` entry."""
    evaluated = f"zoo/{zoo_file(get_unit(ctx['spec'], unit['inputs'][0]))}"
    attempts = int(unit.get("eval_attempts", 1000))
    cmd = [sys.executable, "-m", "tacbpm.cli.eval", "--robustness", "--checkpoint", str(ROOT / evaluated),
           "--objects", unit["eval_objects"][0], "--episodes", str(attempts), "--num-envs", str(eval_worlds(attempts)),
           "--device", ctx["device"], "--out", str(out), "--name", "robustness"]  # fmt: skip
    if unit.get("perturbations"):
        cmd += ["--perturbations", ",".join(unit["perturbations"])]
    sh(cmd, ctx["log"], timeout=ctx["deadline"].left())
    with open(out / "robustness.csv", newline="") as f:
        cells = list(csv.DictReader(f))
    nominal = next(c for c in cells if c["perturbation"] == "nominal")
    worst = min(cells, key=lambda c: float(c["success"]))
    headline = (f"{100 * float(nominal['success']):.1f} % nominal; worst {worst['perturbation']} {worst['level']} "
                f"{worst['unit']}: {100 * float(worst['success']):.1f} % ({attempts} attempts a cell)")  # fmt: skip
    return {"headline": headline, "result": {"evaluated": evaluated, "cells": len(cells)}}


def run_smoke(unit: dict, out: Path, ctx: dict) -> dict:
    """``tools/gpu_smoke.py``: every stage of the product at tiny size, each under its own time-out.

    Lands ``smoke.json`` and ``smoke.md`` (a row per stage) only when every stage passed; a stage that failed
    makes the attempt ``failed`` (its table is in the call's log) and, as a ``gate``, holds the queue.
    """
    smoke = sibling("gpu_smoke")

    def echo(text: str) -> None:
        with open(ctx["log"], "a") as f:
            f.write(text if text.endswith("\n") else text + "\n")

    try:
        data = smoke.smoke(ctx["device"], ctx["work"], only=unit.get("stages"), jobs=int(unit.get("jobs", 4)),
                           deadline=ctx["deadline"].end - 20, echo=echo)  # fmt: skip
    except ValueError as e:  # stages the queue names that the tool does not have
        raise CampaignError(f"{unit['name']}: {e}") from None
    for name in LANDS["smoke"]:
        shutil.copy(ctx["work"] / name, out / name)
    echo((out / "smoke.md").read_text())
    rows = data["stages"]
    failed = [r for r in rows if not r["ok"]]
    if failed:
        raise CampaignError(
            f"{len(failed)} of {len(rows)} stages failed: " + "; ".join(f"{r['stage']}: {r['problem']}" for r in failed)
        )
    return {"headline": smoke_headline(rows), "result": {r["stage"]: r["figures"] for r in rows}}


def smoke_headline(rows: list[dict]) -> str:
    """All stages passed, in how long, with the figures a reader wants first: parity, auto worlds, host syncs."""
    by = {r["stage"]: r["figures"] for r in rows}
    parts = [f"{len(rows)} of {len(rows)} stages passed ({sum(r['seconds'] for r in rows):.0f} stage-s)"]
    if "parity" in by and "cpu_success" in by["parity"]:
        p = by["parity"]
        parts.append(f"zoo teacher {100 * p['success']:.1f} % on CUDA vs {100 * p['cpu_success']:.1f} % on CPU")
    if "auto-envs" in by and "measured_mib" in by["auto-envs"]:
        a = by["auto-envs"]
        parts.append(f"auto {a['worlds']} worlds: {a['measured_mib']} MiB measured, {a['estimate_mib']} estimated")
    if "host-syncs" in by:
        syncs = by["host-syncs"].get("host_syncs_per_env_step", {})
        parts.append(f"host syncs per step {syncs.get('pads')} (pads), {syncs.get('taxels')} (taxels)")
    return "; ".join(parts)


KINDS = {"ab": run_ab, "bench": run_bench, "teachers": run_teachers, "prior": run_prior, "downstream": run_policy,
         "teacher": run_policy, "eval": run_eval, "smoke": run_smoke, "robustness": run_robustness}  # fmt: skip


def run(args: argparse.Namespace) -> int:
    spec = load_queue()
    unit = get_unit(spec, args.unit)
    minutes = estimates(spec, unit_records(spec))[unit["name"]]
    if args.minutes_left is not None and args.minutes_left < minutes:
        raise CampaignError(
            f"{unit['name']} needs about {minutes:.1f} GPU minutes; the caller has {args.minutes_left}: not started"
        )
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if any(out.iterdir()):
        raise CampaignError(f"--out {out} is not empty: a unit's output folder holds only what it lands")
    missing = missing_inputs(unit)
    if missing:
        raise CampaignError(f"{unit['name']} needs {missing}: land the units that make them first (`next` says which)")
    import torch

    from tacbpm.memory import device_card

    if args.device.startswith("cuda") and not torch.cuda.is_available():
        raise CampaignError(f"--device {args.device}: no CUDA device here")
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    seconds = min(float(spec["call_seconds"]), args.seconds or float(spec["call_seconds"]))
    if args.call_start:  # the call's own time: what staging and earlier units in it took is not the unit's
        seconds -= max(0.0, time.time() - args.call_start)
    ctx = {"device": args.device, "commit": args.commit, "work": work / unit["name"], "log": out / "log.txt",
           "deadline": Deadline(seconds), "root": work, "spec": spec}  # fmt: skip
    ctx["work"].mkdir(parents=True, exist_ok=True)
    start = time.time()
    record = {"unit": unit["name"], "kind": unit["kind"], "commit": args.commit, "card": device_card(args.device),
              "device": args.device, "started": datetime.now(timezone.utc).isoformat(timespec="seconds"),
              "command": f"python tools/campaign.py run {unit['name']} --commit {args.commit}",
              "estimate_minutes": round(minutes, 2)}  # fmt: skip
    try:
        record |= {"status": "landed", **KINDS[unit["kind"]](unit, out, ctx)}
    except CampaignError as e:
        record |= {"status": "failed", "headline": str(e)}
    record["gpu_minutes"] = round((time.time() - start) / 60, 2)
    record |= call_timing(ctx["work"], ctx["log"], call_start=args.call_start or start, unit_start=start)
    if args.device.startswith("cuda") and len([p for p in out.rglob("*") if p.is_file()]) + 2 <= MAX_FILES:
        record["harvested_modules"] = sibling("cuda_kernels").harvest(warp_cache(), start, out / KERNELS)
    (out / "unit.json").write_text(json.dumps(record, indent=1))
    files = [p for p in out.rglob("*") if p.is_file()]
    if len(files) > MAX_FILES:
        raise CampaignError(f"{unit['name']} wrote {len(files)} files to --out; a call brings back {MAX_FILES}")
    print(f"{unit['name']}: {record['status']}: {record['headline']} ({record['gpu_minutes']} GPU min)")
    return 0 if record["status"] in ("landed", "partial") else 1


KERNELS = "kernels.tar.xz"
"""The Warp modules a GPU call compiled (``cuda_kernels.harvest``), beside its ``unit.json`` when there is room;
``land`` merges them into ``results/campaign/kernels/`` for the next lease's kernel cache, whatever the status."""


def warp_cache() -> Path:
    """This process's Warp kernel cache (``$WARP_CACHE_PATH/<Warp version>``), where the units' children compile."""
    import warp as wp

    wp.config.quiet = True
    wp.init()
    return Path(wp.config.kernel_cache_dir)


def call_timing(work: Path, log: Path, *, call_start: float, unit_start: float) -> dict:
    """When the call's first training iteration ended, and which Warp modules the call compiled on the device.

    ``first_step_s``: seconds from the call's start (``--call-start``: staging and imports included) to the first
    scalar any run under ``work`` logged since the unit started (``None``: the unit trains nothing; an earlier
    call's runs on the same machine do not count); ``unit_start_s``: to the unit's own
    start; ``compiled_modules``: the modules Warp's load lines in ``log`` say it compiled rather than loaded from
    the kernel cache (``tools/cuda_kernels.py`` should cover every one).
    """
    from tacbpm.logging.mcap_log import first_scalar_time

    firsts = [t for p in sorted(work.rglob("log*.mcap")) if (t := first_scalar_time(p)) is not None and t >= unit_start]
    text = log.read_text(errors="replace") if log.is_file() else ""
    return {
        "first_step_s": round(min(firsts) - call_start, 1) if firsts else None,
        "unit_start_s": round(unit_start - call_start, 1),
        "compiled_modules": sibling("cuda_kernels").compiled_modules(text),
    }


# -------------------------------------------------------------------------------------------------- landing
#
# A landing reads and checks everything first (each file the unit's kind lands, the record, the zoo's manifest,
# the tables it regenerates) into a Landing: the files it will write, with their contents. Only then are they
# written, each whole, the attempt (attempts.jsonl) last; a refusal leaves the repository as it was.

LANDS = {
    "ab": ("row.json", "curve.csv", "run.tar"),
    "bench": ("bench.json",),
    "teachers": ("rows.json", "curve.csv", "run.tar"),  # and teacher_<object>.pt of each of the unit's objects
    "prior": ("prior.pt", "table.md", "table.csv", "run.tar"),
    "downstream": ("policy.pt", "table.md", "table.csv", "run.tar"),
    "teacher": ("policy.pt", "table.md", "table.csv", "run.tar"),
    "eval": ("table.md", "table.csv"),
    "robustness": ("robustness.md", "robustness.csv", "robustness.png"),
    "smoke": ("smoke.json", "smoke.md"),
}
"""The files each kind's ``run`` writes beside ``unit.json`` and its landing reads."""
ZOO_FOLDERS = {"prior": "priors", "downstream": "downstream", "teacher": "teachers"}
"""The zoo folder of each kind that lands one file there (``zoo/<folder>/<unit>.pt``)."""
NUMBER = int | float
RECORD_FIELDS = {"unit": str, "status": str, "card": str, "commit": str, "gpu_minutes": NUMBER, "headline": str,
                 "command": str, "started": str}  # fmt: skip
"""A ``unit.json``'s fields (a landed unit's also ``result``); an attempt in the ledger is these and the extras."""
ATTEMPT_EXTRAS = ("estimate_minutes", "first_step_s", "unit_start_s", "compiled_modules", "harvested_modules")
"""What a record may hold beside its fields that the ledger shows (records before the smoke unit lack them)."""
SUMMARY_FIELDS = dict.fromkeys(
    ("attempts", "success", "success_ci", "success_wilson_low", "success_wilson_high", "steps", "drop"), NUMBER
)
TEACHER_ROW_FIELDS = {"object": str, "env_steps": int, "train_min": NUMBER, "substeps": int, "summary": dict}
AB_ROW_FIELDS = {"variant": str, "commit": str, "card": str, "eval_card": str, "env_steps": int,
                 "train_seconds": NUMBER, "overrides": dict, "summary": dict}  # fmt: skip


class Landing:
    """The files a landing writes and their contents, gathered (read and checked) before the first is written."""

    def __init__(self) -> None:
        self.files: dict[Path, bytes | None] = {}
        """Each path's new content, ``None`` for one to remove."""

    def write(self, path: Path, data: str | bytes) -> None:
        """Write ``data`` to ``path`` after the files given so far."""
        self.files.pop(path, None)
        self.files[path] = data.encode() if isinstance(data, str) else data

    def remove(self, path: Path) -> None:
        """Remove ``path`` after the files given so far."""
        self.files.pop(path, None)
        self.files[path] = None

    def own_bytes(self, shared: set[Path]) -> int:
        """Bytes of the files given so far that are the unit's own.

        Not ``shared`` (tables, ledgers, the manifest: every landing rewrites them), not a run's state (it leaves
        the tree with the unit), not removed.
        """
        return sum(
            len(data) for p, data in self.files.items() if data is not None and p not in shared and p.name != STATE
        )

    def commit(self) -> list[Path]:
        """Write the files in the order given, each atomically; returns those it changed."""
        from tacbpm.files import atomic_write

        changed = []
        for path, data in self.files.items():
            if data is None:
                if path.is_file():
                    path.unlink()
                    changed.append(path)
                continue
            if path.is_file() and path.read_bytes() == data:
                continue
            path.parent.mkdir(parents=True, exist_ok=True)
            atomic_write(path, data)
            changed.append(path)
        return changed


def first_line(err: BaseException) -> str:
    return str(err).splitlines()[0] if str(err) else type(err).__name__


class NotFinite(ValueError):  # noqa: N818 (what it found, not an error class of its own)
    """A JSON constant (NaN, Infinity, -Infinity) where a GPU run writes finite numbers."""


def _refuse_constant(name: str) -> float:
    raise NotFinite(f"{name} where a finite number belongs")


def read_json(path: Path) -> object:
    """A JSON file's content; a missing file, a parse error or a NaN/Infinity is a CampaignError naming it."""
    if not path.is_file():
        raise CampaignError(f"{path}: missing")
    try:
        return json.loads(path.read_text(), parse_constant=_refuse_constant)
    except NotFinite as e:
        raise CampaignError(f"{path}: {e}") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise CampaignError(f"{path}: not JSON ({first_line(e)})") from None


def read_jsonl(path: Path) -> list[dict]:
    """The objects of a JSON-lines file (``[]`` when there is none); a bad line is a CampaignError naming it."""
    if not path.is_file():
        return []
    rows = []
    for k, line in enumerate(path.read_text().splitlines()):
        if not line.strip():
            continue
        try:
            rows.append(json.loads(line, parse_constant=_refuse_constant))
        except NotFinite as e:
            raise CampaignError(f"{path}: line {k + 1}: {e}") from None
        except json.JSONDecodeError as e:
            raise CampaignError(f"{path}: line {k + 1} is not JSON ({first_line(e)})") from None
        if not isinstance(rows[-1], dict):
            raise CampaignError(f"{path}: line {k + 1} is not a JSON object")
    return rows


def fields(path: Path, obj: object, spec: dict[str, type], what: str) -> dict:
    """``obj`` (read from ``path``) as a JSON object holding each of ``spec``'s keys, of its type, in its range.

    A number must lie in :data:`RANGES` where its key is named there (a bool is no number).
    """
    if not isinstance(obj, dict):
        raise CampaignError(f"{path}: {what} is not a JSON object")
    missing = [k for k in spec if k not in obj]
    if missing:
        raise CampaignError(f"{path}: {what} lacks {missing}")
    wrong = [
        f"{k} ({type(obj[k]).__name__})"
        for k, t in spec.items()
        if not isinstance(obj[k], t) or (t in (int, NUMBER) and isinstance(obj[k], bool))
    ]
    if wrong:
        raise CampaignError(f"{path}: {what} has {', '.join(wrong)} of the wrong type")
    for k in spec:
        low, high = RANGES.get(k, (-math.inf, math.inf))
        if isinstance(obj[k], int | float) and not (math.isfinite(obj[k]) and low <= obj[k] <= high):
            raise CampaignError(f"{path}: {what} has {k} = {obj[k]!r}, outside [{low:g}, {high:g}]")
    return obj


RANGES = {
    "gpu_minutes": (0.0, 10.0),  # a unit's own minutes in one call of at most 10
    "success": (0.0, 1.0), "success_ci": (0.0, 1.0), "success_wilson_low": (0.0, 1.0),
    "success_wilson_high": (0.0, 1.0), "drop": (0.0, 1.0), "attempts": (1, math.inf), "steps": (0.0, math.inf),
    "env_steps": (0, math.inf), "train_seconds": (0.0, math.inf), "train_min": (0.0, math.inf),
    "substeps": (1, 1000), "seconds": (0.0, 600.0),
}  # fmt: skip
"""The range of each number a landing reads, by its key (probabilities, counts, durations)."""


def tar_files(path: Path) -> dict[str, bytes]:
    """A tar's files by member name, read through; each must be a plain file that unpacks inside its folder."""
    files = {}
    try:
        with tarfile.open(path) as tar:
            for member in tar:
                tarfile.data_filter(member, "/dest")  # absolute names, `..` and links out of the folder: refused
                if member.isdir():
                    continue
                data = tar.extractfile(member) if member.isfile() else None
                if data is None:
                    raise CampaignError(f"{path}: {member.name} is not a plain file")
                files[member.name] = data.read()
    except (tarfile.TarError, OSError, EOFError) as e:
        raise CampaignError(f"{path}: not a readable tar ({first_line(e)})") from None
    return files


def check_file(path: Path, base_dir: Path | None = None) -> None:
    """``path`` is there and reads as its name says: a checkpoint loads, JSON parses, a tar reads through.

    A zoo policy stored over its prior finds the prior from ``base_dir``, where the policy will sit.
    """
    if not path.is_file():
        raise CampaignError(f"{path}: missing")
    if path.suffix == ".pt":
        from tacbpm.checkpoints import read_checkpoint

        try:
            read_checkpoint(path, base_dir=base_dir)
        except (ValueError, FileNotFoundError) as e:
            raise CampaignError(first_line(e)) from None
    elif path.suffix == ".json":
        read_json(path)
    elif path.suffix == ".tar":
        tar_files(path)
    elif path.suffix == ".png":
        if not path.read_bytes().startswith(b"\x89PNG\r\n\x1a\n"):
            raise CampaignError(f"{path}: not a PNG image")
    else:
        try:
            path.read_text()
        except UnicodeDecodeError as e:
            raise CampaignError(f"{path}: not text ({first_line(e)})") from None


def state_iterations(path: Path) -> int:
    """The iterations a landed ``state.tar``'s checkpoint has done (``model_<it>.pt``: it + 1)."""
    from tacbpm.checkpoints import CHECKPOINT_RE

    found = [int(m.group(1)) for n in tar_files(path) if (m := CHECKPOINT_RE.fullmatch(n))]
    return max(found) + 1 if found else 0


def shared_files() -> set[Path]:
    """The files every landing rewrites (not a unit's own bytes): ledgers, tables, the manifest, README."""
    return {LEDGER, TABLES, TEACHERS_TABLE, AB_ROWS, ROOT / "README.md", ROOT / "zoo" / "manifest.yaml",
            RECORDS / "attempts.jsonl", ROOT / "results" / "ab" / "teachers.md"}  # fmt: skip


def read_state(path: Path) -> bytes:
    """A partial run's ``state.tar``, checked: its config segments and one checkpoint that loads, whole."""
    from tacbpm.checkpoints import CHECKPOINT_RE, read_checkpoint

    files = tar_files(path)
    checkpoints = [n for n in files if CHECKPOINT_RE.fullmatch(n)]
    if "config.yaml" not in files or len(checkpoints) != 1:
        raise CampaignError(f"{path}: a run's state holds config.yaml and one model_<it>.pt, not {sorted(files)}")
    with tempfile.TemporaryDirectory() as tmp:
        (Path(tmp) / checkpoints[0]).write_bytes(files[checkpoints[0]])
        try:
            payload = read_checkpoint(Path(tmp) / checkpoints[0])
        except ValueError as e:
            raise CampaignError(f"{path}: {first_line(e)}") from None
    if "optimizer_state_dict" not in payload:
        raise CampaignError(f"{path}: its checkpoint has no optimizer state: a resumed run would not continue it")
    return path.read_bytes()


def unit_files(unit: dict) -> list[str]:
    """The files a landed unit's folder holds beside ``unit.json``."""
    teachers = [f"teacher_{o}.pt" for o in unit["objects"]] if unit["kind"] == "teachers" else []
    return [*LANDS[unit["kind"]], *teachers]


def read_record(path: Path, unit: dict) -> dict:
    """``unit.json``, checked: its fields, the unit, an NVIDIA card and a commit (a hash) of this repository."""
    zoo = sibling("zoo")
    record = fields(path, read_json(path), RECORD_FIELDS, "the record")
    if record["unit"] != unit["name"] or record.get("kind", unit["kind"]) != unit["kind"]:
        raise CampaignError(
            f"{path} is of unit {record['unit']!r} ({record.get('kind')}), not {unit['name']!r} ({unit['kind']})"
        )
    if record["status"] not in ("landed", "partial", "failed"):
        raise CampaignError(f"{path}: status {record['status']!r}, not 'landed', 'partial' or 'failed'")
    if record["status"] == "partial" and not unit.get("resumable"):
        raise CampaignError(f"{path}: a partial run of {unit['name']!r}, which is not resumable")
    if record["status"] in ("landed", "partial"):
        fields(path, record, {"result": dict}, "the record of a landed unit")
    problem = zoo.card_problem(record["card"])
    if problem:
        raise CampaignError(f"{path}: {problem}; campaign results come from a GPU")
    if not str(record.get("device", "")).startswith("cuda"):
        raise CampaignError(
            f"{path}: device {record.get('device')!r}, not a CUDA device; campaign results come from a GPU"
        )
    problem = zoo.commit_problem(record["commit"], ROOT)
    if problem:
        raise CampaignError(f"{path}: {problem}")
    return record


def manifest_text(entries: dict[str, dict]) -> str:
    """``zoo/manifest.yaml`` with ``entries``, once the manifest reads and the zoo's other files match it."""
    from tacbpm.zoo import ZooError, read_manifest, verify_files

    try:
        verify_files(read_manifest(ROOT / "zoo"), ROOT / "zoo", skip=set(entries))
        return sibling("zoo").manifest_with(entries, ROOT / "zoo")
    except ZooError as e:
        raise CampaignError(str(e)) from None


def sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def land_ab(unit: dict, src: Path, record: dict, landing: Landing) -> None:
    from tacbpm.config_io import load_yaml

    row = fields(src / "row.json", read_json(src / "row.json"), AB_ROW_FIELDS, "the row")
    fields(src / "row.json", row["summary"], SUMMARY_FIELDS, "the row's summary")
    if row["variant"] != unit["variant"]:
        raise CampaignError(f"{src / 'row.json'} is of variant {row['variant']!r}, not {unit['variant']!r}")
    rows = [r for r in read_jsonl(AB_ROWS) if r.get("variant") != row["variant"]] + [row]
    table = AB_ROWS.parent / "teachers.md"
    variants = load_yaml(REPO / unit.get("variants_file", "cfg/ab/teachers.yaml"))
    with tempfile.TemporaryDirectory() as tmp:  # ab_teacher writes its table to a file
        try:
            sibling("ab_teacher").write_table(rows, Path(tmp) / table.name, variants)
        except (KeyError, TypeError, ValueError) as e:
            raise CampaignError(f"{AB_ROWS}: a row does not make a table row ({type(e).__name__}: {e})") from None
        text = (Path(tmp) / table.name).read_text()
    landing.write(AB_ROWS, "".join(json.dumps(r) + "\n" for r in rows))
    landing.write(table, text)
    dest = AB_ROWS.parent / row["variant"]
    for name, data in tar_files(src / "run.tar").items():
        landing.write(dest / name, data)
    landing.write(dest / "curve.csv", (src / "curve.csv").read_bytes())


def land_bench(unit: dict, src: Path, record: dict, landing: Landing) -> None:
    data = read_json(src / "bench.json")
    rows = data.get("rows") if isinstance(data, dict) else data
    if not isinstance(rows, list) or not rows or not all(isinstance(r, dict) for r in rows):
        raise CampaignError(f"{src / 'bench.json'}: no rows")
    for r in rows:  # every rate a measured one: positive (NaN and Infinity are refused by read_json)
        bad = [k for k, v in r.items() if k.endswith("_per_s") and v is not None and not (isinstance(v, int | float)
               and v > 0)]  # fmt: skip
        if bad:
            raise CampaignError(f"{src / 'bench.json'}: row of {r.get('worlds')} worlds has {bad} not > 0")
    slug = sibling("zoo").card_slug(record["card"])  # the card is checked: its model, never a made-up name
    dest = ROOT / "results" / f"{unit.get('prefix', 'bench')}_{slug}_{record['commit']}.json"
    landing.write(dest, (src / "bench.json").read_bytes())


def land_teachers(unit: dict, src: Path, record: dict, landing: Landing) -> None:
    path = src / "rows.json"
    rows = teacher_rows(path)
    if sorted(r["object"] for r in rows) != sorted(unit["objects"]):
        raise CampaignError(f"{path}: rows of {[r['object'] for r in rows]}, not of the unit's {unit['objects']}")
    entries, files = {}, {}
    for r in rows:
        name = f"teacher_{r['object']}"
        files[name] = (src / f"{name}.pt").read_bytes()
        check_teacher_identity(src / f"{name}.pt", r["object"])
        s = r["summary"]
        command = (f"tacbpm-eval --checkpoint zoo/teachers_spheres/{name}.pt --objects {r['object']} "
                   f"--episodes {s['attempts']} --num-envs {min(s['attempts'], 1000)} --device cuda:0")  # fmt: skip
        entries[f"teachers_spheres/{name}"] = {
            "file": f"teachers_spheres/{name}.pt", "task": "InHandAnyPose", "object": r["object"], "kind": "teacher",
            "train_command": f"python tools/campaign.py run {unit['name']} (cfg/campaign/units.yaml)",
            "commit": record["commit"], "card": record["card"], "env_steps": r["env_steps"],
            "train_minutes": round(r["train_min"], 1), "substeps": r["substeps"], "sha256": sha256(files[name]),
            "eval": sibling("zoo").eval_entry(s, on=record["card"], command=command),
        }  # fmt: skip
    manifest = manifest_text(entries)
    for name, data in files.items():
        landing.write(ROOT / "zoo" / "teachers_spheres" / f"{name}.pt", data)
    landing.write(ROOT / "zoo" / "manifest.yaml", manifest)
    dest = ROOT / "results" / "teachers" / unit["name"]
    landing.write(dest / "rows.json", path.read_bytes())
    landing.write(dest / "curve.csv", (src / "curve.csv").read_bytes())
    for name, data in tar_files(src / "run.tar").items():  # the configs (a unit's MCAP logs stay on the GPU machine)
        if name.endswith(".yaml"):
            landing.write(dest / name, data)
    landing.write(TEACHERS_TABLE, teachers_table({unit["name"]: (record, rows)}))


def check_teacher_identity(path: Path, obj: str) -> None:
    """A teachers unit's ``teacher_<object>.pt`` is a PPO teacher of that object (not another scale's file)."""
    from tacbpm.checkpoints import read_checkpoint

    payload = read_checkpoint(path)
    if payload.get("kind") != "ppo" or payload.get("teacher") != obj:
        raise CampaignError(
            f"{path} is a {payload.get('kind')} checkpoint of teacher {payload.get('teacher')!r}, not the PPO teacher "
            f"of {obj}"
        )


def teacher_rows(path: Path) -> list[dict]:
    """A teachers unit's ``rows.json``, checked: a list of rows, each with its figures and protocol summary."""
    rows = read_json(path)
    if not isinstance(rows, list):
        raise CampaignError(f"{path}: not a list of rows")
    for r in rows:
        fields(path, r, TEACHER_ROW_FIELDS, "a row")
        fields(path, r["summary"], SUMMARY_FIELDS, f"the summary of {r['object']}")
    return rows


def landed_teachers(new: dict[str, tuple[dict, list[dict]]]) -> list[tuple[str, dict, dict]]:
    """(unit, its record, a row) of every landed teachers unit, ``new``'s (a landing's) among them."""
    units = {}
    for path in sorted((ROOT / "results" / "teachers").glob("*/rows.json")):
        record = RECORDS / f"{path.parent.name}.json"
        units[path.parent.name] = (fields(record, read_json(record), RECORD_FIELDS, "the record"), teacher_rows(path))
    units |= new
    return [(name, record, r) for name, (record, rows) in sorted(units.items()) for r in rows]


def teachers_table(new: dict[str, tuple[dict, list[dict]]] | None = None) -> str:
    """``results/teachers.md`` from every landed teachers unit's rows (one row per sphere scale)."""
    rows = sorted(landed_teachers(new or {}), key=lambda x: float(x[2]["object"].split("_")[1]))
    lines = [
        "# Sphere teachers (PPO specialists), one per scale",
        "",
        "Each row: a teacher of a `tools/campaign.py` teachers unit (two scales per batched run, 2 x 4096 worlds), "
        "evaluated with the protocol",
        "(1000 attempts, goals uniform on SO(3), success within 0.2 rad, 100-step cap, seed 0) on the card that "
        "trained it. Learning-curve",
        "points: `results/teachers/<unit>/curve.csv`. Generated by `python tools/campaign.py ledger`.",
        "",
        "| object | success [%] | Wilson 95 % | Steps† | drop [%] | env steps | train min | substeps | card | commit "
        "| unit |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for unit, record, r in rows:
        s = r["summary"]
        lines.append(
            f"| {r['object']} | {100 * s['success']:.1f} ± {100 * s['success_ci']:.1f} | "
            f"{100 * s['success_wilson_low']:.1f}–{100 * s['success_wilson_high']:.1f} | {s['steps']:.1f} | "
            f"{100 * s['drop']:.1f} | {r['env_steps'] / 1e6:.1f} M | {r['train_min']:.1f} | {r['substeps']} | "
            f"{record['card']} | {record['commit']} | {unit} |"
        )
    if rows:
        mean = sum(r["summary"]["success"] for *_, r in rows) / len(rows)
        lines += ["", f"Mean over {len(rows)} scales: {100 * mean:.1f} %."]
    return "\n".join(lines) + "\n"


def zoo_file(unit: dict) -> str:
    """The file a prior, downstream or teacher unit lands, relative to zoo/ (``priors/<unit>.pt``)."""
    return f"{ZOO_FOLDERS[unit['kind']]}/{unit['name']}.pt"


def zoo_kind(unit: dict) -> str:
    """The manifest's ``kind`` of a unit's zoo file: the policy's variant or ``teacher``, or which prior it is."""
    if unit["kind"] != "prior":
        return unit.get("variant") or unit["kind"]
    if unit.get("no_tactile"):
        return "prior_no_tactile"
    return f"prior_{unit['tactile']}" if unit.get("tactile") else "prior"


def land_policy(unit: dict, src: Path, record: dict, landing: Landing) -> None:
    """A prior bundle, a downstream policy or a teacher (``zoo/<folder>/<unit>.pt``), its manifest entry and table."""
    from tacbpm.cli.eval import TABLE_TASKS

    name, table = zoo_file(unit), unit.get("table", "transfer")
    path = src / ("prior.pt" if unit["kind"] == "prior" else "policy.pt")
    check_policy_identity(unit, path, TABLE_TASKS[table], (ROOT / "zoo" / name).parent)
    data = path.read_bytes()
    if unit["kind"] == "prior":
        refuse_replacing_a_base(ROOT / "zoo" / name, data)
    objects = unit.get("eval_objects") or [unit.get("object", "spheres")]
    entry = {
        "file": name, "task": TABLE_TASKS[table], "object": unit.get("object", "spheres"), "kind": zoo_kind(unit),
        "train_command": f"python tools/campaign.py run {unit['name']} (cfg/campaign/units.yaml)",
        "commit": record["commit"], "card": record["card"], "env_steps": record["result"].get("env_steps", 0),
        "sha256": sha256(data),
        "eval": {"on": record["card"], "result": record["headline"],
                 "table": f"results/campaign/{unit['name']}/table.md",
                 "command": f"tacbpm-eval --table {table} --runs {unit['name']}=zoo/{name} --objects "
                 f"{','.join(objects)} --episodes {unit.get('eval_attempts', 1000)} --device cuda:0"},
    }  # fmt: skip
    if record["status"] == "partial":  # a resumable unit's policy so far: named so, until its last call lands
        entry["partial"] = f"{record['result'].get('iterations')} of {unit['iterations']} iterations; training goes on"
    manifest = manifest_text({name.removesuffix(".pt"): entry})
    landing.write(ROOT / "zoo" / name, data)
    landing.write(ROOT / "zoo" / "manifest.yaml", manifest)
    land_table(unit, src, record, landing)
    for member, member_data in tar_files(src / "run.tar").items():
        landing.write(RECORDS / unit["name"] / member, member_data)


def check_policy_identity(unit: dict, path: Path, task: str, base_dir: Path) -> None:
    """The file is what the unit's record says it lands: its kind (a prior bundle, or a policy), task, object, variant.

    A prior is a bundle of ``task``; a downstream policy or teacher is a checkpoint (no bundle) of ``task`` trained
    on the unit's ``object`` (the objects it resolves to) with the unit's ``variant`` (none for a teacher).
    """
    from tacbpm.checkpoints import BUNDLE_FORMAT, read_checkpoint
    from tacbpm_tasks import resolve_objects

    payload = read_checkpoint(path, base_dir=base_dir)
    bundle = payload.get("format") == BUNDLE_FORMAT
    config = (payload.get("meta") or {}).get("config", {}) if bundle else payload.get("config", {})
    if bundle != (unit["kind"] == "prior"):
        what = "a prior bundle" if bundle else "a policy checkpoint"
        raise CampaignError(f"{path} is {what}; unit {unit['name']!r} of kind {unit['kind']} lands the other")
    if config.get("task") != task:
        raise CampaignError(f"{path} is a {config.get('task')} checkpoint; unit {unit['name']!r} lands a {task} one")
    if unit["kind"] == "prior":
        return
    objects = list((config.get("env") or {}).get("scene", {}).get("objects", []))
    if objects != list(resolve_objects(unit["object"])):
        raise CampaignError(f"{path} was trained on {objects}; unit {unit['name']!r} trains on {unit['object']!r}")
    if config.get("variant") != unit.get("variant"):
        raise CampaignError(
            f"{path} is of variant {config.get('variant')!r}; unit {unit['name']!r} lands {unit.get('variant')!r}"
        )


def refuse_replacing_a_base(path: Path, data: bytes) -> None:
    """A prior that landed downstream policies are stored over stays: another file there would orphan them."""
    from tacbpm.checkpoints import read_checkpoint

    if not path.is_file() or path.read_bytes() == data:
        return
    old = sha256(path.read_bytes())
    for policy in sorted((ROOT / "zoo" / "downstream").glob("*.pt")):
        base = read_checkpoint(policy).get("base") or {}
        if base.get("sha256") == old:
            raise CampaignError(
                f"zoo/{path.relative_to(ROOT / 'zoo')} is the prior zoo/downstream/{policy.name} is stored over; "
                "a new prior lands under a new unit name"
            )


def land_table(unit: dict, src: Path, record: dict, landing: Landing) -> None:
    """The unit's evaluation table (``table.md``, ``table.csv``) into ``results/campaign/<unit>/``."""
    land_as_made(unit, src, landing, ("table.md", "table.csv"))


def land_as_made(unit: dict, src: Path, landing: Landing, names: tuple[str, ...] | None = None) -> None:
    """``names`` (default: all its kind lands, :data:`LANDS`) as the run wrote them, in ``results/campaign/<unit>/``."""
    for name in names or LANDS[unit["kind"]]:
        landing.write(RECORDS / unit["name"] / name, (src / name).read_bytes())


def land_robustness(unit: dict, src: Path, record: dict, landing: Landing) -> None:
    """The unit's robustness table, its CSV and its plot into ``results/campaign/<unit>/``.

    Every cell's success and interval bounds are finite rates, and the nominal cell is there.
    """
    with open(src / "robustness.csv", newline="") as f:
        cells = list(csv.DictReader(f))
    for cell in cells:
        for key in ("success", "success_wilson_low", "success_wilson_high"):
            try:
                value = float(cell.get(key) or "nan")
            except ValueError:
                value = math.nan
            if not 0.0 <= value <= 1.0:
                raise CampaignError(f"{src / 'robustness.csv'}: {cell.get('perturbation')} {cell.get('level')}: "
                                    f"{key} {cell.get(key)!r} is not a rate in [0, 1]")  # fmt: skip
    if not any(c.get("perturbation") == "nominal" for c in cells):
        raise CampaignError(f"{src / 'robustness.csv'}: no nominal cell")
    land_as_made(unit, src, landing)


def land_smoke(unit: dict, src: Path, record: dict, landing: Landing) -> None:
    """The smoke run's stages (``smoke.json``, ``smoke.md``) into ``results/campaign/<unit>/``: every stage passed."""
    data = fields(src / "smoke.json", read_json(src / "smoke.json"), {"card": str, "stages": list}, "the smoke run")
    for row in data["stages"]:
        fields(src / "smoke.json", row, SMOKE_STAGE_FIELDS, "a stage")
    failed = [r["stage"] for r in data["stages"] if not r["ok"] or r["exit"] != 0]
    if failed or not data["stages"]:
        raise CampaignError(f"{src / 'smoke.json'}: stages {failed or '(none)'} did not pass: a failed smoke run lands "
                            "as an attempt, not as the unit")  # fmt: skip
    if data["card"] != record["card"]:
        raise CampaignError(f"{src / 'smoke.json'} ran on {data['card']!r}, the record says {record['card']!r}")
    land_as_made(unit, src, landing)


def land_kernels(path: Path, landing: Landing) -> None:
    """The modules a call compiled (``kernels.tar.xz``, if it brought one), merged into their architecture's archive.

    That is ``results/campaign/kernels/sm<arch>.tar.xz``; ``tools/cuda_kernels.py`` adds it to the next lease's cache.
    """
    if not path.is_file():
        return
    kernels = sibling("cuda_kernels")
    try:
        arch, _ = kernels.read_archive(path.read_bytes(), str(path))
        dest = RECORDS / "kernels" / f"{arch}.tar.xz"
        before = [dest.read_bytes()] if dest.is_file() else []
        landing.write(dest, kernels.merge(*before, path.read_bytes()))
    except ValueError as err:
        raise CampaignError(str(err)) from None


SMOKE_STAGE_FIELDS = {"stage": str, "exit": int, "seconds": NUMBER, "ok": bool, "last_line": str, "figures": dict}


LANDERS = {
    "ab": land_ab,
    "bench": land_bench,
    "teachers": land_teachers,
    "prior": land_policy,
    "downstream": land_policy,
    "teacher": land_policy,
    "eval": land_table,
    "robustness": land_robustness,
    "smoke": land_smoke,
}
"""Each kind's landing: reads and checks the unit's files, and gives the Landing what they make."""


def land(args: argparse.Namespace) -> int:
    spec = load_queue()
    unit = get_unit(spec, args.unit)
    src = Path(args.source)
    nested = src / unit["name"]  # ../shared/campaign/ holds one folder per unit
    if not (src / "unit.json").is_file() and (nested / "unit.json").is_file():
        src = nested
    if not (src / "unit.json").is_file():
        raise CampaignError(f"{src}: no unit.json (give the folder a unit's run wrote)")
    record = read_record(src / "unit.json", unit)
    landing, records = Landing(), unit_records(spec)
    if record["status"] in ("landed", "partial"):
        zoo_dir = (ROOT / "zoo" / zoo_file(unit)).parent if unit["kind"] in ZOO_FOLDERS else None
        for name in unit_files(unit):
            check_file(src / name, zoo_dir)
        LANDERS[unit["kind"]](unit, src, record, landing)
        state = RECORDS / unit["name"] / STATE
        if state.is_file():  # a call after a partial one must have continued it, not started again
            before, now = state_iterations(state), int(record["result"].get("iterations", 0))
            if now <= before:
                raise CampaignError(
                    f"{src}: {unit['name']} reached {now} iterations, not past the {before} of its landed state: "
                    "the call did not resume it"
                )
        if record["status"] == "partial":  # the policy so far, and the state the next call resumes
            landing.write(state, read_state(src / STATE))
        elif state.is_file():  # done: the run's state leaves the tree (the commits that landed it keep it)
            landing.remove(state)
        if record["status"] == "landed":
            record["landed_bytes"] = landing.own_bytes(shared_files())  # what stays of this unit in the tree
            landing.write(RECORDS / f"{unit['name']}.json", json.dumps(record, indent=1) + "\n")
            records[unit["name"]] = record
    else:
        print(f"{unit['name']} {record['status']}: {record['headline']}; its attempt goes into the ledger only")
    land_kernels(src / KERNELS, landing)
    log = src / "log.txt"
    if log.is_file():  # the call's log beside the record (kept for the record, not for next)
        when = f"_{record['started'][:19].replace(':', '')}" if unit.get("resumable") else ""  # one per call
        landing.write(RECORDS / "logs" / f"{unit['name']}_{record['commit']}{when}.txt", log.read_bytes())
    ledger_files(landing, spec, records, attempt=record)
    paths = landing.commit()
    done = {"landed": "landed", "partial": "landed the partial run of"}.get(record["status"], "recorded the attempt of")
    print(tree_line(spec, records))
    print(f"{done} {unit['name']}: {record['headline']}; commit these:")
    for p in paths:
        print("  ", p.relative_to(ROOT))
    return 0


def tree_line(spec: dict, records: dict[str, dict]) -> str:
    """The tree's size and the staging calls it needs, now and at the queue's end, against ``staging_calls``.

    :func:`staging_calls` counts them; ``list`` ends with this line, ``land`` prints it.
    """
    now, end = tree_outlook(spec, records)
    if "gpu_bundle_mb" not in spec:  # a queue for machines without the device calls' limit
        return f"tree: {now:.1f} MB tracked now, ~{end:.1f} MB once every unit has landed"
    calls = [staging_calls(spec, mb) for mb in (now, end)]
    said = ["no staging (parts under 20 MB)" if c is None else f"{c} staging calls" for c in calls]
    line = f"tree: {now:.1f} MB tracked now ({said[0]}), ~{end:.1f} MB once every unit has landed ({said[1]})"
    if calls[1] is None or calls[1] > int(spec["staging_calls"]):
        line += f"; OVER the queue's {spec['staging_calls']}: shrink what units land before the campaign stalls"
    return line


def unit_records(spec: dict) -> dict[str, dict]:
    """The record of each landed unit (``results/campaign/<unit>.json``), by unit name."""
    paths = {u["name"]: RECORDS / f"{u['name']}.json" for u in spec["units"]}
    return {name: fields(path, read_json(path), RECORD_FIELDS, "the record") for name, path in paths.items()
            if path.is_file()}  # fmt: skip


def ledger_files(landing: Landing, spec: dict, records: dict[str, dict], *, attempt: dict | None = None) -> None:
    """The ledger, the paper's tables, README's results and, last, ``attempts.jsonl`` with ``attempt`` appended."""
    path = RECORDS / "attempts.jsonl"
    attempts = read_jsonl(path)
    if attempt is not None:
        extras = {k: attempt[k] for k in ATTEMPT_EXTRAS if k in attempt}
        attempts.append({**{k: attempt.get(k) for k in RECORD_FIELDS}, **extras})
    queued = [u for u in spec["units"] if u["name"] not in records]
    landing.write(LEDGER, ledger_text(attempts, queued))
    landing.write(TABLES, tables_text(spec, records, landing.files))
    readme = ROOT / "README.md"
    text = readme_results(spec, records, queued, readme.read_text() if readme.is_file() else "")
    if text is not None:
        landing.write(readme, text)
    if attempt is not None:  # appended: the lines before stay as they are
        before = path.read_text() if path.is_file() else ""
        newline = "\n" if before and not before.endswith("\n") else ""
        landing.write(path, f"{before}{newline}{json.dumps(attempts[-1])}\n")


def merged_results(layout: str, tables: list[tuple[str, str | None]]) -> dict:
    """The ``results`` of several tables of one layout merged: a later table's cell replaces an earlier's.

    ``tables``: (CSV text, label); a label names the table's one method in the merge (a unit's ``label``: the
    taxel prior's ``main`` beside the pads prior's).
    """
    from tacbpm.eval.tables import read_results

    merged: dict = {}
    for text, label in tables:
        for method, per in read_results(layout, text).items():
            method = label or method
            for obj, figures in per.items():
                merged.setdefault(method, {}).setdefault(obj, {})
                merged[method][obj] = {**merged[method][obj], **figures} if layout == "axis" else figures
    return merged


def render_layout(layout: str, results: dict) -> str:
    """``results`` in the paper's layout (Markdown), rows in the paper's order, then any others as they came."""
    from tacbpm.cli.eval import GRASP_OBJECTS, SEEN_SPHERES, TRANSFER_OBJECTS, UNSEEN
    from tacbpm.eval import tables

    found = list(dict.fromkeys(o for per in results.values() for o in per))

    def ordered(paper: tuple[str, ...]) -> list[str]:
        return [o for o in paper if o in found] + [o for o in found if o not in paper]

    if layout == "sphere-generalist":
        seen = [o for o in SEEN_SPHERES if o in found]
        return tables.generalist_table(results, seen, [o for o in ordered(UNSEEN) if o not in seen])[0]
    if layout == "axis":
        commands = list(dict.fromkeys(c for per in results.values() for cmds in per.values() for c in cmds))
        return tables.axis_table(results, commands)[0]
    render = tables.grasp_table if layout == "grasp" else tables.transfer_table
    return render(results, ordered(GRASP_OBJECTS if layout == "grasp" else TRANSFER_OBJECTS))[0]


def mark_lines(table: dict, results: dict, rows_expected: list[str]) -> list[str]:
    """Each of the table's ``marks`` (``{method: {row: least success}}``) against what landed.

    A Seen / Unseen Avg. is the mean over that group's rows (as the table's Avg. row); until every row of the group
    that the table's units evaluate (``rows_expected``) has landed, it is given as so far, without a verdict.
    """
    from tacbpm.cli.eval import SEEN_SPHERES
    from tacbpm.eval.stats import mean_ci

    lines = []
    for method, marks in (table.get("marks") or {}).items():
        per = results.get(method, {})
        for row, least in marks.items():
            paper, partly = f"the paper's {100 * least:.1f} %", ""
            if row.endswith("Avg."):
                seen = row.startswith("Seen")
                group = [o for o in per if (o in SEEN_SPHERES) == seen]
                expected = [o for o in rows_expected if (o in SEEN_SPHERES) == seen]
                value = mean_ci([per[o]["success"] for o in group])[0] if group else None
                partly = f" over {len(group)} of its {len(expected)} rows so far" if len(group) < len(expected) else ""
            else:
                value = per.get(row, {}).get("success")
            if value is None:
                lines.append(f"- {method} {row}: {paper}; not landed yet")
            elif partly:
                lines.append(f"- {method} {row}: {100 * value:.1f} %{partly} ({paper})")
            else:
                met = "met" if value >= least else "NOT met"
                lines.append(f"- {method} {row}: {100 * value:.1f} % against {paper}: {met}")
    return lines


def tables_text(spec: dict, records: dict[str, dict], pending: dict[Path, bytes] | None = None) -> str:
    """``results/tables.md``: each of the queue's ``tables`` from the landed units' tables, with their sources.

    A table lists its units (``units``: names or ``fnmatch`` patterns) in the order they merge; each landed one's
    ``results/campaign/<unit>/table.csv`` adds its cells, its card and commit are named, and the units not landed
    yet are listed. ``marks`` are the paper's figures the table must reach (issue #40's must-show). ``pending``:
    files a landing is about to write (the unit it lands), read before the repository's.
    """
    from fnmatch import fnmatch

    pending = pending or {}

    def table_csv(name: str) -> str | None:
        path = RECORDS / name / "table.csv"
        data = pending.get(path) or (path.read_bytes() if path.is_file() else None)
        return data.decode() if data is not None else None

    out = ["# The paper's tables from the campaign's landed units",
           "", "Generated by `python tools/campaign.py ledger` from `results/campaign/<unit>/table.csv` "
           "(each unit's own table, made on the card and at the commit named); the layouts are `tacbpm-eval "
           "--table`'s. Regenerated with every landing.", ""]  # fmt: skip
    for table in spec.get("tables", []):
        names = [u["name"] for u in spec["units"] if any(fnmatch(u["name"], p) for p in table["units"])]
        landed_units = [n for n in names if n in records and table_csv(n) is not None]
        out += [f"## {table['name']}: {table['what']}", ""]
        if landed_units:
            labels = {u["name"]: u.get("label") for u in spec["units"]}
            results = merged_results(table["layout"], [(table_csv(n), labels[n]) for n in landed_units])
            out += [render_layout(table["layout"], results).rstrip(), ""]
            out += [f"From {len(landed_units)} of {len(names)} units: " + ", ".join(
                f"{n} ({records[n]['card']}, {records[n]['commit']})" for n in landed_units) + "."]  # fmt: skip
        else:
            results = {}
            out += [f"None of its {len(names)} units has landed yet."]
        waiting = [n for n in names if n not in landed_units]
        out += [f"Not landed yet: {', '.join(waiting)}." if waiting else "Every unit has landed.", ""]
        expected = list(
            dict.fromkeys(o for u in spec["units"] if u["name"] in names for o in u.get("eval_objects", []))
        )
        marks = mark_lines(table, results, expected)
        out += [*(["The paper's marks:", "", *marks, ""] if marks else [])]
    return "\n".join(out).rstrip() + "\n"


def lost(args: argparse.Namespace) -> int:
    spec = load_queue()
    unit = get_unit(spec, args.unit)
    landing = Landing()
    ledger_files(landing, spec, unit_records(spec), attempt={
        "unit": unit["name"], "status": "lost", "card": args.card, "commit": args.commit, "gpu_minutes": args.minutes,
        "headline": args.why, "command": f"python tools/campaign.py run {unit['name']} --commit {args.commit}",
        "started": datetime.now(timezone.utc).isoformat(timespec="seconds"),
    })  # fmt: skip
    landing.commit()
    return 0


def write_ledger() -> None:
    """``results/campaign.md``, ``results/tables.md`` and README's results from ``attempts.jsonl`` and the records."""
    spec = load_queue()
    landing = Landing()
    ledger_files(landing, spec, unit_records(spec))
    landing.commit()


def write_teachers_table() -> None:
    landing = Landing()
    landing.write(TEACHERS_TABLE, teachers_table())
    landing.commit()


def ledger_text(attempts: list[dict], queued: list[dict]) -> str:
    """``results/campaign.md``: one row per attempt, then the units still queued."""
    lines = [
        "# The GPU campaign's ledger",
        "",
        "One row per unit attempted (`cfg/campaign/units.yaml`, `tools/campaign.py`); GPU minutes are the unit's own, "
        "staging excluded.",
        "Generated by `python tools/campaign.py ledger` from `results/campaign/attempts.jsonl`.",
        "",
        "Estimate: the unit's GPU minutes the queue expected when it ran; first step: seconds from the call's start "
        "(staging, imports, kernel loads) to its first training iteration; compiled: Warp modules the kernel cache "
        "missed (`tools/cuda_kernels.py`).",
        "",
        "| unit | status | card | commit | GPU min | estimate | first step [s] | compiled | headline | command |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for a in attempts:
        compiled = a.get("compiled_modules")
        missed = "" if compiled is None else str(len(compiled))
        lines.append(
            f"| {a.get('unit')} | {a.get('status')} | {a.get('card')} | {a.get('commit')} | {a.get('gpu_minutes')} | "
            f"{cell(a.get('estimate_minutes'))} | {cell(a.get('first_step_s'))} | {missed} | {a.get('headline')} | "
            f"`{a.get('command')}` |"
        )
    lines += ["", "Queued: " + (", ".join(f"{u['name']} (~{u['minutes']} min)" for u in queued) or "nothing") + "."]
    return "\n".join(lines) + "\n"


def cell(value: object) -> str:
    """A ledger cell: empty for a figure the attempt does not have."""
    return "" if value is None else str(value)


README_MARKERS = (
    "<!-- campaign results: generated by tools/campaign.py ledger -->",
    "<!-- end of campaign results -->",
)
"""The README's Results section lies between these lines and is rewritten by every landing."""


def readme_results(spec: dict, records: dict[str, dict], queued: list[dict], text: str) -> str | None:
    """README ``text`` with its Results section made of every landed unit's headline, card, commit and minutes.

    ``None`` when the README has no such section.
    """
    start, end = README_MARKERS
    if start not in text or end not in text:
        return None
    rows = [
        f"| {name} | {r['headline']} | {r['card']} | {r['commit']} | {r['gpu_minutes']} |"
        for name, r in ((u["name"], records.get(u["name"])) for u in spec["units"])
        if r is not None
    ]
    body = [
        start,
        "",
        "Each number: one unit of the GPU campaign (`cfg/campaign/units.yaml`), run in one GPU call on the card",
        "named (a resumable unit: its last call) and landed by `python tools/campaign.py land`; every attempt is in",
        "[results/campaign.md](results/campaign.md), the paper's tables in [results/tables.md](results/tables.md),",
        "the teachers' rows in [results/teachers.md](results/teachers.md), the zoo's entries in `zoo/manifest.yaml`.",
        "",
    ]
    if rows:
        body += ["| unit | result | card | commit | GPU min |", "|---|---|---|---|---|", *rows, ""]
    else:
        body += ["No unit has landed yet.", ""]
    if queued:
        head = ", ".join(u["name"] for u in queued[:3]) + (", ..." if len(queued) > 3 else "")
        body += [f"Still queued: {len(queued)} units ({head}; all in results/campaign.md).", "", end]
    else:
        body += ["Still queued: nothing.", "", end]
    before, after = text.split(start, 1)[0], text.split(end, 1)[1]
    return before + "\n".join(body) + after


def queue_lines(spec: dict) -> list[str]:
    """``list``'s lines: per unit whether it landed, its YAML estimate, what it does.

    Between them, the GPU minutes its record measured, or the estimate the landed units of its kind scale the YAML's
    to (:func:`estimates`).
    """
    records = unit_records(spec)
    minutes = estimates(spec, records)
    width = max(len(u["name"]) for u in spec["units"])
    lines = []
    for u in spec["units"]:
        record = records.get(u["name"])
        if record is not None:
            then = f"{record['gpu_minutes']:.1f} measured"
        else:
            then = f"~{minutes[u['name']]:.1f} scaled" if minutes[u["name"]] != u["minutes"] else ""
        status = "landed" if landed(u) else "queued"
        lines.append(f"{status:7s} {u['name']:{width}s} {u['minutes']:4.1f} min est {then:13s}  {u['what']}")
    return lines


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="cmd", required=True)
    sub.add_parser("list", help="every unit and whether it has landed")
    p = sub.add_parser("next", help="the first unit not yet landed (whose inputs have landed and that fits M minutes)")
    p.add_argument("--minutes-left", type=float, default=None, help="GPU minutes the caller has left")
    p = sub.add_parser("run", help="run a unit (on the GPU machine)")
    p.add_argument("unit")
    p.add_argument("--out", default=os.environ.get("OUT", "campaign_out"), help="the call's output folder ($OUT)")
    p.add_argument("--commit", required=True, help="the commit whose tree this is (git is not on the GPU)")
    p.add_argument("--minutes-left", type=float, default=None, help="GPU minutes the caller has left")
    p.add_argument("--seconds", type=float, default=0.0, help="the call's time (default: call_seconds)")
    p.add_argument("--device", default="cuda:0")
    p.add_argument("--work", default="/tmp/campaign", help="run folders (not brought back)")
    p.add_argument(
        "--call-start",
        type=float,
        default=0.0,
        help="when the device call began (date +%%s at its start; default: the unit's start)",
    )
    p = sub.add_parser("land", help="what a unit's call brought back -> zoo/, results/, the ledger")
    p.add_argument("unit")
    p.add_argument("source", help="the folder with unit.json (files_at, or ../shared/campaign[/UNIT])")
    p = sub.add_parser("lost", help="record an attempt that brought nothing back")
    p.add_argument("unit")
    p.add_argument("--card", required=True)
    p.add_argument("--commit", required=True)
    p.add_argument("--minutes", type=float, required=True)
    p.add_argument("--why", required=True)
    sub.add_parser("ledger", help="rewrite results/campaign.md and results/teachers.md")
    args = parser.parse_args()
    try:
        if args.cmd == "list":
            spec = load_queue()
            print("\n".join(queue_lines(spec)))
            print(tree_line(spec, unit_records(spec)))
        elif args.cmd == "next":
            spec = load_queue()
            unit = next_unit(spec, args.minutes_left)
            gate = gate_line(spec)
            if gate is not None:
                print(gate, file=sys.stderr)
            if unit is None:
                within = "" if args.minutes_left is None else f" within {args.minutes_left:g} minutes"
                print(f"no unit to run{within}: every unit has landed, waits for inputs or needs longer")
                return 1
            print(unit["name"])
        elif args.cmd == "ledger":
            write_ledger()
            write_teachers_table()
        else:
            return {"run": run, "land": land, "lost": lost}[args.cmd](args)
    except CampaignError as e:
        print(f"campaign.py: error: {e}", file=sys.stderr)
        return 2
    except OSError as e:  # a file that cannot be written (disk full, a folder in its place) or read
        from tacbpm.files import describe_os_error

        print(f"campaign.py: error: {describe_os_error(e)}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
