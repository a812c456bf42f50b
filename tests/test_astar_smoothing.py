"""Smoothing with a safety distance, key nodes and path metrics, against brute force."""

import math

import numpy as np
import pytest

from jaxnav.astar import AStarConfig, plan
from jaxnav.astar.metrics import cells_length, path_metrics
from jaxnav.astar.smoothing import drop_collinear, key_nodes_of_cells, smooth_path
from jaxnav.geometry import greedy_line_of_sight
from jaxnav.grid import Grid


def blocked_centres(grid):
    """Centres (m) of blocked cells, the ring of cells just outside the map included."""
    h, w = grid.shape
    pad = np.ones((h + 2, w + 2), bool)
    pad[1:-1, 1:-1] = grid.occupancy
    ys, xs = np.nonzero(pad)
    return (np.stack([xs - 1, ys - 1], 1) + 0.5) * grid.resolution


def brute_seg_dist(points, a, b):
    """Point-to-segment distance written out with a dense parameter sweep plus the exact ends."""
    ab = b - a
    t = np.clip(((points - a) @ ab) / max(ab @ ab, 1e-300), 0, 1)
    proj = a + t[:, None] * ab
    return np.hypot(*(points - proj).T)


def _len(p):
    return np.hypot(*np.diff(p, axis=0).T).sum()


def _cross(u, v):
    return u[0] * v[1] - u[1] * v[0]


def random_grid(seed, h=30, w=30, density=0.18, res=1.0):
    occ = np.random.default_rng(seed).random((h, w)) < density
    occ[0, 0] = occ[h - 1, w - 1] = False
    return Grid(occ, res)


@pytest.mark.parametrize("res_m, D_cells, density", [(1.0, 0.8, 0.18), (0.5, 0.8, 0.18),
                                                     (1.0, 1.5, 0.04), (0.2, 0.6, 0.25)])
def test_every_smoothed_segment_keeps_more_than_D_from_obstacle_centres(res_m, D_cells, density):
    D = D_cells * res_m
    checked = 0
    for seed in range(8):
        occ = np.random.default_rng(seed).random((30, 30)) < density
        occ[3, 3] = occ[26, 26] = False
        grid = Grid(occ, res_m)
        res = plan(grid, (3, 3), (26, 26), AStarConfig.improved(safety_distance=D))
        if not res.found:
            continue
        centres = blocked_centres(grid)
        raw = grid.cell_to_world(res.cells)
        # key nodes are raw path nodes, in path order
        idx = [int(np.flatnonzero(np.all(np.isclose(raw, k), axis=1))[0]) for k in res.key_nodes]
        assert idx == sorted(idx) and idx[0] == 0 and idx[-1] == len(raw) - 1
        for (i, j), a, b in zip(zip(idx[:-1], idx[1:]), res.key_nodes[:-1], res.key_nodes[1:]):
            straight = all(np.isclose(abs(_cross(raw[k] - a, b - a)), 0) for k in range(i, j + 1))
            if j - i > 1 and not straight:  # a shortcut made by smoothing
                assert brute_seg_dist(centres, a, b).min() > D
                checked += 1
    assert checked >= 3


def test_smoothing_shortens_and_never_lengthens():
    for seed in range(6):
        grid = random_grid(seed, density=0.1)
        raw = plan(grid, (0, 0), (29, 29), AStarConfig.optimal())
        sm = plan(grid, (0, 0), (29, 29), AStarConfig.optimal().replace(smoothing=True))
        if raw.found:
            np.testing.assert_array_equal(raw.cells, sm.cells)
            assert sm.length <= raw.length + 1e-9
            assert sm.raw_length == pytest.approx(raw.length)
    # open map: one straight segment
    grid = Grid(np.zeros((10, 20), bool))
    sm = plan(grid, (0, 0), (19, 9), AStarConfig.optimal().replace(smoothing=True))
    assert len(sm.key_nodes) == 2 and sm.length == pytest.approx(math.hypot(19, 9))
    assert sm.turns == 0


def test_bidirectional_is_at_least_as_short_as_each_pass():
    for seed in range(10):
        grid = random_grid(seed, density=0.2)
        res = plan(grid, (0, 0), (29, 29), AStarConfig.optimal())
        if not res.found:
            continue
        pts = np.ascontiguousarray(grid.cell_to_world(res.cells))
        fwd = pts[greedy_line_of_sight(grid.occupancy, 1.0, pts, 0.8)]
        rev = np.ascontiguousarray(pts[::-1])
        bwd = rev[greedy_line_of_sight(grid.occupancy, 1.0, rev, 0.8)]
        both = smooth_path(grid, res.cells, 0.8)
        assert _len(both) <= min(_len(fwd), _len(bwd)) + 1e-9


def test_unsmoothed_key_nodes_are_turning_points():
    for seed in range(5):
        grid = random_grid(seed)
        res = plan(grid, (0, 0), (29, 29), AStarConfig.traditional())
        if not res.found:
            continue
        steps = np.diff(res.cells, axis=0)
        turning = [0] + [i + 1 for i in range(len(steps) - 1)
                         if tuple(steps[i]) != tuple(steps[i + 1])] + [len(res.cells) - 1]
        np.testing.assert_allclose(res.key_nodes, grid.cell_to_world(res.cells[turning]))
        assert res.length == pytest.approx(res.raw_length)
        assert res.turns == len(turning) - 2


def test_drop_collinear():
    p = np.array([[0, 0], [1, 0], [2, 0], [2, 0], [3, 1], [4, 2], [4, 2], [3, 2]], float)
    np.testing.assert_array_equal(drop_collinear(p), [[0, 0], [2, 0], [4, 2], [3, 2]])
    np.testing.assert_array_equal(drop_collinear(p[:1]), p[:1])
    np.testing.assert_array_equal(drop_collinear(np.array([[1, 1], [1, 1.0]])), [[1, 1]])
    # a reversal is a vertex
    np.testing.assert_array_equal(drop_collinear(np.array([[0, 0], [2, 0], [1, 0.0]])),
                                  [[0, 0], [2, 0], [1, 0]])


def test_key_nodes_of_cells_and_cells_length():
    cells = np.array([[0, 0], [1, 1], [2, 2], [3, 2], [4, 2]])
    grid = Grid(np.zeros((5, 5), bool), 0.5)
    np.testing.assert_allclose(key_nodes_of_cells(grid, cells), [[0.25, 0.25], [1.25, 1.25],
                                                                 [2.25, 1.25]])
    assert cells_length(cells, 0.5) == pytest.approx((2 * math.sqrt(2) + 2) * 0.5)


def test_path_metrics_by_hand():
    occ = np.zeros((10, 10), bool)
    occ[5, 5] = True
    grid = Grid(occ)
    p = np.array([[0.5, 0.5], [4.5, 0.5], [4.5, 4.5], [0.5, 8.5], [0.5, 8.5]])
    m = path_metrics(grid, p)
    assert m.length == pytest.approx(4 + 4 + math.hypot(4, 4))
    assert m.turns == 2
    assert m.turn_angle_deg == pytest.approx(90 + 45)
    # nearest: the map edge 0.5 m from the first vertex; the (5, 5) square 0.5 m from (4.5, 4.5)
    assert m.min_clearance == pytest.approx(0.5)
    q = np.array([[1.5, 1.5], [3.5, 1.5], [3.5, 3.5], [3.4, 1.0]])
    m2 = path_metrics(grid, q)
    dense_turns = np.degrees(np.abs(np.diff(np.unwrap(np.arctan2(*np.diff(q, axis=0)[:, ::-1].T)))))
    assert m2.turn_angle_deg == pytest.approx(dense_turns.sum())
    assert m2.min_clearance == pytest.approx(1.0)
