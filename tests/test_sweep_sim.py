"""The sweep driver on the real simulator: rows equal jaxnav.sim.simulate's, kill -9 + resume,
several local devices, BARN scenarios. Tiny scenarios (a 10 x 10 m room) keep it small."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

pytest.importorskip("pyarrow")
pd = pytest.importorskip("pandas")

from jaxnav.errors import ConfigError
from jaxnav.sweep import (
    load_results,
    run_sweep,
    store,
)

N_SCENARIOS = 6

TOML = """
[scenarios]
files = "scn/*.json"
[planner]
name = "improved"
astar_safety_distance = "robot"
[search]
method = "grid"
[search.space]
alpha = [0.05, 0.2]
[objective]
success = 1.0
travel_time = -0.01
collision = -1.0
[run]
chunk_episodes = 4
"""


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    from jaxnav.sim.examples import room_scenarios
    from jaxnav.sim.scenario import save_scenario
    root = tmp_path_factory.mktemp("tiny")
    (root / "scn").mkdir()
    scenarios = room_scenarios(N_SCENARIOS, 3, time_limit=12.0)[0]
    for i, s in enumerate(scenarios):
        save_scenario(s, root / "scn" / f"room{i}.json")
    cfg = root / "sweep.toml"
    cfg.write_text(TOML)
    run_sweep(cfg, root / "ref", quiet=True, plots=False)
    return root, cfg, load_results(root / "ref")


def test_rows_equal_simulate(tiny):
    from jaxnav.sim import load_scenario, simulate
    root, _, df = tiny
    assert len(df) == 2 * N_SCENARIOS
    files = sorted((root / "scn").glob("*.json"))
    scenarios = [load_scenario(f) for f in files]
    for pid, alpha in enumerate([0.05, 0.2]):
        ref = simulate(scenarios, "improved", params={"alpha": alpha}, keep_trajectory=False)
        rows = df[df["point_id"] == pid].sort_values("scenario_id")
        assert list(rows["scenario"]) == [r["scenario"] for r in ref]
        for (_, row), r in zip(rows.iterrows(), ref):
            assert row["reason"] == r["reason"]
            assert row["steps"] == r["steps"]
            assert bool(row["success"]) == r["success"]
            assert bool(row["collision"]) == r["collision"]
            assert bool(row["stuck"]) == r["stuck"]
            assert row["travel_time"] == pytest.approx(r["travel_time"], abs=1e-5)
            assert row["path_length"] == pytest.approx(r["path_length"], rel=1e-5, abs=1e-5)
            assert row["min_clearance"] == pytest.approx(r["min_clearance"], rel=1e-5, abs=1e-5)
            assert row["key_nodes"] == len(r["key_nodes"])
            assert row["alpha"] == alpha


def test_recycled_lanes_equal_simulate_in_the_given_order(tmp_path):
    """Fewer lanes than episodes, unequal time limits: the runner admits longest first and
    recycles lanes between blocks; every row is still simulate's, in the scenarios' order."""
    import dataclasses

    from jaxnav.sim import simulate
    from jaxnav.sim.examples import room_scenarios
    from jaxnav.sim.scenario import save_scenario
    from jaxnav.sweep.evaluate import SimEvaluator
    limits = [6.0, 11.0, 7.5, 9.0, 5.0, 10.0, 8.0]
    scenarios = [dataclasses.replace(s, time_limit=t)
                 for s, t in zip(room_scenarios(len(limits), 5)[0], limits)]
    (tmp_path / "scn").mkdir()
    for i, s in enumerate(scenarios):
        save_scenario(s, tmp_path / "scn" / f"room{i}.json")
    cfg = tmp_path / "sweep.toml"
    cfg.write_text(TOML.replace("alpha = [0.05, 0.2]", "alpha = [0.05]")
                   .replace("chunk_episodes = 4", f"chunk_episodes = {len(limits)}"))
    run_sweep(cfg, tmp_path / "out", quiet=True, plots=False,
              evaluator=SimEvaluator(lanes=2, block_steps=7))
    df = load_results(tmp_path / "out").sort_values("scenario_id")
    ref = simulate(scenarios, "improved", params={"alpha": 0.05}, keep_trajectory=False)
    assert len({r["steps"] for r in ref}) > 2  # the episodes end at different blocks
    assert [int(x) for x in df["steps"]] == [r["steps"] for r in ref]
    assert list(df["reason"]) == [r["reason"] for r in ref]
    np.testing.assert_allclose(df["path_length"], [r["path_length"] for r in ref],
                               rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(df["min_clearance"], [r["min_clearance"] for r in ref],
                               rtol=1e-5, atol=1e-5)


def test_recent_worlds_keeps_the_last_added():
    from jaxnav.sim.driver import RecentWorlds
    d = RecentWorlds(2)
    for k in "abc":
        d[k] = k.upper()
    assert list(d) == ["b", "c"] and d["c"] == "C"


def test_planner_dwa_table_reaches_the_episodes(tiny, tmp_path):
    """``[planner.dwa]`` (static DWA options) gives the rows simulate gives with that config."""
    from jaxnav.dwa import DWAConfig
    from jaxnav.sim import load_scenario, simulate
    root, _, default_rows = tiny
    toml = TOML.replace('astar_safety_distance = "robot"',
                        'astar_safety_distance = "robot"\n[planner.dwa]\nrollout = "ramp_omega"')
    toml = toml.replace("alpha = [0.05, 0.2]", "alpha = [0.05]")
    cfg = root / "sweep_dwa.toml"
    cfg.write_text(toml)
    run_sweep(cfg, tmp_path / "out", quiet=True, plots=False)
    df = load_results(tmp_path / "out").sort_values("scenario_id")
    scenarios = [load_scenario(f) for f in sorted((root / "scn").glob("*.json"))]
    ref = simulate(scenarios, "improved", params={"alpha": 0.05}, keep_trajectory=False,
                   config=DWAConfig.improved(rollout="ramp_omega"))
    assert [int(x) for x in df["steps"]] == [r["steps"] for r in ref]
    assert list(df["reason"]) == [r["reason"] for r in ref]
    np.testing.assert_allclose(df["path_length"], [r["path_length"] for r in ref], rtol=1e-6)
    # and it is not the default configuration's run (the fixture's alpha = 0.05 rows)
    plain = default_rows[default_rows["point_id"] == 0].sort_values("scenario_id")
    assert not np.allclose(df["path_length"], plain["path_length"])


def test_kill_9_of_the_cli_then_resume(tiny, tmp_path):
    _root, cfg, ref = tiny
    out = tmp_path / "killed"
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    proc = subprocess.Popen([sys.executable, "-m", "jaxnav.cli", "sweep", str(cfg), "--out", str(out),
                             "--quiet"], env=env, stderr=subprocess.PIPE)
    try:
        deadline = time.time() + 300
        while not store.finished_chunks(out):
            if proc.poll() is not None:
                pytest.fail(f"sweep ended before the kill: {proc.stderr.read().decode()}")
            assert time.time() < deadline
            time.sleep(0.005)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(30)
    finally:
        if proc.poll() is None:
            proc.kill()
    done = store.finished_chunks(out)
    assert 1 <= len(done) <= 3  # 12 episodes in 3 chunks of 4: killed before the end
    with pytest.raises(ConfigError, match="--resume"):
        run_sweep(cfg, out, quiet=True)
    res = run_sweep(cfg, out, resume=True, quiet=True, plots=False)
    assert res.chunks_skipped == len(done)
    pd.testing.assert_frame_equal(load_results(out), ref)
    assert json.loads((out / "manifest.json").read_text())["status"] == "complete"


def test_two_local_devices_same_rows(tiny, tmp_path):
    _root, cfg, ref = tiny
    out = tmp_path / "two"
    env = dict(os.environ, JAX_PLATFORMS="cpu",
               XLA_FLAGS="--xla_force_host_platform_device_count=2")
    r = subprocess.run([sys.executable, "-m", "jaxnav.cli", "sweep", str(cfg), "--out", str(out),
                        "--quiet"], env=env, check=False, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    m = json.loads((out / "manifest.json").read_text())
    assert len(m["devices"]) == 2
    got = load_results(out)
    # Sharding changes the per-device batch shape, and XLA's CPU code for another shape may
    # round float32 differently (seen: 1 ulp, growing along a trajectory). Same device count
    # gives identical rows (the determinism tests); across counts, every row is present,
    # outcomes agree and metrics agree closely.
    assert list(got.columns) == list(ref.columns)
    for col in ("point_id", "scenario_id", "success", "collision", "reason"):
        assert got[col].tolist() == ref[col].tolist(), col
    for col in ("travel_time", "path_length", "min_clearance"):
        np.testing.assert_allclose(got[col], ref[col], rtol=5e-2, atol=1e-2, err_msg=col)


def test_safety_distance_too_small_for_the_map(tiny, tmp_path):
    root, _, _ = tiny
    cfg = root / "small_d.toml"
    # room cells are 0.5 m: D = safety_distance = 0.2 m violates eq. 9 (D > res/2)
    cfg.write_text(TOML.replace('astar_safety_distance = "robot"\n', "")
                   .replace("alpha = [0.05, 0.2]", "safety_distance = [0.2, 0.6]"))
    with pytest.raises(ConfigError) as e:
        run_sweep(cfg, tmp_path / "o", quiet=True)
    assert e.value.field == "search.space.safety_distance"
    assert not (tmp_path / "o").exists()  # found before anything was written


def test_safety_distance_replans(tiny, tmp_path):
    root, _, _ = tiny
    cfg = root / "d.toml"
    cfg.write_text(TOML.replace('astar_safety_distance = "robot"\n', "")
                   .replace("alpha = [0.05, 0.2]", "safety_distance = [0.3, 0.6]"))
    res = run_sweep(cfg, tmp_path / "d", quiet=True, plots=False)
    df = res.results()
    from jaxnav.astar import AStarConfig, plan
    from jaxnav.dwa.types import DWAConfig
    from jaxnav.sim import load_scenario
    files = sorted((root / "scn").glob("*.json"))
    cspace = 0
    for _, row in df.iterrows():
        s = load_scenario(files[row["scenario_id"]])
        sd = row["safety_distance"]
        # Reference: A* smoothing with D = the point's safety_distance, on the map with every
        # cell blocked whose centre is within radius + margin of a blocked square (the
        # configuration space simulate plans in; margin = max(D, hard margin) first).
        radius, hard = 0.3, DWAConfig.improved().hard_margin
        occ = s.grid.occupancy | (s.grid.distance_field < radius + max(sd, hard))
        a, b = tuple(s.grid.world_to_cell(s.start[:2])), tuple(s.grid.world_to_cell(s.goal))
        if occ[a[1], a[0]] or occ[b[1], b[0]]:
            continue  # start/goal inside the margin: simulate frees its surroundings
        p = plan(s.grid.with_occupancy(occ), a, b, AStarConfig.improved(safety_distance=sd))
        if not p.found:
            continue  # simulate falls back to smaller margins
        cspace += 1
        assert row["key_nodes"] == len(p.key_nodes)
        assert row["plan_length"] == pytest.approx(p.length)
    assert cspace >= 3  # the reference covered enough rows to mean something
    assert len(list((tmp_path / "d" / "cache").glob("plans-*.npz"))) == 2  # one per D


def test_rows_equal_simulate_with_replanning(tmp_path):
    """A static obstacle that appears on the route: the sweep replans exactly as simulate."""
    from jaxnav.sim import load_scenario, simulate
    from jaxnav.sim.examples import room_scenarios
    from jaxnav.sim.scenario import ObstacleSpec, save_scenario
    (tmp_path / "scn").mkdir()
    scns = room_scenarios(2, 5, n_obstacles=1, time_limit=15.0)[0]
    for i, s in enumerate(scns):
        mid = ((s.start[0] + s.goal[0]) / 2, (s.start[1] + s.goal[1]) / 2)
        s = s.with_(obstacles=s.obstacles + (ObstacleSpec("static", mid, (0.0, 0.0), 0.4,
                                                          appear_at=1.0),))
        save_scenario(s, tmp_path / "scn" / f"r{i}.json")
    cfg = tmp_path / "sweep.toml"
    cfg.write_text(TOML.replace("alpha = [0.05, 0.2]", "alpha = [0.05]"))
    df = run_sweep(cfg, tmp_path / "o", quiet=True, plots=False).results()
    files = sorted((tmp_path / "scn").glob("*.json"))
    ref = simulate([load_scenario(f) for f in files], "improved", params={"alpha": 0.05},
                   keep_trajectory=False)
    assert sum(r["replans"] for r in ref) >= 1  # the case this test is about
    rows = df.sort_values("scenario_id")
    for (_, row), r in zip(rows.iterrows(), ref):
        assert row["reason"] == r["reason"] and row["steps"] == r["steps"]
        assert row["path_length"] == pytest.approx(r["path_length"], rel=1e-5, abs=1e-5)
        assert row["min_clearance"] == pytest.approx(r["min_clearance"], rel=1e-5, abs=1e-5)


def test_barn_scenarios(bench):
    from jaxnav.maps import barn_start_goal
    from jaxnav.sim.scenario import static_clearance
    from jaxnav.sweep.evaluate import barn_scenarios
    scns = barn_scenarios(3, bench / "barn")
    for i, s in enumerate(scns):
        s.validate()
        _, (gx, gy) = barn_start_goal(i, bench / "barn")
        ref = s.grid.cell_to_world(np.asarray(s.grid.meta["reference_path"]))
        # the start is on the reference path, the first point where the robot disc fits
        j = int(np.argmin(np.hypot(*(ref - s.start[:2]).T)))
        np.testing.assert_allclose(ref[j], s.start[:2])
        assert static_clearance(s.grid, ref[j]) > 0.3
        assert all(static_clearance(s.grid, p) <= 0.32 for p in ref[:j])
        np.testing.assert_allclose(s.goal, s.grid.cell_to_world((gx, gy)))
        assert s.grid.shape == (30, 30) and s.grid.resolution == pytest.approx(0.15)
        assert s.obstacles == () and s.time_limit > 15


def test_barn_config(bench, tmp_path):
    from jaxnav.sweep import load_sweep_config
    cfg = tmp_path / "barn.toml"
    cfg.write_text(f'[scenarios]\ngenerator = "barn"\ncount = 2\ndata_dir = "{bench / "barn"}"\n'
                   '[search]\n[search.space]\nalpha = [0.05]\n')
    c = load_sweep_config(cfg)
    assert c.scenarios.n_scenarios == 2
    bad = tmp_path / "bad.toml"
    bad.write_text(cfg.read_text().replace("count = 2", "count = 301"))
    with pytest.raises(ConfigError) as e:
        load_sweep_config(bad)
    assert e.value.field == "scenarios.count"
    nodir = tmp_path / "nodir.toml"
    nodir.write_text(cfg.read_text().replace(str(bench / "barn"), str(tmp_path / "nothing")))
    with pytest.raises(ConfigError) as e:
        load_sweep_config(nodir)
    assert e.value.field == "scenarios.data_dir"


def test_barn_sweep_runs(bench, tmp_path):
    cfg = tmp_path / "barn.toml"
    cfg.write_text(f'[scenarios]\ngenerator = "barn"\ncount = 2\ndata_dir = "{bench / "barn"}"\n'
                   '[search]\n[search.space]\nalpha = [0.05]\n')
    res = run_sweep(cfg, tmp_path / "o", quiet=True, plots=False)
    df = res.results()
    assert list(df["scenario"]) == ["barn-000", "barn-001"]
    assert set(df["reason"]) <= {"goal", "collision", "timeout", "no_path"}
    assert (df["seed"] == -1).all()


@pytest.mark.parametrize("options,field", [({"size_m": [2.0, 2.0]}, "scenarios.options.size_m"),
                                           ({"no_such_option": 1}, "scenarios.options")])
def test_bad_generator_option_writes_nothing(tmp_path, options, field):
    cfg = {"scenarios": {"generator": "warehouse", "count": 2, "seed": 0, "options": options},
           "search": {"space": {"alpha": [0.05]}}}
    with pytest.raises(ConfigError) as e:
        run_sweep(cfg, tmp_path / "o", quiet=True)
    assert e.value.field.startswith(field)
    assert not (tmp_path / "o").exists()


def test_planned_episode_batch_holds_the_scenarios_with_a_path(tiny):
    from jaxnav.sweep.config import load_sweep_config
    from jaxnav.sweep.evaluate import planned_episode_batch
    root, cfg_path, _ = tiny
    cfg = load_sweep_config(cfg_path)
    batch, ids, prepared = planned_episode_batch(cfg, 0.15)
    assert ids == list(range(N_SCENARIOS))  # the rooms all have a path
    assert batch.start.shape == (N_SCENARIOS, 3)
    assert batch.key_nodes.shape[1] % 8 == 0
    np.testing.assert_allclose(np.asarray(batch.start),
                               [s.start for s in prepared.data.scenarios], rtol=0, atol=1e-6)
    # the last real key node of every route is its goal
    n = np.asarray(batch.n_key_nodes)
    last = np.asarray(batch.key_nodes)[np.arange(N_SCENARIOS), n - 1]
    np.testing.assert_allclose(last, np.asarray(batch.goal), atol=1e-6)
