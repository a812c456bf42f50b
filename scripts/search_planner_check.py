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
Not part of the library: a CPU NumPy loop, about 2-5 s per episode.

    python scripts/search_planner_check.py "out/navigation/scenarios/*.json" --workers 2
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


def run_episode(path: str, horizon_s: float, beam: int, macro: int, obstacle_margin: float,
                growth: float, sensor_range: float, v_cap: float, oracle: str = "",
                mean_s: float = 0.0, predict: str = "momentary", noise: tuple = (0.0, 0.0),
                seed: int = 0) -> dict:
    from jaxnav.reproduce.solvability import apply_controls, beam_search, disc_gap, search_world
    from jaxnav.sim.scenario import load_scenario
    from jaxnav.verify import verify_episode

    scn = load_scenario(path)
    world = search_world(scn)
    if v_cap > 0:  # the search plans at most this fast (the robot's own limit stays)
        world = dataclasses.replace(world, limits={**world.limits,
                                                   "v_max": min(v_cap, world.limits["v_max"])})
    dt, r = world.dt, world.radius
    n_steps = int(math.ceil(scn.time_limit / dt - 1e-6))
    h_steps = int(round(horizon_s / dt))
    rng = np.random.default_rng(seed)
    state = (*scn.start, 0.0, 0.0)
    rows = [[0.0, *state]]
    k, reason = 0, "timeout"
    eps = 1e-4

    def velocity(o, t):  # the analytic derivative of the motion law (the DWA's sensing)
        return (o.position_at(t + eps) - o.position_at(t - eps)) / (2 * eps)

    def in_range(o, t, xy):  # present and its disc within the sensor range (the DWA's rule)
        return t >= o.appear_at and np.hypot(*(o.position_at(t) - xy)) - o.radius \
            <= sensor_range

    noise_rng = np.random.default_rng([seed, 1])
    seen = [[] for _ in scn.obstacles]  # per obstacle: (t, x, y, vx, vy) at each period in range

    def sense(t, xy):
        for i, o in enumerate(scn.obstacles):
            if in_range(o, t, xy):
                c, u = o.position_at(t), velocity(o, t)
                if noise[0] > 0 or noise[1] > 0:  # the tracker's errors (default: exact)
                    c = c + noise_rng.normal(0.0, noise[0], 2)
                    u = u + noise_rng.normal(0.0, noise[1], 2)
                seen[i].append((t, *c, *u))

    sense(0.0, np.array(state[:2]))

    while k < n_steps:
        t = k * dt
        xy = np.array(state[:2])
        sensed = []
        for i, o in enumerate(scn.obstacles):
            if not in_range(o, t, xy):
                continue
            if predict == "fit":
                sensed.append((fit_motion(np.array(seen[i]), t, noise=noise), None, o.radius))
                continue
            last = np.array(seen[i][-1])  # sensed at this period (with its noise)
            c = last[1:3]
            sensed.append((c, last[3:5], o.radius))
            if mean_s > 0:  # a second hypothesis: the mean velocity seen over mean_s
                track = np.array(seen[i])
                past = track[track[:, 0] >= t - mean_s - 1e-9][0]  # as sensed then
                if t - past[0] > 0.5:
                    sensed.append((c, (c - past[1:3]) / (t - past[0]), o.radius))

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

        if oracle == "all":  # every obstacle's true future, sensed or not (an upper bound)
            predicted_gap = world.true_obstacle_gap
        elif oracle == "sensed":  # the true future of what is in sensor range now

            def predicted_gap(ax, ay, tt, t=t, xy=xy):
                gap = np.full(ax.shape, np.inf)
                for o in scn.obstacles:
                    if in_range(o, t, xy):
                        c = np.array([o.position_at(x) for x in tt])
                        d = np.hypot(ax - c[:, 0:1], ay - c[:, 1:2]) - o.radius - r
                        gap = np.minimum(gap, d - obstacle_margin)
                return gap
        status, picks, last = beam_search(world, state, k, min(k + h_steps, n_steps),
                                          predicted_gap, beam=beam, macro=macro, rng=rng)
        if not picks:  # nothing survives even one step: the choice that keeps the most room
            picks, last = [_evasive(world, state, k, macro, predicted_gap)], macro
        first = apply_controls(world, state, picks[:1], macro,
                               last if len(picks) == 1 else macro, n_steps - k)
        for x, y, th, v, w in first:
            k += 1
            tk = k * dt
            state = (x, y, th, v, w)
            rows.append([tk, *state])
            sense(tk, np.array((x, y)))
            if disc_gap(scn, (x, y), tk) < 0:
                reason = "collision"
                break
            if math.hypot(x - scn.goal[0], y - scn.goal[1]) <= world.tolerance:
                reason = "goal"
                break
        if reason != "timeout":
            break
    result = {"scenario": scn.label, "success": reason == "goal",
              "collision": reason == "collision", "reason": reason,
              "goal_tolerance": world.tolerance, "travel_time": k * dt, "trajectory": rows}
    if reason == "goal":
        result["verified"] = verify_episode(path, result).ok
    return result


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
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--out", help="write the results (JSON lines) here")
    a = ap.parse_args(argv)
    files = [f for p in a.scenarios for f in (sorted(glob.glob(p)) or [p])]
    t0 = time.perf_counter()
    args = (a.horizon, a.beam, a.macro, a.obstacle_margin, a.growth, a.sensor_range, a.v_cap,
            a.oracle, a.mean_velocity, a.predict, tuple(a.sensor_noise))
    with ProcessPoolExecutor(a.workers) as pool:
        results = list(pool.map(run_episode, files, *([x] * len(files) for x in args)))
    n = len(results)
    c = Counter(r["reason"] for r in results)
    print(json.dumps({"episodes": n, **{k: c[k] / n for k in ("goal", "collision", "timeout")},
                      "verified_successes": sum(r.get("verified", False) for r in results),
                      "settings": vars(a) | {"scenarios": len(files)},
                      "wall_s": round(time.perf_counter() - t0, 1)}))
    if a.out:
        with open(a.out, "w") as fh:
            fh.writelines(json.dumps(r) + "\n" for r in results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
