"""``jaxnav bench step``: what the simulator's world model costs per lane-step.

One batch of traffic scenarios (route agents, padded to 8 slots) runs a fixed number of control
steps (no early exit, so every lane steps every time) with the improved planner, four ways in
one run: route agents sensed in line of sight (the default: each query scans the rows within
sensor range), the same with every map row scanned, the same agents sensed by range only, and
each agent replaced by a linear obstacle with its first segment's velocity (the motion laws of
the ghost family) sensed by range only. Reported: microseconds per lane-step (median of
repeated calls) and each row's ratio to the last, so that the cost of line-of-sight sensing and
of route agents reads directly.
"""

from __future__ import annotations

import dataclasses
import statistics
import time

import numpy as np

ROWS = ("route agents, line of sight", "route agents, line of sight, every map row",
        "route agents, range only", "linear obstacles, range only")


def _linear_twin(scn):
    """The scenario with each route agent replaced by a linear obstacle along its first leg."""
    from jaxnav.sim.scenario import ObstacleSpec
    obs = []
    for o in scn.obstacles:
        if o.kind != "route":
            obs.append(o)
            continue
        wp = np.asarray(o.waypoints, float)
        d = wp[1] - wp[0] if len(wp) > 1 else np.zeros(2)
        u = d / max(np.hypot(*d), 1e-9) * o.speed
        p0 = wp[0] - u * o.appear_at  # at its first waypoint when it appears
        obs.append(ObstacleSpec("linear", tuple(p0), tuple(u), o.radius, appear_at=o.appear_at))
    return dataclasses.replace(scn, obstacles=tuple(obs))


def run_step_bench(quick: bool = False, batch: int = 256, steps: int = 100) -> dict:
    """Time the four rows; returns ``{"rows": [{"row", "us_per_lane_step", "ratio"}], ...}``."""
    import jax

    from jaxnav.dwa.types import DWAParams
    from jaxnav.sim.api import dwa_config_for, episode_configs, global_plans
    from jaxnav.sim.batching import batch_scenarios
    from jaxnav.sim.driver import simulate_batch_jit
    from jaxnav.sim.generator import generate_scenarios
    from jaxnav.sim.types import SimOptions
    n = 16 if quick else 64
    scenarios = generate_scenarios("traffic", n, 7)
    params = DWAParams.default()
    base = dwa_config_for("improved")
    configs = episode_configs(scenarios, base)
    cfg = dataclasses.replace(configs[0], max_obstacles=8)
    plans = global_plans(scenarios, "improved", params, configs=configs)
    kns = [p.key_nodes for p in plans]
    reps = -(-batch // n)
    variants = {
        ROWS[0]: (scenarios, SimOptions(sensing="line_of_sight")),
        ROWS[1]: (scenarios, SimOptions(sensing="line_of_sight")),
        ROWS[2]: (scenarios, SimOptions(sensing="range")),
        ROWS[3]: ([_linear_twin(s) for s in scenarios], SimOptions(sensing="range")),
    }
    rows = []
    for name, (scns, opts) in variants.items():
        b = batch_scenarios((scns * reps)[:batch], (kns * reps)[:batch], cfg)
        if name == ROWS[1]:  # the full scan: a window of every row
            h = b.blocked_right.shape[1]
            b = b._replace(sight_rows=np.tile(np.arange(h, dtype=np.int32), (batch, 1)))
        b = jax.tree.map(jax.numpy.asarray, b)
        run = lambda: jax.block_until_ready(simulate_batch_jit(params, cfg, b, max_steps=steps,
                                                              options=opts))
        run()  # compile
        times = []
        for _ in range(2 if quick else 5):
            t0 = time.perf_counter()
            run()
            times.append(time.perf_counter() - t0)
        rows.append({"row": name, "us_per_lane_step": 1e6 * statistics.median(times)
                     / (batch * steps)})
    ref = rows[-1]["us_per_lane_step"]
    for r in rows:
        r["ratio"] = r["us_per_lane_step"] / ref
    return {"batch": batch, "steps": steps, "scenarios": n, "rows": rows,
            "candidates": cfg.n_candidates, "horizon_points": cfg.horizon}


def format_step_table(result: dict) -> str:
    lines = [f"simulator step cost (batch {result['batch']}, {result['steps']} steps, "
             f"{result['candidates']} candidates x {result['horizon_points']} points)"]
    w = max(len(r["row"]) for r in result["rows"])
    for r in result["rows"]:
        lines.append(f"  {r['row']:<{w}}  {r['us_per_lane_step']:8.1f} us/lane-step  "
                     f"x{r['ratio']:.3f}")
    return "\n".join(lines)
