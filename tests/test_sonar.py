"""Sonar ring against analytic distances to walls."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from indoorloc.geometry import rotation_matrix
from indoorloc.sensors.sonar import SonarParams, SonarRing, box_segments, segments_ray_cast

P = SonarParams()
WALL_X = 2.0
WALL = segments_ray_cast(np.array([[[WALL_X, -50.0], [WALL_X, 50.0]]]))


def test_range_to_a_wall_is_the_nearest_ray_of_the_fan():
    ring = SonarRing(P, np.random.default_rng(0))
    got = ring.true_ranges([0.0, 0.0, 0.0], WALL)
    offsets = np.linspace(-1, 1, P.rays_per_beam) * P.beam_half_width_rad
    for i, (a, (mx, _)) in enumerate(zip(P.mount_angles_rad, P.mount_xy_m, strict=True)):
        c = np.cos(a + offsets)
        along = np.where(c > 0, (WALL_X - mx) / np.where(c > 0, c, 1.0), np.inf)
        expected = min(along.min(), P.max_range_m)
        assert got[i] == pytest.approx(expected, abs=1e-12)
    # the two side sonars look along the wall: no echo within 5 m
    assert got[0] == got[-1] == P.max_range_m


def test_a_wide_beam_sees_the_perpendicular_distance():
    # with the normal inside the beam and many rays, the nearest echo is the normal
    p = replace(P, rays_per_beam=401)
    got = SonarRing(p, np.random.default_rng(0)).true_ranges([0.0, 0.0, 0.0], WALL)
    for i in (2, 3, 4, 5):  # +-10 deg: normal inside the beam; +-30 deg: beam edge nearest
        mx = P.mount_xy_m[i][0]
        perpendicular = WALL_X - mx
        a = abs(P.mount_angles_rad[i])
        edge = a - P.beam_half_width_rad
        expected = perpendicular if edge <= 0 else perpendicular / math.cos(edge)
        assert got[i] == pytest.approx(expected, rel=1e-5)


def test_noise_has_the_stated_mean_and_spread():
    ring = SonarRing(P, np.random.default_rng(1))
    pose = [0.0, 0.0, 0.0]
    true = ring.true_ranges(pose, WALL)
    reads = np.array([ring.measure(pose, WALL) for _ in range(4000)])
    i = 3  # sonar at -10 deg, about 1.84 m away
    sigma = P.noise_sigma_m + P.noise_sigma_rel * true[i]
    assert reads[:, i].mean() == pytest.approx(true[i], abs=4 * sigma / math.sqrt(4000))
    assert reads[:, i].std(ddof=1) == pytest.approx(sigma, rel=4 / math.sqrt(2 * 4000))
    # no echo stays exactly at the maximum range
    assert np.all(reads[:, 0] == P.max_range_m)


def test_close_obstacles_read_the_minimum_range():
    close = segments_ray_cast(np.array([[[0.2, -1.0], [0.2, 1.0]]]))
    reads = SonarRing(P, np.random.default_rng(2)).measure([0.0, 0.0, 0.0], close)
    assert reads[3] == reads[4] == P.min_range_m


@settings(max_examples=60, deadline=None)
@given(
    x=st.floats(-1.8, 1.8),
    y=st.floats(-1.8, 1.8),
    theta=st.floats(-math.pi, math.pi),
)
def test_single_rays_in_a_box_room_match_the_slab_distance(x, y, theta):
    # one ray per sonar, zero width: each range is the exit distance from a 4 m x 4 m room
    p = replace(P, rays_per_beam=1, beam_half_width_rad=0.0)
    got = SonarRing(p, np.random.default_rng(0)).true_ranges(
        [x, y, theta], segments_ray_cast(box_segments(-2, -2, 2, 2))
    )
    origins = np.asarray(p.mount_xy_m) @ rotation_matrix(theta).T + [x, y]
    for o, a, r in zip(origins, p.mount_angles_rad, got, strict=True):
        if np.any(np.abs(o) >= 2):
            continue  # transducer outside the room: the analytic exit distance does not apply
        d = np.array([math.cos(a + theta), math.sin(a + theta)])
        with np.errstate(divide="ignore"):
            exits = np.where(d > 0, (2 - o) / d, np.where(d < 0, (-2 - o) / d, np.inf))
        assert r == pytest.approx(min(exits.min(), p.max_range_m), abs=1e-9)


def test_bad_shapes_are_clear_errors():
    with pytest.raises(ValueError, match="segments"):
        segments_ray_cast(np.zeros((3, 2)))
    with pytest.raises(ValueError, match="pose_xyt"):
        SonarRing(P, np.random.default_rng(0)).measure([0.0, 0.0], WALL)
