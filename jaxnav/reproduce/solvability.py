"""How many navigation scenarios can be solved at all: space-time reachability of an omniscient,
holonomic disc robot.

The navigation target (DESIGN §3, ``jaxnav reproduce --navigation``) asks the improved planner to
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

    from jaxnav.reproduce.solvability import solvability
    print(solvability("scenarios/warehouse-s7-00012.json"))

    python -m jaxnav.reproduce.solvability "out/navigation/scenarios/*.json" \\
        --results out/navigation/results/improved.jsonl --csv solvability.csv
"""

from __future__ import annotations

import argparse
import glob
import json
import math
import sys
from collections import Counter
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path

import numba
import numpy as np

from jaxnav.errors import ConfigError, JaxnavError
from jaxnav.grid import Grid

#: Outcome codes of the reachability kernel (the simulator's ``reason`` names).
GOAL, COLLISION, TIMEOUT = 1, 2, 3
OUTCOMES = {GOAL: "goal", COLLISION: "collision", TIMEOUT: "timeout"}
#: Control period (s) and speed limit (m/s) of the simulator's default configuration.
DEFAULT_DT, DEFAULT_V_MAX, DEFAULT_GOAL_TOLERANCE = 0.1, 1.0, 0.3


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


def _scenario(item):
    from jaxnav.sim.scenario import Scenario, load_scenario
    return item if isinstance(item, Scenario) else load_scenario(item)


def solvability(scenario, *, cell: float = 0.05, dt: float = DEFAULT_DT) -> Solvability:
    """Both reachability bounds of one scenario (a :class:`~jaxnav.sim.Scenario` or a file).

    ``cell`` (m) is rounded so that it divides the map resolution; the robot's speed limit, radius
    and goal tolerance are the scenario's (else the simulator's defaults).
    """
    scn = _scenario(scenario)
    if not (cell > 0 and math.isfinite(cell)):
        raise ConfigError(f"must be a positive number of metres, got {cell!r}", field="cell")
    if not (dt > 0 and math.isfinite(dt)):
        raise ConfigError(f"must be a positive number of seconds, got {dt!r}", field="dt")
    grid: Grid = scn.grid
    s = max(1, round(grid.resolution / cell))
    h = grid.resolution / s
    static = grid.subdivided_distance_field(s)  # outside the map counts as blocked
    hh, ww = static.shape
    r = scn.robot_radius
    v_max = float(scn.robot.get("v_max", DEFAULT_V_MAX))
    tol = scn.goal_tolerance if scn.goal_tolerance is not None else DEFAULT_GOAL_TOLERANCE
    n_steps = int(math.ceil(scn.time_limit / dt - 1e-6))
    obs = scn.obstacles
    p0 = np.array([o.position for o in obs], np.float64).reshape(-1, 2)
    vel = np.array([o.velocity if o.kind != "static" else (0.0, 0.0) for o in obs],
                   np.float64).reshape(-1, 2)
    amp = np.array([o.amplitude if o.kind == "sinusoidal" else 0.0 for o in obs], np.float64)
    period = np.array([o.period if o.kind == "sinusoidal" else 1.0 for o in obs], np.float64)
    speed = np.hypot(vel[:, 0], vel[:, 1])
    normal = np.where(speed[:, None] > 0, np.stack([-vel[:, 1], vel[:, 0]], 1)
                      / np.where(speed > 0, speed, 1.0)[:, None], 0.0).reshape(-1, 2)
    radii = np.array([o.radius for o in obs], np.float64)
    appear = np.array([o.appear_at for o in obs], np.float64)
    xc = (np.arange(ww) + 0.5) * h
    yc = (np.arange(hh) + 0.5) * h
    gx, gy = scn.goal

    def run(optimistic: bool):
        slack = h / math.sqrt(2.0) if optimistic else 0.0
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
    out = {}
    for i, line in enumerate(path.read_text().splitlines(), 1):
        if not line.strip():
            continue
        try:
            row = json.loads(line)
            out[str(row["scenario"])] = str(row["reason"])
        except (ValueError, KeyError, TypeError) as e:
            raise JaxnavError(f"line {i}: not a result with 'scenario' and 'reason' ({e})",
                              file=str(path)) from None
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m jaxnav.reproduce.solvability",
        description="Which scenarios any planner could solve: space-time reachability of an "
                    "omniscient holonomic disc robot (an optimistic bound and a lattice witness).")
    ap.add_argument("scenarios", nargs="+", help="scenario files or globs")
    ap.add_argument("--results", type=Path, help="a planner's results (jaxnav simulate --json "
                    "lines) to split its failures by the bounds")
    ap.add_argument("--cell", type=float, default=0.05, help="grid cell side, m (default 0.05)")
    ap.add_argument("--csv", type=Path, help="write one row per scenario here")
    a = ap.parse_args(argv)
    try:
        files = [f for p in a.scenarios for f in (sorted(glob.glob(p)) or [p])]
        rows = solvability_table(files, cell=a.cell)
        results = _read_results(a.results) if a.results else None
    except JaxnavError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if a.csv:
        import pandas as pd
        pd.DataFrame([asdict(r) for r in rows]).to_csv(a.csv, index=False)
    print(summarise(rows, results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
