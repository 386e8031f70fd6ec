"""``indoorloc localize LOGDIR --method NAME --out est.csv``: run one method over a log.

The estimate is written with one row per instant at which a message was used: t, x, y,
theta and the pose covariance (``cov_xx`` ... ``cov_tt``; empty where a method keeps
none). ``--list`` prints the methods.
"""

from __future__ import annotations

import sys
from pathlib import Path


def add_command(sub) -> None:
    p = sub.add_parser("localize", help="run a localization method over a log", description=__doc__)
    p.add_argument("log", nargs="?", help="log directory")
    p.add_argument("--method", help="method name (see --list)")
    p.add_argument("--out", help="estimate CSV to write")
    p.add_argument("--list", action="store_true", help="list the methods")
    p.set_defaults(handler=handle)


def handle(args) -> int:
    from .. import fusion  # imports filterpy and scipy: only when a command localizes
    from ..logs import read_log

    if args.list:
        for name in fusion.method_names():
            print(f"{name:24s} {fusion.base.method_summary(name)}")
        return 0
    given = (("LOGDIR", args.log), ("--method", args.method), ("--out", args.out))
    missing = [flag for flag, value in given if not value]
    if missing:
        raise ValueError(f"missing {', '.join(missing)} (or use --list)")
    log = read_log(args.log)
    est = fusion.make(args.method, log)
    frame = fusion.localize(log, est)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    frame.to_csv(out, index=False, float_format="%.15g")
    print(
        f"{args.method}: {len(frame)} rows -> {out} "
        f"(late messages skipped: {len(est.late)}, non-finite rejected: {len(est.rejected)})",
        file=sys.stderr,
    )
    return 0
