"""Encoder model: exact counts, imperfection statistics, capture clock, missed counts."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from indoorloc.sensors.encoder import (
    EncoderParams,
    IncrementalEncoder,
    WheelEncoder,
    count_increments,
)

FINE_CLOCK_HZ = 1e12  # a capture clock fine enough to read true edge times


def _encoder(seed=0, **kw):
    return IncrementalEncoder(EncoderParams(**kw), np.random.default_rng(seed))


@settings(max_examples=40, deadline=None)
@given(
    lines=st.integers(1, 2048),
    factor=st.sampled_from([1, 2, 4]),
    angles=st.lists(st.floats(-200.0, 200.0), min_size=1, max_size=50),
)
def test_ideal_counts_are_floor_of_angle_over_pitch(lines, factor, angles):
    p = EncoderParams(lines_per_rev=lines, quadrature_factor=factor).ideal()
    th = np.array(angles)
    x = th / p.rad_per_count
    far = np.abs(x - np.round(x)) > 1e-9  # exactly on an edge is a tie
    got = IncrementalEncoder(p, np.random.default_rng(0)).counts(th)
    assert got.dtype == np.int64
    np.testing.assert_array_equal(got[far], np.floor(x[far]).astype(np.int64))


def test_counts_per_revolution_and_pitch():
    p = EncoderParams(lines_per_rev=512)
    assert p.counts_per_rev == 512
    assert p.rad_per_count == pytest.approx(12.27185e-3, rel=1e-6)
    # the thesis's 12.265625e-3 rad/pulse is 2 * 3.14 / 512: pi rounded to 3.14
    assert 2 * 3.14 / 512 == pytest.approx(12.265625e-3, rel=1e-12)
    enc = IncrementalEncoder(p, np.random.default_rng(1))
    th = np.linspace(0.0, 2 * math.pi * 10, 5)
    assert enc.counts(th)[-1] - enc.counts(th)[0] == 5120


@settings(max_examples=20, deadline=None)
@given(split=st.integers(1, 399), seed=st.integers(0, 1000))
def test_chunked_stream_equals_whole(split, seed):
    t = np.arange(400) * 5e-5
    th = 300.0 * t + 0.5 * 2000.0 * t**2
    kw = dict(lines_per_rev=512, max_count_rate_hz=2.5e4)
    whole = _encoder(seed, **kw)
    e_all, c_all = whole.edges(t, th)
    parts = _encoder(seed, **kw)
    a, b = parts.edges(t[:split], th[:split]), parts.edges(t[split:], th[split:])
    np.testing.assert_array_equal(np.concatenate([a[0], b[0]]), e_all)
    np.testing.assert_array_equal(np.concatenate([a[1], b[1]]), c_all)
    c1 = _encoder(seed, **kw)
    whole_counts = c1.counts(th, t)
    c2 = _encoder(seed, **kw)
    split_counts = np.concatenate(
        [c2.counts(th[:split], t[:split]), c2.counts(th[split:], t[split:])]
    )
    np.testing.assert_array_equal(split_counts, whole_counts)
    assert whole_counts[-1] == c_all[-1]


def test_line_errors_have_the_stated_spread_and_set_edge_intervals():
    sigma = 0.02
    enc = _encoder(
        3,
        lines_per_rev=2048,
        edge_position_std_counts=sigma,
        eccentricity_rad=0.0,
        capture_clock_hz=FINE_CLOCK_HZ,
    )
    d = enc.edge_error_counts
    # sample std of 2048 normals: relative standard error 1/sqrt(2 n) = 1.6 %; 4 of them
    assert abs(d.std(ddof=1) / sigma - 1.0) < 4.0 / math.sqrt(2 * d.size)
    assert abs(d.mean()) < 4.0 * sigma / math.sqrt(d.size)
    # at a constant speed each edge interval is (1 + d_{j+1} - d_j) pitches of travel
    w = 100.0
    t = np.arange(0.0, 0.14, 1e-5)
    times, counts = enc.edges(t, w * t)
    pitch = enc.params.rad_per_count
    j = counts[:-1] + enc.zero_edge  # edge index at the start of each interval
    expected = (1.0 + d[np.mod(j + 1, 2048)] - d[np.mod(j, 2048)]) * pitch / w
    np.testing.assert_allclose(np.diff(times), expected, rtol=0, atol=1e-11)


def test_eccentricity_is_a_once_per_revolution_angle_error():
    a, phi = 2e-3, 0.7
    enc = _encoder(
        0,
        lines_per_rev=1000,
        edge_position_std_counts=0.0,
        eccentricity_rad=a,
        eccentricity_phase_rad=phi,
        capture_clock_hz=FINE_CLOCK_HZ,
    )
    w = 50.0
    t = np.arange(0.0, 0.4, 2e-5)
    times, counts = enc.edges(t, w * t)
    th = w * times
    # each edge fires where the disc angle (shaft + a sin) reaches its line
    residual = th + a * np.sin(th + phi) - enc.edge_angle(counts + enc.zero_edge)
    assert np.max(np.abs(residual)) < 1e-9
    # a whole revolution of edges cancels it: 2 pi over the time of 1000 edges
    period = times[1000:] - times[:-1000]
    np.testing.assert_allclose(2 * math.pi / period, w, rtol=1e-9)


def test_capture_clock_quantises_edge_times_down_to_its_tick():
    kw = dict(lines_per_rev=512, edge_position_std_counts=0.01)
    t = np.arange(0.0, 0.05, 5e-5)
    th = 170.0 * t
    coarse, c1 = _encoder(5, capture_clock_hz=10e6, **kw).edges(t, th)
    fine, c2 = _encoder(5, capture_clock_hz=FINE_CLOCK_HZ, **kw).edges(t, th)
    np.testing.assert_array_equal(c1, c2)
    ticks = coarse * 10e6
    np.testing.assert_allclose(ticks, np.round(ticks), atol=1e-6)
    late = fine - coarse
    assert late.min() >= -1e-12 and late.max() < 1e-7
    # the rounding is uniform over one tick: mean half a tick
    assert abs(late.mean() - 0.5e-7) < 4 * 1e-7 / math.sqrt(12 * late.size)


def test_no_counts_missed_below_the_rate_all_missed_above():
    lines, f_max = 100, 1000.0
    t = np.arange(0.0, 1.0, 1e-4)
    for edge_rate, lost in ((0.99 * f_max, 0), (1.01 * f_max, None)):
        enc = IncrementalEncoder(
            EncoderParams(
                lines_per_rev=lines,
                max_count_rate_hz=f_max,
                eccentricity_rad=0.0,
                edge_position_std_counts=0.0,
            ),
            np.random.default_rng(0),
        )
        th = 2 * math.pi * edge_rate / lines * t + 1e-6
        physical = int(np.floor(th[-1] / enc.params.rad_per_count))
        got = enc.counts(th, t)[-1]
        if lost == 0:
            assert got == physical
        else:
            # every edge follows the previous one too closely, except the first
            assert got == 1
            assert physical > 900


def test_uneven_lines_lose_some_counts_near_the_rate():
    enc = _encoder(
        2,
        lines_per_rev=500,
        edge_position_std_counts=0.05,
        eccentricity_rad=0.0,
        max_count_rate_hz=1000.0,
    )
    t = np.arange(0.0, 2.0, 1e-4)
    th = 2 * math.pi * 2.0 * t  # 1000 edges/s on average: the short intervals are lost
    d = enc.edge_error_counts
    short = np.mean(np.diff(np.concatenate([d, d[:1]])) < 0)  # intervals below one pitch
    got = enc.counts(th, t)[-1]
    physical = int(np.floor(th[-1] / enc.params.rad_per_count))
    assert 0.4 < short < 0.6
    # an edge is lost when it follows the previous edge by less than 1 / f_max
    assert abs((physical - got) / physical - short) < 0.05


def test_wheel_encoder_gears_the_motor_angle_and_increments_continue():
    p = EncoderParams(lines_per_rev=500).ideal()
    wheel = WheelEncoder(p, 75.0, np.random.default_rng(0))
    ticks = wheel.measure(np.array([0.0, 2 * math.pi + 1e-9]))
    assert ticks[-1] == 500 * 75
    w2 = WheelEncoder(p, 75.0, np.random.default_rng(0))
    angles = np.linspace(0.0, 3.0, 301)
    inc = np.concatenate([w2.increments(angles[:100]), w2.increments(angles[100:])])
    np.testing.assert_array_equal(np.cumsum(inc), wheel.measure(angles))
    np.testing.assert_array_equal(count_increments([5, 7, 7, 4], previous=3), [2, 2, 0, -3])


def test_bad_parameters_and_inputs_raise_clear_errors():
    with pytest.raises(ValueError, match="quadrature_factor"):
        EncoderParams(quadrature_factor=3)
    with pytest.raises(ValueError, match="edge_position_std_counts"):
        EncoderParams(edge_position_std_counts=0.3)
    enc = _encoder()
    with pytest.raises(ValueError, match="strictly increasing"):
        enc.edges(np.array([0.0, 0.0]), np.array([0.0, 1.0]))
    with pytest.raises(ValueError, match="finite"):
        enc.counts(np.array([np.nan]))
    with pytest.raises(ValueError, match="gear_ratio"):
        WheelEncoder(EncoderParams(), 0.0, np.random.default_rng(0))


@settings(max_examples=40, deadline=None)
@given(
    steps=st.lists(st.floats(-0.05, 0.05), min_size=2, max_size=300),
    seed=st.integers(0, 1000),
)
def test_edges_back_and_forth_end_at_the_positional_count(steps, seed):
    """Reversals: every crossing is an edge up or down, so the timed count is the position's."""
    kw = dict(lines_per_rev=256, edge_position_std_counts=0.05, eccentricity_rad=1e-3)
    th = np.cumsum(steps)
    t = np.arange(th.size) * 1e-4
    p = EncoderParams(max_count_rate_hz=math.inf, **kw)
    positional = IncrementalEncoder(p, np.random.default_rng(seed)).counts(th)
    timed = IncrementalEncoder(p, np.random.default_rng(seed))
    np.testing.assert_array_equal(timed.counts(th, t), positional)
    _, edge_counts = IncrementalEncoder(p, np.random.default_rng(seed)).edges(t, th)
    assert np.all(np.abs(np.diff(edge_counts)) == 1)
    if edge_counts.size:
        assert edge_counts[-1] == positional[-1]
