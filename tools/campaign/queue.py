"""The queue: its units (``load_queue``), what has landed, estimates of minutes and sizes, and ``next``."""

from __future__ import annotations

import math
import os
import subprocess
from collections.abc import Callable
from pathlib import Path
from statistics import fmean

import yaml

from tools import gpu_smoke
from tools.campaign.paths import QUEUE, RECORDS, ROOT, STATE, CampaignError, tracked
from tools.campaign.records import read_jsonl, unit_records


def load_queue(path: Path | None = None) -> dict:
    """The queue (``cfg/campaign/units.yaml`` or ``$TACBPM_CAMPAIGN``), every unit checked: name, kind, minutes."""
    path = Path(path or os.environ.get("TACBPM_CAMPAIGN") or QUEUE)
    spec = yaml.safe_load(path.read_text())
    names = [u.get("name") for u in spec["units"]]
    dupes = sorted({n for n in names if names.count(n) > 1})
    if dupes:
        raise CampaignError(f"{path}: unit names {dupes} appear twice")
    from tools.campaign.kinds import UNIT_KINDS, zoo_kinds  # the registry imports what imports this module

    earlier: dict[str, dict] = {}
    for unit in spec["units"]:
        if unit.get("kind") not in UNIT_KINDS:
            raise CampaignError(
                f"{path}: unit {unit.get('name')!r} has kind {unit.get('kind')!r}; known: {list(UNIT_KINDS)}"
            )
        if not isinstance(unit.get("minutes"), int | float) or unit["minutes"] <= 0:
            raise CampaignError(f"{path}: unit {unit['name']!r} needs minutes > 0 (its GPU estimate)")
        later = [n for n in unit.get("inputs", []) if n not in earlier]
        if later:
            raise CampaignError(f"{path}: unit {unit['name']!r} reads {later}, no unit before it in the queue")
        inputs = [earlier[n] for n in unit.get("inputs", [])]
        stages = unit.get("stages")
        if unit["kind"] == "smoke" and stages is not None:
            known = [s.name for s in gpu_smoke.STAGES]
            if not isinstance(stages, list) or not set(stages) <= set(known):
                raise CampaignError(f"{path}: smoke unit {unit['name']!r} has stages {stages!r}; a list of {known}")
        if unit["kind"] == "eval" and (
            len(inputs) != 1 or inputs[0]["kind"] not in zoo_kinds() or not unit.get("method")
        ):
            raise CampaignError(
                f"{path}: eval unit {unit['name']!r} needs a method and one input, a unit of kind {zoo_kinds()}"
            )
        if unit["kind"] == "robustness" and (
            len(inputs) != 1 or inputs[0]["kind"] not in zoo_kinds() or len(unit.get("eval_objects", [])) != 1
        ):
            raise CampaignError(
                f"{path}: robustness unit {unit['name']!r} needs one input, a unit of kind {zoo_kinds()}, and "
                "one eval_objects entry"
            )
        earlier[unit["name"]] = unit
    return spec


def get_unit(spec: dict, name: str) -> dict:
    for unit in spec["units"]:
        if unit["name"] == name:
            return unit
    raise CampaignError(f"no unit {name!r} in {QUEUE.name}; the queue: {[u['name'] for u in spec['units']]}")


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
    from tools.campaign.kinds import zoo_kinds

    now = tree_bytes() / 1e6
    sizes = size_estimates(spec, records)
    queued = [u for u in spec["units"] if u["name"] not in records]
    held = [RECORDS / u["name"] / STATE for u in queued]  # a partial unit's state and policy so far: its estimate
    held += [ROOT / "zoo" / zoo_file(u) for u in queued if u["kind"] in zoo_kinds()]  # stands for them at the end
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


def zoo_file(unit: dict) -> str:
    """The file a prior, downstream or teacher unit lands, relative to zoo/ (``priors/<unit>.pt``)."""
    from tools.campaign.kinds import UNIT_KINDS

    return f"{UNIT_KINDS[unit['kind']].zoo_folder}/{unit['name']}.pt"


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
