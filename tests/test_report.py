"""``indoorloc report``, the analysis shared with the "Real robots" chapter, and the
calibration of commanded velocities from landmark sightings."""

from __future__ import annotations

import itertools
import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import given
from hypothesis import strategies as st

from indoorloc.calibration.commands import apply_command_calibration, calibrate_commands
from indoorloc.evaluation import associate, evaluate
from indoorloc.fusion import localize, make
from indoorloc.fusion.marker_map import marker_table
from indoorloc.fusion.smoother import smooth
from indoorloc.geometry import compose, inverse, wrap_angle
from indoorloc.logs import Log, read_log
from indoorloc.report import (
    JUMP_MARGIN_S,
    JUMP_MERGE_S,
    analyse,
    applicable_methods,
    error_by_fix_age,
    fix_error_correlation,
    fix_offset_from_reference,
    jump_spans,
    recommended_verdict,
    reference_std_m,
    reported_track,
    scored_mask,
    scored_rpe,
    sighting_error,
)

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT / "data" / "demo_pybullet_seed0"


def test_report_on_the_sample_log_is_one_self_contained_page(tmp_path):
    out = tmp_path / "r" / "report.html"
    run = subprocess.run(
        [sys.executable, "-m", "indoorloc", "report", str(SAMPLE), "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode == 0, run.stderr
    # stderr holds the command's one line and nothing from the kernel (no TCP warning:
    # it talks over IPC; no log of its shutdown)
    assert run.stderr.splitlines() == [f"{SAMPLE}: report -> {out}"]
    html = out.read_text(encoding="utf-8")
    # trajectories, errors against the reference, NEES/NIS: three embedded figures
    assert len(re.findall(r'src="data:image/png;base64,', html)) >= 3
    assert not re.search(r'<script[^>]+src="https?:', html)  # nothing from the network
    # no warning, no traceback (the stylesheet names the class; an output carries it quoted)
    assert 'data-mime-type="application/vnd.jupyter.stderr"' not in html
    for name in ("odometry", "gyrodometry", "method2", "ekf", "ekf_coloured"):
        assert re.search(rf"\b{name}\b", html)
    assert "ate_rmse_m" in html
    # it opens with the verdict: the recommended estimator, its scores, its warnings
    assert html.index("Recommended estimator: recommended") < html.index('src="data:image/png')
    assert re.search(r"ATE 0\.\d{3} m, mean NEES \d+\.\d\d", html)


def test_report_refuses_a_bad_log_with_the_validators_message(tmp_path, cli):
    bad = tmp_path / "bad"
    bad.mkdir()
    for f in SAMPLE.iterdir():
        (bad / f.name).write_bytes(f.read_bytes())
    lines = (bad / "gyro.csv").read_text().splitlines()
    lines[5] = lines[5].split(",")[0] + ",nan"
    (bad / "gyro.csv").write_text("\n".join(lines) + "\n")
    code, _, err = cli("report", bad, "--out", tmp_path / "x.html")
    assert code == 2
    assert "gyro.csv:6: omega_z" in err
    assert not (tmp_path / "x.html").exists()


def test_applicable_methods_follow_the_streams():
    log = read_log(SAMPLE)
    names = applicable_methods(log)
    assert {"odometry", "gyrodometry", "method1", "method2", "ekf", "ekf_coloured"} <= set(names)
    assert "ekf_filterpy" not in names  # the same filter as ekf
    no_beacon = Log(log.meta, {k: v for k, v in log.streams.items() if k != "beacon"})
    names = applicable_methods(no_beacon)
    assert "gyrodometry" in names and "method1" not in names and "ekf_coloured" not in names
    wheels_only = Log(log.meta, {"wheels": log.wheels})
    assert "gyrodometry" not in applicable_methods(wheels_only)
    assert applicable_methods(Log(log.meta, {"gyro": log.gyro})) == []


@given(st.lists(st.floats(0.0, 1000.0), min_size=1, max_size=12))
def test_jump_spans_cover_every_jump_and_merge_close_ones(times):
    spans = jump_spans(np.array(times))
    for t in times:
        assert any(lo <= t <= hi for lo, hi in spans)
    for (_, hi), (lo, _) in itertools.pairwise(spans):
        assert lo - hi >= JUMP_MERGE_S  # separate spans are far apart
    gt = pd.DataFrame({"t": np.sort(times), "jump": 1})
    mask = scored_mask(gt, np.array(times))
    assert not mask.any()  # a jump's own time is never scored


def test_scored_mask_leaves_out_a_span_and_its_margins():
    gt = pd.DataFrame({"t": np.arange(0.0, 400.0, 0.5), "jump": 0})
    gt.loc[gt["t"].isin([100.0, 130.0, 300.0]), "jump"] = 1
    t = np.array([90.0, 94.0, 96.0, 115.0, 134.0, 136.0, 294.0, 296.0, 304.0, 306.0])
    keep = scored_mask(gt, t)
    assert keep.tolist() == [True, True, False, False, False, True, True, False, False, True]
    assert JUMP_MARGIN_S == 5.0
    assert scored_mask(gt.drop(columns="jump"), t).all()


def test_scored_rpe_never_pairs_across_a_left_out_span():
    """A reference that jumps 5 m inside a left-out span adds nothing to the RPE."""
    t = np.arange(0.0, 100.0, 0.1)
    truth = pd.DataFrame({"t": t, "x": 0.2 * t, "y": 0.0, "theta": 0.0, "jump": 0})
    truth.loc[(t > 40) & (t < 60), "x"] += 5.0
    truth.loc[(t > 40) & (t < 60), "jump"] = 1
    est = pd.DataFrame({"t": t, "x": 0.2 * t, "y": 0.0, "theta": 0.0})
    a = associate(truth, est)
    r = scored_rpe(a, scored_mask(truth, a.t_s), delta_s=1.0)
    assert r["trans_rmse_m"] < 1e-12 and r["pairs"] > 600


# --- commanded velocities: delay and scales from the landmark sightings alone ----------
DELAY_S, KV, KW = 0.2, 0.9, 0.85


def command_log(seed: int, range_scale: float = 1.0) -> Log:
    """A robot whose motion lags its commands by DELAY_S and falls short of them by KV,
    KW, seen by a forward camera (5 Hz, 60 deg each side, up to 5 m) among 12 posts on a
    circle; whoever drives steers it back when it strays 3 m from the middle."""
    rng = np.random.default_rng(seed)
    dt = 0.02
    t = np.arange(0.0, 300.0, dt)
    # teleoperation: a new command every 2 s, held (steps make the delay visible)
    held = (t // 2.0).astype(int)
    v_cmd = rng.uniform(0.05, 0.35, held[-1] + 1)[held]
    w_cmd = rng.uniform(-0.4, 0.4, held[-1] + 1)[held]
    lag = round(DELAY_S / dt)
    x, y, th = np.zeros(len(t)), np.zeros(len(t)), np.zeros(len(t))
    for k in range(len(t) - 1):
        if k >= lag:  # the motion follows the command of DELAY_S ago, scaled
            j = k - lag
            to_home = wrap_angle(math.atan2(-y[j], -x[j]) - th[j])
            if math.hypot(x[j], y[j]) > 3.0:  # the operator steers back into the room
                w_cmd[j] = float(np.clip(to_home, -0.6, 0.6))
            v, w = KV * v_cmd[j], KW * w_cmd[j]
        else:
            v = w = 0.0
        x[k + 1] = x[k] + v * math.cos(th[k]) * dt
        y[k + 1] = y[k] + v * math.sin(th[k]) * dt
        th[k + 1] = th[k] + w * dt
    ang = np.linspace(0, 2 * np.pi, 12, endpoint=False)
    lms = pd.DataFrame(
        {"landmark_id": np.arange(6, 18), "x": 4.5 * np.cos(ang), "y": 4.5 * np.sin(ang)}
    )
    lx, ly = lms["x"].to_numpy(), lms["y"].to_numpy()
    rows = []
    for k in range(0, len(t), 10):
        dx, dy = lx - x[k], ly - y[k]
        r, b = np.hypot(dx, dy), wrap_angle(np.arctan2(dy, dx) - th[k])
        for i in np.flatnonzero((r < 5.0) & (np.abs(b) < math.radians(60))):
            rows.append(
                (
                    t[k],
                    6 + int(i),
                    range_scale * r[i] * (1 + 0.01 * rng.normal()),
                    b[i] + math.radians(0.5) * rng.normal(),
                )
            )
    obs = pd.DataFrame(rows, columns=["t", "landmark_id", "range", "bearing"])
    streams = {
        "odometry": pd.DataFrame({"t": t, "v": v_cmd, "omega": w_cmd}),
        "landmark_obs": obs,
        "landmarks": lms,
        "ground_truth": pd.DataFrame({"t": t, "x": x, "y": y, "theta": wrap_angle(th)}),
    }
    return Log({"source": {"odometry_is_commands": True}}, streams)


@pytest.mark.parametrize("seed", [0, 1])
def test_command_calibration_recovers_delay_and_scales(seed):
    cal = calibrate_commands(command_log(seed))
    assert abs(cal.delay_s - DELAY_S) <= 0.03
    assert abs(cal.v_scale - KV) < 0.03
    assert abs(cal.omega_scale - KW) < 0.02
    fixed = apply_command_calibration(command_log(seed), cal)
    assert fixed.meta["command_calibration"]["delay_s"] == cal.delay_s


def test_command_calibration_states_uncertainties_that_cover_the_truth():
    """The jackknife's standard errors are neither zero nor much smaller than the
    errors they describe: over four logs the normalized errors stay within 3.5 and their
    RMS near one (measured 1.3)."""
    z = []
    for seed in range(4):
        cal = calibrate_commands(command_log(seed))
        stds = (cal.delay_std_s, cal.v_scale_std, cal.omega_scale_std)
        assert all(0.0 < s < 0.1 for s in stds)
        errors = (cal.delay_s - DELAY_S, cal.v_scale - KV, cal.omega_scale - KW)
        z += [e / s for e, s in zip(errors, stds, strict=True)]
    assert max(abs(v) for v in z) < 3.5
    assert 0.3 < np.sqrt(np.mean(np.square(z))) < 2.0


def test_analyse_takes_the_verdicts_run_instead_of_running_it_again():
    """The report's verdict and its table of every estimator share one run of the
    recommended estimator: the same estimate and scores as running it twice."""
    log = command_log(1)
    verdict = recommended_verdict(log)
    once = analyse(log, ["recommended", "ekf"], (), verdict=verdict)
    twice = analyse(log, ["recommended", "ekf"], ())
    assert once.filters["recommended"] is verdict["estimator"]
    assert twice.filters["recommended"] is not verdict["estimator"]
    pd.testing.assert_frame_equal(once.estimates["recommended"], twice.estimates["recommended"])
    pd.testing.assert_frame_equal(once.scores, twice.scores)


def test_scale_ekf_learns_the_odometry_and_range_scales():
    """Uncalibrated commands and a camera that reads 3 % short: ekf_scale finds all three
    scales and beats the plain EKF. The motion here has no noise beyond the scales, so the
    command noise of EKFParams makes the filter cautious: never overconfident."""
    log = command_log(2, range_scale=0.97)
    est = make("ekf_scale", log)
    track = localize(log, est)
    kv, kw = est.odometry_scales
    assert abs(kv - KV) < 0.03 and abs(kw - KW) < 0.03
    assert abs(est.range_scale - 0.97) < 0.01
    scale = evaluate(log.ground_truth, track)
    plain = evaluate(log.ground_truth, localize(log, "ekf"))
    assert scale["ate_rmse_m"] < plain["ate_rmse_m"]
    assert scale["nees_mean"] < 3.0


def test_smoother_closes_a_gap_in_the_sightings_from_both_ends():
    """No sighting for 60 s: the online filter drifts through the gap, the RTS smoother
    pulls the gap's poses back from the sightings after it; at the last instant the two
    agree exactly (the smoother starts from the filter's final estimate)."""
    log = command_log(3)
    obs = log.landmark_obs
    gap = (obs["t"] > 100.0) & (obs["t"] < 160.0)
    log = Log(log.meta, {**log.streams, "landmark_obs": obs[~gap]})
    online = localize(log, "ekf_scale")
    smoothed = smooth(log, "ekf_scale")
    assert (
        np.abs(smoothed.iloc[-1][["x", "y", "theta"]] - online.iloc[-1][["x", "y", "theta"]]).max()
        < 1e-9
    )
    a_on, a_sm = associate(log.ground_truth, online), associate(log.ground_truth, smoothed)
    in_gap = lambda a: (a.t_s > 110.0) & (a.t_s < 150.0)  # noqa: E731
    e_on = np.sqrt(np.mean(a_on.position_error_m[in_gap(a_on)] ** 2))
    e_sm = np.sqrt(np.mean(a_sm.position_error_m[in_gap(a_sm)] ** 2))
    assert e_sm < 0.5 * e_on
    # the smoothed covariance is smaller than the filtered one, never larger
    assert (
        smoothed["cov_xx"].to_numpy()[:-1]
        <= online.set_index("t").loc[smoothed["t"].to_numpy()[:-1], "cov_xx"].to_numpy() + 1e-12
    ).all()


def test_reference_std_recovers_the_error_of_a_noisy_reference():
    """Estimate errs by N(0, 5 cm) per axis and says so; the reference errs by 10 cm more:
    the NEES averages 3 only once 10 cm per axis is granted to the reference."""
    rng = np.random.default_rng(5)
    n = 20000
    t = np.arange(n) * 0.05
    truth = np.column_stack([0.1 * t, np.sin(0.01 * t), np.zeros(n)])
    ref = truth + np.column_stack([rng.normal(0, 0.1, (n, 2)), np.zeros(n)])
    est = truth + np.column_stack([rng.normal(0, 0.05, (n, 2)), rng.normal(0, 0.01, n)])
    gt = pd.DataFrame({"t": t, "x": ref[:, 0], "y": ref[:, 1], "theta": ref[:, 2]})
    e = pd.DataFrame({"t": t, "x": est[:, 0], "y": est[:, 1], "theta": est[:, 2]})
    e["cov_xx"] = e["cov_yy"] = 0.05**2
    e["cov_xy"] = e["cov_xt"] = e["cov_yt"] = 0.0
    e["cov_tt"] = 0.01**2
    assert abs(reference_std_m(gt, e) - 0.1) < 0.005
    # an exact reference: the NEES is 3 already (to its sampling error), nothing to grant
    assert reference_std_m(gt.assign(x=truth[:, 0], y=truth[:, 1]), e) < 0.01


def _circle(n=201, dt=0.1):
    t = np.arange(n) * dt
    th = 0.2 * t
    return pd.DataFrame({"t": t, "x": np.cos(th), "y": np.sin(th), "theta": th + np.pi / 2})


def test_error_by_fix_age_bins_the_error_by_time_since_the_last_fix():
    gt = _circle()
    fix_t = np.array([0.0, 0.0, 10.0])  # two sightings at once count as one fix
    beacon = pd.DataFrame({"t": fix_t, "x": 0.0, "y": 0.0, "theta": 0.0})
    log = Log({"format_version": 1}, {"ground_truth": gt, "beacon": beacon})
    age = gt["t"] - np.where(gt["t"] >= 10.0, 10.0, 0.0)
    est = gt.copy()
    est["x"] += 0.01 * age  # the error grows by 1 cm per second since the fix
    table = error_by_fix_age(log, est, edges_s=(0.0, 5.0, math.inf))
    assert table["rows"].tolist() == [100, 101]  # 0-5 s and 10-15 s; the rest
    young = age[age < 5.0]
    assert table["ate_rmse_m"].iloc[0] == pytest.approx(0.01 * np.sqrt(np.mean(young**2)))
    assert table["share_of_sq_error"].sum() == pytest.approx(1.0)
    assert table["heading_rms_deg"].max() < 1e-9
    assert table["nees_mean"].isna().all()  # the estimate has no covariance


def test_fix_offset_and_reported_track_follow_the_sensor_point():
    gt = _circle()
    mount = (-0.13, 0.02, 0.01)
    fixes = gt.copy()
    fixes[["x", "y", "theta"]] = compose(gt[["x", "y", "theta"]].to_numpy(), mount)
    log = Log({"format_version": 1}, {"ground_truth": gt, "beacon": fixes})
    off = fix_offset_from_reference(log)
    assert (off["forward_m"], off["left_m"], off["heading_rad"]) == pytest.approx(mount)
    # a reference that follows the sensor: an estimate of the base is moved to it
    meta = {
        "format_version": 1,
        "source": {"reference_point": "beacon"},
        "sensors": {"beacon": {"mount": {"x_m": -0.13, "y_m": 0.02, "theta_rad": 0.01}}},
    }
    moved = reported_track(Log(meta, log.streams), gt)
    assert np.abs(moved[["x", "y"]].to_numpy() - fixes[["x", "y"]].to_numpy()).max() < 1e-12
    assert reported_track(log, gt) is gt  # a reference of the base: left alone


def _fix_log(error_of_marker, n_markers=4, n=800, dt=0.5, seed=0):
    """Fixes of ``n_markers`` markers every ``dt`` s, each erring by its own process
    ``error_of_marker(rng, n)`` (n, 3) in units of the stated std (0.1 m, 0.05 rad)."""
    rng = np.random.default_rng(seed)
    gt = _circle(n=n, dt=dt)
    std = np.array([0.1, 0.1, 0.05])
    frames = []
    for j in range(n_markers):
        f = gt.copy()
        f[["x", "y", "theta"]] += error_of_marker(rng, n) * std
        f["var_x"], f["var_y"], f["var_theta"], f["beacon_id"] = *std**2, j
        frames.append(f)
    beacon = pd.concat(frames).sort_values("t", kind="stable")
    return Log({"format_version": 1}, {"ground_truth": gt, "beacon": beacon})


def test_fix_error_correlation_reads_a_shared_and_a_decorrelating_error():
    tau_s = 2.0
    phi = math.exp(-0.5 / tau_s)

    def markov(rng, n):  # unit-variance first-order Gauss-Markov at 0.5 s steps
        e = np.empty((n, 3))
        e[0] = rng.standard_normal(3)
        for k in range(1, n):
            e[k] = phi * e[k - 1] + math.sqrt(1 - phi * phi) * rng.standard_normal(3)
        return e

    def shared(rng, n):  # a constant map error holding 80 % of the variance
        return math.sqrt(0.8) * rng.standard_normal(3) + math.sqrt(0.2) * rng.standard_normal(
            (n, 3)
        )

    edges = (0.0, 1.0, 30.0, math.inf)
    gm = fix_error_correlation(_fix_log(markov), edges)
    # lags 0.5 and 1 s: (e^-0.25 + e^-0.5) / 2 = 0.69; 4 markers x 400 s / 2 s of
    # independent samples put the sampling error near 0.03
    assert gm.loc["0-1", ["corr_x", "corr_y", "corr_theta"]].to_numpy() == pytest.approx(
        0.5 * (phi + phi * phi), abs=0.1
    )
    assert np.abs(gm.loc["30-inf", ["corr_x", "corr_y", "corr_theta"]].to_numpy()).max() < 0.1
    const = fix_error_correlation(_fix_log(shared, n_markers=40, n=100), edges)
    # every lag: the shared share; 40 markers' draws make it 0.8 to about +-0.15
    assert const.loc["30-inf", ["corr_x", "corr_y", "corr_theta"]].to_numpy() == pytest.approx(
        0.8, abs=0.15
    )
    assert gm.loc["0-1", "pairs"] == 4 * (799 + 798)


def test_sighting_error_recovers_the_noise_of_points_and_the_swing_of_pose_fixes():
    """2000 sightings of a marker 1.5-2.5 m ahead from a circle, range noise 5 cm, bearing
    noise 0.01 rad, the marker's orientation seen 0.2 rad off in one sighting in ten.
    As points: the robust spreads are the noises (robust std of 2000 samples: 2 %
    standard error; 6 % allowed). As full-pose fixes: the orientation outliers swing
    the position by the range (RMS far above the robust spread), the points not at all."""
    rng = np.random.default_rng(3)
    n = 2000
    t = np.arange(n) * 0.1
    pose = np.column_stack([0.5 * np.cos(0.05 * t), 0.5 * np.sin(0.05 * t), 0.05 * t])
    ahead = compose(pose, [2.0, 0.0, 0.0])  # a marker straight ahead, placed per sighting
    rel = compose(inverse(pose), np.column_stack([ahead[:, :2], np.full(n, np.pi)]))
    r = np.hypot(rel[:, 0], rel[:, 1]) + rng.normal(0.0, 0.05, n)
    b = np.arctan2(rel[:, 1], rel[:, 0]) + rng.normal(0.0, 0.01, n)
    rel_n = np.column_stack([r * np.cos(b), r * np.sin(b), rel[:, 2]])
    rel_n[rng.random(n) < 0.1, 2] += 0.2  # orientation outliers
    # one marker id per sighting, each mapped where that sighting's marker stands
    mapped = np.column_stack([ahead[:, :2], np.full(n, np.pi)])
    fix = compose(mapped, inverse(rel_n))
    cov = np.diag([0.04**2, 0.04**2, 0.02**2])
    meta = {"format_version": 1, "sensors": {"beacon": {"markers": marker_table(
        range(n), mapped, np.repeat(cov[None], n, axis=0))}}}  # fmt: skip
    beacon = pd.DataFrame({"t": t, "x": fix[:, 0], "y": fix[:, 1], "theta": fix[:, 2],
                           "var_x": 0.01, "var_y": 0.01, "var_theta": 4e-4,
                           "beacon_id": np.arange(n), "rel_x": rel_n[:, 0], "rel_y": rel_n[:, 1],
                           "rel_theta": rel_n[:, 2]})  # fmt: skip
    gt = pd.DataFrame({"t": t, "x": pose[:, 0], "y": pose[:, 1], "theta": pose[:, 2]})
    table = sighting_error(Log(meta, {"beacon": beacon, "ground_truth": gt}))
    assert table.loc["point: range (m)", "robust_std"] == pytest.approx(0.05, rel=0.06)
    assert table.loc["point: bearing (deg)", "robust_std"] == pytest.approx(
        math.degrees(0.01), rel=0.06
    )
    assert table.loc["point: range (m)", "stated_std"] == pytest.approx(0.04)
    assert table.loc["point: bearing x range (m)", "stated_std"] == pytest.approx(0.04, rel=0.05)
    # a 0.2 rad swing at ~2 m is 40 cm on a tenth of the fixes: 13 cm RMS on top of the
    # points' 5.4 cm (2.5 times as much measured)
    pose_rms = np.hypot(table.loc["pose fix: x (m)", "rms"], table.loc["pose fix: y (m)", "rms"])
    point_rms = np.hypot(
        table.loc["point: range (m)", "rms"], table.loc["point: bearing x range (m)", "rms"]
    )
    assert pose_rms > 2.0 * point_rms


def test_reference_vs_dead_reckoning_tells_jitter_from_correction_steps():
    """A reference that moves with dead reckoning and is corrected by 2 cm steps now and
    then shows no robust spread but an RMS; one with white jitter shows both."""
    from indoorloc.report import reference_vs_dead_reckoning

    rng = np.random.default_rng(3)
    n = 4000
    t = np.arange(n) * 0.1
    th = 0.05 * t
    track = pd.DataFrame({"t": t, "x": 2 * np.sin(th), "y": 2 - 2 * np.cos(th), "theta": th})
    steps = np.zeros((n, 2))
    steps[rng.choice(n, 100, replace=False)] = rng.normal(0, 0.02, (100, 2))
    stepped = track.assign(x=track.x + np.cumsum(steps[:, 0]), y=track.y + np.cumsum(steps[:, 1]))
    jitter = track.assign(x=track.x + rng.normal(0, 0.01, n), y=track.y + rng.normal(0, 0.01, n))
    a = reference_vs_dead_reckoning(stepped, track, lags=(1,)).iloc[0]
    assert a["lag_s"] == pytest.approx(0.1)
    assert a["robust_std_along_m"] < 1e-9 and a["robust_std_across_m"] < 1e-9
    # 100 steps in 3999 pairs, each 2 cm per axis: RMS 0.02 sqrt(100 / 3999) = 3.2 mm
    assert a["rms_along_m"] == pytest.approx(0.02 * np.sqrt(100 / 3999), rel=0.3)
    b = reference_vs_dead_reckoning(jitter, track, lags=(1,)).iloc[0]
    # the difference of two independent 1 cm errors: 1.4 cm per axis, robust or not
    assert b["robust_std_across_m"] == pytest.approx(0.01 * np.sqrt(2), rel=0.1)
    assert b["rms_along_m"] == pytest.approx(0.01 * np.sqrt(2), rel=0.1)
