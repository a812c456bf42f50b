"""Seeded warehouse traffic: people, forklifts and other AGVs (``route`` agents) walking the
aisles across, against and alongside the robot's planned route.

Scenario ``i`` of ``seed`` has the map, start, goal and global route of ``warehouse``
scenario ``i`` (:func:`jaxnav.sim.generator.start_goal_route`). Each agent follows shortest
routes over a lattice graph of the free space kept clear for its disc, through one encounter
with the robot's route: crossing it at a cross-aisle, head-on or overtaking in the robot's aisle
(offset so that both fit), or passing by outside its corridor. It is timed to be at the meeting
when the robot, at a drawn nominal speed, gets there, and it appears out of the robot's sight
(or at a map entry), or is on the floor from the start, out of sight or far away. A scenario is
kept only if :func:`route_witness` finds a collision-free way along the route (a time-space
search that replays the reactive agents' yield rule); otherwise its traffic is redrawn.
:func:`traffic_scenarios` gives the details.
"""

from __future__ import annotations

import heapq
import inspect
import math
from typing import NamedTuple

import numba
import numpy as np

from jaxnav.dwa.types import DWAConfig
from jaxnav.errors import ConfigError, PlanningError
from jaxnav.geometry import segment_obstacle_distance
from jaxnav.grid import Grid
from jaxnav.sim.robot_route import (
    arrival_time,
    count_pair_option,
    cumulative_length,
    pair_option,
    planned_route,
    points_at,
    progress_at,
    start_goal_route,
)
from jaxnav.sim.scenario import (
    DEFAULT_ROBOT_RADIUS,
    ObstacleSpec,
    Scenario,
    route_overlap,
)

#: How an agent meets the robot's route.
ENCOUNTERS = ("crossing", "head_on", "overtaking", "passing")
#: Agent types: people, and vehicles (forklifts, other AGVs).
AGENT_TYPES = ("person", "vehicle")
#: The simulator's control period (s): the witness search's substep.
DT = DWAConfig().dt
#: The robot limits (m/s, m/s^2, rad/s) of a scenario whose ``robot`` table does not set them.
V_MAX, A_MAX, OMEGA_MAX = DWAConfig().v_max, DWAConfig().a_max, DWAConfig().omega_max
#: m: the goal tolerance of a scenario that sets none (``DWAParams``' default).
GOAL_TOLERANCE = 0.3
#: m: lattice spacing of the free-space graph.
LATTICE_M = 0.5
#: m: clearance beyond its radius that an agent's graph nodes, edges and route keep from walls.
WALL_MARGIN = 0.05
#: m: an agent on the floor at t = 0 and in the robot's sight must be at least this far away
#: (the default sensor range, 5 m, and 1 m more).
FAR_M = 6.0
#: m: beyond both radii, what agents on the floor at t = 0, and every non-reactive route, keep
#: from the robot's start.
START_MARGIN = 0.3
#: m: beyond both radii, how far from the robot's route an agent's end must be to ``stay``.
STAY_MARGIN = 0.5
#: s: an appearance this close to t = 0 counts as being on the floor from the start.
_MIN_APPEAR_S = 0.5


class TrafficLabels(NamedTuple):
    """What :func:`traffic_scenarios` built one scenario from (``with_labels=True``)."""

    nominal_speed: float  # m/s: the robot speed the meetings are timed for
    route: np.ndarray  # shape=(M, 2), float64, m: the robot's route (start, key nodes, goal)
    agents: tuple  # per obstacle: (agent type, encounter), e.g. ("person", "crossing")
    meetings: tuple  # per obstacle: (t s, x m, y m): when the nominal robot is at its route
    # point (x, y) that the agent meets there, crossing it, beside it or passing by
    arrival: float  # s: when the witness of route_witness reaches the goal


# ----------------------------------------------------------------------------- free-space graph
class _Lattice(NamedTuple):
    xy: np.ndarray  # shape=(N, 2), float64, m: node points (cell centres)
    clear: np.ndarray  # shape=(N,), float64, m: exact distance to the nearest blocked square
    indptr: np.ndarray  # shape=(N+1,), int64: CSR rows of the undirected edges
    indices: np.ndarray  # shape=(2E,), int64: neighbour per directed edge
    length: np.ndarray  # shape=(2E,), float64, m
    edge_clear: np.ndarray  # shape=(2E,), float64, m: segment clearance (capped)
    entry: np.ndarray  # shape=(N,), bool: next to a free cell on the map's edge
    spacing: float  # m between neighbouring lattice points


@numba.njit(cache=True, nogil=True)
def _edge_clearance(occ, res, a, b, cap):
    out = np.empty(a.shape[0])
    for e in range(a.shape[0]):
        d = segment_obstacle_distance(occ, res, a[e, 0], a[e, 1], b[e, 0], b[e, 1], cap, True,
                                      False, -1.0)
        out[e] = min(d, cap)
    return out


def _lattice(grid: Grid, min_clear: float, cap: float) -> _Lattice:
    """Nodes every :data:`LATTICE_M` (cell centres) with clearance ``>= min_clear``, edges to the
    8 lattice neighbours with their exact segment clearance (up to ``cap``)."""
    res = grid.resolution
    k = max(1, int(round(LATTICE_M / res)))
    off = k // 2
    h, w = grid.shape
    xs, ys = np.arange(off, w, k), np.arange(off, h, k)
    cx, cy = np.meshgrid(xs, ys)  # shape=(ny, nx), cells
    clear = grid.distance_field[cy, cx]
    ok = clear >= min_clear
    index = np.full(ok.shape, -1, np.int64)
    index[ok] = np.arange(int(ok.sum()))
    xy = grid.cell_to_world(np.stack([cx[ok], cy[ok]], axis=1))
    padded = np.pad(index, 1, constant_values=-1)
    ny, nx = index.shape
    pairs = []
    for di, dj in ((1, 0), (0, 1), (1, 1), (1, -1)):
        b = padded[1 + dj:1 + dj + ny, 1 + di:1 + di + nx]
        both = (index >= 0) & (b >= 0)
        pairs.append(np.stack([index[both], b[both]], axis=1))
    e = np.concatenate(pairs) if pairs else np.zeros((0, 2), np.int64)
    ec = _edge_clearance(grid.occupancy, float(res), xy[e[:, 0]], xy[e[:, 1]], float(cap))
    keep = ec >= min_clear
    e, ec = e[keep], ec[keep]
    src = np.concatenate([e[:, 0], e[:, 1]])
    dst = np.concatenate([e[:, 1], e[:, 0]])
    eclear = np.concatenate([ec, ec])
    order = np.argsort(src, kind="stable")
    src, dst, eclear = src[order], dst[order], eclear[order]
    n = len(xy)
    indptr = np.concatenate([[0], np.cumsum(np.bincount(src, minlength=n))]).astype(np.int64)
    length = np.hypot(*(xy[dst] - xy[src]).T)
    # Entries: openings in the outer wall (a free cell on the map's edge near the node).
    occ = grid.occupancy
    edge = np.zeros_like(occ)
    edge[[0, -1], :] = True
    edge[:, [0, -1]] = True
    fy, fx = np.nonzero(edge & ~occ)
    entry = np.zeros(n, bool)
    if len(fx):
        cells = grid.cell_to_world(np.stack([fx, fy], axis=1))
        near = k * res + res
        for j in range(0, n, 512):
            d = np.hypot(*(xy[j:j + 512, None, :] - cells[None, :, :]).transpose(2, 0, 1))
            entry[j:j + 512] = (d <= near).any(axis=1)
    return _Lattice(xy, clear[ok], indptr, dst.astype(np.int64), length, eclear, entry, k * res)


@numba.njit(cache=True, nogil=True)
def _dijkstra(indptr, indices, length, edge_clear, need, node_ok, sources, source_d):
    """Shortest distances (m) and predecessors from several sources with start distances, over
    nodes ``node_ok`` and edges with ``edge_clear >= need``."""
    n = indptr.size - 1
    dist = np.full(n, np.inf)
    pred = np.full(n, -1, np.int64)
    heap = [(0.0, np.int64(0))]
    heap.pop()
    for a in range(sources.size):
        s = sources[a]
        if node_ok[s] and source_d[a] < dist[s]:
            dist[s] = source_d[a]
            heapq.heappush(heap, (source_d[a], s))
    while heap:
        d, u = heapq.heappop(heap)
        if d > dist[u]:
            continue
        for e in range(indptr[u], indptr[u + 1]):
            v = indices[e]
            if edge_clear[e] < need or not node_ok[v]:
                continue
            nd = d + length[e]
            if nd < dist[v]:
                dist[v] = nd
                pred[v] = u
                heapq.heappush(heap, (nd, v))
    return dist, pred


def _polyline_distance(points, poly) -> np.ndarray:
    """Distance (m) from each of ``points`` ``(K, 2)`` to the polyline ``poly`` ``(M, 2)``."""
    points = np.asarray(points, float).reshape(-1, 2)
    poly = np.asarray(poly, float).reshape(-1, 2)
    if len(poly) == 1:
        return np.hypot(*(points - poly[0]).T)
    a, b = poly[:-1], poly[1:]
    ab = b - a
    n2 = np.maximum(np.sum(ab * ab, axis=1), 1e-12)
    best = np.full(len(points), np.inf)
    for j in range(0, len(points), 2048):
        p = points[j:j + 2048, None, :]
        t = np.clip(np.sum((p - a) * ab, axis=2) / n2, 0.0, 1.0)
        q = a + t[..., None] * ab
        best[j:j + 2048] = np.hypot(*(p - q).transpose(2, 0, 1)).min(axis=1)
    return best


# ------------------------------------------------------------------------------ line of sight
@numba.njit(cache=True, nogil=True)
def _blocked(occ, res, a, b):
    """Per segment ``a[i] -> b[i]`` (m): a sample every quarter cell lies in a blocked cell or
    off the map. True means out of sight for certain (the simulator's exact test would agree)."""
    h, w = occ.shape
    out = np.zeros(a.shape[0], np.bool_)
    step = 0.25 * res
    for i in range(a.shape[0]):
        dx, dy = b[i, 0] - a[i, 0], b[i, 1] - a[i, 1]
        n = int(math.ceil(math.hypot(dx, dy) / step)) + 1
        for j in range(n + 1):
            f = j / n
            x, y = a[i, 0] + f * dx, a[i, 1] + f * dy
            cx, cy = int(math.floor(x / res)), int(math.floor(y / res))
            if cx < 0 or cy < 0 or cx >= w or cy >= h or occ[cy, cx]:
                out[i] = True
                break
    return out


def _robot_positions(route, cum, u, a_max, taus) -> np.ndarray:
    """Plausible robot positions ``(K, 5, 2)`` at the times ``taus`` ``(K,)``: on the route at
    the nominal progress ``s`` and ``s +- delta/2, s +- delta`` with ``delta = 0.5 m + 0.05 s``
    (clipped to the route)."""
    s_nom = np.array([progress_at(max(t, 0.0), u, a_max) for t in np.atleast_1d(taus)])
    delta = 0.5 + 0.05 * s_nom
    ss = s_nom[:, None] + delta[:, None] * np.array([-1.0, -0.5, 0.0, 0.5, 1.0])
    ss = np.clip(ss, 0.0, cum[-1])
    return points_at(route, ss.ravel())[0].reshape(len(s_nom), 5, 2)


def _hidden_from_route(grid: Grid, route, u: float, a_max: float, targets, taus) -> np.ndarray:
    """``(K,)`` bool: each target point ``(K, 2)`` (m) is out of the line of sight of every
    plausible robot position at its time ``taus`` ``(K,)`` (s) (:func:`_robot_positions`: the
    nominal position on ``route`` at speed ``u`` from rest at ``a_max``, and up to 0.5 m + 5 %
    of the progress either side of it)."""
    targets = np.asarray(targets, float).reshape(-1, 2)
    if len(targets) == 0:
        return np.zeros(0, bool)
    cum = cumulative_length(route)
    pos = _robot_positions(route, cum, u, a_max, taus)
    a = np.repeat(targets, 5, axis=0)
    blocked = _blocked(grid.occupancy, float(grid.resolution), a, pos.reshape(-1, 2))
    return blocked.reshape(-1, 5).all(axis=1)


# ------------------------------------------------------------------------------ solvability
@numba.njit(cache=True, nogil=True)
def _route_xy(pts, cum, s):
    n = cum.size
    if s <= 0.0:
        return pts[0, 0], pts[0, 1]
    if s >= cum[n - 1]:
        return pts[n - 1, 0], pts[n - 1, 1]
    lo, hi = 0, n - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if cum[mid] <= s:
            lo = mid
        else:
            hi = mid
    seg = cum[lo + 1] - cum[lo]
    f = 0.0 if seg <= 0 else (s - cum[lo]) / seg
    return (pts[lo, 0] + f * (pts[lo + 1, 0] - pts[lo, 0]),
            pts[lo, 1] + f * (pts[lo + 1, 1] - pts[lo, 1]))


@numba.njit(cache=True, nogil=True)
def _agent_at(wp, cum, nseg, s):
    """Point and unit direction on a padded route at arc ``s`` (clipped), as the simulator
    places it: at a waypoint the direction is the next segment's (capped at the last)."""
    length = cum[nseg] if nseg > 0 else 0.0
    s = min(max(s, 0.0), length)
    j = 0
    for i in range(1, nseg):
        if cum[i] <= s:
            j = i
    if nseg == 0:
        return wp[0, 0], wp[0, 1], 0.0, 0.0
    dx, dy = wp[j + 1, 0] - wp[j, 0], wp[j + 1, 1] - wp[j, 1]
    n = math.hypot(dx, dy)
    ux, uy = (dx / n, dy / n) if n > 0 else (0.0, 0.0)
    return wp[j, 0] + (s - cum[j]) * ux, wp[j, 1] + (s - cum[j]) * uy, ux, uy


@numba.njit(cache=True, nogil=True)
def _time_to_go(d, v, v_max, a_max):
    if d <= 0:
        return 0.0
    t_acc = max(v_max - v, 0.0) / a_max
    d_acc = 0.5 * (v + v_max) * t_acc
    if d <= d_acc:
        return (-v + math.sqrt(v * v + 2.0 * a_max * d)) / a_max
    return t_acc + (d - d_acc) / v_max


@numba.njit(cache=True, nogil=True)
def _witness_search(rpts, rcum, vcap, cap_bin, goal_s, rr, dv, n_levels, macro, dt, k_max,
                    nr_xy, nr_on, nr_rad, wp, wcum, nseg, speed, rad, appear, vanish, gap,
                    margin, max_expansions, weight, v_max, a_max):
    """Weighted A* over (time layer, arc position, speed level); see :func:`route_witness`.
    Returns the arrival time (s), -1 when the reachable set empties, -2 when the budget ends."""
    big_l = rcum[rcum.size - 1]
    m_r = speed.size
    m_n = nr_rad.size
    n_layers = k_max // macro + 2
    bucket = 0.1
    n_buckets = int(big_l / bucket) + 2
    seen = np.zeros((n_layers, n_buckets, n_levels), np.bool_)
    cap_nodes = max_expansions * 3 + 1
    node_s = np.empty(cap_nodes)
    node_l = np.empty(cap_nodes, np.int64)
    node_k = np.empty(cap_nodes, np.int64)
    node_h = np.empty((cap_nodes, max(m_r, 1)), np.int32)
    held = np.zeros(max(m_r, 1), np.int32)
    x, y = _route_xy(rpts, rcum, 0.0)
    for b in range(m_n):
        if nr_on[0, b]:
            r = nr_rad[b] + rr + margin
            if (x - nr_xy[0, b, 0]) ** 2 + (y - nr_xy[0, b, 1]) ** 2 < r * r:
                return -1.0
    for a in range(m_r):
        if appear[a] <= 1e-4:
            px, py, ux, uy = _agent_at(wp[a], wcum[a], nseg[a], speed[a] * (0.0 - appear[a]))
            r = rad[a] + rr + margin
            if (x - px) ** 2 + (y - py) ** 2 < r * r:
                return -1.0
    node_s[0], node_l[0], node_k[0] = 0.0, 0, 0
    n_nodes = 1
    heap = [(weight * _time_to_go(goal_s, 0.0, v_max, a_max), 0.0, np.int64(0))]
    expansions = 0
    while heap:
        _, _, idx = heapq.heappop(heap)
        expansions += 1
        if expansions > max_expansions:
            return -2.0
        s0, l0, k0 = node_s[idx], node_l[idx], node_k[idx]
        v0 = l0 * dv
        for step in range(3):
            l1 = l0 + 1 - step
            if l1 < 0 or l1 >= n_levels:
                continue
            acc = (l1 - l0) * dv / (macro * dt)
            for a in range(m_r):
                held[a] = node_h[idx, a]
            s = s0
            ok = True
            reached = -1
            for j in range(macro):
                k = k0 + j
                if k + 1 > k_max:
                    ok = False
                    break
                t = k * dt
                x, y = _route_xy(rpts, rcum, s)
                for a in range(m_r):  # the yield rule, with the robot at the step's start
                    if t < appear[a] - 1e-4:
                        continue
                    arc = speed[a] * (t - appear[a] - held[a] * dt)
                    if vanish[a] and arc >= wcum[a, nseg[a]] - 1e-4:
                        continue
                    px, py, ux, uy = _agent_at(wp[a], wcum[a], nseg[a], arc)
                    rx, ry = x - px, y - py
                    reach = rad[a] + rr + gap[a]
                    if rx * rx + ry * ry < reach * reach and rx * ux + ry * uy > 0:
                        held[a] += 1
                tau = (j + 1) * dt
                s = s0 + v0 * tau + 0.5 * acc * tau * tau
                v = v0 + acc * tau
                if v > vcap[min(int(s / cap_bin), vcap.size - 1)] + 1e-9:
                    ok = False
                    break
                t1 = (k + 1) * dt
                x, y = _route_xy(rpts, rcum, s)
                for b in range(m_n):
                    if nr_on[k + 1, b]:
                        r = nr_rad[b] + rr + margin
                        if (x - nr_xy[k + 1, b, 0]) ** 2 + (y - nr_xy[k + 1, b, 1]) ** 2 < r * r:
                            ok = False
                            break
                if not ok:
                    break
                for a in range(m_r):
                    if t1 < appear[a] - 1e-4:
                        continue
                    arc = speed[a] * (t1 - appear[a] - held[a] * dt)
                    if vanish[a] and arc >= wcum[a, nseg[a]] - 1e-4:
                        continue
                    px, py, ux, uy = _agent_at(wp[a], wcum[a], nseg[a], arc)
                    r = rad[a] + rr + margin
                    if (x - px) ** 2 + (y - py) ** 2 < r * r:
                        ok = False
                        break
                if not ok:
                    break
                if s >= goal_s:
                    reached = k + 1
                    break
            if not ok:
                continue
            if reached >= 0:
                return reached * dt
            k1 = k0 + macro
            key_b = min(int(s / bucket), n_buckets - 1)
            if seen[k1 // macro, key_b, l1]:
                continue
            seen[k1 // macro, key_b, l1] = True
            if n_nodes >= cap_nodes:
                return -2.0
            node_s[n_nodes], node_l[n_nodes], node_k[n_nodes] = s, l1, k1
            for a in range(m_r):
                node_h[n_nodes, a] = held[a]
            f = k1 * dt + weight * _time_to_go(goal_s - s, l1 * dv, v_max, a_max)
            heapq.heappush(heap, (f, -s, np.int64(n_nodes)))
            n_nodes += 1
    return -1.0


def _speed_caps(route, cum, v_max, omega_max, bin_m, half_width=0.5) -> np.ndarray:
    """m/s per ``bin_m`` of arc: ``v_max``, less near a corner of turn ``theta``, where the robot
    takes at least ``theta / omega_max`` over the ``2 * half_width`` m around it."""
    cap = np.full(int(cum[-1] / bin_m) + 2, float(v_max))
    seg = np.diff(route, axis=0)
    heading = np.arctan2(seg[:, 1], seg[:, 0])
    for j in range(1, len(seg)):
        turn = abs((heading[j] - heading[j - 1] + math.pi) % (2 * math.pi) - math.pi)
        if turn > 1e-3:
            lo = int(max(cum[j] - half_width, 0.0) / bin_m)
            hi = int((cum[j] + half_width) / bin_m) + 1
            cap[lo:hi] = np.minimum(cap[lo:hi], 2 * half_width * omega_max / turn)
    return cap


def _robot_limits(scenario: Scenario) -> tuple[float, float, float, float]:
    r = scenario.robot
    return (float(r.get("radius", DEFAULT_ROBOT_RADIUS)), float(r.get("v_max", V_MAX)),
            float(r.get("a_max", A_MAX)), float(r.get("omega_max", OMEGA_MAX)))


def _nominal_track(o: ObstacleSpec, t) -> tuple[np.ndarray, np.ndarray]:
    """A route agent's positions ``(K, 2)`` (m) and presence ``(K,)`` at the times ``t`` (s),
    as if it never held."""
    wp = np.asarray(o.waypoints, float)
    c = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(wp, axis=0).T))])
    arc = o.speed * (t - o.appear_at)
    xy = np.stack([np.interp(arc, c, wp[:, 0]), np.interp(arc, c, wp[:, 1])], axis=1)
    gone = (o.at_end == "vanish") & (arc >= c[-1] - 1e-4)
    return xy, (t >= o.appear_at - 1e-4) & ~gone


def _route_tracks(obstacles, k_max):
    """Non-reactive agents' positions at every control time, and the reactive ones padded."""
    t = np.arange(k_max + 1) * DT
    nr = [o for o in obstacles if not o.reactive]
    re = [o for o in obstacles if o.reactive]
    nr_xy = np.zeros((k_max + 1, len(nr), 2))
    nr_on = np.zeros((k_max + 1, len(nr)), bool)
    for b, o in enumerate(nr):
        nr_xy[:, b], nr_on[:, b] = _nominal_track(o, t)
    w = max([2] + [len(o.waypoints) for o in re])
    wp = np.zeros((len(re), w, 2))
    wcum = np.zeros((len(re), w))
    nseg = np.zeros(len(re), np.int64)
    for a, o in enumerate(re):
        p = np.asarray(o.waypoints, float)
        c = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(p, axis=0).T))])
        wp[a] = np.concatenate([p, np.repeat(p[-1:], w - len(p), axis=0)])
        wcum[a] = np.concatenate([c, np.full(w - len(c), c[-1])])
        nseg[a] = len(p) - 1
    arr = lambda name, dtype=float: np.array([getattr(o, name) for o in re], dtype)  # noqa: E731
    return (nr_xy, nr_on, np.array([o.radius for o in nr], float), wp, wcum, nseg,
            arr("speed"), arr("radius"), arr("appear_at"),
            np.array([o.at_end == "vanish" for o in re], bool), arr("yield_gap"))


def route_witness(scenario: Scenario, route, *, margin: float = 0.1,
                  max_expansions: int = 40_000) -> float | None:
    """When a robot that keeps to ``route`` gets to the goal without touching any agent, or None.

    The robot's centre moves along ``route`` ``(M, 2)`` (m; start to goal) by a speed profile
    ``s(t)``: speeds ``0 <= v <= v_max`` in steps of ``a_max * 0.5 s``, each held or changed by
    one step per 0.5 s (acceleration and braking ``<= a_max``), stopping allowed, and slower
    than ``2 * 0.5 m * omega_max / theta`` within 0.5 m of a corner turning by ``theta`` (so
    that the turn takes ``theta / omega_max``); the robot limits are the scenario's (its
    ``robot`` table, else the simulator's defaults). At every control time ``t_k = k * 0.1 s``
    up to the time limit, its disc (radius + ``margin``) must not overlap any present
    ``route`` agent; success is ``s >= L - goal_tolerance`` (the scenario's, else
    :data:`GOAL_TOLERANCE`).
    Reactive agents are replayed for each candidate profile by the simulator's yield rule (hold
    for a step iff the robot, at the start of the step, is within ``radius + robot radius +
    yield_gap`` and ahead along the agent's segment); other obstacle kinds are not considered.

    A weighted A* (time plus 2.5 x the least time to go) over (0.5 s layer, 0.1 m bucket,
    speed) keeps one profile per bucket, so it may miss a way (then the answer is None):
    a returned time is a real witness, None is not a proof. ``max_expansions`` bounds the
    work (running out also gives None).

    Returns:
        the witness's arrival time (s), or None.
    """
    route = np.asarray(route, float).reshape(-1, 2)
    rr, v_max, a_max, omega_max = _robot_limits(scenario)
    tol = GOAL_TOLERANCE if scenario.goal_tolerance is None else float(scenario.goal_tolerance)
    cum = cumulative_length(route)
    goal_s = float(cum[-1]) - tol
    if goal_s <= 0:
        return 0.0
    macro = 5
    dv = a_max * macro * DT
    n_levels = int(math.floor(v_max / dv + 1e-9)) + 1
    k_max = int(math.floor(scenario.time_limit / DT + 1e-9))
    cap_bin = 0.1
    vcap = _speed_caps(route, cum, v_max, omega_max, cap_bin)
    agents = [o for o in scenario.obstacles if o.kind == "route"]
    tracks = _route_tracks(agents, k_max)
    got = _witness_search(route, cum, vcap, cap_bin, goal_s, rr, dv, n_levels, macro, DT,
                          k_max, *tracks, float(margin), int(max_expansions), 2.5, v_max,
                          a_max)
    return None if got < 0 else float(got)


def _static_checks(scenario: Scenario, route, margin: float) -> bool:
    """No non-reactive agent sweeps the start disc, or the goal disc from the earliest time the
    robot could get there on; nothing present at t = 0 overlaps the start disc."""
    rr, v_max, a_max, _ = _robot_limits(scenario)
    start = np.asarray(scenario.start[:2])
    goal = np.asarray(scenario.goal)
    tol = GOAL_TOLERANCE if scenario.goal_tolerance is None else float(scenario.goal_tolerance)
    length = float(cumulative_length(np.asarray(route, float))[-1])
    t_early = arrival_time(max(length - tol, 0.0), v_max, a_max)
    for o in scenario.obstacles:
        if o.kind != "route":
            continue
        wp = np.asarray(o.waypoints, float)
        if o.appear_at <= 1e-4 and math.dist(wp[0], start) < o.radius + rr + START_MARGIN:
            return False
        if o.reactive:
            continue
        if _polyline_distance(start, wp)[0] < o.radius + rr + START_MARGIN:
            return False
        # Where it is from t_early on: the part of its route walked then, and its end if it stays.
        s_from = o.speed * max(t_early - o.appear_at, 0.0)
        if o.at_end == "stay" or s_from < o.route_length:
            part = _route_part(wp, s_from)
            if _polyline_distance(goal, part)[0] < o.radius + rr + margin:
                return False
    return True


def _route_part(wp, s_from):
    """The polyline ``wp`` from arc length ``s_from`` on (clipped: at least its last point)."""
    c = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(wp, axis=0).T))])
    s_from = min(max(s_from, 0.0), c[-1])
    p = np.array([np.interp(s_from, c, wp[:, 0]), np.interp(s_from, c, wp[:, 1])])
    return np.vstack([p, wp[c > s_from]])


def solvable(scenario: Scenario, route=None, *, margin: float = 0.1) -> bool:
    """Whether ``scenario`` passes the traffic family's solvability check: the start/goal rule
    for non-reactive agents (none sweeps the robot's start disc, radius + 0.3 m; none is within
    its radius + the robot's + ``margin`` of the goal from the earliest time the robot could
    arrive, at full speed, on; nothing on the floor at t = 0 overlaps the start disc), and a
    witness of :func:`route_witness` along ``route`` (default: the ``"improved"`` pipeline's
    global plan, as the generator plans it)."""
    if route is None:
        route = planned_route(scenario.grid, scenario.start[:2], scenario.goal,
                              scenario.robot_radius)
    if route is None:
        return False
    return (_static_checks(scenario, route, margin)
            and route_witness(scenario, route, margin=margin) is not None)


# ------------------------------------------------------------------------------- generation
class _Options(NamedTuple):
    n_agents: tuple[int, int]
    person_share: float
    radius: dict  # agent type -> (lo, hi) m
    speed: dict  # agent type -> (lo, hi) m/s
    reactive: dict  # agent type -> share
    yield_gap: tuple[float, float]
    encounters: tuple[str, ...]
    nominal_speed: tuple[float, float]
    lead_s: tuple[float, float]
    stay_share: float
    solve_margin: float
    agent_gap: float | None


class _Setup(NamedTuple):
    """The robot's side of one scenario, and the map's graph."""

    grid: Grid
    route: np.ndarray  # shape=(M, 2), m
    cum: np.ndarray  # shape=(M,), m
    start: np.ndarray  # shape=(2,), m
    rr: float  # m, robot radius
    lattice: _Lattice
    node_route_dist: np.ndarray  # shape=(N,), m: node to route
    s: np.ndarray  # shape=(S,), m: route samples' arc lengths
    p: np.ndarray  # shape=(S, 2), m
    t: np.ndarray  # shape=(S, 2): unit tangents
    n: np.ndarray  # shape=(S, 2): unit normals (-t_y, t_x)
    seg: np.ndarray  # shape=(S,), int: route segment of each sample
    side: tuple  # _side_views of the samples


class _Core(NamedTuple):
    """The designed part of an agent's route: fixed waypoints through the meeting."""

    points: np.ndarray  # shape=(C, 2), m: first = where the prefix joins, last = the suffix's
    to_meet: float  # m along the core from its first point to the meeting
    meet: np.ndarray  # shape=(2,), m: the robot's route point it meets at
    direction: np.ndarray  # shape=(2,): unit, the way it walks through the meeting
    corridor: float  # m: prefix and suffix keep this far from the robot's route


def _make_setup(grid, route, start, rr, lat) -> _Setup:
    cum = cumulative_length(route)
    s = np.arange(0.0, cum[-1] + 1e-9, 0.25)
    p, t, _ = points_at(route, s)
    seg = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(route) - 2)
    n = np.stack([-t[:, 1], t[:, 0]], axis=1)
    return _Setup(grid, route, cum, np.asarray(start, float), rr, lat,
                 _polyline_distance(lat.xy, route), s, p, t, n, seg, _side_views(grid, p, n))


def _side_views(grid: Grid, p, n, reach: float = 6.0):
    """Looking sideways from route samples ``p`` ``(S, 2)`` along ``+n`` and ``-n``: sample
    offsets ``ts`` ``(T,)`` (m), the exact clearance there ``(S, 2, T)`` (m, capped at 2 m),
    and whether a blocked cell lies between it and the route ``(S, 2, T)``."""
    res = grid.resolution
    ts = np.arange(0.0, reach + 1e-9, 0.5 * res)
    sides = np.array([1.0, -1.0])
    pts = p[:, None, None, :] + sides[None, :, None, None] * n[:, None, None, :] * ts[
        None, None, :, None]
    cells = np.floor(pts / res).astype(np.int64)
    h, w = grid.shape
    inside = (cells[..., 0] >= 0) & (cells[..., 1] >= 0) & (cells[..., 0] < w) & (
        cells[..., 1] < h)
    cx, cy = np.clip(cells[..., 0], 0, w - 1), np.clip(cells[..., 1], 0, h - 1)
    blocked = ~inside | grid.occupancy[cy, cx]
    flat = pts.reshape(-1, 2)
    clear = _edge_clearance(grid.occupancy, float(res), flat, flat, 2.0).reshape(blocked.shape)
    return ts, np.where(blocked, 0.0, clear), np.logical_or.accumulate(blocked, axis=2)


def _lateral(setup: _Setup, r: float):
    """For an agent of radius ``r``: ``fits`` ``(S, 2, T)`` = its disc keeps the wall margin at
    that sideways offset, with no wall between it and the route, and ``fit_run`` ``(S, 2)`` =
    the offset up to which it fits all the way from the route (-1: not even on it)."""
    ts, lower, walled = setup.side
    fits = ~walled & (lower >= r + WALL_MARGIN)
    first_miss = np.where(fits.all(axis=2), len(ts), np.argmin(fits, axis=2))
    fit_run = np.where(first_miss > 0, ts[np.maximum(first_miss - 1, 0)], -1.0)
    return ts, fits, fit_run


def _segment_clear(grid, a, b, need) -> bool:
    d = segment_obstacle_distance(grid.occupancy, float(grid.resolution), float(a[0]),
                                  float(a[1]), float(b[0]), float(b[1]), float(need), True,
                                  False, float(need) - 1e-9)
    return d >= need


def _core(setup: _Setup, rng, encounter, r, window):
    """A core for ``encounter`` with its meeting inside the arc window, or None."""
    rr = setup.rr
    big_r = r + rr
    ts, fits, fit_run = _lateral(setup, r)
    lo, hi = window
    idx = np.flatnonzero((setup.s >= lo) & (setup.s <= hi))
    if len(idx) == 0:
        return None
    need = r + WALL_MARGIN
    if encounter == "crossing":
        a_min = big_r + 0.8
        ok = idx[(fit_run[idx, 0] >= a_min) & (fit_run[idx, 1] >= a_min)]
        for i in rng.permutation(ok)[:6]:
            side = 0 if rng.random() < 0.5 else 1
            sign = 1.0 if side == 0 else -1.0
            a1 = rng.uniform(a_min, max(a_min, min(fit_run[i, side], 4.5)))
            a2 = rng.uniform(a_min, max(a_min, min(fit_run[i, 1 - side], 4.5)))
            v1 = setup.p[i] + sign * setup.n[i] * a1
            v2 = setup.p[i] - sign * setup.n[i] * a2
            if _segment_clear(setup.grid, v1, v2, need):
                return _Core(np.array([v1, v2]), a1, setup.p[i], -sign * setup.n[i],
                             big_r + 0.2)
        return None
    if encounter in ("head_on", "overtaking"):
        ahead = setup.cum[setup.seg[idx] + 1] - setup.s[idx]
        behind = setup.s[idx] - setup.cum[setup.seg[idx]]
        far, near = (1.5, 1.0)
        lead_room, tail_room = (ahead, behind) if encounter == "head_on" else (behind, ahead)
        ok = idx[(lead_room >= far) & (tail_room >= near)]
        for i in rng.permutation(ok)[:6]:
            j = int(np.flatnonzero(idx == i)[0])
            first = rng.uniform(far, max(far, min(lead_room[j], 5.0)))
            last = rng.uniform(near, max(near, min(tail_room[j], 3.0)))
            f, b = (first, last) if encounter == "head_on" else (last, first)
            span = np.flatnonzero((setup.s >= setup.s[i] - b - 0.25)
                                  & (setup.s <= setup.s[i] + f + 0.25))
            offset = big_r + rng.uniform(0.1, 0.4)
            for side in rng.permutation(2):
                allowed = fits[span, side].all(axis=0) & (ts >= offset) & (ts <= big_r + 1.0)
                if not allowed.any():
                    continue
                d = ts[np.argmax(allowed)]
                sign = 1.0 if side == 0 else -1.0
                shift = sign * setup.n[i] * d
                ahead_p = setup.p[i] + setup.t[i] * f + shift
                behind_p = setup.p[i] - setup.t[i] * b + shift
                if encounter == "head_on":
                    pts, to_meet, way = np.array([ahead_p, behind_p]), f, -setup.t[i]
                else:
                    pts, to_meet, way = np.array([behind_p, ahead_p]), b, setup.t[i]
                if _segment_clear(setup.grid, pts[0], pts[1], need):
                    return _Core(pts, to_meet, setup.p[i], way, big_r + 0.05)
        return None
    # passing: outside the corridor, near it
    for i in rng.permutation(idx)[:8]:
        for side in rng.permutation(2):
            allowed = fits[i, side] & (ts >= big_r + 0.3) & (ts <= big_r + 1.5)
            if not allowed.any():
                continue
            d = rng.choice(ts[allowed])
            sign = 1.0 if side == 0 else -1.0
            v = setup.p[i] + sign * setup.n[i] * d
            way = setup.t[i] * (1.0 if rng.random() < 0.5 else -1.0)
            return _Core(v[None, :], 0.0, setup.p[i], way, big_r + 0.2)
    return None


def _sources(setup: _Setup, node_ok, point, need):
    """Graph nodes joined to ``point`` by a clear straight segment, and their distances."""
    lat = setup.lattice
    d = np.hypot(*(lat.xy - point).T)
    near = np.flatnonzero(node_ok & (d <= 1.6 * lat.spacing))
    near = near[np.argsort(d[near])][:8]
    keep = [k for k in near if _segment_clear(setup.grid, point, lat.xy[k], need)]
    return np.array(keep, np.int64), d[keep]


def _path(pred, node):
    out = [node]
    while pred[out[-1]] >= 0:
        out.append(pred[out[-1]])
    return out


def _simplify(setup: _Setup, pts, need, corridor):
    """Greedy string pulling: from each kept point, the farthest later point whose straight
    segment keeps the disc clear of walls and (sampled) ``corridor`` m from the robot route."""
    pts = np.asarray(pts, float)
    if len(pts) <= 2:
        return pts

    def ok(a, b):
        if not _segment_clear(setup.grid, a, b, need):
            return False
        n = max(2, int(math.hypot(*(b - a)) / 0.1) + 1)
        samples = a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)
        return bool(_polyline_distance(samples, setup.route).min() >= corridor - 0.02)

    keep = [0]
    i = 0
    while i < len(pts) - 1:
        j = len(pts) - 1
        while j > i + 1 and not ok(pts[i], pts[j]):
            j -= 1
        keep.append(j)
        i = j
    return pts[keep]


def _tidy(setup: _Setup, pts, fixed, need, min_gap=0.5):
    """Remove waypoints that leave a segment shorter than ``min_gap`` (m) where the shortcut
    keeps the disc clear; the first point and the ``fixed`` ones stay. Returns the points
    ``(K, 2)`` and the new indices of the fixed ones."""
    pts = [np.asarray(p, float) for p in pts]
    fixed = list(fixed)
    changed = True
    while changed and len(pts) > 2:
        changed = False
        seg = [math.dist(pts[i], pts[i + 1]) for i in range(len(pts) - 1)]
        for i in np.argsort(seg):
            if seg[i] >= min_gap:
                break
            for j in (i + 1, i):
                if j == 0 or fixed[j]:
                    continue
                last = j == len(pts) - 1
                if seg[i] < 1e-9 or last or _segment_clear(setup.grid, pts[j - 1], pts[j + 1],
                                                           need):
                    del pts[j], fixed[j]
                    changed = True
                    break
            if changed:
                break
    return np.array(pts), [i for i, f in enumerate(fixed) if f]


def _walk(setup: _Setup, core: _Core, node_ok, need):
    """Dijkstra from the core's first point (prefix candidates) and last point (suffix)."""
    lat = setup.lattice
    src, d0 = _sources(setup, node_ok, core.points[0], need)
    if len(src) == 0:
        return None
    dist_in, pred_in = _dijkstra(lat.indptr, lat.indices, lat.length, lat.edge_clear, need,
                                 node_ok, src, d0)
    src, d0 = _sources(setup, node_ok, core.points[-1], need)
    if len(src) == 0:
        dist_out = np.full(len(lat.xy), np.inf)
        pred_out = np.full(len(lat.xy), -1, np.int64)
    else:
        dist_out, pred_out = _dijkstra(lat.indptr, lat.indices, lat.length, lat.edge_clear,
                                       need, node_ok, src, d0)
    return dist_in, pred_in, dist_out, pred_out


def _assemble(setup, core, prefix_nodes, suffix_nodes, need):
    """Prefix (graph nodes to the core's first point), core, suffix, string-pulled and tidied;
    None when a segment shorter than 0.5 m remains."""
    lat = setup.lattice
    pre = _simplify(setup, np.vstack([lat.xy[prefix_nodes], core.points[:1]]), need,
                    core.corridor)
    post = _simplify(setup, np.vstack([core.points[-1:], lat.xy[suffix_nodes]]), need,
                     core.corridor)
    pts = np.vstack([pre[:-1], core.points, post[1:]])
    fixed = [False] * (len(pre) - 1) + [True] * len(core.points) + [False] * (len(post) - 1)
    pts, kept = _tidy(setup, pts, fixed, need)
    # Where the wall margin stops a shortcut, a route_overlap-clear one (1 cm) still serves.
    pts, _ = _tidy(setup, pts, [i in kept for i in range(len(pts))], need - WALL_MARGIN + 0.01)
    pts = np.round(pts, 3)
    if len(pts) < 2 or np.hypot(*np.diff(pts, axis=0).T).min() < 0.5:
        return None
    return pts


def _corridor_gap(pts, route) -> float:
    """Least distance (m) from the polyline ``pts`` (sampled every 5 cm) to the route."""
    pts = np.asarray(pts, float)
    n = np.maximum((np.hypot(*np.diff(pts, axis=0).T) / 0.05).astype(int) + 1, 2)
    samples = np.vstack([a + np.linspace(0.0, 1.0, k)[:, None] * (b - a)
                         for a, b, k in zip(pts[:-1], pts[1:], n)])
    return float(_polyline_distance(samples, route).min())


def _arc_nearest(pts, point) -> float:
    """Arc length (m) along the polyline ``pts`` of its point nearest to ``point``."""
    a, b = pts[:-1], pts[1:]
    ab = b - a
    n2 = np.maximum(np.sum(ab * ab, axis=1), 1e-12)
    t = np.clip(np.sum((point - a) * ab, axis=1) / n2, 0.0, 1.0)
    d = np.hypot(*(a + t[:, None] * ab - point).T)
    j = int(np.argmin(d))
    lens = np.sqrt(n2)
    return float(lens[:j].sum() + t[j] * lens[j])


def _trim(pts, x0):
    """The polyline from arc length ``x0`` on (the next waypoint dropped if within 0.5 m)."""
    c = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
    q = np.array([np.interp(x0, c, pts[:, 0]), np.interp(x0, c, pts[:, 1])])
    rest = pts[c >= x0 + 0.5]
    if len(rest) == 0:
        rest = pts[-1:]
    return np.round(np.vstack([q, rest]), 3)


def _place(setup: _Setup, rng, opts: _Options, agent: dict, encounter: str, window, u, a_max,
           others, times):
    """One agent's ObstacleSpec for ``encounter``, its meeting ``(t, x, y)`` (s, m) and its
    nominal track at ``times``, or None when no placement was found; with ``agent_gap`` set,
    it keeps that far from the ``others`` (their nominal tracks and radii) all along."""
    r, v = agent["radius"], agent["speed"]
    need = r + WALL_MARGIN
    core = _core(setup, rng, encounter, r, window)
    if core is None:
        return None
    lat = setup.lattice
    node_ok = (lat.clear >= need) & (setup.node_route_dist >= core.corridor)
    walked = _walk(setup, core, node_ok, need)
    if walked is None:
        return None
    dist_in, pred_in, dist_out, pred_out = walked
    s_meet = float(setup.s[np.argmin(np.hypot(*(setup.p - core.meet).T))])
    t_meet = arrival_time(s_meet, u, a_max)
    # Suffix: onwards from the core's end, away from it.
    fwd_out = (lat.xy - core.points[-1]) @ core.direction > 0
    ends = np.flatnonzero(np.isfinite(dist_out) & fwd_out & (dist_out >= 1.5) & (dist_out <= 8))
    suffix = _path(pred_out, int(rng.choice(ends)))[::-1] if len(ends) else []
    # Prefix: from an origin behind the core's start, timed to the meeting.
    back_in = (lat.xy - core.points[0]) @ core.direction < 0
    reach = np.isfinite(dist_in) & back_in
    arc = dist_in + core.to_meet
    lead = arc / v
    tau = t_meet - lead
    late = np.flatnonzero(reach & (lead >= opts.lead_s[0]) & (lead <= opts.lead_s[1])
                          & (tau >= _MIN_APPEAR_S))
    if len(late):
        late = late[lat.entry[late] | _hidden_from_route(setup.grid, setup.route, u, a_max,
                                                        lat.xy[late], tau[late])]
    early = np.flatnonzero(reach & (arc >= v * t_meet) & (arc <= v * t_meet + 2 * lat.spacing)
                           & (t_meet >= opts.lead_s[0]))
    groups = [g for g in (late, early) if len(g)]
    if not groups:
        return None
    if len(groups) == 2 and rng.random() >= 0.75:
        groups = groups[::-1]
    for origin in rng.permutation(groups[0])[:3]:
        pts = _assemble(setup, core, _path(pred_in, int(origin)), suffix, need)
        if pts is None:
            continue
        x0 = _arc_nearest(pts, core.meet) - v * t_meet
        appear = 0.0
        if x0 < -v * _MIN_APPEAR_S:
            appear = round(-x0 / v, 1)
            if not (lat.entry[int(origin)] or _hidden_from_route(
                    setup.grid, setup.route, u, a_max, pts[:1], [appear])[0]):
                continue
        else:
            if x0 > 0:
                pts = _trim(pts, x0)
            q = pts[0]
            far = math.dist(q, setup.start)
            if far < r + setup.rr + START_MARGIN:
                continue
            if far < FAR_M and not _blocked(setup.grid.occupancy, float(setup.grid.resolution),
                                            q[None, :], setup.start[None, :])[0]:
                continue
        if len(pts) < 2 or route_overlap(setup.grid, pts, r) is not None:
            continue
        if encounter != "crossing" and _corridor_gap(pts, setup.route) < core.corridor - 0.02:
            continue
        end_off = float(_polyline_distance(pts[-1], setup.route)[0])
        stay = end_off >= r + setup.rr + STAY_MARGIN and rng.random() < opts.stay_share
        spec = ObstacleSpec(kind="route", position=tuple(pts[0]),
                            waypoints=tuple(map(tuple, pts)), speed=v,
                            radius=r, appear_at=appear, at_end="stay" if stay else "vanish",
                            reactive=agent["reactive"], yield_gap=agent["yield_gap"])
        track = _nominal_track(spec, times)
        if opts.agent_gap is not None and any(
                _meet(track, r, other, r_other, opts.agent_gap) for other, r_other in others):
            continue
        return spec, (float(t_meet), float(core.meet[0]), float(core.meet[1])), track
    return None


def _meet(track, radius, other, other_radius, margin) -> bool:
    """Whether two agents' nominal tracks bring their discs within ``margin`` (m)."""
    (a, a_on), (b, b_on) = track, other
    both = a_on & b_on
    if not both.any():
        return False
    d = np.hypot(*(a[both] - b[both]).T)
    return bool(d.min() < radius + other_radius + margin)


def _draw_agent(rng, opts: _Options) -> dict:
    kind = AGENT_TYPES[0] if rng.random() < opts.person_share else AGENT_TYPES[1]
    reactive = bool(rng.random() < opts.reactive[kind])
    return {"type": kind, "radius": round(float(rng.uniform(*opts.radius[kind])), 3),
            "speed": round(float(rng.uniform(*opts.speed[kind])), 3), "reactive": reactive,
            "yield_gap": round(float(rng.uniform(*opts.yield_gap)), 3) if reactive else 1.0}


def _fraction(v, name) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0.0 <= v <= 1.0:
        raise ConfigError(f"must be a number in [0, 1], got {v!r}", field=name)
    return float(v)


def _number(v, name, *, lo=0.0, strict=True, allow_none=False):
    if v is None and allow_none:
        return None
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or (
            v < lo or (strict and v == lo)):
        raise ConfigError(f"must be a finite number {'>' if strict else '>='} {lo:g}, got "
                          f"{v!r}", field=name)
    return float(v)


def _int(v, name, lo):
    if isinstance(v, bool) or not isinstance(v, int) or v < lo:
        raise ConfigError(f"must be an integer >= {lo}, got {v!r}", field=name)
    return v


def _encounters(v) -> tuple[str, ...]:
    names = (v,) if isinstance(v, str) else v
    try:
        names = tuple(names)
    except TypeError:
        raise ConfigError(f"must be a list of {', '.join(ENCOUNTERS)}, got {v!r}",
                          field="encounters") from None
    bad = [x for x in names if x not in ENCOUNTERS]
    if not names or bad:
        raise ConfigError(f"must be a non-empty list of {', '.join(ENCOUNTERS)}, got {v!r}",
                          field="encounters")
    return tuple(dict.fromkeys(names))


def traffic_scenarios(count: int, seed: int, *, n_agents=(1, 8), person_share: float = 0.6,
                      person_radius=(0.25, 0.3), person_speed=(0.3, 1.2),
                      person_reactive: float = 0.8, vehicle_radius=(0.5, 0.7),
                      vehicle_speed=(0.5, 1.5), vehicle_reactive: float = 0.5,
                      yield_gap=(0.5, 1.5), encounters=ENCOUNTERS, nominal_speed=(0.4, 0.8),
                      lead_s=(3.0, 10.0), stay_share: float = 0.2,
                      robot_radius: float = DEFAULT_ROBOT_RADIUS, v_max: float = V_MAX,
                      a_max: float = A_MAX, omega_max: float = OMEGA_MAX,
                      clearance_margin: float = 0.3, min_distance_m: float | None = None,
                      time_base_s: float = 20.0, time_factor: float = 2.5,
                      goal_tolerance: float | None = None, solve_margin: float = 0.1,
                      agent_gap: float | None = None, redraws: int = 20, max_tries: int = 20,
                      with_labels: bool = False, **map_params):
    """``count`` reproducible traffic scenarios (``jaxnav-scenario/1``, names
    ``traffic-s{seed}-{i:05d}``) on :func:`jaxnav.maps.warehouse` maps.

    How one is built:

    - the map, start, goal and route are those of ``warehouse`` scenario ``i`` of ``seed``
      with the same map and robot options (:func:`jaxnav.sim.generator.start_goal_route`); the
      robot's nominal speed ``u`` is drawn in ``nominal_speed``, from rest at ``a_max``;
    - the free space's graph: lattice points every 0.5 m whose clearance keeps the agent's
      disc 5 cm from the walls, joined to their 8 neighbours by segments that do too;
    - ``n`` agents (drawn in ``n_agents``), each a person (share ``person_share``) or a vehicle
      (forklift, AGV) with radius, speed and reactive share of its type, ``yield_gap`` drawn if
      reactive; agent ``j``'s meeting lies in the j-th of ``n`` equal stretches of 10-90 % of
      the route (anywhere there after three failed tries), and its encounter is drawn from
      ``encounters`` (others tried when it does not fit there):

      * ``crossing``: straight across the route where the agent's disc fits at least 0.8 m
        beyond both radii on both sides (a cross-aisle or open floor), 0.8-4.5 m each way;
      * ``head_on``: along a straight stretch of the route towards the robot, 1.5-5 m before
        and 1-3 m after the meeting, offset sideways by both radii + 0.1-0.4 m (at most + 1 m,
        no wall between: the robot's aisle) so that the two pass;
      * ``overtaking``: the same, from behind and in the robot's direction, faster than ``u``
        by at least 0.2 m/s;
      * ``passing``: through a point 0.3-1.5 m beyond both radii beside the route, along it;

      before and after that core, shortest graph routes that keep out of the robot's corridor
      (both radii + 0.05 m for head-on and overtaking, + 0.2 m otherwise, to 2 cm; the whole
      route but a crossing's core is checked, sampled every 5 cm): one from an origin
      behind the core's start, and on to an end 1.5-8 m beyond its last point, ahead. Routes
      are string-pulled (the disc keeps 5 cm from walls), no segment shorter than 0.5 m where
      a shortcut allows, and checked with :func:`jaxnav.sim.scenario.route_overlap`;
    - timing: the agent is at the meeting at ``t*``, when the robot gets there nominally. It
      appears at its origin at ``t* - lead`` (lead drawn by origin, within ``lead_s``) where
      that is out of the robot's sight from every plausible position then (on the route at the
      nominal progress ``s``, ``s +- delta/2`` and ``s +- delta``, ``delta = 0.5 m + 5 %``; a
      sample of the segment in a blocked cell), or at a map entry (next to a free cell on the
      map's edge: only maps without walls have them); or (one in four where both are possible)
      it is on the floor at t = 0 that far along its route, then out of sight of the start or
      at least 6 m from it, and never within both radii + 0.3 m of it;
    - ``at_end``: ``"stay"`` with probability ``stay_share`` where the end is at least both
      radii + 0.5 m off the route, else ``"vanish"``;
    - solvability: an agent is kept only if the scenario with it and the agents before it
      passes :func:`solvable` along the route (no non-reactive route sweeps the start disc or
      the goal disc once the robot could be there, and :func:`route_witness` with
      ``solve_margin`` finds a way); otherwise its placement is retried (the agent keeps its
      type, radius, speed and reactivity: three times in its stretch, three anywhere, then
      once with each other encounter). An agent that cannot be placed redraws the scenario's
      traffic, with the same count for the first half of ``redraws`` and one agent fewer per
      redraw after that (not below the low end of ``n_agents``); after ``redraws`` draws,
      :class:`jaxnav.errors.PlanningError` names the scenario and seed;
    - ``time_limit = ceil(time_base_s + time_factor * L / mean(nominal_speed))`` for route
      length ``L``; the ``robot`` table holds the robot options that differ from the defaults.

    Args:
        count, seed: scenario ``i`` depends on ``(seed, i)`` and the options only.
        n_agents: inclusive range of agents per scenario.
        person_share: probability that an agent is a person (else a vehicle).
        person_radius, person_speed, vehicle_radius, vehicle_speed: ranges, m and m/s.
        person_reactive, vehicle_reactive: share of reactive agents of each type.
        yield_gap: range (m) of reactive agents' ``yield_gap``.
        encounters: the encounter kinds to draw from (:data:`ENCOUNTERS`).
        nominal_speed: range (m/s) of the robot speed the meetings are timed for.
        lead_s: range (s) between an agent's appearance and the meeting.
        stay_share: probability of ``at_end = "stay"`` where allowed.
        robot_radius, v_max, a_max, omega_max: the robot (m, m/s, m/s^2, rad/s).
        clearance_margin, min_distance_m, max_tries: start/goal choice, as for ``warehouse``.
        time_base_s, time_factor: the time limit formula.
        goal_tolerance: m, written into the scenarios when given.
        solve_margin: m beyond both radii that the witness keeps from every agent.
        agent_gap: m; when given, each agent keeps this far from the agents placed before it
            along their nominal tracks (as if none held). Off by default: agents do not
            interact with one another (nor does the simulator make them), and timing them all
            to the robot makes a fair share of pairs cross (about one in five); keeping them
            apart roughly halves the generator's speed and thins the crowded draws.
        redraws: traffic draws per scenario before giving up.
        with_labels: also return a :class:`TrafficLabels` per scenario: ``(scenarios,
            labels)``.
        map_params: :func:`jaxnav.maps.warehouse` options (``size_m``, ``resolution``,
            ``aisle_width_m``, ...).

    Raises:
        ConfigError: a bad option (the field names it).
        PlanningError: no solvable traffic for a scenario in ``redraws`` draws.
    """
    from jaxnav import maps
    if isinstance(count, bool) or not isinstance(count, int) or count < 0:
        raise ConfigError(f"must be a non-negative integer, got {count!r}", field="count")
    known = set(inspect.signature(maps.warehouse).parameters) - {"seed"}
    for k in map_params:
        if k not in known:
            mine = [p for p in inspect.signature(traffic_scenarios).parameters
                    if p not in ("count", "seed", "map_params")]
            raise ConfigError(f"unknown option of the traffic generator (known: "
                              f"{', '.join(sorted(set(mine) | known))})", field=k)
    v_max = _number(v_max, "v_max")
    opts = _Options(
        n_agents=count_pair_option(n_agents, "n_agents"),
        person_share=_fraction(person_share, "person_share"),
        radius={"person": pair_option(person_radius, "person_radius"),
                "vehicle": pair_option(vehicle_radius, "vehicle_radius")},
        speed={"person": pair_option(person_speed, "person_speed"),
               "vehicle": pair_option(vehicle_speed, "vehicle_speed")},
        reactive={"person": _fraction(person_reactive, "person_reactive"),
                  "vehicle": _fraction(vehicle_reactive, "vehicle_reactive")},
        yield_gap=pair_option(yield_gap, "yield_gap", positive=False),
        encounters=_encounters(encounters),
        nominal_speed=pair_option(nominal_speed, "nominal_speed"),
        lead_s=pair_option(lead_s, "lead_s"),
        stay_share=_fraction(stay_share, "stay_share"),
        solve_margin=_number(solve_margin, "solve_margin", strict=False),
        agent_gap=_number(agent_gap, "agent_gap", strict=False, allow_none=True))
    if opts.yield_gap[0] < 0:
        raise ConfigError(f"must be >= 0, got {yield_gap!r}", field="yield_gap")
    if opts.nominal_speed[1] > v_max:
        raise ConfigError(f"must not exceed v_max ({v_max:g} m/s), got {nominal_speed!r}",
                          field="nominal_speed")
    rr = _number(robot_radius, "robot_radius")
    a_max = _number(a_max, "a_max")
    omega_max = _number(omega_max, "omega_max")
    clearance_margin = _number(clearance_margin, "clearance_margin", strict=False)
    min_distance_m = _number(min_distance_m, "min_distance_m", strict=False, allow_none=True)
    time_base_s = _number(time_base_s, "time_base_s", strict=False)
    time_factor = _number(time_factor, "time_factor", strict=False)
    goal_tolerance = _number(goal_tolerance, "goal_tolerance", allow_none=True)
    redraws = _int(redraws, "redraws", 1)
    max_tries = _int(max_tries, "max_tries", 1)
    robot = {k: val for k, val, default in (("radius", rr, DEFAULT_ROBOT_RADIUS),
                                             ("v_max", v_max, V_MAX), ("a_max", a_max, A_MAX),
                                             ("omega_max", omega_max, OMEGA_MAX))
             if val != default}
    radii = [*opts.radius["person"], *opts.radius["vehicle"]]
    out, labels = [], []
    for i in range(count):
        grid = maps.warehouse(np.random.SeedSequence(seed, spawn_key=(i, 0)), **map_params)
        rng_start = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(i, 1)))
        start, goal, route, theta = start_goal_route(
            grid, rng_start, robot_radius=rr, clearance_margin=clearance_margin,
            min_distance_m=min_distance_m, max_tries=max_tries,
            what=f"traffic map {i} of seed {seed}")
        lat = _lattice(grid, min(radii) + WALL_MARGIN, max(radii) + WALL_MARGIN + 0.01)
        setup = _make_setup(grid, route, start, rr, lat)
        length = float(setup.cum[-1])
        limit = max(1.0, float(math.ceil(time_base_s + time_factor * length
                                         / np.mean(opts.nominal_speed))))
        base = Scenario(grid=grid, start=(float(start[0]), float(start[1]), theta),
                        goal=(float(goal[0]), float(goal[1])), time_limit=limit, robot=robot,
                        goal_tolerance=goal_tolerance, name=f"traffic-s{seed}-{i:05d}")
        # The agent count is the scenario's; each redraw draws the rest of the traffic anew.
        lo, hi = opts.n_agents
        n = int(np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(i, 2))).integers(
            lo, hi + 1))
        for attempt in range(redraws):
            rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(i, 3, attempt)))
            fewer = max(0, attempt + 1 - redraws // 2)  # the second half asks for fewer agents
            got = _traffic(setup, base, rng, opts, max(lo, n - fewer), a_max)
            if got is not None:
                break
        else:
            raise PlanningError(f"no solvable traffic found for scenario {i} of seed {seed} in "
                                f"{redraws} draws", field="seed")
        scn, agents, meetings, u, arrival = got
        out.append(scn)
        labels.append(TrafficLabels(float(u), route, agents, meetings, arrival))
    return (out, labels) if with_labels else out


def _traffic(setup: _Setup, base: Scenario, rng, opts: _Options, n: int, a_max: float):
    """One draw of ``n`` agents, each checked as it is added; None when one cannot be placed."""
    u = float(rng.uniform(*opts.nominal_speed))
    length = float(setup.cum[-1])
    whole = (max(1.0, 0.1 * length), min(length - 1.0, 0.9 * length))
    edges = np.linspace(0.1, 0.9, n + 1) * length
    specs, what, meetings, tracks = [], [], [], []
    times = np.arange(int(math.floor(base.time_limit / DT + 1e-9)) + 1) * DT
    arrival = route_witness(base, setup.route, margin=opts.solve_margin)
    if arrival is None:
        return None
    for j in range(n):
        agent = _draw_agent(rng, opts)
        first = opts.encounters[int(rng.integers(len(opts.encounters)))]
        others = [str(e) for e in rng.permutation(opts.encounters) if e != first]
        stratum = (max(whole[0], edges[j] - 1.0), min(whole[1], edges[j + 1] + 1.0))
        plan = [(first, stratum)] * 3 + [(first, whole)] * 3 + [(e, whole) for e in others]
        placed = None
        for encounter, window in plan:
            this = agent
            if encounter == "overtaking" and agent["speed"] < u + 0.2:
                s_lo, s_hi = opts.speed[agent["type"]]
                if max(s_lo, u + 0.2) > s_hi:
                    continue
                this = {**agent, "speed": round(float(rng.uniform(max(s_lo, u + 0.2), s_hi)),
                                                3)}
            got = _place(setup, rng, opts, this, encounter, window, u, a_max,
                         list(zip(tracks, (o.radius for o in specs))), times)
            if got is None:
                continue
            spec, meeting, track = got
            trial = base.with_(obstacles=(*specs, spec))
            if not _static_checks(trial, setup.route, opts.solve_margin):
                continue
            got = route_witness(trial, setup.route, margin=opts.solve_margin)
            if got is not None:
                placed = (spec, (agent["type"], encounter), meeting, got, track)
                break
        if placed is None:
            return None
        specs.append(placed[0])
        what.append(placed[1])
        meetings.append(placed[2])
        arrival = placed[3]
        tracks.append(placed[4])
    return base.with_(obstacles=tuple(specs)), tuple(what), tuple(meetings), u, arrival
