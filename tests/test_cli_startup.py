"""The command line starts without the numerical stack it does not need.

What start-up costs is a benchmark (``indoorloc bench --only startup``); what is tested
here is the behaviour behind it: which modules a fresh interpreter has loaded.
"""

from __future__ import annotations

import json
import subprocess
import sys

HEAVY = ("filterpy", "scipy", "pandas", "numpy", "matplotlib")


def _loaded_after(code: str) -> set[str]:
    probe = (
        f"import sys\n{code}\n"
        f"print(__import__('json').dumps(sorted({{m.split('.')[0] for m in sys.modules}})))"
    )
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    return set(json.loads(out.stdout.splitlines()[-1]))


def test_help_imports_no_numerical_library():
    loaded = _loaded_after("from indoorloc.cli.main import build_parser; build_parser()")
    assert loaded.isdisjoint(HEAVY), loaded & set(HEAVY)


def test_validate_reads_with_pandas_but_loads_no_filter(valid_log_dir):
    argv = ["validate", str(valid_log_dir)]
    run = f"from indoorloc.cli.main import main; assert main({argv!r}) == 0"
    loaded = _loaded_after(run)
    assert "pandas" in loaded  # the probe did run the check
    assert loaded.isdisjoint({"filterpy", "scipy", "matplotlib"}), loaded


def test_lazy_package_names_still_import():
    from indoorloc import logs, simulation

    assert logs.read_log.__module__ == "indoorloc.logs.io"
    assert simulation.KinematicLab.__module__ == "indoorloc.simulation.kinematic"
    assert "ENGINES" in dir(simulation) and "kinematic" in simulation.ENGINES


def test_the_default_estimator_runs_without_filterpy():
    """filterpy is the reference path (``dense=True``) and the UKF's: the default
    estimator, built and run, does not import it."""
    run = (
        "from indoorloc.experiments.consistent_filter import held_out_log\n"
        "from indoorloc.fusion import DEFAULT_METHOD, localize\n"
        "localize(held_out_log(0, duration_s=5.0), DEFAULT_METHOD)"
    )
    loaded = _loaded_after(run)
    assert "numba" in loaded  # the probe did run the compiled filter
    assert "filterpy" not in loaded


def test_report_waits_for_its_kernel_without_the_analysis_stack():
    """``indoorloc report`` reads the log and starts the notebook; the estimators run in
    the notebook's kernel, and the waiting process does not import them too."""
    loaded = _loaded_after("from indoorloc.reports import write_report")
    assert loaded.isdisjoint({"scipy", "numba", "filterpy", "matplotlib"}), loaded
