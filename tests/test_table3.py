"""Table 3 (thesis Sec. 4.9): stop sampling, Eq. 27, the mission loop, aggregation, CLI."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from indoorloc import fusion
from indoorloc.experiments import table3 as t3
from indoorloc.experiments.montecarlo import trial_seeds
from indoorloc.experiments.navigation import ESTIMATOR_PARAMS
from indoorloc.navigation.mission import Mission, run_mission
from indoorloc.robot import PIONEER_3DX
from indoorloc.simulation import make_simulator
from indoorloc.simulation.scenarios import DISTANCE_SCALE_ERROR, LAB_ROBOT_TRUE


def _frame(t, x, y=None, theta=None):
    n = len(t)
    return pd.DataFrame(
        {"t": t, "x": x, "y": np.zeros(n) if y is None else y,
         "theta": np.zeros(n) if theta is None else theta}
    )  # fmt: skip


def test_stop_statistics_are_the_mean_and_spread_of_the_last_20_samples():
    # An estimate that moves 0.1 m per 0.1 s sample: the 20 samples before t = 5 s are
    # x = 3.1 .. 5.0, mean 4.05, population std 0.1 * sqrt((20^2 - 1) / 12).
    t = np.round(np.arange(0.0, 6.0, 0.1), 10)
    st = t3.stop_statistics(_frame(t, t.copy()), [5.0])
    assert st["mean"][0, 0] == pytest.approx(4.05, abs=1e-12)
    assert st["std"][0, 0] == pytest.approx(0.1 * math.sqrt((400 - 1) / 12), abs=1e-12)


def test_stop_heading_statistics_live_on_the_circle():
    # Headings alternating just either side of +-pi: mean pi (not 0), spread 0.01 rad.
    t = np.round(np.arange(0.0, 3.0, 0.1), 10)
    th = np.where(np.arange(t.size) % 2, math.pi - 0.01, -math.pi + 0.01)
    st = t3.stop_statistics(_frame(t, np.zeros(t.size), theta=th), [2.9])
    assert abs(abs(st["mean"][0, 2]) - math.pi) < 1e-9
    assert st["std"][0, 2] == pytest.approx(0.01, abs=1e-9)


def _trial(true_xy, travelled, est_xy):
    est = np.column_stack([est_xy, np.zeros(len(est_xy))])
    return {
        "line": "x",
        "stops": {"t_s": list(range(len(true_xy))), "true_xy_m": true_xy, "travelled_m": travelled},
        "methods": {"m": {"mean": est.tolist(), "std": np.zeros_like(est).tolist()}},
    }


def test_eq27_is_the_error_over_the_distance_travelled():
    trial = _trial([[1.0, 0.0], [2.0, 0.0]], [1.0, 2.5], [[1.0, 0.03], [2.04, 0.03]])
    f = t3.eq27_per_stop(trial, "m")
    assert f["error_pct"].tolist() == pytest.approx([3.0, 2.0], abs=1e-12)
    assert f["from_origin_m"].tolist() == pytest.approx([1.0, 2.0])


def test_aggregate_gives_the_seed_averages_and_a_student_t_interval():
    # Two seeds, one stop each past MIN_TRAVEL_M (the first is too close to count).
    configs, results, means = [], [], []
    for seed, err in ((1, 0.02), (2, 0.05)):
        configs.append({"experiment": "experiment2", "seed": seed})
        results.append(_trial([[0.1, 0.0], [1.0, 0.0]], [0.1, 1.0], [[0.1, 0.5], [1.0, err]]))
        means.append(100 * err)
    half = stats.t.ppf(0.975, 1) * np.std(means, ddof=1) / math.sqrt(2)
    for reading in t3.READINGS:
        out = t3.aggregate(results, configs, reading=reading)
        assert set(out) == {"experiment2"}
        e = out["experiment2"]["m"]["error_pct"]
        assert set(e) == {"min", "max", "mean", "ci95"}
        assert e["mean"] == pytest.approx(3.5)
        assert e["ci95"] == pytest.approx([3.5 - half, 3.5 + half])
        if reading == "stops":  # each seed's one counted stop: its min is its max
            assert e["min"] == e["max"] == pytest.approx(3.5)
        else:  # one run per seed, read at its end: the range is over seeds
            assert [e["min"], e["max"]] == pytest.approx([2.0, 5.0])
    with pytest.raises(ValueError, match="reading"):
        t3.aggregate(results, configs, reading="middle")


def test_end_reading_scores_each_line_once_and_northstar_at_its_marks():
    # three lines of one session, stops at 1, 2 and 3 m; errors 1 and 4 cm at the first
    # two, 6, 9 or 15 cm at the end (2, 3, 5 % of the 3 m travelled)
    stops = [[0.0, 1.0], [0.0, 2.0], [0.0, 3.0]]
    configs = [{"experiment": "experiment1", "seed": 0}] * 3
    results = []
    for k, end_err in enumerate((0.06, 0.09, 0.15)):
        trial = _trial(stops, [1.0, 2.0, 3.0], [[0.0, 1.01], [0.0, 2.04], [0.0, 3.0 + end_err]])
        trial["methods"]["northstar"] = trial["methods"]["m"]
        trial["line"] = "xyd"[k]
        results.append(trial)
    out = t3.aggregate(results, configs, reading="end")["experiment1"]
    e = out["m"]["error_pct"]
    assert [e["min"], e["mean"], e["max"]] == pytest.approx([2.0, 10 / 3, 5.0])
    assert out["northstar_within_2m"]["error_pct"]["mean"] == pytest.approx(2.0)  # 4 cm / 2 m
    assert out["northstar_at_3m"]["error_pct"]["mean"] == pytest.approx(10 / 3)


def test_one_seed_has_no_interval():
    out = t3.aggregate(
        [_trial([[1.0, 0.0]], [1.0], [[1.0, 0.01]])], [{"experiment": "experiment1", "seed": 0}]
    )
    assert out["experiment1"]["m"]["error_pct"]["ci95"] == [None, None]


def test_fast_dwell_loop_drives_the_same_run_as_run_mission():
    # The same closed loop with each dwell advanced in one call: identical arrivals, truth
    # and estimate (the simulator and the estimators are batch-invariant by design).
    mission = Mission.along(((0, 0), (0, 0.5), (0.5, 0.5)), 0.25, 3.0, ESTIMATOR_PARAMS)
    home = (0.0, 0.0, math.pi / 2)
    sims = [make_simulator(robot_true=LAB_ROBOT_TRUE, seed=3, start_pose=home) for _ in "ab"]
    ests = [fusion.make("method2", s.to_log()) for s in sims]
    ref = run_mission(sims[0], ests[0], mission)
    fast = t3.drive_mission(sims[1], ests[1], mission)
    assert ref.finished and fast["finished"]
    assert [a.t_rest_s for a in ref.arrivals] == [a.t_rest_s for a in fast["arrivals"]]
    assert np.abs(sims[0].pose - sims[1].pose).max() < 1e-12
    assert np.abs(ests[0].pose - ests[1].pose).max() < 1e-9
    wheels = [s.to_log().wheels for s in sims]
    assert wheels[0].equals(wheels[1])


def test_experiment1_odometry_follows_the_wheel_sizes():
    # Driven straight on the truth, uncalibrated odometry (Eq. 1-7) reads each wheel's
    # travel d D_nom / D_wheel: its path is an arc of length d (1 + s), s the distance
    # scale error, turning by k = D_nom (1/D_R - 1/D_L) / b_nom per true metre.
    trial = t3.experiment1_trial(trial_seeds(0, 1)[0], "y", methods=("odometry",), length_m=1.0)
    nominal_d = PIONEER_3DX.wheel_diameter_m
    dl, dr = LAB_ROBOT_TRUE.left_diameter_m, LAB_ROBOT_TRUE.right_diameter_m
    s = nominal_d * (1 / dl + 1 / dr) / 2 - 1
    k = nominal_d * (1 / dr - 1 / dl) / PIONEER_3DX.wheelbase_m
    f = t3.eq27_per_stop(trial, "odometry")
    d = f["travelled_m"].to_numpy()
    assert len(f) == 10 and d[-1] == pytest.approx(1.0, abs=0.005)
    length, curvature = d * (1 + s), k / (1 + s)
    along = np.sin(curvature * length) / curvature - d
    across = (1 - np.cos(curvature * length)) / curvature
    far = d >= 0.5
    # 1 %: encoder ticks (0.07 mm) and the follower's few-mm stops at 2-5 cm errors
    assert f["error_m"].to_numpy()[far] == pytest.approx(np.hypot(along, across)[far], rel=0.01)
    assert s == pytest.approx(DISTANCE_SCALE_ERROR, rel=1e-3)  # tyres split +/-0.3 %: 1e-5


def test_cli_prints_the_issue_json_shape(cli, tmp_path, monkeypatch):
    monkeypatch.setenv("INDOORLOC_CACHE_DIR", str(tmp_path))
    code, out, _ = cli("run", "table3", "--seeds", "2", "--quick", "--json")
    assert code == 0
    result = json.loads(out)
    assert set(result) == {"experiment1", "experiment2"}
    for table in result.values():
        assert set(t3.METHODS) <= set(table)
        for entry in table.values():
            assert set(entry) == {"error_pct"}
            e = entry["error_pct"]
            assert set(e) == {"min", "max", "mean", "ci95"} and len(e["ci95"]) == 2
            assert e["min"] <= e["mean"] <= e["max"]
            assert e["ci95"][0] <= e["mean"] <= e["ci95"][1]
    # the chapter's table and checks read the same result
    frame = t3.table3_frame(result)
    assert frame.loc["method2", ("exp. 2", "thesis")] == "4 - 4.5"
    assert set(t3.targets(result)) >= {"experiment2: ekf <= 1 %"}


def test_unknown_experiment_is_a_clear_error():
    with pytest.raises(ValueError, match="experiment1"):
        t3.table3_trial("experiment3", 0)


def test_repair_study_separates_the_bias_model_from_the_thinning():
    seed = trial_seeds(0, 1)[0]
    log, drive = t3.experiment2_log(seed, corners=((0, 0), (0, 1.0)), dwell_s=2.0)
    study = t3.repair_study(log, drive["stop_end_s"], seed)
    assert list(study.columns) == ["all fixes", "one per 5 cm of travel"]
    # the first column is each filter's trial score, the second the registered repair's
    # for the coloured filter: the same Eq. 27 means over the same stops
    names = ["ekf", *t3.THINNED]
    trial = t3.score_log(log, drive["stop_end_s"], t3.calibrated_methods(log, seed, names))
    for m, (row, col) in zip(
        names, [("ekf", "all fixes"), ("ekf_coloured", "one per 5 cm of travel")], strict=True
    ):
        f = t3.eq27_per_stop(trial, m)
        assert study.loc[row, col] == pytest.approx(
            f.loc[f["travelled_m"] >= t3.MIN_TRAVEL_M, "error_pct"].mean(), rel=1e-12
        )
    assert study.loc["ekf", "one per 5 cm of travel"] != study.loc["ekf", "all fixes"]


def test_error_by_mark_takes_the_median_over_seeds_at_each_mark():
    trials = [
        _trial([[1.0, 0.0], [2.0, 0.0]], [1.0, 2.0], [[1.0, e], [2.0, 2 * e]])
        for e in (0.01, 0.02, 0.09)
    ]
    marks = t3.error_by_mark(trials, "m")
    assert marks["from_origin_m"].tolist() == pytest.approx([1.0, 2.0])
    assert marks["error_m"].tolist() == pytest.approx([0.02, 0.04])


def test_gyro_residual_study_replays_with_the_bias_off_by_the_residual():
    seed = trial_seeds(0, 1)[0]
    log, drive = t3.experiment2_log(seed, corners=((0, 0), (0, 1.0), (1.0, 1.0)), dwell_s=2.0)
    ends = drive["stop_end_s"]
    study = t3.gyro_residual_study([log], [ends], [0.0, math.radians(0.5)], reading="stops")
    assert list(study.columns) == ["gyrodometry", "method2"]
    assert study.index.tolist() == pytest.approx([0.0, 0.5])
    trial = t3.score_log(log, ends, ["gyrodometry"])
    f = t3.eq27_per_stop(trial, "gyrodometry")
    at_zero = f.loc[f["travelled_m"] >= t3.MIN_TRAVEL_M, "error_pct"].mean()
    assert study.loc[0.0, "gyrodometry"] == pytest.approx(at_zero, rel=1e-12)
    # half a degree per second over a minute of run turns the heading by tens of degrees
    assert study.iloc[1]["gyrodometry"] > 3 * study.iloc[0]["gyrodometry"]
    end = t3.gyro_residual_study([log], [ends], [0.0], reading="end")
    assert end.loc[0.0, "gyrodometry"] == pytest.approx(f["error_pct"].iloc[-1], rel=1e-12)
