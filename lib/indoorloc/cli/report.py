"""``indoorloc report LOGDIR --out report.html``: one self-contained HTML report on a log.

The log is checked first (the checks of ``indoorloc validate``); then the analysis
notebook runs on it (papermill): trajectories of every applicable estimator, errors
against the reference where there is one, NEES and NIS.

``indoorloc report --summary DIR [--out page.html]``: a page on a batch instead
(``indoorloc batch ... --out DIR``): its table, error and NEES per log, the failed logs
and why (default ``DIR/summary.html``).
"""

from __future__ import annotations

import sys


def add_command(sub) -> None:
    p = sub.add_parser("report", help="write an HTML report on a log", description=__doc__)
    p.add_argument("log", nargs="?", help="log directory")
    p.add_argument("--summary", metavar="DIR", help="a batch's output directory instead of a log")
    p.add_argument("--out", help="HTML file to write (required for a log)")
    p.set_defaults(handler=handle)


def handle(args) -> int:
    if args.summary:
        from ..report import write_summary_report

        if args.log:
            raise ValueError("give a log directory or --summary DIR, not both")
        out = write_summary_report(args.summary, args.out)
        print(f"{args.summary}: batch summary -> {out}", file=sys.stderr)
        return 0
    if not args.log or not args.out:
        raise ValueError("give LOGDIR and --out FILE (or --summary DIR)")
    from ..reports import write_report  # not ..report: the kernel imports the analysis

    out = write_report(args.log, args.out)
    print(f"{args.log}: report -> {out}", file=sys.stderr)
    return 0
