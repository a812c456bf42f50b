"""RRT global planner on the CPU (numba), seeded and reproducible, with shortcut smoothing.

The paper's RRT-DWA comparison (Table 1-2) plans the global path with RRT and tracks it with the
improved DWA. This is the planner, as RRT-DWA papers use it:

1. **RRT** (LaValle 1998) in the continuous plane (metres), from the exact start to the exact goal:
   each iteration draws the goal with probability ``goal_bias``, else a uniform point of the map
   rectangle; finds the nearest tree node (Euclidean, linear scan); steers from it towards the
   sample by at most ``step_size``; keeps the new node if the edge is collision-free with the
   clearance (below). After each new node within ``step_size`` of the goal, the edge to the exact
   goal is tried; a node within ``goal_tolerance`` of the goal also ends the search. No path within
   ``max_iterations`` draws: ``found = False``.
2. **Collision check**: an edge is free when its distance to every blocked cell *square* and to
   the outside of the map exceeds ``clearance = robot_radius + clearance_margin`` (the robot disc
   swept along the edge stays off the obstacles). Exact segment-to-square distances (Liang-Barsky
   intersection, else end-to-square and corner-to-segment distances), over the cells of the
   segment's bounding box dilated by the clearance, in pieces of at most ``_PIECE_CELLS`` cells.
   (The same geometry as :func:`jaxnav.geometry.segment_obstacle_distance`, written again here:
   numba's cache only tracks the file a function is defined in, so a cached kernel calling into
   another file would go stale when that file changes.)
3. **Shortcut smoothing** of the tree path, "redundant node removal" as RRT-DWA papers do it:
   ``"greedy"`` (default): from the start, connect to the farthest later node whose straight
   segment is free with ``clearance + smoothing_margin``, repeat from there (deterministic; the
   tree's own edges are always kept, so the result stays connected); ``"random"``: in addition,
   ``random_shortcuts`` iterations of the random shortcut of Geraerts & Overmars (two random
   points on the polyline, joined when free); ``"none"``. Collinear vertices are then dropped.
   The vertices that remain are the key nodes the DWA follows.

Randomness: one splitmix64 stream per query, seeded through ``numpy.random.SeedSequence`` from
:attr:`RRTConfig.seed` and the query (:func:`query_seed`), drawn inside the kernels (the goal-bias
coin, then two uniforms for a free sample; two per random shortcut): a seed gives the same tree,
path and key nodes on every machine and numba version, and planning time is not spent drawing
samples the search never uses.
"""

from __future__ import annotations

import math
import time
import zlib
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import NamedTuple

import numba
import numpy as np

from jaxnav.errors import ConfigError, PlanningError
from jaxnav.geometry import segment_box_distance

#: Longest piece (in cells) an edge is split into for the bounding-box scan.
_PIECE_CELLS = 4.0
SMOOTHING_MODES = ("greedy", "random", "none")


@dataclass(frozen=True)
class RRTConfig:
    """RRT parameters (frozen, hashable, validated).

    Attributes:
        step_size: m, the steer distance; None = ``max(0.5 m, 2 x resolution)`` (a few cells per
            edge: long enough to cross a warehouse quickly, short enough to enter a 2 m aisle).
        goal_bias: probability of drawing the goal as the sample (0.05, LaValle's usual value;
            more speeds up open maps and slows cluttered ones).
        max_iterations: sample draws before giving up (20 000: on 100 generated 24 x 24 m
            warehouses, 3 seeds each, the search took a median of ~700 draws, 95 % under 1 900,
            at most 4 100).
        goal_tolerance: m, a node this close to the goal ends the search (the path then ends
            there); otherwise the path ends exactly at the goal.
        clearance_margin: m beyond the robot radius every tree edge keeps from the obstacles
            (0.05, as the scenario generator's start/goal corridor).
        smoothing: ``"greedy"``, ``"random"`` or ``"none"`` (module docstring).
        smoothing_margin: m beyond the edge clearance a shortcut must keep (0.1: a shortcut
            hugging a rack corner at the bare clearance leaves the DWA no room).
        random_shortcuts: iterations of the random shortcut with ``smoothing="random"``.
        seed: base seed; :func:`rrt_plan` mixes it with the query (start, goal, map shape), so
            each query has its own reproducible stream.
    """

    step_size: float | None = None
    goal_bias: float = 0.05
    max_iterations: int = 20000
    goal_tolerance: float = 0.1
    clearance_margin: float = 0.05
    smoothing: str = "greedy"
    smoothing_margin: float = 0.1
    random_shortcuts: int = 100
    seed: int = 0

    def __post_init__(self):
        def num(name, lo, hi=math.inf, allow_none=False, open_lo=False):
            v = getattr(self, name)
            if v is None and allow_none:
                return
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ConfigError(f"must be a finite number, got {v!r}", field=name)
            if v < lo or v > hi or (open_lo and v == lo):
                raise ConfigError(f"must lie in {'(' if open_lo else '['}{lo}, {hi}], got {v}",
                                  field=name)
        num("step_size", 0.0, allow_none=True, open_lo=True)
        num("goal_bias", 0.0, 1.0)
        num("goal_tolerance", 0.0)
        num("clearance_margin", 0.0)
        num("smoothing_margin", 0.0)
        for name in ("max_iterations", "random_shortcuts", "seed"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
                raise ConfigError(f"must be an integer >= 0, got {v!r}", field=name)
        if self.max_iterations < 1:
            raise ConfigError("must be >= 1", field="max_iterations")
        if self.smoothing not in SMOOTHING_MODES:
            raise ConfigError(f"must be one of {list(SMOOTHING_MODES)}, got {self.smoothing!r}",
                              field="smoothing")

    def step_for(self, resolution: float) -> float:
        """The steer distance (m) on a grid of this resolution."""
        return float(self.step_size) if self.step_size is not None else max(0.5, 2 * resolution)

    def to_dict(self) -> dict:
        return asdict(self)


class RRTResult(NamedTuple):
    """One RRT query's outcome (the fields of :class:`jaxnav.astar.PlanResult` that apply).

    ``path`` is the raw tree path, ``key_nodes`` the smoothed one; ``length``, ``turns``,
    ``turn_angle_deg`` and ``min_clearance`` describe the key-node polyline. Not found: empty
    ``(0, 2)`` paths, ``length = raw_length = inf``, ``min_clearance = nan``.
    """

    found: bool
    path: np.ndarray  # shape=(N, 2), float64, m: tree path, start..goal
    key_nodes: np.ndarray  # shape=(M, 2), float64, m: smoothed path, start..goal
    length: float  # m, key-node polyline
    raw_length: float  # m, tree path
    expanded: int  # tree nodes (start included): the RRT's "search space"
    iterations: int  # samples drawn
    turns: int  # key-node vertices with heading change > 1e-6 rad
    turn_angle_deg: float  # degrees, sum of |heading change| over the key nodes
    min_clearance: float  # m, key-node polyline to the nearest blocked square / the outside
    plan_time_s: float  # s, wall: tree + smoothing + metrics
    config: RRTConfig
    tree: np.ndarray | None = None  # shape=(expanded, 2), m: tree nodes (with keep_tree)
    parents: np.ndarray | None = None  # shape=(expanded,), int64: parent index, -1 at the root


# ------------------------------------------------------------------------------ kernels
@numba.njit(cache=True, nogil=True)
def _uniform(state):
    """Next uniform in [0, 1) of a splitmix64 stream; ``state``: shape=(1,), uint64, advanced in
    place. (Drawn inside the kernels, so nothing is drawn up front that the search never uses.)"""
    z = state[0] + np.uint64(0x9E3779B97F4A7C15)
    state[0] = z
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    z = z ^ (z >> np.uint64(31))
    return (z >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@numba.njit(cache=True, nogil=True)
def uniform_stream(state, n):
    """``n`` uniforms from the stream (for tests and inspection), shape=(n,), float64."""
    out = np.empty(n)
    for i in range(n):
        out[i] = _uniform(state)
    return out


@numba.njit(cache=True, nogil=True)
def _piece_free(occ, res, ax, ay, bx, by, clearance):
    """True when segment ``[a, b]`` keeps more than ``clearance`` (m) from every blocked square
    in its dilated bounding box (the caller has checked the map's outside)."""
    h, w = occ.shape
    c0x = math.floor((min(ax, bx) - clearance) / res)
    c1x = math.floor((max(ax, bx) + clearance) / res)
    c0y = math.floor((min(ay, by) - clearance) / res)
    c1y = math.floor((max(ay, by) + clearance) / res)
    for cy in range(max(c0y, 0), min(c1y, h - 1) + 1):
        for cx in range(max(c0x, 0), min(c1x, w - 1) + 1):
            if occ[cy, cx] and segment_box_distance(ax, ay, bx, by, cx * res, cy * res,
                                                 (cx + 1) * res, (cy + 1) * res) <= clearance:
                return False
    return True


@numba.njit(cache=True, nogil=True)
def segment_free(occ, res, ax, ay, bx, by, clearance):
    """True when segment ``[a, b]`` (m) keeps more than ``clearance`` (m) from every blocked cell
    square and from the outside of the map."""
    h, w = occ.shape
    # Distance to the outside is concave along a segment inside the map: check the ends.
    for px, py in ((ax, ay), (bx, by)):
        if min(px, py, w * res - px, h * res - py) <= clearance:
            return False
    length = math.hypot(bx - ax, by - ay)
    n = max(1, math.ceil(length / (_PIECE_CELLS * res)))
    for i in range(n):
        t0 = i / n
        t1 = (i + 1) / n
        if not _piece_free(occ, res, ax + t0 * (bx - ax), ay + t0 * (by - ay),
                           ax + t1 * (bx - ax), ay + t1 * (by - ay), clearance):
            return False
    return True


@numba.njit(cache=True, nogil=True)
def _grow_tree(occ, res, sx, sy, gx, gy, step, goal_bias, goal_tol, clearance, max_iter, state):
    """The RRT loop: ``max_iter`` draws from the stream ``state`` (goal-bias coin, then x, y).

    Returns ``(nodes (n, 2), parents (n,), goal_index or -1, iterations)``; the goal, when
    connected exactly, is the last node.
    """
    h, w = occ.shape
    n_max = max_iter + 2
    nodes = np.empty((n_max, 2))
    parents = np.empty(n_max, dtype=np.int64)
    nodes[0, 0] = sx
    nodes[0, 1] = sy
    parents[0] = -1
    n = 1
    width = w * res
    height = h * res
    for it in range(max_iter):
        if _uniform(state) < goal_bias:
            qx, qy = gx, gy
        else:
            qx = _uniform(state) * width
            qy = _uniform(state) * height
        best = 0
        bd = math.inf
        for j in range(n):
            dx = nodes[j, 0] - qx
            dy = nodes[j, 1] - qy
            d = dx * dx + dy * dy
            if d < bd:
                bd = d
                best = j
        d = math.sqrt(bd)
        if d <= 1e-12:
            continue
        f = min(1.0, step / d)
        nx = nodes[best, 0] + f * (qx - nodes[best, 0])
        ny = nodes[best, 1] + f * (qy - nodes[best, 1])
        if not segment_free(occ, res, nodes[best, 0], nodes[best, 1], nx, ny, clearance):
            continue
        nodes[n, 0] = nx
        nodes[n, 1] = ny
        parents[n] = best
        n += 1
        dg = math.hypot(gx - nx, gy - ny)
        if dg <= goal_tol:
            return nodes[:n], parents[:n], n - 1, it + 1
        if dg <= step and segment_free(occ, res, nx, ny, gx, gy, clearance):
            nodes[n, 0] = gx
            nodes[n, 1] = gy
            parents[n] = n - 1
            n += 1
            return nodes[:n], parents[:n], n - 1, it + 1
    return nodes[:n], parents[:n], -1, max_iter


@numba.njit(cache=True, nogil=True)
def _greedy_shortcut(occ, res, pts, clearance):
    """Indices of the vertices kept by greedy line-of-sight pruning (first and last kept): from
    each kept vertex, the farthest later vertex joined by a free segment (else the next one)."""
    n = pts.shape[0]
    keep = np.empty(n, dtype=np.int64)
    keep[0] = 0
    m = 1
    i = 0
    while i < n - 1:
        j = n - 1
        while j > i + 1 and not segment_free(occ, res, pts[i, 0], pts[i, 1], pts[j, 0],
                                             pts[j, 1], clearance):
            j -= 1
        keep[m] = j
        m += 1
        i = j
    return keep[:m]


@numba.njit(cache=True, nogil=True)
def _random_shortcut(occ, res, pts, clearance, iterations, state):
    """Geraerts & Overmars random shortcut: ``iterations`` times pick two arc-length positions
    (from the stream ``state``) and replace the polyline between them by their chord when free."""
    p = pts.copy()
    for _ in range(iterations):
        m = p.shape[0]
        if m < 3:
            break
        cum = np.zeros(m)
        for i in range(m - 1):
            cum[i + 1] = cum[i] + math.hypot(p[i + 1, 0] - p[i, 0], p[i + 1, 1] - p[i, 1])
        s0 = _uniform(state) * cum[m - 1]
        s1 = _uniform(state) * cum[m - 1]
        if s0 > s1:
            s0, s1 = s1, s0
        i0 = min(np.searchsorted(cum, s0, side="right") - 1, m - 2)
        i1 = min(np.searchsorted(cum, s1, side="right") - 1, m - 2)
        if i1 <= i0:
            continue  # both on one segment: nothing to cut
        u0 = (s0 - cum[i0]) / max(cum[i0 + 1] - cum[i0], 1e-12)
        u1 = (s1 - cum[i1]) / max(cum[i1 + 1] - cum[i1], 1e-12)
        ax = p[i0, 0] + u0 * (p[i0 + 1, 0] - p[i0, 0])
        ay = p[i0, 1] + u0 * (p[i0 + 1, 1] - p[i0, 1])
        bx = p[i1, 0] + u1 * (p[i1 + 1, 0] - p[i1, 0])
        by = p[i1, 1] + u1 * (p[i1 + 1, 1] - p[i1, 1])
        if not segment_free(occ, res, ax, ay, bx, by, clearance):
            continue
        out = np.empty((i0 + 1 + 2 + (m - i1 - 1), 2))
        out[:i0 + 1] = p[:i0 + 1]
        out[i0 + 1, 0] = ax
        out[i0 + 1, 1] = ay
        out[i0 + 2, 0] = bx
        out[i0 + 2, 1] = by
        out[i0 + 3:] = p[i1 + 1:]
        p = out
    return p


# ------------------------------------------------------------------------------ API
def query_seed(config: RRTConfig, grid, start, goal) -> np.random.SeedSequence:
    """The seed of one query: ``config.seed`` mixed with the map shape, start and goal (so a
    scenario plans the same whatever its position in a batch)."""
    key = repr((grid.shape, float(grid.resolution), tuple(np.round(np.asarray(start, float), 9)),
                tuple(np.round(np.asarray(goal, float), 9)))).encode()
    return np.random.SeedSequence([int(config.seed), zlib.crc32(key)])


def _point(value, name) -> np.ndarray:
    try:
        p = np.asarray(value, dtype=np.float64).reshape(-1)[:2]
    except (TypeError, ValueError):
        raise PlanningError(f"must be a point (x, y) in metres, got {value!r}",
                            field=name) from None
    if p.shape != (2,) or not np.all(np.isfinite(p)):
        raise PlanningError(f"must be a finite point (x, y) in metres, got {value!r}", field=name)
    return p


def _drop_collinear(p: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """Drop repeated vertices and vertices where the polyline goes straight on."""
    from jaxnav.astar.smoothing import drop_collinear
    return drop_collinear(p, tol)


def rrt_plan(grid, start, goal, robot_radius: float, config: RRTConfig | None = None, *,
             keep_tree: bool = False) -> RRTResult:
    """Plan from ``start`` to ``goal`` (world metres ``(x, y)``; extra entries such as a heading
    are ignored) for a disc of ``robot_radius`` (m) on ``grid``.

    Start or goal closer than the clearance to an obstacle: ``found = False`` with no tree grown
    (``expanded = 1``, ``iterations = 0``).
    """
    from jaxnav.astar.metrics import TURN_EPS, polyline_stats
    from jaxnav.geometry import polyline_clearance_kernel
    cfg = config if config is not None else RRTConfig()
    t0 = time.perf_counter()
    s = _point(start, "start")
    g = _point(goal, "goal")
    r = float(robot_radius)
    if not math.isfinite(r) or r < 0:
        raise ConfigError(f"must be a finite number >= 0, got {robot_radius!r}",
                          field="robot_radius")
    occ = np.ascontiguousarray(grid.occupancy)
    res = float(grid.resolution)
    clearance = r + cfg.clearance_margin
    step = cfg.step_for(res)
    state = query_seed(cfg, grid, s, g).generate_state(1, dtype=np.uint64)
    ends_ok = (segment_free(occ, res, s[0], s[1], s[0], s[1], clearance)
               and segment_free(occ, res, g[0], g[1], g[0], g[1], clearance))
    if ends_ok:
        nodes, parents, goal_idx, iters = _grow_tree(occ, res, s[0], s[1], g[0], g[1], step,
                                                     cfg.goal_bias, cfg.goal_tolerance,
                                                     clearance, cfg.max_iterations, state)
    else:
        nodes, parents, goal_idx, iters = s[None, :].copy(), np.full(1, -1, np.int64), -1, 0
    tree = (nodes.copy(), parents.copy()) if keep_tree else (None, None)
    if goal_idx < 0:
        empty = np.zeros((0, 2))
        return RRTResult(False, empty, empty, math.inf, math.inf, len(nodes), int(iters), 0,
                         0.0, math.nan, time.perf_counter() - t0, cfg, *tree)
    chain = [goal_idx]
    while parents[chain[-1]] >= 0:
        chain.append(int(parents[chain[-1]]))
    path = np.ascontiguousarray(nodes[chain[::-1]])
    smooth_clear = clearance + cfg.smoothing_margin
    if cfg.smoothing == "none":
        key = path
    else:
        key = np.ascontiguousarray(path[_greedy_shortcut(occ, res, path, smooth_clear)])
        if cfg.smoothing == "random" and cfg.random_shortcuts > 0:
            key = _random_shortcut(occ, res, key, smooth_clear, cfg.random_shortcuts, state)
            key = np.ascontiguousarray(key[_greedy_shortcut(occ, res, key, smooth_clear)])
    key = np.ascontiguousarray(_drop_collinear(key))
    length, turns, total = polyline_stats(key, TURN_EPS)
    raw_length = polyline_stats(path, TURN_EPS)[0]
    min_clear = float(polyline_clearance_kernel(occ, res, key))
    return RRTResult(True, path, key, float(length), float(raw_length), len(nodes),
                     int(iters), int(turns), float(math.degrees(total)), min_clear,
                     time.perf_counter() - t0, cfg, *tree)


def rrt_plan_many(grids_or_grid, starts: Sequence, goals: Sequence, robot_radius,
                  config: RRTConfig | None = None, *, workers: int | None = None
                  ) -> list[RRTResult]:
    """:func:`rrt_plan` for many queries, over CPU threads (the kernels release the GIL).

    ``grids_or_grid``: one grid for all or one per query; ``robot_radius``: one value or one per
    query; ``workers``: threads (default :func:`jaxnav.astar.planner.default_workers`).
    """
    from concurrent.futures import ThreadPoolExecutor

    from jaxnav.astar.planner import default_workers
    n = len(starts)
    if len(goals) != n:
        raise ConfigError(f"{len(goals)} goals for {n} starts", field="goals")
    grids = (list(grids_or_grid) if isinstance(grids_or_grid, (list, tuple))
             else [grids_or_grid] * n)
    radii = (list(robot_radius) if isinstance(robot_radius, (list, tuple, np.ndarray))
             else [robot_radius] * n)
    if len(grids) != n or len(radii) != n:
        raise ConfigError(f"{len(grids)} grids / {len(radii)} radii for {n} queries",
                          field="grids_or_grid")
    w = max(1, min(int(workers or default_workers()), n))

    def run(i):
        return rrt_plan(grids[i], starts[i], goals[i], radii[i], config)

    if w == 1 or n <= 1:
        return [run(i) for i in range(n)]
    first = run(0)  # compiles (or loads from the cache) once before the threads start
    with ThreadPoolExecutor(w) as ex:
        return [first, *ex.map(run, range(1, n))]
