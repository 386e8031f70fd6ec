"""``indoorloc calibrate LOGDIR [--write]``: estimate a log's calibration from its own data.

Prints each estimate with its 1-sigma uncertainty and how it was found (the gyro's bias
at rest, its scale against the beacon's heading, the wheels' turn against the gyro's,
their distance scale against the beacon's positions, the beacon's mount), then what
could not be estimated and why. ``--write`` stores the estimates in the log's
``meta.toml``: ``[calibration]``, read by every estimator, a mount the log does not
state, and ``[calibration_estimates]`` with each uncertainty; the rest of the file is
kept.
"""

from __future__ import annotations

import sys
from pathlib import Path


def add_command(sub) -> None:
    p = sub.add_parser("calibrate", help="estimate a log's calibration", description=__doc__)
    p.add_argument("log", help="log directory")
    p.add_argument("--write", action="store_true", help="store the estimates in meta.toml")
    p.add_argument(
        "--no-mount", action="store_true", help="skip the beacon's mount (runs a filter)"
    )
    p.set_defaults(handler=handle)


def handle(args) -> int:
    import tomli_w

    from ..calibration.from_log import calibrate_log
    from ..logs import LogFormatError, read_log

    try:
        log = read_log(args.log)
    except LogFormatError as exc:  # as validate prints them: each problem under the log's path
        for problem in exc.problems:
            print(f"{args.log.rstrip('/')}/{problem}", file=sys.stderr)
        return 2
    result = calibrate_log(log, mount=not args.no_mount)
    for line in result.lines():
        print(line)
    if args.write:
        path = Path(args.log) / "meta.toml"
        path.write_text(tomli_w.dumps(result.to_meta(log.meta)), encoding="utf-8")
        print(f"{path}: [calibration] written", file=sys.stderr)
    return 0
