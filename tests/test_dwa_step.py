"""The JAX DWA step against a plain NumPy DWA written here, independently of jaxnav.dwa.

The reference uses float64, the textbook ``v/omega`` arc formula, a brute-force distance field and
brute-force density counts; only the conventions (documented in jaxnav.dwa.scoring/step) are
shared. Randomised cases are seeded loops, so a failure reproduces.
"""

from __future__ import annotations

import math

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxnav.dwa import (
    DWAConfig,
    DWAParams,
    Obstacles,
    RobotState,
    dwa_step,
    dynamic_window,
    score_candidates,
    static_world_from_grid,
    window_bounds,
)
from jaxnav.grid import Grid

jax.config.update("jax_numpy_rank_promotion", "raise")

STEP = jax.jit(dwa_step, static_argnames="config")
SCORE = jax.jit(score_candidates, static_argnames="config")

CONFIGS = {
    "improved": DWAConfig.improved(),
    "traditional": DWAConfig.traditional(),
    # Reversing allowed, smaller window: exercises back-off and negative speeds.
    "reverse": DWAConfig.improved(v_min=-0.3, n_v=5, n_omega=7, horizon=12, max_obstacles=3),
    # The paper's sigma for the clearance term too, no dwell check, no obstacle margin.
    "paper_sigma": DWAConfig.improved(normalisation="sum", dwell_horizon=0.0, obstacle_margin=0.0,
                                      n_v=7, n_omega=9),
    # DWB-style rollouts: each candidate's change of speed and turn rate repeated every period.
    "ramp": DWAConfig.improved(rollout="ramp"),
    "ramp_v": DWAConfig.improved(rollout="ramp_v", n_v=7, n_omega=9),
    "ramp_omega": DWAConfig.improved(rollout="ramp_omega", n_v=7, n_omega=9),
    # Ramps into reverse.
    "ramp_reverse": DWAConfig.improved(rollout="ramp", v_min=-0.3, n_v=5, n_omega=7, horizon=12,
                                       max_obstacles=3),
}


# ============================================================================ NumPy reference
def ref_distance_field(occ: np.ndarray, res: float) -> np.ndarray:
    """Brute force: metres from each cell centre to the nearest blocked square, outside blocked."""
    h, w = occ.shape
    ring = np.ones((h + 2, w + 2), dtype=bool)
    ring[1:-1, 1:-1] = occ
    by, bx = np.nonzero(ring)  # blocked squares in ring coordinates (cell (x, y) -> x + 1, y + 1)
    ys, xs = np.mgrid[0:h, 0:w]
    cx, cy = xs + 1.5, ys + 1.5  # centres in ring coordinates (cells)
    dx = np.maximum(np.abs(cx[..., None] - (bx + 0.5)) - 0.5, 0.0)
    dy = np.maximum(np.abs(cy[..., None] - (by + 0.5)) - 0.5, 0.0)
    return np.sqrt(dx * dx + dy * dy).min(axis=-1) * res


def ref_rollout(pose, v, w, t):
    """Textbook unicycle arcs (float64); straight lines (chord form) for |w| < 1e-6."""
    x0, y0, th0 = (float(a) for a in pose)
    th = th0 + w * t
    if abs(w) < 1e-6:
        x = x0 + v * t * np.cos(th0 + 0.5 * w * t)
        y = y0 + v * t * np.sin(th0 + 0.5 * w * t)
    else:
        x = x0 + v / w * (np.sin(th) - np.sin(th0))
        y = y0 - v / w * (np.cos(th) - np.cos(th0))
    return x, y, th


def ref_ramp_rollout(pose, vel, v, w, cfg):
    """The ramp rollouts integrated period by period with the textbook arcs (float64): in
    period m the robot drives at ``clip(v + (m - 1) (v - v0))`` and turns at ``clip(w + (m - 1)
    (w - w0))`` (only the ramped ones change). Returns x, y, theta at the end of each period and
    each period's speed."""
    x, y, th = (float(a) for a in pose)
    xs, ys, ths, speeds = [], [], [], []
    dv = v - vel[0] if cfg.rollout in ("ramp", "ramp_v") else 0.0
    dw = w - vel[1] if cfg.rollout in ("ramp", "ramp_omega") else 0.0
    for m in range(1, cfg.horizon + 1):
        vm = min(max(v + (m - 1) * dv, cfg.v_min), cfg.v_max)
        wm = min(max(w + (m - 1) * dw, -cfg.omega_max), cfg.omega_max)
        x, y, th = ref_rollout((x, y, th), vm, wm, np.array(cfg.dt))
        xs.append(float(x))
        ys.append(float(y))
        ths.append(float(th))
        speeds.append(vm)
    return np.array(xs), np.array(ys), np.array(ths), np.array(speeds)


def ref_static(x, y, df, res):
    """Distance-field lower bound (m) from points to blocked squares, robot radius not taken."""
    h, w = df.shape
    gx, gy = x / res - 0.5, y / res - 0.5
    rx, ry = np.round(gx), np.round(gy)  # nearest cell centre (either one on a tie is valid)
    inside = (rx >= 0) & (rx <= w - 1) & (ry >= 0) & (ry <= h - 1)
    d = np.where(inside, df[np.clip(ry, 0, h - 1).astype(int), np.clip(rx, 0, w - 1).astype(int)],
                 0.0)
    return d - np.hypot(gx - rx, gy - ry) * res


def ref_obstacle(x, y, t, cfg, obs):
    """Distance (m) from points at times t to the nearest masked disc (inf when none)."""
    d = np.full(np.broadcast(x, t).shape, np.inf)
    for k in range(len(obs["radius"])):
        if not obs["mask"][k]:
            continue
        u = obs["velocity"][k] if cfg.predict_obstacles else np.zeros(2)
        ox = obs["position"][k][0] + u[0] * t
        oy = obs["position"][k][1] + u[1] * t
        d = np.minimum(d, np.hypot(x - ox, y - oy) - obs["radius"][k])
    return d


def ref_dwell(x, y, t0, t1, cfg, obs):
    """Distance (m) from a point to what each disc sweeps over [t0, t1] (inf when none)."""
    d = np.inf
    for k in range(len(obs["radius"])):
        if not obs["mask"][k]:
            continue
        u = np.asarray(obs["velocity"][k]) if cfg.predict_obstacles else np.zeros(2)
        a = np.asarray(obs["position"][k]) + u * t0
        ab = u * (t1 - t0)
        p = np.array([x, y])
        f = np.clip(np.dot(p - a, ab) / max(np.dot(ab, ab), 1e-12), 0.0, 1.0)
        d = min(d, float(np.hypot(*(p - a - f * ab))) - obs["radius"][k])
    return d


def ref_clearance(x, y, t, df, res, cfg, obs):
    """The DWA's clearance (m): map bound and obstacle discs counted obstacle_margin larger."""
    return np.minimum(ref_static(x, y, df, res),
                      ref_obstacle(x, y, t, cfg, obs) - cfg.obstacle_margin) - cfg.robot_radius


def wrap(a):
    a = np.mod(a + np.pi, 2 * np.pi) - np.pi
    return np.where(a == -np.pi, np.pi, a)


def ref_margin(c0, h, slack=0.02):
    return min(h, max(c0 - slack, min(c0, h / 2)))


def ref_dist(c, params, cfg):
    """The clearance term as the module docstring defines it."""
    d, cap = params["safety_distance"], params["clearance_cap"]
    low = -2.0 * (2 * cfg.robot_radius + cfg.obstacle_margin + d)
    e = c - d
    return min(max(min(e, cap) + min(e, 0.0), low), cap) - low


def ref_step(params: dict, cfg: DWAConfig, case: dict, speed_limit=None) -> dict:
    pose, vel = case["pose"].astype(np.float64), case["velocity"].astype(np.float64)
    df, occ, res, obs = case["df"], case["occ"], case["res"], case["obs"]
    v_lo = min(max(vel[0] - cfg.a_max * cfg.dt, cfg.v_min), cfg.v_max)
    v_hi = min(max(vel[0] + cfg.a_max * cfg.dt, cfg.v_min), cfg.v_max)
    w_lo = min(max(vel[1] - cfg.alpha_max * cfg.dt, -cfg.omega_max), cfg.omega_max)
    w_hi = min(max(vel[1] + cfg.alpha_max * cfg.dt, -cfg.omega_max), cfg.omega_max)
    vs = np.linspace(v_lo, v_hi, cfg.n_v) if cfg.n_v > 1 else [(v_lo + v_hi) / 2]
    ws = np.linspace(w_lo, w_hi, cfg.n_omega) if cfg.n_omega > 1 else [(w_lo + w_hi) / 2]
    t = cfg.dt * np.arange(1, cfg.horizon + 1)
    t_end = cfg.dt * cfg.horizon
    r, om, h = cfg.robot_radius, cfg.obstacle_margin, cfg.hard_margin
    target = case["local_goal"] if cfg.heading_to_key_node else case["goal"]
    here_s = float(ref_static(np.array([pose[0]]), np.array([pose[1]]), df, res)[0]) - r
    here_o = float(ref_obstacle(np.array([pose[0]]), np.array([pose[1]]), np.zeros(1), cfg,
                                obs)[0]) - om - r
    m_s, m_o = ref_margin(here_s, h), ref_margin(here_o, h)
    span = cfg.v_max - cfg.v_min
    rows = []
    for v in vs:
        for w in ws:
            if cfg.rollout != "constant":
                x, y, th, speeds = ref_ramp_rollout(pose, vel, v, w, cfg)
                v_end = speeds[-1]
            else:
                (x, y, th), v_end, speeds = ref_rollout(pose, v, w, t), v, None
            c_s = ref_static(x, y, df, res) - r
            c_o = ref_obstacle(x, y, t, cfg, obs) - om - r
            if cfg.dwell_horizon > 0:
                c_o = np.minimum(c_o, ref_dwell(x[-1], y[-1], t_end, t_end + cfg.dwell_horizon,
                                                cfg, obs) - om - r)
            bad = np.nonzero(c_s < m_s)[0]
            if len(bad) == 0:
                static_ok = True
            else:
                k = bad[0]  # samples before the first one inside the margin
                d_c = abs(v) * k * cfg.dt  # driven to the last safe sample (held speed)
                if speeds is not None:  # a ramp: what it drives there, if less
                    d_c = min(d_c, float(np.sum(np.abs(speeds[:k]))) * cfg.dt)
                static_ok = k > 0 and v * v <= 2 * cfg.a_max * d_c
            admissible = static_ok and c_o.min() >= m_o
            if math.hypot(target[1] - y[-1], target[0] - x[-1]) < 1e-6:
                heading = 1.0  # documented convention: ending on the target faces it
            else:
                bearing = math.atan2(target[1] - y[-1], target[0] - x[-1])
                heading = 1 - abs(wrap(bearing - th[-1])) / np.pi
            c = min(c_s.min(), c_o.min())
            if speed_limit is None:
                velocity = (v_end - cfg.v_min) / span
            else:
                vr = min(max(speed_limit, cfg.v_min), cfg.v_max)
                velocity = min(max((vr - cfg.v_min - abs(v_end - vr)) / span, 0.0), 1.0)
            rows.append((v, w, admissible, heading, ref_dist(c, params, cfg), velocity, c,
                         static_ok))
    a = np.array(rows, dtype=np.float64)
    adm = a[:, 2] > 0.5
    static_ok = a[:, 7] > 0.5
    alpha = params["alpha"]
    rho = None
    if cfg.density_scaled_alpha:
        h_, w_ = occ.shape
        rr = int(np.floor(cfg.sensor_range / res))
        cx, cy = int(np.floor(pose[0] / res)), int(np.floor(pose[1] / res))
        blocked = 0
        for yy in range(cy - rr, cy + rr + 1):
            for xx in range(cx - rr, cx + rr + 1):
                blocked += 1 if not (0 <= xx < w_ and 0 <= yy < h_) else int(occ[yy, xx])
        rho = blocked / (2 * rr + 1) ** 2
        alpha = alpha * math.exp(params["density_factor"] * (cfg.density_reference - rho))

    def norm(col):
        s = col[adm].sum()
        return col / s if s > 0 else np.zeros_like(col)

    if cfg.normalisation == "range" and adm.any():
        d = a[:, 4]
        lo, hi = d[adm].min(), d[adm].max()
        dist_n = (d - lo) / (max(hi - lo, params["clearance_range"]) * adm.sum())
    else:
        dist_n = norm(a[:, 4])
    score = alpha * norm(a[:, 3]) + params["delta"] * dist_n + params["gamma"] * norm(a[:, 5])
    out = {"controls": a[:, :2], "admissible": adm, "score": score, "clearance": a[:, 6],
           "heading": a[:, 3], "dist": a[:, 4], "rho": rho, "alpha_eff": alpha}
    if adm.any():
        i = int(np.argmax(np.where(adm, score, -np.inf)))
        out.update(index=i, control=a[i, :2], recovering=False, mode=0)
        return out
    # Recovery as documented in jaxnav.dwa.step.
    err = wrap(math.atan2(target[1] - pose[1], target[0] - pose[0]) - pose[2])
    rate = min(cfg.omega_max, math.sqrt(2 * cfg.alpha_max * abs(err)))
    w_turn = min(max(math.copysign(rate, err) if err != 0 else 0.0, w_lo), w_hi)
    v_brake = min(max(0.0, v_lo), v_hi)
    stopped = abs(vel[0]) <= cfg.a_max * cfg.dt + 1e-6
    xb, yb, _ = ref_rollout(pose, v_brake, w_turn, t)
    binds = (ref_obstacle(xb, yb, t, cfg, obs) - om - r).min() <= (ref_static(xb, yb, df, res)
                                                                    - r).min()
    turns = stopped and not binds and abs(err) > cfg.recovery_turn_error
    kappa = vel[1] / vel[0] if abs(vel[0]) > 1e-6 else 0.0
    w_curve = min(max(kappa * v_brake, w_lo), w_hi)
    best = int(np.argmax(np.where(static_ok, a[:, 6], -np.inf)))
    brakes = (not stopped) and (not binds or not static_ok.any())
    control = np.array([v_brake, w_curve]) if brakes else a[best, :2]
    mode = 3
    if turns:
        control, mode = np.array([v_brake, w_turn]), 1
    if cfg.v_min < 0:
        xk, yk, _ = ref_rollout(pose, v_lo, w_turn, np.array([cfg.dt]))
        t1 = np.array([cfg.dt])
        c_back = ref_clearance(xk, yk, t1, df, res, cfg, obs)[0]
        c_stay = ref_clearance(np.array([pose[0]]), np.array([pose[1]]), t1, df, res, cfg,
                               obs)[0]
        if c_back > c_stay:
            control, mode = np.array([v_lo, w_turn]), 2
    out.update(index=-1, control=control, recovering=True, mode=mode)
    return out


# ============================================================================ random cases
def random_map(rng, h=28, w=28, density=0.06):
    occ = rng.random((h, w)) < density
    for _ in range(rng.integers(1, 4)):  # a few rack-like bars
        y, x = rng.integers(0, h - 2), rng.integers(0, w - 8)
        occ[y:y + 2, x:x + rng.integers(4, 8)] = True
    return occ


def random_case(rng, cfg: DWAConfig, res=None, near_wall=False) -> dict:
    res = float(rng.choice([0.25, 0.5])) if res is None else res
    occ = random_map(rng)
    grid = Grid(occ, res)
    df = ref_distance_field(occ, res)
    # The clearance lower bound can lose up to res/sqrt(2): keep ordinary starts clear of that,
    # near-wall starts close to (sometimes in) contact.
    margin = cfg.robot_radius + (0.1 if near_wall else 0.75 * res + 0.1)
    free = np.argwhere(df > min(margin, df.max() - 1e-9))
    cy, cx = free[rng.integers(len(free))]
    xy = (np.array([cx, cy]) + rng.random(2)) * res
    pose = np.array([xy[0], xy[1], rng.uniform(-np.pi, np.pi)])
    velocity = np.array([rng.uniform(max(cfg.v_min, 0.0 if rng.random() < 0.7 else cfg.v_min),
                                     cfg.v_max),
                         rng.uniform(-cfg.omega_max, cfg.omega_max)])
    if rng.random() < 0.15:
        velocity[:] = 0.0
    k = cfg.max_obstacles
    radius = rng.uniform(0.15, 0.4, k)
    position = np.empty((k, 2))
    for j in range(k):  # obstacles start clear of the robot (mostly: 5 % may overlap)
        while True:
            position[j] = xy + rng.uniform(-2.5, 2.5, 2)
            if (np.hypot(*(position[j] - xy)) > radius[j] + cfg.robot_radius + 0.2
                    or rng.random() < 0.05):
                break
    obs = {"position": position, "velocity": rng.uniform(-0.8, 0.8, (k, 2)), "radius": radius,
           "mask": rng.random(k) < 0.7}
    return {"grid": grid, "occ": occ, "df": df, "res": res, "pose": pose, "velocity": velocity,
            "local_goal": xy + rng.uniform(-3, 3, 2),
            "goal": rng.uniform(0, occ.shape[1] * res, 2), "obs": obs}


def jax_args(case: dict, pad_to=None):
    f32 = lambda a: jnp.asarray(np.asarray(a, np.float32))
    o = case["obs"]
    return (RobotState(f32(case["pose"]), f32(case["velocity"])), f32(case["local_goal"]),
            f32(case["goal"]), static_world_from_grid(case["grid"], pad_to),
            Obstacles(f32(o["position"]), f32(o["velocity"]), f32(o["radius"]),
                      jnp.asarray(o["mask"])))


def random_params(rng) -> DWAParams:
    return DWAParams.default(alpha=rng.uniform(0.01, 0.3), delta=rng.uniform(0.01, 0.3),
                             gamma=rng.uniform(0.01, 0.3), safety_distance=rng.uniform(0, 0.4),
                             density_factor=rng.uniform(0, 3),
                             clearance_cap=rng.uniform(0.05, 0.5),
                             clearance_range=rng.uniform(0.02, 0.3))


def assert_same_choice(out, ref, ref_scores_tol=1e-6):
    """Same control, or (float32 near-tie) a control the reference scores as equally good."""
    assert bool(out.recovering) == ref["recovering"]
    if ref["recovering"]:
        np.testing.assert_allclose(np.asarray(out.control), ref["control"], atol=2e-5)
        assert int(out.index) == -1
        return
    i = int(out.index)
    if i != ref["index"]:
        assert ref["admissible"][i], "JAX picked a candidate the reference finds inadmissible"
        best = ref["score"][ref["index"]]
        assert ref["score"][i] >= best - ref_scores_tol * max(1.0, abs(best)), (
            i, ref["index"], ref["score"][i], best)
    np.testing.assert_allclose(np.asarray(out.control), ref["controls"][i], atol=2e-5)


# ============================================================================ tests
@pytest.mark.parametrize("rollout", ["ramp", "ramp_v", "ramp_omega"])
@pytest.mark.parametrize("limits,velocity", [
    ({"v_max": 0.9}, (1.9, 0.0)),  # far above v_max: the window collapses onto it
    ({"v_min": 0.8}, (0.0, 0.0)),  # at rest below v_min (a stopped robot that must move)
    ({"v_min": 0.8, "v_max": 1.0}, (-3.0, 0.5)),  # far below, turning faster than allowed
    ({"v_min": -0.3}, (0.01, -0.1)),  # reversing allowed, braking through zero
])
def test_ramp_rollouts_equal_period_by_period_integration(rollout, limits, velocity):
    """Also for velocities outside the limits (a hand-set state), where the window collapses."""
    from jaxnav.dwa.scoring import candidate_paths
    cfg = DWAConfig.improved(rollout=rollout, n_v=7, n_omega=5, **limits)
    pose = np.array([3.0, 2.0, 0.7])
    vel = np.array(velocity, np.float64)
    paths = candidate_paths(cfg, RobotState(jnp.asarray(pose, jnp.float32),
                                            jnp.asarray(vel, jnp.float32)))
    bounds = window_bounds(jnp.asarray(vel, jnp.float32), cfg)
    for i, v in enumerate(np.asarray(paths.vs, np.float64)):
        for j, w in enumerate(np.asarray(paths.ws, np.float64)):
            v_in = min(max(v, float(bounds.v_lo)), float(bounds.v_hi))
            x, y, _, speeds = ref_ramp_rollout(pose, vel, v_in, w, cfg)
            np.testing.assert_allclose(np.asarray(paths.px[i, j]), x, atol=2e-4)
            np.testing.assert_allclose(np.asarray(paths.py[i, j]), y, atol=2e-4)
            np.testing.assert_allclose(float(paths.v_end[i]), speeds[-1], atol=1e-5)


@pytest.mark.parametrize("variant", ["improved", "traditional", "reverse", "paper_sigma", "ramp",
                                     "ramp_v", "ramp_omega", "ramp_reverse"])
def test_matches_numpy_reference(variant):
    cfg = CONFIGS[variant]
    rng = np.random.default_rng({"improved": 1, "traditional": 2, "reverse": 3,
                                 "paper_sigma": 4, "ramp": 5, "ramp_v": 6,
                                 "ramp_omega": 7, "ramp_reverse": 8}[variant])
    n_same = n_recover = 0
    n = 30
    for trial in range(n):
        case = random_case(rng, cfg, near_wall=trial % 3 == 0)
        params = random_params(rng)
        ref = ref_step(params.to_dict(), cfg, case)
        out = STEP(params, cfg, *jax_args(case))
        assert_same_choice(out, ref)
        assert int(out.recovery_mode) == ref["mode"]
        n_same += int(out.index) == ref["index"]
        n_recover += ref["recovering"]
        # Admissible counts agree up to candidates whose first contact sits on a float tie.
        assert abs(int(out.n_admissible) - int(ref["admissible"].sum())) <= 2
    assert n_same >= n - 3  # exact index agreement is the rule, near-ties the exception


def test_scores_match_reference_terms():
    cfg = CONFIGS["improved"]
    rng = np.random.default_rng(7)
    for _ in range(8):
        case = random_case(rng, cfg)
        params = random_params(rng)
        ref = ref_step(params.to_dict(), cfg, case)
        sc = SCORE(params, cfg, *jax_args(case))
        np.testing.assert_allclose(np.asarray(sc.controls), ref["controls"], atol=2e-6)
        np.testing.assert_allclose(np.asarray(sc.geometry.heading), ref["heading"], atol=2e-4)
        np.testing.assert_allclose(float(sc.geometry.density), ref["rho"], atol=1e-6)
        np.testing.assert_allclose(float(sc.alpha_eff), ref["alpha_eff"], rtol=1e-5)
        close = np.abs(np.asarray(sc.clearance) - ref["clearance"]) < 1e-4
        np.testing.assert_allclose(np.asarray(sc.dist)[close], ref["dist"][close], atol=1e-4)
        # Clearance: the same lower bound, except where a sample sits within float error of a
        # cell boundary (either neighbouring cell gives a valid bound); those are rare.
        diff = np.abs(np.asarray(sc.clearance) - ref["clearance"])
        assert np.mean(diff < 1e-4) > 0.97


def test_padding_does_not_change_the_step():
    cfg = CONFIGS["improved"]
    rng = np.random.default_rng(11)
    for _ in range(5):
        case = random_case(rng, cfg)
        params = random_params(rng)
        a = STEP(params, cfg, *jax_args(case))
        b = STEP(params, cfg, *jax_args(case, pad_to=(40, 37)))
        chex.assert_trees_all_close(a, b, atol=1e-6)


def _batch(cases):
    args = [jax_args(c) for c in cases]
    return jax.tree.map(lambda *xs: jnp.stack(xs), *args)


def test_vmap_over_states_and_params_equals_unbatched():
    cfg = CONFIGS["improved"]
    rng = np.random.default_rng(5)
    base = random_case(rng, cfg)
    cases = []
    for _ in range(4):  # same map, different states and obstacles
        c = random_case(rng, cfg)
        c.update(grid=base["grid"], occ=base["occ"], df=base["df"], res=base["res"])
        cases.append(c)
    params = DWAParams.default()
    state, lg, g, _, obs = _batch(cases)
    world = jax_args(base)[3]
    batched = jax.jit(jax.vmap(dwa_step, in_axes=(None, None, 0, 0, 0, None, 0)),
                      static_argnums=1)(params, cfg, state, lg, g, world, obs)
    for i, c in enumerate(cases):
        s, lg1, g1, _, o1 = jax_args(c)
        single = STEP(params, cfg, s, lg1, g1, world, o1)
        chex.assert_trees_all_close(jax.tree.map(lambda x, i=i: x[i], batched), single, atol=1e-6)

    # vmap over parameter sets (gymnax style: in_axes=(0, None, ...)).
    plist = [random_params(rng) for _ in range(3)]
    pstack = jax.tree.map(lambda *xs: jnp.stack(xs), *plist)
    s, lg1, g1, w1, o1 = jax_args(cases[0])
    over_p = jax.jit(jax.vmap(dwa_step, in_axes=(0, None, None, None, None, None, None)),
                     static_argnums=1)(pstack, cfg, s, lg1, g1, w1, o1)
    for i, p in enumerate(plist):
        single = STEP(p, cfg, s, lg1, g1, w1, o1)
        chex.assert_trees_all_close(jax.tree.map(lambda x, i=i: x[i], over_p), single,
                                    atol=1e-6)


@pytest.mark.parametrize("name", ["improved", "ramp"])
def test_a_robots_step_does_not_depend_on_its_place_in_the_batch(name):
    """Bit for bit: the same robot in every lane of a batch gets the same step in every lane
    (a matrix product in the step once ran rows 0-5 and 6-7 of a batch of 8 through kernels
    with and without fused multiply-adds, and the last lanes drove differently)."""
    cfg = CONFIGS[name]
    rng = np.random.default_rng(21)
    batched = jax.jit(jax.vmap(dwa_step, in_axes=(None, None, 0, 0, 0, None, 0)),
                      static_argnums=1)
    for _ in range(3):
        case = random_case(rng, cfg)
        s, lg, g, world, obs = jax_args(case)
        for n in (8, 13):
            rep = jax.tree.map(lambda x, n=n: jnp.stack([x] * n), (s, lg, g, obs))
            out = batched(DWAParams.default(), cfg, rep[0], rep[1], rep[2], world, rep[3])
            for leaf in jax.tree.leaves(out):
                leaf = np.asarray(leaf)
                assert (leaf == leaf[:1]).all(), (n, leaf)
        geo = jax.jit(jax.vmap(lambda st, lg, ob: score_candidates(
            DWAParams.default(), cfg, st, lg, lg, world, ob).geometry))(rep[0], rep[1], rep[3])
        for leaf in jax.tree.leaves(geo):
            leaf = np.asarray(leaf)
            assert np.array_equal(leaf, np.broadcast_to(leaf[:1], leaf.shape), equal_nan=True)


def test_jit_equals_no_jit():
    cfg = CONFIGS["reverse"]
    rng = np.random.default_rng(9)
    for _ in range(3):
        case = random_case(rng, cfg)
        params = random_params(rng)
        args = jax_args(case)
        with jax.disable_jit():
            eager = dwa_step(params, cfg, *args)
        chex.assert_trees_all_close(STEP(params, cfg, *args), eager, atol=1e-5)


def test_compiles_once_per_shape():
    cfg = CONFIGS["reverse"]
    step = jax.jit(chex.assert_max_traces(dwa_step, n=1), static_argnames="config")
    rng = np.random.default_rng(13)
    base = random_case(rng, cfg)
    for _ in range(4):
        case = random_case(rng, cfg)
        case.update(grid=base["grid"])  # same map shape
        params = random_params(rng)
        jax.block_until_ready(step(params, cfg, *jax_args(case)))


def test_controls_stay_in_the_dynamic_window_also_in_recovery():
    rng = np.random.default_rng(17)
    for name in ("improved", "reverse"):
        cfg = CONFIGS[name]
        for trial in range(12):
            case = random_case(rng, cfg, near_wall=True)
            if trial % 2:  # crowd the robot so that recovery is common
                k = cfg.max_obstacles
                case["obs"]["position"] = case["pose"][None, :2] + rng.uniform(-0.7, 0.7, (k, 2))
                case["obs"]["mask"] = np.ones(k, bool)
            args = jax_args(case)
            out = STEP(random_params(rng), cfg, *args)
            b = window_bounds(args[0].velocity, cfg)
            v, w = (float(x) for x in out.control)
            assert float(b.v_lo) <= v <= float(b.v_hi)
            assert float(b.omega_lo) <= w <= float(b.omega_hi)
            cands = np.asarray(dynamic_window(args[0].velocity, cfg))
            assert np.all(cands[:, 0] >= float(b.v_lo)) and np.all(cands[:, 0] <= float(b.v_hi))
            assert np.all(cands[:, 1] >= float(b.omega_lo))
            assert np.all(cands[:, 1] <= float(b.omega_hi))


def _boxed_in_case(cfg, velocity=(0.0, 0.0)):
    """A robot in a one-cell pocket with obstacles around it: nothing is admissible."""
    occ = np.ones((9, 9), dtype=bool)
    occ[4, 4] = False
    grid = Grid(occ, 1.0)
    k = cfg.max_obstacles
    obs = {"position": np.array([[4.5, 4.5]] * k), "velocity": np.zeros((k, 2)),
           "radius": np.full(k, 0.3), "mask": np.zeros(k, bool)}
    return {"grid": grid, "occ": occ, "df": ref_distance_field(occ, 1.0), "res": 1.0,
            "pose": np.array([4.5, 4.3, 0.5]), "velocity": np.array(velocity),
            "local_goal": np.array([8.0, 8.0]), "goal": np.array([0.5, 8.0]), "obs": obs}


def test_boxed_in_recovers_without_nan():
    for name in ("improved", "traditional", "reverse"):
        cfg = CONFIGS[name]
        # Robot (radius 0.3 m) in a 1 m pocket, a disc overlapping it. A robot already that close
        # may move as long as it gets no closer: so the disc comes closer (the predicting
        # variants see it), or (traditional, seen where it is) the robot still rolls towards it.
        case = _boxed_in_case(cfg, velocity=(0.05, 0.0) if name == "traditional" else (0, 0))
        case["pose"] = np.array([4.5, 4.5, 0.5])
        case["obs"]["mask"][0] = True
        case["obs"]["position"][0] = [5.0, 4.5]
        case["obs"]["velocity"][0] = [-0.3, 0.0]
        params = DWAParams.default()
        out = STEP(params, cfg, *jax_args(case))
        ref = ref_step(params.to_dict(), cfg, case)
        assert bool(out.recovering) and ref["recovering"]
        assert int(out.n_admissible) == 0 and int(out.index) == -1
        assert np.all(np.isfinite(np.asarray(out.control)))
        assert np.isfinite(float(out.predicted_clearance))
        np.testing.assert_allclose(np.asarray(out.control), ref["control"], atol=2e-5)
        sc = SCORE(params, cfg, *jax_args(case))
        assert np.all(np.isfinite(np.asarray(sc.score)))


def test_backs_off_only_when_reversing_is_allowed_and_it_helps():
    cfg = CONFIGS["reverse"]
    case = _boxed_in_case(cfg)
    case["occ"] = np.zeros((9, 9), dtype=bool)
    case["grid"] = Grid(case["occ"], 1.0)
    case["df"] = ref_distance_field(case["occ"], 1.0)
    case["pose"] = np.array([4.5, 4.5, 0.0])  # facing +x
    case["obs"]["mask"][0] = True
    case["obs"]["position"][0] = [5.05, 4.5]  # overlapping the robot's front
    out = STEP(DWAParams.default(), cfg, *jax_args(case))
    assert float(out.control[0]) < 0  # backs away (getting no closer is what is admissible)
    assert_same_choice(out, ref_step(DWAParams.default().to_dict(), cfg, case))
    # Closing in as well: nothing is admissible, and recovery backs off.
    case["obs"]["velocity"][0] = [-0.5, 0.0]
    out = STEP(DWAParams.default(), cfg, *jax_args(case))
    ref = ref_step(DWAParams.default().to_dict(), cfg, case)
    assert bool(out.recovering) and ref["recovering"] and ref["mode"] == 2
    assert float(out.control[0]) < 0 and int(out.recovery_mode) == 2
    forward_only = CONFIGS["improved"]
    out = STEP(DWAParams.default(), forward_only,
               *jax_args(_pad_obs(case, forward_only.max_obstacles)))
    assert bool(out.recovering)
    assert float(out.control[0]) >= 0  # may not reverse: brakes
    assert int(out.recovery_mode) in (1, 3)


def _pad_obs(case, k):
    o = case["obs"]
    n = len(o["radius"])
    pad = lambda a, fill: np.concatenate([a, np.full((k - n,) + a.shape[1:], fill)])
    return {**case, "obs": {"position": pad(o["position"], 0.0),
                            "velocity": pad(o["velocity"], 0.0),
                            "radius": pad(o["radius"], 0.3), "mask": pad(o["mask"], False)}}


@pytest.mark.parametrize("where", ["zero_velocity", "cell_boundary", "on_target", "off_map"])
def test_no_nan_edge_cases(where):
    cfg = CONFIGS["improved"]
    rng = np.random.default_rng(23)
    case = random_case(rng, cfg, res=0.5)
    if where == "zero_velocity":
        case["velocity"] = np.zeros(2)
        case["obs"]["velocity"] = np.zeros_like(case["obs"]["velocity"])
    elif where == "cell_boundary":
        case["pose"][:2] = np.floor(case["pose"][:2] / 0.5) * 0.5  # exactly on a cell corner
        case["pose"][2] = 0.0
        case["velocity"] = np.array([0.3, 0.0])
    elif where == "on_target":
        case["local_goal"] = case["goal"] = case["pose"][:2].copy()
        case["velocity"] = np.zeros(2)
    else:
        case["pose"][:2] = [-3.0, 40.0]
    params = DWAParams.default()
    out = STEP(params, cfg, *jax_args(case))
    for leaf in jax.tree.leaves(out):
        assert np.all(np.isfinite(np.asarray(leaf, np.float64)))
    sc = SCORE(params, cfg, *jax_args(case))
    assert np.all(np.isfinite(np.asarray(sc.score)))
    if where == "off_map":
        assert float(out.predicted_clearance) < 0  # outside the map counts as blocked
    ref = ref_step(params.to_dict(), cfg, case)
    assert_same_choice(out, ref)


def test_score_gradients_wrt_params_are_finite():
    cfg = CONFIGS["improved"]
    rng = np.random.default_rng(29)
    cases = [random_case(rng, cfg) for _ in range(3)]
    boxed = _boxed_in_case(cfg)
    boxed["obs"]["mask"][0] = True
    boxed["obs"]["position"][0] = [5.0, 4.5]
    cases.append(_pad_obs(boxed, cfg.max_obstacles))
    z = cases[0]
    z["velocity"] = np.zeros(2)

    def soft_choice(params, args):
        # The differentiable relaxation the gradient-tuning code will use: softmax over the
        # admissible scores, expected speed.
        sc = score_candidates(params, cfg, *args)
        logits = jnp.where(sc.admissible, sc.score / 1e-3, -1e30)
        p = jax.nn.softmax(logits)
        return jnp.sum(p * sc.controls[:, 0]) + jnp.sum(sc.score)

    grad = jax.jit(jax.grad(soft_choice))
    for c in cases:
        g = grad(DWAParams.default(), jax_args(c))
        for name, leaf in g._asdict().items():
            assert np.isfinite(float(leaf)), name


@pytest.mark.parametrize("variant", ["improved", "ramp"])
def test_speed_limit_folds_the_velocity_term_like_the_reference(variant):
    cfg = CONFIGS[variant]
    rng = np.random.default_rng(31)
    for _ in range(8):
        case = random_case(rng, cfg)
        params = random_params(rng)
        limit = float(rng.uniform(0.0, 1.0))
        ref = ref_step(params.to_dict(), cfg, case, speed_limit=limit)
        out = STEP(params, cfg, *jax_args(case), speed_limit=jnp.float32(limit))
        assert_same_choice(out, ref)
    # A limit at v_max is the paper's term: the same step as no limit.
    case = random_case(rng, cfg)
    a = STEP(DWAParams.default(), cfg, *jax_args(case))
    b = STEP(DWAParams.default(), cfg, *jax_args(case), speed_limit=jnp.float32(cfg.v_max))
    chex.assert_trees_all_close(a, b, atol=1e-6)


def test_paper_params_are_the_paper_weights():
    p = DWAParams.paper()
    assert (float(p.alpha), float(p.delta), float(p.gamma)) == pytest.approx((0.05, 0.2, 0.1))
    assert DWAParams.paper(alpha=0.1).alpha == pytest.approx(0.1)


def test_a_slow_robot_near_a_wall_is_not_frozen_by_the_bound():
    # Start 0.06 m from a wall (true clearance), facing along it: the bound can read below the
    # hard margin there; the relaxed margin must still leave forward candidates admissible.
    cfg = CONFIGS["improved"]
    occ = np.zeros((20, 40), bool)
    occ[:4, :] = True  # wall: y < 1.0 m
    grid = Grid(occ, 0.25)
    k = cfg.max_obstacles
    obs = {"position": np.zeros((k, 2)), "velocity": np.zeros((k, 2)),
           "radius": np.full(k, 0.3), "mask": np.zeros(k, bool)}
    case = {"grid": grid, "occ": occ, "df": ref_distance_field(occ, 0.25), "res": 0.25,
            "pose": np.array([2.0, 1.36, 0.0]), "velocity": np.zeros(2),
            "local_goal": np.array([8.0, 1.5]), "goal": np.array([8.0, 1.5]), "obs": obs}
    out = STEP(DWAParams.default(), cfg, *jax_args(case))
    assert not bool(out.recovering) and float(out.control[0]) > 0
    assert_same_choice(out, ref_step(DWAParams.default().to_dict(), cfg, case))


def test_obstacle_contact_anywhere_in_the_horizon_is_inadmissible():
    # A disc coming head-on: Fox's rule would accept braking (the robot can stop before the
    # contact point); against a moving obstacle the whole rollout must keep the margin.
    cfg = DWAConfig.improved(dwell_horizon=0.0)
    occ = np.zeros((24, 60), bool)
    grid = Grid(occ, 0.25)
    k = cfg.max_obstacles
    obs = {"position": np.array([[5.0, 3.0]] + [[50.0, 50.0]] * (k - 1)),
           "velocity": np.array([[-0.8, 0.0]] + [[0.0, 0.0]] * (k - 1)),
           "radius": np.full(k, 0.3), "mask": np.arange(k) == 0}
    case = {"grid": grid, "occ": occ, "df": ref_distance_field(occ, 0.25), "res": 0.25,
            "pose": np.array([2.0, 3.0, 0.0]), "velocity": np.array([0.2, 0.0]),
            "local_goal": np.array([12.0, 3.0]), "goal": np.array([12.0, 3.0]), "obs": obs}
    sc = SCORE(DWAParams.default(), cfg, *jax_args(case))
    straight = np.asarray(sc.controls)[:, 1] == 0.0
    adm = np.asarray(sc.admissible)
    # Every straight-ahead rollout meets the disc within 3 s: none is admissible.
    assert straight.any() and not adm[straight].any()
    ref = ref_step(DWAParams.default().to_dict(), cfg, case)
    np.testing.assert_array_equal(adm, ref["admissible"])


def test_abs_angle_between_matches_numpy():
    from jaxnav.dwa.scoring import abs_angle_between
    rng = np.random.default_rng(4)
    a = rng.normal(size=(20000, 2)) * rng.choice([1e-3, 1.0, 30.0], size=(20000, 1))
    b = rng.normal(size=(20000, 2)) * rng.choice([1e-3, 1.0, 30.0], size=(20000, 1))
    # parallel, antiparallel, perpendicular and equal-|component| cases
    b[:8] = [a[0], -a[1], [-a[2, 1], a[2, 0]], [a[3, 1], -a[3, 0]], 2 * a[4], [1, 1], [-1, 1],
             [1, -1]]
    a[5:8] = [1.0, 0.0]
    a32, b32 = a.astype(np.float32), b.astype(np.float32)
    got = np.asarray(abs_angle_between(*(jnp.asarray(x) for x in (a32[:, 0], a32[:, 1],
                                                                   b32[:, 0], b32[:, 1]))))
    a64, b64 = a32.astype(np.float64), b32.astype(np.float64)
    ref = np.abs(np.angle((b64[:, 0] + 1j * b64[:, 1]) / (a64[:, 0] + 1j * a64[:, 1])))
    np.testing.assert_allclose(got, ref, rtol=0, atol=5e-7)
    zero = np.asarray(abs_angle_between(jnp.float32(1.0), jnp.float32(0.0), jnp.float32(0.0),
                                        jnp.float32(0.0)))
    assert zero == 0.0
