"""APF local controller: jit/vmap consistency, dynamic window, forces against plain NumPy, and
short episodes (straight to the goal in free space, stopping short of a wall it cannot pass)."""

import math

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxnav.baselines.apf import (
    DEFAULTS,
    APFController,
    APFParams,
    apf_controller,
    apf_forces,
    apf_step,
    interpolated_distance,
)
from jaxnav.dwa.types import DWAConfig, DWAParams, Obstacles, RobotState
from jaxnav.dwa.window import window_bounds
from jaxnav.dwa.world import static_world_from_grid
from jaxnav.errors import ConfigError
from jaxnav.grid import Grid
from jaxnav.sim.batching import batch_scenarios, steps_for
from jaxnav.sim.driver import run_chunked
from jaxnav.sim.examples import room_map
from jaxnav.sim.scenario import Scenario
from jaxnav.sim.types import SimOptions

CFG = DWAConfig.improved(max_obstacles=2)
PARAMS = DWAParams.default()
APF = APFParams.default()


@pytest.fixture(scope="module")
def world():
    return static_world_from_grid(room_map())  # 10 x 10 m, walls and four pillars


def obstacles(pos=((6.0, 4.0), (0.0, 0.0)), vel=((-0.3, 0.1), (0.0, 0.0)), rad=(0.3, 0.3),
              mask=(True, False)):
    return Obstacles(jnp.asarray(pos, jnp.float32), jnp.asarray(vel, jnp.float32),
                     jnp.asarray(rad, jnp.float32), jnp.asarray(mask))


def random_states(n, seed=0):
    rng = np.random.default_rng(seed)
    pose = np.stack([rng.uniform(1.0, 9.0, n), rng.uniform(1.0, 9.0, n),
                     rng.uniform(-np.pi, np.pi, n)], axis=1)
    vel = np.stack([rng.uniform(0.0, 1.0, n), rng.uniform(-0.35, 0.35, n)], axis=1)
    goals = rng.uniform(1.0, 9.0, (n, 2))
    return (RobotState(jnp.asarray(pose, jnp.float32), jnp.asarray(vel, jnp.float32)),
            jnp.asarray(goals, jnp.float32))


def step(apf, state, goal, world, obs):
    return apf_step(apf, PARAMS, CFG, state, goal, goal, world, obs)


def test_jit_equals_no_jit(world):
    states, goals = random_states(2)
    jitted = jax.jit(apf_step, static_argnames="config")
    for i in range(2):
        s = jax.tree.map(lambda x, i=i: x[i], states)
        a = step(APF, s, goals[i], world, obstacles())
        b = jitted(APF, PARAMS, CFG, s, goals[i], goals[i], world, obstacles())
        np.testing.assert_allclose(np.asarray(a.control), np.asarray(b.control), atol=1e-5)
        np.testing.assert_allclose(float(a.predicted_clearance), float(b.predicted_clearance),
                                   atol=1e-4)


def test_batched_equals_unbatched(world):
    n = 8
    states, goals = random_states(n, seed=1)
    rng = np.random.default_rng(2)
    pos = rng.uniform(2.0, 8.0, (n, 2, 2))
    vel = rng.uniform(-0.5, 0.5, (n, 2, 2))
    obs = Obstacles(jnp.asarray(pos, jnp.float32), jnp.asarray(vel, jnp.float32),
                    jnp.full((n, 2), 0.3, jnp.float32), jnp.asarray(rng.random((n, 2)) < 0.7))
    many = jax.jit(jax.vmap(apf_step, in_axes=(None, None, None, 0, 0, 0, None, 0)),
                   static_argnums=2)
    out = many(APF, PARAMS, CFG, states, goals, goals, world, obs)
    for i in range(n):
        one = step(APF, jax.tree.map(lambda x, i=i: x[i], states), goals[i], world,
                   jax.tree.map(lambda x, i=i: x[i], obs))
        np.testing.assert_allclose(np.asarray(out.control[i]), np.asarray(one.control),
                                   atol=1e-5)


def test_sweep_over_apf_params(world):
    """APFParams are traced leaves: vmap over a batch of them equals one call per set."""
    states, goals = random_states(1, seed=3)
    s = jax.tree.map(lambda x: x[0], states)
    sets = [APFParams.default(k_rep=k, influence=r) for k, r in ((0.01, 0.5), (0.05, 1.0))]
    stacked = jax.tree.map(lambda *xs: jnp.stack(xs), *sets)
    one = jax.jit(lambda p: step(p, s, goals[0], world, obstacles()))
    out = jax.jit(jax.vmap(one))(stacked)
    for i, p in enumerate(sets):
        np.testing.assert_allclose(np.asarray(out.control[i]), np.asarray(one(p).control),
                                   atol=1e-5)


def test_compiles_once(world):
    chex.clear_trace_counter()
    fn = jax.jit(chex.assert_max_traces(apf_step, n=1), static_argnames="config")
    states, goals = random_states(3, seed=4)
    for i in range(3):  # new values, same shapes: no retrace
        s = jax.tree.map(lambda x, i=i: x[i], states)
        fn(APFParams.default(k_att=1.0 + i), PARAMS, CFG, s, goals[i], goals[i], world,
           obstacles(pos=((2.0 + i, 3.0), (5.0, 5.0))))


def test_controls_inside_dynamic_window(world):
    n = 64
    states, goals = random_states(n, seed=5)
    out = jax.jit(jax.vmap(apf_step, in_axes=(None, None, None, 0, 0, 0, None, None)),
                  static_argnums=2)(APF, PARAMS, CFG, states, goals, goals, world, obstacles())
    for i in range(n):
        b = window_bounds(states.velocity[i], CFG)
        v, w = np.asarray(out.control[i])
        assert float(b.v_lo) - 1e-6 <= v <= float(b.v_hi) + 1e-6
        assert float(b.omega_lo) - 1e-6 <= w <= float(b.omega_hi) + 1e-6
        assert CFG.v_min <= v <= CFG.v_max and abs(w) <= CFG.omega_max + 1e-6
    assert np.all(np.isfinite(np.asarray(out.predicted_clearance)))


# ------------------------------------------------------------------------------ forces vs NumPy
def wall_world():
    """4 x 4 m at 0.1 m: blocked columns x < 0.5 m (a wall along y)."""
    occ = np.zeros((40, 40), bool)
    occ[:, :5] = True
    return static_world_from_grid(Grid(occ, 0.1))


def khatib_np(rho, k, rho0, floor):
    r = max(rho, floor)
    return k * (1.0 / r - 1.0 / rho0) / r ** 2 if rho < rho0 else 0.0


@pytest.mark.parametrize("x", [0.85, 0.95, 1.13, 1.37, 1.58, 2.0])
def test_static_repulsion_pushes_away_from_wall(x):
    """Distance to the wall is ``x - 0.5`` exactly (the other borders are >= 2 m away), so the
    force is Khatib's formula along +x; beyond the influence distance it is zero."""
    apf = APFParams.default(k_rep=0.05, influence=1.0)
    xy = jnp.asarray([x, 2.0], jnp.float32)
    f = apf_forces(apf, CFG, xy, xy, wall_world(), obstacles(mask=(False, False)))
    rho = (x - 0.5) - CFG.robot_radius
    expected = khatib_np(rho, 0.05, 1.0, float(apf.min_rho))
    np.testing.assert_allclose(np.asarray(f.static), [expected, 0.0], rtol=1e-4, atol=1e-5)
    assert float(f.static[0]) >= 0.0 and (expected > 0) == (rho < 1.0)
    np.testing.assert_allclose(np.asarray(f.attractive), 0.0, atol=1e-7)  # at its own goal


def test_static_force_is_minus_gradient_of_potential(world):
    """``F_rep = -grad U_rep`` with ``U_rep = k/2 (1/rho - 1/rho0)^2`` on the interpolated
    distance (checked with jax.grad at points inside the influence distance)."""
    apf = APF

    def potential(xy):
        d, _ = interpolated_distance(xy, world)
        rho = d - CFG.robot_radius
        return jnp.where(rho < apf.influence,
                         0.5 * apf.k_rep * (1.0 / rho - 1.0 / apf.influence) ** 2, 0.0)

    for xy in ([1.2, 1.3], [2.0, 2.1], [4.0, 3.0], [7.0, 6.0], [4.3, 4.6]):
        p = jnp.asarray(xy, jnp.float32)
        f = apf_forces(apf, CFG, p, p, world, obstacles(mask=(False, False))).static
        np.testing.assert_allclose(np.asarray(f), -np.asarray(jax.grad(potential)(p)),
                                   rtol=2e-3, atol=1e-5)


def test_interpolated_distance_exact_at_centres_and_blocked_outside(world):
    grid = room_map()
    rng = np.random.default_rng(6)
    cells = rng.integers(0, 20, (20, 2))
    centres = grid.cell_to_world(cells)
    d, _ = interpolated_distance(jnp.asarray(centres, jnp.float32), world)
    np.testing.assert_allclose(np.asarray(d), grid.distance_field[cells[:, 1], cells[:, 0]],
                               atol=1e-5)
    far, _ = interpolated_distance(jnp.asarray([[-3.0, 4.0], [4.0, 30.0]], jnp.float32), world)
    np.testing.assert_allclose(np.asarray(far), 0.0)


def test_obstacle_repulsion_matches_numpy():
    """Classic (no lookahead): from where the disc is; with lookahead: from the closest approach
    of the robot and the disc moving on (NumPy minimisation over a fine time grid)."""
    free = static_world_from_grid(Grid(np.zeros((80, 80), bool), 0.1))  # 8 x 8 m, walls far
    xy = np.array([4.0, 4.0])
    c, u, r = np.array([5.1, 4.4]), np.array([-0.6, 0.0]), 0.35
    obs = obstacles(pos=(tuple(c), (0.0, 0.0)), vel=(tuple(u), (0.0, 0.0)), rad=(r, 0.3))
    v_robot = np.array([0.5, 0.0])
    for look in (0.0, 3.0):
        apf = APFParams.default(obs_lookahead=look)
        f = apf_forces(apf, CFG, jnp.asarray(xy, jnp.float32), jnp.asarray(xy, jnp.float32),
                       free, obs, jnp.asarray(v_robot, jnp.float32)).dynamic
        ts = np.linspace(0.0, look, 30001)
        q = (xy - c)[None] + (v_robot - u)[None] * ts[:, None]
        best = q[np.argmin(np.hypot(q[:, 0], q[:, 1]))]
        gap = np.hypot(*best) - r - CFG.robot_radius
        mag = khatib_np(gap, float(apf.k_obs), float(apf.obs_influence), float(apf.min_rho))
        np.testing.assert_allclose(np.asarray(f), mag * best / np.hypot(*best), rtol=2e-3,
                                   atol=1e-5)
        assert mag > 0
    masked = apf_forces(APF, CFG, jnp.asarray(xy, jnp.float32), jnp.asarray(xy, jnp.float32),
                        free, obstacles(pos=(tuple(c), (0.0, 0.0)), mask=(False, False)))
    np.testing.assert_allclose(np.asarray(masked.dynamic), 0.0)


# ------------------------------------------------------------------------------ parameters
def test_params_validation_and_controller_identity():
    with pytest.raises(ConfigError) as e:
        APFParams.default(k_rap=1.0)
    assert e.value.field == "k_rap"
    with pytest.raises(ConfigError):
        APFParams.default(k_rep=-1.0)
    with pytest.raises(ConfigError):
        APFParams.default(influence=0.0)
    with pytest.raises(ConfigError):
        APFParams.default(k_att=math.nan)
    assert APFParams.default().to_dict() == pytest.approx(DEFAULTS)
    # Equal parameters -> equal, hashable controllers (one compilation in SimOptions).
    assert apf_controller() == APFController() and hash(apf_controller()) == hash(APFController())
    assert apf_controller(k_rep=0.1) != APFController()
    assert float(apf_controller(k_rep=0.1).params.k_rep) == pytest.approx(0.1)


# ------------------------------------------------------------------------------ episodes
def run(scn, controller, config=CFG):
    """One episode through the simulator (same map shape and time limit in every test here, so
    the compilations are shared)."""
    batch = batch_scenarios([scn], [None], config)
    out = run_chunked(PARAMS, config, batch, steps_for([scn], config.dt, multiple=50),
                      chunk_size=1, options=SimOptions(early_exit=True, controller=controller),
                      keep_trajectory=True)
    steps = int(out.steps[0])
    return out, np.asarray(out.trajectory[0][:steps + 1])


def open_room(start, goal, time_limit=40.0):
    occ = np.zeros((24, 24), bool)  # 12 x 12 m at 0.5 m, walled
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    return Scenario(grid=Grid(occ, 0.5), start=start, goal=goal, time_limit=time_limit,
                    name="open")


def test_attraction_alone_drives_straight_to_the_goal():
    """No repulsion, no obstacles, facing the goal: a straight run that reaches it."""
    start, goal = (2.0, 3.0, math.atan2(4.0, 6.0)), (8.0, 7.0)
    out, tr = run(open_room(start, goal), apf_controller(k_rep=0.0, k_obs=0.0))
    assert bool(out.success[0])
    d = np.array(goal) - np.array(start[:2])
    n = np.array([-d[1], d[0]]) / np.hypot(*d)
    lateral = (tr[:, 1:3] - np.array(start[:2])) @ n
    assert np.max(np.abs(lateral)) < 1e-3  # straight line
    assert np.max(np.abs(tr[:, 5])) < 1e-4  # never turned
    dist = np.hypot(*d)
    assert dist - 0.3 - 0.15 <= float(out.path_length[0]) <= dist
    assert np.all(tr[:, 4] <= CFG.v_max + 1e-6)
    dv = np.diff(tr[:, 4])
    assert np.all(np.abs(dv) <= CFG.a_max * CFG.dt + 1e-5)  # acceleration limit held


@pytest.mark.parametrize("theta", [0.0, 2.5])
def test_default_field_reaches_goal_in_open_room(theta):
    """With every default force on (walls 1.5 m away), even starting turned away."""
    out, _tr = run(open_room((3.0, 3.0, theta), (9.0, 8.5)), APFController())
    assert bool(out.success[0]) and not bool(out.collision[0])
    assert float(out.min_clearance[0]) > 0.3


def test_goal_behind_a_wall_stops_without_collision():
    """The classic local minimum: the goal straight behind a wall. The field and the braking cap
    stop the robot in front of it (stuck, timeout), never in contact."""
    occ = np.zeros((24, 24), bool)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    occ[6:18, 12] = True  # a wall across the way, 6 m long
    scn = Scenario(grid=Grid(occ, 0.5), start=(2.0, 6.0, 0.0), goal=(10.0, 6.0),
                   time_limit=40.0, name="wall")
    out, tr = run(scn, APFController())
    assert not bool(out.success[0]) and not bool(out.collision[0])
    assert bool(out.stuck[0])
    assert float(out.min_static_clearance[0]) > 0.0
    assert np.max(tr[:, 1]) < 6.0 - CFG.robot_radius  # never past the wall's face


def test_braking_cap_looks_along_the_arc():
    """Driving along a wall 0.45 m away: straight on is free; the arc turning into the wall is
    blocked where the disc's clearance first drops below the margin (NumPy on the same arc)."""
    from jaxnav.baselines.apf import _free_distance
    world = wall_world()  # wall face at x = 0.5 m
    pose = jnp.asarray([0.5 + CFG.robot_radius + 0.45, 1.0, math.pi / 2], jnp.float32)  # +y
    none = obstacles(mask=(False, False))
    straight = _free_distance(APF, CFG, pose, jnp.float32(0.0), world, none, 64)
    assert math.isinf(float(straight))
    away = float(_free_distance(APF, CFG, pose, jnp.float32(-1.0), world, none, 64))
    assert math.isinf(away)  # turning away from the wall (heading decreases towards +x)
    d = float(_free_distance(APF, CFG, pose, jnp.float32(1.0), world, none, 64))
    reach = CFG.v_max ** 2 / (2 * CFG.a_max) + CFG.v_max * CFG.dt
    s = np.linspace(0.0, reach, 65)
    x = float(pose[0]) - 1.0 + np.cos(s)  # the unit circle about (x0 - 1, y0), from +y to -x
    clear = x - 0.5 - CFG.robot_radius
    first = np.argmax(clear[1:] < float(APF.stop_margin))
    assert 0.5 < d == pytest.approx(s[first], abs=1e-4)
