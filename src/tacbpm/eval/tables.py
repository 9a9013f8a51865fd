"""The paper's table layouts as Markdown and CSV.

- :func:`object_table`: one policy, one row per object (success, Wilson interval, Steps†, drop, progress).
- :func:`consecutive_table`: one policy under the consecutive-goals protocol (goals in a row at 0.1 rad, cap 50;
  the share of episodes with a goal).
- :func:`generalist_table`: Table II — methods as column pairs (Succ., Steps†), seen rows, Seen Avg.,
  unseen rows, Unseen Avg.; Avg. rows are means over objects with 1.96·s/√n.
- :func:`transfer_table`: Table III — methods as rows, objects (and Multi) as column pairs.
- :func:`axis_table`: Table IV — objects as rows, methods as columns of mean signed angle.
- :func:`grasp_table`: Table V — tools as rows, methods as (Succ., Pos. err., Rot. err.) column triples.

The best entry of each row (highest success, fewest steps) is bold. :func:`read_results` reads a layout's CSV
back into the ``results`` it was made from, so tables of separate runs merge into one (``tools/campaign.py``).
"""

from __future__ import annotations

import csv
import io
from collections.abc import Callable
from pathlib import Path

from tacbpm.eval.stats import mean_ci


def fmt_rate(value: float, ci: float) -> str:
    """``24.50±2.67%``."""
    return f"{100 * value:.2f}±{100 * ci:.2f}%"


def fmt_mean(value: float, ci: float) -> str:
    """``79.40±2.27``."""
    return f"{value:.2f}±{ci:.2f}"


def _markdown(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "| " + " | ".join("---" for _ in header) + " |"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def _csv(header: list[str], rows: list[list[object]]) -> str:
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(header)
    writer.writerows(rows)
    return out.getvalue()


def _bold_best(cells: list[str], values: list[float], *, higher: bool) -> list[str]:
    valid = [v for v in values if v == v]
    if not valid:
        return cells
    best = max(valid) if higher else min(valid)
    return [f"**{c}**" if v == best else c for c, v in zip(cells, values, strict=True)]


def _per_object_table(
    summaries: dict[str, dict], header: list[str], keys: list[str], cells: Callable[[dict], list[str]]
) -> tuple[str, str]:
    """(Markdown, CSV) of one policy, one row per object of ``summaries`` (object -> protocol summary).

    A row is the object, then ``cells(summary)`` in Markdown and the summary's ``keys`` in the CSV (columns
    ``object, *keys``).
    """
    md_rows = [[obj, *cells(s)] for obj, s in summaries.items()]
    csv_rows = [[obj, *(s[k] for k in keys)] for obj, s in summaries.items()]
    return _markdown(header, md_rows), _csv(["object", *keys], csv_rows)


def object_table(summaries: dict[str, dict]) -> tuple[str, str]:
    """(Markdown, CSV) of one policy on several objects; ``summaries`` maps object -> protocol summary."""
    header = ["Object", "Attempts", "Succ.", "Wilson 95%", "Steps†", "Drop", "Rot. progress"]
    keys = [
        "attempts",
        "success",
        "success_ci",
        "success_wilson_low",
        "success_wilson_high",
        "steps",
        "steps_ci",
        "drop",
        "drop_ci",
        "rotation_progress",
        "rotation_progress_ci",
    ]
    return _per_object_table(summaries, header, keys, _object_cells)


def _object_cells(s: dict) -> list[str]:
    return [
        str(s["attempts"]),
        fmt_rate(s["success"], s["success_ci"]),
        f"[{100 * s['success_wilson_low']:.2f}, {100 * s['success_wilson_high']:.2f}]%",
        fmt_mean(s["steps"], s["steps_ci"]),
        fmt_rate(s["drop"], s["drop_ci"]),
        fmt_mean(s["rotation_progress"], s["rotation_progress_ci"]),
    ]


def consecutive_table(summaries: dict[str, dict]) -> tuple[str, str]:
    """(Markdown, CSV) of one policy under the consecutive-goals protocol, one row per object.

    Consecutive goals (mean ±1.96·s/√n, median, 10th–90th percentile, share at the cap), Isaac Lab's rate
    (episodes with at least one goal) and how episodes ended; the CSV also lists every episode's count.
    """
    header = ["Object", "Episodes", "Consecutive goals", "Median", "p10–p90", "At cap", "≥1 goal", "Drop"]
    keys = [
        "episodes",
        "consecutive",
        "consecutive_ci",
        "goals_median",
        "goals_p10",
        "goals_p90",
        "at_cap",
        "cap",
        "any_goal",
        "any_goal_ci",
        "end_drop",
        "end_goal_timeout",
        "goals",
    ]
    return _per_object_table(summaries, header, keys, _consecutive_cells)


def _consecutive_cells(s: dict) -> list[str]:
    return [
        str(s["episodes"]),
        fmt_mean(s["consecutive"], s["consecutive_ci"]),
        f"{s['goals_median']:g}",
        f"{s['goals_p10']:g}–{s['goals_p90']:g}",
        f"{100 * s['at_cap']:.1f}% (of {s['cap']})",
        fmt_rate(s["any_goal"], s["any_goal_ci"]),
        f"{100 * s['end_drop']:.1f}%",
    ]


def _avg_row(label: str, methods: list[str], results: dict, objects: list[str]) -> tuple[list[str], list]:
    cells, raw = [f"**{label}**"], [label]
    succ_vals, step_vals = [], []
    for m in methods:
        succ = [results[m][o]["success"] for o in objects if o in results[m]]
        steps = [results[m][o]["steps"] for o in objects if o in results[m]]
        s_mean, s_ci = mean_ci([100 * v for v in succ])
        t_mean, t_ci = mean_ci(steps)
        cells += [f"{s_mean:.2f}±{s_ci:.2f}%", fmt_mean(t_mean, t_ci)]
        raw += [s_mean / 100, s_ci / 100, t_mean, t_ci]
        succ_vals.append(s_mean)
        step_vals.append(t_mean)
    return _mark_pairs(cells, succ_vals, step_vals), raw


def _mark_pairs(cells: list[str], succ: list[float], steps: list[float]) -> list[str]:
    """Bold the best success and the best Steps† among the method column pairs of one row."""
    s_cells = _bold_best(cells[1::2], succ, higher=True)
    t_cells = _bold_best(cells[2::2], steps, higher=False)
    out = [cells[0]]
    for s, t in zip(s_cells, t_cells, strict=True):
        out += [s, t]
    return out


def generalist_table(results: dict[str, dict[str, dict]], seen: list[str], unseen: list[str]) -> tuple[str, str]:
    """Table II layout: ``results`` maps method -> object -> protocol summary."""
    methods = list(results)
    header = ["Case"] + [f"{m} {c}" for m in methods for c in ("Succ. ↑", "Steps† ↓")]
    csv_header = ["case"] + [f"{m}_{c}" for m in methods for c in ("success", "success_ci", "steps", "steps_ci")]
    md_rows, csv_rows = [], []
    for group, label in ((seen, "Seen Avg."), (unseen, "Unseen Avg.")):
        for obj in group:
            cells, raw, succ, steps = [obj], [obj], [], []
            for m in methods:
                s = results[m].get(obj)
                if s is None:
                    cells += ["–", "–"]
                    raw += [None] * 4
                    succ.append(float("nan"))
                    steps.append(float("nan"))
                    continue
                cells += [fmt_rate(s["success"], s["success_ci"]), fmt_mean(s["steps"], s["steps_ci"])]
                raw += [s["success"], s["success_ci"], s["steps"], s["steps_ci"]]
                succ.append(s["success"])
                steps.append(s["steps"])
            md_rows.append(_mark_pairs(cells, succ, steps))
            csv_rows.append(raw)
        if group:
            cells, raw = _avg_row(label, methods, results, group)
            md_rows.append(cells)
            csv_rows.append(raw)
    return _markdown(header, md_rows), _csv(csv_header, csv_rows)


def transfer_table(results: dict[str, dict[str, dict]], objects: list[str]) -> tuple[str, str]:
    """Table III layout: methods as rows, ``objects`` (e.g. block_03 … Multi) as Succ./Steps column pairs."""
    header = ["Method"] + [f"{o} {c}" for o in objects for c in ("Succ. ↑", "Steps ↓")]
    csv_header = ["method"] + [f"{o}_{c}" for o in objects for c in ("success", "success_ci", "steps", "steps_ci")]
    best_s = {o: max((r[o]["success"] for r in results.values() if o in r), default=None) for o in objects}
    best_t = {o: min((r[o]["steps"] for r in results.values() if o in r), default=None) for o in objects}
    md_rows, csv_rows = [], []
    for method, per_obj in results.items():
        cells, raw = [method], [method]
        for o in objects:
            s = per_obj.get(o)
            if s is None:
                cells += ["–", "–"]
                raw += [None] * 4
                continue
            succ, steps = fmt_rate(s["success"], s["success_ci"]), fmt_mean(s["steps"], s["steps_ci"])
            cells += [
                f"**{succ}**" if s["success"] == best_s[o] else succ,
                f"**{steps}**" if s["steps"] == best_t[o] else steps,
            ]
            raw += [s["success"], s["success_ci"], s["steps"], s["steps_ci"]]
        md_rows.append(cells)
        csv_rows.append(raw)
    return _markdown(header, md_rows), _csv(csv_header, csv_rows)


AXIS_FIELDS = (
    "attempts",
    "signed_angle",
    "signed_angle_ci",
    "total_angle",
    "perp_angle",
    "drop",
    "success",
    "success_ci",
)
"""The figures of an (object, command) row of the axis table's CSV, after method, object and command."""


def axis_table(results: dict[str, dict[str, dict[str, dict]]], commands: list[str]) -> tuple[str, str]:
    """Table IV layout: objects as rows, methods as columns.

    Cells are the macro-average signed angle [deg] over the six commands (± 1.96·s/√6 over the
    per-command means); the CSV also has every (object, command) row.
    """
    methods = list(results)
    objects = list(dict.fromkeys(o for m in methods for o in results[m]))
    header = ["Object", *methods]
    md_rows = []
    for obj in objects:
        cells, values = [obj], []
        for m in methods:
            per_cmd = results[m].get(obj, {})
            mean, ci = mean_ci([per_cmd[c]["signed_angle"] for c in commands if c in per_cmd])
            cells.append(fmt_mean(mean, ci) if per_cmd else "–")
            values.append(mean if per_cmd else float("nan"))
        md_rows.append([cells[0], *_bold_best(cells[1:], values, higher=True)])
    csv_header = ["method", "object", "command", *AXIS_FIELDS]
    csv_rows = [
        [m, o, c, *(r[k] for k in AXIS_FIELDS)]
        for m in methods
        for o, per in results[m].items()
        for c, r in per.items()
    ]
    return _markdown(header, md_rows), _csv(csv_header, csv_rows)


def grasp_table(results: dict[str, dict[str, dict]], objects: list[str]) -> tuple[str, str]:
    """Table V layout: ``objects`` as rows; per method success [%], position error [cm], rotation error [deg]."""
    methods = list(results)
    metrics = (
        ("success", "Succ. ↑", True),
        ("pos_err_cm", "Pos. err. [cm] ↓", False),
        ("rot_err_deg", "Rot. err. [deg] ↓", False),
    )
    header = ["Object"] + [f"{m} {label}" for m in methods for _, label, _ in metrics]
    csv_header = ["object"] + [f"{m}_{k}{suffix}" for m in methods for k, _, _ in metrics for suffix in ("", "_ci")]
    md_rows, csv_rows = [], []
    for obj in objects:
        cells, raw = [obj], [obj]
        per_metric: dict[str, tuple[list[str], list[float]]] = {k: ([], []) for k, _, _ in metrics}
        for m in methods:
            r = results[m].get(obj)
            for key, _, _ in metrics:
                if r is None:
                    per_metric[key][0].append("–")
                    per_metric[key][1].append(float("nan"))
                    raw += [None, None]
                    continue
                text = fmt_rate(r[key], r[f"{key}_ci"]) if key == "success" else fmt_mean(r[key], r[f"{key}_ci"])
                per_metric[key][0].append(text)
                per_metric[key][1].append(r[key])
                raw += [r[key], r[f"{key}_ci"]]
        bolded = {k: _bold_best(c, v, higher=h) for (k, _, h), (c, v) in zip(metrics, per_metric.values(), strict=True)}
        for i in range(len(methods)):
            cells += [bolded[k][i] for k, _, _ in metrics]
        md_rows.append(cells)
        csv_rows.append(raw)
    return _markdown(header, md_rows), _csv(csv_header, csv_rows)


LAYOUTS = ("sphere-generalist", "transfer", "axis", "grasp")
"""The paper's table layouts, by ``tacbpm-eval --table`` name (Tables II, III, IV and V)."""


def read_results(layout: str, csv_text: str) -> dict:
    """The ``results`` a layout's CSV was rendered from (its Avg. rows left out: they are recomputed).

    ``sphere-generalist``, ``transfer``, ``grasp``: method -> object -> figures; ``axis``: method -> object ->
    command -> figures. A cell left empty (a method without that object) is left out.

    Raises:
        ValueError: For another layout, or a CSV that is not of ``layout``.
    """
    reader = csv.DictReader(io.StringIO(csv_text))
    rows, header = list(reader), reader.fieldnames or []
    first = {"sphere-generalist": "case", "transfer": "method", "axis": "method", "grasp": "object"}.get(layout)
    if first is None:
        raise ValueError(f"no table layout {layout!r}; known: {', '.join(LAYOUTS)}")
    if not header or header[0] != first or (layout == "axis") != ("command" in header):
        raise ValueError(f"not a {layout} table's CSV (its first column is not {first!r})")
    results: dict = {}
    if layout == "axis":
        for r in rows:
            figures = {k: float(r[k]) for k in AXIS_FIELDS}
            results.setdefault(r["method"], {}).setdefault(r["object"], {})[r["command"]] = figures
        return results
    keys = ("success", "success_ci", "steps", "steps_ci")
    if layout == "grasp":
        keys = ("success", "success_ci", "pos_err_cm", "pos_err_cm_ci", "rot_err_deg", "rot_err_deg_ci")
    for r in rows:
        if layout == "transfer":  # a row per method, objects as column groups
            objects = [c[: -len("_success")] for c in r if c.endswith("_success")]
            for obj in objects:
                if r[f"{obj}_success"] not in ("", None):
                    results.setdefault(r["method"], {})[obj] = {k: float(r[f"{obj}_{k}"]) for k in keys}
            continue
        label = r[first]
        if label.endswith("Avg."):
            continue
        methods = [c[: -len("_success")] for c in r if c.endswith("_success")]
        for m in methods:
            if r[f"{m}_success"] not in ("", None):
                results.setdefault(m, {})[label] = {k: float(r[f"{m}_{k}"]) for k in keys}
    return results


def mark_partial(csv_text: str, why: str) -> str:
    """A table's CSV with a last column ``partial`` saying ``why`` on every row (a full table has no such column).

    Readers that take columns by name (``csv.DictReader``, pandas) read the rows as before.
    """
    rows = list(csv.reader(io.StringIO(csv_text)))
    return _csv([*rows[0], "partial"], [[*r, why] for r in rows[1:]])


def complete_table(out_dir: str | Path, name: str) -> Path | None:
    """``<out_dir>/<name>.csv`` if it is there and complete (a partial table's CSV has a last ``partial`` column)."""
    path = Path(out_dir) / f"{name}.csv"
    if not path.is_file():
        return None
    with open(path, newline="") as f:
        header = next(csv.reader(f), [])
    return None if "partial" in header else path


def write_table(
    out_dir: str | Path, name: str, markdown: str, csv_text: str, *, title: str = "", note: str = ""
) -> tuple[Path, Path]:
    """Write ``<out_dir>/<name>.md`` and ``.csv`` (each whole or not at all: :func:`tacbpm.files.atomic_write`)."""
    from tacbpm.files import atomic_write

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    md = (f"# {title}\n\n" if title else "") + markdown + (f"\n{note}\n" if note else "")
    atomic_write(out / f"{name}.md", md)
    atomic_write(out / f"{name}.csv", csv_text)
    return out / f"{name}.md", out / f"{name}.csv"
