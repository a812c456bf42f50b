"""Seeded scenario generator: a map, a far-apart connected start/goal, the improved pipeline's
global path, and moving obstacles that cross, meet head-on or weave across that path about when
the robot gets there -- hard to ignore, but each avoidable by a good local planner.

The paper's integrated experiments (section IV, Figs. 9-10) use obstacles at 0.2-0.8 m/s on
"adversarial" linear and sinusoidal trajectories that intersect the planned path. We reproduce
that design on seeded random maps:

- start and goal: free cells whose centres keep ``robot_radius + clearance_margin`` from every
  blocked square (the soft margin by default, so the robot can stand there comfortably),
  connected for that disc, at least ``min_distance_m`` apart; the route is the one the
  ``"improved"`` pipeline plans (:func:`jaxnav.pipelines.plan_routes`, configuration space);
- for each moving obstacle, a meeting point on the route at arc length ``s`` (stratified over
  25-85 % of it, so that several obstacles do not all meet the robot at once), the time ``t*`` the
  robot would get there at a nominal speed ``u`` (drawn in ``nominal_speed``, acceleration ramp
  from rest), and one of three motions placed so that the obstacle is at (or, head-on, beside)
  the meeting point at ``t*``:

  * ``crossing``: linear, perpendicular to the route; the robot can let it pass (wait) or pass
    before it;
  * ``head_on``: linear, along the route towards the robot, its track offset sideways by
    ``|o|`` so that it overlaps the robot's corridor by 0.05-0.35 m (a robot that keeps to its
    line collides) while the free room on the other side (measured on the map along the stretch
    where they meet) leaves the robot ``pass_margin`` m from the obstacle and ``wall_margin`` m
    from the wall when it keeps to that side; where no side has that room the obstacle crosses
    instead;
  * ``weaving``: sinusoidal (amplitude 0.3-0.8 m, period 3-8 s but at least ``2 pi A / u``
    for its speed ``u`` along the track, so that the weave's sideways speed never exceeds it:
    the obstacle weaves rather than darts, at most ``sqrt(2) u`` in all), either
    crossing (weaving along the route) or head-on with its sweep kept off the passing side as
    above;

- each obstacle appears ``visible_s`` (4-8 s, longer for slow crossers so that it appears at
  least ``appear_clearance`` m beyond the robot's and the obstacle's radii from the route) before
  the meeting, or at t = 0; it is moved earlier (never later) until, at the moment it appears, it
  keeps ``appear_clearance`` from wherever the robot can plausibly be: anywhere on the route
  between half the nominal progress and 1.25 x the progress at full speed (v_max 1 m/s from
  rest) + 2 m (the robot cuts the route's corners);
- with ``appearing=(lo, hi)``, that many static obstacles (``appearing_radius``) appear on the
  route at 35-75 % of its length, when the robot is nominally 3-6 m before them (and at least
  ``appear_clearance`` away even at full speed); each leaves a path around it on the map (checked
  with the planner), so replanning (or the local planner) can get past;
- ``time_limit = time_base_s + time_factor * L / mean(nominal_speed)`` for route length L.

Obstacles move whatever the robot does and may cross walls. Scenario ``i`` of ``seed`` depends
only on ``(seed, i)`` (and the options), not on ``count``. The ``"traffic"`` family (``route``
agents walking a warehouse's aisles) is :mod:`jaxnav.sim.traffic`; :func:`generate_scenarios`
dispatches on ``kind``.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from jaxnav.errors import ConfigError
from jaxnav.grid import Grid
from jaxnav.sim.robot_route import (
    arrival_time,
    count_pair_option,
    cumulative_length,
    pair_option,
    point_at,
    points_at,
    progress_at,
    start_goal_route,
)
from jaxnav.sim.scenario import DEFAULT_ROBOT_RADIUS, ObstacleSpec, Scenario, save_scenario
from jaxnav.sim.traffic import traffic_scenarios

KINDS = ("warehouse", "uniform")
MOTIONS = ("crossing", "head_on", "weaving")
#: Robot speed used to bound where it can be when an obstacle appears (m/s; DWAConfig().v_max).
_V_FAST = 1.0



def _make_map(kind, seed_seq, params) -> Grid:
    from jaxnav import maps
    if kind == "warehouse":
        return maps.warehouse(seed_seq, **params)
    p = {"width": 20, "height": 20, "density": 0.2, "resolution": 1.0, **params}
    return maps.uniform(p.pop("width"), p.pop("height"), p.pop("density"), seed_seq, **p)



def _free_runs(grid, points, directions, limit):
    """Free distance (m) from each of ``points`` (K, 2) along its ``directions`` row before a
    blocked cell (or the map's edge), sampled every quarter cell, at most ``limit``: (K,)."""
    step = 0.25 * grid.resolution
    n = int(limit / step)
    if n == 0:  # cells larger than 4 * limit: nothing sampled, as free as it gets
        return np.full(len(points), float(limit))
    ts = step * np.arange(1, n + 1)
    pts = points[:, None, :] + ts[None, :, None] * directions[:, None, :]
    free = grid.is_free(grid.world_to_cell(pts))
    return np.where(free.all(axis=1), float(limit), ts[np.argmin(free, axis=1)] - step)


def _lateral_room(grid, route, s_lo, s_hi, side_dir_sign):
    """Least free room (m) sideways of the route, on one side, over arc lengths [s_lo, s_hi]."""
    points, tangents, _ = points_at(route, np.linspace(s_lo, s_hi, 7))
    perps = np.stack([-tangents[:, 1], tangents[:, 0]], axis=1) * side_dir_sign
    return float(np.min(_free_runs(grid, points, perps, 3.0)))


def _far_enough(spec, t_appear, route, cum, u, a_max, clearance):
    """At ``t_appear`` the obstacle keeps ``clearance`` from every route point the robot can
    plausibly be at (between half the nominal progress and the full-speed progress)."""
    s_lo = 0.5 * progress_at(t_appear, u, a_max)
    # Full speed, plus slack: the robot cuts corners of the route (its arc length grows faster
    # than the distance it drives).
    s_hi = 1.25 * progress_at(t_appear, _V_FAST, a_max) + 2.0
    ss = np.linspace(s_lo, min(s_hi, cum[-1]), 25)
    p = spec.position_at(t_appear)
    pts = points_at(route, ss)[0]
    return float(np.min(np.hypot(*(pts - p).T))) >= clearance


def _place_appearance(spec, t_meet, visible, route, cum, u, a_max, clearance):
    """``spec`` with ``appear_at`` = ``t_meet - visible`` rounded to 0.1 s, moved earlier in
    0.5 s steps (down to 0) until :func:`_far_enough` holds."""
    t = max(0.0, round(t_meet - visible, 1))
    while t > 0 and not _far_enough(spec, t, route, cum, u, a_max, clearance):
        t = max(0.0, round(t - 0.5, 1))
    return ObstacleSpec(**{**spec.__dict__, "appear_at": t})


def _moving_obstacles(rng, grid, route, n, speed, radius, nominal_u, robot_radius, a_max,
                      appear_clearance, pass_margin, wall_margin):
    cum = cumulative_length(route)
    length = float(cum[-1])
    u = nominal_u
    edges = np.linspace(0.25, 0.85, n + 1)
    out = []
    for j in range(n):
        s = length * rng.uniform(edges[j], edges[j + 1])
        point, tangent, ahead = point_at(route, s)
        t_meet = arrival_time(s, u, a_max)
        sp = rng.uniform(*speed)
        r = rng.uniform(*radius)
        motion = MOTIONS[int(rng.integers(len(MOTIONS)))]
        side = 1.0 if rng.random() < 0.5 else -1.0
        perp = np.array([-tangent[1], tangent[0]])
        visible = rng.uniform(4.0, 8.0)
        along = motion == "head_on" or (motion == "weaving" and rng.random() < 0.5)
        amp = rng.uniform(0.3, 0.8) if motion == "weaving" else 0.0
        # The weave's sideways speed (2 pi A / T at its peak) stays within the obstacle's own
        # speed along its track: otherwise a 0.8 m, 3 s weave darts sideways at 1.7 m/s.
        t_min = max(3.0, 2.0 * math.pi * amp / sp)
        period = rng.uniform(t_min, max(t_min, 8.0)) if motion == "weaving" else 1.0
        offset = 0.0
        if along:
            # Appear no farther ahead than the straight stretch beyond the meeting point.
            visible = float(np.clip(ahead / sp, 2.0, visible))
            # Where they meet (the robot may be early or late): the stretch around s.
            lo_s, hi_s = max(0.0, s - 2.0), min(length, s + min(ahead, 2.0))
            overlap = rng.uniform(0.05, 0.35)  # how far the obstacle reaches into the corridor
            # The robot passes on side `side` (+1: +perp); the obstacle's track is offset to the
            # other side so that its near edge reaches `overlap` into the robot's corridor.
            need_shift = overlap + pass_margin  # how far the robot must move over
            rooms = {sd: _lateral_room(grid, route, lo_s, hi_s, sd) for sd in (1.0, -1.0)}
            ok = {sd: rooms[sd] - robot_radius - wall_margin >= need_shift for sd in rooms}
            if not ok[side]:
                side = -side
            if ok[side]:
                offset = -side * (r + robot_radius - overlap + amp)  # centre of the sweep
            else:
                along = False  # no room to pass anywhere here: make it cross instead
                motion = "crossing" if motion == "head_on" else motion
        direction = -tangent if along else -perp * side
        if not along:
            # Slow crossers appear early enough to start clear of the route.
            visible = max(visible, (r + robot_radius + appear_clearance) / sp)
        v = direction * sp
        if motion == "weaving":
            n_hat = np.array([-v[1], v[0]]) / sp
            centre = point + offset * perp
            # Along the route n_hat = -perp: the sweep is centre +- amp sideways, its near
            # extreme where a head-on obstacle's track would be (the offset includes amp).
            p0 = centre - v * t_meet - amp * math.sin(2 * math.pi * t_meet / period) * n_hat
            kind = "sinusoidal"
        else:
            p0 = point + offset * perp - v * t_meet
            kind = "linear"
        spec = ObstacleSpec(kind=kind, position=(float(p0[0]), float(p0[1])),
                            velocity=(float(v[0]), float(v[1])), radius=round(float(r), 3),
                            amplitude=float(amp), period=float(period), appear_at=0.0)
        spec = _place_appearance(spec, t_meet, visible, route, cum, u, a_max,
                                 r + robot_radius + appear_clearance)
        out.append((spec, motion if not (motion == "weaving" and along) else "weaving_head_on"))
    return out, length


def _appearing_obstacles(rng, grid, route, n, radius, nominal_u, robot_radius, a_max,
                         appear_clearance, start_xy, goal_xy, reroute):
    cum = cumulative_length(route)
    length = float(cum[-1])
    out = []
    edges = np.linspace(0.35, 0.75, n + 1)
    for j in range(n):
        for _ in range(12):
            s = length * rng.uniform(edges[j], edges[j + 1])
            p, _, _ = point_at(route, s)
            r = round(float(rng.uniform(*radius)), 3)
            gap = r + robot_radius + appear_clearance
            if (math.dist(p, start_xy) < gap + 1.0 or math.dist(p, goal_xy) < gap + 1.0):
                continue
            d = rng.uniform(3.0, 6.0)
            t_nominal = arrival_time(s - d, nominal_u, a_max)
            t_fast = arrival_time(s - gap, _V_FAST, a_max)
            t = max(0.0, round(min(t_nominal, t_fast), 1))
            disc = (float(p[0]), float(p[1]), r)
            if not reroute(disc):
                continue  # it would seal the only way: not fair
            out.append(ObstacleSpec(kind="static", position=(disc[0], disc[1]), radius=r,
                                    appear_at=t))
            break
    return out



def generate_scenarios(kind: str, count: int, seed: int, **options):
    """``count`` reproducible scenarios of one family: ``kind`` ``"warehouse"`` or
    ``"uniform"`` (moving linear/sinusoidal obstacles on that map kind,
    :func:`moving_obstacle_scenarios`, whose keyword options it takes) or ``"traffic"``
    (``route`` agents on warehouse maps, :func:`jaxnav.sim.traffic.traffic_scenarios`).
    Scenario ``i`` depends only on ``(seed, i)`` and the options."""
    if kind == "traffic":
        return traffic_scenarios(count, seed, **options)
    return moving_obstacle_scenarios(kind, count, seed, **options)


def moving_obstacle_scenarios(kind: str, count: int, seed: int, *, n_obstacles=(1, 4),
                              speed=(0.2, 0.8), radius=(0.25, 0.4), nominal_speed=(0.4, 0.8),
                              appearing=(0, 0), appearing_radius=(0.3, 0.5),
                              min_distance_m: float | None = None,
                              robot_radius: float = DEFAULT_ROBOT_RADIUS,
                              clearance_margin: float = 0.3, a_max: float = 0.2,
                              time_base_s: float = 15.0, time_factor: float = 2.0,
                              goal_tolerance: float | None = None, max_tries: int = 20,
                              appear_clearance: float = 1.5, pass_margin: float = 0.2,
                              wall_margin: float = 0.1, with_labels: bool = False,
                              **map_params) -> list[Scenario]:
    """``count`` reproducible scenarios on ``kind`` maps (``"warehouse"`` or ``"uniform"``).

    Args:
        kind: map generator, :func:`jaxnav.maps.warehouse` or :func:`jaxnav.maps.uniform`.
        count, seed: scenario ``i`` depends on ``(seed, i)`` only.
        n_obstacles: inclusive range of moving obstacles per scenario.
        speed: obstacle speed range, m/s. radius: obstacle radius range, m.
        nominal_speed: robot speed range (m/s) used to time the meetings.
        appearing: inclusive range of static obstacles that appear on the route (replanning).
        appearing_radius: their radius range, m.
        min_distance_m: start-goal distance; default 0.6 x the map's shorter side.
        robot_radius: m, used for the start/goal clearance (the scenarios keep the default robot).
        clearance_margin: m beyond the robot radius that start, goal and the connecting corridor
            keep from walls.
        a_max: m/s^2, the robot's acceleration for timing (the paper's 0.2).
        time_base_s, time_factor: the time limit formula (see the module docstring).
        goal_tolerance: m, written into the scenarios when given.
        appear_clearance: m beyond both radii that an obstacle keeps, when it appears, from where
            the robot can plausibly be.
        pass_margin, wall_margin: m; a head-on obstacle leaves room for the robot to pass this far
            from it and from the wall on one side.
        with_labels: also return, per scenario, what each obstacle does (``crossing``,
            ``head_on``, ``weaving``, ``weaving_head_on``, ``static``): ``(scenarios, labels)``.
        map_params: passed to the map generator (``resolution``, ``size_m`` for warehouse;
            ``width``, ``height``, ``density``, ``resolution`` for uniform; default 20 x 20 cells
            of 1 m at density 0.2, the paper's Table 2 setting).
    """
    from jaxnav.astar import AStarConfig
    from jaxnav.dwa.types import DWAConfig, DWAParams
    from jaxnav.pipelines import plan_margins, plan_routes, with_discs
    if kind not in KINDS:
        raise ConfigError(f"unknown kind {kind!r}; scenarios are generated for "
                          f"{', '.join(KINDS + ('traffic',))}", field="kind")
    if isinstance(count, bool) or not isinstance(count, int) or count < 0:
        raise ConfigError(f"must be a non-negative integer, got {count!r}", field="count")
    lo, hi = count_pair_option(n_obstacles, "n_obstacles")
    a_lo, a_hi = count_pair_option(appearing, "appearing")
    speed, radius = pair_option(speed, "speed"), pair_option(radius, "radius")
    appearing_radius = pair_option(appearing_radius, "appearing_radius")
    nominal = pair_option(nominal_speed, "nominal_speed")
    for name, val in (("clearance_margin", clearance_margin),
                      ("appear_clearance", appear_clearance), ("pass_margin", pass_margin),
                      ("wall_margin", wall_margin)):
        if not isinstance(val, (int, float)) or not math.isfinite(val) or val < 0:
            raise ConfigError(f"must be a finite number >= 0, got {val!r}", field=name)
    astar = AStarConfig.improved()
    margins = plan_margins(DWAParams.default(), DWAConfig.improved(robot_radius=robot_radius))
    out, labels = [], []
    for i in range(count):
        map_seed = np.random.SeedSequence(seed, spawn_key=(i, 0))
        rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(i, 1)))
        grid = _make_map(kind, map_seed, dict(map_params))
        start_xy, goal_xy, route, theta = start_goal_route(
            grid, rng, robot_radius=robot_radius, clearance_margin=clearance_margin,
            min_distance_m=min_distance_m, max_tries=max_tries,
            what=f"{kind} map {i} of seed {seed}")
        n = int(rng.integers(lo, hi + 1))
        u = rng.uniform(*nominal)
        moving, length = _moving_obstacles(rng, grid, route, n, speed, radius, u, robot_radius,
                                           a_max, appear_clearance, pass_margin, wall_margin)
        obstacles = [o for o, _ in moving]
        what = [m for _, m in moving]
        n_app = int(rng.integers(a_lo, a_hi + 1)) if a_hi > 0 else 0
        if n_app:
            def reroute(disc, g=grid):
                (r,), _ = plan_routes([with_discs(g, [disc])], [start_xy], [goal_xy], astar,
                                      [robot_radius], [margins])
                return r is not None and r.found
            obstacles += _appearing_obstacles(rng, grid, route, n_app, appearing_radius, u,
                                              robot_radius, a_max, appear_clearance, start_xy,
                                              goal_xy, reroute)
            what += ["static"] * (len(obstacles) - len(what))
        labels.append(tuple(what))
        limit = float(math.ceil(time_base_s + time_factor * length / np.mean(nominal)))
        out.append(Scenario(grid=grid, start=(float(start_xy[0]), float(start_xy[1]), theta),
                            goal=(float(goal_xy[0]), float(goal_xy[1])),
                            obstacles=tuple(obstacles), time_limit=limit,
                            goal_tolerance=goal_tolerance, name=f"{kind}-s{seed}-{i:05d}"))
    return (out, labels) if with_labels else out


# What introspection (the sweep's option check) reads as the keywords: the moving-obstacle
# families'; the traffic family's are those of jaxnav.sim.traffic.traffic_scenarios.
generate_scenarios.__wrapped__ = moving_obstacle_scenarios


def scenario_file_names(scenarios) -> list[str]:
    """The ``<name>.json`` file names :func:`write_scenarios` gives ``scenarios``."""
    return [f"{s.name or f'scenario_{i:05d}'}.json" for i, s in enumerate(scenarios)]


def write_scenarios(scenarios, out_dir: str | os.PathLike, *, map_as: str = "rows") -> list[Path]:
    """Write ``<name>.json`` files (``map_as="file"``: the map as ``<name>.map`` beside each).

    Returns the JSON paths.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    return [save_scenario(s, out_dir / name, map_as=map_as)
            for s, name in zip(scenarios, scenario_file_names(scenarios))]
