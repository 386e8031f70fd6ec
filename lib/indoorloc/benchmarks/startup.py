"""Start-up of the command line: ``indoorloc --help`` and ``indoorloc validate`` on a tiny log.

Each is timed as the wall time of a fresh interpreter (what a user waits for), best of a
few runs, and reported beside ``python -c pass`` timed in the same run: the ratio says
how much the package adds to the interpreter's own start, whatever the machine's load.
The target (issue 16): both start in 0.5 s. ``validate`` needs pandas to read the CSVs;
``--help`` needs neither numpy nor pandas, and neither imports filterpy or scipy.stats.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time

from . import register_bench


def _best_wall_s(argv: list[str], repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        tic = time.perf_counter()
        subprocess.run(argv, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        best = min(best, time.perf_counter() - tic)
    return best


def _tiny_log(path: str) -> None:
    """A ten-row log: validate's time is then its start-up, not the reading of data."""
    import numpy as np
    import pandas as pd

    from ..logs import Log, write_log

    t = np.arange(10) * 0.1
    odometry = pd.DataFrame({"t": t, "v": np.full(10, 0.1), "omega": np.zeros(10)})
    meta = {"robot": {"wheel_diameter_m": 0.195, "wheelbase_m": 0.33}}
    write_log(Log(meta, {"odometry": odometry}), path)


@register_bench("startup")
def startup_times(quick: bool = False) -> dict:
    repeats = 2 if quick else 5
    python = _best_wall_s([sys.executable, "-c", "pass"], repeats)
    cli = [sys.executable, "-m", "indoorloc"]
    help_s = _best_wall_s([*cli, "--help"], repeats)
    with tempfile.TemporaryDirectory() as tmp:
        _tiny_log(tmp)
        validate_s = _best_wall_s([*cli, "validate", tmp], repeats)
    return {
        "python_startup_s": python,
        "cli_help_startup_s": help_s,
        "cli_help_startup_ratio": help_s / python,
        "cli_validate_startup_s": validate_s,
        "cli_validate_startup_ratio": validate_s / python,
    }
