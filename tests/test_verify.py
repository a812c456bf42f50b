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
    """A tiny robot stepping over a small obstacle: clear at both rows, overlapping between."""
    scn = copy.deepcopy(CORRIDOR)
    scn["robot"] = {"radius": 0.05, "v_max": 10.0, "a_max": 100.0}
    scn["obstacles"] = [{"kind": "static", "position": [3.0, 2.5], "radius": 0.1}]
    p = tmp_path / "tiny.json"
    p.write_text(json.dumps(scn))
    tr = [[0.0, 1.5, 2.5, 0.0, 0.0, 0.0], [0.1, 2.5, 2.5, 0.0, 10.0, 0.0],
          [0.2, 3.5, 2.5, 0.0, 10.0, 0.0]]
    r = {"scenario": "tiny", "success": True, "collision": False, "trajectory": tr,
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
