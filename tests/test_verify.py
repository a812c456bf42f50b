"""The outside checker (jaxnav.verify): it accepts what the simulator really did and catches each
kind of false claim."""

import copy
import json
import math

import numpy as np
import pytest

from jaxnav.cli import main
from jaxnav.errors import JaxnavError
from jaxnav.verify import verify_episode, verify_results

CORRIDOR = {
    "format": "jaxnav-scenario/1",
    "map": {"rows": ["@@@@@@@@@@@@", "@..........@", "@..........@", "@..........@",
                     "@@@@@@@@@@@@"], "resolution": 1.0},
    "start": {"x": 1.5, "y": 2.5, "theta": 0.0},
    "goal": {"x": 9.5, "y": 2.5},
    "obstacles": [],
    "time_limit": 60.0,
}


def _straight_result(n=40, dt=0.1, a=0.2, v_max=1.0):
    """A kinematically valid run along y = 2.5 from the corridor's start, accelerating at a_max."""
    rows, x, v = [[0.0, 1.5, 2.5, 0.0, 0.0, 0.0]], 1.5, 0.0
    for k in range(1, n + 1):
        v = min(v + a * dt, v_max)
        x += v * dt
        rows.append([k * dt, x, 2.5, 0.0, v, 0.0])
    tr = np.array(rows)
    length = float(np.sum(np.abs(np.diff(tr[:, 1]))))
    return {"scenario": "corridor", "success": False, "collision": False, "reason": "timeout",
            "travel_time": float(tr[-1, 0]), "path_length": length,
            "min_clearance": 1.5 - 1.0 - 0.3,  # the walls' squares are 1 m from y = 2.5
            "goal_tolerance": 0.3, "trajectory": tr.tolist()}


@pytest.fixture
def corridor(tmp_path):
    p = tmp_path / "corridor.json"
    p.write_text(json.dumps(CORRIDOR))
    return p


def test_a_valid_run_holds_up(corridor):
    check = verify_episode(corridor, _straight_result())
    assert check.ok, check.problems
    assert check.min_clearance_rows == pytest.approx(0.2, abs=1e-9)


@pytest.mark.parametrize("corrupt, message", [
    (lambda r: r["trajectory"][5].__setitem__(1, r["trajectory"][5][1] + 0.05), "unicycle arc"),
    (lambda r: r["trajectory"][0].__setitem__(2, 2.7), "start pose"),
    (lambda r: r.__setitem__("min_clearance", 0.5), "min_clearance"),
    (lambda r: r.__setitem__("success", True), "from the goal"),
    (lambda r: r.__setitem__("collision", True), "collision claimed"),
    (lambda r: r.__setitem__("travel_time", 1.0), "travel_time"),
    (lambda r: r.__setitem__("path_length", 99.0), "path_length"),
])
def test_each_false_claim_is_caught(corridor, corrupt, message):
    r = _straight_result()
    corrupt(r)
    problems = verify_episode(corridor, r).problems
    assert any(message in p for p in problems), problems


def test_kinematic_limits_are_checked(corridor):
    fast = _straight_result(a=0.5)  # accelerates faster than a_max = 0.2 m/s^2
    assert any("a_max" in p for p in verify_episode(corridor, fast).problems)
    turn = _straight_result()
    for row in turn["trajectory"][10:]:
        row[5] = math.radians(30.0)  # above omega_max, and a jump in omega
    problems = verify_episode(corridor, turn).problems
    assert any("omega_max" in p for p in problems) and any("alpha_max" in p for p in problems)


def test_overlap_between_rows_is_caught(tmp_path):
    """A tiny robot stepping over a small obstacle: clear at both rows, overlapping between.
    The obstacles' closest approach over a step is exact, whatever ``substeps``."""
    scn = copy.deepcopy(CORRIDOR)
    scn["robot"] = {"radius": 0.05, "v_max": 10.0, "a_max": 100.0}
    scn["obstacles"] = [{"kind": "static", "position": [3.0, 2.5], "radius": 0.1}]
    p = tmp_path / "tiny.json"
    p.write_text(json.dumps(scn))
    tr = [[0.0, 1.5, 2.5, 0.0, 0.0, 0.0], [0.1, 2.5, 2.5, 0.0, 10.0, 0.0],
          [0.2, 3.5, 2.5, 0.0, 10.0, 0.0]]
    r = {"scenario": "tiny", "success": True, "collision": False, "trajectory": tr,
         "goal_tolerance": 7.0}
    for substeps in (4, 0):
        check = verify_episode(p, r, substeps=substeps)
        assert check.min_clearance_rows > 0 > check.min_clearance_between
        assert check.min_clearance_between == pytest.approx(-0.15, abs=1e-9)  # centre crossed
        assert any("between rows" in q for q in check.problems), check.problems


def test_a_wall_between_rows_is_caught_by_the_substeps(tmp_path):
    """The static map between rows is sampled (``substeps``): a tiny robot jumping over one
    blocked cell is clear at both rows."""
    scn = copy.deepcopy(CORRIDOR)
    scn["map"]["rows"][2] = "@..@.......@"  # the cell [3, 4] x [2, 3]
    scn["robot"] = {"radius": 0.05, "v_max": 20.0, "a_max": 1000.0}
    p = tmp_path / "wall.json"
    p.write_text(json.dumps(scn))
    tr = [[0.0, 1.5, 2.5, 0.0, 0.0, 0.0], [0.1, 2.5, 2.5, 0.0, 10.0, 0.0],
          [0.2, 4.5, 2.5, 0.0, 20.0, 0.0]]
    r = {"scenario": "wall", "success": True, "collision": False, "trajectory": tr,
         "goal_tolerance": 7.0}
    check = verify_episode(p, r)
    assert check.min_clearance_rows > 0 > check.min_clearance_between
    assert any("between rows" in q for q in check.problems), check.problems
    assert verify_episode(p, r, substeps=0).ok  # rows alone cannot see it


def test_obstacle_motion_laws(tmp_path):
    """The checker's sinusoid: an obstacle that meets the robot only through its sideways swing."""
    scn = copy.deepcopy(CORRIDOR)
    # Moves along +x from x = 3 at 0.5 m/s with its sweep 0.8 m to the side (+y for +x motion is
    # n = (-v_y, v_x) / |v| = (0, 1)): at t = 1 s (period 4 s, a quarter) it is at (3.5, 2.5 + 0.8).
    scn["obstacles"] = [{"kind": "sinusoidal", "position": [3.0, 2.5], "velocity": [0.5, 0.0],
                         "amplitude": 0.8, "period": 4.0, "radius": 0.2}]
    p = tmp_path / "sine.json"
    p.write_text(json.dumps(scn))
    tr = [[0.0, 1.5, 2.5, 0.0, 0.0, 0.0], [1.0, 3.5, 3.3, 0.0, 0.0, 0.0]]
    r = {"scenario": "sine", "success": False, "collision": True, "trajectory": tr}
    check = verify_episode(p, r, substeps=0)
    assert check.min_clearance_rows == pytest.approx(-0.5, abs=1e-9)  # centres coincide


def test_simulated_runs_hold_up(tmp_path):
    """What the simulator prints for generated scenarios with moving obstacles survives the
    independent recomputation (every success included), and the CLI says so."""
    from jaxnav.sim import simulate
    from jaxnav.sim.generator import generate_scenarios, write_scenarios

    scenarios = generate_scenarios("uniform", 3, 5)
    files = write_scenarios(scenarios, tmp_path)
    results = simulate([str(f) for f in files], planner="improved", keep_trajectory=True)
    report = verify_results(results, files)
    assert report.ok, report.problems
    assert report.summary()["successes"] >= 1
    lines = tmp_path / "results.jsonl"
    lines.write_text("".join(json.dumps(r) + "\n" for r in results))
    assert main(["verify", str(lines), *map(str, files)]) == 0
    bad = [dict(r) for r in results]
    bad[0]["min_clearance"] = float(bad[0]["min_clearance"]) + 1.0
    lines.write_text("".join(json.dumps(r) + "\n" for r in bad))
    assert main(["verify", str(lines), *map(str, files)]) == 1


def test_bad_input_is_a_clear_error(tmp_path, capsys):
    assert main(["verify", str(tmp_path / "missing.jsonl")]) == 2
    assert "missing.jsonl" in capsys.readouterr().err
    f = tmp_path / "r.jsonl"
    f.write_text('{"scenario": "nowhere", "success": true}\n')
    assert main(["verify", str(f)]) == 2
    assert "scenario" in capsys.readouterr().err


# ------------------------------------------------------------------------------ bad input
def _success_result():
    """The straight run claimed as a success: valid, with a goal tolerance that reaches it."""
    r = _straight_result()
    r.update(success=True, reason="goal", goal_tolerance=7.0)
    return r


def _cli_verify(tmp_path, capsys, lines, *args):
    """``jaxnav verify`` on these results lines and the corridor scenario: (status, stderr)."""
    f = tmp_path / "res.jsonl"
    f.write_text("".join(line + "\n" for line in lines))
    capsys.readouterr()
    status = main(["verify", str(f), str(tmp_path / "corridor.json"), *args])
    return status, capsys.readouterr().err


def _assert_one_line(err, *parts):
    assert err.count("\n") == 1 and err.startswith("jaxnav: error: "), err
    assert "internal error" not in err and "Traceback" not in err, err
    for part in parts:
        assert part in err, (part, err)


def test_a_valid_success_holds_up_on_the_command_line(corridor, tmp_path, capsys):
    status, err = _cli_verify(tmp_path, capsys, [json.dumps(_success_result())])
    assert status == 0 and err == ""


@pytest.mark.parametrize("rows, field", [
    (slice(1, -1), "trajectory[1][1]"),  # x and y of every row but the first and the last
    (slice(5, 6), "trajectory[5][1]"),  # a single x
])
@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_a_non_finite_trajectory_is_bad_input(corridor, tmp_path, capsys, rows, field, value):
    r = _success_result()
    for row in r["trajectory"][rows]:
        row[1] = row[2] = value
    status, err = _cli_verify(tmp_path, capsys, [json.dumps(r)])  # NaN / Infinity tokens
    assert status == 2
    _assert_one_line(err, "res.jsonl: line 1: " + field, "not a finite number")
    with pytest.raises(JaxnavError, match=r"trajectory\[\d+\]\[1\]: not a finite number"):
        verify_episode(corridor, r)


def _without(key):
    return lambda r: {k: v for k, v in r.items() if k != key}


@pytest.mark.parametrize("make, field, problem", [
    (lambda r: [1, 2], "line 3", "expected a JSON object"),
    (lambda r: "corridor", "line 3", "expected a JSON object"),
    (lambda r: {**r, "trajectory": [[0, 1, 2]]}, "line 3: trajectory[0]", "6 numbers"),
    (lambda r: {**r, "trajectory": "x"}, "line 3: trajectory", "expected a list of rows"),
    (lambda r: {**r, "trajectory": []}, "line 3: trajectory", "empty"),
    (lambda r: {**r, "trajectory": [[0, 1.5, 2.5, 0, 0, "0"]]}, "line 3: trajectory[0][5]",
     "expected a number"),
    (lambda r: {**r, "trajectory": [[True, 1.5, 2.5, 0, 0, 0]]}, "line 3: trajectory[0][0]",
     "expected a number"),
    (lambda r: {**r, "trajectory": [None]}, "line 3: trajectory[0]", "6 numbers"),
    (_without("trajectory"), "line 3: trajectory", "missing"),
    (lambda r: {**r, "trajectory": None}, "line 3: trajectory", "missing"),
    (_without("success"), "line 3: success", "missing"),
    (lambda r: {**r, "collision": "no"}, "line 3: collision", "expected true or false"),
    (lambda r: {**r, "goal_tolerance": None}, "line 3: goal_tolerance", "expected a number"),
    (lambda r: {**r, "goal_tolerance": -1.0}, "line 3: goal_tolerance", "must be > 0"),
    (lambda r: {**r, "travel_time": "4"}, "line 3: travel_time", "expected a number"),
    (lambda r: {**r, "path_length": None}, "line 3: path_length", "expected a number"),
    (lambda r: {**r, "min_clearance": math.nan}, "line 3: min_clearance", "not a finite"),
    (lambda r: {**r, "reason": 3}, "line 3: reason", "expected a string"),
], ids=["list", "string", "short-row", "trajectory-string", "trajectory-empty", "string-value",
        "bool-value", "null-row", "no-trajectory", "null-trajectory", "no-success",
        "collision-string", "null-goal-tolerance", "negative-goal-tolerance", "travel-time-string",
        "null-path-length", "nan-min-clearance", "reason-number"])
def test_a_malformed_results_line_is_bad_input(corridor, tmp_path, capsys, make, field,
                                               problem):
    """Line 3 (after a valid line and a blank one) is malformed: exit 2 and one line naming the
    file, the line and the field, before any result is verified."""
    good = json.dumps(_success_result())
    status, err = _cli_verify(tmp_path, capsys, [good, "", json.dumps(make(_success_result()))])
    assert status == 2
    _assert_one_line(err, f"res.jsonl: {field}: ", problem)


def test_results_find_their_scenario_by_name_and_the_wrong_files_are_refused(tmp_path, capsys):
    """A result names its scenario; a file is found by its stem or its scenario's name, and a
    file at the result's position whose scenario has another name is the wrong file (exit 2,
    not a report of failed claims)."""
    files = []
    for stem, name in (("x", "left"), ("y", "right")):
        files.append(tmp_path / f"{stem}.json")
        files[-1].write_text(json.dumps({**CORRIDOR, "name": name}))
    res = tmp_path / "res.jsonl"
    ok = _straight_result()
    res.write_text("\n".join(json.dumps({**ok, "scenario": n}) for n in ("right", "left")))
    report = verify_results(res, files)  # by name, in the other order
    assert report.ok and [c.scenario for c in report.episodes] == [str(files[1]), str(files[0])]
    res.write_text("\n".join(json.dumps({**ok, "scenario": n}) for n in ("left", "other")))
    with pytest.raises(JaxnavError, match="scenario file at its position \\(y.json\\) is 'right'"):
        verify_results(res, files)
    assert main(["verify", str(res), *map(str, files)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "line 2: scenario" in err
    # a name with a dot is a name, not a file suffix; a name two files share goes by position
    dotted = tmp_path / "d.json"
    dotted.write_text(json.dumps({**CORRIDOR, "name": "corridor-1.5m"}))
    res.write_text(json.dumps({**ok, "scenario": "corridor-1.5m"}))
    assert verify_results(res, [dotted]).ok
    twins = []
    for stem in ("t1", "t2"):
        twins.append(tmp_path / f"{stem}.json")
        twins[-1].write_text(json.dumps({**CORRIDOR, "name": "room"}))
    res.write_text("\n".join(json.dumps({**ok, "scenario": "room"}) for _ in range(2)))
    report = verify_results(res, twins)
    assert report.ok and [c.scenario for c in report.episodes] == [str(t) for t in twins]


def test_a_null_min_clearance_is_not_reported_not_bad(corridor):
    """``jaxnav simulate --json`` prints a non-finite value as null: nothing claimed to check."""
    r = {**_success_result(), "min_clearance": None}
    assert verify_episode(corridor, r).ok


@pytest.mark.parametrize("substeps", ["-1", "1001", "100000000"])
def test_substeps_out_of_range_is_bad_input(corridor, tmp_path, capsys, substeps):
    status, err = _cli_verify(tmp_path, capsys, [json.dumps(_success_result())],
                              "--substeps", substeps)
    assert status == 2
    _assert_one_line(err, "substeps", substeps, "0", "1000")
    with pytest.raises(JaxnavError, match="substeps"):
        verify_episode(corridor, _success_result(), substeps=int(substeps))


@pytest.mark.parametrize("substeps", ["0", "1000"])
def test_substeps_at_the_ends_of_the_range(corridor, tmp_path, capsys, substeps):
    status, err = _cli_verify(tmp_path, capsys, [json.dumps(_success_result())],
                              "--substeps", substeps)
    assert status == 0 and err == ""


@pytest.mark.parametrize("corrupt, field", [
    (lambda s: s["start"].__setitem__("x", math.nan), "start.x"),
    (lambda s: s.__setitem__("obstacles", [{"kind": "static", "position": [3.0, math.inf],
                                            "radius": 0.1}]), "obstacles[0].position[1]"),
    (lambda s: s["robot"].__setitem__("v_max", math.nan), "robot.v_max"),
], ids=["start", "obstacle", "robot"])
def test_a_non_finite_scenario_is_bad_input(tmp_path, capsys, corrupt, field):
    scn = copy.deepcopy(CORRIDOR)
    scn["robot"] = {}
    corrupt(scn)
    (tmp_path / "corridor.json").write_text(json.dumps(scn))
    status, err = _cli_verify(tmp_path, capsys, [json.dumps(_success_result())])
    assert status == 2
    _assert_one_line(err, f"corridor.json: {field}: not a finite number")


def test_nan_fails_every_check_it_reaches(corridor):
    """Past the input checks a NaN can still come from an overflow; each comparison is written so
    that it fails then. Fed a NaN trajectory directly, a success does not hold up."""
    from jaxnav.verify import Tolerances, _check, _Claim, _load_world
    tr = np.array(_success_result()["trajectory"])
    tr[1:-1, 1:3] = np.nan
    claim = _Claim(success=True, collision=False, reason="goal", trajectory=tr,
                   min_clearance=0.2, goal_tolerance=7.0, travel_time=float(tr[-1, 0]),
                   path_length=1.64)
    check = _check("corridor", _load_world(corridor), claim, 4, Tolerances())
    assert not check.ok
    for message in ("unicycle arc", "min_clearance", "overlaps", "path_length"):
        assert any(message in p for p in check.problems), (message, check.problems)
    tr[-1, 1:3] = np.nan  # and the goal distance
    check = _check("corridor", _load_world(corridor), claim, 0, Tolerances())
    assert any("from the goal" in p for p in check.problems), check.problems
    collided = _Claim(**{**claim.__dict__, "success": False, "collision": True})
    problems = _check("corridor", _load_world(corridor), collided, 4, Tolerances()).problems
    assert any("collision claimed" in p for p in problems), problems


# ------------------------------------------------------------------------------ route agents
DT = 0.1


def _scenario(tmp_path, obstacles, start=(1.5, 2.5), name="s", **extra):
    """The corridor with these obstacles and the robot starting (and aiming) at ``start``."""
    scn = copy.deepcopy(CORRIDOR)
    scn.update(obstacles=obstacles, start={"x": start[0], "y": start[1], "theta": 0.0},
               goal={"x": start[0], "y": start[1]}, name=name, **extra)
    p = tmp_path / f"{name}.json"
    p.write_text(json.dumps(scn))
    return p


def _standing(n, x=1.5, y=2.5):
    """A robot standing still at (x, y) for n rows."""
    return [[k * DT, x, y, 0.0, 0.0, 0.0] for k in range(n)]


def _result(trajectory, obstacles, **claims):
    """An episode result for ``trajectory`` with the printed ``obstacles`` rows."""
    tr = np.asarray(trajectory, float)
    r = {"scenario": "s", "success": False, "collision": False, "reason": "timeout",
         "travel_time": float(tr[-1, 0]),
         "path_length": float(np.sum(np.hypot(*np.diff(tr[:, 1:3], axis=0).T))),
         "min_clearance": None, "goal_tolerance": 0.1, "trajectory": tr.tolist(),
         "obstacles": obstacles, "collision_at_fault": False}
    r.update(claims)
    return r


def _row_problems(check, obstacle=0):
    return [p for p in check.problems if p.startswith(f"obstacles[{obstacle}]")]


# Head-on: an agent walks at 0.4 m/s from x = 6.45 towards a robot standing at x = 1.5. The
# yield reach is 0.3 + 0.3 + 1.0 = 1.6 m and the robot is ahead of it (direction -x): at row 83
# it is at 6.45 - 0.04 * 83 = 3.13 (1.63 m away: it advances), at row 84 at 3.09 (1.59 m: it
# holds), and it holds from then on.
HEAD_ON = {"kind": "route", "waypoints": [[6.45, 2.5], [1.5, 2.5]], "speed": 0.4,
           "radius": 0.3, "reactive": True}


def _walking(x0, n=100, speed=0.4):
    return [[x0 - speed * DT * k, 2.5] for k in range(n)]


def _holding_from(x0, row, n=100, speed=0.4):
    return [[x0 - speed * DT * min(k, row), 2.5] for k in range(n)]


def test_a_reactive_agent_holds_for_the_robot_ahead(tmp_path):
    p = _scenario(tmp_path, [HEAD_ON])
    held = _holding_from(6.45, 84)
    assert held[83] == pytest.approx([3.13, 2.5]) and held[99] == pytest.approx([3.09, 2.5])
    r = _result(_standing(100), [[xy] for xy in held], min_clearance=0.2)
    check = verify_episode(p, r)
    assert check.ok and check.not_checked == [], check.problems
    # Moved by 0.05 m at one row.
    bad = copy.deepcopy(r)
    bad["obstacles"][90][0][0] += 0.05
    problems = _row_problems(verify_episode(p, bad))
    assert len(problems) == 1 and "at row 90" in problems[0] and "off by 0.0500 m" in problems[0]
    # Walking on where it must hold: off from row 85 on, the step before it held.
    walks = _result(_standing(100), [[xy] for xy in _walking(6.45)], min_clearance=0.2)
    problems = _row_problems(verify_episode(p, walks))
    assert len(problems) == 1 and "at row 85" in problems[0], problems
    assert "it holds" in problems[0] and "14 more rows off" in problems[0]


def test_a_non_reactive_agent_never_holds(tmp_path):
    p = _scenario(tmp_path, [{k: v for k, v in HEAD_ON.items() if k != "reactive"}])
    walks = _result(_standing(100), [[xy] for xy in _walking(6.45)], min_clearance=0.2)
    check = verify_episode(p, walks)
    assert check.ok, check.problems
    held = _result(_standing(100), [[xy] for xy in _holding_from(6.45, 84)], min_clearance=0.2)
    problems = _row_problems(verify_episode(p, held))
    assert len(problems) == 1 and "at row 85" in problems[0] and "it advances" in problems[0]


def test_a_borderline_hold_may_go_either_way_and_the_replay_follows(tmp_path):
    """At row 84 the agent is 1.6005 m from the robot, within 1e-3 m of the reach: the float32
    simulator may hold there or not; either is accepted, and the replay goes on from what the
    printed rows show (holding at 3.1005 is borderline again at every row). Clear of the
    margin (1.605 m) only advancing holds up."""
    x0 = 3.1005 + 84 * 0.04
    p = _scenario(tmp_path, [{**HEAD_ON, "waypoints": [[x0, 2.5], [1.5, 2.5]]}])
    advanced = _holding_from(x0, 85)  # advances at 84, holds from 85 (1.5605 m)
    held = _holding_from(x0, 84)
    for rows in (advanced, held):
        check = verify_episode(p, _result(_standing(100), [[xy] for xy in rows]))
        assert check.ok, check.problems
    x0 = 3.105 + 84 * 0.04
    p = _scenario(tmp_path, [{**HEAD_ON, "waypoints": [[x0, 2.5], [1.5, 2.5]]}])
    assert verify_episode(p, _result(_standing(100), [[xy] for xy in _holding_from(x0, 85)])).ok
    check = verify_episode(p, _result(_standing(100), [[xy] for xy in _holding_from(x0, 84)]))
    assert any("at row 85" in q for q in _row_problems(check)), check.problems


def test_a_zero_length_segment_takes_the_next_direction(tmp_path):
    """The agent starts on a zero-length first segment; the robot, 1 m ahead along the next
    one, makes it hold from row 0. A one-waypoint route never moves."""
    agent = {"kind": "route", "waypoints": [[2.0, 2.5], [2.0, 2.5], [5.0, 2.5]], "speed": 0.5,
             "radius": 0.3, "reactive": True}
    post = {"kind": "route", "waypoints": [[8.0, 2.0]], "speed": 1.0, "radius": 0.2}
    p = _scenario(tmp_path, [agent, post], start=(3.0, 2.5))
    rows = [[[2.0, 2.5], [8.0, 2.0]] for _ in range(20)]
    assert verify_episode(p, _result(_standing(20, 3.0), rows)).ok
    walking = copy.deepcopy(rows)
    for k, row in enumerate(walking):
        row[0][0] = 2.0 + 0.05 * k
    check = verify_episode(p, _result(_standing(20, 3.0), walking))
    assert any("at row 1 " in q for q in _row_problems(check, 0)), check.problems


# A route around a corner: up x = 4 from y = 1.5 to 3, then along y = 3 to x = 7 (L = 4.5 m), at
# 1 m/s from appear_at = 0.25 s: s = t - 0.25 at row k (t = 0.1 k), absent at rows 0-2, and at
# the end (s = 4.5) between rows 47 and 48; the corner (s = 1.5) lies between rows 17 and 18.
CORNER = {"kind": "route", "waypoints": [[4.0, 1.5], [4.0, 3.0], [7.0, 3.0]], "speed": 1.0,
          "radius": 0.3, "appear_at": 0.25}
CORNER_ROWS = {0: None, 2: None, 3: [4.0, 1.55], 17: [4.0, 2.95], 18: [4.05, 3.0],
               47: [6.95, 3.0]}


def _corner_rows(n, vanish):
    out = []
    for k in range(n):
        s = k * DT - 0.25
        if s < 0 or vanish and s >= 4.5:
            out.append([None])
        elif s >= 4.5:
            out.append([[7.0, 3.0]])
        else:
            out.append([[4.0, 1.5 + s] if s < 1.5 else [4.0 + s - 1.5, 3.0]])
    return out


@pytest.mark.parametrize("at_end, row_48", [("stay", [7.0, 3.0]), ("vanish", None)])
def test_appear_at_stay_and_vanish(tmp_path, at_end, row_48):
    p = _scenario(tmp_path, [{**CORNER, "at_end": at_end}])
    rows = _corner_rows(60, at_end == "vanish")
    for k, xy in {**CORNER_ROWS, 48: row_48, 59: row_48}.items():  # the hand-computed rows
        assert rows[k][0] == (None if xy is None else pytest.approx(xy)), k
    assert verify_episode(p, _result(_standing(60), rows)).ok
    for k, xy, message in [(2, [4.0, 1.5], "before its appear_at"), (3, None, "null at row 3"),
                           (18, [4.0, 3.05], "at row 18"),  # the corner cut the wrong way
                           (48, [7.0, 3.0] if row_48 is None else None, "row 48")]:
        bad = copy.deepcopy(rows)
        bad[k][0] = xy
        check = verify_episode(p, _result(_standing(60), bad))
        assert any(message in q for q in _row_problems(check)), (k, check.problems)


def test_closest_approach_at_a_corner_between_rows(tmp_path):
    """The robot stands outside the corner at (3.6, 3.4): 0.6021 m from the agent at rows 17
    and 18, sqrt(0.32) = 0.5657 m when it turns the corner between them. Radii 0.3 + 0.28 =
    0.58 m: clear at every row, 14 mm into the robot between them (a chord between the rows
    stays 0.601 m away)."""
    for radius, overlap in ((0.28, True), (0.26, False)):
        p = _scenario(tmp_path, [{**CORNER, "radius": radius}], start=(3.6, 3.4))
        swept = math.sqrt(0.32) - 0.3 - radius
        r = _result(_standing(60, 3.6, 3.4), _corner_rows(60, False), success=True,
                    reason="goal", min_clearance=swept)
        check = verify_episode(p, r)
        assert check.min_clearance_rows == pytest.approx(math.hypot(0.4, 0.45) - 0.3 - radius)
        assert check.min_clearance_between == pytest.approx(swept, abs=1e-5)
        assert check.ok is not overlap, check.problems
        if overlap:
            assert any("overlaps something between rows" in q for q in check.problems)


def _crossing(tmp_path, closest):
    """The corridor's straight run and a linear obstacle (radius 0.2, 6 m/s in -y) crossing the
    robot's line ahead of it between rows 30 and 31, its centre ``closest`` m from the robot's
    at its closest (mid-step; the motion relative to the robot is a straight line), about 0.58 m
    at both rows. Returns the scenario and the result claiming success."""
    r = _success_result()
    tr = np.array(r["trajectory"])
    (x30, x31), t_mid = tr[30:32, 1], 3.05
    rel_v = np.array([(x31 - x30) / DT, 6.0])  # robot minus obstacle
    normal = np.array([-rel_v[1], rel_v[0]]) / np.hypot(*rel_v)  # the obstacle is ahead, +x
    centre = np.array([(x30 + x31) / 2, 2.5]) - closest * normal  # at t_mid
    velocity = [0.0, -6.0]
    obstacle = {"kind": "linear", "position": (centre - np.array(velocity) * t_mid).tolist(),
                "velocity": velocity, "radius": 0.2}
    scn = copy.deepcopy(CORRIDOR)
    scn["obstacles"] = [obstacle]
    p = tmp_path / "corridor.json"
    p.write_text(json.dumps(scn))
    r["obstacles"] = [[(np.array(obstacle["position"]) + np.array(velocity) * row[0]).tolist()]
                      for row in r["trajectory"]]
    r["collision_at_fault"] = False
    r["min_clearance"] = closest - 0.5
    return p, r


def test_a_success_overlapping_a_moving_obstacle_between_rows_is_caught(tmp_path):
    p, r = _crossing(tmp_path, 0.503)  # 3 mm clear
    check = verify_episode(p, r, substeps=0)
    assert check.ok, check.problems
    assert check.min_clearance_between == pytest.approx(0.003, abs=1e-6)
    assert check.min_clearance_rows > 0.07
    r["min_clearance"] = 0.003 - 0.01  # lower than it comes
    assert any("least clearance" in q for q in verify_episode(p, r).problems)
    for closest in (0.497, 0.4995):  # 3 mm and 0.5 mm into the robot between rows 30 and 31
        p, r = _crossing(tmp_path, closest)
        check = verify_episode(p, r, substeps=0)
        assert check.min_clearance_rows > 0.07
        assert check.min_clearance_between == pytest.approx(closest - 0.5, abs=1e-6)
        assert any("overlaps something between rows" in q for q in check.problems), \
            check.problems


def test_min_clearance_may_be_a_one_chord_bound(tmp_path):
    """A sinusoidal obstacle (A = 1 m, T = 2 s, radius 0.2) passes over a robot standing at
    (3.5, 2.5), its trough 0.8 m from it at row 15 (the closest: 0.3 m clear). A simulator that
    bounds each step by one chord subtracts up to A (2 pi / T)^2 dt^2 / 8 = 12.3 mm and may be
    that much more below on the chord itself: 0.28 m holds up, 0.27 m does not; nor does more
    than the minimum at the rows."""
    obstacle = {"kind": "sinusoidal", "position": [2.0, 4.3], "velocity": [1.0, 0.0],
                "amplitude": 1.0, "period": 2.0, "radius": 0.2}
    p = _scenario(tmp_path, [obstacle], start=(3.5, 2.5))
    rows = [[[2.0 + k * DT, 4.3 + math.sin(math.pi * k * DT)]] for k in range(30)]
    assert rows[15][0] == pytest.approx([3.5, 3.3])
    check = verify_episode(p, _result(_standing(30, 3.5), rows, min_clearance=0.3))
    assert check.ok, check.problems
    assert check.min_clearance_between == pytest.approx(0.3, abs=1e-5)
    for reported, holds in ((0.28, True), (0.301, True), (0.27, False), (0.303, False)):
        check = verify_episode(p, _result(_standing(30, 3.5), rows, min_clearance=reported))
        assert check.ok is holds, (reported, check.problems)


# ------------------------------------------------------------------------------ collision_at_fault
def _head_on_collision(tmp_path, moving):
    """A linear obstacle (radius 0.3, 1 m/s in -x along y = 2.5) that touches the robot at the
    last row (2 cm): the robot accelerating along the corridor (v = 0.38 m/s at row 19) or
    standing at its start."""
    n = 20
    if moving:
        tr = _straight_result(n=n)["trajectory"]  # x = 1.92 m at row 20 (t = 2 s)
        x0 = 1.92 + 0.58 + 2.0
    else:
        tr = _standing(n)  # x = 1.5 m at row 19 (t = 1.9 s)
        x0 = 1.5 + 0.58 + 1.9
    obstacle = {"kind": "linear", "position": [x0, 2.5], "velocity": [-1.0, 0.0], "radius": 0.3}
    p = _scenario(tmp_path, [obstacle], name="hit")
    rows = [[[x0 - row[0], 2.5]] for row in tr]
    return p, _result(tr, rows, collision=True, reason="collision", collision_at_fault=moving,
                      min_clearance=-0.02)


@pytest.mark.parametrize("moving", [True, False])
def test_collision_at_fault_is_recomputed(tmp_path, moving):
    p, r = _head_on_collision(tmp_path, moving)
    check = verify_episode(p, r)
    assert check.ok, check.problems
    assert check.min_clearance_rows == pytest.approx(-0.02, abs=1e-9)
    r["collision_at_fault"] = not moving
    problems = verify_episode(p, r).problems
    assert any(q.startswith(f"collision_at_fault is {str(not moving).lower()}") for q in problems)


def test_a_wall_contact_is_always_at_fault(tmp_path):
    p = _scenario(tmp_path, [], start=(1.25, 2.5))  # 5 cm into the wall, standing
    r = _result(_standing(1, 1.25), [[]], collision=True, reason="collision",
                collision_at_fault=True, min_clearance=-0.05)
    assert verify_episode(p, r).ok
    r["collision_at_fault"] = False
    problems = verify_episode(p, r).problems
    assert any("contact is with the static map" in q for q in problems), problems


def test_no_collision_no_fault(corridor):
    r = {**_straight_result(), "collision_at_fault": True}
    assert verify_episode(corridor, r).problems == ["collision_at_fault is true without a "
                                                    "collision"]
    r["collision_at_fault"] = False
    assert verify_episode(corridor, r).ok


def test_older_results_without_the_new_fields_are_checked_without_them(tmp_path):
    p = _scenario(tmp_path, [HEAD_ON])
    r = _result(_standing(100), None, min_clearance=0.2)
    del r["obstacles"], r["collision_at_fault"]
    check = verify_episode(p, r)
    assert check.ok and check.not_checked == ["obstacles", "collision_at_fault"]
    # the agents are still replayed for the clearance: the robot is 0.99 m from its disc
    assert check.min_clearance_between == pytest.approx(0.2)
    report = verify_results([r, r], [p, p])
    assert report.summary()["not_checked"] == {"obstacles": 2, "collision_at_fault": 2}


def test_obstacle_rows_that_do_not_fit_are_problems(tmp_path):
    p = _scenario(tmp_path, [HEAD_ON])
    rows = [[xy] for xy in _holding_from(6.45, 84)]
    r = _result(_standing(100), rows[:-1])
    assert any("obstacles has 99 rows" in q for q in verify_episode(p, r).problems)
    rows[5] = rows[5] + [[0.0, 0.0]]
    r = _result(_standing(100), rows)
    assert any("obstacles[5] has 2 entries" in q for q in verify_episode(p, r).problems)


@pytest.mark.parametrize("claims, field", [
    ({"obstacles": "x"}, "obstacles"),
    ({"obstacles": [3]}, "obstacles[0]"),
    ({"obstacles": [[[1.0, "a"]]]}, "obstacles[0][0][1]"),
    ({"obstacles": [[[1.0, math.nan]]]}, "obstacles[0][0][1]"),
    ({"obstacles": [[[1.0]]]}, "obstacles[0][0]"),
    ({"collision_at_fault": "no"}, "collision_at_fault"),
    ({"collision_at_fault": None}, "collision_at_fault"),
])
def test_malformed_new_fields_are_bad_input(corridor, claims, field):
    with pytest.raises(JaxnavError) as e:
        verify_episode(corridor, {**_success_result(), **claims})
    assert e.value.field == field


@pytest.mark.parametrize("change, field", [
    ({"at_end": "leave"}, "obstacles[0].at_end"),
    ({"reactive": "yes"}, "obstacles[0].reactive"),
    ({"waypoints": []}, "obstacles[0].waypoints"),
    ({"waypoints": [[1.0, math.inf]]}, "obstacles[0].waypoints[0][1]"),
    ({"speed": -1.0}, "obstacles[0].speed"),
    ({"yield_gap": -0.5}, "obstacles[0].yield_gap"),
])
def test_a_malformed_route_is_bad_input(tmp_path, change, field):
    p = _scenario(tmp_path, [{**HEAD_ON, **change}])
    with pytest.raises(JaxnavError) as e:
        verify_episode(p, _result(_standing(3), [[[6.45, 2.5]]] * 3))
    assert e.value.field == field
