"""The robot's route through a generated scenario and the robot's timing along it.

What the scenario families share (:mod:`jaxnav.sim.generator`, :mod:`jaxnav.sim.traffic`): a
far-apart start and goal with the route the ``"improved"`` pipeline plans between them, points
along that route, and when a robot that starts from rest at a nominal speed gets there.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from jaxnav.errors import ConfigError, PlanningError
from jaxnav.grid import Grid
from jaxnav.sim.scenario import DEFAULT_ROBOT_RADIUS


def pair_option(v, name, positive=True):
    """A generator option ``(low, high)`` of numbers (``0 < low`` if ``positive``)."""
    try:
        lo, hi = (float(v[0]), float(v[1]))
    except (TypeError, ValueError, IndexError):
        raise ConfigError(f"must be a (low, high) pair, got {v!r}", field=name) from None
    if not (math.isfinite(lo) and math.isfinite(hi)) or lo > hi or (positive and lo <= 0):
        raise ConfigError(f"must be finite with 0 < low <= high, got {v!r}", field=name)
    return lo, hi


def count_pair_option(v, name):
    """A generator option ``(low, high)`` of counts, ``0 <= low <= high``."""
    try:
        lo, hi = (int(v[0]), int(v[1]))
    except (TypeError, ValueError, IndexError):
        raise ConfigError(f"must be a (low, high) pair of counts, got {v!r}", field=name) from None
    if lo < 0 or lo > hi:
        raise ConfigError(f"must be 0 <= low <= high, got {v!r}", field=name)
    return lo, hi


def route_polyline(start_xy, key_nodes, goal_xy) -> np.ndarray:
    """The route ``(M, 2)`` m from the start through the key nodes to the goal, repeats
    dropped."""
    pts = [np.asarray(start_xy, float)]
    for k in np.asarray(key_nodes, float).reshape(-1, 2):
        if np.hypot(*(k - pts[-1])) > 1e-9:
            pts.append(k)
    if np.hypot(*(np.asarray(goal_xy) - pts[-1])) > 1e-9:
        pts.append(np.asarray(goal_xy, float))
    return np.array(pts)


def cumulative_length(route):
    """Arc length (m) at each vertex of ``route`` ``(M, 2)``, ``(M,)``."""
    seg = np.diff(route, axis=0)
    return np.concatenate([[0.0], np.cumsum(np.hypot(seg[:, 0], seg[:, 1]))])


def points_at(route, ss):
    """Points ``(K, 2)``, unit tangents ``(K, 2)`` and the remaining lengths of their segments
    ``(K,)`` at the arc lengths ``ss`` ``(K,)`` along ``route``."""
    seg = np.diff(route, axis=0)
    lens = np.hypot(seg[:, 0], seg[:, 1])
    cum = np.concatenate([[0.0], np.cumsum(lens)])
    ss = np.asarray(ss, dtype=float)
    j = np.clip(np.searchsorted(cum, ss, side="right") - 1, 0, len(lens) - 1)
    scale = np.maximum(lens[j], 1e-12)
    u = (ss - cum[j]) / scale
    return route[j] + u[:, None] * seg[j], seg[j] / scale[:, None], cum[j + 1] - ss


def point_at(route, s):
    """Point, unit tangent and the remaining length of the segment at arc length ``s``."""
    points, tangents, remaining = points_at(route, [s])
    return points[0], tangents[0], float(remaining[0])


def arrival_time(s, u, a_max):
    """Time to cover arc length ``s`` from rest: ramp at ``a_max`` to ``u``, then cruise."""
    s = max(float(s), 0.0)
    ramp = u / a_max
    if s <= 0.5 * u * ramp:
        return math.sqrt(2 * s / a_max)
    return ramp + (s - 0.5 * u * ramp) / u


def progress_at(t, u, a_max):
    """Arc length covered in time ``t`` from rest (inverse of :func:`arrival_time`)."""
    ramp = u / a_max
    if t <= ramp:
        return 0.5 * a_max * t * t
    return 0.5 * u * ramp + u * (t - ramp)


@functools.lru_cache(maxsize=8)
def default_plan_margins(robot_radius: float) -> tuple:
    """The improved pipeline's configuration-space margins (default parameters) for a robot."""
    from jaxnav.dwa.types import DWAConfig, DWAParams
    from jaxnav.pipelines import plan_margins
    return plan_margins(DWAParams.default(), DWAConfig.improved(robot_radius=robot_radius))


def planned_route(grid: Grid, start_xy, goal_xy, robot_radius: float = DEFAULT_ROBOT_RADIUS):
    """The ``"improved"`` pipeline's global route ``(M, 2)`` (m: start, key nodes, goal) with
    the default parameters (:func:`jaxnav.pipelines.plan_routes`), or None when none is found."""
    from jaxnav.astar import AStarConfig
    from jaxnav.pipelines import plan_routes
    (result,), _ = plan_routes([grid], [start_xy], [goal_xy], AStarConfig.improved(),
                               [robot_radius], [default_plan_margins(float(robot_radius))])
    if result is None or not result.found:
        return None
    return route_polyline(start_xy, result.key_nodes, goal_xy)


def start_goal_route(grid: Grid, rng: np.random.Generator, *,
                     robot_radius: float = DEFAULT_ROBOT_RADIUS, clearance_margin: float = 0.3,
                     min_distance_m: float | None = None, max_tries: int = 20,
                     what: str = "the map"):
    """A far-apart start and goal on ``grid`` and the robot's route between them.

    Start and goal are free cells whose centres keep ``robot_radius + clearance_margin`` from
    every blocked square, connected for that disc, at least ``min_distance_m`` apart (default
    0.6 x the map's shorter side, lowered by 0.8 x when the free component is too small); the
    route is the ``"improved"`` pipeline's global plan (:func:`jaxnav.pipelines.plan_routes`).

    Returns:
        ``(start_xy (2,), goal_xy (2,), route (M, 2), theta)``: metres, the route from start
        through the key nodes to the goal, and the heading (rad) of its first segment.

    Raises:
        PlanningError: no start/goal pair with a route in ``max_tries`` draws (``what`` names
            the map in the message).
    """
    from jaxnav.maps import random_start_goal
    # The robot disc's free space: cell centres at least radius + margin from any square.
    roomy = Grid(grid.distance_field < robot_radius + clearance_margin, grid.resolution)
    dist = min_distance_m if min_distance_m is not None else 0.6 * min(grid.size_m)
    for _ in range(max_tries):
        try:
            s_cell, g_cell = random_start_goal(roomy, rng, dist)
        except PlanningError:
            dist *= 0.8  # the free component is smaller than asked; settle for less
            continue
        start_xy = grid.cell_to_world(s_cell)
        goal_xy = grid.cell_to_world(g_cell)
        route = planned_route(grid, start_xy, goal_xy, robot_radius)
        if route is not None:
            break
    else:
        raise PlanningError(f"no connected start/goal found on {what} in {max_tries} tries",
                            field="seed")
    first = route[1] - route[0] if len(route) > 1 else np.array([1.0, 0.0])
    return start_xy, goal_xy, route, float(math.atan2(first[1], first[0]))
