"""From scenarios to an :class:`~jaxnav.sim.types.EpisodeBatch`: padded shapes, per-robot
configurations, the route nodes, the DWA world of each map and the line-of-sight row window."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import MutableMapping, Sequence

import jax
import numpy as np

from jaxnav.dwa.types import DWAConfig
from jaxnav.errors import ConfigError
from jaxnav.sim.clearance import row_blocked_neighbours
from jaxnav.sim.obstacles import (
    route_points,
    tracks_from_specs,
)
from jaxnav.sim.rules import BLIND_AHEAD_M, BLIND_SIDE_M
from jaxnav.sim.scenario import Scenario
from jaxnav.sim.types import EpisodeBatch


def robot_config(config: DWAConfig, robot: dict) -> DWAConfig:
    """``config`` with a scenario's ``robot`` overrides (radius -> robot_radius, limits)."""
    changes = {("robot_radius" if k == "radius" else k): float(v) for k, v in robot.items()}
    return dataclasses.replace(config, **changes) if changes else config


def auto_subdivide(resolution: float, target: float = 0.05, shape=None,
                   max_cells: int = 600) -> int:
    """Subdivision of the DWA's distance field: sub-cells of at most ``target`` m, an odd count
    (1, 3, 5...) so that every map cell's centre is a sub-cell centre, and (given the map's
    ``shape``) no more than ``max_cells`` sub-cells along a side (memory: a batch holds one field
    per episode).

    Why fine: the DWA's static clearance is a lower bound that errs low by up to ``sqrt(2)``
    sub-cells and jumps where a rollout crosses a sub-cell boundary. Those jumps are noise in the
    clearance term and in admissibility: with 0.25 m cells a rollout that moves 1 cm can look
    13 cm closer to a wall than standing still, enough for the DWA to prefer standing. At 5 cm the
    error is a few cm (mean 2 cm on the warehouse maps, against 10 cm at 0.25 m).

    Why odd: a robot following a route through cell centres of a coarse map (the paper's 1 m
    cells, a 0.3 m robot: 0.2 m of true clearance in a one-cell passage) must not see contact
    there; with an even split the centre is a sub-cell corner and the bound loses ``sub_res /
    sqrt(2)``.
    """
    k = max(1, math.ceil(resolution / target - 1e-9))
    k = k + 1 if k % 2 == 0 else k
    if shape is not None:
        cap = max(1, max_cells // max(int(shape[0]), int(shape[1]), 1))
        if k > cap:
            k = cap if cap % 2 == 1 else cap - 1
    return max(k, 1)


def route_nodes(key_nodes, grid, start, goal) -> np.ndarray:
    """The route the robot follows: the planner's key nodes (metres) without a first node in the
    start's cell, ending at the exact goal (replacing a last node in the goal's cell).

    Returns ``(M, 2)`` float64, ``M >= 1``.
    """
    nodes = np.asarray(key_nodes if key_nodes is not None else np.zeros((0, 2)),
                       dtype=np.float64).reshape(-1, 2)
    start_cell = grid.world_to_cell(np.asarray(start[:2]))
    goal_cell = grid.world_to_cell(np.asarray(goal))
    if len(nodes) and np.array_equal(grid.world_to_cell(nodes[0]), start_cell):
        nodes = nodes[1:]
    if len(nodes) and np.array_equal(grid.world_to_cell(nodes[-1]), goal_cell):
        nodes = nodes[:-1]
    return np.concatenate([nodes, np.asarray(goal, np.float64).reshape(1, 2)])


def batch_shapes(scenarios: Sequence[Scenario], key_nodes_list, *, subdivide=None,
                 multiple: int = 1) -> dict:
    """Common padded shapes for a set of scenarios: map ``(H, W)``, DWA world ``(Hw, Ww)``,
    key nodes ``M``; rounded up to ``multiple`` so that nearby sizes share one compilation."""
    def up(n):
        return int(-(-n // multiple) * multiple)
    hs = [s.grid.height for s in scenarios]
    ws = [s.grid.width for s in scenarios]
    subs = [subdivide or auto_subdivide(s.grid.resolution, shape=s.grid.shape)
            for s in scenarios]
    ms = [len(route_nodes(k, s.grid, s.start, s.goal)) for s, k in zip(scenarios, key_nodes_list)]
    return {"map": (up(max(hs)), up(max(ws))),
            "world": (up(max(h * k for h, k in zip(hs, subs))),
                      up(max(w * k for w, k in zip(ws, subs)))),
            "key_nodes": up(max(ms)),
            "waypoints": up(max(route_points(s.obstacles) for s in scenarios))}


def sight_rows(scenarios: Sequence[Scenario], config: DWAConfig, height: int) -> int:
    """Map rows a line-of-sight query scans (:func:`jaxnav.sim.sensing.line_of_sight`'s
    ``rows``): every segment the step tests fits. Sensed obstacles' centres lie within
    ``sensor_range`` plus their radius (taken as at least 1 m, so that chunks of one set agree),
    blind-corner probes within :data:`BLIND_AHEAD_M` plus :data:`BLIND_SIDE_M`; rounded up to 8
    rows (chunks share a compilation), at most ``height``."""
    radius = max([1.0] + [o.radius for s in scenarios for o in s.obstacles])
    reach = max(config.sensor_range + radius, max(BLIND_AHEAD_M) + max(BLIND_SIDE_M))
    res = min(s.grid.resolution for s in scenarios)
    rows = math.ceil(reach / res + 1e-6) + 2
    return int(min(height, -(-rows // 8) * 8))


def batch_scenarios(scenarios: Sequence[Scenario], key_nodes_list, config: DWAConfig, *,
                    shapes: dict | None = None, subdivide: int | None = None,
                    world_cache: MutableMapping | None = None) -> EpisodeBatch:
    """Pad scenarios to common shapes and stack them into an :class:`EpisodeBatch` (NumPy leaves).

    Args:
        scenarios: E scenarios; every one's robot overrides must already be in ``config``
            (:func:`robot_config`; :func:`jaxnav.sim.simulate` groups scenarios by it).
        key_nodes_list: E arrays ``(M_i, 2)`` metres, the planner's key nodes from start to goal
            (or None: head straight for the goal). See :func:`route_nodes`.
        config: the DWA configuration; ``max_obstacles`` slots, ``robot_radius``, ``dt``.
        shapes: from :func:`batch_shapes` (default: this batch's own), so that chunks of one
            run share shapes and compile once.
        subdivide: DWA distance-field subdivision per cell; None = :func:`auto_subdivide`.
        world_cache: a mapping that keeps each map's DWA world (the distance field at its
            subdivision and the row-blocked neighbours) across calls, for callers that batch
            the same scenarios again (a sweep's parameter points); keyed by the grid object's
            identity (an entry holds its grid, so a reused id is rebuilt, not mistaken; a grid
            edited in place is not noticed). Default: one per call.
    Maps are padded below and to the right with blocked cells, like the outside of the map.
    """
    from jaxnav.dwa.world import static_world_arrays
    if len(scenarios) == 0:
        raise ConfigError("need at least one scenario", field="scenarios")
    if len(key_nodes_list) != len(scenarios):
        raise ConfigError(f"{len(key_nodes_list)} key-node arrays for {len(scenarios)} scenarios",
                          field="key_nodes_list")
    shapes = shapes or batch_shapes(scenarios, key_nodes_list, subdivide=subdivide)
    (h, w), world_shape, m = shapes["map"], shapes["world"], shapes["key_nodes"]
    n_wp = shapes.get("waypoints") or max(route_points(s.obstacles) for s in scenarios)
    dt = config.dt
    window = np.arange(shapes.get("sight_rows") or sight_rows(scenarios, config, h),
                       dtype=np.int32)
    cache = {} if world_cache is None else world_cache  # by grid: many scenarios on one map
    cols = {name: [] for name in EpisodeBatch._fields}
    for s, kn in zip(scenarios, key_nodes_list):
        if robot_config(config, s.robot) != config:
            raise ConfigError(f"scenario {s.label!r} overrides the robot ({s.robot}); pass "
                              "robot_config(config, scenario.robot)", field="robot")
        g = s.grid
        sub = subdivide or auto_subdivide(g.resolution, shape=g.shape)
        key = (id(g), (h, w), tuple(world_shape), sub)
        hit = cache.get(key)
        if hit is None or hit[0] is not g:  # (an id may be reused once its grid is gone)
            if g.height > h or g.width > w:
                raise ConfigError(f"map {g.shape} exceeds the batch shape {(h, w)}", field="shapes")
            world = static_world_arrays(g, world_shape, subdivide=sub)
            occ = np.ones((h, w), bool)
            occ[:g.height, :g.width] = g.occupancy
            left, right = row_blocked_neighbours(occ)
            cache[key] = hit = (g, world, left, right)
        _, world, left, right = hit
        route = route_nodes(kn, s.grid, s.start, s.goal)
        if len(route) > m:
            raise ConfigError(f"{len(route)} route nodes exceed the batch's {m}", field="shapes")
        nodes = np.repeat(route[-1:], m, axis=0)
        nodes[:len(route)] = route
        cols["world"].append(world)
        cols["blocked_left"].append(left)
        cols["blocked_right"].append(right)
        cols["resolution"].append(np.float32(s.grid.resolution))
        cols["sight_rows"].append(window)
        cols["start"].append(np.asarray(s.start, np.float32))
        cols["goal"].append(np.asarray(s.goal, np.float32))
        cols["key_nodes"].append(nodes.astype(np.float32))
        cols["n_key_nodes"].append(np.int32(len(route)))
        cols["key_mask"].append(np.arange(m) < len(route))
        cols["tracks"].append(tracks_from_specs(s.obstacles, config.max_obstacles, n_wp))
        cols["time_limit"].append(np.float32(s.time_limit))
        cols["step_limit"].append(np.int32(math.ceil(s.time_limit / dt - 1e-6)))
        cols["robot_radius"].append(np.float32(config.robot_radius))
        cols["goal_tolerance"].append(np.float32(s.goal_tolerance or -1.0))
    return EpisodeBatch(**{k: jax.tree.map(lambda *xs: np.stack(xs), *v) for k, v in cols.items()})


def steps_for(scenarios: Sequence[Scenario], dt: float, multiple: int = 1) -> int:
    """``max_steps`` covering every scenario's time limit, rounded up to ``multiple``."""
    n = max(math.ceil(s.time_limit / dt - 1e-6) for s in scenarios)
    return int(-(-n // multiple) * multiple)
