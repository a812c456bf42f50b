"""JAX's persistent compilation cache as the `jaxnav` command turns it on (jaxnav.cache)."""

import json
import os
import subprocess
import sys

from jaxnav.cache import cache_entries, default_cache_dir, enable_compilation_cache


def test_where_the_cache_goes(monkeypatch, tmp_path):
    monkeypatch.setenv("JAXNAV_CACHE_DIR", str(tmp_path / "c"))
    assert default_cache_dir() == tmp_path / "c"
    for off in ("off", "OFF", "0", "", "none"):
        monkeypatch.setenv("JAXNAV_CACHE_DIR", off)
        assert default_cache_dir() is None and enable_compilation_cache() is None
    monkeypatch.delenv("JAXNAV_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert default_cache_dir() == tmp_path / "xdg" / "jaxnav" / "xla"
    # a folder that cannot be made leaves the cache off instead of failing the run
    (tmp_path / "file").write_text("x")
    assert enable_compilation_cache(tmp_path / "file" / "sub") is None
    assert cache_entries(tmp_path / "missing") == 0 and cache_entries(None) == 0
    # only JAX's program files count (not their access-time files, nor the lock)
    (tmp_path / "c2").mkdir()
    for name in ("jit_f-1a2b-cache", "jit_f-1a2b-atime", ".lockfile"):
        (tmp_path / "c2" / name).write_text("x")
    assert cache_entries(tmp_path / "c2") == 1


def test_a_folder_that_exists_but_cannot_be_written_leaves_the_cache_off(tmp_path):
    # JAX would otherwise wait out its file-lock timeout on every read and write
    unwritable = "/proc/self/fdinfo"  # exists, and root cannot create files there either
    if not os.path.isdir(unwritable):
        import pytest
        pytest.skip("needs Linux /proc")
    assert enable_compilation_cache(unwritable) is None


def _simulate(scenario, cache_dir):
    env = dict(os.environ, JAXNAV_CACHE_DIR=str(cache_dir))
    p = subprocess.run([sys.executable, "-m", "jaxnav.cli", "simulate", str(scenario), "--json"],
                       check=False, capture_output=True, text=True, timeout=600, env=env)
    assert p.returncode == 0, p.stderr
    (line,) = p.stdout.splitlines()
    return json.loads(line)


def _without_timings(result):
    return {k: v for k, v in result.items() if k not in ("plan_time_s", "sim_time_s", "compute_time_s")}


def test_cold_and_warm_runs_give_the_same_episode(tmp_path):
    from jaxnav.sim.examples import room_scenarios
    from jaxnav.sim.scenario import save_scenario
    f = save_scenario(room_scenarios(1, 0, time_limit=3.0)[0][0], tmp_path / "s.json")
    cache = tmp_path / "xla"
    cold = _simulate(f, cache)
    n = cache_entries(cache)
    assert n > 0  # the episode program was written
    warm = _simulate(f, cache)
    assert cache_entries(cache) == n  # nothing new to compile: everything came from the cache
    assert _without_timings(warm) == _without_timings(cold)
    assert warm["trajectory"] == cold["trajectory"] and len(cold["trajectory"]) > 10
