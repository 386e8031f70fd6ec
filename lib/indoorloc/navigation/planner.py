"""Planning around known obstacles: the thesis's future work (Sec. 5), done with A*.

1. :func:`build_grid`: an occupancy grid over the room. A cell is blocked when its
   centre is closer to an obstacle than the robot's radius plus a margin plus half a
   cell diagonal. Since every point of a move between 8-neighbours is within half a
   diagonal of one of its two centres and the clearance is 1-Lipschitz, *every point*
   of a grid path then keeps at least ``robot_radius_m + margin_m`` from the obstacles
   (this is the inflation by the robot's radius, done on exact distances).
2. :func:`astar`: A* (Hart, Nilsson, Raphael 1968) on the 8-connected grid with the
   octile distance as heuristic, which is admissible and consistent, so the path is a
   shortest one on the grid. Written here because scipy has Dijkstra but no A*; the
   tests check the lengths against ``scipy.sparse.csgraph.dijkstra``.
3. :func:`shortcut`: drop grid vertices while the straight segment between the kept
   ones keeps the same clearance (checked with a certified lower bound), which removes
   the grid's zig-zags.
4. :func:`path_to_mission`: the smoothed path as 25 cm go-to-pose legs without dwell,
   driven by the thesis's controller (:mod:`.mission`).
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass

import numpy as np

from .obstacles import ObstacleMap

__all__ = [
    "OccupancyGrid",
    "PlannerParams",
    "astar",
    "build_grid",
    "path_length",
    "plan_path",
    "shortcut",
]

SQRT2 = math.sqrt(2.0)
# 8-connected moves (di, dj) and their lengths in cells
MOVES = tuple((di, dj, SQRT2 if di and dj else 1.0) for di in (-1, 0, 1) for dj in (-1, 0, 1))
MOVES = tuple(m for m in MOVES if m[0] or m[1])


@dataclass(frozen=True)
class PlannerParams:
    """Grid and safety distances of the planner."""

    resolution_m: float = 0.05
    """Cell size: 5 cm, a tenth of the thesis's 0.5 m floor grid (Fig. 32)."""
    robot_radius_m: float = 0.5 * math.hypot(0.485, 0.381)
    """Radius of the circle around the P3-DX's 485 mm x 381 mm body (0.31 m)."""
    margin_m: float = 0.05
    """Extra clearance: room for the controller's deviation from the straight legs."""
    shortcut_step_m: float = 0.01
    """Sampling step of the clearance check of a shortcut."""

    @property
    def clearance_m(self) -> float:
        return self.robot_radius_m + self.margin_m


@dataclass(frozen=True)
class OccupancyGrid:
    """Cells (i, j) = (row along y, column along x); cell centres at origin + (j, i) h."""

    blocked: np.ndarray
    """(ny, nx) bool."""
    origin_xy_m: tuple[float, float]
    """Centre of cell (0, 0)."""
    resolution_m: float

    @property
    def shape(self) -> tuple[int, int]:
        return self.blocked.shape

    def centre(self, cells) -> np.ndarray:
        """Centres (N, 2) of cells (N, 2) given as (i, j)."""
        c = np.atleast_2d(np.asarray(cells, dtype=float))
        return np.asarray(self.origin_xy_m) + c[:, ::-1] * self.resolution_m

    def cell(self, xy) -> tuple[int, int]:
        """Cell (i, j) whose centre is nearest to the point ``xy``."""
        j, i = np.rint((np.asarray(xy, dtype=float) - self.origin_xy_m) / self.resolution_m)
        return int(i), int(j)

    def inside(self, cell) -> bool:
        return 0 <= cell[0] < self.shape[0] and 0 <= cell[1] < self.shape[1]


def build_grid(obstacles: ObstacleMap, params: PlannerParams | None = None) -> OccupancyGrid:
    """Occupancy grid of the room with obstacles inflated (module docstring, step 1)."""
    params = params or PlannerParams()
    h = params.resolution_m
    x0, y0, x1, y1 = obstacles.bounds_m
    xs = np.arange(x0 + h / 2, x1, h)
    ys = np.arange(y0 + h / 2, y1, h)
    gx, gy = np.meshgrid(xs, ys)
    clearance = obstacles.clearance(np.column_stack([gx.ravel(), gy.ravel()]))
    blocked = clearance.reshape(gx.shape) < params.clearance_m + h * SQRT2 / 2
    return OccupancyGrid(blocked, (float(xs[0]), float(ys[0])), h)


def astar(grid: OccupancyGrid, start, goal) -> list[tuple[int, int]] | None:
    """Shortest 8-connected path of free cells from ``start`` to ``goal`` (cells (i, j)).

    Returns the cells from start to goal, or None if the goal cannot be reached.
    Cost of a move: 1 (straight) or sqrt(2) (diagonal), in cells.
    """
    start, goal = tuple(start), tuple(goal)
    for name, c in (("start", start), ("goal", goal)):
        if not grid.inside(c) or grid.blocked[c]:
            raise ValueError(f"astar: {name} cell {c} is outside the grid or blocked")
    blocked = grid.blocked
    ny, nx = grid.shape

    def h(c):  # octile distance: exact on an empty grid, so admissible and consistent
        di, dj = abs(c[0] - goal[0]), abs(c[1] - goal[1])
        return max(di, dj) + (SQRT2 - 1.0) * min(di, dj)

    g = {start: 0.0}
    parent: dict = {start: None}
    # (f, tie-break counter, cell): the counter keeps the heap from comparing cells
    heap = [(h(start), 0, start)]
    count = 0
    closed = set()
    while heap:
        _, _, c = heapq.heappop(heap)
        if c in closed:
            continue
        if c == goal:
            path = []
            while c is not None:
                path.append(c)
                c = parent[c]
            return path[::-1]
        closed.add(c)
        for di, dj, cost in MOVES:
            n = (c[0] + di, c[1] + dj)
            if not (0 <= n[0] < ny and 0 <= n[1] < nx) or blocked[n] or n in closed:
                continue
            gn = g[c] + cost
            if gn < g.get(n, math.inf):
                g[n] = gn
                parent[n] = c
                count += 1
                heapq.heappush(heap, (gn + h(n), count, n))
    return None


def path_length(points_xy) -> float:
    p = np.asarray(points_xy, dtype=float)
    return float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1)))


def shortcut(points_xy, obstacles: ObstacleMap, clearance_m: float, step_m: float = 0.01):
    """Greedy shortcutting: from each kept vertex jump to the farthest one in sight.

    "In sight" means the certified clearance of the straight segment
    (:meth:`ObstacleMap.segment_clearance`) is at least ``clearance_m``. The next vertex
    is always in sight (the input's own segments are taken as certified, which
    :func:`plan_path` ensures). The result is never longer than the input (triangle
    inequality) and keeps its end points.
    """
    p = np.asarray(points_xy, dtype=float)
    keep = [0]
    i = 0
    while i < len(p) - 1:
        j = len(p) - 1
        while j > i + 1 and obstacles.segment_clearance(p[i], p[j], step_m) < clearance_m:
            j -= 1
        keep.append(j)
        i = j
    return p[keep]


def plan_path(obstacles: ObstacleMap, start_xy, goal_xy, params: PlannerParams | None = None):
    """A* on the inflated grid, then shortcutting: a polyline (N, 2) from start to goal.

    The end points are the exact start and goal; they must themselves keep the
    clearance (the robot cannot start inside an inflated obstacle). Every segment of
    the result keeps ``params.clearance_m`` from the obstacles (certified: grid moves
    by the inflation, connectors and shortcuts by :meth:`ObstacleMap.segment_clearance`).
    Raises ValueError when no path exists.
    """
    params = params or PlannerParams()
    for name, xy in (("start", start_xy), ("goal", goal_xy)):
        c = float(obstacles.clearance(xy)[0])
        if c < params.clearance_m:
            raise ValueError(
                f"plan_path: {name} {tuple(xy)} is {c:.3f} m from an obstacle; "
                f"the robot needs {params.clearance_m:.3f} m"
            )
    grid = build_grid(obstacles, params)
    C, step = params.clearance_m, params.shortcut_step_m
    first = _nearest_visible_free(grid, obstacles, start_xy, C, step)
    last = _nearest_visible_free(grid, obstacles, goal_xy, C, step)
    cells = astar(grid, first, last)
    if cells is None:
        raise ValueError(f"plan_path: no path from {tuple(start_xy)} to {tuple(goal_xy)}")
    pts = np.vstack([start_xy, grid.centre(cells), goal_xy])
    return shortcut(pts, obstacles, C, step)


def _nearest_visible_free(grid: OccupancyGrid, obstacles, xy, clearance_m, step_m):
    """The free cell nearest to ``xy`` whose straight connection keeps the clearance.

    (The point's own cell may be blocked by the half-diagonal allowance even though the
    point itself has the clearance; the connector is then checked like a shortcut, so
    that every segment of the final path is certified.)
    """
    free = np.argwhere(~grid.blocked)
    if len(free) == 0:
        raise ValueError("plan_path: every cell of the grid is blocked")
    xy = np.asarray(xy, dtype=float)
    order = np.argsort(np.linalg.norm(grid.centre(free) - xy, axis=1))
    for k in order[:400]:  # 400 cells: a 1 m square at 5 cm; beyond that, give up
        centre = grid.centre(free[k])[0]
        if obstacles.segment_clearance(xy, centre, step_m) >= clearance_m:
            return tuple(int(v) for v in free[k])
    raise ValueError(f"plan_path: no free grid cell in sight of {tuple(xy)}")
