"""Scenario generator (seeded, valid, obstacles meet the planned path) and episode figures."""

import itertools
import math

import numpy as np
import pytest
from PIL import Image

from jaxnav.dwa.types import DWAConfig
from jaxnav.errors import ConfigError
from jaxnav.sim import load_scenario, scenario_to_dict, simulate
from jaxnav.sim.generator import generate_scenarios, write_scenarios
from jaxnav.sim.scenario import scenario_from_dict, static_clearance


@pytest.fixture(scope="module")
def warehouse():
    return generate_scenarios("warehouse", 3, seed=7, size_m=(14, 14))


def test_reproducible_and_independent_of_count(warehouse):
    again = generate_scenarios("warehouse", 2, seed=7, size_m=(14, 14))
    assert [scenario_to_dict(s) for s in again] == [scenario_to_dict(s) for s in warehouse[:2]]
    other = generate_scenarios("warehouse", 1, seed=8, size_m=(14, 14))
    assert scenario_to_dict(other[0]) != scenario_to_dict(warehouse[0])


def test_scenarios_are_valid_and_in_range(warehouse):
    for s in warehouse:
        scenario_from_dict(scenario_to_dict(s))  # passes every file check
        assert 1 <= len(s.obstacles) <= 4
        assert static_clearance(s.grid, s.start[:2]) >= 0.3
        assert math.dist(s.start[:2], s.goal) >= 0.6 * 14 * 0.8 ** 3 - 1e-9
        for o in s.obstacles:
            assert o.kind in ("linear", "sinusoidal")
            assert 0.2 - 1e-9 <= math.hypot(*o.velocity) <= 0.8 + 1e-9
            assert 0.25 - 1e-3 <= o.radius <= 0.4 + 1e-3
            # never appears on the robot's start
            assert math.dist(o.position_at(o.appear_at), s.start[:2]) > o.radius + 0.3


def _polyline_distance(p, pts):
    best = math.inf
    for a, b in itertools.pairwise(pts):
        ab = b - a
        t = np.clip(np.dot(p - a, ab) / max(np.dot(ab, ab), 1e-12), 0, 1)
        best = min(best, float(np.hypot(*(p - (a + t * ab)))))
    return best


def test_obstacles_meet_the_planned_path():
    # Crossing obstacles (linear or weaving) pass through the route; head-on ones are offset
    # sideways by design (generator docstring) so that they reach 0.05-0.35 m into the corridor
    # of a robot that keeps to its line -- it would touch them -- and leave room on one side.
    from jaxnav.sim.api import global_plans
    scenarios, labels = generate_scenarios("warehouse", 3, seed=7, size_m=(14, 14),
                                           with_labels=True)
    seen = set()
    # The route the generator times the meetings on: the improved pipeline's global plan.
    for s, what, pl in zip(scenarios, labels, global_plans(scenarios, "improved")):
        route = np.vstack([s.start[:2], pl.key_nodes, s.goal])
        assert len(what) == len(s.obstacles)
        for o, motion in zip(s.obstacles, what):
            seen.add(motion)
            times = np.arange(o.appear_at, s.time_limit, 0.05)
            d = min(_polyline_distance(o.position_at(t), route) for t in times)
            if motion in ("crossing", "weaving"):
                assert d < 0.05, (s.name, motion, o, d)
            else:
                assert motion in ("head_on", "weaving_head_on"), motion
                # its disc overlaps the corridor of a robot (radius 0.3) on the route
                assert d < o.radius + 0.3 - 0.04, (s.name, motion, o, d)
    assert seen & {"head_on", "weaving_head_on"} and seen & {"crossing", "weaving"}


def test_uniform_kind_and_bad_arguments():
    (s,) = generate_scenarios("uniform", 1, seed=3, n_obstacles=(2, 2))
    assert s.grid.shape == (20, 20) and s.grid.resolution == 1.0 and len(s.obstacles) == 2
    with pytest.raises(ConfigError):
        generate_scenarios("barnyard", 1, 0)
    with pytest.raises(ConfigError):
        generate_scenarios("uniform", 1, 0, speed=(0.8, 0.2))


def test_write_and_load(tmp_path, warehouse):
    paths = write_scenarios(warehouse[:2], tmp_path / "rows")
    assert [p.name for p in paths] == [f"{s.name}.json" for s in warehouse[:2]]
    for p, s in zip(paths, warehouse):
        assert scenario_to_dict(load_scenario(p)) == scenario_to_dict(s)
    paths = write_scenarios(warehouse[:1], tmp_path / "files", map_as="file")
    assert paths[0].with_suffix(".map").is_file()
    back = load_scenario(paths[0])
    assert np.array_equal(back.grid.occupancy, warehouse[0].grid.occupancy)


def test_plot_and_animation(tmp_path, warehouse):
    from jaxnav.viz.episode import animate_episode, plot_episode
    s = warehouse[0].with_(time_limit=4.0)
    (r,) = simulate([s], config=DWAConfig.improved(n_v=5, n_omega=7, horizon=10))
    png = plot_episode(r, s, tmp_path / "ep.png")
    with Image.open(png) as im:
        assert im.size[0] > 300 and im.size[1] > 300
    gif = animate_episode(r, s, tmp_path / "ep.gif", max_frames=6)
    with Image.open(gif) as im:
        assert im.n_frames == 6


def test_lateral_room_samples_and_coarse_cells():
    from jaxnav.grid import Grid
    from jaxnav.sim.generator import _free_runs, _lateral_room
    occ = np.zeros((20, 20), bool)
    occ[:, 15] = True  # a wall 3.75-4.0 m from x = 0
    g = Grid(occ, 0.25)
    route = np.array([[1.0, 1.0], [1.0, 4.0]])  # up the x = 1 m line
    # sampled every 1/16 m: the last free sample before the wall at x = 3.75 m, and before the
    # map's edge at x = 0 (x = 0 itself is inside the map)
    assert _lateral_room(g, route, 0.0, 3.0, -1.0) == pytest.approx(2.6875)
    assert _lateral_room(g, route, 0.0, 3.0, 1.0) == pytest.approx(1.0)
    # cells larger than 4x the look-ahead: nothing is sampled, the whole look-ahead is free
    big = Grid(np.zeros((4, 4), bool), 13.0)
    np.testing.assert_array_equal(
        _free_runs(big, np.array([[6.5, 6.5]]), np.array([[1.0, 0.0]]), 3.0), [3.0])
    assert _lateral_room(big, np.array([[6.5, 6.5], [40.0, 6.5]]), 0.0, 10.0, 1.0) == 3.0
