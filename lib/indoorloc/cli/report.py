"""``indoorloc report LOGDIR --out report.html``: one self-contained HTML report on a log.

The log is checked first (the checks of ``indoorloc validate``); then the analysis
notebook runs on it (papermill): trajectories of every applicable estimator, errors
against the reference where there is one, NEES and NIS.
"""

from __future__ import annotations

import sys


def add_command(sub) -> None:
    p = sub.add_parser("report", help="write an HTML report on a log", description=__doc__)
    p.add_argument("log", help="log directory")
    p.add_argument("--out", required=True, help="HTML file to write")
    p.set_defaults(handler=handle)


def handle(args) -> int:
    from ..report import write_report

    out = write_report(args.log, args.out)
    print(f"{args.log}: report -> {out}", file=sys.stderr)
    return 0
