"""Seeded scenario generator: a map, a far-apart connected start/goal, the improved A* path, and
moving obstacles that cross or meet that path head-on about when the robot gets there.

The paper's integrated experiments (section IV, Figs. 9-10) use obstacles at 0.2-0.8 m/s on
"adversarial" linear and sinusoidal trajectories that intersect the planned path. We reproduce
that design on seeded random maps:

- start and goal: free cells, connected for the robot disc (on the map inflated by the robot
  radius plus ``clearance_margin``), at least ``min_distance_m`` apart; planned with improved A*;
- for each obstacle, a meeting point on the path at arc length ``s`` (spread over 25-85 % of the
  path), the time ``t*`` the robot would get there at a nominal speed ``u`` (drawn in
  ``nominal_speed``, with the acceleration ramp from rest), and one of three motions placed so that
  the obstacle is at the meeting point at ``t*``:
  ``crossing`` (linear, perpendicular to the path), ``head_on`` (linear, along the path towards the
  robot) and ``weaving`` (sinusoidal, crossing or head-on, amplitude 0.3-0.8 m, period 3-8 s);
- each obstacle appears ``visible_s`` (4-8 s) before the meeting time (or at t = 0), so it comes
  out of the racks rather than crossing the whole map, and never on top of the robot's start;
- ``time_limit = time_base_s + time_factor * L / mean(nominal_speed)`` for path length L.

Scenario ``i`` of ``seed`` depends only on ``(seed, i)``, not on ``count``.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from jaxnav.errors import ConfigError, PlanningError
from jaxnav.grid import Grid
from jaxnav.sim.scenario import DEFAULT_ROBOT_RADIUS, ObstacleSpec, Scenario, save_scenario

KINDS = ("warehouse", "uniform")
MOTIONS = ("crossing", "head_on", "weaving")


def _pair(v, name, positive=True):
    try:
        lo, hi = (float(v[0]), float(v[1]))
    except (TypeError, ValueError, IndexError):
        raise ConfigError(f"must be a (low, high) pair, got {v!r}", field=name) from None
    if not (math.isfinite(lo) and math.isfinite(hi)) or lo > hi or (positive and lo <= 0):
        raise ConfigError(f"must be finite with 0 < low <= high, got {v!r}", field=name)
    return lo, hi


def _make_map(kind, seed_seq, params) -> Grid:
    from jaxnav import maps
    if kind == "warehouse":
        return maps.warehouse(seed_seq, **params)
    p = {"width": 20, "height": 20, "density": 0.2, "resolution": 1.0, **params}
    return maps.uniform(p.pop("width"), p.pop("height"), p.pop("density"), seed_seq, **p)


def _route(start_xy, key_nodes, goal_xy) -> np.ndarray:
    pts = [np.asarray(start_xy, float)]
    for k in np.asarray(key_nodes, float).reshape(-1, 2):
        if np.hypot(*(k - pts[-1])) > 1e-9:
            pts.append(k)
    if np.hypot(*(np.asarray(goal_xy) - pts[-1])) > 1e-9:
        pts.append(np.asarray(goal_xy, float))
    return np.array(pts)


def _point_at(route, s):
    """Point, unit tangent and the remaining length of the segment at arc length ``s``."""
    seg = np.diff(route, axis=0)
    lens = np.hypot(seg[:, 0], seg[:, 1])
    cum = np.concatenate([[0.0], np.cumsum(lens)])
    j = int(np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(lens) - 1))
    u = (s - cum[j]) / max(lens[j], 1e-12)
    tangent = seg[j] / max(lens[j], 1e-12)
    return route[j] + u * seg[j], tangent, cum[j + 1] - s


def _arrival_time(s, u, a_max):
    """Time to cover arc length ``s`` from rest: ramp at ``a_max`` to ``u``, then cruise."""
    ramp = u / a_max
    if s <= 0.5 * u * ramp:
        return math.sqrt(2 * s / a_max)
    return ramp + (s - 0.5 * u * ramp) / u


def _obstacles(rng, route, start_xy, n, speed, radius, nominal, robot_radius, a_max):
    seg = np.diff(route, axis=0)
    length = float(np.hypot(seg[:, 0], seg[:, 1]).sum())
    u = rng.uniform(*nominal)
    # Stratified meeting points so that several obstacles do not all meet the robot at once.
    edges = np.linspace(0.25, 0.85, n + 1)
    out = []
    for j in range(n):
        s = length * rng.uniform(edges[j], edges[j + 1])
        point, tangent, ahead = _point_at(route, s)
        t_meet = _arrival_time(s, u, a_max)
        sp = rng.uniform(*speed)
        r = rng.uniform(*radius)
        motion = MOTIONS[int(rng.integers(len(MOTIONS)))]
        side = 1.0 if rng.random() < 0.5 else -1.0
        perp = np.array([-tangent[1], tangent[0]]) * side
        visible = rng.uniform(4.0, 8.0)
        if motion == "crossing":
            direction = -perp
        elif motion == "head_on":
            direction = -tangent
            # Appear no farther ahead than the straight stretch of path beyond the meeting point.
            visible = float(np.clip(ahead / sp, 2.0, visible))
        else:
            direction = -perp if rng.random() < 0.5 else -tangent
        v = direction * sp
        amp, period = 0.0, 1.0
        if motion == "weaving":
            amp, period = rng.uniform(0.3, 0.8), rng.uniform(3.0, 8.0)
            n_hat = np.array([-v[1], v[0]]) / sp
            p0 = point - v * t_meet - amp * math.sin(2 * math.pi * t_meet / period) * n_hat
            kind = "sinusoidal"
        else:
            p0 = point - v * t_meet
            kind = "linear"
        appear = max(0.0, round(t_meet - visible, 1))
        spec = ObstacleSpec(kind=kind, position=(float(p0[0]), float(p0[1])),
                            velocity=(float(v[0]), float(v[1])), radius=round(float(r), 3),
                            amplitude=float(amp), period=float(period), appear_at=appear)
        # Never appear on (or right next to) the robot's start.
        while np.hypot(*(spec.position_at(spec.appear_at) - start_xy)) < r + robot_radius + 1.0:
            spec = ObstacleSpec(**{**spec.__dict__, "appear_at": round(spec.appear_at + 0.5, 1)})
        out.append(spec)
    return tuple(out), length


def generate_scenarios(kind: str, count: int, seed: int, *, n_obstacles=(1, 4),
                       speed=(0.2, 0.8), radius=(0.25, 0.4), nominal_speed=(0.5, 0.8),
                       min_distance_m: float | None = None,
                       robot_radius: float = DEFAULT_ROBOT_RADIUS, clearance_margin: float = 0.05,
                       a_max: float = 0.2, time_base_s: float = 15.0, time_factor: float = 2.0,
                       goal_tolerance: float | None = None, max_tries: int = 20,
                       **map_params) -> list[Scenario]:
    """``count`` reproducible scenarios on ``kind`` maps (``"warehouse"`` or ``"uniform"``).

    Args:
        kind: map generator, :func:`jaxnav.maps.warehouse` or :func:`jaxnav.maps.uniform`.
        count, seed: scenario ``i`` depends on ``(seed, i)`` only.
        n_obstacles: inclusive range of moving obstacles per scenario.
        speed: obstacle speed range, m/s. radius: obstacle radius range, m.
        nominal_speed: robot speed range (m/s) used to time the meetings.
        min_distance_m: start-goal distance; default 0.6 x the map's shorter side.
        robot_radius: m, used for the start/goal clearance (the scenarios keep the default robot).
        clearance_margin: m beyond the robot radius that start, goal and the connecting corridor
            keep from walls.
        a_max: m/s^2, the robot's acceleration for timing (the paper's 0.2).
        time_base_s, time_factor: the time limit formula (see the module docstring).
        goal_tolerance: m, written into the scenarios when given.
        map_params: passed to the map generator (``resolution``, ``size_m`` for warehouse;
            ``width``, ``height``, ``density``, ``resolution`` for uniform; default 20 x 20 cells
            of 1 m at density 0.2, the paper's Table 2 setting).
    """
    from jaxnav.astar import AStarConfig, plan
    from jaxnav.maps import random_start_goal
    from jaxnav.sim.api import improved_safety_distance
    if kind not in KINDS:
        raise ConfigError(f"unknown kind {kind!r}; scenarios are generated for "
                          f"{', '.join(KINDS)}", field="kind")
    if isinstance(count, bool) or not isinstance(count, int) or count < 0:
        raise ConfigError(f"must be a non-negative integer, got {count!r}", field="count")
    lo, hi = (int(n_obstacles[0]), int(n_obstacles[1]))
    if lo < 0 or lo > hi:
        raise ConfigError(f"must be 0 <= low <= high, got {n_obstacles!r}", field="n_obstacles")
    speed, radius = _pair(speed, "speed"), _pair(radius, "radius")
    nominal = _pair(nominal_speed, "nominal_speed")
    out = []
    for i in range(count):
        map_seed = np.random.SeedSequence(seed, spawn_key=(i, 0))
        rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(i, 1)))
        grid = _make_map(kind, map_seed, dict(map_params))
        res = grid.resolution
        # The robot disc's free space: cell centres at least radius + margin from any square.
        roomy = Grid(grid.distance_field < robot_radius + clearance_margin, res)
        dist = (min_distance_m if min_distance_m is not None
                else 0.6 * min(grid.size_m))
        cfg = AStarConfig.improved(safety_distance=improved_safety_distance(grid, robot_radius))
        for _ in range(max_tries):
            try:
                s_cell, g_cell = random_start_goal(roomy, rng, dist)
            except PlanningError:
                dist *= 0.8  # the free component is smaller than asked; settle for less
                continue
            result = plan(grid, s_cell, g_cell, cfg)
            if result.found:
                break
        else:
            raise PlanningError(f"no connected start/goal found on {kind} map {i} of seed "
                                f"{seed} in {max_tries} tries", field="seed")
        start_xy = grid.cell_to_world(s_cell)
        goal_xy = grid.cell_to_world(g_cell)
        route = _route(start_xy, result.key_nodes, goal_xy)
        first = route[1] - route[0] if len(route) > 1 else np.array([1.0, 0.0])
        theta = float(math.atan2(first[1], first[0]))
        n = int(rng.integers(lo, hi + 1))
        obstacles, length = _obstacles(rng, route, start_xy, n, speed, radius, nominal,
                                       robot_radius, a_max)
        limit = float(math.ceil(time_base_s + time_factor * length / np.mean(nominal)))
        out.append(Scenario(grid=grid, start=(float(start_xy[0]), float(start_xy[1]), theta),
                            goal=(float(goal_xy[0]), float(goal_xy[1])), obstacles=obstacles,
                            time_limit=limit, goal_tolerance=goal_tolerance,
                            name=f"{kind}-s{seed}-{i:05d}"))
    return out


def write_scenarios(scenarios, out_dir: str | os.PathLike, *, map_as: str = "rows") -> list[Path]:
    """Write ``<name>.json`` files (``map_as="file"``: the map as ``<name>.map`` beside each).

    Returns the JSON paths.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for i, s in enumerate(scenarios):
        name = s.name or f"scenario_{i:05d}"
        paths.append(save_scenario(s, out_dir / f"{name}.json", map_as=map_as))
    return paths
