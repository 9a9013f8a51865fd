"""The campaign's records: ``unit.json`` and the ledger's rows read and checked, and a landing's file set."""

from __future__ import annotations

import hashlib
import json
import math
import tempfile
from pathlib import Path

from tools.campaign.paths import AB_ROWS, LEDGER, RECORDS, ROOT, STATE, TABLES, TEACHERS_TABLE, CampaignError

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


SMOKE_STAGE_FIELDS = {"stage": str, "exit": int, "seconds": NUMBER, "ok": bool, "last_line": str, "figures": dict}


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
    """A tar's files by member name, read through (:func:`tacbpm.runs.unpack`); a bad tar is a landing error."""
    from tacbpm.runs import unpack

    try:
        return unpack(path)
    except ValueError as err:
        raise CampaignError(str(err)) from None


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
    from tools.campaign.kinds import UNIT_KINDS  # the registry imports what imports this module

    teachers = [f"teacher_{o}.pt" for o in unit["objects"]] if unit["kind"] == "teachers" else []
    return [*UNIT_KINDS[unit["kind"]].lands, *teachers]


def read_record(path: Path, unit: dict) -> dict:
    """``unit.json``, checked: its fields, the unit, an NVIDIA card and a commit (a hash) of this repository."""
    from tools import zoo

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


def sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def teacher_rows(path: Path) -> list[dict]:
    """A teachers unit's ``rows.json``, checked: a list of rows, each with its figures and protocol summary."""
    rows = read_json(path)
    if not isinstance(rows, list):
        raise CampaignError(f"{path}: not a list of rows")
    for r in rows:
        fields(path, r, TEACHER_ROW_FIELDS, "a row")
        fields(path, r["summary"], SUMMARY_FIELDS, f"the summary of {r['object']}")
    return rows


def unit_records(spec: dict) -> dict[str, dict]:
    """The record of each landed unit (``results/campaign/<unit>.json``), by unit name."""
    paths = {u["name"]: RECORDS / f"{u['name']}.json" for u in spec["units"]}
    return {name: fields(path, read_json(path), RECORD_FIELDS, "the record") for name, path in paths.items()
            if path.is_file()}  # fmt: skip
