"""The command line: entry points, registered experiments, clean errors."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from indoorloc import __version__, experiments


def test_version_and_help(cli):
    with pytest.raises(SystemExit) as info:
        cli("--version")
    assert info.value.code == 0
    code, out, _ = cli()
    assert code == 2 and "run" in out


def test_python_dash_m_entry_point():
    out = subprocess.run(
        [sys.executable, "-m", "indoorloc", "--version"], capture_output=True, text=True, check=True
    )
    assert out.stdout.strip() == f"indoorloc {__version__}"


def test_run_list_names_every_registered_experiment(cli):
    code, out, _ = cli("run", "--list")
    assert code == 0
    assert all(name in out for name in experiments.names())
    assert "odometry-integration" in out


def test_run_json_is_the_same_as_the_library_call(cli):
    code, out, _ = cli("run", "odometry-integration", "--quick", "--json")
    assert code == 0
    result = json.loads(out)
    assert result == json.loads(json.dumps(experiments.run("odometry-integration", quick=True)))
    assert result["thesis_convention_max_difference"] < 1e-12


def test_unknown_experiment_is_a_clean_error(cli):
    code, _, err = cli("run", "no-such-thing")
    assert code == 2
    assert "no experiment 'no-such-thing'" in err and "Traceback" not in err


def test_validate_reports_problems_without_traceback(valid_log_dir, cli):
    code, out, _ = cli("validate", valid_log_dir)
    assert code == 0 and "ok" in out
    (valid_log_dir / "gyro.csv").write_text("t,omega_z\n0.0,0.1\n0.1,abc\n")
    code, _, err = cli("validate", valid_log_dir)
    assert code == 1
    assert err.strip().endswith("gyro.csv:3: omega_z: not a number: 'abc'")
    assert "Traceback" not in err
