"""Search kernels against an independent Dijkstra (scipy.sparse.csgraph on an explicit graph)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from jaxnav.astar import AStarConfig, kernel, plan
from jaxnav.astar.metrics import cells_length
from jaxnav.grid import Grid

DIRS = [(1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1)]


def _step_ok(occ, x, y, dx, dy, corner_cutting):
    h, w = occ.shape
    nx, ny = x + dx, y + dy
    if not (0 <= nx < w and 0 <= ny < h) or occ[ny, nx]:
        return False
    if dx and dy and not corner_cutting and (occ[y, nx] or occ[ny, x]):
        return False
    return True


def cell_graph(occ, corner_cutting):
    h, w = occ.shape
    r, c, d = [], [], []
    for y in range(h):
        for x in range(w):
            if occ[y, x]:
                continue
            for dx, dy in DIRS:
                if _step_ok(occ, x, y, dx, dy, corner_cutting):
                    r.append(y * w + x)
                    c.append((y + dy) * w + x + dx)
                    d.append(math.hypot(dx, dy))
    return csr_matrix((d, (r, c)), shape=(h * w, h * w))


def dijkstra_length(occ, start, goal, corner_cutting):
    h, w = occ.shape
    dist = dijkstra(cell_graph(occ, corner_cutting), indices=start[1] * w + start[0])
    return dist[goal[1] * w + goal[0]]


def tangent_arc_radius(u, v):
    """Radius (cells) of the largest arc tangent to steps u then v within half a step."""
    u, v = np.asarray(u, float), np.asarray(v, float)
    delta = abs(math.atan2(u[0] * v[1] - u[1] * v[0], np.dot(u, v)))
    if delta < 1e-9:
        return math.inf
    if abs(delta - math.pi) < 1e-9:
        return 0.0
    return min(np.linalg.norm(u), np.linalg.norm(v)) / 2 / math.tan(delta / 2)


def heading_graph_length(occ, start, goal, r_min, corner_cutting=False):
    """Dijkstra over (cell, incoming direction) states plus a start node without heading."""
    h, w = occ.shape
    n = h * w * 8
    S = n
    r, c, d = [], [], []
    for y in range(h):
        for x in range(w):
            if occ[y, x]:
                continue
            for k, (dx, dy) in enumerate(DIRS):
                if not _step_ok(occ, x, y, dx, dy, corner_cutting):
                    continue
                t = ((y + dy) * w + x + dx) * 8 + k
                cost = math.hypot(dx, dy)
                if (x, y) == tuple(start):
                    r.append(S)
                    c.append(t)
                    d.append(cost)
                for kin, u in enumerate(DIRS):
                    if tangent_arc_radius(u, (dx, dy)) >= r_min * (1 - 1e-9):
                        r.append((y * w + x) * 8 + kin)
                        c.append(t)
                        d.append(cost)
    g = csr_matrix((d, (r, c)), shape=(n + 1, n + 1))
    dist = dijkstra(g, indices=S)
    gi = goal[1] * w + goal[0]
    if tuple(start) == tuple(goal):
        return 0.0
    return dist[gi * 8:gi * 8 + 8].min()


@st.composite
def small_problem(draw):
    h = draw(st.integers(2, 9))
    w = draw(st.integers(2, 9))
    density = draw(st.floats(0.0, 0.45))
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    occ = rng.random((h, w)) < density
    free = np.argwhere(~occ)
    if len(free) == 0:
        occ[0, 0] = False
        free = np.argwhere(~occ)
    i = draw(st.integers(0, len(free) - 1))
    j = draw(st.integers(0, len(free) - 1))
    start = (int(free[i][1]), int(free[i][0]))
    goal = (int(free[j][1]), int(free[j][0]))
    return occ, start, goal


def check_path(occ, cells, start, goal, corner_cutting):
    assert tuple(cells[0]) == tuple(start) and tuple(cells[-1]) == tuple(goal)
    for (x, y), (nx, ny) in zip(cells[:-1], cells[1:]):
        dx, dy = nx - x, ny - y
        assert max(abs(dx), abs(dy)) == 1
        assert _step_ok(occ, x, y, dx, dy, corner_cutting)


@settings(max_examples=80, deadline=None)
@given(small_problem())
def test_traditional_and_optimal_equal_dijkstra(problem):
    occ, start, goal = problem
    grid = Grid(occ)
    for config in (AStarConfig.traditional(), AStarConfig.optimal()):
        ref = dijkstra_length(occ, start, goal, config.corner_cutting)
        res = plan(grid, start, goal, config)
        if not np.isfinite(ref):
            assert not res.found and res.length == math.inf
            continue
        assert res.found
        check_path(occ, res.cells, start, goal, config.corner_cutting)
        assert res.raw_length == pytest.approx(ref, abs=1e-9)
        assert res.length == pytest.approx(ref, abs=1e-9)
        # both open lists, same optimal length
        for queue in ("heap", "bucket"):
            found, _, _, cells, _ = kernel.search(grid, start, goal,
                                               corner_cutting=config.corner_cutting, weight=1.0,
                                               node_adaptive=False, queue=queue)
            assert found
            assert cells_length(cells) == pytest.approx(ref, abs=1e-9)


@settings(max_examples=40, deadline=None)
@given(small_problem(), st.sampled_from([0.0, 0.3, 0.5, 0.6, 0.8, 1.2]))
def test_kinematic_search_equals_dijkstra_on_heading_states(problem, r_min):
    occ, start, goal = problem
    grid = Grid(occ)
    ref = heading_graph_length(occ, start, goal, r_min)
    allowed = kernel.turn_allowed_table(r_min)
    for queue in ("heap", "bucket"):
        found, _, _, cells, _ = kernel.search(grid, start, goal, corner_cutting=False, weight=1.0,
                                           node_adaptive=False, turn_allowed=allowed, queue=queue)
        assert found == bool(np.isfinite(ref))
        if found:
            check_path(occ, cells, start, goal, False)
            assert cells_length(cells) == pytest.approx(ref, abs=1e-9)
            steps = np.diff(cells, axis=0)
            for u, v in zip(steps[:-1], steps[1:]):
                assert tangent_arc_radius(u, v) >= r_min * (1 - 1e-9)


def test_turn_radius_table_matches_tangent_arc():
    table = kernel.turn_radius_table()
    for a, u in enumerate(DIRS):
        for b, v in enumerate(DIRS):
            ref = tangent_arc_radius(u, v)
            if math.isinf(ref):
                assert math.isinf(table[a, b])
            else:
                assert table[a, b] == pytest.approx(ref, abs=1e-12)


def test_workspace_reuse_gives_identical_answers():
    rng = np.random.default_rng(7)
    grids = [Grid(rng.random((20, 30)) < 0.25) for _ in range(3)]
    queries = []
    for g in grids:
        free = np.argwhere(~g.occupancy)
        for _ in range(4):
            a, b = free[rng.integers(len(free), size=2)]
            queries.append((g, (int(a[1]), int(a[0])), (int(b[1]), int(b[0]))))
    first = [plan(g, s, t, AStarConfig.optimal()) for g, s, t in queries]
    # a large query in between grows and re-stamps the workspace
    big = Grid(np.zeros((300, 300), bool))
    plan(big, (0, 0), (299, 299), AStarConfig.traditional())
    again = [plan(g, s, t, AStarConfig.optimal()) for g, s, t in queries]
    for r1, r2 in zip(first, again):
        assert r1.found == r2.found and r1.expanded == r2.expanded
        np.testing.assert_array_equal(r1.cells, r2.cells)


def test_expanded_mask_counts_expanded_cells():
    rng = np.random.default_rng(8)
    occ = rng.random((25, 25)) < 0.2
    occ[0, 0] = occ[24, 24] = False
    grid = Grid(occ)
    res = plan(grid, (0, 0), (24, 24), AStarConfig.optimal(), record_expanded=True)
    assert res.found
    assert res.expanded_mask.shape == (25, 25)
    assert int(res.expanded_mask.sum()) == res.expanded == res.expanded_cells
    assert not np.any(res.expanded_mask & occ)
    # with headings a cell can be expanded once per incoming direction
    kin = plan(grid, (0, 0), (24, 24), AStarConfig.optimal().replace(kinematic=True),
               record_expanded=True)
    assert kin.found
    assert int(kin.expanded_mask.sum()) == kin.expanded_cells <= kin.expanded
    assert kin.expanded_cells < kin.expanded
    assert not kin.expanded_mask[24, 24]


@pytest.mark.parametrize("density", [0.1, 0.3])
def test_lengths_equal_dijkstra_on_larger_maps(density):
    # long paths: a wrong step cost or open-list order shows here even when small maps hide it
    rng = np.random.default_rng(int(density * 100))
    for _ in range(3):
        occ = rng.random((35, 45)) < density
        free = np.argwhere(~occ)
        for _ in range(3):
            a, b = free[rng.integers(len(free), size=2)]
            start, goal = (int(a[1]), int(a[0])), (int(b[1]), int(b[0]))
            for cc in (True, False):
                ref = dijkstra_length(occ, start, goal, cc)
                for queue in ("heap", "bucket"):
                    found, _, _, cells, _ = kernel.search(Grid(occ), start, goal,
                                                          corner_cutting=cc, weight=1.0,
                                                          node_adaptive=False, queue=queue)
                    assert found == bool(np.isfinite(ref))
                    if found:
                        assert cells_length(cells) == pytest.approx(ref, abs=1e-9)
