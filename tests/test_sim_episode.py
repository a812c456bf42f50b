"""The episode scan: determinism, batching, jit, compile-once, kinematics and metrics against
independent NumPy recomputations, and the collision / goal / timeout / stuck outcomes."""

import math

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxnav.dwa.types import DWAConfig, DWAOutput, DWAParams
from jaxnav.errors import ConfigError
from jaxnav.grid import Grid
from jaxnav.sim.batching import batch_scenarios, batch_shapes
from jaxnav.sim.driver import (
    run_chunked,
    run_episode,
    run_episode_jit,
    simulate_batch_jit,
    simulate_sweep_jit,
)
from jaxnav.sim.examples import corridor, room_scenarios
from jaxnav.sim.route_following import advance_key_node, visible_target
from jaxnav.sim.scenario import ObstacleSpec, Scenario
from jaxnav.sim.step import init_carry, sim_step
from jaxnav.sim.types import COLLISION, GOAL, TIMEOUT, SimOptions

# A small DWA (35 candidates) keeps the suite fast on 2 shared cores; the horizon stays the
# standard 3 s, which at the paper's limits covers the 2.5 m braking distance from 1 m/s.
CFG = DWAConfig.improved(n_v=5, n_omega=7)
P = DWAParams.default()
MAX_STEPS = 200
TOL = 1e-5


def np_tree(x):
    return jax.tree.map(np.asarray, x)


@pytest.fixture(scope="module")
def room():
    scns, routes = room_scenarios(64, seed=0)
    for s in scns:
        s.validate()
    return scns, routes, batch_scenarios(scns, routes, CFG)


@pytest.fixture(scope="module")
def room_out(room):
    _, _, batch = room
    return np_tree(simulate_batch_jit(P, CFG, batch, max_steps=MAX_STEPS, keep_trajectory=True))


def valid_rows(out, e):
    tr = out.trajectory[e]
    ok = out.trajectory_valid[e]
    assert ok[: out.steps[e] + 1].all() and not ok[out.steps[e] + 1:].any()
    return tr[ok].astype(np.float64)


def test_a_world_cache_kept_across_calls_gives_the_same_rows(room):
    """batch_scenarios(world_cache=...) reuses each map's world, also across calls, and keys it
    by the batch shapes too: a call with larger shapes builds its own."""
    scns, routes, _ = room
    few, few_routes = scns[:6], routes[:6]
    shapes = batch_shapes(few, few_routes)
    ref = np_tree(batch_scenarios(few, few_routes, CFG, shapes=shapes))
    cache: dict = {}
    for _ in range(2):
        got = np_tree(batch_scenarios(few, few_routes, CFG, shapes=shapes, world_cache=cache))
        for x, y in zip(jax.tree.leaves(got), jax.tree.leaves(ref)):
            assert np.array_equal(x, y, equal_nan=True)
    assert len(cache) == len({id(s.grid) for s in few})
    wider = dict(shapes, world=(shapes["world"][0] + 8, shapes["world"][1] + 8))
    big = batch_scenarios(few, few_routes, CFG, shapes=wider, world_cache=cache)
    assert big.world.distance_field.shape[1:] == wider["world"]
    assert len(cache) == 2 * len({id(s.grid) for s in few})


# ----------------------------------------------------------------------------- determinism
def test_same_scenario_alone_rerun_and_in_batch(room, room_out):
    scns, routes, _ = room
    e = 17
    alone = batch_scenarios([scns[e]], [routes[e]], CFG)
    a = np_tree(simulate_batch_jit(P, CFG, alone, max_steps=MAX_STEPS, keep_trajectory=True))
    b = np_tree(simulate_batch_jit(P, CFG, alone, max_steps=MAX_STEPS, keep_trajectory=True))
    for x, y, z in zip(jax.tree.leaves(a), jax.tree.leaves(b), jax.tree.leaves(room_out)):
        assert np.array_equal(x, y, equal_nan=True)
        np.testing.assert_allclose(x[0], z[e], rtol=0, atol=TOL)
    # the other 63 episodes really are different runs
    mine = room_out.trajectory[e]
    others = [i for i in range(64) if i != e]
    assert all(not np.allclose(room_out.trajectory[i], mine) for i in others)
    assert len({tuple(np.round(room_out.trajectory[i][5, 1:3], 4)) for i in range(64)}) == 64


def test_an_episode_does_not_depend_on_its_place_in_the_batch(room):
    """Bit for bit: one scenario in every lane of a batch runs the same episode in each."""
    scns, routes, _ = room
    e = 17
    batch = batch_scenarios([scns[e]] * 8, [routes[e]] * 8, CFG)
    out = np_tree(simulate_batch_jit(P, CFG, batch, max_steps=MAX_STEPS, keep_trajectory=True))
    for leaf in jax.tree.leaves(out):
        assert np.array_equal(leaf, np.broadcast_to(leaf[:1], leaf.shape), equal_nan=True)


def test_batched_equals_unbatched(room, room_out):
    _, _, batch = room
    for e in (0, 5, 40, 63):
        one = np_tree(run_episode_jit(P, CFG, batch.episode(e), max_steps=MAX_STEPS))
        for x, z in zip(jax.tree.leaves(one), jax.tree.leaves(room_out)):
            np.testing.assert_allclose(x, z[e], rtol=0, atol=TOL)


def test_jit_equals_no_jit(room):
    _, _, batch = room
    ep = batch.episode(3)
    # Without the outer jit (jax.disable_jit would run every primitive eagerly: ~40 s here).
    jitted = np_tree(run_episode_jit(P, CFG, ep, max_steps=6))
    plain = np_tree(run_episode(P, CFG, ep, 6))
    for x, y in zip(jax.tree.leaves(jitted), jax.tree.leaves(plain)):
        np.testing.assert_allclose(x, y, rtol=0, atol=TOL)


def test_padding_does_not_change_an_episode(room):
    # The corridor alone, and the corridor padded to the room's 20 x 20 map inside a batch.
    scns, routes, _ = room
    c = corridor(length=12, width=4, time_limit=10.0)
    alone = np_tree(simulate_batch_jit(P, CFG, batch_scenarios([c], [None], CFG), max_steps=60,
                                       keep_trajectory=True))
    mixed = batch_scenarios([scns[0], c], [routes[0], None], CFG)
    assert mixed.blocked_left.shape[1:] == (20, 20)
    both = np_tree(simulate_batch_jit(P, CFG, mixed, max_steps=60, keep_trajectory=True))
    np.testing.assert_allclose(both.trajectory[1], alone.trajectory[0], atol=TOL)
    assert both.min_clearance[1] == pytest.approx(alone.min_clearance[0], abs=TOL)


def test_early_exit_and_chunks_equal_the_plain_scan(room, room_out):
    """At chunks of 32, early exit on: the same episodes as one plain scan of 64, trajectory and
    outcome bit for bit (sums over an episode, such as its path length, to float rounding). A
    chunk of another size is another XLA program, whose fused multiply-adds may round
    differently in the last bit; the closed loop can then drift, rarely: measured, 1 of these
    64 episodes at chunks of 24 (README, Limitations)."""
    _, _, batch = room
    early = np_tree(run_chunked(P, CFG, batch, MAX_STEPS, chunk_size=32, keep_trajectory=True,
                                options=SimOptions(early_exit=True, block_steps=32)))
    for name, x, z in zip(early._fields, early, room_out):
        x, z = np.asarray(x), np.asarray(z)
        assert x.shape == z.shape, name
        if name == "trajectory" or x.dtype.kind in "biu":
            assert np.array_equal(x, z, equal_nan=True), name
        else:
            np.testing.assert_allclose(x, z, rtol=0, atol=TOL, err_msg=name)
    odd = np_tree(run_chunked(P, CFG, batch, MAX_STEPS, chunk_size=24, keep_trajectory=True,
                              options=SimOptions(early_exit=True, block_steps=32)))
    same = [np.allclose(odd.trajectory[e], room_out.trajectory[e], rtol=0, atol=TOL)
            for e in range(64)]
    assert sum(same) >= 62, f"{64 - sum(same)} of 64 episodes drift at chunks of 24"
    assert (odd.success == room_out.success).mean() >= 62 / 64


def test_sweep_equals_one_params_set_at_a_time(room):
    _, _, batch = room
    sub = batch.take(np.arange(4))
    ps = [P, DWAParams.default(alpha=0.3, key_node_switch=1.0)]
    stacked = jax.tree.map(lambda *xs: np.stack(xs), *ps)
    sweep = np_tree(simulate_sweep_jit(stacked, CFG, sub, max_steps=60))
    assert sweep.steps.shape == (2, 4)
    for j, p in enumerate(ps):
        one = np_tree(simulate_batch_jit(p, CFG, sub, max_steps=60))
        # vmapping over parameters reorders float32 arithmetic inside the DWA, and a near-tie
        # between candidates can then go the other way: outcomes must agree, values closely
        assert np.array_equal(sweep.reason[j], one.reason)
        assert np.array_equal(sweep.steps[j], one.steps)
        for x, y in zip(jax.tree.leaves(sweep), jax.tree.leaves(one)):
            np.testing.assert_allclose(x[j], y, rtol=0.03, atol=1e-3)
    assert not np.allclose(sweep.path_length[0], sweep.path_length[1])


def test_compiles_once_per_shape(room):
    _, _, batch = room
    chex.clear_trace_counter()
    static = ("config", "max_steps", "options", "keep_trajectory")
    episode_fn = jax.jit(chex.assert_max_traces(run_episode, n=1), static_argnames=static)
    for e, p in ((0, P), (1, P), (2, DWAParams.default(alpha=0.2))):
        episode_fn(p, CFG, batch.episode(e), max_steps=30)
    step_fn = jax.jit(chex.assert_max_traces(sim_step, n=1),
                      static_argnames=("config", "max_steps", "options"))
    for e in (0, 1):
        ep = batch.episode(e)
        carry = init_carry(P, CFG, ep)
        for _ in range(3):
            carry, _ = step_fn(P, CFG, ep, carry, max_steps=30)
    # the jitted batch entry point: new contents, same shapes -> no new compilation
    simulate_batch_jit(P, CFG, batch, max_steps=MAX_STEPS, keep_trajectory=True)
    n = simulate_batch_jit._cache_size()
    shuffled = batch.take(np.random.default_rng(0).permutation(64))
    simulate_batch_jit(DWAParams.default(delta=0.5), CFG, shuffled, max_steps=MAX_STEPS,
                       keep_trajectory=True)
    assert simulate_batch_jit._cache_size() == n


# ----------------------------------------------------------------------------- kinematics
def test_controls_lie_in_the_dynamic_window(room_out):
    dt = CFG.dt
    for e in range(64):
        tr = valid_rows(room_out, e)
        v, w = tr[:, 4], tr[:, 5]
        assert np.all(v >= CFG.v_min - TOL) and np.all(v <= CFG.v_max + TOL)
        assert np.all(np.abs(w) <= CFG.omega_max + TOL)
        assert np.all(np.abs(np.diff(v)) <= CFG.a_max * dt + TOL), e
        assert np.all(np.abs(np.diff(w)) <= CFG.alpha_max * dt + TOL), e
        assert v[0] == 0 and w[0] == 0
        np.testing.assert_allclose(tr[:, 0], dt * np.arange(len(tr)), atol=1e-5)


def unicycle(x, y, th, v, w, dt):
    """Closed-form arc (textbook form, straight line for omega = 0), NumPy float64."""
    if abs(w) < 1e-9:
        return x + v * dt * math.cos(th), y + v * dt * math.sin(th), th
    return (x + v / w * (math.sin(th + w * dt) - math.sin(th)),
            y - v / w * (math.cos(th + w * dt) - math.cos(th)), th + w * dt)


def test_trajectory_is_the_unicycle_integration_of_its_controls(room_out):
    worst = 0.0
    for e in range(64):
        tr = valid_rows(room_out, e)
        for k in range(len(tr) - 1):
            x, y, th = unicycle(*tr[k, 1:4], tr[k + 1, 4], tr[k + 1, 5], CFG.dt)
            dth = (tr[k + 1, 3] - th + math.pi) % (2 * math.pi) - math.pi
            err = max(abs(tr[k + 1, 1] - x), abs(tr[k + 1, 2] - y), abs(dth))
            worst = max(worst, err)
    assert worst < 1e-4, worst


# ----------------------------------------------------------------------------- metrics
def squares_distance(occ, res, x, y):
    """Brute force: distance from (x, y) to every blocked square and the outside of the map."""
    h, w = occ.shape
    if not (0 <= x < w * res and 0 <= y < h * res):
        return 0.0
    d = [x, w * res - x, y, h * res - y]
    for cy, cx in zip(*np.nonzero(occ)):
        dx = max(cx * res - x, x - (cx + 1) * res, 0.0)
        dy = max(cy * res - y, y - (cy + 1) * res, 0.0)
        d.append(math.hypot(dx, dy))
    return min(d)


def obstacle_at(o, t):
    """The scenario format's motion laws, written out again."""
    px, py = o.position
    vx, vy = o.velocity if o.kind != "static" else (0.0, 0.0)
    x, y = px + vx * t, py + vy * t
    if o.kind == "sinusoidal":
        s = o.amplitude * math.sin(2 * math.pi * t / o.period) / math.hypot(vx, vy)
        x, y = x - vy * s, y + vx * s
    return x, y


def recompute_clearance(scn, tr, radius, substeps=40):
    """Static clearance at the rows; obstacle clearance at the rows and at ``substeps`` points
    of every step (the exact arc against the obstacle's motion law)."""
    static, obst, dense = math.inf, math.inf, math.inf
    occ, res = scn.grid.occupancy, scn.grid.resolution
    for t, x, y in tr[:, :3]:
        static = min(static, squares_distance(occ, res, x, y) - radius)
        for o in scn.obstacles:
            if t >= o.appear_at - 1e-6:
                ox, oy = obstacle_at(o, t)
                obst = min(obst, math.hypot(x - ox, y - oy) - o.radius - radius)
    appear = [o.appear_at for o in scn.obstacles]
    for (t, x, y, th, _, _), (t1, _, _, _, v, w) in zip(tr[:-1], tr[1:]):
        taus = [f * (t1 - t) for f in np.linspace(0.0, 1.0, substeps + 1)]
        taus += [a - t for a in appear if t < a < t1]  # an obstacle's first instant
        for tau in taus:
            if abs(w) > 1e-9:
                px = x + v / w * (math.sin(th + w * tau) - math.sin(th))
                py = y - v / w * (math.cos(th + w * tau) - math.cos(th))
            else:
                px, py = x + v * tau * math.cos(th), y + v * tau * math.sin(th)
            for o in scn.obstacles:
                if t + tau >= o.appear_at - 1e-6:
                    ox, oy = obstacle_at(o, t + tau)
                    dense = min(dense, math.hypot(px - ox, py - oy) - o.radius - radius)
    return static, obst, dense


def test_min_clearance_matches_numpy_recomputation(room, room_out):
    """Static: at the rows, exactly. Obstacles: the closest approach over each step, never
    above the true one (a dense recomputation) and no more than the arc bound below it."""
    scns, _, _ = room
    between = 0
    for e in range(0, 64, 4):
        tr = valid_rows(room_out, e)
        static, at_rows, dense = recompute_clearance(scns[e], tr, CFG.robot_radius)
        got = float(room_out.min_obstacle_clearance[e])
        dt2 = CFG.dt ** 2 / 8.0  # the bounds on how far arcs stray from chords
        slack = np.abs(tr[:, 4] * tr[:, 5]).max() * dt2 + max(
            [abs(o.amplitude) * (2 * math.pi / o.period) ** 2 * dt2 for o in scns[e].obstacles],
            default=0.0)
        assert room_out.min_static_clearance[e] == pytest.approx(static, abs=1e-4), e
        assert dense - 2 * slack - 1e-4 <= got <= dense + 1e-5, e  # chord error, then bound
        between += got < at_rows - 1e-4
        assert room_out.min_clearance[e] == pytest.approx(min(static, got), abs=1e-6), e
        assert bool(room_out.collision[e]) == (min(static, got) < 0), e
    assert between > 0  # the closest approach does fall between rows in some episodes


def test_path_length_and_turn_metrics_match_the_trajectory(room_out):
    for e in range(0, 64, 7):
        tr = valid_rows(room_out, e)
        chords = np.hypot(np.diff(tr[:, 1]), np.diff(tr[:, 2])).sum()
        assert room_out.path_length[e] == pytest.approx(chords, abs=1e-3)
        assert room_out.cumulative_abs_domega[e] == pytest.approx(
            np.abs(np.diff(tr[:, 5])).sum(), abs=1e-3)
        assert room_out.cumulative_abs_dheading[e] == pytest.approx(
            np.abs(tr[1:, 5]).sum() * CFG.dt, abs=1e-3)
        assert room_out.travel_time[e] == pytest.approx(room_out.steps[e] * CFG.dt, abs=1e-5)


# ----------------------------------------------------------------------------- outcomes
DEFAULT_OPTIONS = SimOptions()


def run_one(scn, route=None, max_steps=MAX_STEPS, config=CFG, params=P,
            options=DEFAULT_OPTIONS):
    b = batch_scenarios([scn.validate()], [route], config)
    return np_tree(run_episode_jit(params, config, b.episode(0), max_steps=max_steps,
                                   options=options))


def test_free_corridor_reaches_goal():
    scn = corridor(length=20, width=4, time_limit=30.0)
    out = run_one(scn, max_steps=300)
    assert out.reason == GOAL and out.success and not out.collision and not out.stuck
    assert out.final_goal_distance <= P.goal_tolerance
    straight = math.dist(scn.start[:2], scn.goal)
    assert straight - 0.31 <= out.path_length <= 1.05 * straight
    # 2 m wide corridor, robot on its centre line: closest at the start, 0.6 m from the end wall
    assert out.min_clearance == pytest.approx(0.3, abs=0.01)
    assert out.steps < 300 and not out.truncated


def test_obstacle_driven_into_the_robot_is_a_collision():
    # 1 m wide corridor: no room to pass; the obstacle comes head-on faster than the robot
    # can back away (it cannot reverse: v_min = 0).
    o = ObstacleSpec("linear", (10.0, 1.0), (-1.0, 0.0), 0.35)
    scn = corridor(length=20, width=2, obstacles=[o], time_limit=30.0)
    out = run_one(scn, max_steps=300)
    assert out.reason == COLLISION and out.collision and not out.success
    assert out.min_clearance < 0 and out.min_obstacle_clearance < 0
    assert out.steps < 150


def test_timeout_when_time_limit_is_short():
    scn = corridor(length=20, width=4, time_limit=2.0)
    out = run_one(scn, max_steps=100)
    assert out.reason == TIMEOUT and not out.success and not out.collision
    assert out.steps == 20 and out.travel_time == pytest.approx(2.0)
    assert not out.truncated and not out.stuck


# Plain controllers with dwa_step's signature: they test the simulator's own logic (stuck
# detection, key-node following) independently of how well the DWA drives.
def _control(state, v_target, omega_target, config):
    v0, w0 = state.velocity[0], state.velocity[1]
    v = jnp.clip(v_target, v0 - config.a_max * config.dt, v0 + config.a_max * config.dt)
    w = jnp.clip(omega_target, w0 - config.alpha_max * config.dt,
                 w0 + config.alpha_max * config.dt)
    w = jnp.clip(w, -config.omega_max, config.omega_max)
    return DWAOutput(control=jnp.stack([v, w]).astype(jnp.float32), index=jnp.int32(-1),
                     n_admissible=jnp.int32(0), recovering=jnp.bool_(False),
                     predicted_clearance=jnp.float32(0.0))


def stand_still(params, config, state, local_goal, goal, world, obstacles):
    return _control(state, 0.0, 0.0, config)


def pursue(target_of):
    """Turn towards a target and drive at 0.5 m/s once facing it."""
    def controller(params, config, state, local_goal, goal, world, obstacles):
        d = target_of(local_goal, goal) - state.pose[:2]
        err = jnp.arctan2(jnp.sin(jnp.arctan2(d[1], d[0]) - state.pose[2]),
                          jnp.cos(jnp.arctan2(d[1], d[0]) - state.pose[2]))
        return _control(state, jnp.where(jnp.abs(err) < 0.2, 0.5, 0.0), 2.0 * err, config)
    return controller


def test_stuck_is_reported_beside_timeout_not_as_collision():
    scn = corridor(length=20, width=4, time_limit=15.0)
    still = SimOptions(controller=stand_still, stuck_window_s=10.0)
    out = run_one(scn, max_steps=200, options=still)
    assert out.reason == TIMEOUT and out.stuck and not out.collision
    assert out.max_stall_s == pytest.approx(15.0) and out.path_length == 0
    short = run_one(scn.with_(time_limit=9.0), max_steps=200, options=still)
    assert short.reason == TIMEOUT and not short.stuck  # 9 s < the 10 s window
    moving = SimOptions(controller=pursue(lambda local, goal: goal))
    out = run_one(scn.with_(time_limit=10.0), max_steps=200, options=moving)
    assert out.reason == TIMEOUT and not out.stuck and out.max_stall_s < 3.0


def test_key_node_following_turns_the_corner():
    # An L-shaped corridor, 2 m wide arms: the goal is round the corner; the route goes through
    # it. Heading for the key node the simulator hands over gets there; heading for the goal
    # drives into the inside corner's wall.
    occ = np.ones((28, 28), bool)
    occ[2:10, 2:26] = False   # horizontal arm, y in [0.5, 2.5] m
    occ[2:26, 18:26] = False  # vertical arm, x in [4.5, 6.5] m
    grid = Grid(occ, 0.25)
    scn = Scenario(grid=grid, start=(1.0, 1.5, 0.0), goal=(5.5, 6.0), time_limit=40.0)
    route = np.array([[5.5, 1.5], [5.5, 6.0]])
    # The paper's rule (lookahead 0, no line-of-sight skipping): the target is the key node
    # itself, reached on the corridor's centre line.
    follow = SimOptions(controller=pursue(lambda local, goal: local), line_of_sight=False)
    out = run_one(scn, route, max_steps=400, options=follow, params=P._replace(
        lookahead=jnp.float32(0.0)))
    assert out.reason == GOAL, out.reason
    assert out.min_static_clearance > 0.19  # 0.2 at the start, 0.5 m from the end wall
    # Our default: a carrot along the route and line-of-sight advances. The carrot leads the
    # robot round the inside of the corner (the pure-pursuit controller here has no clearance
    # term of its own), but it still gets there without contact.
    carrot = SimOptions(controller=pursue(lambda local, goal: local))
    out = run_one(scn, route, max_steps=400, options=carrot)
    assert out.reason == GOAL, out.reason
    assert out.min_static_clearance > 0.0
    direct = SimOptions(controller=pursue(lambda local, goal: goal))
    assert run_one(scn, route, max_steps=400, options=direct).reason == COLLISION


def test_visible_target_is_the_farthest_carrot_in_line_of_sight():
    # A 2 m pallet between the robot and most of its route, which runs up the line x = 7 m. The
    # carrots at 1, 0.75, 0.5 of a 3.2 m lookahead are hidden behind the pallet's corner; the
    # one at 0.25 is not. An independent check (exact segment-to-square distances) agrees.
    from jaxnav.dwa import static_world_from_grid
    from jaxnav.geometry import segment_distance_to_squares
    occ = np.zeros((40, 40), bool)
    occ[12:14, 12:20] = True  # x in [3, 5] m, y in [3, 3.5] m
    grid = Grid(occ, 0.25)
    world = static_world_from_grid(grid, subdivide=5)
    nodes = jnp.array([[7.0, 0.5], [7.0, 0.5]], jnp.float32)
    origin = jnp.array([7.0, 6.0], jnp.float32)
    xy = jnp.array([4.0, 4.2], jnp.float32)
    r = 0.3

    def target(lookahead):
        return np.asarray(visible_target(xy, nodes, jnp.int32(1), jnp.int32(0), origin,
                                         jnp.float32(lookahead), world, r))

    got = target(3.2)
    np.testing.assert_allclose(got, [7.0, 3.4], atol=1e-5)
    for y, ok in ((1.0, False), (1.8, False), (2.6, False), (3.4, True)):
        assert (segment_distance_to_squares(grid, (4.0, 4.2), (7.0, y), 1.0) >= r) == ok, y
    # Nothing in the way: the full carrot.
    np.testing.assert_allclose(target(1.0), [7.0, 3.2], atol=1e-5)
    # Nothing in sight at all (the robot boxed in, 0.45 m from the nearest wall): the full
    # carrot too.
    boxed = occ.copy()
    boxed[14:20, 13] = boxed[14:20, 19] = boxed[14, 13:20] = boxed[19, 13:20] = True
    world_boxed = static_world_from_grid(Grid(boxed, 0.25), subdivide=5)
    far = visible_target(xy, nodes, jnp.int32(1), jnp.int32(0), origin, jnp.float32(3.2),
                         world_boxed, r)
    np.testing.assert_allclose(np.asarray(far), [7.0, 1.0], atol=1e-5)


def test_stall_retarget_option_is_checked():
    for bad in (-1.0, float("nan"), True, "2"):
        with pytest.raises(ConfigError, match="stall_retarget_s"):
            SimOptions(stall_retarget_s=bad)
    assert SimOptions(stall_retarget_s=None).stall_retarget_s is None


def test_key_node_advance_rule():
    nodes = jnp.array([[2.0, 0.0], [2.0, 2.0], [4.0, 2.0]])
    start = jnp.array([0.0, 0.0])

    def adv(i, xy, switch=0.5):
        return int(advance_key_node(jnp.int32(i), jnp.array(xy), nodes, jnp.int32(3), start,
                            jnp.float32(switch)))
    assert adv(0, [1.0, 0.0]) == 0  # on the way, not close
    assert adv(0, [1.6, 0.1]) == 1  # within the switch distance
    assert adv(0, [2.1, -0.8]) == 1  # past it (beyond the node along start -> node)
    assert adv(1, [2.0, 1.0]) == 1
    assert adv(1, [2.3, 2.2]) == 2
    assert adv(2, [4.0, 2.0]) == 2  # never beyond the last node (the goal)
    # only n real nodes count
    assert int(advance_key_node(jnp.int32(1), jnp.array([2.0, 2.0]), nodes, jnp.int32(2), start,
                        jnp.float32(0.5))) == 1


def test_start_touching_an_obstacle_is_a_collision_at_step_zero():
    o = ObstacleSpec("static", (1.5, 1.5), radius=0.3)
    scn = corridor(length=12, width=4, obstacles=[o], time_limit=5.0)
    out = run_one(scn, max_steps=20)
    assert out.reason == COLLISION and out.steps == 0 and out.path_length == 0


def test_batch_shapes_and_masks(room):
    scns, routes, _ = room
    shapes = batch_shapes(scns, routes, multiple=8)
    assert shapes["map"] == (24, 24) and shapes["key_nodes"] == 8
    b = batch_scenarios(scns[:3], routes[:3], CFG, shapes=shapes)
    assert b.key_nodes.shape == (3, 8, 2) and b.key_mask.sum(axis=1).tolist() == [2, 2, 2]
    assert np.all(b.key_nodes[:, 2:] == b.key_nodes[:, 1:2])  # padded with the goal
    assert b.blocked_left.shape == (3, 24, 24) and b.tracks.kind.shape == (3, CFG.max_obstacles)
    assert b.step_limit.tolist() == [200, 200, 200]
    with pytest.raises(ConfigError, match="exceeds the batch shape"):
        batch_scenarios(scns[:1], routes[:1], CFG, shapes={**shapes, "map": (10, 10)})
