"""Route agents: positions at and between control steps against hand-computed cases, the yield
rule on hand-built cases, in an episode, and the load-time checks of a route."""

import copy
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxnav.dwa.types import DWAConfig, DWAParams
from jaxnav.errors import ScenarioError
from jaxnav.grid import Grid
from jaxnav.sim.batching import batch_scenarios
from jaxnav.sim.driver import simulate_batch_jit
from jaxnav.sim.obstacle_clearance import swept_obstacle_gaps
from jaxnav.sim.obstacles import (
    AgentState,
    obstacle_positions,
    obstacle_velocities,
    obstacles_present,
    sense,
    tracks_from_specs,
    yield_holds,
)
from jaxnav.sim.scenario import ObstacleSpec, Scenario, load_scenario
from jaxnav.sim.types import SimOptions

DT = 0.1
# An L: 3 m east, then 4 m south (+y), at 0.5 m/s from t = 2 s.
L_ROUTE = ObstacleSpec("route", (1.0, 1.0), radius=0.3, waypoints=((1.0, 1.0), (4.0, 1.0),
                                                                   (4.0, 5.0)),
                       speed=0.5, appear_at=2.0, at_end="vanish")
STAY = ObstacleSpec("route", (0.0, 0.0), radius=0.3, waypoints=((0.0, 0.0), (2.0, 0.0)),
                    speed=1.0, at_end="stay")


def agents(held, k=3):
    h = np.zeros(k, np.int32)
    h[:len(held)] = held
    return AgentState(jnp.asarray(h), jnp.ones(k, bool))


@pytest.fixture
def tracks():
    return jax.tree.map(jnp.asarray, tracks_from_specs([L_ROUTE, STAY], 3, 4))


@pytest.mark.parametrize("t,expected,present", [
    (0.0, (1.0, 1.0), False),     # before appear_at: absent (placed at its start)
    (2.0, (1.0, 1.0), True),      # appears at its first waypoint
    (4.0, (2.0, 1.0), True),      # 1 m along
    (8.0, (4.0, 1.0), True),      # exactly at the corner
    (9.0, (4.0, 1.5), True),      # 0.5 m past the corner
    (15.9, (4.0, 4.95), True),    # 0.05 m before the end
    (16.0, (4.0, 5.0), False),    # at the end: vanished
    (30.0, (4.0, 5.0), False),
])
def test_route_positions_hand_computed(tracks, t, expected, present):
    pos = np.asarray(obstacle_positions(tracks, t))
    np.testing.assert_allclose(pos[0], expected, atol=1e-5)
    assert bool(obstacles_present(tracks, t)[0]) == present


def test_stay_keeps_the_agent_at_its_end(tracks):
    for t in (2.0, 3.0, 50.0):
        np.testing.assert_allclose(np.asarray(obstacle_positions(tracks, t))[1], (2.0, 0.0),
                                   atol=1e-6)
        assert bool(obstacles_present(tracks, t)[1])
    np.testing.assert_allclose(np.asarray(obstacle_velocities(tracks, 5.0))[1], 0.0)
    np.testing.assert_allclose(np.asarray(obstacle_velocities(tracks, 1.0))[1], (1.0, 0.0))


def test_held_steps_delay_the_agent(tracks):
    # 10 held steps = 1 s: at t = 9 s the L agent is where it would be at 8 s, the corner.
    pos = np.asarray(obstacle_positions(tracks, 9.0, agents([10]), DT))
    np.testing.assert_allclose(pos[0], (4.0, 1.0), atol=1e-5)
    v = np.asarray(obstacle_velocities(tracks, 9.0, agents([10]), DT))
    np.testing.assert_allclose(v[0], (0.0, 0.5), atol=1e-6)  # at a waypoint: the next segment
    still = AgentState(jnp.asarray([10, 0, 0], jnp.int32), jnp.asarray([False, True, True]))
    np.testing.assert_allclose(np.asarray(obstacle_velocities(tracks, 9.0, still, DT))[0], 0.0)


def test_yield_rule_hand_built():
    def holds(robot, reactive=True, gap=1.0, t=0.0):
        o = ObstacleSpec("route", (0.0, 0.0), radius=0.3, waypoints=((0.0, 0.0), (10.0, 0.0)),
                         speed=1.0, reactive=reactive, yield_gap=gap)
        tr = jax.tree.map(jnp.asarray, tracks_from_specs([o], 1))
        return bool(yield_holds(tr, t, AgentState(jnp.zeros(1, jnp.int32), jnp.ones(1, bool)),
                                jnp.asarray(robot, jnp.float32), 0.3, DT)[0])
    reach = 0.3 + 0.3 + 1.0
    assert holds((reach - 0.01, 0.0))             # close ahead
    assert not holds((reach + 0.01, 0.0))         # just beyond reach
    assert not holds((-0.5, 0.0))                 # behind it
    assert not holds((0.0, 1.0))                  # beside it: (r - p).u = 0
    assert holds((0.1, 1.2))                      # ahead and to the side, within reach
    assert not holds((1.0, 0.0), reactive=False)  # a non-reactive agent never holds
    assert not holds((0.7, 0.0), gap=0.0)         # the gap counts: reach 0.6 without it
    assert not holds((1.0, 0.0), t=11.0)          # at its end (stays): nothing to hold


def test_swept_gap_catches_a_pass_between_steps():
    # A crossing agent passes through the robot's chord between two control steps.
    o = ObstacleSpec("route", (1.0, -1.0), radius=0.2, waypoints=((1.0, -1.0), (1.0, 3.0)),
                     speed=10.0)
    tr = jax.tree.map(jnp.asarray, tracks_from_specs([o], 1))
    ag = AgentState(jnp.zeros(1, jnp.int32), jnp.ones(1, bool))
    xy0, xy1 = jnp.asarray([0.5, 0.0]), jnp.asarray([1.5, 0.0])
    # At t = 0.05 the agent is at (1, -0.5); at 0.15 at (1, 0.5): both ends 0.3+ away...
    at_ends = [np.hypot(*(np.asarray(p) - np.asarray(q))) - 0.2 for p, q in
               ((xy0, obstacle_positions(tr, 0.05)[0]), (xy1, obstacle_positions(tr, 0.15)[0]))]
    assert min(at_ends) > 0.3
    g = float(swept_obstacle_gaps(xy0, xy1, 10.0, 0.0, 0.05, DT, tr, ag, jnp.zeros(1, bool))[0])
    assert g == pytest.approx(-0.2, abs=1e-5)  # ... but they meet at (1, 0) at t = 0.1
    held = float(swept_obstacle_gaps(xy0, xy1, 10.0, 0.0, 0.05, DT, tr, ag,
                                     jnp.ones(1, bool))[0])
    assert held == pytest.approx(0.5 - 0.2, abs=1e-5)  # held at (1, -0.5): 0.5 from the chord


def test_swept_gap_around_a_corner_and_at_the_end():
    # The agent turns a corner within the step; the robot stands at the corner's outside.
    o = ObstacleSpec("route", (0.0, 0.0), radius=0.1, waypoints=((0.0, 0.0), (1.0, 0.0),
                                                                 (1.0, 1.0)),
                     speed=1.0, at_end="stay")
    tr = jax.tree.map(jnp.asarray, tracks_from_specs([o], 1))
    ag = AgentState(jnp.zeros(1, jnp.int32), jnp.ones(1, bool))
    robot = jnp.asarray([1.3, -0.3])
    # Over [0.95, 1.05] s the agent goes (0.95, 0) -> (1, 0) -> (1, 0.05): closest at the corner.
    g = float(swept_obstacle_gaps(robot, robot, 0.0, 0.0, 0.95, DT, tr, ag, jnp.zeros(1, bool))[0])
    assert g == pytest.approx(np.hypot(0.3, 0.3) - 0.1, abs=1e-5)
    # Standing at its end (stay) from t = 2 s: the gap to (1, 1).
    g = float(swept_obstacle_gaps(robot, robot, 0.0, 0.0, 5.0, DT, tr, ag, jnp.zeros(1, bool))[0])
    assert g == pytest.approx(np.hypot(0.3, 1.3) - 0.1, abs=1e-5)


def test_sensing_through_racks_is_blocked():
    grid = Grid.from_rows(["........", "...@@...", "........"], 1.0)
    from jaxnav.sim.clearance import row_blocked_neighbours
    _, right = row_blocked_neighbours(grid.occupancy)
    specs = [ObstacleSpec("static", (6.5, 2.5), radius=0.3),   # behind the rack
             ObstacleSpec("static", (6.5, 0.5), radius=0.3)]   # along the open row
    tr = jax.tree.map(jnp.asarray, tracks_from_specs(specs, 2))
    seen = sense(tr, 0.0, jnp.asarray([1.5, 0.5]), 10.0, None, DT, jnp.asarray(right),
                 jnp.float32(1.0))
    assert list(np.asarray(seen.mask)) == [False, True]
    ranged = sense(tr, 0.0, jnp.asarray([1.5, 0.5]), 10.0)
    assert list(np.asarray(ranged.mask)) == [True, True]


def corridor_scenario(reactive):
    """A 16 m corridor: the robot drives east, an agent walks west towards it, head-on."""
    rows = ["#" * 18] + ["#" + "." * 16 + "#"] * 3 + ["#" * 18]
    grid = Grid.from_rows([r.replace("#", "@") for r in rows], 1.0)
    agent = ObstacleSpec("route", (15.5, 2.5), radius=0.3, waypoints=((15.5, 2.5), (1.5, 2.5)),
                         speed=0.6, reactive=reactive, yield_gap=1.0)
    return Scenario(grid=grid, start=(2.5, 2.5, 0.0), goal=(14.5, 2.5), obstacles=(agent,),
                    time_limit=40.0, name="head-on")


def run(scn, steps=300):
    cfg = DWAConfig.improved(n_v=5, n_omega=7, max_obstacles=1)
    b = batch_scenarios([scn], [np.asarray([scn.goal])], cfg)
    out = simulate_batch_jit(DWAParams.default(), cfg, b, max_steps=steps,
                             options=SimOptions(), keep_trajectory=True)
    return jax.tree.map(lambda x: np.asarray(x)[0], out)


def test_a_reactive_agent_holds_in_an_episode_and_replays_by_the_rule():
    out = run(corridor_scenario(reactive=True))
    n = int(out.steps)
    traj, obst = out.trajectory[:n + 1], out.obstacle_rows[:n + 1, 0]
    # Replay the rule in NumPy from the printed rows.
    s, held = 0.0, 0
    for k in range(n):
        p = np.array([15.5 - min(s, 14.0), 2.5])
        np.testing.assert_allclose(obst[k], p, atol=1e-4)
        r = traj[k, 1:3]
        hold = np.hypot(*(r - p)) < 0.3 + 0.3 + 1.0 and (r - p) @ np.array([-1.0, 0.0]) > 0
        held += hold
        s = 0.6 * DT * (k + 1 - held)
    assert held > 0  # it did give way
    assert not out.collision


def test_a_non_reactive_agent_never_holds():
    out = run(corridor_scenario(reactive=False), steps=120)
    n = int(out.steps)
    xs = out.obstacle_rows[:n + 1, 0, 0]
    np.testing.assert_allclose(np.diff(xs), -0.06, atol=1e-4)
    if out.collision:  # the robot cannot dodge in a 3 m corridor only by luck; if hit, say so
        assert out.collision_at_fault == (abs(out.trajectory[n - 1, 4]) > 0.05)


# ---------------------------------------------------------------------------- load errors
GOOD = {
    "format": "jaxnav-scenario/1",
    "map": {"rows": ["#######", "#.....#", "#.....#", "#..#..#", "#.....#", "#######"],
            "resolution": 1.0},
    "start": {"x": 1.5, "y": 1.5, "theta": 0.0}, "goal": {"x": 5.5, "y": 4.5},
    "obstacles": [{"kind": "route", "waypoints": [[1.5, 4.5], [5.5, 4.5], [5.5, 1.5]],
                   "speed": 0.5, "radius": 0.3, "reactive": True, "yield_gap": 0.5}],
    "time_limit": 30.0,
}


def test_a_good_route_loads_and_round_trips(tmp_path):
    from jaxnav.sim.scenario import save_scenario
    f = tmp_path / "s.json"
    f.write_text(json.dumps(GOOD))
    scn = load_scenario(f)
    o = scn.obstacles[0]
    assert o.kind == "route" and o.reactive and o.yield_gap == 0.5 and o.at_end == "stay"
    assert o.route_length == pytest.approx(7.0)
    back = load_scenario(save_scenario(scn, tmp_path / "t.json"))
    assert back.obstacles == scn.obstacles


@pytest.mark.parametrize("key,value,field,words", [
    ("waypoints", [[1.5, 4.5], [3.5, 2.5]], "obstacles[0].waypoints", "segment 0"),
    ("waypoints", [[1.5, 4.5], [5.5, 4.5], [5.5, 0.2]], "obstacles[0].waypoints", "segment 1"),
    ("waypoints", [], "obstacles[0].waypoints", "non-empty"),
    ("waypoints", [[1.5]], "obstacles[0].waypoints[0]", "two numbers"),
    ("speed", -1.0, "obstacles[0].speed", ">= 0"),
    ("at_end", "fly", "obstacles[0].at_end", "stay, vanish"),
    ("reactive", 1, "obstacles[0].reactive", "true or false"),
    ("yield_gap", -0.5, "obstacles[0].yield_gap", ">= 0"),
    ("position", [1.0, 1.0], "obstacles[0].position", "unknown key"),
    ("radius", 0.6, "obstacles[0].waypoints", "overlaps"),  # a wider disc touches the walls
])
def test_bad_routes_name_the_obstacle_and_the_segment(tmp_path, key, value, field, words):
    d = copy.deepcopy(GOOD)
    d["obstacles"][0][key] = value
    f = tmp_path / "bad.json"
    f.write_text(json.dumps(d))
    with pytest.raises(ScenarioError) as e:
        load_scenario(f)
    assert e.value.field == field, str(e.value)
    assert words in e.value.problem, str(e.value)
