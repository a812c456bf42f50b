"""plan / plan_many: results, errors, improvements switched on and off."""

import dataclasses
import math

import numpy as np
import pytest

from jaxnav.astar import AStarConfig, PlanResult, kernel, plan, plan_many
from jaxnav.errors import PlanningError
from jaxnav.grid import Grid
from jaxnav.maps import uniform

# paper Table 1 start/goal groups, 1-based there
GROUPS = [((2, 2), (18, 20)), ((16, 30), (49, 47)), ((26, 2), (48, 48)), ((38, 49), (3, 3)),
          ((3, 48), (48, 2))]
GROUPS = [((a[0] - 1, a[1] - 1), (b[0] - 1, b[1] - 1)) for a, b in GROUPS]


def random_grid(seed, h=30, w=40, density=0.2, res=1.0):
    occ = np.random.default_rng(seed).random((h, w)) < density
    occ[0, 0] = occ[h - 1, w - 1] = False
    return Grid(occ, res)


def test_unreachable_goal_is_not_an_error():
    occ = np.zeros((7, 7), bool)
    occ[:, 3] = True  # a wall splits the map
    grid = Grid(occ)
    for config in (AStarConfig.traditional(), AStarConfig.optimal(), AStarConfig.improved()):
        res = plan(grid, (0, 0), (6, 6), config)
        assert isinstance(res, PlanResult)
        assert res.found is False
        assert res.cells.shape == (0, 2) and res.key_nodes.shape == (0, 2)
        assert res.length == math.inf and res.raw_length == math.inf
        assert res.turns == 0 and res.turn_angle_deg == 0.0 and math.isnan(res.min_clearance)
        assert res.expanded > 0 and res.plan_time_s >= 0


def test_diagonal_gap_passable_only_with_corner_cutting():
    occ = np.array([[0, 1], [1, 0]], bool)
    grid = Grid(occ)
    assert plan(grid, (0, 0), (1, 1), AStarConfig.traditional()).found
    assert not plan(grid, (0, 0), (1, 1), AStarConfig.optimal()).found


@pytest.mark.parametrize("field, start, goal", [
    ("start", (-1, 0), (3, 3)), ("start", (0, 9), (3, 3)), ("start", (2, 2), (3, 3)),
    ("goal", (0, 0), (5, 0)), ("goal", (0, 0), (2, 2)), ("goal", (0, 0), (0, -3)),
    ("start", (0.5, 0), (3, 3)), ("goal", (0, 0), "33"), ("start", (0, 0, 0), (3, 3)),
])
def test_bad_start_goal_raise_planning_error(field, start, goal):
    occ = np.zeros((5, 5), bool)
    occ[2, 2] = True
    grid = Grid(occ)
    with pytest.raises(PlanningError) as e:
        plan(grid, start, goal, AStarConfig.optimal())
    assert e.value.field == field
    assert field in str(e.value)
    with pytest.raises(PlanningError) as e:
        plan_many(grid, [(0, 0), start], [(3, 3), goal], AStarConfig.optimal())
    assert e.value.field == field and "query 1" in str(e.value)


def test_numpy_cells_accepted():
    grid = random_grid(0)
    a = plan(grid, np.array([0, 0]), np.array([39, 29]), AStarConfig.optimal())
    b = plan(grid, (0, 0), (39.0, 29.0), AStarConfig.optimal())
    assert a.found and a.length == b.length


def test_start_equals_goal():
    grid = random_grid(1)
    res = plan(grid, (0, 0), (0, 0), AStarConfig.improved())
    assert res.found and res.length == 0.0 and res.cells.shape == (1, 2)
    np.testing.assert_allclose(res.key_nodes, [[0.5, 0.5]])
    assert res.min_clearance == pytest.approx(grid.distance_field[0, 0])


@pytest.mark.parametrize("res_m", [1.0, 0.25])
def test_improved_path_begins_and_ends_at_cell_centres(res_m):
    for seed in range(5):
        grid = random_grid(seed, res=res_m)
        res = plan(grid, (0, 0), (39, 29), AStarConfig.improved())
        if not res.found:
            continue
        np.testing.assert_allclose(res.key_nodes[0], [0.5 * res_m, 0.5 * res_m])
        np.testing.assert_allclose(res.key_nodes[-1], [39.5 * res_m, 29.5 * res_m])
        assert res.key_nodes.dtype == np.float64 and res.cells.dtype == np.int64
        assert tuple(res.cells[0]) == (0, 0) and tuple(res.cells[-1]) == (39, 29)
        seg = np.hypot(*np.diff(res.key_nodes, axis=0).T).sum()
        assert res.length == pytest.approx(seg)
        assert res.length <= res.raw_length + 1e-9


def _brute_rate(occ, a, b):
    x0, x1 = sorted((a[0], b[0]))
    y0, y1 = sorted((a[1], b[1]))
    block = occ[y0:y1 + 1, x0:x1 + 1]
    return max(block.sum(), 1) / block.size


def test_per_node_obstacle_rate_equals_brute_force_count():
    rng = np.random.default_rng(3)
    occ = rng.random((23, 31)) < 0.3
    grid = Grid(occ)
    cells = np.stack([rng.integers(0, 31, 200), rng.integers(0, 23, 200)], 1)
    for goal in [(0, 0), (30, 22), (12, 7)]:
        factor = kernel.adaptive_factor_kernel(grid.integral_image, cells, np.array(goal))
        ref = np.array([1 - math.log(_brute_rate(occ, c, goal)) for c in cells])
        np.testing.assert_allclose(factor, ref, rtol=0, atol=1e-12)


@pytest.mark.parametrize("mode", ["query", "node"])
def test_adaptive_weight_modes_run_and_weight_the_heuristic(mode):
    base = AStarConfig.optimal()
    n = 0
    for seed in range(10):
        grid = random_grid(seed, 40, 40, 0.15)
        opt = plan(grid, (0, 0), (39, 39), base)
        res = plan(grid, (0, 0), (39, 39), base.replace(adaptive_weight=mode))
        assert res.found == opt.found
        if opt.found:
            n += 1
            assert res.length >= opt.length - 1e-9
            assert res.expanded < opt.expanded  # 1 - ln P >= 1 only ever strengthens h
    assert n >= 3


def test_query_weight_is_eq5_factor():
    # on an empty map P is floored at one cell: factor 1 + ln(area)
    grid = Grid(np.zeros((4, 9), bool))
    area = 9 * 4
    f = kernel.adaptive_factor_kernel(grid.integral_image, np.array([[0, 0]]), np.array([8, 3]))
    assert f[0] == pytest.approx(1 + math.log(area))


def _tangent_arc_radius(u, v):
    delta = abs(math.atan2(u[0] * v[1] - u[1] * v[0], u[0] * v[0] + u[1] * v[1]))
    if delta < 1e-9:
        return math.inf
    if delta > math.pi - 1e-9:
        return 0.0
    return min(math.hypot(*u), math.hypot(*v)) / 2 / math.tan(delta / 2)


@pytest.mark.parametrize("r_cells", [0.3, 0.6, 1.0])
def test_kinematic_constraint_holds_on_raw_cells(r_cells):
    res_m = 0.5
    checked = 0
    for seed in range(8):
        grid = random_grid(seed, 30, 30, 0.15, res=res_m)
        cfg = AStarConfig.improved(min_turn_radius_m=r_cells * res_m, smoothing=False)
        res = plan(grid, (0, 0), (29, 29), cfg)
        if not res.found:
            continue
        steps = np.diff(res.cells, axis=0)
        for u, v in zip(steps[:-1], steps[1:]):
            assert _tangent_arc_radius(u, v) * res_m >= r_cells * res_m * (1 - 1e-9)
        checked += 1
    assert checked >= 3


def test_start_heading_constrains_the_first_step():
    grid = Grid(np.zeros((9, 9), bool))
    # facing west (pi) at (4, 4), goal due east: with R_min 0.6 cells no 90+ deg turn on the spot
    cfg = AStarConfig.optimal().replace(min_turn_radius_m=0.6)
    free = plan(grid, (4, 4), (8, 4), cfg)
    west = plan(grid, (4, 4), (8, 4), cfg, start_heading=math.pi)
    assert free.raw_length == pytest.approx(4.0)
    first = west.cells[1] - west.cells[0]
    assert _tangent_arc_radius((-1, 0), first) >= 0.6
    assert west.raw_length > free.raw_length


def test_plan_many_equals_sequential_plan():
    grids = [random_grid(s, 25, 35, 0.22) for s in range(4)]
    rng = np.random.default_rng(5)
    gs, starts, goals = [], [], []
    for g in grids:
        free = np.argwhere(~g.occupancy)
        for _ in range(5):
            a, b = free[rng.integers(len(free), size=2)]
            gs.append(g)
            starts.append((int(a[1]), int(a[0])))
            goals.append((int(b[1]), int(b[0])))
    for cfg in (AStarConfig.traditional(), AStarConfig.improved()):
        seq = [plan(g, s, t, cfg) for g, s, t in zip(gs, starts, goals)]
        for workers in (1, 2, 3):
            par = plan_many(gs, starts, goals, cfg, workers=workers)
            assert len(par) == len(seq)
            for a, b in zip(seq, par):
                assert (a.found, a.expanded, a.turns) == (b.found, b.expanded, b.turns)
                np.testing.assert_array_equal(a.cells, b.cells)
                np.testing.assert_array_equal(a.key_nodes, b.key_nodes)
                assert a.length == b.length or (math.isinf(a.length) and math.isinf(b.length))
    # one grid for all queries
    one = plan_many(grids[0], starts[:5], goals[:5], AStarConfig.optimal())
    assert [r.length for r in one] == [plan(grids[0], s, t, AStarConfig.optimal()).length
                                       for s, t in zip(starts[:5], goals[:5])]


def test_improved_expands_fewer_nodes_than_traditional_on_paper_maps():
    trad, imp = [], []
    for seed in range(6):
        grid = uniform(50, 50, 0.2, seed, keep_free=[c for g in GROUPS for c in g])
        for s, g in GROUPS:
            t = plan(grid, s, g, AStarConfig.traditional())
            i = plan(grid, s, g, AStarConfig.improved())
            if t.found and i.found:
                trad.append(t.expanded)
                imp.append(i.expanded)
    assert len(trad) >= 15
    assert np.mean(imp) < np.mean(trad)


def test_kernels_are_loaded_before_the_timed_query(monkeypatch):
    """The first query of a kernel variant runs that variant once on a small free grid first
    (untimed: numba's compile or cache load stays out of plan_time_s); the answer is the
    query's own, unchanged, and each variant is loaded once per process."""
    from jaxnav.astar import planner
    monkeypatch.setattr(planner, "_LOADED", set())
    calls = []
    real = planner._plan_checked
    monkeypatch.setattr(planner, "_plan_checked",
                        lambda grid, *a, **k: calls.append(grid.shape) or real(grid, *a, **k))
    grid = random_grid(3)
    assert AStarConfig.improved().adaptive_weight == "query"
    first = plan(grid, (0, 0), (39, 29), AStarConfig.improved())
    # the small grid: the factor's kernel and both queues (the per-query factor picks one)
    assert calls == [(16, 16)] * 4 + [grid.shape]
    again = plan(grid, (0, 0), (39, 29), AStarConfig.improved())
    assert calls[5:] == [grid.shape]  # loaded once
    np.testing.assert_array_equal(first.cells, again.cells)
    assert (first.length, first.expanded) == (again.length, again.expanded)
    del calls[:]
    plan_many(grid, [(0, 0)] * 3, [(39, 29)] * 3, AStarConfig.traditional(), workers=2)
    assert calls == [(16, 16)] + [grid.shape] * 3  # a new variant: loaded once, then 3 queries
    # a weight above 1 runs the other queue (heap): another variant, loaded once
    del calls[:]
    heavy = dataclasses.replace(AStarConfig.traditional(), heuristic_weight=1.5)
    assert not kernel.uses_bucket_queue(1.5, False)
    plan(grid, (0, 0), (39, 29), heavy)
    plan(grid, (0, 0), (39, 29), heavy)
    assert calls == [(16, 16), grid.shape, grid.shape]
