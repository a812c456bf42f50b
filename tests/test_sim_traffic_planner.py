"""The improved planner's traffic rules on hand-built cases: blind-corner caution, giving way to
a moving obstacle's path, and stepping out of the way of an agent that stopped for the robot."""

import math

import jax.numpy as jnp
import numpy as np
import pytest

from jaxnav.dwa.types import DWAConfig, DWAParams, Obstacles
from jaxnav.dwa.world import static_world_from_grid
from jaxnav.grid import Grid
from jaxnav.sim.clearance import row_blocked_neighbours
from jaxnav.sim.rules import (
    BLIND_STOP_BUFFER_M,
    GIVE_WAY_CORRIDOR_M,
    STEP_ASIDE_GAP_M,
    blind_corner_speed,
    give_way_speed,
    step_aside_target,
)

CFG = DWAConfig.improved()
P = DWAParams.default()


def corridor_with_side_aisle(side_aisle: bool):
    """A 2 m corridor (y 1..3) along x at 1 m cells, walls above and below; with
    ``side_aisle`` a gap in the lower wall at x = 6 opening onto a free area below."""
    occ = np.zeros((9, 14), bool)
    occ[0, :] = True
    occ[3, :] = True
    if side_aisle:
        occ[3, 6] = False
    return Grid(occ, 1.0)


def speeds(grid, xy):
    world = static_world_from_grid(grid)
    _, right = row_blocked_neighbours(grid.occupancy)
    nodes = jnp.asarray([[12.5, 2.0]], jnp.float32)
    return float(blind_corner_speed(jnp.asarray(xy, jnp.float32), nodes, jnp.int32(1),
                                    jnp.int32(0), jnp.asarray(xy, jnp.float32), world,
                                    jnp.asarray(right), jnp.float32(1.0), P, CFG))


def test_blind_corner_slows_before_a_hidden_side_aisle_only():
    assert speeds(corridor_with_side_aisle(False), (3.5, 2.0)) == pytest.approx(CFG.v_max)
    # The side aisle at x = 6.5 opens 3 m ahead, hidden behind the wall below the corridor: the
    # probe 1.5 m below the route there is free and out of sight.
    got = speeds(corridor_with_side_aisle(True), (3.5, 2.0))
    s = 3.0  # the nearest hidden probe point ahead, within BLIND_AHEAD_M
    expect = math.sqrt(0.2 ** 2 + 2 * CFG.a_max * (s - BLIND_STOP_BUFFER_M))
    assert got == pytest.approx(expect, rel=1e-4)
    assert got < CFG.v_max


def obstacles(pos, vel, radius=0.3):
    k = len(pos)
    return Obstacles(jnp.asarray(pos, jnp.float32), jnp.asarray(vel, jnp.float32),
                     jnp.full(k, radius, jnp.float32), jnp.ones(k, bool))


def give_way(obs, v=0.8):
    nodes = jnp.asarray([[20.0, 0.0]], jnp.float32)
    xy = jnp.zeros(2, jnp.float32)
    return float(give_way_speed(xy, jnp.asarray([v, 0.0], jnp.float32), nodes, jnp.int32(1),
                                jnp.int32(0), xy, obs, P, CFG))


def test_give_way_stops_short_of_a_crossing_path():
    # Crossing the route at x = 3 m, 2 m to the side, walking towards it at 1 m/s.
    got = give_way(obstacles([[3.0, -2.0]], [[0.0, 1.0]]))
    half = 0.3 + CFG.robot_radius + GIVE_WAY_CORRIDOR_M
    # the first route point inside its way: x = 3 - half rounded up to the 0.25 m grid
    s = math.ceil((3.0 - half) / 0.25) * 0.25
    assert got == pytest.approx(math.sqrt(2 * CFG.a_max * max(s - half, 0.0)), rel=1e-4)
    # Walking away from the route, or long past it: no limit.
    assert give_way(obstacles([[3.0, -2.0]], [[0.0, -1.0]])) == pytest.approx(CFG.v_max)
    assert give_way(obstacles([[3.0, 2.0]], [[0.0, 1.0]])) == pytest.approx(CFG.v_max)
    # Standing still: not a path (the DWA's clearance deals with it).
    assert give_way(obstacles([[3.0, -2.0]], [[0.0, 0.0]])) == pytest.approx(CFG.v_max)


def test_step_aside_from_an_agent_that_stopped_for_the_robot():
    grid = Grid(np.zeros((20, 20), bool), 1.0)
    world = static_world_from_grid(grid)
    xy = jnp.asarray([10.0, 10.0], jnp.float32)
    # It walked +x towards the robot and stopped 1.5 m before it.
    obs = obstacles([[8.5, 10.0]], [[0.0, 0.0]])
    found, spot = step_aside_target(xy, obs, jnp.asarray([[1.0, 0.0]], jnp.float32), world, CFG)
    assert bool(found)
    off = 0.3 + CFG.robot_radius + STEP_ASIDE_GAP_M
    assert abs(float(spot[0]) - 8.5) < 1e-5 and abs(abs(float(spot[1]) - 10.0) - off) < 1e-5
    # Behind it (it walked away from the robot), still walking, or far: nothing to do.
    for o, u in ((obs, [[-1.0, 0.0]]), (obstacles([[8.5, 10.0]], [[1.0, 0.0]]), [[1.0, 0.0]]),
                 (obstacles([[4.0, 10.0]], [[0.0, 0.0]]), [[1.0, 0.0]])):
        found, _ = step_aside_target(xy, o, jnp.asarray(u, jnp.float32), world, CFG)
        assert not bool(found)
    # Never seen walking (it stopped out of sight): assumed to come straight at the robot.
    found, _ = step_aside_target(xy, obs, jnp.zeros((1, 2), jnp.float32), world, CFG)
    assert bool(found)
