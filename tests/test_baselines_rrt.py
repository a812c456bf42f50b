"""RRT global planner: reproducibility, collision-free edges (brute force), ends, unreachable
goals, a provable length bound against optimal A*, and the segment test against
jaxnav.geometry."""

import itertools
import math

import numpy as np
import pytest

from jaxnav.astar import AStarConfig, plan
from jaxnav.baselines.rrt import RRTConfig, rrt_plan, rrt_plan_many, segment_free
from jaxnav.errors import ConfigError, PlanningError
from jaxnav.geometry import segment_distance_to_squares
from jaxnav.grid import Grid
from jaxnav.maps import uniform

RADIUS = 0.3


def random_map(seed, size=10, density=0.2, up=4):
    """``size`` x ``size`` random 1 m blocks (the paper's uniform maps) drawn at 0.25 m
    (``up`` cells per block): the robot's clearance (0.35 m) is then 1.4 cells. Corners free."""
    keep = [(0, 0), (1, 0), (0, 1), (size - 1, size - 1), (size - 2, size - 1),
            (size - 1, size - 2)]
    coarse = uniform(size, size, density, seed, keep_free=keep).occupancy
    return Grid(np.repeat(np.repeat(coarse, up, axis=0), up, axis=1), 1.0 / up)


def ends(grid):
    return grid.cell_to_world((1, 1)), grid.cell_to_world((grid.width - 2, grid.height - 2))


def brute_force_clearance(grid, a, b, spacing=1e-3):
    """Min distance from segment [a, b] to every blocked square and to the map's outside,
    sampled every ``spacing`` m (an upper bound on the true minimum, within spacing/2)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    n = max(2, math.ceil(np.hypot(*(b - a)) / spacing) + 1)
    p = a[None] + np.linspace(0.0, 1.0, n)[:, None] * (b - a)[None]
    res = grid.resolution
    ys, xs = np.nonzero(grid.occupancy)
    x0, y0 = xs * res, ys * res
    ex = np.maximum(np.maximum(x0[None] - p[:, :1], 0.0), p[:, :1] - (x0[None] + res))
    ey = np.maximum(np.maximum(y0[None] - p[:, 1:], 0.0), p[:, 1:] - (y0[None] + res))
    d_sq = np.sqrt(ex ** 2 + ey ** 2).min() if len(xs) else np.inf
    w, h = grid.width * res, grid.height * res
    d_out = np.min(np.minimum.reduce([p[:, 0], p[:, 1], w - p[:, 0], h - p[:, 1]]))
    return min(d_sq, d_out)


@pytest.fixture(scope="module")
def maps():
    return [random_map(s) for s in range(4)]


def test_deterministic_for_a_seed(maps):
    g = maps[0]
    s, t = ends(g)
    a = rrt_plan(g, s, t, RADIUS, RRTConfig(seed=3), keep_tree=True)
    b = rrt_plan(g, s, t, RADIUS, RRTConfig(seed=3), keep_tree=True)
    assert a.found and b.found
    np.testing.assert_array_equal(a.tree, b.tree)
    np.testing.assert_array_equal(a.path, b.path)
    np.testing.assert_array_equal(a.key_nodes, b.key_nodes)
    assert (a.expanded, a.iterations) == (b.expanded, b.iterations)
    c = rrt_plan(g, s, t, RADIUS, RRTConfig(seed=4), keep_tree=True)
    assert c.found and (c.expanded != a.expanded or not np.array_equal(c.tree, a.tree[:len(c.tree)]))
    # The threaded batch gives the same answers as one query at a time.
    many = rrt_plan_many([g, g], [s, s], [t, t], RADIUS, RRTConfig(seed=3), workers=2)
    np.testing.assert_array_equal(many[1].key_nodes, a.key_nodes)


@pytest.mark.parametrize("smoothing", ["greedy", "random", "none"])
def test_edges_free_and_ends(maps, smoothing):
    cfg = RRTConfig(smoothing=smoothing)
    for g in maps:
        s, t = ends(g)
        r = rrt_plan(g, s, t, RADIUS, cfg, keep_tree=True)
        assert r.found, "uniform 15 % maps with free corners are connected at this clearance"
        clear_tree = RADIUS + cfg.clearance_margin
        for path in (r.path, r.key_nodes):
            np.testing.assert_allclose(path[0], s)
            assert np.hypot(*(path[-1] - t)) <= cfg.goal_tolerance + 1e-12
            for a, b in itertools.pairwise(path):
                assert brute_force_clearance(g, a, b) > clear_tree - 1e-3, (a, b)
        # Every tree edge too, and each node's parent is older than the node.
        idx = np.arange(1, len(r.tree))
        assert np.all(r.parents[idx] < idx) and r.parents[0] == -1
        for i in idx[:: max(1, len(idx) // 40)]:
            a, b = r.tree[r.parents[i]], r.tree[i]
            assert np.hypot(*(b - a)) <= cfg.step_for(g.resolution) + 1e-9
            assert brute_force_clearance(g, a, b) > clear_tree - 1e-3
        # Metrics describe the key-node polyline.
        seg = np.hypot(*np.diff(r.key_nodes, axis=0).T)
        assert r.length == pytest.approx(seg.sum())
        assert r.length <= r.raw_length + 1e-9
        assert r.expanded == len(r.tree) and r.iterations >= r.expanded - 2
        assert r.min_clearance >= clear_tree - 1e-9


def test_length_bound_against_optimal_astar(maps):
    """Strict ``>=`` does not hold (an any-angle path beats 8-connected grid paths by up to
    8 %), but this does: each RRT segment (clearance > 1.21 cells) has a free 8-connected cell
    path of octile length <= 1.0824 x its length + sqrt(2) cells (the digital line of the
    segment's end cells, whose cells lie within 1.21 cells of it), so optimal A* on the raw map
    is at most ``1.0824 L + k sqrt(2) res`` for k segments. Also ``L >=`` the straight line."""
    for g in maps:
        s, t = ends(g)
        r = rrt_plan(g, s, t, RADIUS)
        opt = plan(g, (1, 1), (g.width - 2, g.height - 2), AStarConfig.optimal())
        assert r.found and opt.found
        k = len(r.key_nodes) - 1
        bound = 1.0 / math.cos(math.pi / 8)
        assert opt.raw_length <= bound * r.length + k * math.sqrt(2) * g.resolution + 1e-9
        assert r.length >= np.hypot(*(t - s)) - 1e-9
        assert r.raw_length >= r.length - 1e-9


def test_unreachable_goal_not_found_within_budget():
    occ = np.zeros((20, 30), bool)
    occ[:, 15] = True  # a full wall
    g = Grid(occ, 0.25)
    r = rrt_plan(g, (1.0, 2.5), (6.5, 2.5), RADIUS, RRTConfig(max_iterations=1500),
                 keep_tree=True)
    assert not r.found and r.iterations == 1500
    assert r.path.shape == (0, 2) and r.key_nodes.shape == (0, 2)
    assert r.length == math.inf and math.isnan(r.min_clearance)
    assert 1 < r.expanded <= 1501 and np.all(r.tree[:, 0] < 15 * 0.25)


def test_gap_narrower_than_the_robot_is_not_passed():
    """A 0.5 m gap in a wall: a point would pass, the 0.3 m disc (needs 0.7 m) must not."""
    occ = np.zeros((20, 30), bool)
    occ[:, 15] = True
    occ[9:11, 15] = False  # 2 cells = 0.5 m
    g = Grid(occ, 0.25)
    r = rrt_plan(g, (1.0, 2.5), (6.5, 2.5), RADIUS, RRTConfig(max_iterations=3000))
    assert not r.found
    assert rrt_plan(g, (1.0, 2.5), (6.5, 2.5), 0.1, RRTConfig(max_iterations=20000)).found


def test_start_or_goal_in_collision():
    occ = np.zeros((20, 20), bool)
    occ[5, 5] = True
    g = Grid(occ, 0.25)
    r = rrt_plan(g, (1.1, 1.1), (4.0, 4.0), RADIUS)  # 0.21 m from the blocked square
    assert not r.found and r.iterations == 0 and r.expanded == 1
    r = rrt_plan(g, (4.0, 4.0), (4.9, 4.9), RADIUS)  # goal 0.1 m from the map's edge
    assert not r.found and r.iterations == 0


def test_segment_free_matches_geometry(maps):
    """``segment_free`` against the shared exact segment-to-squares distance (another author's
    implementation), away from the threshold."""
    rng = np.random.default_rng(0)
    g = maps[1]
    w, h = g.width * g.resolution, g.height * g.resolution
    agree = 0
    for _ in range(400):
        a = rng.uniform(0.0, [w, h])
        b = a + rng.normal(0.0, 1.5, 2)
        c = float(rng.uniform(0.05, 0.6))
        d = segment_distance_to_squares(g, a, b, c + 1.0)
        if abs(d - c) < 1e-9:
            continue
        free = segment_free(g.occupancy, g.resolution, a[0], a[1], b[0], b[1], c)
        assert free == (d > c), (a, b, c, d)
        agree += 1
    assert agree > 350


def test_config_validation():
    with pytest.raises(ConfigError) as e:
        RRTConfig(goal_bias=1.5)
    assert e.value.field == "goal_bias"
    with pytest.raises(ConfigError):
        RRTConfig(step_size=0.0)
    with pytest.raises(ConfigError):
        RRTConfig(max_iterations=0)
    with pytest.raises(ConfigError):
        RRTConfig(smoothing="spline")
    with pytest.raises(ConfigError):
        RRTConfig(seed=-1)
    assert RRTConfig().step_for(0.25) == 0.5 and RRTConfig().step_for(1.0) == 2.0
    assert RRTConfig(step_size=0.3).step_for(1.0) == 0.3
    with pytest.raises(PlanningError):
        rrt_plan(Grid(np.zeros((4, 4), bool)), (math.nan, 1.0), (2.0, 2.0), RADIUS)


def test_random_stream_is_uniform():
    """The in-kernel splitmix64 stream: in [0, 1), mean 1/2, variance 1/12, no lag-1
    correlation, and reproducible from its state."""
    from jaxnav.baselines.rrt import uniform_stream
    u = uniform_stream(np.array([12345], np.uint64), 20000)
    assert u.min() >= 0.0 and u.max() < 1.0
    assert abs(u.mean() - 0.5) < 0.01 and abs(u.var() - 1 / 12) < 0.003
    assert abs(np.corrcoef(u[:-1], u[1:])[0, 1]) < 0.03
    counts = np.histogram(u, bins=10, range=(0, 1))[0]
    assert counts.min() > 1800 and counts.max() < 2200
    np.testing.assert_array_equal(u[:5], uniform_stream(np.array([12345], np.uint64), 5))
