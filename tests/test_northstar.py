"""The Northstar model: geometry exact without noise, and the thesis's error figures."""

from __future__ import annotations

import itertools
import json
import math
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from indoorloc.experiments.northstar import (
    _FREE,
    SIGN_FLIP_ONSET,
    THESIS,
    _from_vector,
    _to_vector,
    accuracy_curve,
    northstar_accuracy,
)
from indoorloc.geometry import angle_diff, relative
from indoorloc.logs.schema import STREAMS
from indoorloc.sensors.northstar import (
    COLUMNS,
    Northstar,
    NorthstarParams,
    Projector,
    room_frequencies_hz,
)

DEFAULT = NorthstarParams()
EXACT = replace(
    DEFAULT,
    centroid_noise_units=0.0,
    halo_offset_sigma_m=0.0,
    ceiling_flatness_sigma_m=0.0,
    projector_tilt_sigma_rad=0.0,
    detector_yaw_sigma_rad=0.0,
    intensity_noise_rel=0.0,
    sign_flip_max_prob=0.0,
    coordinate_range=2**40,  # no quantisation
)
"""The noise-free limit: every error source off."""


def _times(n, rate_hz=DEFAULT.rate_hz):
    return np.arange(n) / rate_hz


@settings(max_examples=40, deadline=None)
@given(
    px=st.floats(-5, 5),
    py=st.floats(-5, 5),
    pt=st.floats(-math.pi, math.pi),
    r=st.floats(0, 3.0),
    bearing=st.floats(-math.pi, math.pi),
    heading=st.floats(-math.pi, math.pi),
)
def test_noise_free_fix_is_the_pose_in_the_room_frame(px, py, pt, r, bearing, heading):
    proj = (px, py, pt)
    det_room = np.array([r * math.cos(bearing), r * math.sin(bearing), heading])
    det_world = np.array(
        [
            px + math.cos(pt) * det_room[0] - math.sin(pt) * det_room[1],
            py + math.sin(pt) * det_room[0] + math.cos(pt) * det_room[1],
            pt + heading,
        ]
    )
    ns = Northstar(EXACT, [Projector(4, proj)], np.random.default_rng(0))
    df = ns.measure(np.array([0.0]), det_world[None, :])
    assert len(df) == 1
    expected = relative(np.array(proj), det_world)
    assert df["x"].iloc[0] == pytest.approx(expected[0], abs=1e-9)
    assert df["y"].iloc[0] == pytest.approx(expected[1], abs=1e-9)
    assert abs(angle_diff(df["theta"].iloc[0], expected[2])) < 1e-9
    assert df["room"].iloc[0] == 4


def test_detector_quantisation_alone_costs_well_under_a_millimetre():
    p = replace(EXACT, coordinate_range=DEFAULT.coordinate_range)
    rng = np.random.default_rng(1)
    poses = np.column_stack(
        [rng.uniform(-2, 2, 200), rng.uniform(-2, 2, 200), rng.uniform(-3, 3, 200)]
    )
    df = Northstar(p, [Projector()], np.random.default_rng(0)).measure(_times(200), poses)
    # one detector unit is H / (32768 / tan 60 deg) = 0.11 mm on the ceiling
    assert np.abs(df[["x", "y"]].to_numpy() - poses[:, :2]).max() < 1e-3


def test_spots_outside_the_field_of_view_give_no_fix():
    h = EXACT.height_above_detector_m
    edge = h * math.tan(EXACT.fov_rad / 2)  # horizontal reach of the 60 deg half-cone
    half = EXACT.spot_separation_m / 2
    # along the spot axis the far spot is at x + d/2: just inside, then just outside
    xs = np.array([edge - half - 0.01, edge - half + 0.01, -(edge - half - 0.01)])
    poses = np.column_stack([xs, np.zeros(3), np.zeros(3)])
    df = Northstar(EXACT, [Projector()], np.random.default_rng(0)).measure(_times(3), poses)
    np.testing.assert_allclose(df["x"], xs[[0, 2]], atol=1e-9)


def test_hand_off_between_two_rooms_with_hysteresis():
    rooms = [Projector(1, (0.0, 0.0, 0.0)), Projector(2, (3.0, 0.5, math.pi / 2))]
    ns = Northstar(EXACT, rooms, np.random.default_rng(0))
    n = 121
    xs = np.linspace(-0.5, 3.5, n)
    out_and_back = np.concatenate([xs, xs[::-1]])
    poses = np.column_stack([out_and_back, np.zeros(2 * n), np.full(2 * n, 0.3)])
    df = ns.measure(_times(2 * n), poses)
    assert len(df) == 2 * n  # always some room in view
    world_of_room = {1: rooms[0].pose_xyt, 2: rooms[1].pose_xyt}
    for row, pose in zip(df.itertuples(), poses, strict=True):
        expected = relative(np.array(world_of_room[row.room]), pose)
        assert row.x == pytest.approx(expected[0], abs=1e-9)
        assert row.y == pytest.approx(expected[1], abs=1e-9)
        assert abs(angle_diff(row.theta, expected[2])) < 1e-9
    room = df["room"].to_numpy()
    out, back = room[:n], room[n:]
    # one switch each way, where the other pair's weaker spot becomes handoff_ratio
    # times brighter than the current one's; so the two switches are at different places
    assert np.count_nonzero(np.diff(out)) == 1 and np.count_nonzero(np.diff(back)) == 1
    weak = np.array([_weaker_brightness(EXACT, proj, poses[:n]) for proj in rooms])
    ratio = EXACT.handoff_ratio
    assert np.argmax(out == 2) == np.argmax(weak[1] > ratio * weak[0])
    assert np.argmax(back == 1) == np.argmax((weak[0] > ratio * weak[1])[::-1])
    assert xs[np.argmax(out == 2)] > xs[::-1][np.argmax(back == 1)] + 0.25


def _weaker_brightness(params, projector, det_world):
    """Brightness of the dimmer spot of a projector's pair (nominal spot positions)."""
    det = relative(np.array(projector.pose_xyt), det_world)
    half = params.spot_separation_m / 2
    dist = np.hypot(det[:, 0, None] - np.array([-half, half]), det[:, 1, None])
    alpha = np.arctan2(dist, params.height_above_detector_m)
    return params.brightness(alpha).min(axis=1)


def test_chunked_calls_give_the_same_fixes():
    p = replace(DEFAULT, window_size=5)
    rooms = [Projector(0), Projector(1, (2.5, 0.0, 0.7))]
    rng = np.random.default_rng(2)
    n = 700
    t = np.cumsum(rng.uniform(0.02, 0.07, n))  # the caller's own, irregular clock
    poses = np.column_stack([np.linspace(-2, 4, n), np.sin(np.linspace(0, 6, n)), t * 0.1])
    whole = Northstar(p, rooms, np.random.default_rng(3)).measure(t, poses)
    ns = Northstar(p, rooms, np.random.default_rng(3))
    cuts = [0, 1, 2, 50, 51, 333, 600, n]
    parts = [ns.measure(t[a:b], poses[a:b]) for a, b in itertools.pairwise(cuts)]
    chunked = pd.concat([q for q in parts if len(q)], ignore_index=True)
    assert len(whole) > 100 and set(whole["room"]) == {0, 1}
    pd.testing.assert_frame_equal(chunked, whole, check_exact=False, rtol=0, atol=1e-12)


def test_frames_follow_the_detector_clock_and_latency():
    t = np.arange(0, 2.0, 0.01) + 5.0  # caller at 100 Hz
    poses = np.tile([0.3, -0.2, 1.0], (len(t), 1))
    df = Northstar(DEFAULT, [Projector()], np.random.default_rng(4)).measure(t, poses)
    expected_t = 5.0 + np.arange(20) / DEFAULT.rate_hz + DEFAULT.latency_s
    np.testing.assert_allclose(df["t"], expected_t, atol=1e-9)


def test_window_is_the_mean_of_the_raw_frames():
    p = replace(DEFAULT, sign_flip_max_prob=0.0)
    t = _times(60)
    poses = np.tile([1.2, 0.4, 0.9], (60, 1))
    raw = Northstar(p, [Projector()], np.random.default_rng(5)).measure(t, poses)
    avg = Northstar(replace(p, window_size=20), [Projector()], np.random.default_rng(5)).measure(
        t, poses
    )
    assert len(raw) == 60 and len(avg) == 41
    np.testing.assert_allclose(avg["x"].iloc[0], raw["x"].iloc[:20].mean(), atol=1e-12)
    np.testing.assert_allclose(avg["y"].iloc[-1], raw["y"].iloc[-20:].mean(), atol=1e-12)


def test_wrong_signs_pull_the_window_heading_but_not_the_position():
    pose = np.array([0.8, -0.6, 1.2])
    poses = np.tile(pose, (20, 1))
    always = replace(EXACT, sign_flip_max_prob=1.0, sign_flip_contrast=1e12, window_size=20)
    fix = Northstar(always, [Projector()], np.random.default_rng(0)).measure(_times(20), poses)
    assert fix["theta"].iloc[0] == pytest.approx(-pose[2], abs=1e-9)
    # half the frames flipped: the mean of +-1.2 rad as numbers is 0
    half = replace(always, sign_flip_max_prob=0.5)
    fix = Northstar(half, [Projector()], np.random.default_rng(1)).measure(_times(20), poses)
    raw = Northstar(replace(half, window_size=1), [Projector()], np.random.default_rng(1))
    raw_theta = raw.measure(_times(20), poses)["theta"].to_numpy()
    assert 0 < np.count_nonzero(raw_theta < 0) < 20
    assert fix["theta"].iloc[0] == pytest.approx(raw_theta.mean(), abs=1e-9)
    assert fix[["x", "y"]].to_numpy()[0] == pytest.approx(pose[:2], abs=1e-9)


def test_predicted_variance_matches_the_frame_scatter():
    # no biases: the frame-to-frame scatter is the centroid noise the model predicts
    p = replace(DEFAULT, halo_offset_sigma_m=0.0, sign_flip_max_prob=0.0)
    n = 20_000
    poses = np.tile([1.5, 0.5, 0.4], (n, 1))
    df = Northstar(p, [Projector()], np.random.default_rng(6)).measure(_times(n), poses)
    # sample variance of 20 000 normals: relative standard error sqrt(2/n) = 1 %; the
    # prediction is linearised, so allow 5 %
    for axis in ("x", "y", "theta"):
        assert df[axis].var() == pytest.approx(df[f"var_{axis}"].mean(), rel=0.05)


def test_output_is_a_valid_beacon_stream():
    rng = np.random.default_rng(7)
    poses = np.column_stack(
        [rng.uniform(-3, 3, 500), rng.uniform(-3, 3, 500), rng.uniform(-3, 3, 500)]
    )
    df = Northstar(DEFAULT, [Projector(2)], np.random.default_rng(8)).measure(_times(500), poses)
    assert tuple(df.columns) == COLUMNS
    beacon = STREAMS["beacon"]
    assert tuple(df.columns[: len(beacon.columns)]) == tuple(c.name for c in beacon.columns)
    assert not df.isna().any().any()
    assert (df["n_spots"] >= 2).all() and (df["room"] == 2).all()
    assert np.all(np.abs(df["theta"]) <= math.pi)
    assert 0 < len(df) < 500  # some of the far poses see no spot pair


# ---- the thesis's figures (shared/notes/facts.md) ----


@pytest.fixture(scope="module")
def curve():
    # 48 installations (the fit used 32 others): the floor is an offset per installation,
    # so its mean carries a sampling error of about 0.52 / sqrt(48) = 8 %
    return accuracy_curve(DEFAULT, (1.0, 1.5, 2.0, 2.5), n_installations=48, seed=11)


def test_error_within_two_metres_is_a_few_centimetres_and_degrees(curve):
    # thesis: ~5 cm and 2-5 deg within 2 m, mean 6 cm / 4 deg
    assert 0.04 < curve["position_mean_m"][0] < 0.08
    assert 2.0 < curve["heading_mean_deg"][0] < 5.0


@pytest.mark.parametrize(
    ("index", "key"), [(2, "up_to_at_2m"), (3, "up_to_at_2p5m")], ids=["2m", "2.5m"]
)
def test_up_to_errors_at_2_and_2p5_m_match_the_thesis(curve, index, key):
    # "up to" read as the 95th percentile; the fit leaves residuals of up to ~40 %
    assert curve["position_p95_m"][index] == pytest.approx(THESIS[key]["position_m"], rel=0.5)
    assert curve["heading_p95_deg"][index] == pytest.approx(THESIS[key]["heading_deg"], rel=0.5)


def test_errors_grow_sharply_past_two_metres(curve):
    pos, p95 = curve["position_mean_m"], curve["position_p95_m"]
    assert pos[0] < pos[1] < pos[2] < pos[3]
    # flat to 1.5 m (thesis: growth from 1.8 m), then more than doubling by 2.5 m
    assert pos[1] < 1.25 * pos[0]
    assert p95[3] > 3 * p95[0]


def test_sign_flips_start_at_1p5_m(curve):
    flips = curve["sign_flip_rate"]
    assert flips[0] < 0.01
    assert flips[1] == pytest.approx(SIGN_FLIP_ONSET, rel=0.5)
    assert flips[1] < flips[2] < flips[3]
    assert flips[3] > 2 * flips[1]


def test_cli_prints_the_issue_json_shape(cli):
    code, out, _ = cli("run", "northstar-accuracy", "--json", "--quick")
    assert code == 0
    res = json.loads(out)
    assert set(res) == {"distance_m", "position_error_m", "heading_error_deg", "sign_flip_rate"}
    assert set(res["position_error_m"]) == set(res["heading_error_deg"]) == {"mean", "p95"}
    assert res["distance_m"][0] == 0.0 and res["distance_m"][-1] == 3.0
    n = len(res["distance_m"])
    series = (
        res["sign_flip_rate"],
        *res["position_error_m"].values(),
        *res["heading_error_deg"].values(),
    )
    assert all(len(v) == n and None not in v for v in series)
    # the chapter's figure calls the same function
    assert northstar_accuracy(quick=True) == res


def test_fit_parameter_vector_round_trips():
    v = _to_vector(DEFAULT)
    back = _from_vector(NorthstarParams(), v)
    for name in _FREE:
        assert getattr(back, name) == pytest.approx(getattr(DEFAULT, name), rel=1e-12)


def test_room_frequencies_follow_the_standard_table():
    assert room_frequencies_hz(0) == (3040.0, 2010.0)
    assert room_frequencies_hz(1) == (4050.0, 3090.0)
    assert room_frequencies_hz(9) == (5010.0, 4050.0)
    with pytest.raises(ValueError, match=r"0\.\.9"):
        room_frequencies_hz(10)


def test_bad_input_is_a_clear_error():
    ns = Northstar(DEFAULT, [Projector()], np.random.default_rng(0))
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        ns.measure(_times(3), np.zeros((3, 2)))
    ns.measure(_times(3), np.zeros((3, 3)))
    with pytest.raises(ValueError, match="strictly increasing"):
        ns.measure(_times(3), np.zeros((3, 3)))
    with pytest.raises(ValueError, match="distinct"):
        Northstar(DEFAULT, [Projector(1), Projector(1, (1.0, 0.0, 0.0))], np.random.default_rng(0))
    with pytest.raises(ValueError, match="diffuse_fraction"):
        NorthstarParams(diffuse_fraction=0.0)
