"""``indoorloc batch LOGS... --out DIR``: one method over many logs, and a summary table.

LOGS are log directories, or directories holding them (searched below). For every log:
``DIR/<log name>/estimate.csv`` and, with a reference, ``evaluation.json``; then
``DIR/summary.csv``, one row per log (status, error, duration, distance, ATE, RPE, NEES,
final error). A log that fails gets a row saying why and the others go on; the exit status
is 0 unless ``--strict`` and a log failed. A rerun skips logs whose outputs are newer than
the log (``--force`` reruns them). ``indoorloc report --summary DIR`` makes a page of it.
"""

from __future__ import annotations

import math
import sys

from ._cluster import add_cluster_options, cluster_executor


def add_command(sub) -> None:
    p = sub.add_parser("batch", help="run a method over many logs", description=__doc__)
    p.add_argument("logs", nargs="+", metavar="LOGS", help="log directories or their parents")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--method", help="method name (default: the recommended estimator)")
    p.add_argument("--force", action="store_true", help="rerun logs whose outputs are fresh")
    p.add_argument("--strict", action="store_true", help="exit with status 1 if a log failed")
    add_cluster_options(p)
    p.set_defaults(handler=handle)


def handle(args) -> int:
    from ..experiments.batch_logs import run_batch

    with cluster_executor(args) as executor:
        summary = run_batch(
            args.logs, args.out, method=args.method, executor=executor, force=args.force
        )
    for row in summary.itertuples():
        if row.status != "ok":
            print(f"{row.log}: failed: {row.error}")
        elif math.isnan(row.ate_m):
            print(f"{row.log}: ok, {row.distance_m:.3g} m travelled (estimate; no reference)")
        else:
            print(f"{row.log}: ok, ATE {row.ate_m:.3g} m, final error {row.final_error_m:.3g} m")
    failed = int((summary["status"] != "ok").sum())
    print(f"{len(summary) - failed} ok, {failed} failed -> {args.out}/summary.csv", file=sys.stderr)
    return 1 if args.strict and failed else 0
