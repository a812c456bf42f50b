"""Experiment: a search-based local planner with the DWA's own knowledge of the obstacles.

The unicycle witnesses (``jaxnav.reproduce.solvability``) show that every generated navigation
scenario can be solved by the paper's robot when the obstacles' future is known. This script
asks the next question: with only what the DWA knows -- obstacles within the 5 m sensor range,
predicted at their momentary velocity -- does searching over control sequences (the witnesses'
beam search, receding horizon) do better than the DWA's single constant-control rollouts?

Every ``macro`` periods the robot runs :func:`~jaxnav.reproduce.solvability.beam_search` over
``--horizon`` seconds against the predicted obstacles (grown by ``--obstacle-margin`` plus
``--growth`` x the prediction time), and drives the first choice of the best branch (nearest the
goal by geodesic cost-to-go among those that reach the horizon or the goal; if none survive,
the longest-lived). ``--predict fit`` replaces the momentary velocity by a motion law fitted
to each sensed obstacle's track (:func:`fit_motion`: straight, or straight plus a sinusoidal
sway); ``--sensor-noise`` gives the tracks Gaussian errors (the simulator senses exactly, and an
exact track identifies a weave from half a second of it). Collisions and the goal are judged
by the true motion at every control time (the simulator's rules, exact static distance);
successes are rechecked by ``jaxnav verify``.

Route agents (the traffic family) move as the simulator moves them
(:class:`TrueObstacles`): each walks its polyline from ``appear_at``, a reactive one holding for
a control step when the robot, at the start of that step, is close ahead of it -- the rule
replayed against the robot's actual trajectory. The robot senses a route agent only in line of
sight (``jaxnav.sim.sensing.line_of_sight_numpy``; the older kinds, which may cross walls, by
range alone, as before), and predicts it at its momentary position and velocity (zero when it
held over the last step). The collision judge uses the true motion (holds included) at every
control time and at ``--judge-substeps`` points between (the robot along its arc, the agents
along their routes; the simulator sweeps each step); ``collision_at_fault`` is the result format's (the
map always; an obstacle when the robot moved faster than 0.05 m/s at the start of the step).
``--oracle all`` plans with every obstacle's true future as if it held no further (an upper
bound; holds along a branch are not replayed). Every result, with its ``obstacles`` rows and
``collision_at_fault``, is checked by :func:`jaxnav.verify.verify_episode` (``verified``).
Not part of the library: a CPU NumPy loop, about 2-5 s per episode.

    python experiments/search_planner_check.py "out/navigation/scenarios/*.json" --workers 2
"""

from __future__ import annotations

import argparse
import dataclasses
import glob
import json
import math
import sys
import time
from collections import Counter
from concurrent.futures import ProcessPoolExecutor

import numpy as np


class TrueObstacles:
    """The obstacles' true motion as the simulator moves them (float64, one episode).

    Linear, sinusoidal and static obstacles follow :meth:`ObstacleSpec.position_at` and are
    present from ``appear_at`` on (compared in float32, as the simulator's clock). A route agent
    is ``speed (t - appear_at - held dt)`` along its polyline (``held``: control steps it has
    held so far); it is present from ``appear_at`` (less 0.1 ms) and, with ``at_end="vanish"``,
    until that arc length reaches its end (less 0.1 mm) -- the tolerances of
    :func:`jaxnav.sim.obstacles.obstacles_present`. A reactive one holds for the step starting
    at ``t`` iff the robot centre then is within ``radius + robot radius + yield_gap`` of it and
    ahead of it along its segment (:meth:`step`, the yield rule). Its velocity is ``speed``
    along its segment while it walks, zero when it held over the last step, before it appears
    and at its end (:func:`jaxnav.sim.obstacles.obstacle_velocities`).
    """

    PRESENCE_TOL_S, END_TOL_M = 1e-4, 1e-4

    def __init__(self, scn, dt: float):
        from jaxnav.verify import _Route
        self.specs, self.dt, self.robot_radius = list(scn.obstacles), float(dt), scn.robot_radius
        self.route = [_Route(np.asarray(o.waypoints, float)) if o.kind == "route" else None
                      for o in self.specs]
        n = len(self.specs)
        self.held = np.zeros(n, np.int64)  # control steps held so far (route agents)
        self.moving = np.ones(n, bool)  # advanced over the last step

    def arc(self, i: int, t: float, extra_held: int = 0) -> float:
        o = self.specs[i]
        return o.speed * (t - o.appear_at - (self.held[i] + extra_held) * self.dt)

    def _route_present(self, i: int, t: float, s: float) -> bool:
        o = self.specs[i]
        return t >= o.appear_at - self.PRESENCE_TOL_S and not (
            o.at_end == "vanish" and s >= self.route[i].length - self.END_TOL_M)

    def present(self, i: int, t: float) -> bool:
        if self.route[i] is None:
            return bool(np.float32(t) >= np.float32(self.specs[i].appear_at))
        return self._route_present(i, t, self.arc(i, t))

    def position(self, i: int, t: float) -> np.ndarray:
        if self.route[i] is None:
            return self.specs[i].position_at(t)
        return np.array(self.route[i].point(self.arc(i, t)))

    def velocity(self, i: int, t: float, eps: float = 1e-4) -> np.ndarray:
        o, route = self.specs[i], self.route[i]
        if route is None:  # the analytic derivative of the motion law (the DWA's sensing)
            return (o.position_at(t + eps) - o.position_at(t - eps)) / (2 * eps)
        s = self.arc(i, t)
        if not (0.0 <= s < route.length and self.moving[i]):
            return np.zeros(2)
        return o.speed * np.array(route.direction(s))

    def holds(self, t: float, robot_xy) -> np.ndarray:
        """``(K,)`` bool: the agents that hold over the step starting at ``t`` (robot centre
        ``robot_xy`` then)."""
        out = np.zeros(len(self.specs), bool)
        for i, (o, route) in enumerate(zip(self.specs, self.route)):
            if route is None or not o.reactive or not self.present(i, t):
                continue
            s = self.arc(i, t)
            p = route.point(s)
            rx, ry = robot_xy[0] - p[0], robot_xy[1] - p[1]
            ux, uy = route.direction(s)
            reach = o.radius + self.robot_radius + o.yield_gap
            out[i] = math.hypot(rx, ry) < reach and rx * ux + ry * uy > 0
        return out

    def step(self, t: float, robot_xy) -> np.ndarray:
        """Advance the agents over the step starting at ``t``; returns who held."""
        hold = self.holds(t, robot_xy)
        self.held += hold
        self.moving = ~hold
        return hold

    def during(self, i: int, t: float, taus, hold: bool):
        """Positions ``(len(taus), 2)`` and presence ``(len(taus),)`` at ``t + taus`` within the
        step from ``t`` (the state before it; ``hold``: it holds over that step)."""
        taus = np.asarray(taus, float)
        if self.route[i] is None:
            pos = np.array([self.specs[i].position_at(t + u) for u in taus])
            return pos, np.float32(t + taus) >= np.float32(self.specs[i].appear_at)
        s = self.arc(i, t) + (0.0 if hold else self.specs[i].speed) * taus
        pos = self.route[i].points(s)
        if hold:  # it stays as it was at the start of the step
            return pos, np.full(len(taus), self.present(i, t))
        return pos, np.array([self._route_present(i, t + u, x) for u, x in zip(taus, s)])

    def future(self, i: int, t: float, tt) -> tuple[np.ndarray, np.ndarray]:
        """The true future from ``t`` at times ``tt`` ``(T,)``, if it holds no further:
        positions ``(T, 2)`` and presence ``(T,)``."""
        tt = np.asarray(tt, float)
        o = self.specs[i]
        if self.route[i] is None:
            return (np.array([o.position_at(x) for x in tt]), tt >= o.appear_at - 1e-3)
        s = np.array([self.arc(i, x) for x in tt])
        return self.route[i].points(s), np.array([self._route_present(i, x, y)
                                                  for x, y in zip(tt, s)])


def run_episode(path: str, horizon_s: float, beam: int, macro: int, obstacle_margin: float,
                growth: float, sensor_range: float, v_cap: float, oracle: str = "",
                mean_s: float = 0.0, predict: str = "momentary", noise: tuple = (0.0, 0.0),
                seed: int = 0, judge_substeps: int = 4) -> dict:
    from jaxnav.reproduce.solvability import apply_controls, beam_search, search_world
    from jaxnav.sim.clearance import static_distance_numpy
    from jaxnav.sim.scenario import load_scenario
    from jaxnav.sim.sensing import line_of_sight_numpy
    from jaxnav.verify import verify_episode

    wall0 = time.perf_counter()
    scn = load_scenario(path)
    world = search_world(scn)
    if v_cap > 0:  # the search plans at most this fast (the robot's own limit stays)
        world = dataclasses.replace(world, limits={**world.limits,
                                                   "v_max": min(v_cap, world.limits["v_max"])})
    dt, r = world.dt, world.radius
    occ, res = scn.grid.occupancy, scn.grid.resolution
    n_steps = int(math.ceil(scn.time_limit / dt - 1e-6))
    h_steps = int(round(horizon_s / dt))
    rng = np.random.default_rng(seed)
    state = (*scn.start, 0.0, 0.0)
    rows = [[0.0, *state]]
    truth = TrueObstacles(scn, dt)
    n_obs = len(truth.specs)
    k, reason = 0, "timeout"

    def obstacle_row(t):
        return [truth.position(i, t).tolist() if truth.present(i, t) else None
                for i in range(n_obs)]

    obstacle_rows = [obstacle_row(0.0)]

    def in_view(i, t, xy):  # present, disc within range, and (route agents) in line of sight
        if not truth.present(i, t):
            return False
        c = truth.position(i, t)
        if np.hypot(*(c - xy)) - truth.specs[i].radius > sensor_range:
            return False
        return truth.route[i] is None or line_of_sight_numpy(occ, res, xy, c)

    noise_rng = np.random.default_rng([seed, 1])
    seen = [[] for _ in range(n_obs)]  # per obstacle: (t, x, y, vx, vy) at each period in view
    visible = []  # the obstacles in view at the last sensing
    first_seen = [None] * n_obs  # t it came in view (this time: reset when lost)

    def sense(t, xy):
        visible.clear()
        for i in range(n_obs):
            if in_view(i, t, xy):
                c, u = truth.position(i, t), truth.velocity(i, t)
                if noise[0] > 0 or noise[1] > 0:  # the tracker's errors (default: exact)
                    c = c + noise_rng.normal(0.0, noise[0], 2)
                    u = u + noise_rng.normal(0.0, noise[1], 2)
                seen[i].append((t, *c, *u))
                visible.append(i)
                if first_seen[i] is None:
                    first_seen[i] = t
            else:
                first_seen[i] = None

    sense(0.0, np.array(state[:2]))
    min_gap, dead, contact, searches = math.inf, 0, None, []
    holds = np.zeros(n_obs, np.int64)  # steps each agent held (for the report)
    taus = np.append(np.arange(1, judge_substeps + 1) / (judge_substeps + 1), 1.0) * dt

    while k < n_steps:
        t = k * dt
        sensed = []
        for i in visible:
            rad = truth.specs[i].radius
            if predict == "fit":
                sensed.append((fit_motion(np.array(seen[i]), t, noise=noise), None, rad))
                continue
            last = np.array(seen[i][-1])  # sensed at this period (with its noise)
            c = last[1:3]
            sensed.append((c, last[3:5], rad))
            if mean_s > 0:  # a second hypothesis: the mean velocity seen over mean_s
                track = np.array(seen[i])
                past = track[track[:, 0] >= t - mean_s - 1e-9][0]  # as sensed then
                if t - past[0] > 0.5:
                    sensed.append((c, (c - past[1:3]) / (t - past[0]), rad))

        def predicted_gap(ax, ay, tt, t=t, sensed=sensed):
            gap = np.full(ax.shape, np.inf)
            for c, v, rad in sensed:
                lead = (tt - t)[:, None]
                if v is None:  # a fitted motion law: c(tt) -> positions (T, 2)
                    q = c(tt)
                    d = np.hypot(ax - q[:, 0:1], ay - q[:, 1:2])
                else:
                    d = np.hypot(ax - (c[0] + v[0] * lead), ay - (c[1] + v[1] * lead))
                gap = np.minimum(gap, d - rad - r - obstacle_margin - growth * lead)
            return gap

        if oracle:  # the true future (holding no further) of every obstacle, or of those in
            # view now: upper bounds
            which = list(range(n_obs)) if oracle == "all" else list(visible)
            margin = 0.0 if oracle == "all" else obstacle_margin

            def predicted_gap(ax, ay, tt, t=t, which=which, margin=margin):
                gap = np.full(ax.shape, np.inf)
                for i in which:
                    c, there = truth.future(i, t, tt)
                    d = np.hypot(ax - c[:, 0:1], ay - c[:, 1:2]) - truth.specs[i].radius - r
                    gap = np.where(there[:, None], np.minimum(gap, d - margin), gap)
                return gap
        status, picks, last = beam_search(world, state, k, min(k + h_steps, n_steps),
                                          predicted_gap, beam=beam, macro=macro, rng=rng)
        searches = searches[-2:] + [status]  # the last few (for a contact's report)
        if not picks:  # nothing survives even one step: the choice that keeps the most room
            dead += 1
            picks, last = [_evasive(world, state, k, macro, predicted_gap)], macro
        first = apply_controls(world, state, picks[:1], macro,
                               last if len(picks) == 1 else macro, n_steps - k)
        for x, y, th, v, w in first:
            tk = k * dt
            x0, y0, th0, v0, _ = state
            # The agents decide with the robot where it is at the start of the step.
            hold = truth.holds(tk, (x0, y0))
            # The robot along its arc within the step (the row's control), at ``taus``.
            phi = w * taus
            chord = v * taus * np.sinc(phi / (2 * np.pi))
            rx, ry = x0 + chord * np.cos(th0 + 0.5 * phi), y0 + chord * np.sin(th0 + 0.5 * phi)
            obst, hit = math.inf, None
            for i in range(n_obs):
                c, there = truth.during(i, tk, taus, bool(hold[i]))
                d = np.where(there, np.hypot(rx - c[:, 0], ry - c[:, 1]), np.inf) \
                    - truth.specs[i].radius - r
                j = int(np.argmin(d))
                if d[j] < obst:
                    obst, hit = float(d[j]), (i, j)
            truth.held += hold
            truth.moving = ~hold
            holds += hold
            k += 1
            tk = k * dt
            state = (x, y, th, v, w)
            rows.append([tk, *state])
            obstacle_rows.append(obstacle_row(tk))
            static = static_distance_numpy(occ, res, (x, y)) - r
            min_gap = min(min_gap, static, obst)
            if min(static, obst) < 0:
                reason = "collision"
                contact = _contact(truth, hit, static, obst, tk, state, v0, x0, y0, th0,
                                   first_seen, len(taus))
                contact["at_fault"] = bool(static < 0 or abs(v0) > AT_FAULT_SPEED)
                contact["last_searches"] = searches  # "dead": no branch kept its clearance
                break
            sense(tk, np.array((x, y)))
            if math.hypot(x - scn.goal[0], y - scn.goal[1]) <= world.tolerance:
                reason = "goal"
                break
        if reason != "timeout":
            break
    tr = np.array(rows)
    result = {"scenario": scn.label, "planner": "search", "success": reason == "goal",
              "collision": reason == "collision", "reason": reason,
              "collision_at_fault": bool(contact and contact["at_fault"]),
              "goal_tolerance": world.tolerance, "travel_time": k * dt,
              "path_length": float(np.hypot(*np.diff(tr[:, 1:3], axis=0).T).sum()),
              "min_clearance": None, "trajectory": rows, "obstacles": obstacle_rows,
              "dead_searches": dead, "held_steps": holds.tolist()}
    if contact:
        result["contact"] = contact
    if reason == "timeout":
        result["timeout"] = _timeout_report(world, truth, tr, dt)
    check = verify_episode(path, result)
    result["verified"] = check.ok
    if not check.ok:
        result["verify_problems"] = check.problems[:5]
    result["wall_s"] = round(time.perf_counter() - wall0, 2)
    return result


#: m/s: a collision counts as the robot's fault when it was moving faster than this at the
#: start of the step of first contact (the result format; a wall contact always counts).
AT_FAULT_SPEED = 0.05


def _contact(truth, hit, static, obst, t, state, v0, x0, y0, th0, first_seen, n_taus) -> dict:
    """What the robot touched at the step ending at ``t``: the map, or which obstacle (its
    kind, radius, reactive, held over the step, speed), the robot's speed at the start of the
    step, whether the contact was between the rows, how long the obstacle had been in view,
    and who ran into whom (the robot's heading towards the agent; the robot ahead of the agent
    along its segment)."""
    out = {"t": round(t, 3), "with": "map" if static <= obst else "obstacle",
           "robot_v_start": round(float(v0), 3), "robot_v_end": round(float(state[3]), 3)}
    if out["with"] == "map":
        return out
    i, j = hit
    o = truth.specs[i]
    c = truth.position(i, t)
    rel = c - np.array([x0, y0])
    dist = float(np.hypot(*rel))
    heading = np.array([math.cos(th0), math.sin(th0)])
    out.update(obstacle=i, kind=o.kind, radius=o.radius, reactive=bool(o.reactive),
               agent_speed=o.speed if o.kind == "route" else float(np.hypot(*o.velocity)),
               agent_moving=bool(truth.moving[i]), between_rows=j < n_taus - 1,
               in_view_for_s=None if first_seen[i] is None else round(t - first_seen[i], 2),
               robot_towards_agent=round(float(heading @ rel) / max(dist, 1e-9), 2))
    if truth.route[i] is not None:
        ux, uy = truth.route[i].direction(truth.arc(i, t))
        out["robot_ahead_of_agent"] = bool(-(rel[0] * ux + rel[1] * uy) > 0)
        out["appear_at"] = o.appear_at
    return out


def _timeout_report(world, truth, tr, dt) -> dict:
    """Why an episode ran out of time: where it ended (goal distance, geodesic cost-to-go),
    how long it stood still (|v| < 0.05 m/s) overall and over the last 20 s, when it last came
    0.5 m nearer the goal, and the agents holding for it at the end."""
    hh, ww = world.cost.shape
    cost = world.cost[np.clip((tr[:, 2] / world.h).astype(np.int64), 0, hh - 1),
                      np.clip((tr[:, 1] / world.h).astype(np.int64), 0, ww - 1)]
    best, last_progress = np.inf, 0.0
    for t, c in zip(tr[:, 0], cost):
        if c < best - 0.5:
            best, last_progress = c, t
    still = np.abs(tr[:, 4]) < 0.05
    tail = tr[:, 0] >= tr[-1, 0] - 20.0
    xy = tr[-1, 1:3]
    near = []
    for i in range(len(truth.specs)):
        if truth.present(i, tr[-1, 0]):
            d = float(np.hypot(*(truth.position(i, tr[-1, 0]) - xy))) - truth.specs[i].radius
            if d < 2.0:
                near.append({"obstacle": i, "gap": round(d - world.radius, 2),
                             "holding": bool(not truth.moving[i]),
                             "reactive": bool(truth.specs[i].reactive)})
    return {"goal_distance": round(float(np.hypot(*(xy - world.goal))), 2),
            "cost_to_go": round(float(cost[-1]), 2), "still_s": round(float(still.sum()) * dt, 1),
            "still_last_20s": round(float(still[tail].mean()), 2),
            "last_progress_t": round(last_progress, 1), "agents_near_end": near}


#: Candidate weave periods (s) for :func:`fit_motion`: log-spaced, then refined.
PERIODS = np.geomspace(2.0, 40.0, 60)


def _fit_at(omega, tc, pos, vel, w_vel):
    """Least-squares fit of ``c + v t + a sin(omega t) + b cos(omega t)`` (per coordinate)
    to positions and velocities; returns (coefficients (4, 2), residual)."""
    s, c = np.sin(omega * tc), np.cos(omega * tc)
    one, zero = np.ones_like(tc), np.zeros_like(tc)
    a = np.concatenate([np.stack([one, tc, s, c], 1),
                        w_vel * np.stack([zero, one, omega * c, -omega * s], 1)])
    y = np.concatenate([pos, w_vel * vel])
    coef, *_ = np.linalg.lstsq(a, y, rcond=None)
    return coef, float(((a @ coef - y) ** 2).sum())


def fit_motion(hist: np.ndarray, t_now: float, min_span: float = 0.5, max_amp: float = 1.5,
               noise: tuple = (0.0, 0.0)):
    """A motion law for an obstacle from its sensed track ``hist`` (rows t, x, y, vx, vy, the
    last at ``t_now``): constant velocity plus a sinusoidal sway of one period fitted by least
    squares to the whole track (the paper's sinusoidal obstacles), or else the momentary
    position and velocity (the last row: the paper's linear obstacles, and the fall-back when
    the track is shorter than ``min_span`` seconds, the sway does not explain the track much
    better than a straight line, or its amplitude exceeds ``max_amp`` m).
    ``noise`` (m, m/s): the track's error standard deviations; with errors the sway must lower
    the residual by more than 25 position variances (a conservative threshold, not a
    calibrated test: the period is chosen among many).
    Returns ``f(tt) -> (len(tt), 2)`` positions."""
    w_vel = noise[0] / noise[1] if noise[0] > 0 and noise[1] > 0 else 1.0
    t0 = float(t_now)
    tc = hist[:, 0] - t0
    pos, vel = hist[:, 1:3], hist[:, 3:5]
    p_now, v_now = pos[-1], vel[-1]

    def linear(tt):
        return p_now + np.outer(np.asarray(tt) - t0, v_now)

    if tc[0] > -min_span or len(hist) < 6:
        return linear
    _, lin_res = _fit_at(0.0, tc, pos, vel, w_vel)  # sin/cos columns: 0 and 1
    res = [(_fit_at(2 * np.pi / p, tc, pos, vel, w_vel)[1], p) for p in PERIODS]
    k = int(np.argmin([r for r, _ in res]))
    lo, hi = PERIODS[max(k - 1, 0)], PERIODS[min(k + 1, len(PERIODS) - 1)]
    for _ in range(30):  # golden-section refinement of the period
        m1, m2 = hi - 0.618 * (hi - lo), lo + 0.618 * (hi - lo)
        if _fit_at(2 * np.pi / m1, tc, pos, vel, w_vel)[1] < \
                _fit_at(2 * np.pi / m2, tc, pos, vel, w_vel)[1]:
            hi = m2
        else:
            lo = m1
    omega = 2 * np.pi / (0.5 * (lo + hi))
    coef, r = _fit_at(omega, tc, pos, vel, w_vel)
    # the sway a sin + b cos (a, b vectors) reaches the largest singular value of [a b]
    amp = float(np.linalg.svd(coef[2:4], compute_uv=False)[0])
    scale = len(hist) * 1e-8
    significant = lin_res - r > 25.0 * noise[0] ** 2 if noise[0] > 0 else r <= 0.5 * lin_res
    if lin_res <= scale or not significant or amp > max_amp:
        return linear  # straight (or no better explained by a sway)

    def sway(tt):
        u = np.asarray(tt) - t0
        f = np.stack([np.ones_like(u), u, np.sin(omega * u), np.cos(omega * u)], 1)
        return f @ coef

    return sway


def _evasive(world, state, k, macro, predicted_gap) -> int:
    """Of the 9 choices held for ``macro`` periods, the one whose smallest gap (map and
    predicted obstacles) along the way is largest."""
    from jaxnav.reproduce.solvability import CHOICES, apply_controls
    best, pick = -np.inf, 3
    for c in range(len(CHOICES)):
        rows = apply_controls(world, state, [c], macro, macro, macro)
        xy = np.array(rows)[:, :2]
        tt = (k + 1 + np.arange(len(rows))) * world.dt
        gap = np.minimum(world.static_gap(xy[:, 0], xy[:, 1]),
                         predicted_gap(xy[:, 0:1], xy[:, 1:2], tt)[:, 0]).min()
        if gap > best:
            best, pick = gap, c
    return pick


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scenarios", nargs="+")
    ap.add_argument("--horizon", type=float, default=4.0, help="s (default 4)")
    ap.add_argument("--beam", type=int, default=100)
    ap.add_argument("--macro", type=int, default=5, help="periods per choice (default 5)")
    ap.add_argument("--obstacle-margin", type=float, default=0.1, help="m (default 0.1)")
    ap.add_argument("--growth", type=float, default=0.1, help="m/s of prediction (default 0.1)")
    ap.add_argument("--sensor-range", type=float, default=5.0)
    ap.add_argument("--v-cap", type=float, default=0.0, help="m/s the search plans at most "
                    "(default 0: the robot's v_max)")
    ap.add_argument("--oracle", choices=("all", "sensed"), default="",
                    help="plan with the true future of every obstacle (all) or of those in "
                         "sensor range now (sensed) instead of the prediction: upper bounds")
    ap.add_argument("--mean-velocity", type=float, default=0.0, metavar="S",
                    help="also avoid each obstacle as predicted at its mean velocity over the "
                         "last S seconds it was present (default 0: off)")
    ap.add_argument("--predict", choices=("momentary", "fit"), default="momentary",
                    help="sensed obstacles predicted at their momentary velocity, or by a "
                         "motion law (straight, or straight plus a sinusoidal sway) fitted to "
                         "their track since they came in range (default momentary)")
    ap.add_argument("--sensor-noise", type=float, nargs=2, default=(0.0, 0.0),
                    metavar=("POS", "VEL"), help="standard deviation (m, m/s) of Gaussian "
                    "errors on each sensed position and velocity (default 0 0: exact, as the "
                    "simulator senses)")
    ap.add_argument("--judge-substeps", type=int, default=4, metavar="N",
                    help="the collision judge also checks the obstacles at N points between "
                         "control times (default 4; 0: at the control times only)")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--out", help="write the results (JSON lines) here")
    a = ap.parse_args(argv)
    files = [f for p in a.scenarios for f in (sorted(glob.glob(p)) or [p])]
    t0 = time.perf_counter()
    args = (a.horizon, a.beam, a.macro, a.obstacle_margin, a.growth, a.sensor_range, a.v_cap,
            a.oracle, a.mean_velocity, a.predict, tuple(a.sensor_noise), 0, a.judge_substeps)
    with ProcessPoolExecutor(a.workers) as pool:
        results = list(pool.map(run_episode, files, *([x] * len(files) for x in args)))
    n = len(results)
    c = Counter(r["reason"] for r in results)
    print(json.dumps({"episodes": n, **{k: c[k] / n for k in ("goal", "collision", "timeout")},
                      "at_fault": sum(r["collision_at_fault"] for r in results) / n,
                      "verified_successes": sum(r["success"] and r["verified"] for r in results),
                      "verified_all": sum(r["verified"] for r in results),
                      "mean_episode_s": round(float(np.mean([r["wall_s"] for r in results])), 2),
                      "settings": vars(a) | {"scenarios": len(files)},
                      "wall_s": round(time.perf_counter() - t0, 1)}))
    if a.out:
        with open(a.out, "w") as fh:
            fh.writelines(json.dumps(r) + "\n" for r in results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
