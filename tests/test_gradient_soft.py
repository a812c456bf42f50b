"""The differentiable episode (jaxnav.sim.soft): soft selection against the argmax DWA, the soft
episode against the hard one at low temperature, central finite differences, finite gradients
everywhere, remat, compile-once."""

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxnav.dwa import DWAConfig, DWAParams, RobotState, dwa_step, static_world_from_grid
from jaxnav.dwa.types import Obstacles
from jaxnav.errors import ConfigError
from jaxnav.grid import Grid
from jaxnav.sim.batching import batch_scenarios
from jaxnav.sim.examples import room_map, room_scenarios
from jaxnav.sim.scenario import ObstacleSpec, Scenario
from jaxnav.sim.soft import (
    SOFT_METRICS,
    SoftOptions,
    soft_batch,
    soft_batch_jit,
    soft_dwa_step,
    soft_episode,
    soft_objective,
    soft_probabilities,
)
from jaxnav.sim.types import SimOptions

# A small DWA keeps the suite quick on 2 shared cores (the standard horizon of 3 s).
CFG = DWAConfig.improved(n_v=5, n_omega=7)
P = DWAParams.default()
OBJ = (("success", 1.0), ("travel_time", -0.01), ("collision", -1.0))
NAMES = ("alpha", "delta", "gamma", "safety_distance", "density_factor")


def with_values(base, vec):
    return base._replace(**{n: vec[i] for i, n in enumerate(NAMES)})


# ------------------------------------------------------------------------------ selection
def test_soft_probabilities_mask_sum_scale_and_limit():
    rng = np.random.default_rng(0)
    score = jnp.asarray(rng.uniform(0, 1e-2, 35), jnp.float32)
    adm = jnp.asarray(rng.random(35) < 0.6)
    p = np.asarray(soft_probabilities(score, adm, 0.5))
    assert p.sum() == pytest.approx(1.0, abs=1e-5)
    assert np.all(p[~np.asarray(adm)] == 0.0) and np.all(p[np.asarray(adm)] > 0)
    # invariant to a common positive scale of the scores (alpha, delta, gamma scaled together)
    np.testing.assert_allclose(soft_probabilities(score * 7.0, adm, 0.5), p, rtol=1e-4,
                               atol=1e-7)
    # the low-temperature limit is the admissible argmax
    best = int(np.argmax(np.where(np.asarray(adm), np.asarray(score), -np.inf)))
    assert np.asarray(soft_probabilities(score, adm, 1e-4))[best] == pytest.approx(1.0)
    # higher temperature spreads the mass
    assert np.asarray(soft_probabilities(score, adm, 5.0)).max() < p.max()
    # no admissible candidate / all equal: finite
    assert np.all(np.isfinite(soft_probabilities(score, jnp.zeros(35, bool), 0.5)))
    flat = soft_probabilities(jnp.ones(35), adm, 0.5)
    np.testing.assert_allclose(np.asarray(flat)[np.asarray(adm)], 1.0 / int(adm.sum()),
                               rtol=1e-5)


def _world_and_obstacles():
    world = static_world_from_grid(room_map(), subdivide=3)
    obs = Obstacles(position=jnp.array([[6.0, 4.0], [1e6, 1e6]], jnp.float32),
                    velocity=jnp.array([[0.0, 0.3], [0.0, 0.0]], jnp.float32),
                    radius=jnp.array([0.3, 0.0], jnp.float32),
                    mask=jnp.array([True, False]))
    return world, obs


@pytest.mark.parametrize("rollout", ["constant", "ramp"])
def test_soft_step_is_the_dwa_step_at_low_temperature(rollout):
    cfg = DWAConfig.improved(n_v=5, n_omega=7, max_obstacles=2, rollout=rollout)
    world, obs = _world_and_obstacles()
    rng = np.random.default_rng(3)
    hard = jax.jit(dwa_step, static_argnums=1)
    soft = jax.jit(soft_dwa_step, static_argnums=(1, 8))
    checked = 0
    for _ in range(30):
        pose = jnp.array([rng.uniform(2.5, 7.5), rng.uniform(2.5, 7.5),
                          rng.uniform(-np.pi, np.pi)], jnp.float32)
        vel = jnp.array([rng.uniform(0, 0.8), rng.uniform(-0.2, 0.2)], jnp.float32)
        state = RobotState(pose, vel)
        goal = jnp.array([8.5, 8.5], jnp.float32)
        h = hard(P, cfg, state, goal, goal, world, obs)
        s = soft(P, cfg, state, goal, goal, world, obs, jnp.float32(1e-4), "full")
        assert int(s.n_admissible) == int(h.n_admissible)
        assert bool(s.recovering) == bool(h.recovering)
        np.testing.assert_allclose(np.asarray(s.control), np.asarray(h.control), atol=1e-5)
        checked += int(h.n_admissible) > 0
    assert checked >= 6
    if rollout == "constant":
        return  # its derivatives: test_gradient_matches_central_finite_differences and below
    # The soft step's state derivatives go through the rollouts: the ramp rollouts' derivatives
    # with respect to the heading (x and y enter linearly) and the velocity match central finite
    # differences (float32, so a loose tolerance; the end points move smoothly with both).
    from jaxnav.dwa.scoring import candidate_paths

    def ends(pose, vel):
        p = candidate_paths(cfg, RobotState(pose, vel))
        return jnp.sum(p.px[:, :, -1] * 0.3 + p.py[:, :, -1] * 0.7)
    vel = jnp.array([0.4, 0.05], jnp.float32)
    g_pose, g_vel = jax.jit(jax.grad(ends, argnums=(0, 1)))(pose, vel)
    for k in range(3):
        e = jnp.zeros(3).at[k].set(1e-2)
        fd = (ends(pose + e, vel) - ends(pose - e, vel)) / 2e-2
        np.testing.assert_allclose(float(g_pose[k]), float(fd), rtol=2e-2, atol=2e-2)
    for k in range(2):
        e = jnp.zeros(2).at[k].set(1e-3)
        fd = (ends(pose, vel + e) - ends(pose, vel - e)) / 2e-3
        np.testing.assert_allclose(float(g_vel[k]), float(fd), rtol=5e-2, atol=5e-2)


# ------------------------------------------------------------------------------ episodes
@pytest.fixture(scope="module")
def room():
    scns, routes = room_scenarios(4, seed=5, time_limit=8.0)
    return scns, routes, batch_scenarios(scns, routes, CFG)


def test_soft_controls_along_hard_episodes_are_the_hard_controls(room):
    """At every state of a hard episode the simulator's step with the soft controller at
    temperature 1e-4 applies the control the hard DWA applied (same key node, same speed limit:
    both go through ``sim_step``), except at near-ties of the best two admissible scores (the
    argmax takes the lower index, the softmax averages). Whole soft runs are not compared: the
    closed loop amplifies float rounding until some later near-tie resolves differently."""
    from jaxnav.dwa import score_candidates
    from jaxnav.sim.step import init_carry, sim_step

    def gap_controller(params, config, state, local_goal, goal, world, obstacles,
                       speed_limit=None):
        extra = () if speed_limit is None else (speed_limit,)  # what the simulator passes
        out = dwa_step(params, config, state, local_goal, goal, world, obstacles, *extra)
        sc = score_candidates(params, config, state, local_goal, goal, world, obstacles, *extra)
        top = jax.lax.top_k(jnp.where(sc.admissible, sc.score, -jnp.inf), 2)[0]
        spread = jnp.std(jnp.where(sc.admissible, sc.score, jnp.nan), where=sc.admissible)
        gap = jnp.where(sc.n_admissible >= 2, (top[0] - top[1]) / spread, jnp.inf)
        # the gap of the very scores the simulator's DWA ranked (its key node, speed limit)
        jax.debug.callback(lambda g: gaps.append(float(g)), gap)
        return out

    def soft_controller(params, config, state, local_goal, goal, world, obstacles,
                        speed_limit=None):
        return soft_dwa_step(params, config, state, local_goal, goal, world, obstacles,
                             jnp.float32(1e-4), "full", speed_limit)

    @jax.jit
    def both(ep, carry):
        hard, _ = sim_step(P, CFG, ep, carry, 80, SimOptions(controller=gap_controller))
        soft, _ = sim_step(P, CFG, ep, carry, 80, SimOptions(controller=soft_controller))
        return hard, soft

    gaps = []
    _, _, batch = room
    checked = ties = 0
    for e in range(batch.size):
        ep = jax.tree.map(jnp.asarray, batch.episode(e))
        carry = init_carry(P, CFG, ep)
        for _ in range(80):
            if bool(carry.done):
                break
            hard, soft = jax.block_until_ready(both(ep, carry))
            gap = gaps.pop()
            if gap <= 1e-3:
                ties += 1
            else:
                np.testing.assert_allclose(np.asarray(soft.robot.velocity),
                                           np.asarray(hard.robot.velocity), atol=1e-4)
                checked += 1
            carry = hard
    assert checked >= 100 and ties <= checked // 10, (checked, ties)


def test_soft_metrics_are_probabilities_and_expectations(room):
    _, _, batch = room
    out = jax.tree.map(np.asarray, soft_batch_jit(P, CFG, batch, max_steps=80,
                                                  temperature=0.3, options=SoftOptions(),
                                                  keep_trajectory=True))
    total = out.success + out.collision + out.timeout
    np.testing.assert_allclose(total, 1.0, atol=1e-4)
    for name in ("success", "collision", "timeout"):
        assert np.all((getattr(out, name) >= -1e-6) & (getattr(out, name) <= 1 + 1e-6))
    np.testing.assert_allclose(out.end_weight.sum(axis=1), 1.0, atol=1e-4)
    limit = np.asarray(batch.step_limit) * CFG.dt
    assert np.all(out.travel_time <= np.minimum(limit, 80 * CFG.dt) + 1e-4)
    assert np.all(out.travel_time >= 0)
    assert np.all(out.remaining_route <= out.route_length + 1.0)
    np.testing.assert_allclose(out.steps, out.travel_time / CFG.dt, rtol=1e-5)
    obj = np.asarray(soft_objective(jax.tree.map(jnp.asarray, out), OBJ))
    np.testing.assert_allclose(obj, out.success - 0.01 * out.travel_time - out.collision,
                               rtol=1e-5, atol=1e-6)
    assert set(SOFT_METRICS) <= set(out._fields)


# ------------------------------------------------------------------------------ gradients
def open_room_episode(offset: float = 1.0):
    """A smooth regime: open 20 x 20 m room, one static disc ``offset`` m beside the route
    (walls far away), no key-node switch, no contact and no goal within the horizon."""
    occ = np.zeros((40, 40), bool)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    s = Scenario(grid=Grid(occ, 0.5), start=(6.0, 10.0, 0.0), goal=(14.0, 10.5),
                 obstacles=(ObstacleSpec("static", (8.0, 10.0 + offset), (0.0, 0.0), 0.25),),
                 time_limit=4.0, name="open")
    cfg = DWAConfig.improved(max_obstacles=1)
    batch = batch_scenarios([s], [np.array([[10.0, 8.0], [14.0, 10.5]])], cfg)
    return cfg, batch.episode(0)


def default_vector():
    return jnp.array([float(getattr(P, n)) for n in NAMES], jnp.float32)


def test_gradient_matches_central_finite_differences():
    """float32 throughout (the DWA casts to it, so jax_enable_x64 would not help), hence: a
    smooth regime, a relative step of 1e-3 and a loose tolerance (8 % + 1e-3). The exact
    derivative (geometry_gradient = "full", no decay)."""
    T = 40
    opts = SoftOptions(geometry_gradient="full")
    cfg = open_room_episode()[0]

    def f(vec, ep):
        o = soft_episode(with_values(P, vec), cfg, ep, T, 0.5, opts)
        return o.final_goal_distance + 10.0 * o.clearance_penalty + 0.1 * o.path_length

    grad, ff = jax.jit(jax.grad(f)), jax.jit(f)
    v0 = default_vector()
    # delta and D act only where some rollout's clearance lies in the scored band (D .. D + cap):
    # take the first obstacle offset (nearer and nearer the route) where every parameter matters,
    # so that the check is not vacuous whatever the scoring constants are
    for offset in (1.0, 0.9, 0.85, 0.8, 0.75, 0.7, 0.65, 0.6):
        ep = open_room_episode(offset)[1]
        ad = np.asarray(grad(v0, ep), np.float64)
        assert np.all(np.isfinite(ad))
        if np.all(np.abs(ad) > 2e-3):
            break
    else:
        pytest.fail(f"no offset where every parameter matters: {ad}")
    for i, name in enumerate(NAMES):
        h = 1e-3 * max(abs(float(v0[i])), 0.1)
        e = np.zeros(5, np.float32)
        e[i] = h
        fd = (float(ff(v0 + e, ep)) - float(ff(v0 - e, ep))) / (2 * h)
        assert abs(ad[i] - fd) <= 0.08 * abs(fd) + 1e-3, (name, offset, ad[i], fd)


def test_approximate_and_damped_gradients_differ_from_the_exact_one():
    _, ep = open_room_episode(0.75)
    cfg = DWAConfig.improved(n_v=5, n_omega=7, max_obstacles=1)  # no finite differences here

    def grad(opts):
        def f(vec):
            return soft_episode(with_values(P, vec), cfg, ep, 25, 0.5, opts).final_goal_distance
        return np.asarray(jax.jit(jax.grad(f))(default_vector()))

    exact = grad(SoftOptions())
    # the approximations are biased (which is why "full" is the default), the decay too
    for opts in (SoftOptions(geometry_gradient="none"), SoftOptions(gradient_decay=0.8)):
        g = grad(opts)
        assert np.all(np.isfinite(g))
        assert not np.allclose(g, exact, rtol=1e-2)
    # remat does not change the derivative
    np.testing.assert_allclose(grad(SoftOptions(remat=False)), exact, rtol=1e-3, atol=1e-6)


@pytest.mark.parametrize("mode,decay", [("full", 1.0), ("no_clearance", 0.9)])
def test_gradients_are_finite_on_collisions_walls_goals_and_recovery(room, mode, decay):
    scns, routes, _ = room
    # add the hard cases: a start touching an obstacle, a start at the goal, a wall ahead
    extra = [
        Scenario(grid=scns[0].grid, start=scns[0].start, goal=scns[0].goal,
                 obstacles=(ObstacleSpec("static", scns[0].start[:2], (0.0, 0.0), 0.3),),
                 time_limit=5.0, name="touching"),
        Scenario(grid=scns[1].grid, start=(*scns[1].goal, 0.0), goal=scns[1].goal,
                 time_limit=5.0, name="at-goal"),
        Scenario(grid=scns[2].grid, start=(1.2, 5.0, np.pi), goal=(8.5, 5.0), time_limit=5.0,
                 name="facing-wall"),
    ]
    batch = batch_scenarios(list(scns) + extra,
                            list(routes) + [np.array([s.goal]) for s in extra], CFG)
    opts = SoftOptions(geometry_gradient=mode, gradient_decay=decay)

    def loss(p, tau):
        o = soft_batch(p, CFG, batch, 40, tau, opts)
        return jnp.sum(-soft_objective(o, OBJ) + o.remaining_fraction
                       + o.clearance_penalty + o.min_clearance)

    g = jax.jit(jax.grad(loss))
    for tau in (1e-3, 0.3, 3.0):
        for name, leaf in g(P, jnp.float32(tau))._asdict().items():
            assert np.isfinite(float(leaf)), (mode, tau, name)


def test_soft_batch_compiles_once_across_temperatures(room):
    _, _, batch = room
    fn = jax.jit(chex.assert_max_traces(soft_batch, n=1),
                 static_argnames=("config", "max_steps", "options", "keep_trajectory"))
    for tau in (0.5, 0.2, 0.05):
        fn(P, CFG, batch, max_steps=20, temperature=jnp.float32(tau), options=SoftOptions())


def test_bad_soft_options_name_the_field():
    for kwargs, field in [({"geometry_gradient": "half"}, "geometry_gradient"),
                          ({"contact_softness_m": 0.0}, "contact_softness_m"),
                          ({"gradient_decay": 1.5}, "gradient_decay"),
                          ({"freeze_below": 1.0}, "freeze_below"),
                          ({"key_node_advances": 0}, "key_node_advances")]:
        with pytest.raises(ConfigError) as e:
            SoftOptions(**kwargs)
        assert e.value.field == field


def test_gradients_are_finite_with_route_agents_that_give_way():
    """A reactive agent meeting the robot head-on and a non-reactive one crossing: the soft
    episode steps them by the simulator's rule (the hold decision stays discrete) and its
    gradient stays finite."""
    rows = ["@" * 18] + ["@" + "." * 16 + "@"] * 5 + ["@" * 18]
    grid = Grid.from_rows(rows, 1.0)
    agents = (ObstacleSpec("route", (15.5, 3.5), radius=0.3, waypoints=((15.5, 3.5), (1.5, 3.5)),
                           speed=0.6, reactive=True, yield_gap=1.0),
              ObstacleSpec("route", (8.5, 1.5), radius=0.3, waypoints=((8.5, 1.5), (8.5, 5.5)),
                           speed=0.4, appear_at=1.0, at_end="vanish"))
    scn = Scenario(grid=grid, start=(2.5, 3.5, 0.0), goal=(14.5, 3.5), obstacles=agents,
                   time_limit=12.0, name="traffic")
    cfg = DWAConfig.improved(n_v=5, n_omega=7, max_obstacles=2)
    batch = batch_scenarios([scn], [np.array([scn.goal])], cfg)

    def loss(p):
        o = soft_batch(p, cfg, batch, 60, jnp.float32(0.3), SoftOptions())
        return jnp.sum(-soft_objective(o, OBJ) + o.remaining_fraction + o.min_clearance)

    grads = jax.jit(jax.grad(loss))(P)
    for name, leaf in grads._asdict().items():
        assert np.isfinite(float(leaf)), name
    assert any(float(abs(leaf)) > 0 for leaf in grads)  # the weights do reach the loss
