"""``tacbpm-eval --robustness``: which single perturbation breaks a policy, and at what level.

One policy on one object, evaluated by the attempts protocol under the nominal setting and under each
:data:`PERTURBATIONS` entry at each of its levels, one at a time, every cell from the same seed (common random
numbers: a cell differs from the nominal row by its perturbation, not by other draws). The nominal row is the
plain evaluation's (``tacbpm-eval --checkpoint ... --objects <object>`` gives the same numbers). Writes the table
(Markdown, CSV: success with its 95 % interval, Steps†, drops per cell) and a plot of success against level, one
panel per perturbation.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class Perturbation:
    """One way the world differs from training, at several levels."""

    what: str
    """What it changes, for the table."""
    unit: str
    """Unit of its levels."""
    nominal: float
    """The level of the nominal setting (what the plot puts the nominal row at)."""
    levels: tuple[float, ...]
    """The levels evaluated (each one cell)."""
    apply: Callable[[object, float], None]
    """Sets the level on an env config (in place, after the evaluation setting)."""
    taxels: bool = False
    """Applies to policies that read the taxel grids only (the grids' sensor faults)."""


def _set(section: str, field: str, value: Callable[[float], object]) -> Callable[[object, float], None]:
    def apply(cfg: object, level: float) -> None:
        setattr(getattr(cfg, section), field, value(level))

    return apply


def _steps(level: float) -> tuple[int, int]:
    return int(level), int(level)


def _taxel(field: str, value: Callable[[float], object] = float) -> Callable[[object, float], None]:
    def apply(cfg: object, level: float) -> None:
        setattr(cfg.tactile.taxels, field, value(level))

    return apply


def _lag(cfg: object, level: float) -> None:
    cfg.tactile.taxels.fall_steps, cfg.tactile.taxels.rise_steps = level, level / 3


def _push(cfg: object, level: float) -> None:
    cfg.randomization.push_probability = 0.05
    cfg.randomization.push_velocity = level


PERTURBATIONS: dict[str, Perturbation] = {
    "obs_delay": Perturbation(
        what="joint positions late (randomization.obs_delay)",
        unit="steps",
        nominal=0,
        levels=(1, 2, 4),
        apply=_set("randomization", "obs_delay", _steps),
    ),
    "tactile_delay": Perturbation(
        what="pad readings late (randomization.tactile_delay)",
        unit="steps",
        nominal=0,
        levels=(1, 2, 4),
        apply=_set("randomization", "tactile_delay", _steps),
    ),
    "action_delay": Perturbation(
        what="targets take effect late (randomization.action_delay)",
        unit="steps",
        nominal=0,
        levels=(1, 2, 3),
        apply=_set("randomization", "action_delay", _steps),
    ),
    "pad_dropout": Perturbation(
        what="a pad reads zero, per step and pad (tactile.dropout)",
        unit="probability",
        nominal=0.0,
        levels=(0.1, 0.3, 0.5),
        apply=_set("tactile", "dropout", float),
    ),
    "pad_gain": Perturbation(
        what="pad sensitivity off by up to ± the level, per world and pad (tactile.gain_range)",
        unit="fraction",
        nominal=0.0,
        levels=(0.2, 0.5),
        apply=_set("tactile", "gain_range", lambda e: (1 - e, 1 + e)),
    ),
    "joint_noise": Perturbation(
        what="joint-position noise std (observation.joint_noise)",
        unit="rad",
        nominal=0.0,
        levels=(0.01, 0.03, 0.1),
        apply=_set("observation", "joint_noise", float),
    ),
    "object_mass": Perturbation(
        what="object mass factor (randomization.object_mass)",
        unit="x",
        nominal=1.0,
        levels=(0.5, 2.0, 3.0),
        apply=_set("randomization", "object_mass", lambda f: (f, f)),
    ),
    "object_friction": Perturbation(
        what="object friction factor (randomization.object_friction)",
        unit="x",
        nominal=1.0,
        levels=(0.7, 0.5, 0.3),
        apply=_set("randomization", "object_friction", lambda f: (f, f)),
    ),
    "push": Perturbation(
        what="pushes on the object in 5 % of steps, up to this speed (randomization.push_velocity)",
        unit="m/s",
        nominal=0.0,
        levels=(0.1, 0.2, 0.4),
        apply=_push,
    ),
    "dead_taxels": Perturbation(
        what="share of taxels reading zero, drawn per world at each reset (tactile.taxels.dead_fraction)",
        unit="fraction",
        nominal=0.0,
        levels=(0.1, 0.3),
        apply=_taxel("dead_fraction"),
        taxels=True,
    ),
    "taxel_crosstalk": Perturbation(
        what="share of a taxel's reading leaking to each neighbour (tactile.taxels.crosstalk)",
        unit="share",
        nominal=0.0,
        levels=(0.05, 0.15),
        apply=_taxel("crosstalk"),
        taxels=True,
    ),
    "taxel_lag": Perturbation(
        what="taxel hysteresis: unloading lag time constant, loading at a third of it (tactile.taxels.fall_steps)",
        unit="steps",
        nominal=0.0,
        levels=(1.5, 3.0, 6.0),
        apply=_lag,
        taxels=True,
    ),
    "taxel_saturation": Perturbation(
        what="largest reading of a taxel channel (tactile.taxels.saturation)",
        unit="N",
        nominal=0.0,
        levels=(0.2, 0.05),
        apply=_taxel("saturation"),
        taxels=True,
    ),
}
"""The perturbations evaluated, each alone, by name (``--perturbations`` picks some)."""


def pick(spec: str | None, *, taxels: bool = False) -> list[str]:
    """The perturbations ``spec`` (a comma list, ``None``: all that apply) names, in :data:`PERTURBATIONS`' order.

    The taxel grids' faults apply to a policy that reads the grids (``taxels``) only.

    Raises:
        ValueError: Naming an unknown one and the known ones, or a taxel fault for a policy without grids.
    """
    if not spec:
        return [n for n, p in PERTURBATIONS.items() if taxels or not p.taxels]
    names = [s.strip() for s in spec.split(",") if s.strip()]
    unknown = [n for n in names if n not in PERTURBATIONS]
    if unknown:
        raise ValueError(f"unknown perturbations {unknown}; known: {', '.join(PERTURBATIONS)}")
    gridless = [n for n in names if PERTURBATIONS[n].taxels and not taxels]
    if gridless:
        raise ValueError(f"perturbations {gridless} are the taxel grids' faults; this policy reads no grids")
    return [n for n in PERTURBATIONS if n in names]


def cells(names: list[str]) -> list[tuple[str, float]]:
    """(perturbation, level) of every cell, the nominal one (``("nominal", 0)``) first."""
    return [("nominal", 0.0)] + [(n, level) for n in names for level in PERTURBATIONS[n].levels]


def adjust(name: str, level: float) -> Callable[[object], None] | None:
    """What the cell does to the env config (``None`` for the nominal cell)."""
    if name == "nominal":
        return None
    return lambda cfg: PERTURBATIONS[name].apply(cfg, level)


def _fmt(level: float) -> str:
    return f"{level:g}"


def robustness_table(results: dict) -> tuple[str, str]:
    """(Markdown, CSV) of ``results`` (perturbation -> level string -> protocol summary), finished cells only."""
    nominal = results.get("nominal", {}).get("0")
    lines = [
        "| perturbation | level | success | 95 % CI | vs nominal | Steps† | drop |",
        "|---|---|---|---|---|---|---|",
    ]
    csv = ["perturbation,level,unit,attempts,success,success_ci,success_wilson_low,success_wilson_high,steps,drop"]
    for name, per in results.items():
        unit = PERTURBATIONS[name].unit if name in PERTURBATIONS else ""
        for level, s in per.items():
            delta = "" if nominal is None or name == "nominal" else f"{100 * (s['success'] - nominal['success']):+.1f}"
            shown = "the checkpoint's setting" if name == "nominal" else f"{level} {unit}"
            lines.append(
                f"| {name} | {shown} | {100 * s['success']:.1f}% | ±{100 * s['success_ci']:.1f} | {delta} | "
                f"{s['steps']:.1f} | {100 * s['drop']:.1f}% |"
            )
            csv.append(
                f"{name},{level},{unit},{s['attempts']},{s['success']:.6f},{s['success_ci']:.6f},"
                f"{s['success_wilson_low']:.6f},{s['success_wilson_high']:.6f},{s['steps']:.4f},{s['drop']:.6f}"
            )
    what = [f"- **{n}**: {PERTURBATIONS[n].what}" for n in results if n in PERTURBATIONS]
    return "\n".join([*lines, "", *what]) + "\n", "\n".join(csv) + "\n"


def plot(results: dict, path: Path, title: str) -> Path:
    """Success against level, one panel per perturbation, the nominal row at each panel's nominal level (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [n for n in results if n in PERTURBATIONS]
    nominal = results.get("nominal", {}).get("0")
    cols = min(3, max(1, len(names)))
    rows = max(1, -(-len(names) // cols))
    fig, axes = plt.subplots(rows, cols, figsize=(4 * cols, 3 * rows), squeeze=False)
    for ax in axes.flat[len(names) :]:
        ax.axis("off")
    for ax, name in zip(axes.flat, names, strict=False):
        p = PERTURBATIONS[name]
        points = [(float(level), s) for level, s in results[name].items()]
        if nominal is not None:
            points.append((p.nominal, nominal))
        points.sort(key=lambda x: x[0])
        xs = [x for x, _ in points]
        lo = [100 * s["success_wilson_low"] for _, s in points]
        hi = [100 * s["success_wilson_high"] for _, s in points]
        ax.fill_between(xs, lo, hi, alpha=0.25)
        ax.plot(xs, [100 * s["success"] for _, s in points], marker="o")
        ax.set_title(name, fontsize=10)
        ax.set_xlabel(p.unit)
        ax.set_ylabel("success [%]")
        ax.set_ylim(0, 100)
        ax.grid(alpha=0.3)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
