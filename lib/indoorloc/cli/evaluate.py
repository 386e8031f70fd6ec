"""``indoorloc evaluate LOGDIR --estimate est.csv``: errors against the log's ground truth.

ATE RMSE, final and maximum position error, distance travelled, error as a percentage of
the distance (thesis Eq. 27: final and mean), heading RMSE, and the mean NEES where the
estimate has a covariance (see :mod:`indoorloc.evaluation`).
"""

from __future__ import annotations

import json
from pathlib import Path


def add_command(sub) -> None:
    p = sub.add_parser(
        "evaluate", help="score an estimate against ground truth", description=__doc__
    )
    p.add_argument("log", help="log directory (with ground_truth.csv)")
    p.add_argument("--estimate", required=True, help="estimate CSV from `indoorloc localize`")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(handler=handle)


def handle(args) -> int:
    import pandas as pd

    from ..evaluation import evaluate, json_safe
    from ..logs import read_log

    log = read_log(args.log)
    if log.ground_truth is None:
        raise ValueError(f"{args.log}: no ground_truth.csv to evaluate against")
    path = Path(args.estimate)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such estimate file")
    try:
        estimate = pd.read_csv(path)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: not a readable CSV ({exc})") from None
    try:
        result = json_safe(evaluate(log.ground_truth, estimate))
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None
    if args.json:
        print(json.dumps(result))
    else:
        pct = result["error_pct_of_distance"]
        for key, value in result.items():
            if key != "error_pct_of_distance":
                print(f"{key:24s} {value}")
        print(f"{'error_pct_final':24s} {pct['final']}")
        print(f"{'error_pct_mean':24s} {pct['mean']}")
    return 0
