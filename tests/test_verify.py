"""The outside checker (jaxnav.verify): it accepts what the simulator really did and catches each
kind of false claim."""

import copy
import json
import math

import numpy as np
import pytest

from jaxnav.cli import main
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
