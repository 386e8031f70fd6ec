"""A* on the occupancy grid: optimal against scipy's Dijkstra, and clear of the obstacles."""

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from indoorloc.navigation.obstacles import Box, ObstacleMap
from indoorloc.navigation.planner import (
    MOVES,
    OccupancyGrid,
    PlannerParams,
    astar,
    build_grid,
    path_length,
    plan_path,
)

LAB = ObstacleMap(
    boxes=(
        Box(-0.8, -0.9, -0.4, 1.0),  # a long table
        Box(0.6, 0.6, 1.1, 2.0),  # a cupboard against the wall
        Box(0.3, -1.2, 0.7, -0.8),  # a crate
    )
)


def grid_graph(grid: OccupancyGrid):
    """The same 8-connected graph as a sparse matrix, for scipy's Dijkstra."""
    ny, nx = grid.shape
    idx = np.arange(ny * nx).reshape(ny, nx)
    rows, cols, w = [], [], []
    for di, dj, cost in MOVES:
        for i in range(ny):
            for j in range(nx):
                n = (i + di, j + dj)
                if 0 <= n[0] < ny and 0 <= n[1] < nx and not grid.blocked[i, j]:
                    if not grid.blocked[n]:
                        rows.append(idx[i, j])
                        cols.append(idx[n])
                        w.append(cost)
    return coo_matrix((w, (rows, cols)), shape=(ny * nx, ny * nx)).tocsr(), idx


def cells_length(cells) -> float:
    return sum(math.hypot(a[0] - b[0], a[1] - b[1]) for a, b in itertools.pairwise(cells))


@settings(max_examples=60, deadline=None)
@given(
    st.integers(4, 12), st.integers(4, 12), st.floats(0.0, 0.45), st.integers(0, 2**32 - 1)
)  # fmt: skip
def test_astar_length_equals_dijkstra_on_random_grids(ny, nx, density, seed):
    rng = np.random.default_rng(seed)
    blocked = rng.random((ny, nx)) < density
    free = np.argwhere(~blocked)
    if len(free) < 2:
        return
    s, g = (tuple(int(v) for v in free[k]) for k in rng.choice(len(free), 2, replace=False))
    grid = OccupancyGrid(blocked, (0.0, 0.0), 1.0)
    graph, idx = grid_graph(grid)
    ref = dijkstra(graph, indices=idx[s])[idx[g]]
    cells = astar(grid, s, g)
    if not np.isfinite(ref):
        assert cells is None
        return
    assert cells[0] == s and cells[-1] == g
    assert all(not blocked[c] for c in cells)
    assert all(max(abs(a[0] - b[0]), abs(a[1] - b[1])) == 1 for a, b in itertools.pairwise(cells))
    assert cells_length(cells) == pytest.approx(ref, abs=1e-9)


def test_astar_on_an_empty_grid_is_the_octile_distance():
    grid = OccupancyGrid(np.zeros((20, 30), bool), (0.0, 0.0), 1.0)
    cells = astar(grid, (2, 3), (15, 27))
    assert cells_length(cells) == pytest.approx(13 * math.sqrt(2) + 11)


def test_every_point_of_a_grid_path_keeps_the_inflated_clearance():
    params = PlannerParams()
    grid = build_grid(LAB, params)
    start, goal = grid.cell((-1.5, -1.5)), grid.cell((1.5, 1.4))
    cells = astar(grid, start, goal)
    pts = grid.centre(cells)
    worst = min(LAB.segment_clearance(a, b, 0.002) for a, b in itertools.pairwise(pts))
    assert worst >= params.clearance_m


def test_the_grid_blocks_exactly_the_cells_too_close_to_an_obstacle():
    params = PlannerParams()
    grid = build_grid(LAB, params)
    ny, nx = grid.shape
    centres = grid.centre(np.argwhere(np.ones((ny, nx), bool)))
    close = LAB.clearance(centres) < params.clearance_m + params.resolution_m * math.sqrt(2) / 2
    assert np.array_equal(grid.blocked.ravel(), close)
    # On the table's edge and 0.3 m from it (inside the 0.36 m inflation): blocked.
    assert grid.blocked[grid.cell((-0.4, 0.0))] and grid.blocked[grid.cell((-0.1, 0.0))]
    assert not grid.blocked[grid.cell((0.05, 0.0))]  # 0.45 m away: free


def test_planned_path_clears_the_obstacles_and_is_shorter_than_the_grid_path():
    params = PlannerParams()
    start, goal = np.array([-1.5, -1.5]), np.array([1.5, 1.4])
    path = plan_path(LAB, start, goal, params)
    assert np.array_equal(path[0], start) and np.array_equal(path[-1], goal)
    worst = min(LAB.segment_clearance(a, b, 0.002) for a, b in itertools.pairwise(path))
    assert worst >= params.clearance_m - 0.001  # this sampled bound is low by <= 1 mm
    grid = build_grid(LAB, params)
    grid_len = cells_length(astar(grid, grid.cell(start), grid.cell(goal))) * params.resolution_m
    assert path_length(path) <= grid_len
    # No shorter than the straight line, and the table forces a real detour.
    assert path_length(path) > np.linalg.norm(goal - start) + 0.1


def test_start_inside_an_inflated_obstacle_is_refused_with_its_distance():
    with pytest.raises(ValueError, match=r"start .* 0\.200 m from an obstacle"):
        plan_path(LAB, (-0.2, 0.0), (1.5, 1.4))


def test_walled_off_goal_is_reported():
    wall = ObstacleMap(boxes=(Box(0.0, -2.0, 0.1, 2.0),))
    with pytest.raises(ValueError, match="no path"):
        plan_path(wall, (-1.0, 0.0), (1.0, 0.0))


def segment_box_distance(a, b, box: Box) -> float:
    """Exact distance between segment a-b and an axis-aligned box (0 if they meet)."""
    lo = np.array([box.x_min_m, box.y_min_m])
    hi = np.array([box.x_max_m, box.y_max_m])
    d = b - a
    t0, t1 = 0.0, 1.0  # Liang-Barsky: the part of the segment inside the box's slabs
    for k in range(2):
        if abs(d[k]) < 1e-15:
            if not lo[k] <= a[k] <= hi[k]:
                t0, t1 = 1.0, 0.0
        else:
            u0, u1 = sorted(((lo[k] - a[k]) / d[k], (hi[k] - a[k]) / d[k]))
            t0, t1 = max(t0, u0), min(t1, u1)
    if t0 <= t1:
        return 0.0
    corners = np.array([[lo[0], lo[1]], [lo[0], hi[1]], [hi[0], lo[1]], [hi[0], hi[1]]])
    t = np.clip((corners - a) @ d / (d @ d), 0.0, 1.0)
    to_corners = np.linalg.norm(corners - (a + t[:, None] * d), axis=1).min()
    return float(min(to_corners, box.distance(np.vstack([a, b])).min()))


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_random_rooms_every_planned_segment_keeps_the_clearance_exactly(seed):
    """Checked with an exact segment-to-box distance, not the planner's own sampling."""
    rng = np.random.default_rng(seed)
    boxes = []
    for _ in range(rng.integers(1, 5)):
        c, half = rng.uniform(-1.4, 1.4, 2), rng.uniform(0.05, 0.4, 2)
        boxes.append(Box(*(c - half), *(c + half)))
    room = ObstacleMap(boxes=tuple(boxes))
    params = PlannerParams(resolution_m=0.1)
    candidates = rng.uniform(-1.6, 1.6, (200, 2))
    candidates = candidates[room.clearance(candidates) >= params.clearance_m]
    if len(candidates) < 2:
        return
    start, goal = candidates[0], candidates[-1]
    try:
        path = plan_path(room, start, goal, params)
    except ValueError as err:  # walled off
        assert "no path" in str(err)
        return
    for a, b in itertools.pairwise(path):
        walls = room.clearance(np.vstack([a, b])).min()  # the room is convex
        boxes_d = min(segment_box_distance(a, b, bx) for bx in room.boxes)
        assert min(walls, boxes_d) >= params.clearance_m - 1e-12
