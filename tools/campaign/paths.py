"""Where the campaign reads and writes: the code's repository, the one units land in, the records' paths."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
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

KERNELS = "kernels.tar.xz"
"""The Warp modules a GPU call compiled (``cuda_kernels.harvest``), beside its ``unit.json`` when there is room;
``land`` merges them into ``results/campaign/kernels/`` for the next lease's kernel cache, whatever the status."""


class CampaignError(Exception):
    """A unit that cannot run or land as asked; main() prints it as one line and exits 2."""


def tracked(path: Path) -> bool:
    """Whether ``path`` is committed (in git's index) in this repository."""
    rel = path.resolve().relative_to(ROOT.resolve())
    result = subprocess.run(["git", "ls-files", "--error-unmatch", str(rel)], cwd=ROOT, capture_output=True)
    return result.returncode == 0
