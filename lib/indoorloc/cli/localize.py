"""``indoorloc localize LOGDIR --out est.csv [--method NAME] [--param KEY=VALUE ...]``.

Without ``--method`` the recommended estimator runs (``indoorloc.fusion.DEFAULT_METHOD``):
the EKF with the state blocks the log's streams support, calibrated from the log where
its ``[calibration]`` is silent, its health watched by the NIS of every stream.

The estimate is written with one row per instant at which a message was used: t, x, y,
theta and the pose covariance (``cov_xx`` ... ``cov_tt``; empty where a method keeps
none); the recommended estimator adds ``health`` (``ok``, ``inflated``: its covariance
was inflated because the innovations outgrew it; ``reset``: the pose restarted from a
fix). ``--param KEY=VALUE`` (repeatable) overrides a field of the method's settings
(``--param fix_var_factor=8``, ``--param health.window_n=40``). ``--list`` prints the
methods.
"""

from __future__ import annotations

import sys
from pathlib import Path


def add_command(sub) -> None:
    p = sub.add_parser("localize", help="run a localization method over a log", description=__doc__)
    p.add_argument("log", nargs="?", help="log directory")
    p.add_argument("--method", help="method name (see --list; default: the recommended estimator)")
    p.add_argument("--out", help="estimate CSV to write")
    p.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override one of the method's settings (repeatable)",
    )
    p.add_argument("--list", action="store_true", help="list the methods")
    p.set_defaults(handler=handle)


def _check_streams(method: str, log) -> None:
    from ..report import MOTION, NEEDS

    if not any(s in log.streams for s in MOTION):
        raise ValueError(f"{method} needs a motion stream (wheels or odometry); the log has none")
    missing = [s for s in NEEDS.get(method, ()) if s not in log.streams]
    if missing:
        raise ValueError(f"{method} needs the {missing[0]} stream; the log has none")


def handle(args) -> int:
    from .. import fusion  # imports filterpy and scipy: only when a command localizes
    from ..logs import read_log, write_csv

    if args.list:
        for name in fusion.method_names():
            mark = " (default)" if name == fusion.DEFAULT_METHOD else ""
            print(f"{name:24s} {fusion.base.method_summary(name)}{mark}")
        return 0
    given = (("LOGDIR", args.log), ("--out", args.out))
    missing = [flag for flag, value in given if not value]
    if missing:
        raise ValueError(f"missing {', '.join(missing)} (or use --list)")
    method = args.method or fusion.DEFAULT_METHOD
    log = read_log(args.log)
    _check_streams(method, log)
    est = fusion.make(method, log)
    if args.param:
        from ..fusion.params import override

        est = fusion.make(method, log, params=override(getattr(est, "params", None), args.param))
    frame = fusion.localize(log, est)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_csv(frame, out)
    print(
        f"{method}: {len(frame)} rows -> {out} "
        f"(late messages skipped: {len(est.late)}, non-finite rejected: {len(est.rejected)})",
        file=sys.stderr,
    )
    if hasattr(est, "describe"):
        from ..fusion.recommended import summary_lines

        print("\n".join(f"  {line}" for line in summary_lines(est.describe())), file=sys.stderr)
    return 0
