"""Known obstacles in the lab: axis-aligned boxes inside a walled rectangle.

What the planner needs (a clearance, the distance from a point to the nearest obstacle
or wall) and what the sonar model needs (segments to cast rays against,
:func:`indoorloc.sensors.sonar.segments_ray_cast`) come from the same description.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..sensors.sonar import box_segments, segments_ray_cast

__all__ = ["Box", "ObstacleMap"]


@dataclass(frozen=True)
class Box:
    """An axis-aligned rectangular obstacle (metres, room frame)."""

    x_min_m: float
    y_min_m: float
    x_max_m: float
    y_max_m: float

    def __post_init__(self):
        if not (self.x_min_m < self.x_max_m and self.y_min_m < self.y_max_m):
            raise ValueError(f"Box: need x_min < x_max and y_min < y_max, got {self}")

    def distance(self, points_xy) -> np.ndarray:
        """Euclidean distance from points (N, 2) to the box (0 inside)."""
        p = np.atleast_2d(np.asarray(points_xy, dtype=float))
        centre = np.array([self.x_min_m + self.x_max_m, self.y_min_m + self.y_max_m]) / 2
        half = np.array([self.x_max_m - self.x_min_m, self.y_max_m - self.y_min_m]) / 2
        return np.linalg.norm(np.maximum(np.abs(p - centre) - half, 0.0), axis=1)

    def segments(self) -> np.ndarray:
        return box_segments(self.x_min_m, self.y_min_m, self.x_max_m, self.y_max_m)


@dataclass(frozen=True)
class ObstacleMap:
    """A walled room (``bounds``: x_min, y_min, x_max, y_max) with boxes in it.

    The default room is the thesis's 4 m x 4 m lab floor centred on the origin.
    """

    boxes: tuple[Box, ...] = ()
    bounds_m: tuple[float, float, float, float] = (-2.0, -2.0, 2.0, 2.0)
    _cast: object = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        x0, y0, x1, y1 = self.bounds_m
        if not (x0 < x1 and y0 < y1):
            raise ValueError(f"ObstacleMap.bounds_m must be (x_min, y_min, x_max, y_max): {self}")
        segs = [box_segments(*self.bounds_m)] + [b.segments() for b in self.boxes]
        object.__setattr__(self, "_cast", segments_ray_cast(np.concatenate(segs)))

    def clearance(self, points_xy) -> np.ndarray:
        """Distance (m) from points (N, 2) to the nearest box or wall; <= 0 outside the room.

        1-Lipschitz in the point, which is what the planner's guarantees rest on.
        """
        p = np.atleast_2d(np.asarray(points_xy, dtype=float))
        x0, y0, x1, y1 = self.bounds_m
        walls = np.min(np.stack([p[:, 0] - x0, x1 - p[:, 0], p[:, 1] - y0, y1 - p[:, 1]]), axis=0)
        if not self.boxes:
            return walls
        boxes = np.min(np.stack([b.distance(p) for b in self.boxes]), axis=0)
        return np.minimum(walls, boxes)

    def segment_clearance(self, a_xy, b_xy, step_m: float = 0.01) -> float:
        """A lower bound on the clearance along the segment a-b.

        Sampled every ``step_m`` or closer; every point is within ``step/2`` of a sample
        and the clearance is 1-Lipschitz, so the minimum over samples minus ``step/2``
        bounds the true minimum from below.
        """
        a, b = np.asarray(a_xy, dtype=float), np.asarray(b_xy, dtype=float)
        n = max(1, int(np.ceil(np.linalg.norm(b - a) / step_m)))
        s = np.linspace(0.0, 1.0, n + 1)[:, None]
        step = np.linalg.norm(b - a) / n
        return float(self.clearance(a + s * (b - a)).min() - step / 2.0)

    def ray_cast(self, origins, directions, max_range_m: float) -> np.ndarray:
        """Sonar ray casts against walls and boxes (see :mod:`indoorloc.sensors.sonar`)."""
        return self._cast(origins, directions, max_range_m)
