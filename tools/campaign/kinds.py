"""The registry of unit kinds: what each runs on the GPU, the files it lands, its landing and its zoo folder.

A new kind is one entry of :data:`UNIT_KINDS`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from tools.campaign import landing, runners
from tools.campaign.records import Landing


@dataclass(frozen=True)
class UnitKind:
    """One kind of unit (``kind:`` in the queue)."""

    run: Callable[[dict, Path, dict], dict]
    """Runs a unit on the GPU machine: ``run(unit, out, ctx)`` writes its files to ``out``, returns its record's
    ``headline`` and ``result`` (and ``status``, for a partial run)."""
    lands: tuple[str, ...]
    """The files its ``run`` writes beside ``unit.json`` and its landing reads."""
    land: Callable[[dict, Path, dict, Landing], None]
    """Reads and checks a unit's files, and gives the Landing what they make: ``land(unit, src, record, landing)``."""
    zoo_folder: str | None = None
    """The zoo folder of a kind that lands one file there (``zoo/<folder>/<unit>.pt``)."""


UNIT_KINDS = {
    "ab": UnitKind(runners.run_ab, ("row.json", "curve.csv", "run.tar"), landing.land_ab),
    "bench": UnitKind(runners.run_bench, ("bench.json",), landing.land_bench),
    # and teacher_<object>.pt of each of the unit's objects
    "teachers": UnitKind(runners.run_teachers, ("rows.json", "curve.csv", "run.tar"), landing.land_teachers),
    "prior": UnitKind(
        runners.run_prior, ("prior.pt", "table.md", "table.csv", "run.tar"), landing.land_policy, "priors"
    ),
    "downstream": UnitKind(
        runners.run_policy, ("policy.pt", "table.md", "table.csv", "run.tar"), landing.land_policy, "downstream"
    ),
    "teacher": UnitKind(
        runners.run_policy, ("policy.pt", "table.md", "table.csv", "run.tar"), landing.land_policy, "teachers"
    ),
    "eval": UnitKind(runners.run_eval, ("table.md", "table.csv"), landing.land_table),
    "robustness": UnitKind(
        runners.run_robustness, ("robustness.md", "robustness.csv", "robustness.png"), landing.land_robustness
    ),
    "smoke": UnitKind(runners.run_smoke, ("smoke.json", "smoke.md"), landing.land_smoke),
}
"""Each kind of unit, by the name the queue gives it."""


def zoo_kinds() -> list[str]:
    """The kinds that land one file in the zoo (a prior, a downstream policy, a teacher)."""
    return [name for name, kind in UNIT_KINDS.items() if kind.zoo_folder]
