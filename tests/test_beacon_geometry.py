"""The ``beacon_geometry`` block (Eq. B1-B2) against the Northstar model it stands for."""

from __future__ import annotations

import math

import numpy as np

from indoorloc.fusion.ekf import BeaconGeometryParams
from indoorloc.fusion.ekf.options import BeaconGeometry
from indoorloc.sensors.northstar import Northstar, NorthstarParams, Projector


def _block(s: float, g: float) -> tuple[BeaconGeometry, np.ndarray]:
    b = BeaconGeometry(BeaconGeometryParams())
    b.index = 3  # after a pose, as in a filter
    b.spot_separation_m = 1.0  # what prior() reads from a log's meta
    return b, np.array([0.0, 0.0, 0.0, s, g])


def _predict(b, x, p):
    H = np.zeros((3, 5))
    H[:, :3] = np.eye(3)  # the pose states predict the fix directly
    return b.beacon(x, tuple(p), H)


def test_eq_b1_is_the_detector_that_misjudges_its_spots_heights():
    # a noise-free detector whose two spots are 3 cm and -2 cm off the height it assumes
    par = NorthstarParams(
        centroid_noise_units=1e-9, halo_offset_sigma_m=0.0, projector_tilt_sigma_rad=0.0,
        detector_yaw_sigma_rad=0.0, ceiling_flatness_sigma_m=0.0, sign_flip_max_prob=0.0,
    )  # fmt: skip
    ns = Northstar(par, [Projector()], np.random.default_rng(0))
    h = par.height_above_detector_m
    true_heights = np.array([h + 0.03, h - 0.02])
    ns.spot_height_m = true_heights[None, :]
    d = h / true_heights - 1.0  # the factor each spot's offset is misjudged by, less one
    b, x = _block(s=d.mean(), g=(d[1] - d[0]) / par.spot_separation_m)
    rng = np.random.default_rng(1)
    poses = np.column_stack([rng.uniform(-1.5, 1.5, (40, 2)), rng.uniform(-math.pi, math.pi, 40)])
    fixes = ns.measure(0.1 * np.arange(40), poses)
    assert len(fixes) == 40
    worst_plain = worst_b1 = 0.0
    for p, (_, f) in zip(poses, fixes.iterrows(), strict=True):
        (zx, zy, zt), _ = _predict(b, x, p)
        worst_b1 = max(worst_b1, math.hypot(zx - f["x"], zy - f["y"]),
                       abs(math.remainder(zt - f["theta"], math.tau)))  # fmt: skip
        worst_plain = max(worst_plain, math.hypot(p[0] - f["x"], p[1] - f["y"]))
    assert worst_plain > 0.02  # the misjudged heights move the fixes by centimetres
    assert worst_b1 < 1.5e-3  # Eq. B1 leaves what is second order in d (and the rounding)


def test_the_jacobian_is_the_derivative_of_eq_b1():
    b, x = _block(s=0.008, g=-0.015)
    p = np.array([1.2, -0.7, 0.4])

    def full(v):  # v = (px, py, ptheta, s, g)
        xx = np.concatenate([[0.0, 0.0, 0.0], v[3:]])
        return np.array(_predict(b, xx, v[:3])[0])

    v0 = np.concatenate([p, x[3:]])
    _, H = _predict(b, x, p)
    num = np.empty((3, 5))
    for k in range(5):
        e = np.zeros(5)
        e[k] = 1e-6
        num[:, k] = (full(v0 + e) - full(v0 - e)) / 2e-6
    np.testing.assert_allclose(H, num, atol=1e-8)


def test_priors_follow_eq_b2_and_the_logs_stated_geometry():
    p = BeaconGeometryParams(spot_height_std_m=0.02)
    meta = {"sensors": {"beacon": {"params": {"ceiling_height_m": 3.0, "detector_height_m": 0.5,
                                              "spot_separation_m": 2.0}}}}  # fmt: skip
    s, g = p.priors(meta)
    assert math.isclose(s, 0.02 / 2.5 / math.sqrt(2.0)) and math.isclose(
        g, math.sqrt(2) * 0.008 / 2
    )
    assert p.priors(None) == p.priors({})  # no statement: the reference installation
