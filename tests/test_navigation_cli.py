"""``indoorloc run navigation --json``: the issue's output, from the same experiment code."""

import json

from indoorloc.cli.main import main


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
