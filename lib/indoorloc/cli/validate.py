"""``indoorloc validate DIR``: check a log; one line per problem, non-zero exit if any.

Warnings (an unknown key under ``[sensors.*]``, a sensor whose stream the log lacks) are
printed too, and do not fail the check.
"""

from __future__ import annotations

import sys


def add_command(sub) -> None:
    p = sub.add_parser("validate", help="check a log directory", description=__doc__)
    p.add_argument("log", help="log directory")
    p.set_defaults(handler=handle)


def handle(args) -> int:
    from ..logs.io import check_log

    log, problems = check_log(args.log)
    for problem in problems:
        print(f"{args.log.rstrip('/')}/{problem}", file=sys.stderr)
    if any(not p.warning for p in problems):
        return 1
    rows = ", ".join(f"{name} {len(frame)}" for name, frame in log.streams.items())
    print(f"{args.log}: ok ({rows})")
    return 0
