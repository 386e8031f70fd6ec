"""The navigation experiment: ``indoorloc run navigation --json`` and the chapter's scores."""

import json

import numpy as np
import pytest

from indoorloc.cli.main import main
from indoorloc.experiments.navigation import eq27_error_percent
from indoorloc.navigation.mission import Arrival, MissionRun


def test_cli_reports_trials_and_convergence(capsys):
    assert main(["run", "navigation", "--json", "--quick"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["trials"] == 12
    assert out["converged_fraction"] == 1.0
    assert out["rho_final_m"]["max"] < 0.01
    assert out["heading_final_deg"]["max"] < 2.0
    assert out["lyapunov_max_relative_rise"] == 0.0


def test_cli_seeds_scale_the_number_of_trials(capsys):
    assert main(["run", "navigation", "--json", "--seeds", "2", "--seed", "7"]) == 0
    assert json.loads(capsys.readouterr().out)["trials"] == 72


def test_eq27_is_error_over_distance_travelled():
    # Truth along x at 0.1 m/s for 20 s; the estimate 3 cm to the side all along.
    t = np.arange(0.0, 20.01, 0.1)
    truth = np.column_stack([0.1 * t, np.zeros_like(t), np.zeros_like(t)])
    est = truth + np.array([0.0, 0.03, 0.0])
    stops = [
        Arrival(i, ts, est[k], ts, est[k])
        for i, (ts, k) in enumerate([(2.0, 20), (10.0, 100), (20.0, 200)])
    ]
    run = MissionRun(t, truth, est, np.zeros_like(t), np.zeros_like(t), stops, True)
    # 0.2 m travelled at the first stop: left out (< 0.5 m); then 3 cm over 1 m and 2 m.
    assert eq27_error_percent(run) == pytest.approx([3.0, 1.5])
