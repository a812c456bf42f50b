"""Global planning in the robot's configuration space: the A* pipelines and replanning.

Both A* variants search a map whose cells are blocked where the robot disc would come within
``robot_radius + margin`` of a blocked square (:func:`planning_grid`), so the path is one the
robot can follow; a path through cells beside a rack (0.125 m from it on a 0.25 m map) would put
a 0.3 m robot into the rack. The margin is the first of ``(safety_distance, hard_margin, none)``
that leaves a path (:func:`plan_routes`); the start and goal cells and their surroundings that
are no worse than the start (goal) itself are kept free, so a robot starting near a wall still
gets a path out. Replanning (:func:`replan_improved`) plans again from where the robot is, with
the static obstacles it has perceived marked on the map.
"""

from __future__ import annotations

import time

import numpy as np

from jaxnav.astar import AStarConfig, plan_many
from jaxnav.dwa.types import DWAConfig, DWAParams, decimal_float32
from jaxnav.geometry import polyline_clearance_kernel
from jaxnav.grid import Grid
from jaxnav.pipelines.registry import GlobalPlan, Pipeline


def planning_grid(grid, clearance_m: float | None, keep_free=()):
    """``grid`` with every cell blocked whose centre lies within ``clearance_m`` of a blocked
    square (the robot's configuration space for a disc of that radius); None = ``grid`` itself.

    ``keep_free``: world points (start, goal) whose surroundings stay free: cells within
    ``clearance_m + res`` of the point whose centre is at least as clear as the point's own cell
    (or clear enough anyway), so that a robot that starts closer to a wall than ``clearance_m``
    can still leave it.
    """
    if clearance_m is None:
        return grid
    df = grid.distance_field
    occ = grid.occupancy | (df < clearance_m)
    if keep_free:
        h, w = occ.shape
        ys, xs = np.mgrid[0:h, 0:w]
        centres_x = (xs + 0.5) * grid.resolution
        centres_y = (ys + 0.5) * grid.resolution
        for p in keep_free:
            cx, cy = (int(c) for c in grid.world_to_cell(np.asarray(p, float)[:2]))
            if not (0 <= cx < w and 0 <= cy < h) or grid.occupancy[cy, cx]:
                continue
            near = np.hypot(centres_x - p[0], centres_y - p[1]) <= clearance_m + grid.resolution
            own = min(df[cy, cx], clearance_m)
            occ = occ & ~(near & (df >= own - 1e-9) & ~grid.occupancy)
            occ[cy, cx] = False
    return Grid(occ, grid.resolution, meta=grid.meta)


def with_discs(grid, discs):
    """``grid`` with the cells whose squares overlap any disc ``(x, y, r)`` (m) blocked."""
    if not discs:
        return grid
    occ = grid.occupancy.copy()
    h, w = occ.shape
    res = grid.resolution
    ys, xs = np.mgrid[0:h, 0:w]
    for (ox, oy, r) in discs:
        dx = np.maximum(np.maximum(xs * res - ox, ox - (xs + 1) * res), 0.0)
        dy = np.maximum(np.maximum(ys * res - oy, oy - (ys + 1) * res), 0.0)
        occ |= dx * dx + dy * dy < r * r
    return grid.with_occupancy(occ)


def plan_margins(params: DWAParams, config: DWAConfig) -> tuple:
    """Configuration-space margins beyond the robot radius to try, in order (None = the raw
    map): the soft margin D, the hard margin, none."""
    d = float(params.safety_distance)
    hard = float(config.hard_margin)
    return tuple(dict.fromkeys([max(d, hard), hard, 0.0])) + (None,)


def plan_routes(grids, starts_xy, goals_xy, astar_config, robot_radii, margins_list):
    """A* for every query in the robot's configuration space, falling back along the margins
    (:func:`plan_margins`) until a path is found; queries go through ``plan_many`` together
    (parallel over CPU cores), one round per margin.

    Returns ``(results, margins)``: the ``PlanResult`` per query (the last tried when none was
    found) and the margin (m, or None) that gave it.
    """
    n = len(grids)
    results = [None] * n
    used = [None] * n
    todo = list(range(n))
    level = 0
    cache: dict = {}
    while todo:
        ask, cells_s, cells_g, pgrids = [], [], [], []
        for i in todo:
            margins = margins_list[i]
            if level >= len(margins):
                continue
            m = margins[level]
            clear = None if m is None else float(robot_radii[i]) + m
            key = (id(grids[i]), clear, tuple(np.round(starts_xy[i][:2], 6)),
                   tuple(np.round(goals_xy[i][:2], 6)))
            if key not in cache:
                cache[key] = planning_grid(grids[i], clear, (starts_xy[i], goals_xy[i]))
            g = cache[key]
            sc = tuple(int(c) for c in g.world_to_cell(np.asarray(starts_xy[i][:2], float)))
            gc = tuple(int(c) for c in g.world_to_cell(np.asarray(goals_xy[i][:2], float)))
            if not (g.is_free(sc) and g.is_free(gc)):
                continue
            ask.append(i)
            cells_s.append(sc)
            cells_g.append(gc)
            pgrids.append(g)
        if ask:
            got = plan_many(pgrids, cells_s, cells_g, astar_config)
            for i, res in zip(ask, got):
                results[i] = res
                used[i] = margins_list[i][level]
        todo = [i for i in todo if (results[i] is None or not results[i].found)
                and level + 1 < len(margins_list[i])]
        level += 1
    return results, used


class _NotFound:
    found = False
    cells = key_nodes = np.zeros((0, 2))
    length = raw_length = float("inf")
    turns = expanded = 0
    turn_angle_deg = 0.0
    min_clearance = float("nan")
    plan_time_s = 0.0


def astar_plans(scenarios, astar_config, params, configs) -> list[GlobalPlan]:
    """A* for every scenario from its start to its goal in the robot's configuration space."""
    t0 = time.perf_counter()
    results, used = plan_routes([s.grid for s in scenarios], [s.start for s in scenarios],
                                [s.goal for s in scenarios], astar_config,
                                [c.robot_radius for c in configs],
                                [plan_margins(params, c) for c in configs])
    wall = (time.perf_counter() - t0) / max(1, len(scenarios))
    out = []
    for s, res, m in zip(scenarios, results, used):
        plan = global_plan(s.grid, res if res is not None else _NotFound(), wall)
        # D (a float32 parameter) as written; the hard margin is a plain float already
        d = m is not None and m == float(params.safety_distance)
        plan.metrics["plan_margin"] = decimal_float32(m) if d else m
        out.append(plan)
    return out


def global_plan(grid, res, wall) -> GlobalPlan:
    """A* result ``res`` on ``grid`` as a :class:`GlobalPlan` (``wall``: the time per query
    when the result has none)."""
    found = bool(res.found)
    cells = np.asarray(res.cells if found else np.zeros((0, 2)), np.int64).reshape(-1, 2)
    path = grid.cell_to_world(cells) if len(cells) else np.zeros((0, 2))
    key_nodes = np.asarray(res.key_nodes if found else np.zeros((0, 2)),
                           np.float64).reshape(-1, 2)
    metrics = {"plan_found": found}
    for name in ("length", "turns", "turn_angle_deg", "expanded", "min_clearance"):
        v = getattr(res, name, None)
        if v is None or not np.isfinite(v):
            metrics[f"plan_{name}"] = None
        else:
            metrics[f"plan_{name}"] = int(v) if name in ("turns", "expanded") else float(v)
    if found:
        # Clearance on the real map (the search ran on the configuration-space one).
        metrics["plan_min_clearance"] = float(polyline_clearance_kernel(
            grid.occupancy, float(grid.resolution), np.ascontiguousarray(key_nodes, np.float64)))
    t = getattr(res, "plan_time_s", None)
    return GlobalPlan(found, path, key_nodes, float(t if t is not None else wall), metrics)


def improved_safety_distance(grid, robot_radius: float) -> float:
    """D (m) for improved A* smoothing on the raw map: robot radius + half a cell (> res/2 as
    eq. 9 needs). (The pipelines plan in configuration space and use A*'s default there.)"""
    return float(robot_radius) + 0.5 * grid.resolution


def improved_astar() -> AStarConfig:
    """The ``"improved"`` pipeline's A* configuration."""
    return AStarConfig.improved()


def traditional_astar() -> AStarConfig:
    """The ``"traditional"`` pipeline's A* configuration."""
    return AStarConfig.traditional()


def plan_improved(scenarios, params, configs):
    """The ``"improved"`` pipeline's global plans."""
    return astar_plans(scenarios, improved_astar(), params, configs)


def plan_traditional(scenarios, params, configs):
    """The ``"traditional"`` pipeline's global plans."""
    return astar_plans(scenarios, traditional_astar(), params, configs)


def replan_improved(requests, params):
    """Improved A* from each request's robot position with its discs marked."""
    grids = [with_discs(r.scenario.grid, r.blocked) for r in requests]
    results, _ = plan_routes(grids, [r.start_xy for r in requests],
                             [r.scenario.goal for r in requests], AStarConfig.improved(),
                             [r.config.robot_radius for r in requests],
                             [plan_margins(params, r.config) for r in requests])
    return [np.asarray(res.key_nodes, np.float64) if res is not None and res.found else None
            for res in results]


#: The paper's integrated planner: improved A* + improved DWA, with replanning.
IMPROVED = Pipeline("improved", plan_improved, DWAConfig.improved, replan=replan_improved,
                    astar=improved_astar)
#: The paper's baseline: traditional A* + traditional DWA, no replanning.
TRADITIONAL = Pipeline("traditional", plan_traditional, DWAConfig.traditional,
                       astar=traditional_astar)

__all__ = ["IMPROVED", "TRADITIONAL", "astar_plans", "global_plan", "improved_astar",
           "improved_safety_distance", "plan_improved", "plan_margins", "plan_routes",
           "plan_traditional", "planning_grid", "replan_improved", "traditional_astar",
           "with_discs"]
