"""Wall time of ``indoorloc report`` on a 20-minute log, beside ``indoorloc localize``.

The log is the one of the ``localize`` benchmark (:mod:`~indoorloc.benchmarks.localize`:
wheel speeds at 50 Hz, laser sightings at 5 Hz, about 70k messages), written to a
directory. Both commands run as a user runs them, in a fresh interpreter: ``report``
executes the analysis notebook (every applicable estimator, the smoother, the
figures) and writes the HTML page; ``localize`` runs the default estimator and writes
its estimate CSV. The ratio says how many default runs a report costs, whatever the
machine's load; the target (issue 16) is a report in 60 s. ``report_cpu_s`` is the CPU
time (user and system) of the report and every process it waited for, its notebook's
kernel included: beside the wall time, it says whether a change made less work or only
spread it over more cores.
"""

from __future__ import annotations

import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from ..experiments.consistent_filter import held_out_log
from ..logs import write_log
from . import register_bench


def _cpu_children_s() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _wall_cpu_s(argv: list[str]) -> tuple[float, float]:
    """Wall time of ``argv`` and the CPU time of it and the processes it waited for."""
    cpu, tic = _cpu_children_s(), time.perf_counter()
    subprocess.run(argv, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - tic, _cpu_children_s() - cpu


@register_bench("report")
def report_time(quick: bool = False) -> dict:
    cli = [sys.executable, "-m", "indoorloc"]
    with tempfile.TemporaryDirectory() as tmp:
        log_dir = Path(tmp) / "log"
        write_log(held_out_log(0, duration_s=120.0 if quick else 1200.0), log_dir)
        localize_s, _ = _wall_cpu_s([*cli, "localize", str(log_dir), "--out", f"{tmp}/est.csv"])
        report_s, cpu_s = _wall_cpu_s([*cli, "report", str(log_dir), "--out", f"{tmp}/report.html"])
    return {
        "report_s": report_s,
        "report_cpu_s": cpu_s,
        "report_localize_s": localize_s,
        "report_over_localize": report_s / localize_s,
    }
