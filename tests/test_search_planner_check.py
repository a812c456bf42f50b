"""The motion-law fit of the search-planner experiment (experiments/search_planner_check.py) against
the scenario's own motion law: what its findings in docs/measurements/navigation.md rest on."""

import sys
from pathlib import Path

import numpy as np
import pytest

from jaxnav.sim.scenario import ObstacleSpec

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "experiments"))
from search_planner_check import fit_motion  # noqa: E402


def _track(spec, t_now, span, noise=(0.0, 0.0), seed=0):
    """Rows (t, x, y, vx, vy) every 0.1 s over the last ``span`` seconds, as the script senses."""
    rng = np.random.default_rng(seed)
    eps = 1e-4
    rows = []
    for t in np.arange(t_now - span, t_now + 1e-9, 0.1):
        p = spec.position_at(t) + rng.normal(0.0, noise[0], 2)
        v = (spec.position_at(t + eps) - spec.position_at(t - eps)) / (2 * eps)
        rows.append((t, *p, *(v + rng.normal(0.0, noise[1], 2))))
    return np.array(rows)


WEAVE = ObstacleSpec(kind="sinusoidal", position=(2.0, 1.0), velocity=(0.5, -0.2), radius=0.3,
                     amplitude=0.6, period=5.5)
LINE = ObstacleSpec(kind="linear", position=(2.0, 1.0), velocity=(-0.4, 0.3), radius=0.3)


@pytest.mark.parametrize("span", [0.6, 1.5, 4.0])
def test_an_exact_track_identifies_the_weave(span):
    t_now = 7.3
    f = fit_motion(_track(WEAVE, t_now, span), t_now)
    tt = t_now + np.arange(1, 81) * 0.1
    truth = np.array([WEAVE.position_at(t) for t in tt])
    assert np.abs(f(tt) - truth).max() < 1e-3
    # the momentary velocity misses it by decimetres over the 8 s: the test can tell them apart
    h = _track(WEAVE, t_now, span)
    momentary = h[-1, 1:3] + np.outer(tt - t_now, h[-1, 3:5])
    assert np.hypot(*(momentary - truth).T).max() > 0.3


def test_a_straight_track_stays_straight_and_a_short_one_is_momentary():
    t_now = 4.0
    tt = t_now + np.arange(1, 51) * 0.1
    truth = np.array([LINE.position_at(t) for t in tt])
    for span in (0.2, 2.0):  # 0.2 s: shorter than min_span, the momentary velocity
        assert np.abs(fit_motion(_track(LINE, t_now, span), t_now)(tt) - truth).max() < 1e-6
    short = _track(WEAVE, t_now, 0.2)
    expect = short[-1, 1:3] + np.outer(tt - t_now, short[-1, 3:5])
    np.testing.assert_allclose(fit_motion(short, t_now)(tt), expect)


def test_with_noise_a_straight_track_is_not_given_a_sway():
    t_now = 6.0
    noise = (0.02, 0.05)
    h = _track(LINE, t_now, 3.0, noise, seed=3)
    tt = t_now + np.arange(1, 31) * 0.1
    expect = h[-1, 1:3] + np.outer(tt - t_now, h[-1, 3:5])  # the momentary (noisy) line
    np.testing.assert_allclose(fit_motion(h, t_now, noise=noise)(tt), expect)


def test_a_sway_wider_than_max_amp_is_not_trusted():
    # 1.9 m of sway at 45 degrees: 1.34 m along each axis, 1.9 m along the sway
    wide = ObstacleSpec(kind="sinusoidal", position=(2.0, 1.0), velocity=(0.5, 0.5),
                        radius=0.3, amplitude=1.9, period=12.0)
    t_now = 6.0
    h = _track(wide, t_now, 2.0)
    tt = t_now + np.arange(1, 31) * 0.1
    momentary = h[-1, 1:3] + np.outer(tt - t_now, h[-1, 3:5])
    np.testing.assert_allclose(fit_motion(h, t_now, max_amp=1.5)(tt), momentary)
    truth = np.array([wide.position_at(t) for t in tt])
    assert np.abs(fit_motion(h, t_now, max_amp=2.5)(tt) - truth).max() < 1e-3


# --------------------------------------------------------------- route agents (traffic family)
def _traffic_scenario(obstacles, start=(1.5, 1.5, 0.0), goal=(8.5, 1.5), time_limit=30.0):
    from jaxnav.sim.scenario import scenario_from_dict
    rows = ["#" * 12] + ["#" + "." * 10 + "#"] * 4 + ["#" * 12]
    return scenario_from_dict({
        "format": "jaxnav-scenario/1", "map": {"rows": rows, "resolution": 1.0},
        "start": {"x": start[0], "y": start[1], "theta": start[2]},
        "goal": {"x": goal[0], "y": goal[1]}, "robot": {"radius": 0.3},
        "obstacles": obstacles, "time_limit": time_limit})


AGENT = {"kind": "route", "waypoints": [[2.0, 2.5], [6.0, 2.5], [6.0, 4.5], [9.5, 4.5]],
         "speed": 0.8, "radius": 0.3, "appear_at": 0.35, "at_end": "vanish", "reactive": True,
         "yield_gap": 0.5}


def test_a_reactive_agent_holds_while_the_robot_stands_close_ahead():
    from search_planner_check import TrueObstacles
    truth = TrueObstacles(_traffic_scenario([AGENT]), 0.1)
    for k in range(4):  # absent until 0.35 s: nothing to hold
        assert not truth.step(k * 0.1, (3.0, 2.5))[0]
    here = truth.position(0, 0.4)
    np.testing.assert_allclose(here, (2.0 + 0.8 * 0.05, 2.5))
    for k in range(4, 30):  # the robot stands 0.96 m ahead, within 0.3 + 0.3 + 0.5: it holds
        assert truth.step(k * 0.1, (3.0, 2.5))[0]
        np.testing.assert_allclose(truth.position(0, (k + 1) * 0.1), here)
        np.testing.assert_allclose(truth.velocity(0, (k + 1) * 0.1), 0.0)
    assert truth.held[0] == 26
    assert not truth.step(3.0, (1.0, 2.5))[0]  # behind it: it walks on
    np.testing.assert_allclose(truth.velocity(0, 3.1), (0.8, 0.0))
    assert not truth.step(3.1, (3.0, 4.0))[0]  # 1.5 m to the side: beyond its reach


def test_route_agents_move_as_the_simulator_moves_them():
    """The replay against jaxnav.sim.obstacles (float32) along a hand-made robot path."""
    import jax.numpy as jnp
    from search_planner_check import TrueObstacles

    from jaxnav.sim import obstacles as ob
    other = {**AGENT, "waypoints": [[9.0, 1.5], [3.0, 1.5]], "reactive": False,
             "at_end": "stay", "appear_at": 0.0, "speed": 0.6}
    scn = _traffic_scenario([AGENT, other])
    truth = TrueObstacles(scn, 0.1)
    tracks = ob.tracks_from_specs(scn.obstacles, 4)
    agents = ob.initial_agents(tracks)
    robot = lambda k: (2.6 + 0.0173 * k, 2.5 + (0.5 if 50 <= k < 60 else 0.0)  # noqa: E731
                     - (1.3 if k >= 80 else 0.0))  # then out of its way: it walks to its end
    held_any = False
    for k in range(200):
        t = k * 0.1
        pos = np.asarray(ob.obstacle_positions(tracks, jnp.float32(t), agents, 0.1))
        vel = np.asarray(ob.obstacle_velocities(tracks, jnp.float32(t), agents, 0.1))
        there = np.asarray(ob.obstacles_present(tracks, jnp.float32(t), agents, 0.1))
        for i in range(2):
            assert truth.present(i, t) == there[i], (k, i)
            if there[i]:
                np.testing.assert_allclose(truth.position(i, t), pos[i], atol=1e-4)
                np.testing.assert_allclose(truth.velocity(i, t), vel[i], atol=1e-4)
        hold = truth.step(t, robot(k))
        ref = np.asarray(ob.yield_holds(tracks, jnp.float32(t), agents,
                                        jnp.asarray(robot(k), jnp.float32), 0.3, 0.1))
        np.testing.assert_array_equal(hold, ref[:2])
        held_any |= bool(hold[0])
        agents = ob.advance_agents(tracks, jnp.float32(t), agents,
                                   jnp.asarray(robot(k), jnp.float32), 0.3, 0.1)
    assert held_any and not truth.present(0, 19.9) and truth.present(1, 19.9)


def test_an_episode_among_route_agents_verifies(tmp_path):
    from search_planner_check import run_episode

    from jaxnav.sim.scenario import save_scenario
    crossing = {**AGENT, "waypoints": [[5.5, 4.5], [5.5, 1.4]], "appear_at": 0.0,
                "at_end": "stay", "speed": 0.3}
    path = save_scenario(_traffic_scenario([crossing], time_limit=20.0), tmp_path / "s.json")
    r = run_episode(str(path), 4.0, 30, 5, 0.1, 0.0, 5.0, 0.0)
    assert r["verified"], r.get("verify_problems")
    assert len(r["obstacles"]) == len(r["trajectory"])
    assert r["collision_at_fault"] is (r["collision"] and r["contact"]["at_fault"])
