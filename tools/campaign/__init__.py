"""The GPU campaign: the paper's results as a queue of units, each run and landed within one GPU call.

Run from the repository root as ``python -m tools.campaign list|next|run|land|lost|ledger``; how the queue, its
units, their runs and landings work is in docs/campaign.md. The modules, by job: :mod:`~tools.campaign.paths`
(where it reads and writes), :mod:`~tools.campaign.records` (``unit.json``, the ledger's rows, a landing's file
set), :mod:`~tools.campaign.queue` (units, estimates, sizes, ``next``), :mod:`~tools.campaign.running` and
:mod:`~tools.campaign.runners` (a unit on the GPU), :mod:`~tools.campaign.landing` (landing and its checks),
:mod:`~tools.campaign.ledger` (the ledger and the tables), :mod:`~tools.campaign.kinds` (the registry of unit
kinds) and ``__main__`` (the command line). Every public name is importable from here.
"""

# ruff: noqa: F401 (every public name of the modules, importable from the package)
from __future__ import annotations

from tools.campaign.kinds import UNIT_KINDS, UnitKind, zoo_kinds
from tools.campaign.landing import (
    check_policy_identity,
    check_teacher_identity,
    land,
    land_ab,
    land_as_made,
    land_bench,
    land_kernels,
    land_policy,
    land_robustness,
    land_smoke,
    land_table,
    land_teachers,
    manifest_text,
    refuse_replacing_a_base,
    zoo_kind,
)
from tools.campaign.ledger import (
    README_MARKERS,
    cell,
    landed_teachers,
    ledger_files,
    ledger_text,
    lost,
    mark_lines,
    merged_results,
    readme_results,
    render_layout,
    tables_text,
    teachers_table,
    write_ledger,
    write_teachers_table,
)
from tools.campaign.paths import (
    AB_ROWS,
    KERNELS,
    LEDGER,
    MAX_FILES,
    QUEUE,
    RECORDS,
    REPO,
    ROOT,
    STATE,
    TABLES,
    TEACHERS_TABLE,
    CampaignError,
    tracked,
)
from tools.campaign.queue import (
    CALL_MB,
    estimates,
    gate_line,
    get_unit,
    landed,
    landed_mb,
    load_queue,
    missing_inputs,
    next_unit,
    queue_lines,
    scaled,
    size_estimates,
    staging_calls,
    tree_bytes,
    tree_line,
    tree_outlook,
    zoo_file,
)
from tools.campaign.records import (
    AB_ROW_FIELDS,
    ATTEMPT_EXTRAS,
    NUMBER,
    RANGES,
    RECORD_FIELDS,
    SMOKE_STAGE_FIELDS,
    SUMMARY_FIELDS,
    TEACHER_ROW_FIELDS,
    Landing,
    NotFinite,
    check_file,
    fields,
    first_line,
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
from tools.campaign.runners import (
    ab_spec,
    bench_headline,
    call_budget,
    run_ab,
    run_bench,
    run_eval,
    run_policy,
    run_prior,
    run_robustness,
    run_smoke,
    run_teachers,
    smoke_headline,
    split_teachers,
    table_headline,
    teacher_substeps,
    zoo_copy,
)
from tools.campaign.running import (
    CURVE_FIELDS,
    Deadline,
    call_timing,
    curve_point,
    eval_protocol,
    eval_table,
    eval_worlds,
    new_run,
    pack_run,
    pack_state,
    run,
    sh,
    unpack_state,
    warp_cache,
    write_curve,
)
