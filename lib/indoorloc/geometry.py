"""Poses, angle wrapping and the two heading conventions.

Inside the library every pose follows the usual robotics convention (REP 103):
x forward, y left, heading ``theta`` in radians, anticlockwise from the +x axis of
the room frame.

The thesis (Sec. 2.1.2.1, Eq. 3-4) measures the heading from the +y axis instead:
its robot starts at (0, 0, 0) *facing +y* and integrates
``X += -V dt sin(theta)``, ``Y += V dt cos(theta)``. Both conventions share the room's
x and y axes; only the heading reference differs by a quarter turn:

    theta_standard = theta_thesis + pi / 2

:func:`thesis_to_standard` and :func:`standard_to_thesis` are the only places
where that offset appears.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = [
    "Pose",
    "angle_diff",
    "compose",
    "inverse",
    "relative",
    "rotation_matrix",
    "standard_to_thesis",
    "thesis_to_standard",
    "transform_points",
    "wrap_angle",
]

THESIS_HEADING_OFFSET_RAD = np.pi / 2
"""Heading of the thesis's zero (facing +y) in the standard convention."""


def wrap_angle(angle_rad):
    """Wrap angles to [-pi, pi).

    Works on scalars and arrays; the result has the input's shape.
    """
    if type(angle_rad) is float:  # the same floor modulo as np.mod, without numpy's round trip
        return (angle_rad + math.pi) % (2.0 * math.pi) - math.pi
    wrapped = np.mod(np.asarray(angle_rad, dtype=float) + np.pi, 2.0 * np.pi) - np.pi
    return float(wrapped) if np.ndim(wrapped) == 0 else wrapped


def angle_diff(a_rad, b_rad):
    """Smallest signed difference ``a - b``, wrapped to [-pi, pi)."""
    return wrap_angle(np.asarray(a_rad) - np.asarray(b_rad))


def rotation_matrix(theta_rad: float) -> np.ndarray:
    """2x2 rotation matrix for an anticlockwise rotation by ``theta_rad``."""
    c, s = np.cos(theta_rad), np.sin(theta_rad)
    return np.array([[c, -s], [s, c]])


@dataclass(frozen=True)
class Pose:
    """A planar pose: position in metres, heading in radians (standard convention)."""

    x_m: float = 0.0
    y_m: float = 0.0
    theta_rad: float = 0.0

    def as_array(self) -> np.ndarray:
        return np.array([self.x_m, self.y_m, self.theta_rad])

    @classmethod
    def from_array(cls, xyt) -> Pose:
        x, y, t = (float(v) for v in xyt)
        return cls(x, y, t)

    def __matmul__(self, other: Pose) -> Pose:
        """``a @ b``: pose ``b`` (given in frame ``a``) expressed in ``a``'s parent frame."""
        return Pose.from_array(compose(self.as_array(), other.as_array()))


def compose(a, b) -> np.ndarray:
    """Compose poses: ``b`` expressed in frame ``a`` -> expressed in ``a``'s parent.

    Accepts arrays of shape (3,) or (N, 3) for either argument (broadcast).
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    x = a[..., 0] + c * b[..., 0] - s * b[..., 1]
    y = a[..., 1] + s * b[..., 0] + c * b[..., 1]
    t = wrap_angle(a[..., 2] + b[..., 2])
    return np.stack([x, y, np.asarray(t)], axis=-1)


def inverse(a) -> np.ndarray:
    """Inverse pose, so that ``compose(a, inverse(a))`` is the identity."""
    a = np.asarray(a, dtype=float)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    x = -(c * a[..., 0] + s * a[..., 1])
    y = s * a[..., 0] - c * a[..., 1]
    return np.stack([x, y, np.asarray(wrap_angle(-a[..., 2]))], axis=-1)


def relative(a, b) -> np.ndarray:
    """Pose of ``b`` seen from ``a`` (both in the same parent frame)."""
    return compose(inverse(a), b)


def transform_points(pose, points_xy) -> np.ndarray:
    """Map points (N, 2) from the frame ``pose`` into its parent frame."""
    pose = np.asarray(pose, dtype=float)
    pts = np.atleast_2d(np.asarray(points_xy, dtype=float))
    return pts @ rotation_matrix(pose[2]).T + pose[:2]


def thesis_to_standard(pose_thesis) -> np.ndarray:
    """Convert (x, y, theta) from the thesis's heading convention (0 = facing +y)."""
    p = np.array(pose_thesis, dtype=float)
    p[..., 2] = wrap_angle(p[..., 2] + THESIS_HEADING_OFFSET_RAD)
    return p


def standard_to_thesis(pose_standard) -> np.ndarray:
    """Convert (x, y, theta) to the thesis's heading convention (0 = facing +y)."""
    p = np.array(pose_standard, dtype=float)
    p[..., 2] = wrap_angle(p[..., 2] - THESIS_HEADING_OFFSET_RAD)
    return p
