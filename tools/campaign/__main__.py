"""The campaign's command line: ``python -m tools.campaign list|next|run|land|lost|ledger`` (docs/campaign.md)."""

from __future__ import annotations

import argparse
import os
import sys

import tools.campaign
from tools.campaign.landing import land
from tools.campaign.ledger import lost, write_ledger, write_teachers_table
from tools.campaign.paths import CampaignError
from tools.campaign.queue import gate_line, load_queue, next_unit, queue_lines, tree_line
from tools.campaign.records import unit_records
from tools.campaign.running import run

PROG = "python -m tools.campaign"
"""How the tool is run (from the repository root), as its usage and its one-line refusals name it."""


def main() -> int:
    parser = argparse.ArgumentParser(prog=PROG, description=tools.campaign.__doc__.splitlines()[0])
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
        print(f"{PROG}: error: {e}", file=sys.stderr)
        return 2
    except OSError as e:  # a file that cannot be written (disk full, a folder in its place) or read
        from tacbpm.files import describe_os_error

        print(f"{PROG}: error: {describe_os_error(e)}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
