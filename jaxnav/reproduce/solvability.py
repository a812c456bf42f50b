"""How many navigation scenarios can be solved at all: space-time reachability of an omniscient,
holonomic disc robot.

The navigation target (``jaxnav reproduce --navigation``) asks the improved planner to
reach the goal in >= 95 % of generated scenarios. This module bounds what *any* planner can
reach on them, so that a shortfall can be read as the planner's or the scenarios'.

The robot here knows every obstacle's future, has no heading and no acceleration limit, and only
its speed is bounded (``|p(t_{k+1}) - p(t_k)| <= v_max dt``). It is judged by the simulator's
rules: at every control time ``t_k = k dt`` its disc must keep clear of the blocked squares (the
area outside the map counts as blocked) and of every present obstacle disc; it succeeds at the
first ``t_k`` within the goal tolerance, up to the scenario's step limit. The set of positions
it can occupy at ``t_k`` is propagated on a grid of ``h``-sided cells, two ways:

- **optimistic** (an upper bound): a cell is kept if some point in it *could* be safe (its
  centre passes the tests with ``h / sqrt 2`` of slack) and it lies within ``v_max dt`` of a kept
  cell *square* (square-to-square distance). Every real trajectory stays inside these sets, so
  ``collision`` (the set empties: every robot is hit) and ``timeout`` are certain failures for
  any planner, kinematics aside, and ``goal_time`` is a lower bound on arrival.
- **lattice** (a witness): the robot stands on cell centres and moves by displacements of length
  at most ``v_max dt``; safety is tested exactly at those points. A ``goal`` here is a real
  trajectory of a speed-limited point robot that succeeds under the simulator's rules.

A scenario that the lattice robot solves is solvable for a holonomic robot; one the optimistic
bound fails is unsolvable for every robot; the unicycle of the paper (``omega_max`` 20 deg/s,
``a_max`` 0.2 m/s^2, no reversing) can do at most what the holonomic one does.

:func:`unicycle_witness` goes further for that robot itself: a seeded beam search, with the
obstacles' future known, for a trajectory within all its limits, returned as an episode result
that :mod:`jaxnav.verify` checks (finding none proves nothing).

    from jaxnav.reproduce.solvability import solvability
    print(solvability("scenarios/warehouse-s7-00012.json"))

    jaxnav solvability "out/navigation/scenarios/*.json" \\
        --results out/navigation/results/improved.jsonl --csv solvability.csv \\
        --witness witnesses.jsonl   # then: jaxnav verify witnesses.jsonl out/.../*.json
"""

from __future__ import annotations

import glob
import heapq
import json
import math
from collections import Counter
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path

import numba
import numpy as np

from jaxnav.errors import ConfigError, JaxnavError
from jaxnav.grid import Grid
from jaxnav.outputs import check_output_file

#: Outcome codes of the reachability kernel (the simulator's ``reason`` names).
GOAL, COLLISION, TIMEOUT = 1, 2, 3
OUTCOMES = {GOAL: "goal", COLLISION: "collision", TIMEOUT: "timeout"}
#: The control period (s) of the simulator's default configuration (``DWAConfig().dt``).
DEFAULT_DT = 0.1
#: The most fine cells a bound's grid may have (a 24 x 24 m map at 5 cm has 230 400).
MAX_CELLS = 50_000_000


@dataclass(frozen=True)
class Solvability:
    """Both bounds for one scenario (times in s, NaN unless the outcome is ``goal``)."""

    scenario: str
    optimistic: str  # best possible outcome for any speed-limited robot
    optimistic_goal_time: float  # no robot arrives earlier
    lattice: str  # what the holonomic lattice robot achieves
    lattice_goal_time: float
    cell: float  # m, the grid's cell side h


def half_widths(reach_cells: float, optimistic: bool) -> np.ndarray:
    """Row half-widths ``w[dy + R]`` (cells) of the move kernel for a step of ``reach_cells``
    cells: displacements ``(dx, dy)`` with ``|(dx, dy)| <= reach_cells`` (lattice), or whose
    cell squares lie within ``reach_cells`` of each other (optimistic:
    ``|(max(|dx| - 1, 0), max(|dy| - 1, 0))| <= reach_cells``)."""
    grow = 1 if optimistic else 0
    r = int(math.floor(reach_cells + 1e-9)) + grow
    w = np.empty(2 * r + 1, np.int64)
    for dy in range(-r, r + 1):
        ey = max(abs(dy) - grow, 0)
        w[dy + r] = int(math.floor(math.sqrt(max(reach_cells ** 2 - ey * ey, 0.0)) + 1e-9)) + grow
    return w


@numba.njit(cache=True, nogil=True)
def _propagate(free, reach, k0, n_steps, widths, h, dt, p0, v, amp, period, normal, need2,
               appear, goal):
    """Propagate the reachable cells ``reach`` (H, W) bool, at step ``k0``, to step ``n_steps``.

    A cell joins at step ``k + 1`` when it is ``free``, within the kernel ``widths`` of a cell
    reachable at ``k``, and clear of every obstacle present at ``(k + 1) dt``: squared centre
    distance ``>= need2[j]``. Returns ``(outcome, step)``: GOAL at the first step a ``goal`` cell
    is reachable, COLLISION when none is reachable, else TIMEOUT at ``n_steps``.
    """
    hh, ww = free.shape
    rr = (widths.shape[0] - 1) // 2
    new = np.zeros_like(reach)
    prefix = np.zeros((hh, ww + 1), np.int32)
    ys, xs = np.nonzero(reach)
    if ys.size == 0:
        return COLLISION, k0
    y0, y1, x0, x1 = ys.min(), ys.max(), xs.min(), xs.max()
    for y in range(y0, y1 + 1):
        for x in range(x0, x1 + 1):
            if reach[y, x] and goal[y, x]:
                return GOAL, k0
    n_obs = p0.shape[0]
    pos = np.empty((n_obs, 2))
    present = np.empty(n_obs, np.bool_)
    for k in range(k0, n_steps):
        t = (k + 1) * dt
        for j in range(n_obs):
            s = amp[j] * math.sin(2.0 * math.pi * t / period[j])
            pos[j, 0] = p0[j, 0] + v[j, 0] * t + s * normal[j, 0]
            pos[j, 1] = p0[j, 1] + v[j, 1] * t + s * normal[j, 1]
            present[j] = t >= appear[j]
        for y in range(y0, y1 + 1):
            run = 0
            for x in range(ww):
                run += reach[y, x]
                prefix[y, x + 1] = run
        ny0, ny1 = max(y0 - rr, 0), min(y1 + rr, hh - 1)
        nx0, nx1 = max(x0 - rr, 0), min(x1 + rr, ww - 1)
        b0, b1, c0, c1 = hh, -1, ww, -1
        hit_goal = False
        for y in range(ny0, ny1 + 1):
            cy = (y + 0.5) * h
            for x in range(nx0, nx1 + 1):
                new[y, x] = False
                if not free[y, x]:
                    continue
                near = False
                for dy in range(-rr, rr + 1):
                    sy = y + dy
                    if sy < y0 or sy > y1:
                        continue
                    w = widths[dy + rr]
                    lo, hi = max(x - w, 0), min(x + w + 1, ww)
                    if prefix[sy, hi] - prefix[sy, lo] > 0:
                        near = True
                        break
                if not near:
                    continue
                cx = (x + 0.5) * h
                clear = True
                for j in range(n_obs):
                    if present[j]:
                        ex, ey = cx - pos[j, 0], cy - pos[j, 1]
                        if ex * ex + ey * ey < need2[j]:
                            clear = False
                            break
                if not clear:
                    continue
                new[y, x] = True
                b0, b1, c0, c1 = min(b0, y), max(b1, y), min(c0, x), max(c1, x)
                if goal[y, x]:
                    hit_goal = True
        # rows of the old box outside the new candidates' box still hold old cells: clear them
        for y in range(y0, y1 + 1):
            for x in range(x0, x1 + 1):
                reach[y, x] = False
        if b1 < 0:
            return COLLISION, k + 1
        for y in range(b0, b1 + 1):
            for x in range(c0, c1 + 1):
                reach[y, x] = new[y, x]
        y0, y1, x0, x1 = b0, b1, c0, c1
        if hit_goal:
            return GOAL, k + 1
    return TIMEOUT, n_steps


def motion_arrays(specs) -> tuple[np.ndarray, ...]:
    """The motion laws of obstacle specs as the float64 arrays :func:`_propagate` takes:
    ``p0`` (K, 2), ``v`` (K, 2; zero for static), ``amplitude`` (K,), ``period`` (K,), unit
    ``normal`` (K, 2; zero where ``v`` is), ``radius`` (K,), ``appear_at`` (K,)."""
    p0 = np.array([o.position for o in specs], np.float64).reshape(-1, 2)
    vel = np.array([o.velocity if o.kind != "static" else (0.0, 0.0) for o in specs],
                   np.float64).reshape(-1, 2)
    amp = np.array([o.amplitude if o.kind == "sinusoidal" else 0.0 for o in specs], np.float64)
    period = np.array([o.period if o.kind == "sinusoidal" else 1.0 for o in specs], np.float64)
    speed = np.hypot(vel[:, 0], vel[:, 1])
    normal = np.where(speed[:, None] > 0, np.stack([-vel[:, 1], vel[:, 0]], 1)
                      / np.where(speed > 0, speed, 1.0)[:, None], 0.0).reshape(-1, 2)
    radii = np.array([o.radius for o in specs], np.float64)
    appear = np.array([o.appear_at for o in specs], np.float64)
    return p0, vel, amp, period, normal, radii, appear


def _scenario(item):
    from jaxnav.sim.scenario import Scenario, load_scenario
    return item if isinstance(item, Scenario) else load_scenario(item)


def _setting(scn, cell, dt, goal_tolerance):
    """The fine grid (subdivision, side h, its distance field) and the robot's limits and goal
    tolerance: the scenario's, else ``goal_tolerance``, else the simulator's defaults."""
    from jaxnav.dwa.types import DWAParams
    if not (cell > 0 and math.isfinite(cell)):
        raise ConfigError(f"must be a positive number of metres, got {cell!r}", field="cell")
    if not (dt > 0 and math.isfinite(dt)):
        raise ConfigError(f"must be a positive number of seconds, got {dt!r}", field="dt")
    grid: Grid = scn.grid
    s = max(1, round(grid.resolution / cell))
    if grid.height * grid.width * s * s > MAX_CELLS:
        raise ConfigError(f"{cell!r} m splits the {grid.width} x {grid.height} map into "
                          f"{grid.height * grid.width * s * s} cells, more than {MAX_CELLS}",
                          field="cell")
    tol = scn.goal_tolerance if scn.goal_tolerance is not None else goal_tolerance
    if tol is None:
        tol = float(DWAParams.default().goal_tolerance)
    if not (tol > 0 and math.isfinite(tol)):
        raise ConfigError(f"must be a positive number of metres, got {tol!r}",
                          field="goal_tolerance")
    return s, grid.resolution / s, grid.subdivided_distance_field(s), _robot_limits(scn), tol


def _gaps(scn, xy, t: float) -> tuple[float, dict[int, float]]:
    """Distances (m) from the point ``xy`` to the map (blocked squares, the outside) and to
    each obstacle disc present at time ``t`` (index: distance); no robot radius."""
    from jaxnav.sim.clearance import static_distance_numpy
    xy = np.asarray(xy, float)
    static = float(static_distance_numpy(scn.grid.occupancy, scn.grid.resolution, xy))
    return static, {j: float(np.hypot(*(xy - o.position_at(t)))) - o.radius
                    for j, o in enumerate(scn.obstacles) if _present(o, t)}


def _present(o, t: float) -> bool:
    """The simulator's rule (``jaxnav.sim.obstacles.obstacles_present``): appeared by ``t``,
    compared in float32 (a trajectory's times are float32)."""
    return bool(np.float32(t) >= np.float32(o.appear_at))


def disc_gap(scn, xy, t: float) -> float:
    """The exact gap (m) between the robot disc at ``xy`` and the map (blocked squares, the
    outside) or the obstacles present at time ``t``: negative is a collision."""
    static, obstacles = _gaps(scn, xy, t)
    return min([static, *obstacles.values()]) - scn.robot_radius


def _start_outcome(scn, tol) -> str | None:
    """``collision`` when the start pose overlaps the map or an obstacle present at t = 0, and
    ``goal`` when it is within the tolerance, as the simulator's first state decides; else
    None."""
    xy = scn.start[:2]
    if disc_gap(scn, xy, 0.0) < 0:
        return "collision"
    if math.hypot(xy[0] - scn.goal[0], xy[1] - scn.goal[1]) <= tol:
        return "goal"
    return None


def solvability(scenario, *, cell: float = 0.05, dt: float = DEFAULT_DT,
                goal_tolerance: float | None = None) -> Solvability:
    """Both reachability bounds of one scenario (a :class:`~jaxnav.sim.Scenario` or a file).

    ``cell`` (m) is rounded so that it divides the map resolution. The robot's radius and limits
    are the scenario's, else the simulator's defaults (``DWAConfig()``); its top speed is
    ``max(v_max, -v_min)`` (a reversing robot is as fast backwards). The goal tolerance is the
    scenario's, else ``goal_tolerance``, else ``DWAParams.default()``'s; ``dt`` is the control
    period the simulator judges at.
    """
    scn = _scenario(scenario)
    _s, h, static, lim, tol = _setting(scn, cell, dt, goal_tolerance)
    hh, ww = static.shape
    r = scn.robot_radius
    v_max = max(lim["v_max"], -lim["v_min"])
    n_steps = int(math.ceil(scn.time_limit / dt - 1e-6))
    first = _start_outcome(scn, tol)
    if first is not None:
        t = 0.0 if first == "goal" else float("nan")
        return Solvability(scenario=scn.label, optimistic=first, optimistic_goal_time=t,
                           lattice=first, lattice_goal_time=t, cell=h)
    obs = scn.obstacles
    route = [i for i, o in enumerate(obs) if o.kind == "route"]
    if route:
        raise ConfigError(f"{scn.label}: obstacles[{route[0]}] is a route agent; the "
                          "reachability bounds know linear, sinusoidal and static obstacles only "
                          "(traffic scenarios are solvable by construction: "
                          "jaxnav.sim.traffic.solvable)", field="obstacles")
    p0, vel, amp, period, normal, radii, appear = motion_arrays(obs)
    xc = (np.arange(ww) + 0.5) * h
    yc = (np.arange(hh) + 0.5) * h
    gx, gy = scn.goal

    def run(optimistic: bool):
        slack = h / math.sqrt(2.0) + 1e-6 if optimistic else 0.0  # 1 um: float32 rounding
        free = static >= r - slack
        need = np.maximum(r + radii - slack, 0.0)
        if optimistic:  # the goal disc meets the cell square
            ex = np.maximum(np.abs(xc - gx) - h / 2, 0.0)[None, :]
            ey = np.maximum(np.abs(yc - gy) - h / 2, 0.0)[:, None]
        else:
            ex, ey = (xc - gx)[None, :], (yc - gy)[:, None]
        goal = ex * ex + ey * ey <= tol * tol
        reach = np.zeros((hh, ww), np.bool_)
        sx, sy = scn.start[0], scn.start[1]
        if optimistic:  # the cell that holds the start, at t = 0
            reach[min(max(int(sy // h), 0), hh - 1), min(max(int(sx // h), 0), ww - 1)] = True
            k0 = 0
        else:  # lattice points one step from the start, safe at t = dt
            t1 = dt
            d2 = (xc[None, :] - sx) ** 2 + (yc[:, None] - sy) ** 2
            reach = free & (d2 <= (v_max * dt) ** 2)
            for j, o in enumerate(obs):
                if t1 >= o.appear_at:
                    c = o.position_at(t1)
                    reach &= (xc[None, :] - c[0]) ** 2 + (yc[:, None] - c[1]) ** 2 >= need[j] ** 2
            k0 = 1
        widths = half_widths(v_max * dt / h, optimistic)
        code, step = _propagate(free, reach, k0, n_steps, widths, h, float(dt), p0, vel, amp,
                                period, normal, need * need, appear, goal)
        return OUTCOMES[int(code)], (step * dt if code == GOAL else float("nan"))

    opt, opt_t = run(True)
    lat, lat_t = run(False)
    return Solvability(scenario=scn.label, optimistic=opt, optimistic_goal_time=opt_t,
                       lattice=lat, lattice_goal_time=lat_t, cell=h)


@numba.njit(cache=True, nogil=True)
def _cost_to_go(free, goal, h):
    """Geodesic metres from each cell to the nearest ``goal`` cell through ``free`` cells
    (8-connected Dijkstra, diagonal steps ``h sqrt 2``); inf where none is reachable."""
    hh, ww = free.shape
    dist = np.full((hh, ww), np.inf)
    heap = [(0.0, 0)]
    heap.pop()
    for y in range(hh):
        for x in range(ww):
            if goal[y, x] and free[y, x]:
                dist[y, x] = 0.0
                heapq.heappush(heap, (0.0, y * ww + x))
    diag = h * math.sqrt(2.0)
    while len(heap) > 0:
        d, i = heapq.heappop(heap)
        y, x = i // ww, i % ww
        if d > dist[y, x]:
            continue
        for dy in range(-1, 2):
            for dx in range(-1, 2):
                if dy == 0 and dx == 0:
                    continue
                ny, nx = y + dy, x + dx
                if ny < 0 or ny >= hh or nx < 0 or nx >= ww or not free[ny, nx]:
                    continue
                nd = d + (diag if dx != 0 and dy != 0 else h)
                if nd < dist[ny, nx]:
                    dist[ny, nx] = nd
                    heapq.heappush(heap, (nd, ny * ww + nx))
    return dist


def _robot_limits(scn) -> dict:
    """The scenario robot's speed, turn-rate and acceleration limits (``DWAConfig()`` with its
    ``robot`` overrides)."""
    from jaxnav.dwa.types import DWAConfig
    from jaxnav.sim.batching import robot_config
    c = robot_config(DWAConfig(), scn.robot)
    return {k: getattr(c, k) for k in ("v_max", "v_min", "omega_max", "a_max", "alpha_max")}


#: The beam's state bins: x and y (m), heading (rad), speed (m/s).
BIN_XY, BIN_HEADING, BIN_SPEED = 0.1, math.radians(15.0), 0.05
#: The 9 control changes per period: (speed, turn rate) in units of their acceleration limits.
CHOICES = np.array([(a, b) for a in (-1, 0, 1) for b in (-1, 0, 1)], float)


@dataclass(frozen=True)
class SearchWorld:
    """What the beam search needs of one scenario: the fine distance field, the geodesic
    cost-to-go, the robot and the goal."""

    scenario: object  # the Scenario
    h: float  # m, fine cell side
    static: np.ndarray  # (H, W) m, fine cell centres to the nearest blocked square
    cost: np.ndarray  # (H, W) m, geodesic distance to the goal disc (inf: unreachable)
    limits: dict  # v_max, v_min, omega_max, a_max, alpha_max
    radius: float
    goal: tuple
    tolerance: float
    dt: float
    margin: float  # m, the clearance every searched trajectory keeps

    def static_gap(self, x, y):
        """A lower bound on each point's distance to the blocked squares, less the radius."""
        hh, ww = self.static.shape
        cx = np.clip((x / self.h).astype(np.int64), 0, ww - 1)
        cy = np.clip((y / self.h).astype(np.int64), 0, hh - 1)
        off = np.hypot(x - (cx + 0.5) * self.h, y - (cy + 0.5) * self.h)
        inside = (x >= 0) & (y >= 0) & (x < ww * self.h) & (y < hh * self.h)
        return np.where(inside, self.static[cy, cx] - off, -1.0) - self.radius

    def true_obstacle_gap(self, x, y, t):
        """Gaps ``(T, N)`` from points ``(T, N)`` at times ``t`` ``(T,)`` to the obstacles
        present then (their true motion; present from ``appear_at`` - 1 ms, as the verifier)."""
        gap = np.full(x.shape, np.inf)
        for o in self.scenario.obstacles:
            c = np.array([o.position_at(tt) for tt in t])
            d = np.hypot(x - c[:, 0:1], y - c[:, 1:2]) - o.radius - self.radius
            gap = np.where((t >= o.appear_at - 1e-3)[:, None], np.minimum(gap, d), gap)
        return gap


def search_world(scenario, *, margin: float = 0.01, cell: float = 0.05, dt: float = DEFAULT_DT,
                 goal_tolerance: float | None = None) -> SearchWorld:
    """The :class:`SearchWorld` of a scenario (limits and tolerance as for
    :func:`solvability`)."""
    scn = _scenario(scenario)
    if not margin >= 0:
        raise ConfigError(f"must be >= 0 m, got {margin!r}", field="margin")
    _s, h, static, lim, tol = _setting(scn, cell, dt, goal_tolerance)
    hh, ww = static.shape
    yc, xc = np.mgrid[0:hh, 0:ww]
    gx, gy = scn.goal
    goal_cells = np.hypot((xc + 0.5) * h - gx, (yc + 0.5) * h - gy) <= tol - 1e-3
    cost = _cost_to_go(static >= scn.robot_radius + margin, goal_cells, h)
    return SearchWorld(scn, h, static, cost, lim, scn.robot_radius, (gx, gy), tol, dt, margin)


def beam_search(world: SearchWorld, state, k0: int, k_end: int, obstacle_gap, *,
                beam: int = 2000, macro: int = 5, substeps: int = 4, rng=None):
    """Search control changes from ``state`` ``(x, y, theta, v, omega)`` at control step
    ``k0`` up to step ``k_end``: every ``macro`` periods each kept state branches into the 9
    :data:`CHOICES`, held for the ``macro`` periods (clipped to the limits). A branch survives
    while ``world.static_gap`` and ``obstacle_gap(x, y, t)`` (``(T, N)`` points at times ``(T,)``)
    keep ``world.margin`` at each period's end and ``substeps`` points along each arc. Of the
    survivors ``beam`` are kept, one per state bin: half nearest the goal by ``world.cost``, half
    drawn at random (``rng``).

    Returns ``(status, picks, last_steps)``: ``status`` is ``"goal"`` (a branch reached the
    goal tolerance), ``"horizon"`` (survivors at ``k_end``; the nearest chosen) or ``"dead"``
    (none survived: the last survivors' nearest, None when the first branching already died);
    ``picks`` the choice per macro step from ``state`` to that branch, ``last_steps`` the periods
    of its last macro step.
    """
    rng = np.random.default_rng(0) if rng is None else rng
    lim, dt, h = world.limits, world.dt, world.h
    hh, ww = world.cost.shape
    gx, gy = world.goal
    bins = (int(ww * h / BIN_XY) + 1, int(hh * h / BIN_XY) + 1,
            int(round(2 * math.pi / BIN_HEADING)),
            int((lim["v_max"] - lim["v_min"]) / BIN_SPEED) + 1)
    x, y, th, v, w = (np.array([c], float) for c in state)
    history = []  # per macro step: (parent index, choice) of each kept state
    ts = np.append(np.arange(1, substeps + 1) / (substeps + 1), 1.0) * dt  # within a period
    k, last = k0, None
    while k < k_end:
        m = min(macro, k_end - k)
        n = x.size
        px, py, pth, pv, pw = (np.repeat(a, 9) for a in (x, y, th, v, w))
        ch = np.tile(np.arange(9), n)
        acc = CHOICES[ch]
        alive = np.ones(n * 9, bool)
        reached_at = np.full(n * 9, -1)
        for j in range(m):
            pv = np.clip(pv + acc[:, 0] * lim["a_max"] * dt, lim["v_min"], lim["v_max"])
            pw = np.clip(pw + acc[:, 1] * lim["alpha_max"] * dt, -lim["omega_max"],
                         lim["omega_max"])
            phi = pw[None, :] * ts[:, None]
            chord = pv[None, :] * ts[:, None] * np.sinc(phi / (2 * np.pi))
            mid = pth[None, :] + 0.5 * phi
            ax = px[None, :] + chord * np.cos(mid)
            ay = py[None, :] + chord * np.sin(mid)
            gap = np.minimum(world.static_gap(ax, ay), obstacle_gap(ax, ay, (k + j) * dt + ts))
            alive &= (gap >= world.margin).all(axis=0)
            px, py, pth = ax[-1], ay[-1], pth + pw * dt
            at_goal = alive & (reached_at < 0) & (np.hypot(px - gx, py - gy)
                                                  <= world.tolerance - 1e-3)
            reached_at[at_goal] = j
        parents = np.arange(n).repeat(9)
        win = np.flatnonzero(reached_at >= 0)
        if win.size:
            i = int(win[np.argmin(reached_at[win])])
            return "goal", _picks(history + [(parents, ch)], i), int(reached_at[i]) + 1
        keep = np.flatnonzero(alive)
        ex, ey, eth, ev = px[keep], py[keep], pth[keep], pv[keep]
        c = world.cost[np.clip((ey / h).astype(np.int64), 0, hh - 1),
                       np.clip((ex / h).astype(np.int64), 0, ww - 1)]
        key = np.ravel_multi_index(  # the bin; survivors lie inside the map
            (np.floor(ex / BIN_XY).astype(np.int64), np.floor(ey / BIN_XY).astype(np.int64),
             np.floor((eth % (2 * np.pi)) / BIN_HEADING).astype(np.int64) % bins[2],
             np.floor((ev - lim["v_min"]) / BIN_SPEED).astype(np.int64)), bins, mode="clip")
        order = np.lexsort((c, key))
        first = np.ones(order.size, bool)
        first[1:] = key[order[1:]] != key[order[:-1]]
        uniq = order[first]
        uniq = uniq[np.isfinite(c[uniq])]
        if uniq.size == 0:
            if last is None:
                return "dead", None, 0
            return "dead", _picks(history, 0), last
        uniq = uniq[np.argsort(c[uniq], kind="stable")]
        if uniq.size > beam:
            rest = rng.choice(uniq[beam // 2:], beam - beam // 2, replace=False)
            uniq = np.concatenate([uniq[:beam // 2], rest])
        sel = keep[uniq]  # nearest first: index 0 is the best of this generation
        history.append((parents[sel], ch[sel]))
        x, y, th, v, w = px[sel], py[sel], pth[sel], pv[sel], pw[sel]
        k += m
        last = m
    return "horizon", _picks(history, 0), last


def _picks(history, leaf: int) -> list[int]:
    """The choices from the root to ``leaf`` of the last generation in ``history``."""
    picks, i = [], leaf
    for parent, ch in reversed(history):
        picks.append(int(ch[i]))
        i = int(parent[i])
    return picks[::-1]


def apply_controls(world: SearchWorld, state, picks, macro: int, last_steps: int, n_max: int):
    """Rows ``[t offset index, x, y, theta, v, omega]`` of the periods the choices ``picks``
    drive from ``state``, the search's own arithmetic: ``macro`` periods each (``last_steps``
    for the last), at most ``n_max`` periods."""
    lim, dt = world.limits, world.dt
    x, y, th, v, w = (float(c) for c in state)
    rows = []
    for n_macro, c in enumerate(picks):
        a, b = CHOICES[c]
        m = last_steps if n_macro == len(picks) - 1 else macro
        for _ in range(m):
            if len(rows) >= n_max:
                return rows
            v = float(np.clip(v + a * lim["a_max"] * dt, lim["v_min"], lim["v_max"]))
            w = float(np.clip(w + b * lim["alpha_max"] * dt, -lim["omega_max"],
                              lim["omega_max"]))
            phi = w * dt
            chord = v * dt * float(np.sinc(phi / (2 * np.pi)))
            mid = th + 0.5 * phi
            x, y, th = x + chord * math.cos(mid), y + chord * math.sin(mid), th + phi
            rows.append([x, y, th, v, w])
    return rows


def _check_search(beam, macro, substeps) -> None:
    if int(beam) < 1 or int(macro) < 1 or int(substeps) < 0:
        raise ConfigError(f"beam and macro must be >= 1 and substeps >= 0; got beam={beam!r}, "
                          f"macro={macro!r}, substeps={substeps!r}", field="beam")


def _last_step(scn, dt: float) -> int:
    """The last control step within the scenario's time limit."""
    return int(math.floor(scn.time_limit / dt + 1e-6))


def unicycle_witness(scenario, *, beam: int = 2000, macro: int = 5, substeps: int = 4,
                     margin: float = 0.01, cell: float = 0.05, dt: float = DEFAULT_DT,
                     goal_tolerance: float | None = None, seed: int = 0,
                     world: SearchWorld | None = None) -> dict | None:
    """Search for a successful trajectory of the scenario's unicycle robot (its speed, turn rate
    and both acceleration limits; no reversing unless ``v_min < 0``) that knows every
    obstacle's future: :func:`beam_search` from the start to the time limit against the
    obstacles' true motion, with ``margin`` (m) of clearance, bins of (0.1 m, 0.1 m, 15 deg,
    0.05 m/s) and ``beam`` states (half nearest the goal, half at random, seeded).

    Returns a result dict as ``jaxnav simulate --json`` prints it (``trajectory`` rows ``t, x, y,
    theta, v, omega``, ``success``, ``travel_time``, ...) that :func:`jaxnav.verify.verify_episode`
    can check, or None when the beam finds none (which proves nothing) or the start already
    decides the episode. Limits and goal tolerance as for :func:`solvability`; the search ends at
    the last control time within the time limit. ``world``: the scenario's
    :func:`search_world`, when the caller has it (``margin``, ``cell``, ``dt`` and
    ``goal_tolerance`` are then its own).
    """
    _check_search(beam, macro, substeps)
    if world is None:
        world = search_world(scenario, margin=margin, cell=cell, dt=dt,
                             goal_tolerance=goal_tolerance)
    scn, dt = world.scenario, world.dt
    if _start_outcome(scn, world.tolerance) is not None:
        return None
    n_steps = _last_step(scn, dt)
    start = (*scn.start, 0.0, 0.0)
    status, picks, last = beam_search(world, start, 0, n_steps, world.true_obstacle_gap,
                                      beam=int(beam), macro=int(macro), substeps=int(substeps),
                                      rng=np.random.default_rng(seed))
    if status != "goal":
        return None
    rows = [[0.0, *scn.start, 0.0, 0.0]]
    rows += [[(k + 1) * dt, *r] for k, r in enumerate(
        apply_controls(world, start, picks, int(macro), last, n_steps))]
    xy = np.array(rows)[:, 1:3]
    return {"scenario": scn.label, "planner": "unicycle-witness", "success": True,
            "collision": False, "reason": "goal", "goal_tolerance": world.tolerance,
            "travel_time": (len(rows) - 1) * dt,
            "path_length": float(np.hypot(*np.diff(xy, axis=0).T).sum()),
            "min_clearance": None, "trajectory": rows}


def sighting_escape(scenario, result: dict, *, sensor_range: float | None = None,
                    horizon_s: float = 10.0, beam: int = 2000, macro: int = 5,
                    substeps: int = 4, margin: float = 0.01, seed: int = 0,
                    world: SearchWorld | None = None) -> dict | None:
    """Was a collision decided by the time the robot could see what hit it?

    For an episode ``result`` (as ``jaxnav simulate --json`` prints it) that ended in a
    collision: the obstacle it hit (the one nearest the robot disc at the last row; None when
    the map is nearer), the first control time that obstacle was sensed (present and its disc
    within ``sensor_range`` m of the robot centre, the simulator's rule; default the DWA's
    ``sensor_range``), and whether :func:`beam_search` from the robot's recorded state at that
    time, knowing every obstacle's future, keeps ``margin`` of clearance for ``horizon_s``
    seconds (or reaches the goal) -- an escape the robot still had. ``escape`` False means the
    beam found none, which is evidence, not proof, that the obstacle decided the episode when
    it was sensed. None for an episode that did not collide.

    Returns ``{"scenario", "obstacle", "sighted_at", "hit_at", "speed_at_sighting",
    "escape"}`` (``escape`` None where the map was hit or the obstacle was never sensed).
    ``world``: the scenario's :func:`search_world`, when the caller has it (``margin`` is then
    its own).
    """
    if not result.get("collision"):
        return None
    _check_search(beam, macro, substeps)
    if not horizon_s > 0:
        raise ConfigError(f"must be > 0 s, got {horizon_s!r}", field="horizon_s")
    scn = world.scenario if world is not None else _scenario(scenario)
    if sensor_range is None:
        from jaxnav.dwa.types import DWAConfig
        sensor_range = DWAConfig().sensor_range
    rows = np.asarray(result["trajectory"], float)
    t_hit, xy = rows[-1, 0], rows[-1, 1:3]
    out = {"scenario": scn.label, "obstacle": None, "sighted_at": None,
           "hit_at": float(t_hit), "speed_at_sighting": None, "escape": None}
    static, gaps = _gaps(scn, xy, t_hit)
    if not gaps or min(gaps.values()) > static:
        return out  # the map (a rack) is what the robot hit
    j = min(gaps, key=gaps.get)
    o = scn.obstacles[j]
    out["obstacle"] = j
    k = next((i for i, row in enumerate(rows) if _present(o, row[0]) and float(
        np.hypot(*(o.position_at(row[0]) - row[1:3]))) - o.radius <= sensor_range), None)
    if k is None:
        return out
    out["sighted_at"] = float(rows[k, 0])
    out["speed_at_sighting"] = float(rows[k, 4])
    if disc_gap(scn, rows[k, 1:3], rows[k, 0]) < 0:  # it appeared on the robot: no escape
        out["escape"] = False
        return out
    if world is None:
        world = search_world(scn, margin=margin)
    k0 = int(round(rows[k, 0] / world.dt))
    k_end = min(k0 + int(round(horizon_s / world.dt)), _last_step(scn, world.dt))
    status, _, _ = beam_search(world, tuple(rows[k, 1:6]), k0, k_end, world.true_obstacle_gap,
                               beam=int(beam), macro=int(macro), substeps=int(substeps),
                               rng=np.random.default_rng(seed))
    out["escape"] = status in ("goal", "horizon")
    return out


def solvability_table(scenarios, *, cell: float = 0.05, dt: float = DEFAULT_DT,
                      workers: int | None = None) -> list[Solvability]:
    """:func:`solvability` of each scenario (files or objects), in order, on ``workers``
    threads (the kernel releases the GIL)."""
    items = list(scenarios)
    with ThreadPoolExecutor(max_workers=workers) as pool:
        return list(pool.map(lambda s: solvability(s, cell=cell, dt=dt), items))


def summarise(rows: list[Solvability], results: dict[str, str] | None = None) -> str:
    """Markdown: each bound's outcome counts, and with ``results`` (scenario -> the planner's
    ``reason``) how the planner's failures split by what the bounds say."""
    n = len(rows)
    lines = [f"{n} scenarios, cell {rows[0].cell:.3f} m" if rows else "no scenarios", "",
             "| bound | goal | collision | timeout |", "| --- | --- | --- | --- |"]
    for name in ("optimistic", "lattice"):
        c = Counter(getattr(r, name) for r in rows)
        lines.append(f"| {name} | " + " | ".join(
            f"{c[o]} ({100 * c[o] / max(n, 1):.1f} %)" for o in ("goal", "collision", "timeout"))
            + " |")
    if results:
        lines += ["", "| planner's outcome | scenarios | lattice-solvable | optimistic fails |",
                  "| --- | --- | --- | --- |"]
        by = {}
        for r in rows:
            if r.scenario in results:
                by.setdefault(results[r.scenario], []).append(r)
        for reason, rs in sorted(by.items()):
            lines.append(f"| {reason} | {len(rs)} | {sum(r.lattice == 'goal' for r in rs)} | "
                         f"{sum(r.optimistic != 'goal' for r in rs)} |")
    return "\n".join(lines)


def _read_results(path: Path) -> dict[str, str]:
    """scenario label -> ``reason`` from ``jaxnav simulate --json`` lines."""
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise JaxnavError(f"cannot read the results: {e}", file=str(path)) from None
    out = {}
    for i, line in enumerate(text.splitlines(), 1):
        if not line.strip():
            continue
        try:
            row = json.loads(line)
            out[str(row["scenario"])] = str(row["reason"])
        except (ValueError, KeyError, TypeError) as e:
            raise JaxnavError(f"line {i}: not a result with 'scenario' and 'reason' ({e})",
                              file=str(path)) from None
    return out


def solvability_report(scenarios, *, results=None, cell: float = 0.05, csv=None,
                       witness=None) -> str:
    """What ``jaxnav solvability`` prints: :func:`summarise` of the scenario files (paths or
    globs) ``scenarios``, split by a planner's ``results`` (JSON lines) if given. ``csv``: also
    write one row per scenario there; ``witness``: also search a :func:`unicycle_witness` for
    each scenario (with ``results``: each the planner failed) and write those found there.
    Output names are checked before any work."""
    check_output_file(csv, "--csv", (".csv",))
    check_output_file(witness, "--witness", (".jsonl", ".json"))
    by_name = _read_results(results) if results else None
    files = [f for p in scenarios for f in (sorted(glob.glob(str(p))) or [str(p)])]
    rows = solvability_table(files, cell=cell)
    if csv:
        import pandas as pd
        pd.DataFrame([asdict(r) for r in rows]).to_csv(csv, index=False)
    text = summarise(rows, by_name)
    if by_name is not None:
        missing = sum(r.scenario not in by_name for r in rows)
        if missing:
            text += f"\n\n{missing} of the scenarios have no result in {results}"
    if witness:
        # the planner's failures (all scenarios without results), unless already ruled out
        todo = [f for f, r in zip(files, rows) if r.optimistic == "goal" and (
            by_name is None or by_name.get(r.scenario, "goal") != "goal")]
        found = [w for w in (unicycle_witness(f, cell=cell) for f in todo) if w is not None]
        with open(witness, "w") as fh:
            fh.writelines(json.dumps(w) + "\n" for w in found)
        text += (f"\n\nunicycle witnesses: {len(found)} of {len(todo)} scenarios, in {witness} "
                 "(check them with jaxnav verify)")
    return text
