"""The Ray backend gives the same rows as the local one (a local Ray instance, 2 CPUs)."""

import pytest

pytest.importorskip("pyarrow")
pd = pytest.importorskip("pandas")
ray = pytest.importorskip("ray")

from jaxnav.sweep import load_results, run_sweep
from jaxnav.sweep.synthetic import SyntheticEvaluator

CFG = {
    "scenarios": {"generator": "warehouse", "count": 25, "seed": 2},
    "search": {"method": "random", "samples": 6, "seed": 3,
               "space": {"alpha": {"lo": 0.01, "hi": 0.2, "log": True},
                         "gamma": {"lo": 0.0, "hi": 0.3}}},
    "run": {"chunk_episodes": 16},
}


@pytest.fixture(scope="module")
def local_ray():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def test_ray_equals_local(tmp_path, local_ray):
    ev = SyntheticEvaluator()
    local = run_sweep(CFG, tmp_path / "local", quiet=True, evaluator=ev, plots=False)
    remote = run_sweep(CFG, tmp_path / "ray", backend="ray", quiet=True, evaluator=ev,
                       plots=False)
    assert remote.chunks_run == local.chunks_run == 10
    pd.testing.assert_frame_equal(load_results(tmp_path / "ray"),
                                  load_results(tmp_path / "local"))
    assert remote.best == local.best
    # the driver's instance is still up: run_sweep does not stop a Ray it did not start
    assert ray.is_initialized()


def test_ray_equals_local_on_the_simulator(tmp_path, local_ray):
    """Ray workers run the real simulator (each compiles once) and give the local rows."""
    from jaxnav.sim.examples import room_scenarios
    from jaxnav.sim.scenario import save_scenario
    (tmp_path / "scn").mkdir()
    for i, s in enumerate(room_scenarios(4, 5, time_limit=8.0)[0]):
        save_scenario(s, tmp_path / "scn" / f"room{i}.json")
    cfg = tmp_path / "sweep.toml"
    cfg.write_text('[scenarios]\nfiles = "scn/*.json"\n'
                   '[planner]\nastar_safety_distance = "robot"\n'
                   '[search]\n[search.space]\ngamma = [0.1, 0.3]\n[run]\nchunk_episodes = 4\n')
    run_sweep(cfg, tmp_path / "local", quiet=True, plots=False)
    run_sweep(cfg, tmp_path / "ray", backend="ray", quiet=True, plots=False)
    pd.testing.assert_frame_equal(load_results(tmp_path / "ray"),
                                  load_results(tmp_path / "local"))
