"""``indoorloc localize`` and ``indoorloc evaluate`` end to end on a synthetic log."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from synthetic import SyntheticRun, make_log

from indoorloc.cli.main import main
from indoorloc.evaluation import evaluate
from indoorloc.experiments.fusion_thesis import THESIS_METHODS
from indoorloc.fusion import localize
from indoorloc.fusion.base import COV_COLUMNS
from indoorloc.logs import read_log, write_log


@pytest.fixture
def logdir(tmp_path):
    run = SyntheticRun(gyro_noise_rad_s=0.002, beacon_noise_m=0.03, wheel_layout="ticks")
    return write_log(make_log(run, seed=2), tmp_path / "log")


def test_localize_writes_the_same_estimate_as_the_library(logdir, tmp_path, capsys):
    out = tmp_path / "est.csv"
    assert main(["localize", str(logdir), "--method", "method2", "--out", str(out)]) == 0
    assert "method2:" in capsys.readouterr().err
    est = pd.read_csv(out)
    assert list(est.columns) == ["t", "x", "y", "theta", *COV_COLUMNS]
    ref = localize(read_log(logdir), "method2")
    np.testing.assert_allclose(est.to_numpy(), ref.to_numpy(), rtol=1e-14, atol=1e-300)


def test_evaluate_json_has_exactly_the_issue_keys(logdir, tmp_path, capsys):
    out = tmp_path / "est.csv"
    main(["localize", str(logdir), "--method", "odometry", "--out", str(out)])
    capsys.readouterr()
    assert main(["evaluate", str(logdir), "--estimate", str(out), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert set(result) == {
        "ate_rmse_m",
        "final_error_m",
        "max_error_m",
        "distance_m",
        "error_pct_of_distance",
        "heading_rmse_deg",
        "nees_mean",
    }
    assert set(result["error_pct_of_distance"]) == {"final", "mean"}
    assert result["nees_mean"] is None  # plain odometry keeps no covariance
    ref = evaluate(read_log(logdir).ground_truth, pd.read_csv(out))
    assert result["ate_rmse_m"] == pytest.approx(ref["ate_rmse_m"], rel=1e-12)
    # noiseless ticks: within a few ticks of the truth
    assert result["max_error_m"] < 1e-4


def test_list_names_every_thesis_method(capsys):
    assert main(["localize", "--list"]) == 0
    names = {line.split()[0] for line in capsys.readouterr().out.splitlines()}
    assert names >= set(THESIS_METHODS)


def test_errors_are_messages_not_tracebacks(logdir, tmp_path, capsys):
    out = tmp_path / "est.csv"
    assert main(["localize", str(logdir), "--method", "nope", "--out", str(out)]) == 2
    assert "no method 'nope'" in capsys.readouterr().err
    assert main(["localize", str(logdir)]) == 2
    assert "missing --out" in capsys.readouterr().err
    bad = tmp_path / "bad.csv"
    bad.write_text("t,x,y\n0,0,0\n")
    assert main(["evaluate", str(logdir), "--estimate", str(bad)]) == 2
    assert "bad.csv: estimate: missing column(s) theta" in capsys.readouterr().err
    (logdir / "ground_truth.csv").unlink()
    assert main(["evaluate", str(logdir), "--estimate", str(bad)]) == 2
    assert "no ground_truth.csv" in capsys.readouterr().err
