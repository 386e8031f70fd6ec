"""The Pioneer 3-DX's front sonar ring: eight ultrasonic range finders.

The thesis's safe mode (Sec. 3.2) reads them to stop 100 mm short of obstacles. Each
transducer reports the distance to the *nearest* echo inside its beam, so a sonar is
modelled as a fan of rays across the beam whose shortest hit is the range, plus noise,
clipped to the working range.

The world supplies the geometry as a ``ray_cast(origins, directions, max_range_m)``
callable (PyBullet ray tests in the 3D simulator); :func:`segments_ray_cast` builds one
from 2D wall and box segments.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..geometry import rotation_matrix

__all__ = ["RayCast", "SonarParams", "SonarRing", "box_segments", "segments_ray_cast"]

RayCast = Callable[[np.ndarray, np.ndarray, float], np.ndarray]
"""``ray_cast(origins (K, 2), directions (K, 2) unit, max_range_m) -> distances (K,)``;
``max_range_m`` where a ray hits nothing."""


@dataclass(frozen=True)
class SonarParams:
    """The front ring of a P3-DX. Index i here is ARIA's sonar number 7 - i (right to left)."""

    mount_angles_rad: tuple[float, ...] = tuple(
        math.radians(a) for a in (-90.0, -50.0, -30.0, -10.0, 10.0, 30.0, 50.0, 90.0)
    )
    """Pointing direction of each transducer in the robot frame (P3-DX front ring)."""
    mount_xy_m: tuple[tuple[float, float], ...] = (
        (0.069, -0.136),
        (0.114, -0.119),
        (0.148, -0.078),
        (0.166, -0.027),
        (0.166, 0.027),
        (0.148, 0.078),
        (0.114, 0.119),
        (0.069, 0.136),
    )
    """Transducer positions on the front of the body, robot frame (ARIA p3dx parameters)."""
    beam_half_width_rad: float = math.radians(12.5)
    """Half-width of the sound cone within which an echo is returned (about 25 deg total)."""
    rays_per_beam: int = 7
    """Rays cast across the beam; the nearest hit is the range (odd: one ray on axis)."""
    min_range_m: float = 0.1
    """Ring-down blanking: closer echoes read as this."""
    max_range_m: float = 5.0
    """No echo within this reads as this (ARIA reports 5000 mm)."""
    noise_sigma_m: float = 0.01
    """Constant part of the range noise (time-of-flight jitter)."""
    noise_sigma_rel: float = 0.01
    """Part of the range noise proportional to range (speed-of-sound variation, ~1 %)."""
    rate_hz: float = 25.0 / 8.0
    """Update rate of the whole ring: transducers fire in turn at 25 Hz (40 ms each)."""

    def __post_init__(self):
        if len(self.mount_angles_rad) != len(self.mount_xy_m):
            raise ValueError("SonarParams: one mount position per mount angle")
        if not 0 < self.min_range_m < self.max_range_m:
            raise ValueError("SonarParams: need 0 < min_range_m < max_range_m")
        if self.rays_per_beam < 1 or self.beam_half_width_rad < 0:
            raise ValueError("SonarParams: rays_per_beam >= 1 and beam_half_width_rad >= 0")

    @property
    def n_sonars(self) -> int:
        return len(self.mount_angles_rad)


class SonarRing:
    """The ring of sonars; :meth:`measure` gives one reading per transducer."""

    def __init__(self, params: SonarParams, rng: np.random.Generator):
        self.params = params
        self.rng = rng
        offsets = (
            np.linspace(-1.0, 1.0, params.rays_per_beam) * params.beam_half_width_rad
            if params.rays_per_beam > 1
            else np.zeros(1)
        )
        # (n_sonars, rays) ray angles in the robot frame
        self._ray_angles = np.asarray(params.mount_angles_rad)[:, None] + offsets[None, :]

    def true_ranges(self, pose_xyt, ray_cast: RayCast) -> np.ndarray:
        """Noise-free range of each sonar: nearest hit within its beam, shape (n_sonars,)."""
        pose = np.asarray(pose_xyt, dtype=float)
        if pose.shape != (3,):
            raise ValueError(f"pose_xyt must have shape (3,), got {pose.shape}")
        p = self.params
        origins = np.asarray(p.mount_xy_m) @ rotation_matrix(pose[2]).T + pose[:2]
        angles = self._ray_angles + pose[2]
        dirs = np.stack([np.cos(angles), np.sin(angles)], axis=-1).reshape(-1, 2)
        k = p.rays_per_beam
        dist = np.asarray(ray_cast(np.repeat(origins, k, axis=0), dirs, p.max_range_m), float)
        if dist.shape != (len(dirs),):
            raise ValueError(f"ray_cast returned shape {dist.shape}, expected ({len(dirs)},)")
        return np.clip(dist.reshape(p.n_sonars, k).min(axis=1), 0.0, p.max_range_m)

    def measure(self, pose_xyt, ray_cast: RayCast) -> np.ndarray:
        """Ranges (m) of the ring at robot pose (x, y, theta), shape (n_sonars,).

        An echo gets Gaussian noise of std ``noise_sigma_m + noise_sigma_rel * range``;
        readings are clipped to [min_range_m, max_range_m] and "no echo" is
        ``max_range_m`` exactly.
        """
        p = self.params
        r = self.true_ranges(pose_xyt, ray_cast)
        z = self.rng.standard_normal(r.size)
        echo = r < p.max_range_m
        noisy = r + (p.noise_sigma_m + p.noise_sigma_rel * r) * z
        return np.where(echo, np.clip(noisy, p.min_range_m, p.max_range_m), p.max_range_m)


def segments_ray_cast(segments) -> RayCast:
    """A ``ray_cast`` for 2D obstacles given as line segments.

    Parameters
    ----------
    segments : array (M, 2, 2)
        Segment end points ``[[x0, y0], [x1, y1]]`` in the world frame, metres.

    Returns
    -------
    callable
        ``ray_cast(origins (K, 2), directions (K, 2), max_range_m) -> (K,)``: distance
        along each ray to the first segment it crosses, ``max_range_m`` if none is
        nearer. Vectorised over rays and segments (K x M).
    """
    seg = np.asarray(segments, dtype=float)
    if seg.ndim != 3 or seg.shape[1:] != (2, 2):
        raise ValueError(f"segments must have shape (M, 2, 2), got {seg.shape}")
    a = seg[:, 0, :]
    e = seg[:, 1, :] - a

    def ray_cast(origins, directions, max_range_m: float) -> np.ndarray:
        o = np.atleast_2d(np.asarray(origins, dtype=float))
        d = np.atleast_2d(np.asarray(directions, dtype=float))
        # o + t d = a + u e  ->  solve the 2x2 system per (ray, segment) by cross products
        denom = _cross(d[:, None, :], e[None, :, :])
        w = a[None, :, :] - o[:, None, :]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = _cross(w, e[None, :, :]) / denom
            u = _cross(w, d[:, None, :]) / denom
        hit = (np.abs(denom) > 1e-12) & (t >= 0) & (u >= 0) & (u <= 1)
        t = np.where(hit, t, np.inf)
        return np.minimum(t.min(axis=1, initial=np.inf), max_range_m)

    return ray_cast


def _cross(p, q):
    """z-component of the 2D cross product, broadcast over leading axes."""
    return p[..., 0] * q[..., 1] - p[..., 1] * q[..., 0]


def box_segments(x_min: float, y_min: float, x_max: float, y_max: float) -> np.ndarray:
    """The four sides of an axis-aligned rectangle as segments (4, 2, 2), e.g. a room's walls."""
    c = np.array([[x_min, y_min], [x_max, y_min], [x_max, y_max], [x_min, y_max]])
    return np.stack([c, np.roll(c, -1, axis=0)], axis=1)
