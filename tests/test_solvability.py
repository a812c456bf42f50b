"""The space-time reachability bounds (jaxnav.reproduce.solvability) against references: a
brute-force move kernel, scipy's binary dilation, closed-form arrival times, and the simulator."""

import math

import numpy as np
import pytest
from scipy import ndimage

from jaxnav.cli import main
from jaxnav.errors import ConfigError
from jaxnav.grid import Grid
from jaxnav.reproduce.solvability import (
    COLLISION,
    GOAL,
    TIMEOUT,
    _propagate,
    half_widths,
    motion_arrays,
    solvability,
    solvability_table,
    summarise,
)
from jaxnav.sim.scenario import ObstacleSpec, Scenario


def _kernel(reach_cells, optimistic):
    """Brute force: the displacement set as a (2R+1)^2 boolean structure."""
    r = int(reach_cells) + 2
    d = np.arange(-r, r + 1)
    dx, dy = np.meshgrid(d, d)
    if optimistic:
        dx, dy = np.maximum(np.abs(dx) - 1, 0), np.maximum(np.abs(dy) - 1, 0)
    return dx * dx + dy * dy <= reach_cells ** 2 + 1e-9


@pytest.mark.parametrize("reach", [1.0, 2.0, 2.5, 4.0])
@pytest.mark.parametrize("optimistic", [False, True])
def test_half_widths_are_the_kernel(reach, optimistic):
    k = _kernel(reach, optimistic)
    rows = k.any(axis=1)
    k = k[rows]
    w = half_widths(reach, optimistic)
    assert len(w) == k.shape[0]
    assert np.array_equal(w, (k.sum(axis=1) - 1) // 2)


def _reference(free, reach, n_steps, structure, h, dt, obstacles, goal):
    """The same propagation by full-grid binary dilation (scipy) and NumPy obstacle masks."""
    yc, xc = (np.mgrid[0:free.shape[0], 0:free.shape[1]] + 0.5) * h
    if not reach.any():
        return COLLISION, 0
    if (reach & goal).any():
        return GOAL, 0
    for k in range(n_steps):
        t = (k + 1) * dt
        ok = free.copy()
        for o, need in obstacles:
            if t >= o.appear_at:
                c = o.position_at(t)
                ok &= (xc - c[0]) ** 2 + (yc - c[1]) ** 2 >= need * need
        reach = ndimage.binary_dilation(reach, structure=structure) & ok
        if not reach.any():
            return COLLISION, k + 1
        if (reach & goal).any():
            return GOAL, k + 1
    return TIMEOUT, n_steps


def _arrays(obstacles):
    """The kernel's obstacle arguments for (spec, needed centre distance) pairs."""
    p0, v, amp, period, normal, _radii, appear = motion_arrays([o for o, _ in obstacles])
    need2 = np.array([n * n for _, n in obstacles], float)
    return p0, v, amp, period, normal, need2, appear


@pytest.mark.parametrize("seed", range(6))
def test_propagation_equals_binary_dilation(seed):
    rng = np.random.default_rng(seed)
    h, dt = 0.1, 0.1
    free = rng.random((40, 50)) > 0.25
    free = ndimage.binary_opening(free)
    obstacles = [(ObstacleSpec("sinusoidal", tuple(rng.uniform(0, 5, 2)),
                               tuple(rng.uniform(-0.6, 0.6, 2)), 0.3, amplitude=0.5, period=3.0,
                               appear_at=float(rng.uniform(0, 3))), 0.6),
                 (ObstacleSpec("linear", tuple(rng.uniform(0, 5, 2)),
                               tuple(rng.uniform(-0.6, 0.6, 2)), 0.3), 0.7)]
    goal = np.zeros_like(free)
    goal[rng.integers(0, 40), rng.integers(0, 50)] = True
    for optimistic, reach_cells in ((False, 1.0), (True, 1.0), (False, 2.0)):
        reach = np.zeros_like(free)
        ys, xs = np.nonzero(free)
        i = rng.integers(len(ys))
        reach[ys[i], xs[i]] = True
        structure = _kernel(reach_cells, optimistic)
        want = _reference(free, reach.copy(), 60, structure, h, dt, obstacles, goal)
        got = _propagate(free, reach.copy(), 0, 60, half_widths(reach_cells, optimistic), h, dt,
                         *_arrays(obstacles), goal)
        assert tuple(int(x) for x in got) == want


def _room(w=20, h=8, res=0.25):
    occ = np.zeros((h, w), bool)
    return Grid(occ, res)


def test_open_room_arrival_times_bracket_the_straight_line():
    g = _room(40, 12)  # 10 x 3 m
    scn = Scenario(grid=g, start=(1.0, 1.5, 0.0), goal=(8.0, 1.6), time_limit=30.0,
                   goal_tolerance=0.3)
    s = solvability(scn)
    assert s.optimistic == s.lattice == "goal"
    d = math.hypot(7.0, 0.1) - 0.3
    best = math.ceil(d / 0.1 - 1e-9) * 0.1  # a point at 1 m/s, sampled every 0.1 s
    assert s.optimistic_goal_time <= best + 1e-9 <= s.lattice_goal_time + 1e-9
    assert s.lattice_goal_time <= best + 0.5  # nearly straight: lattice moves of 2 cells
    assert s.optimistic_goal_time >= best / 1.5 - 0.1  # the bound's optimism: <= 1.5x speed
    short = solvability(scn.with_(time_limit=best / 2))
    assert short.optimistic == short.lattice == "timeout"


def _corridor(obstacle, time_limit=40.0):
    """A 12 m long, 1 m wide corridor (rows of 0.25 m cells; walls above and below)."""
    occ = np.ones((6, 48), bool)
    occ[1:5, :] = False
    return Scenario(grid=Grid(occ, 0.25), start=(0.6, 0.75, 0.0), goal=(11.4, 0.75),
                    obstacles=(obstacle,), time_limit=time_limit, goal_tolerance=0.3)


def test_head_on_in_a_narrow_corridor_is_unsolvable():
    # 1 m of room: a 0.6 m robot and a 0.6 m obstacle cannot pass each other
    head_on = ObstacleSpec("linear", (11.0, 0.75), (-0.5, 0.0), 0.3)
    s = solvability(_corridor(head_on))
    assert s.optimistic == s.lattice == "collision"


def test_a_crossing_obstacle_can_be_waited_for():
    # crosses the corridor at x = 6 m around t = 6 s; a robot at full speed meets it there
    crossing = ObstacleSpec("linear", (6.0, -2.25), (0.0, 0.5), 0.3)
    s = solvability(_corridor(crossing))
    free = solvability(_corridor(ObstacleSpec("static", (50.0, 50.0), (0.0, 0.0), 0.3)))
    assert s.optimistic == s.lattice == "goal"
    assert s.lattice_goal_time > free.lattice_goal_time  # it had to wait or slow down
    assert s.optimistic_goal_time <= s.lattice_goal_time


def test_planner_successes_are_within_the_optimistic_bound():
    """Every episode the simulator's improved planner wins is one the upper bound allows, and
    no earlier than the bound's earliest arrival."""
    from jaxnav.sim import simulate
    from jaxnav.sim.generator import generate_scenarios

    scenarios = generate_scenarios("uniform", 3, 5)  # the set tests/test_verify.py simulates
    results = simulate(scenarios, planner="improved")
    rows = solvability_table(scenarios)
    assert [r.scenario for r in rows] == [s.label for s in scenarios]
    assert any(r["success"] for r in results)
    for r, b in zip(results, rows):
        if r["success"]:
            assert b.optimistic == "goal"
            assert b.optimistic_goal_time <= r["travel_time"] + 1e-6
        if b.optimistic != "goal":
            assert not r["success"]
    text = summarise(rows, {s.label: r["reason"] for s, r in zip(scenarios, results)})
    assert "| optimistic |" in text and "| lattice |" in text


def test_the_slack_admits_a_passage_no_cell_centre_clears():
    # one 0.62 m cell wide corridor: the robot (r 0.3) passes on its centre line with 1 cm to
    # spare, but no centre of the 12 x 12 sub-cells is 0.3 m from both walls (the nearest two
    # are 0.284 m): the optimistic bound must still let it through, the lattice cannot
    occ = np.ones((3, 12), bool)
    occ[1, :] = False
    scn = Scenario(grid=Grid(occ, 0.62), start=(0.62, 0.93, 0.0), goal=(6.8, 0.93),
                   time_limit=20.0, goal_tolerance=0.3)
    s = solvability(scn)
    assert s.optimistic == "goal"
    assert s.lattice == "collision"


def test_the_start_decides_as_the_simulator_does():
    g = _room(40, 12)
    on_start = ObstacleSpec("linear", (1.0, 1.5), (10.0, 0.0), 0.3)  # gone after 0.1 s
    s = solvability(Scenario(grid=g, start=(1.0, 1.5, 0.0), goal=(8.0, 1.5),
                             obstacles=(on_start,), time_limit=30.0))
    assert s.optimistic == s.lattice == "collision"
    s = solvability(Scenario(grid=g, start=(1.0, 1.5, 0.0), goal=(1.2, 1.5), time_limit=30.0))
    assert s.optimistic == s.lattice == "goal" and s.optimistic_goal_time == 0.0


def test_limits_and_tolerance_overrides():
    g = _room(40, 12)
    scn = Scenario(grid=g, start=(1.0, 1.5, 0.0), goal=(9.0, 1.5), time_limit=30.0,
                   robot={"v_min": -2.0, "v_max": 0.5})
    s = solvability(scn)  # a reversing robot is as fast backwards: 2 m/s
    assert s.optimistic_goal_time <= (8.0 - 0.3) / 2.0 + 1e-9
    wide = solvability(scn.with_(robot={}), goal_tolerance=2.0)
    narrow = solvability(scn.with_(robot={}))
    assert wide.lattice_goal_time < narrow.lattice_goal_time - 1.5


def _failed_navigation(tmp_path):
    """A navigation output folder whose 'improved' planner failed the crossing corridor."""
    import json
    crossing = ObstacleSpec("linear", (6.0, -2.25), (0.0, 0.5), 0.3)
    f = _write(_corridor(crossing).with_(name="crossing"), tmp_path, "crossing")
    (tmp_path / "results").mkdir()
    (tmp_path / "results" / "improved.jsonl").write_text(json.dumps(
        {"scenario": "crossing", "success": False, "reason": "collision"}) + "\n")
    return f


def test_navigation_witnesses_are_written_and_verified(tmp_path):
    import json

    from jaxnav.reproduce.navigation import _witnesses
    from jaxnav.verify import verify_results
    f = _failed_navigation(tmp_path)
    failed = [json.loads(line) for line in
              (tmp_path / "results" / "improved.jsonl").read_text().splitlines()]
    solv = _witnesses(tmp_path, [f], "improved", failed, lambda msg: None)
    assert solv["failures"] == solv["witnessed"] == 1 and not solv["not_found"]
    assert solv["by_reason"]["collision"] == 1
    path = tmp_path / "results" / "witness.jsonl"
    assert len(path.read_text().splitlines()) == 1
    assert verify_results(path, [f]).ok


def test_cli_witnesses_and_files(tmp_path, capsys):
    import json
    f = _failed_navigation(tmp_path)
    out, csv = tmp_path / "w.jsonl", tmp_path / "s.csv"
    assert main(["solvability", str(f), "--results", str(tmp_path / "results" / "improved.jsonl"),
                 "--csv", str(csv), "--witness", str(out)]) == 0
    text = capsys.readouterr().out
    assert "| optimistic | 1 (100.0 %)" in text and "unicycle witnesses: 1 of 1" in text
    (w,) = [json.loads(line) for line in out.read_text().splitlines()]
    assert w["success"] and w["scenario"] == "crossing"
    assert "crossing" in csv.read_text()


def test_bad_input(tmp_path, capsys):
    scn = _corridor(ObstacleSpec("static", (50.0, 50.0)))
    with pytest.raises(ConfigError, match="cell"):
        solvability(scn, cell=0.0)
    with pytest.raises(ConfigError, match="cell"):
        solvability(scn, cell=1e-5)  # 6 x 10^9 cells
    f = _write(scn.with_(name="c"), tmp_path, "c")
    for args, what in (([str(tmp_path / "nothing.json")], "nothing.json"),
                       ([str(f), "--results", str(tmp_path / "none.jsonl")], "none.jsonl"),
                       ([str(f), "--results", str(tmp_path)], str(tmp_path)),
                       ([str(f), "--csv", str(tmp_path / "no" / "s.csv")], "--csv"),
                       ([str(f), "--witness", str(tmp_path / "w.txt")], "--witness")):
        assert main(["solvability", *args]) == 2, args
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and what in err, (args, err)


def _write(scn, tmp_path, name):
    from jaxnav.sim.scenario import save_scenario
    return save_scenario(scn, tmp_path / f"{name}.json")


def test_unicycle_witness_is_a_verified_success(tmp_path):
    from jaxnav.reproduce.solvability import unicycle_witness
    from jaxnav.verify import verify_episode
    crossing = ObstacleSpec("linear", (6.0, -2.25), (0.0, 0.5), 0.3)
    scn = _corridor(crossing).with_(name="crossing")
    f = _write(scn, tmp_path, "crossing")
    w = unicycle_witness(f, beam=300)
    assert w is not None and w["success"] and w["scenario"] == "crossing"
    check = verify_episode(f, w, substeps=8)  # the independent checker: kinematics, clearance
    assert check.ok, check.problems
    assert w["travel_time"] >= solvability(scn).optimistic_goal_time - 1e-9
    # from rest at 0.2 m/s^2 to 1 m/s takes 5 s: slower than the holonomic lattice robot
    assert w["travel_time"] > solvability(scn).lattice_goal_time
    assert unicycle_witness(f, beam=300) == w  # seeded
    rows = np.array(w["trajectory"])
    assert len(rows) - 1 == round(w["travel_time"] / 0.1)
    gap = np.hypot(rows[:, 1] - 11.4, rows[:, 2] - 0.75)
    assert gap[-1] <= 0.3 and (gap[:-1] > 0.3).all()  # it ends at the first row in tolerance
    # the same corridor with a head-on obstacle has no solution: none is found
    head_on = ObstacleSpec("linear", (11.0, 0.75), (-0.5, 0.0), 0.3)
    assert unicycle_witness(_corridor(head_on), beam=300) is None


def _straight_run(t_end, v=1.0, y=1.5, x0=1.0):
    """A robot driving along y at a constant ``v`` from ``x0``, rows every 0.1 s to ``t_end``."""
    ts = np.arange(0.0, t_end + 1e-9, 0.1)
    return [[t, x0 + v * t, y, 0.0, v, 0.0] for t in ts]


def test_sighting_escape_tells_an_ambush_from_a_collision_the_robot_could_avoid():
    from jaxnav.reproduce.solvability import sighting_escape
    g = _room(80, 12)  # 20 x 3 m, open
    # it appears 1 m ahead of a robot at 1 m/s (0.4 m between the discs): 2.5 m to stop, and
    # 20 deg/s of turn does not clear 0.6 m in the 0.4 s left -- no escape can exist
    ambush = ObstacleSpec("static", (6.0, 1.5), radius=0.3, appear_at=4.0)
    # the same obstacle there from the start: sensed 4.7 m away, room to brake or swerve
    early = ObstacleSpec("static", (6.0, 1.5), radius=0.3, appear_at=0.0)
    rows = _straight_run(4.5)  # the robot's disc overlaps the obstacle's at t = 4.5
    result = {"collision": True, "trajectory": rows}
    for spec, escape, sighted in ((ambush, False, 4.0), (early, True, 0.0)):
        scn = Scenario(grid=g, start=(1.0, 1.5, 0.0), goal=(19.0, 1.5), obstacles=(spec,),
                       time_limit=40.0, goal_tolerance=0.3)
        got = sighting_escape(scn, result, beam=300)
        assert got["obstacle"] == 0 and got["escape"] is escape, got
        assert got["sighted_at"] == pytest.approx(sighted) and got["speed_at_sighting"] == 1.0
        assert got["hit_at"] == pytest.approx(4.5)
        assert sighting_escape(scn, {"collision": False, "trajectory": rows}) is None
    # with a 0.75 m sensor range the early obstacle is first seen when the ambush appears
    late = sighting_escape(scn, result, sensor_range=0.75, beam=300)
    assert late["sighted_at"] == pytest.approx(4.0) and late["escape"] is False
    # at the end wall (0.1 m from the robot centre), with an obstacle 0.15 m away: the map
    # is what it hit; an obstacle 0.05 m away is
    into_wall = {"collision": True, "trajectory": _straight_run(18.9)}
    for spec, hit_obstacle in ((ObstacleSpec("static", (19.55, 1.5), radius=0.2), False),
                               (ObstacleSpec("static", (19.45, 1.5), radius=0.4), True)):
        scn = Scenario(grid=g, start=(1.0, 1.5, 0.0), goal=(10.0, 1.5), obstacles=(spec,),
                       time_limit=40.0, goal_tolerance=0.3)
        hit = sighting_escape(scn, into_wall, beam=50)
        assert (hit["obstacle"] == 0) is hit_obstacle, hit
        # sensed 5 m ahead, it could have braked
        assert hit["escape"] is (True if hit_obstacle else None), hit
    # an obstacle that appears on the robot: sighted at the collision row, no escape
    on_top = Scenario(grid=g, start=(1.0, 1.5, 0.0), goal=(19.0, 1.5),
                      obstacles=(ObstacleSpec("static", (5.6, 1.5), radius=0.3,
                                              appear_at=4.5),), time_limit=40.0)
    got = sighting_escape(on_top, result, beam=50)
    assert got["sighted_at"] == pytest.approx(4.5) and got["escape"] is False
    with pytest.raises(ConfigError):
        sighting_escape(on_top, result, beam=0)


def test_route_agents_are_refused_by_name(tmp_path, capsys):
    from jaxnav.sim.traffic import traffic_scenarios
    scn = traffic_scenarios(1, 3)[0]
    with pytest.raises(ConfigError, match=r"obstacles\[0\] is a route agent") as e:
        solvability(scn)
    assert e.value.field == "obstacles"
    f = _write(scn, tmp_path, "t")
    assert main(["solvability", str(f)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "route agent" in err
