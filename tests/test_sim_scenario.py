"""jaxnav-scenario/1 files: round trip, and every malformed input names its file and field."""

import copy
import json
import math

import numpy as np
import pytest

from jaxnav.errors import ScenarioError
from jaxnav.sim.scenario import (
    FORMAT,
    ObstacleSpec,
    load_scenario,
    save_scenario,
    scenario_from_dict,
    scenario_to_dict,
)

GOOD = {
    "format": "jaxnav-scenario/1",
    "map": {"rows": ["##########",
                     "#........#",
                     "#........#",
                     "#...##...#",
                     "#........#",
                     "##########"], "resolution": 1.0},
    "start": {"x": 1.5, "y": 1.5, "theta": 0.0},
    "goal": {"x": 8.5, "y": 4.5},
    "obstacles": [
        {"kind": "linear", "position": [5.0, 2.0], "velocity": [0.0, 0.3], "radius": 0.3},
        {"kind": "sinusoidal", "position": [3.0, 9.0], "velocity": [0.5, 0.0],
         "amplitude": 0.8, "period": 4.0, "radius": 0.3},
        {"kind": "static", "position": [7.5, 4.5], "radius": 0.4, "appear_at": 6.0},
    ],
    "time_limit": 120.0,
}


def write(tmp_path, d, name="s.json"):
    p = tmp_path / name
    p.write_text(d if isinstance(d, str) else json.dumps(d))
    return p


def test_round_trip(tmp_path):
    d = copy.deepcopy(GOOD)
    d.update(robot={"radius": 0.25, "v_max": 0.8, "omega_max": 0.5}, goal_tolerance=0.2,
             name="demo")
    scn = load_scenario(write(tmp_path, d))
    assert scn.name == "demo" and scn.file.endswith("s.json")
    assert scn.start == (1.5, 1.5, 0.0) and scn.goal == (8.5, 4.5)
    assert [o.kind for o in scn.obstacles] == ["linear", "sinusoidal", "static"]
    assert scn.obstacles[2].appear_at == 6.0 and scn.obstacles[0].appear_at == 0.0
    assert scn.robot_radius == 0.25 and scn.goal_tolerance == 0.2
    out = save_scenario(scn, tmp_path / "again.json")
    again = load_scenario(out)
    assert scenario_to_dict(again) == scenario_to_dict(scn)
    assert np.array_equal(again.grid.occupancy, scn.grid.occupancy)
    # '#' in the file is a wall; the written rows use MovingAI '@'.
    assert again.grid.occupancy[3, 4] and not again.grid.occupancy[1, 1]
    assert json.loads(out.read_text())["format"] == FORMAT


def test_round_trip_with_map_file(tmp_path):
    scn = load_scenario(write(tmp_path, GOOD))
    out = save_scenario(scn, tmp_path / "sub" / "x.json", map_as="file")
    d = json.loads(out.read_text())
    assert d["map"] == {"file": "x.map", "resolution": 1.0}
    assert (tmp_path / "sub" / "x.map").is_file()
    again = load_scenario(out)  # relative to the JSON's folder, whatever the working directory
    assert np.array_equal(again.grid.occupancy, scn.grid.occupancy)
    assert again.grid.resolution == 1.0


def test_obstacle_spec_motion_matches_formula():
    o = ObstacleSpec("sinusoidal", (1.0, 2.0), (0.0, 0.5), 0.3, amplitude=2.0, period=4.0)
    # t = 1: p0 + v t + A sin(pi/2) n with n = (-0.5, 0)/0.5 = (-1, 0)
    assert np.allclose(o.position_at(1.0), [1.0 - 2.0, 2.5])


def _set(d, path, value):
    """Set (or with value=DELETE remove) a key given a path like 'obstacles[1].radius'."""
    parts = path.replace("]", "").replace("[", ".").split(".")
    cur = d
    for p in parts[:-1]:
        cur = cur[int(p)] if p.isdigit() else cur[p]
    last = parts[-1]
    if value is DELETE:
        del cur[int(last) if last.isdigit() else last]
    else:
        cur[int(last) if last.isdigit() else last] = value


DELETE = object()

BAD = [
    # (what to change, new value, field the error must name, words the message must contain)
    ("format", "jaxnav-scenario/2", "format", "jaxnav-scenario/1"),
    ("format", DELETE, "format", "missing"),
    ("time_limit", DELETE, "time_limit", "missing"),
    ("obstacles", DELETE, "obstacles", "missing"),
    ("colour", "red", "colour", "unknown key"),
    ("start.z", 1.0, "start.z", "unknown key"),
    ("start.theta", DELETE, "start.theta", "missing"),
    ("map.extra", 1, "map.extra", "unknown key"),
    ("obstacles[0].colour", "red", "obstacles[0].colour", "unknown key"),
    ("obstacles[2].velocity", [0.1, 0.0], "obstacles[2].velocity", "unknown key"),
    ("obstacles[1].period", DELETE, "obstacles[1].period", "missing"),
    ("robot", {"radius": 0.3, "wheels": 4}, "robot.wheels", "unknown key"),
    ("start.x", "1.5", "start.x", "number"),
    ("start.x", True, "start.x", "number"),
    ("goal.y", float("nan"), "goal.y", "finite"),
    ("time_limit", float("inf"), "time_limit", "finite"),
    ("obstacles[0].position", [1.0], "obstacles[0].position", "two numbers"),
    ("obstacles[0].velocity", [0.0, "fast"], "obstacles[0].velocity[1]", "number"),
    ("obstacles[2].radius", -0.4, "obstacles[2].radius", "> 0"),
    ("obstacles[0].radius", 0.0, "obstacles[0].radius", "> 0"),
    ("obstacles[1].period", -4.0, "obstacles[1].period", "> 0"),
    ("obstacles[1].period", 0.0, "obstacles[1].period", "> 0"),
    ("obstacles[2].appear_at", -1.0, "obstacles[2].appear_at", ">= 0"),
    ("time_limit", -5.0, "time_limit", "> 0"),
    ("time_limit", 0, "time_limit", "> 0"),
    ("obstacles[1].velocity", [0.0, 0.0], "obstacles[1].velocity", "non-zero velocity"),
    ("obstacles[0].kind", "teleport", "obstacles[0].kind", "unknown obstacle kind"),
    ("obstacles[0].kind", DELETE, "obstacles[0].kind", "missing"),
    ("obstacles", {"kind": "linear"}, "obstacles", "list"),
    ("map.rows", ["#####", "#..#", "#####"], "map.rows", "ragged"),
    ("map.rows", ["#####", "#.x.#", "#####"], "map.rows", "unknown characters"),
    ("map.resolution", 0.0, "map.resolution", "> 0"),
    ("map.resolution", -1.0, "map.resolution", "> 0"),
    ("map.resolution", DELETE, "map.resolution", "missing"),
    ("goal_tolerance", 0.0, "goal_tolerance", "> 0"),
    ("robot", {"radius": -0.1}, "robot.radius", "> 0"),
    ("name", 7, "name", "string"),
    # start: outside, in a wall, disc overlapping a wall
    ("start.x", -1.0, "start", "outside"),
    ("start.y", 6.5, "start", "outside"),
    ("start.x", 4.5, "start", "overlaps"),  # (4.5, 1.5) is free but 0.5 m from ... see below
    ("start.y", 0.5, "start", "overlaps"),  # inside the top wall
    ("goal.x", 4.5, "goal", "blocked"),
    ("goal.x", 10.5, "goal", "outside"),
]


@pytest.mark.parametrize("path,value,field,words", BAD, ids=[f"{b[0]}={'<deleted>' if b[1] is DELETE else repr(b[1])}" for b in BAD])
def test_bad_file_names_file_and_field(tmp_path, path, value, field, words):
    d = copy.deepcopy(GOOD)
    if path == "start.x" and value == 4.5:
        d["start"]["y"] = 2.75  # 0.25 m from the block at rows 3, cols 4-5: disc 0.3 overlaps
    if path == "goal.x" and value == 4.5:
        d["goal"]["y"] = 3.5  # cell (4, 3) is '#'
    _set(d, path, value)
    f = write(tmp_path, d)
    with pytest.raises(ScenarioError) as e:
        load_scenario(f)
    assert e.value.file == str(f)
    assert e.value.field == field, str(e.value)
    assert words.lower() in e.value.problem.lower(), str(e.value)
    assert str(f) in str(e.value) and field in str(e.value)


def test_start_disc_clearance_uses_robot_radius(tmp_path):
    d = copy.deepcopy(GOOD)
    d["start"] = {"x": 4.5, "y": 2.75, "theta": 0.0}  # 0.25 m from the block below
    d["robot"] = {"radius": 0.2}
    assert load_scenario(write(tmp_path, d)).start[1] == 2.75


@pytest.mark.parametrize("text,line,col", [('{"format": "jaxnav-scenario/1",\n  "map": }', 2, 10),
                                           ("", 1, 1), ('{"a": 1,,}', 1, 9)])
def test_invalid_json_reports_line_and_column(tmp_path, text, line, col):
    f = write(tmp_path, text)
    with pytest.raises(ScenarioError) as e:
        load_scenario(f)
    assert e.value.file == str(f)
    assert f"line {line}, column {col}" in e.value.problem


def test_not_an_object_and_missing_file(tmp_path):
    with pytest.raises(ScenarioError) as e:
        load_scenario(write(tmp_path, "[1, 2]"))
    assert "object" in e.value.problem
    with pytest.raises(ScenarioError) as e:
        load_scenario(tmp_path / "nope.json")
    assert e.value.file == str(tmp_path / "nope.json")


def test_map_file_missing_and_malformed(tmp_path):
    d = copy.deepcopy(GOOD)
    d["map"] = {"file": "m.map", "resolution": 0.5}
    f = write(tmp_path, d)
    with pytest.raises(ScenarioError) as e:
        load_scenario(f)
    assert e.value.field == "map.file" and "not found" in e.value.problem
    (tmp_path / "m.map").write_text("type octile\nheight 2\nwidth 3\nmap\n...\n..\n")
    with pytest.raises(ScenarioError) as e:
        load_scenario(f)
    assert e.value.file == str(f) and e.value.field == "map.file"
    assert "m.map" in e.value.problem


def test_map_with_both_rows_and_file(tmp_path):
    d = copy.deepcopy(GOOD)
    d["map"]["file"] = "x.map"
    with pytest.raises(ScenarioError) as e:
        scenario_from_dict(d, file="inline.json")
    assert e.value.field == "map" and e.value.file == "inline.json"


def test_values_keep_their_numbers():
    d = copy.deepcopy(GOOD)
    d["obstacles"][1]["amplitude"] = -0.5  # a phase flip, allowed
    scn = scenario_from_dict(d)
    assert scn.obstacles[1].amplitude == -0.5 and math.isclose(scn.obstacles[1].period, 4.0)
