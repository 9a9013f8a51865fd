"""Landing what a unit's call brought back: each kind's checks and files, and the ``land`` command.

A landing reads and checks everything first (each file the unit's kind lands, the record, the zoo's manifest,
the tables it regenerates) into a :class:`~tools.campaign.records.Landing`: the files it will write, with their
contents. Only then are they written, each whole, the attempt (attempts.jsonl) last; a refusal leaves the
repository as it was.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import tempfile
from pathlib import Path

from tools.campaign.ledger import ledger_files, teachers_table
from tools.campaign.paths import AB_ROWS, KERNELS, RECORDS, REPO, ROOT, STATE, TEACHERS_TABLE, CampaignError
from tools.campaign.queue import get_unit, load_queue, tree_line, zoo_file
from tools.campaign.records import (
    AB_ROW_FIELDS,
    SMOKE_STAGE_FIELDS,
    SUMMARY_FIELDS,
    Landing,
    check_file,
    fields,
    read_json,
    read_jsonl,
    read_record,
    read_state,
    sha256,
    shared_files,
    state_iterations,
    tar_files,
    teacher_rows,
    unit_files,
    unit_records,
)


def manifest_text(entries: dict[str, dict]) -> str:
    """``zoo/manifest.yaml`` with ``entries``, once the manifest reads and the zoo's other files match it."""
    from tacbpm.zoo import ZooError, read_manifest, verify_files
    from tools import zoo

    try:
        verify_files(read_manifest(ROOT / "zoo"), ROOT / "zoo", skip=set(entries))
        return zoo.manifest_with(entries, ROOT / "zoo")
    except ZooError as e:
        raise CampaignError(str(e)) from None


def land_ab(unit: dict, src: Path, record: dict, landing: Landing) -> None:
    from tacbpm.config_io import load_yaml
    from tools import ab_teacher

    row = fields(src / "row.json", read_json(src / "row.json"), AB_ROW_FIELDS, "the row")
    fields(src / "row.json", row["summary"], SUMMARY_FIELDS, "the row's summary")
    if row["variant"] != unit["variant"]:
        raise CampaignError(f"{src / 'row.json'} is of variant {row['variant']!r}, not {unit['variant']!r}")
    rows = [r for r in read_jsonl(AB_ROWS) if r.get("variant") != row["variant"]] + [row]
    table = AB_ROWS.parent / "teachers.md"
    variants = load_yaml(REPO / unit.get("variants_file", "cfg/ab/teachers.yaml"))
    with tempfile.TemporaryDirectory() as tmp:  # ab_teacher writes its table to a file
        try:
            ab_teacher.write_table(rows, Path(tmp) / table.name, variants)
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
    from tools import zoo

    data = read_json(src / "bench.json")
    rows = data.get("rows") if isinstance(data, dict) else data
    if not isinstance(rows, list) or not rows or not all(isinstance(r, dict) for r in rows):
        raise CampaignError(f"{src / 'bench.json'}: no rows")
    for r in rows:  # every rate a measured one: positive (NaN and Infinity are refused by read_json)
        bad = [k for k, v in r.items() if k.endswith("_per_s") and v is not None and not (isinstance(v, int | float)
               and v > 0)]  # fmt: skip
        if bad:
            raise CampaignError(f"{src / 'bench.json'}: row of {r.get('worlds')} worlds has {bad} not > 0")
    slug = zoo.card_slug(record["card"])  # the card is checked: its model, never a made-up name
    dest = ROOT / "results" / f"{unit.get('prefix', 'bench')}_{slug}_{record['commit']}.json"
    landing.write(dest, (src / "bench.json").read_bytes())


def land_teachers(unit: dict, src: Path, record: dict, landing: Landing) -> None:
    from tools import zoo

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
            "train_command": f"python -m tools.campaign run {unit['name']} (cfg/campaign/units.yaml)",
            "commit": record["commit"], "card": record["card"], "env_steps": r["env_steps"],
            "train_minutes": round(r["train_min"], 1), "substeps": r["substeps"], "sha256": sha256(files[name]),
            "eval": zoo.eval_entry(s, on=record["card"], command=command),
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
        "train_command": f"python -m tools.campaign run {unit['name']} (cfg/campaign/units.yaml)",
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
    """``names`` (default: all its kind lands) as the run wrote them, in ``results/campaign/<unit>/``."""
    from tools.campaign.kinds import UNIT_KINDS  # the registry imports this module

    for name in names or UNIT_KINDS[unit["kind"]].lands:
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
    from tools import cuda_kernels as kernels

    try:
        arch, _ = kernels.read_archive(path.read_bytes(), str(path))
        dest = RECORDS / "kernels" / f"{arch}.tar.xz"
        before = [dest.read_bytes()] if dest.is_file() else []
        landing.write(dest, kernels.merge(*before, path.read_bytes()))
    except ValueError as err:
        raise CampaignError(str(err)) from None


def land(args: argparse.Namespace) -> int:
    from tools.campaign.kinds import UNIT_KINDS  # the registry imports this module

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
        zoo_dir = (ROOT / "zoo" / zoo_file(unit)).parent if UNIT_KINDS[unit["kind"]].zoo_folder else None
        for name in unit_files(unit):
            check_file(src / name, zoo_dir)
        UNIT_KINDS[unit["kind"]].land(unit, src, record, landing)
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
