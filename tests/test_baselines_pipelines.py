"""The "astar-apf" and "rrt-dwa" pipelines end to end: jaxnav.simulate, the registry, the CLI."""

import json
import math

import numpy as np
import pytest

from jaxnav.baselines import rrt_plan
from jaxnav.dwa.types import DWAConfig
from jaxnav.grid import Grid
from jaxnav.pipelines import get_pipeline, pipelines
from jaxnav.sim import simulate
from jaxnav.sim.examples import room_scenarios
from jaxnav.sim.scenario import Scenario, save_scenario

SMALL = DWAConfig.improved(n_v=5, n_omega=7)  # fewer DWA candidates: quicker to compile
RESULT_KEYS = {"scenario", "planner", "success", "collision", "reason", "travel_time",
               "path_length", "min_clearance", "steps", "robot_radius", "goal_tolerance",
               "compute_time_s", "global_path", "key_nodes", "trajectory"}


def walled_off():
    occ = np.zeros((6, 12), bool)
    occ[:, 6] = True  # the right half cannot be reached
    occ[0, :] = occ[-1, :] = True
    return Scenario(grid=Grid(occ, 0.5), start=(1.0, 1.5, 0.0), goal=(4.5, 1.5),
                    time_limit=10.0, name="walled")


@pytest.fixture(scope="module")
def scenarios():
    scns, _ = room_scenarios(3, 0, n_obstacles=1, time_limit=40.0)
    return [*scns, walled_off()]


@pytest.fixture(scope="module")
def results(scenarios):
    return {p: simulate(scenarios, planner=p, config=SMALL) for p in ("astar-apf", "rrt-dwa")}


def test_registered():
    assert {"astar-apf", "rrt-dwa"} <= set(pipelines())
    assert get_pipeline("astar-apf").controller is not None
    assert get_pipeline("rrt-dwa").controller is None  # the DWA
    assert get_pipeline("rrt-dwa").dwa_config() == DWAConfig.improved()


@pytest.mark.parametrize("planner", ["astar-apf", "rrt-dwa"])
def test_result_format(results, scenarios, planner):
    res = results[planner]
    assert len(res) == len(scenarios)
    for r, s in zip(res, scenarios):
        assert RESULT_KEYS <= set(r), RESULT_KEYS - set(r)
        json.dumps(r, allow_nan=False)
        assert r["planner"] == planner and r["scenario"] == s.name
        assert r["reason"] in ("goal", "collision", "timeout", "no_path")
        assert r["success"] == (r["reason"] == "goal")
        assert r["collision"] == (r["reason"] == "collision")
        if r["reason"] == "no_path":
            continue
        tr = np.asarray(r["trajectory"])
        assert tr.shape == (r["steps"] + 1, 6)
        np.testing.assert_allclose(tr[0, 1:4], s.start, atol=1e-5)
        kn = np.asarray(r["key_nodes"])
        assert np.hypot(*(kn[-1] - s.goal)) <= s.grid.resolution
        assert r["plan_time_s"] > 0 and r["compute_time_s"] >= r["plan_time_s"]
        if r["success"]:
            assert math.dist(tr[-1, 1:3], s.goal) <= r["goal_tolerance"] + 1e-5
    assert res[-1]["reason"] == "no_path" and res[-1]["steps"] == 0


def test_apf_reaches_goals_in_the_room(results):
    ok = [r["success"] for r in results["astar-apf"][:3]]
    assert sum(ok) >= 2, [r["reason"] for r in results["astar-apf"]]


def test_rrt_dwa_plan_is_the_rrt(results, scenarios):
    for r, s in zip(results["rrt-dwa"][:3], scenarios):
        assert r["plan_found"] and r["plan_expanded"] >= 2
        ref = rrt_plan(s.grid, s.start, s.goal, r["robot_radius"])
        np.testing.assert_allclose(np.asarray(r["key_nodes"]), ref.key_nodes)
        np.testing.assert_allclose(np.asarray(r["global_path"]), ref.path)
        np.testing.assert_allclose(r["key_nodes"][0], s.start[:2])
        assert r["plan_length"] == pytest.approx(ref.length)
        assert r["plan_turns"] == ref.turns
    walled = results["rrt-dwa"][-1]
    assert walled["plan_found"] is False and walled["plan_length"] is None
    assert walled["plan_expanded"] >= 1


def test_astar_apf_plans_like_improved(scenarios):
    """Same global plan as the "improved" pipeline (planning only, nothing simulated)."""
    from jaxnav.dwa.types import DWAParams
    p, cfgs = DWAParams.default(), [DWAConfig.improved()] * len(scenarios)
    mine = get_pipeline("astar-apf").plan(scenarios, p, cfgs)
    ref = get_pipeline("improved").plan(scenarios, p, cfgs)
    for a, b in zip(mine, ref):
        assert a.found == b.found
        np.testing.assert_array_equal(a.key_nodes, b.key_nodes)


def test_cli_simulate_rrt_dwa(tmp_path, capsys, scenarios):
    from jaxnav.cli import main
    path = save_scenario(scenarios[0].with_(obstacles=(), time_limit=3.0), tmp_path / "s.json")
    assert main(["simulate", str(path), "--planner", "rrt-dwa", "--json"]) == 0
    out = [json.loads(line) for line in capsys.readouterr().out.splitlines() if line.strip()]
    assert len(out) == 1 and out[0]["planner"] == "rrt-dwa" and RESULT_KEYS <= set(out[0])
