"""`jaxnav bench dwa`: throughput of the standard DWA step, JAX against plain NumPy.

The standard step: 11 v x 21 omega = 231 candidates, 30-step horizon at dt 0.1 s, 4 dynamic
obstacles, a 24 x 24 m rack-like map (96 x 96 cells at 0.25 m). The JAX step is jitted once and
vmapped over a batch of random robot states; the NumPy step is the same algorithm written plainly
(vectorised over candidates, one robot at a time) and timed in the same run, on the same states.

Reported per batch: compile time (lower + compile, s), step time (median of repeated calls with
``block_until_ready``, ms), episode steps/s (= batch / step time) and trajectory points/s
(= candidates x horizon x batch / step time). Batch 1's step time is the latency.
"""

from __future__ import annotations

import os
import platform
import statistics
import time

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav.dwa import DWAConfig, DWAParams, Obstacles, RobotState, dwa_step, static_world_from_grid
from jaxnav.grid import Grid

DEFAULT_BATCHES = (1, 64, 256, 1024, 4096)


# ---------------------------------------------------------------------------------- workload
def rack_map(seed: int = 0, size_m: float = 24.0, resolution: float = 0.25) -> Grid:
    """A warehouse-like map: a border wall, rows of racks with aisles, random pallets."""
    rng = np.random.default_rng(seed)
    n = round(size_m / resolution)
    occ = np.zeros((n, n), dtype=bool)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    cell = lambda m: max(1, round(m / resolution))
    depth, aisle, length, gap = cell(1.0), cell(2.0), cell(6.0), cell(2.0)
    y = cell(2.0)
    while y + depth < n - cell(2.0):
        x = cell(2.0) + int(rng.integers(0, cell(1.5)))
        while x + length < n - cell(1.0):
            occ[y:y + depth, x:x + length] = True
            x += length + gap + int(rng.integers(0, cell(1.0)))
        y += depth + aisle
    for _ in range(12):  # pallets left in aisles
        px, py = rng.integers(1, n - 3, size=2)
        occ[py:py + 2, px:px + 2] = True
    return Grid(occ, resolution, meta={"generator": "bench.dwa.rack_map", "seed": seed})


def random_states(grid: Grid, batch: int, config: DWAConfig, seed: int = 1):
    """Random robot states on free cells (clear of walls), goals, key nodes and 4 obstacles.

    Returns NumPy float32 arrays: pose (B, 3), velocity (B, 2), local_goal (B, 2), goal (B, 2),
    obstacle position (B, K, 2), velocity (B, K, 2), radius (B, K), mask (B, K).
    """
    rng = np.random.default_rng(seed)
    res = grid.resolution
    free = np.argwhere(grid.distance_field > config.robot_radius + res)  # (n, 2) as (y, x)
    pick = free[rng.integers(0, len(free), size=batch)]
    xy = (pick[:, ::-1] + rng.random((batch, 2))) * res
    pose = np.concatenate([xy, rng.uniform(-np.pi, np.pi, (batch, 1))], axis=1)
    velocity = np.stack([rng.uniform(config.v_min, config.v_max, batch),
                         rng.uniform(-config.omega_max, config.omega_max, batch)], axis=1)
    goal = free[rng.integers(0, len(free), size=batch)][:, ::-1] * res + res / 2
    local_goal = xy + rng.uniform(-3, 3, (batch, 2))
    k = config.max_obstacles
    opos = xy[:, None, :] + rng.uniform(-3, 3, (batch, k, 2))
    ovel = rng.uniform(-0.8, 0.8, (batch, k, 2))
    orad = rng.uniform(0.2, 0.4, (batch, k))
    omask = np.ones((batch, k), dtype=bool)
    f32 = lambda a: np.asarray(a, np.float32)
    return (f32(pose), f32(velocity), f32(local_goal), f32(goal), f32(opos), f32(ovel),
            f32(orad), omask)


# ---------------------------------------------------------------------------------- NumPy step
def numpy_dwa_step(params: dict, config: DWAConfig, pose, velocity, local_goal, goal,
                   df, occ, integral, res, opos, ovel, orad, omask, speed_limit=None):
    """The same DWA step in plain NumPy (float64), vectorised over candidates, for one robot.

    Returns ``(v, omega)``; the baseline the JAX step is measured against. Conventions as in
    :mod:`jaxnav.dwa.scoring` and :mod:`jaxnav.dwa.step` (map and obstacle clearance apart,
    relaxed hard margins, dwell check, clearance term and its normalisation, recovery).
    """
    c = config
    dv, dw = c.a_max * c.dt, c.alpha_max * c.dt
    v_lo, v_hi = np.clip([velocity[0] - dv, velocity[0] + dv], c.v_min, c.v_max)
    w_lo, w_hi = np.clip([velocity[1] - dw, velocity[1] + dw], -c.omega_max, c.omega_max)
    vs = np.linspace(v_lo, v_hi, c.n_v) if c.n_v > 1 else np.array([(v_lo + v_hi) / 2])
    ws = np.linspace(w_lo, w_hi, c.n_omega) if c.n_omega > 1 else np.array([(w_lo + w_hi) / 2])
    V, W = np.meshgrid(vs, ws, indexing="ij")
    V, W = V.reshape(-1), W.reshape(-1)  # (N,)
    t = c.dt * np.arange(1, c.horizon + 1)  # (T,)
    t_end = c.dt * c.horizon

    def arcs(v, w, tt):
        th = pose[2] + w[:, None] * tt[None, :]
        straight = np.abs(w) < 1e-9
        w_safe = np.where(straight, 1.0, w)[:, None]
        x = np.where(straight[:, None], pose[0] + v[:, None] * tt * np.cos(pose[2]),
                     pose[0] + v[:, None] / w_safe * (np.sin(th) - np.sin(pose[2])))
        y = np.where(straight[:, None], pose[1] + v[:, None] * tt * np.sin(pose[2]),
                     pose[1] - v[:, None] / w_safe * (np.cos(th) - np.cos(pose[2])))
        return x, y, th

    h, w = df.shape

    def static(x, y):
        gx, gy = x / res - 0.5, y / res - 0.5
        rx, ry = np.round(gx), np.round(gy)
        inside = (rx >= 0) & (rx <= w - 1) & (ry >= 0) & (ry <= h - 1)
        d = df[np.clip(ry, 0, h - 1).astype(int), np.clip(rx, 0, w - 1).astype(int)]
        return np.where(inside, d, 0.0) - np.hypot(gx - rx, gy - ry) * res - c.robot_radius

    def obstacle(x, y, tt):
        d = np.full(np.broadcast(x, tt).shape, np.inf)
        for k in range(len(orad)):
            if omask[k]:
                vel = ovel[k] if c.predict_obstacles else np.zeros(2)
                d = np.minimum(d, np.hypot(x - (opos[k, 0] + vel[0] * tt),
                                           y - (opos[k, 1] + vel[1] * tt)) - orad[k])
        return d - c.obstacle_margin - c.robot_radius

    def dwell(x, y):  # (N,) points against each disc's sweep over [t_end, t_end + dwell]
        d = np.full(x.shape, np.inf)
        for k in range(len(orad)):
            if omask[k]:
                vel = ovel[k] if c.predict_obstacles else np.zeros(2)
                a = opos[k] + vel * t_end
                ab = vel * c.dwell_horizon
                f = np.clip(((x - a[0]) * ab[0] + (y - a[1]) * ab[1]) / max(ab @ ab, 1e-12), 0, 1)
                d = np.minimum(d, np.hypot(x - a[0] - f * ab[0], y - a[1] - f * ab[1]) - orad[k])
        return d - c.obstacle_margin - c.robot_radius

    def margin(c0):
        h = c.hard_margin
        return min(h, max(c0 - 0.02, min(c0, h / 2)))

    x, y, th = arcs(V, W, t)
    c_s, c_o = static(x, y), obstacle(x, y, t)
    min_o = c_o.min(axis=1)
    if c.dwell_horizon > 0:
        min_o = np.minimum(min_o, dwell(x[:, -1], y[:, -1]))
    m_s = margin(float(static(np.array(pose[0]), np.array(pose[1]))))
    m_o = margin(float(obstacle(np.array(pose[0]), np.array(pose[1]), 0.0)))
    bad = c_s < m_s
    first = np.where(bad.any(axis=1), bad.argmax(axis=1), c.horizon)
    static_ok = ((V * V <= 2 * c.a_max * np.abs(V) * first * c.dt) | (first == c.horizon)) & (
        ~bad[:, 0])
    adm = static_ok & (min_o >= m_o)
    clear = np.minimum(c_s.min(axis=1), min_o)
    target = local_goal if c.heading_to_key_node else goal
    bearing = np.arctan2(target[1] - y[:, -1], target[0] - x[:, -1])
    diff = np.mod(bearing - th[:, -1] + np.pi, 2 * np.pi) - np.pi
    heading = 1 - np.abs(diff) / np.pi
    d_soft, cap = params["safety_distance"], params["clearance_cap"]
    low = -2.0 * (2 * c.robot_radius + c.obstacle_margin + d_soft)
    e = clear - d_soft
    dist = np.clip(np.minimum(e, cap) + np.minimum(e, 0.0), low, cap) - low
    span = c.v_max - c.v_min
    if speed_limit is None:
        vel_t = (V - c.v_min) / span
    else:
        vr = np.clip(speed_limit, c.v_min, c.v_max)
        vel_t = np.clip((vr - c.v_min - np.abs(V - vr)) / span, 0.0, 1.0)
    alpha = params["alpha"]
    if c.density_scaled_alpha:
        r = np.floor(c.sensor_range / res)
        cx, cy = np.floor(pose[0] / res), np.floor(pose[1] / res)
        x0, x1 = (int(np.clip(cx - r, 0, w)), int(np.clip(cx + r + 1, 0, w)))
        y0, y1 = (int(np.clip(cy - r, 0, h)), int(np.clip(cy + r + 1, 0, h)))
        full = (2 * r + 1) ** 2
        blocked = occ[y0:y1, x0:x1].sum() + full - (x1 - x0) * (y1 - y0)
        alpha = alpha * np.exp(params["density_factor"] * (c.density_reference - blocked / full))
    if not adm.any():  # recovery (jaxnav.dwa.step)
        err = np.mod(np.arctan2(target[1] - pose[1], target[0] - pose[0]) - pose[2] + np.pi,
                     2 * np.pi) - np.pi
        rate = min(c.omega_max, np.sqrt(2 * c.alpha_max * abs(err)))
        w_turn = np.clip(np.sign(err) * rate, w_lo, w_hi)
        v_brake = np.clip(0.0, v_lo, v_hi)
        stopped = abs(velocity[0]) <= c.a_max * c.dt + 1e-6
        xb, yb, _ = arcs(np.array([v_brake]), np.array([w_turn]), t)
        binds = obstacle(xb, yb, t).min() <= static(xb, yb).min()
        if stopped and not binds and abs(err) > c.recovery_turn_error:
            return np.array([v_brake, w_turn])
        kappa = velocity[1] / velocity[0] if abs(velocity[0]) > 1e-6 else 0.0
        if not stopped and (not binds or not static_ok.any()):
            return np.array([v_brake, np.clip(kappa * v_brake, w_lo, w_hi)])
        i = int(np.argmax(np.where(static_ok, clear, -np.inf)))
        return np.array([V[i], W[i]])  # (back-off, v_min < 0, not in the bench's config)
    norm = lambda a: a / a[adm].sum() if a[adm].sum() > 0 else np.zeros_like(a)
    if c.normalisation == "range":
        lo, hi = dist[adm].min(), dist[adm].max()
        dist_n = (dist - lo) / (max(hi - lo, params["clearance_range"]) * adm.sum())
    else:
        dist_n = norm(dist)
    score = alpha * norm(heading) + params["delta"] * dist_n + params["gamma"] * norm(vel_t)
    i = np.argmax(np.where(adm, score, -np.inf))
    return np.array([V[i], W[i]])


# ---------------------------------------------------------------------------------- timing
def _median_time(fn, min_reps: int, min_seconds: float) -> float:
    fn()  # warm
    times = []
    t_end = time.perf_counter() + min_seconds
    while len(times) < min_reps or time.perf_counter() < t_end:
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
        if len(times) > 100_000:
            break
    return statistics.median(times)


def _device_name() -> str:
    d = jax.devices()[0]
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    if d.platform == "cpu":
        return f"{d.platform}: {cpu}, {os.cpu_count()} cores (jax {jax.__version__})"
    return f"{d.platform}: {d.device_kind} (jax {jax.__version__})"


def run_dwa_bench(batches=DEFAULT_BATCHES, quick: bool = False) -> dict:
    """Measure the standard DWA step; see the module docstring. ``quick`` shortens the timing.

    The machine's load average before and after is part of the result: on a shared machine the
    wall-clock figures are only as good as the cores that were free.
    """
    load_before = os.getloadavg()
    config = DWAConfig.improved()
    params = DWAParams.default()
    grid = rack_map()
    world = static_world_from_grid(grid)
    min_seconds = 0.2 if quick else 1.0
    points = config.n_candidates * config.horizon

    def batched(params, pose, velocity, local_goal, goal, world, opos, ovel, orad, omask):
        def one(p, v, lg, g, op, ov, orr, om):
            return dwa_step(params, config, RobotState(p, v), lg, g, world,
                            Obstacles(op, ov, orr, om))
        return jax.vmap(one)(pose, velocity, local_goal, goal, opos, ovel, orad, omask)

    rows = []
    for batch in batches:
        arrays = [jnp.asarray(a) for a in random_states(grid, batch, config, seed=batch)]
        args = (params, *arrays[:4], world, *arrays[4:])
        t0 = time.perf_counter()
        compiled = jax.jit(batched).lower(*args).compile()
        compile_s = time.perf_counter() - t0
        step_s = _median_time(lambda c=compiled, a=args: jax.block_until_ready(c(*a)),
                              min_reps=5 if quick else 20, min_seconds=min_seconds)
        rows.append({"batch": int(batch), "compile_s": compile_s, "step_ms": 1e3 * step_s,
                     "episode_steps_per_s": batch / step_s,
                     "points_per_s": points * batch / step_s})

    # The NumPy baseline on the same kind of states, one robot per call.
    n_np = 8 if quick else 32
    st = random_states(grid, n_np, config, seed=12345)
    df = np.asarray(grid.distance_field)
    occ = np.asarray(grid.occupancy)
    ii = np.asarray(grid.integral_image)
    pdict = params.to_dict()
    counter = iter(range(10 ** 9))

    def np_step():
        i = next(counter) % n_np
        numpy_dwa_step(pdict, config, st[0][i].astype(np.float64), st[1][i], st[2][i], st[3][i],
                       df, occ, ii, grid.resolution, st[4][i], st[5][i], st[6][i], st[7][i])

    np_s = _median_time(np_step, min_reps=n_np, min_seconds=min_seconds)
    return {"rows": rows, "numpy_points_per_s": points / np_s, "numpy_step_ms": 1e3 * np_s,
            "latency_ms": next((r["step_ms"] for r in rows if r["batch"] == 1), None),
            "load_avg": [round(load_before[0], 2), round(os.getloadavg()[0], 2)],
            "device": _device_name(), "candidates": config.n_candidates,
            "horizon": config.horizon, "obstacles": config.max_obstacles,
            "map": f"{grid.width}x{grid.height} cells at {grid.resolution} m"}


def format_dwa_table(result: dict) -> str:
    """The bench result as a Markdown table (plus the NumPy baseline and the device)."""
    np_pps = result["numpy_points_per_s"]
    title = (f"DWA step: {result['candidates']} candidates x {result['horizon']} steps, "
             f"{result.get('obstacles', 4)} obstacles, map {result.get('map', '')}; "
             f"device {result['device']}")
    lines = [
        title,
        "",
        "| batch | compile s | step ms | episode steps/s | points/s | x NumPy |",
        "| ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for r in result["rows"]:
        lines.append(f"| {r['batch']} | {r['compile_s']:.2f} | {r['step_ms']:.3f} | "
                     f"{r['episode_steps_per_s']:.3g} | {r['points_per_s']:.3g} | "
                     f"{r['points_per_s'] / np_pps:.1f} |")
    np_line = f"NumPy baseline (one robot per call): {np_pps:.3g} points/s"
    if "numpy_step_ms" in result:
        np_line += f", {result['numpy_step_ms']:.3f} ms per step"
    lines += ["", np_line]
    if "load_avg" in result:
        lines.append(f"1-minute load average before/after: {result['load_avg'][0]} / "
                     f"{result['load_avg'][1]} (on {os.cpu_count()} cores)")
    return "\n".join(lines)
