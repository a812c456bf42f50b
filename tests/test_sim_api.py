"""simulate(): planning + batched episodes, result format, planners, overrides."""

import json
import math

import numpy as np
import pytest

from jaxnav.dwa.types import DWAConfig
from jaxnav.errors import ConfigError
from jaxnav.grid import Grid
from jaxnav.sim import simulate
from jaxnav.sim.driver import simulate_batch_jit
from jaxnav.sim.examples import corridor
from jaxnav.sim.scenario import ObstacleSpec, Scenario, save_scenario

SMALL = DWAConfig.improved(n_v=5, n_omega=7)
RESULT_KEYS = {"scenario", "planner", "success", "collision", "reason", "travel_time",
               "path_length", "min_clearance", "steps", "robot_radius", "goal_tolerance",
               "compute_time_s", "global_path", "key_nodes", "trajectory"}


def walled_off():
    occ = np.zeros((6, 12), bool)
    occ[:, 6] = True  # a full wall: the right half cannot be reached
    occ[0, :] = occ[-1, :] = True
    return Scenario(grid=Grid(occ, 0.5), start=(1.0, 1.5, 0.0), goal=(4.5, 1.5),
                    time_limit=10.0, name="walled")


@pytest.fixture(scope="module")
def results():
    scns = [corridor(length=20, width=4, time_limit=25.0, name="free"), walled_off(),
            corridor(length=12, width=4, time_limit=20.0, name="small-robot",
                     obstacles=[ObstacleSpec("linear", (4.0, 2.5), (0.0, -0.2), 0.3)]).with_(
                robot={"radius": 0.2, "v_max": 0.5})]
    return scns, simulate(scns, config=SMALL)


def test_result_keys_and_json(results):
    _, res = results
    assert [r["scenario"] for r in res] == ["free", "walled", "small-robot"]
    for r in res:
        assert RESULT_KEYS <= set(r), RESULT_KEYS - set(r)
        assert {"stuck", "cumulative_abs_domega", "cumulative_abs_dheading", "plan_length",
                "plan_time_s"} <= set(r)
        assert r["planner"] == "improved"
        json.dumps(r, allow_nan=False)  # valid JSON: no NaN / inf anywhere
        assert r["reason"] in ("goal", "collision", "timeout", "no_path")
        assert r["success"] == (r["reason"] == "goal")
        assert r["collision"] == (r["reason"] == "collision")
    # float32 parameters are reported as written: the default tolerance 0.3, not 0.30000001
    assert res[0]["goal_tolerance"] == 0.3
    m = res[0]["plan_margin"]  # D as written (its float32 would print 0.30000001...)
    assert m is not None and m == float(str(np.float32(m)))


def test_params_are_reported_as_written():
    from jaxnav.dwa.types import DWAParams, decimal_float32
    p = DWAParams.default(alpha=0.07, safety_distance=0.45)
    d = p.to_decimal_dict()
    assert d["alpha"] == 0.07 and d["safety_distance"] == 0.45 and d["goal_tolerance"] == 0.3
    assert p.to_dict()["alpha"] == float(np.float32(0.07)) != 0.07  # the exact float32
    # the decimal rounds back to the same float32, for every field
    assert all(np.float32(d[k]) == np.float32(v) for k, v in p.to_dict().items())
    assert decimal_float32(1 / 3) == 0.33333334


def test_free_corridor_result(results):
    scns, res = results
    r, s = res[0], scns[0]
    assert r["success"] and r["reason"] == "goal"
    tr = np.asarray(r["trajectory"])
    assert tr.shape == (r["steps"] + 1, 6)
    assert np.allclose(tr[0], [0.0, *s.start, 0.0, 0.0], atol=1e-6)
    assert math.dist(tr[-1, 1:3], s.goal) <= r["goal_tolerance"] + 1e-6
    assert r["travel_time"] == pytest.approx(tr[-1, 0]) == pytest.approx(r["steps"] * 0.1)
    kn = np.asarray(r["key_nodes"])
    assert kn.shape[1] == 2 and np.allclose(kn[-1], s.grid.cell_to_world(
        s.grid.world_to_cell(s.goal)))
    gp = np.asarray(r["global_path"])
    assert len(gp) >= len(kn) and np.allclose(gp[0], kn[0])
    assert r["compute_time_s"] >= r["plan_time_s"] > 0


def test_no_path_is_reported_not_simulated(results):
    _, res = results
    r = res[1]
    assert r["reason"] == "no_path" and not r["success"] and not r["collision"]
    assert r["steps"] == 0 and r["travel_time"] == 0 and r["path_length"] == 0
    assert r["trajectory"] == [[0.0, 1.0, 1.5, 0.0, 0.0, 0.0]]
    assert r["global_path"] == [] and r["key_nodes"] == []
    assert r["min_clearance"] == pytest.approx(1.0 - 0.3)  # 1 m from the walls and the edge


def test_robot_overrides_apply(results):
    _, res = results
    r = res[2]
    assert r["robot_radius"] == 0.2
    tr = np.asarray(r["trajectory"])
    assert tr[:, 4].max() <= 0.5 + 1e-6
    assert tr[:, 4].max() > 0.3  # it did drive


def test_paths_params_and_planners(tmp_path):
    scn = corridor(length=14, width=4, time_limit=3.0, name="c")
    path = save_scenario(scn, tmp_path / "c.json")
    (r,) = simulate([path], planner="traditional", params={"alpha": 0.2}, config=SMALL,
                    keep_trajectory=False)
    assert r["scenario"] == "c" and r["planner"] == "traditional"
    assert r["params"]["alpha"] == pytest.approx(0.2)
    assert r["trajectory"] is None and r["reason"] == "timeout" and r["steps"] == 30
    with pytest.raises(ConfigError, match="unknown planner"):
        simulate([scn], planner="dijkstra")
    with pytest.raises(ConfigError):
        simulate([scn], params={"alpha": -1.0})


def test_goal_tolerance_override():
    scn = corridor(length=14, width=4, time_limit=20.0, goal_tolerance=2.0)
    (r,) = simulate(scn, config=SMALL)
    assert r["goal_tolerance"] == 2.0 and r["success"]
    assert 1.9 <= math.dist(r["trajectory"][-1][1:3], scn.goal) <= 2.0


def test_second_call_with_the_same_shapes_does_not_recompile():
    a = corridor(length=14, width=4, time_limit=4.0, name="a")
    b = corridor(length=13, width=4, time_limit=3.5, name="b")  # pads to the same shapes
    simulate([a], config=SMALL, keep_trajectory=False)
    n = simulate_batch_jit._cache_size()
    simulate([b], config=SMALL, keep_trajectory=False)
    assert simulate_batch_jit._cache_size() == n


def test_chunks_give_the_same_results():
    scns = [corridor(length=n, width=4, time_limit=t, name=f"c{n}",
                     obstacles=[ObstacleSpec("linear", (3.0, 0.0), (0.0, 0.4), 0.3)])
            for n, t in ((12, 4.0), (14, 5.0), (16, 3.0))]
    whole = simulate(scns, config=SMALL)
    chunked = simulate(scns, config=SMALL, chunk_size=2)  # two chunks, the last one padded
    for a, b in zip(chunked, whole):
        assert a["scenario"] == b["scenario"]
        assert a["reason"] == b["reason"] and a["steps"] == b["steps"]
        np.testing.assert_allclose(a["trajectory"], b["trajectory"], atol=1e-5)
    assert len({len(r["trajectory"]) for r in whole}) == 3


def test_episode_shapes_pad_the_world_with_the_map():
    from jaxnav.sim.api import episode_shapes
    from jaxnav.sim.batching import auto_subdivide
    a = corridor(length=14, width=4, name="a")
    b = corridor(length=13, width=4, name="b")
    sa, sb = episode_shapes([a], [None]), episode_shapes([b], [None])
    assert sa["map"] == sb["map"] and sa["world"] == sb["world"]  # one compilation for both
    k = auto_subdivide(a.grid.resolution, shape=a.grid.shape)
    for s in (a, b):  # the world covers the map at its subdivision
        assert sa["world"][0] >= s.grid.height * k and sa["world"][1] >= s.grid.width * k
    assert episode_shapes([a], [None], replanning=True)["key_nodes"] == sa["key_nodes"] + 16


def test_global_plans_is_what_simulate_follows(results):
    from jaxnav.astar import AStarConfig
    from jaxnav.sim.api import episode_configs, global_plans
    scns, res = results
    plans = global_plans(scns, "improved", configs=episode_configs(scns, SMALL))
    for pl, r in zip(plans, res):
        assert pl.found == (r["reason"] != "no_path")
        np.testing.assert_allclose(np.asarray(pl.key_nodes).reshape(-1, 2),
                                   np.asarray(r["key_nodes"]).reshape(-1, 2))
        assert pl.metrics["plan_margin"] == r["plan_margin"]
    with pytest.raises(ConfigError):  # only A* pipelines take another A* configuration
        global_plans(scns[:1], "rrt-dwa", astar_config=AStarConfig.improved())
