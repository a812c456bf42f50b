"""Results store, resume and kill -9, with the closed-form stand-in evaluator (no simulator)."""

import hashlib
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pyarrow")
pd = pytest.importorskip("pandas")

from jaxnav.errors import ConfigError
from jaxnav.params import load_params_file
from jaxnav.sweep import (
    load_results,
    run_sweep,
    store,
)
from jaxnav.sweep.config import PARAM_NAMES
from jaxnav.sweep.summary import Z95, pareto_front
from jaxnav.sweep.synthetic import SyntheticEvaluator

TOML = """
[scenarios]
generator = "warehouse"
count = 30
seed = 4
[search]
method = "grid"
[search.space]
alpha = [0.02, 0.05, 0.1]
delta = {lo = 0.1, hi = 0.4, num = 3}
[objective]
success = 1.0
travel_time = -0.01
collision = -1.0
[run]
chunk_episodes = 20
"""


def write_cfg(tmp_path, text=TOML, name="sweep.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def snapshot(folder: Path) -> dict:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("ref")
    cfg = write_cfg(tmp)
    res = run_sweep(cfg, tmp / "out", quiet=True, evaluator=SyntheticEvaluator())
    return cfg, res, load_results(tmp / "out")


def test_store_layout_and_rows(reference):
    _cfg, res, df = reference
    out = res.out_dir
    assert len(df) == 9 * 30 == res.episodes
    assert sorted(store.finished_chunks(out)) == list(range(14))  # ceil(270 / 20)
    assert {"manifest.json", "summary.csv", "best.json"} <= {p.name for p in out.iterdir()}
    assert not list(out.rglob(".*.tmp-*"))
    # one row per (point, scenario), every parameter and metric present, ids consistent
    assert not df.duplicated(["point_id", "scenario_id"]).any()
    for col in [*PARAM_NAMES, "point_id", "scenario_id", "seed", "scenario", "success",
                "collision", "reason", "travel_time", "path_length", "min_clearance", "steps",
                "stuck", "objective"]:
        assert col in df.columns, col
    m = json.loads((out / "manifest.json").read_text())
    assert m["status"] == "complete" and m["chunk_plan"]["n_chunks"] == 14
    assert m["jax_version"] and m["jaxnav_version"] and m["devices"]
    assert m["started_at"] and m["ended_at"]
    # objective recomputed by hand
    expect = df["success"] * 1.0 - 0.01 * df["travel_time"] - 1.0 * df["collision"]
    np.testing.assert_allclose(df["objective"], expect, rtol=1e-12)
    # plots
    names = {p.name for p in res.plots}
    assert names == {"heatmap_alpha_delta.png", "pareto.png", "sensitivity_alpha.png",
                     "sensitivity_delta.png"}
    assert all(p.stat().st_size > 1000 for p in res.plots)


def test_summary_and_best_against_pandas(reference):
    _, res, df = reference
    s = pd.read_csv(res.out_dir / "summary.csv")
    assert len(s) == 9 and (s["episodes"] == 30).all()
    for pid, g in df.groupby("point_id"):
        r = s[s["point_id"] == pid].iloc[0]
        assert r["success_rate"] == pytest.approx(g["success"].mean())
        assert r["collision_rate"] == pytest.approx(g["collision"].mean())
        assert r["timeout_rate"] == pytest.approx((g["reason"] == "timeout").mean())
        ok = g[g["success"]]
        assert r["travel_time_mean"] == pytest.approx(ok["travel_time"].mean())
        assert r["travel_time_p95"] == pytest.approx(ok["travel_time"].quantile(0.95))
        assert r["min_clearance_p5"] == pytest.approx(g["min_clearance"].quantile(0.05))
        o = g["objective"]
        half = Z95 * o.std(ddof=1) / np.sqrt(len(o))
        assert r["objective_mean"] == pytest.approx(o.mean())
        assert r["objective_ci_low"] == pytest.approx(o.mean() - half)
        assert r["objective_ci_high"] == pytest.approx(o.mean() + half)
    best = json.loads((res.out_dir / "best.json").read_text())
    i = s["objective_mean"].idxmax()
    assert best["point_id"] == int(s.loc[i, "point_id"])
    assert best["objective"] == pytest.approx(s.loc[i, "objective_mean"])
    assert best["episodes_evaluated"] == 30
    assert set(best["params"]) == set(PARAM_NAMES)
    # the --params loader reads it back
    p = load_params_file(res.out_dir / "best.json").to_dict()
    for k in PARAM_NAMES:
        assert p[k] == pytest.approx(best["params"][k], rel=1e-6)


def test_pareto_front_against_brute_force():
    rng = np.random.default_rng(0)
    s, t = rng.uniform(size=40), rng.uniform(10, 50, size=40)
    t[3] = np.nan
    front = set(pareto_front(s, t).tolist())
    for i in range(40):
        if not np.isfinite(t[i]):
            assert i not in front
            continue
        dom = any(s[j] >= s[i] and t[j] <= t[i] and (s[j] > s[i] or t[j] < t[i])
                  for j in range(40) if np.isfinite(t[j]))
        assert (i in front) == (not dom)


def test_same_config_same_rows_and_chunks_independent(tmp_path, reference):
    cfg, _, ref = reference
    out = tmp_path / "again"
    run_sweep(cfg, out, quiet=True, evaluator=SyntheticEvaluator(), plots=False)
    pd.testing.assert_frame_equal(load_results(out), ref)
    # Run only some chunks (others deleted), then resume: the same rows.
    for k in (0, 3, 7, 13):
        store.chunk_path(out, k).unlink()
    res = run_sweep(cfg, out, resume=True, quiet=True, evaluator=SyntheticEvaluator(),
                    plots=False)
    assert res.chunks_run == 4 and res.chunks_skipped == 10 and res.episodes_run == 70
    pd.testing.assert_frame_equal(load_results(out), ref)


def test_resume_of_complete_sweep_runs_nothing(tmp_path, reference):
    cfg, _, _ref = reference
    out = tmp_path / "done"
    run_sweep(cfg, out, quiet=True, evaluator=SyntheticEvaluator(), plots=False)
    chunks_before = {k: v for k, v in snapshot(out).items() if k.startswith("chunks/")}
    res = run_sweep(cfg, out, resume=True, quiet=True, evaluator=SyntheticEvaluator(),
                    plots=False)
    assert res.chunks_run == 0 and res.episodes_run == 0
    assert {k: v for k, v in snapshot(out).items() if k.startswith("chunks/")} == chunks_before


def test_refusals_leave_the_folder_untouched(tmp_path, reference):
    cfg, _, _ = reference
    out = tmp_path / "keep"
    run_sweep(cfg, out, quiet=True, evaluator=SyntheticEvaluator())
    (out / "chunks" / ".chunk-00001.parquet.tmp-99999").write_bytes(b"half")  # like a kill
    before = snapshot(out)
    # same folder without --resume
    with pytest.raises(ConfigError, match="--resume"):
        run_sweep(cfg, out, quiet=True, evaluator=SyntheticEvaluator())
    assert snapshot(out) == before
    # changed config with --resume
    changed = write_cfg(tmp_path, TOML.replace("seed = 4", "seed = 5"), "changed.toml")
    with pytest.raises(ConfigError) as e:
        run_sweep(changed, out, resume=True, quiet=True, evaluator=SyntheticEvaluator())
    assert e.value.field == "config_hash" and e.value.file.endswith("manifest.json")
    assert snapshot(out) == before
    # bad configs never get as far as the folder
    for bad, field in [(TOML.replace("alpha =", "alpah ="), "search.space.alpah"),
                       (TOML.replace('method = "grid"', 'method = "anneal"'), "search.method"),
                       (TOML.replace("count = 30", "count = -3"), "scenarios.count"),
                       (TOML.replace("hi = 0.4", "hi = nan"), "search.space.delta.hi"),
                       (TOML.replace("lo = 0.1, hi = 0.4", "lo = 0.5, hi = 0.4"),
                        "search.space.delta.lo")]:
        with pytest.raises(ConfigError) as e:
            run_sweep(write_cfg(tmp_path, bad, "bad.toml"), out, resume=True, quiet=True,
                      evaluator=SyntheticEvaluator())
        assert e.value.field == field
        assert snapshot(out) == before
    with pytest.raises(ConfigError) as e:
        run_sweep(cfg, out, resume=True, backend="mpi", evaluator=SyntheticEvaluator())
    assert e.value.field == "backend"
    assert snapshot(out) == before
    # a folder with chunk files but no manifest is not adopted
    stray = tmp_path / "stray"
    (stray / "chunks").mkdir(parents=True)
    (stray / "chunks" / "chunk-00000.parquet").write_bytes(b"x")
    with pytest.raises(ConfigError):
        run_sweep(cfg, stray, resume=True, quiet=True, evaluator=SyntheticEvaluator())
    assert (stray / "chunks" / "chunk-00000.parquet").read_bytes() == b"x"


def test_failed_write_leaves_no_partial_file(tmp_path, monkeypatch):
    target = tmp_path / "chunks" / "chunk-00000.parquet"

    def boom(src, dst):
        raise OSError("disk full")
    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(OSError):
        store.write_chunk(tmp_path, 0, {"point_id": np.arange(3)})
    assert not target.exists()
    assert list((tmp_path / "chunks").iterdir()) == []


KILL_SCRIPT = """
import sys
from jaxnav.sweep import run_sweep
from jaxnav.sweep.synthetic import SyntheticEvaluator
run_sweep(sys.argv[1], sys.argv[2], resume=True, quiet=True, plots=False,
          evaluator=SyntheticEvaluator(delay_s=float(sys.argv[3])))
"""


@pytest.mark.parametrize("wait_chunks", [1, 5])
def test_kill_9_then_resume_gives_the_same_rows(tmp_path, reference, wait_chunks):
    cfg, _, ref = reference
    out = tmp_path / "killed"
    script = tmp_path / "run.py"
    script.write_text(textwrap.dedent(KILL_SCRIPT))
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    proc = subprocess.Popen([sys.executable, str(script), str(cfg), str(out), "0.15"], env=env)
    try:
        deadline = time.time() + 120
        while len(store.finished_chunks(out)) < wait_chunks:
            assert proc.poll() is None, "sweep ended before it could be killed"
            assert time.time() < deadline
            time.sleep(0.01)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(30)
    finally:
        if proc.poll() is None:
            proc.kill()
    n_done = len(store.finished_chunks(out))
    assert 1 <= n_done < 14
    # what a killed sweep leaves is readable: every chunk file is whole
    for k in store.finished_chunks(out):
        assert len(store.read_chunk(out, k)) == 20
    assert json.loads((out / "manifest.json").read_text())["status"] == "running"
    res = run_sweep(cfg, out, resume=True, quiet=True, evaluator=SyntheticEvaluator(),
                    plots=False)
    assert res.chunks_skipped == n_done
    assert not list(out.rglob(".*.tmp-*"))
    pd.testing.assert_frame_equal(load_results(out), ref)


def test_cli_exit_codes_in_a_subprocess(tmp_path):
    bad = write_cfg(tmp_path, TOML.replace("alpha =", "alpah ="), "bad.toml")
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    r = subprocess.run([sys.executable, "-m", "jaxnav.cli", "sweep", str(bad), "--out",
                        str(tmp_path / "o")], check=False, capture_output=True, text=True, env=env)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "search.space.alpah" in lines[0] and "bad.toml" in lines[0]
    assert not (tmp_path / "o").exists()
    r = subprocess.run([sys.executable, "-m", "jaxnav.cli", "sweep", str(bad), "--backend", "mpi"],
                       check=False, capture_output=True, text=True, env=env)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1


def test_sweep_bench_reports_throughput_memory_and_its_profile(tmp_path):
    """`jaxnav bench sweep`'s result on a tiny run: the keys the README quotes, and
    a profile whose parts are real times (the numbers themselves are measured, not asserted)."""
    pytest.importorskip("pyarrow")
    from jaxnav.bench.sweep import run_sweep_bench
    from jaxnav.sweep.evaluate import TIMED_PARTS
    r = run_sweep_bench(episodes=12, lanes=4, out_dir=tmp_path / "out")
    assert r["episodes"] == 12 and r["episodes_per_s"] > 0 and r["peak_rss_mb"] > 50
    assert r["episodes_per_s_total"] <= r["episodes_per_s"]
    assert set(r["profile_s"]) == set(TIMED_PARTS)
    assert r["profile_s"]["first_block"] > 0  # the compilation alone takes seconds
    assert all(v >= 0 for v in r["profile_s"].values())
    assert 0 <= r["success_rate"] <= 1 and r["mean_steps"] > 0


# ------------------------------------------------------------------ damaged folders on --resume
def _copy_of_reference(tmp_path, reference, name):
    import shutil
    _, res, _ = reference
    out = tmp_path / name
    shutil.copytree(res.out_dir, out)
    return out


def test_resume_recomputes_damaged_chunks_and_says_so(tmp_path, reference, capsys):
    cfg, _, ref = reference
    out = _copy_of_reference(tmp_path, reference, "damaged")
    store.chunk_path(out, 1).write_bytes(b"garbage\n")  # not Parquet at all
    p4 = store.chunk_path(out, 4)
    p4.write_bytes(p4.read_bytes()[:300])  # truncated
    store.chunk_path(out, 6).write_bytes(store.chunk_path(out, 2).read_bytes())  # other rows
    with pytest.raises(ConfigError) as e:  # reading it names the file
        load_results(out)
    assert e.value.file.endswith("chunk-00001.parquet") and "damaged" in str(e.value)
    capsys.readouterr()
    res = run_sweep(cfg, out, resume=True, evaluator=SyntheticEvaluator(), plots=False)
    assert res.chunks_run == 3 and res.chunks_skipped == 11 and res.episodes_run == 60
    pd.testing.assert_frame_equal(load_results(out), ref)
    lines = [ln for ln in capsys.readouterr().err.splitlines() if "damaged" in ln]
    assert len(lines) == 1, lines
    for name in ("chunk-00001.parquet", "chunk-00004.parquet", "chunk-00006.parquet"):
        assert name in lines[0]
    assert not list(out.rglob(".*.tmp-*"))
    # --quiet: the same repair, nothing on stderr
    store.chunk_path(out, 0).write_bytes(b"")
    res = run_sweep(cfg, out, resume=True, quiet=True, evaluator=SyntheticEvaluator(),
                    plots=False)
    assert res.chunks_run == 1 and capsys.readouterr().err == ""
    pd.testing.assert_frame_equal(load_results(out), ref)


@pytest.mark.parametrize("text,field", [
    ("[1]", None), ('"manifest"', None), ("{}", "config_hash"),
    ('{"config_hash": 3}', "config_hash"),
    (None, "chunk_plan"),  # the sweep's own manifest less its chunk plan
    ("plan:x", "chunk_plan.n_points"), ("resumed:x", "resumed_at"),
])
def test_resume_refuses_a_manifest_it_cannot_use(tmp_path, reference, text, field):
    cfg, _, _ = reference
    out = _copy_of_reference(tmp_path, reference, "badmanifest")
    m = json.loads((out / "manifest.json").read_text())
    if text is None:
        del m["chunk_plan"]
        text = json.dumps(m)
    elif text == "plan:x":
        m["chunk_plan"]["n_points"] = "x"
        text = json.dumps(m)
    elif text == "resumed:x":
        m["resumed_at"] = "yesterday"
        text = json.dumps(m)
    (out / "manifest.json").write_text(text)
    before = snapshot(out)
    with pytest.raises(ConfigError) as e:
        run_sweep(cfg, out, resume=True, quiet=True, evaluator=SyntheticEvaluator())
    assert e.value.file.endswith("manifest.json") and e.value.field == field, str(e.value)
    assert snapshot(out) == before
    with pytest.raises(ConfigError) as e:  # without --resume: refused too
        run_sweep(cfg, out, quiet=True, evaluator=SyntheticEvaluator())
    assert e.value.file.endswith("manifest.json")
    assert snapshot(out) == before


def test_cli_resume_with_a_list_as_manifest_exits_2(tmp_path, reference):
    cfg, _, _ = reference
    out = _copy_of_reference(tmp_path, reference, "climanifest")
    (out / "manifest.json").write_text("[1]\n")
    before = snapshot(out)
    env = dict(os.environ, JAX_PLATFORMS="cpu", JAXNAV_CACHE_DIR="off")
    r = subprocess.run([sys.executable, "-m", "jaxnav.cli", "sweep", str(cfg), "--out", str(out),
                        "--resume"], check=False, capture_output=True, text=True, env=env)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "manifest.json" in lines[0] and "not a sweep manifest" in lines[0]
    assert snapshot(out) == before


def test_corrupt_plan_cache_is_planned_again(tmp_path, monkeypatch):
    from types import SimpleNamespace

    from jaxnav.sweep import evaluate
    calls = []

    def fake_plan_all(scenarios, configs, cfg, key):
        calls.append(key)
        return evaluate.PlanSet(np.array([True, False]), [np.ones((3, 2)), np.zeros((0, 2))],
                                np.array([2.5, np.nan]), np.array([7, 9]),
                                np.array([0.1, np.nan]))
    monkeypatch.setattr(evaluate, "_plan_all", fake_plan_all)
    cfg = SimpleNamespace(planner="improved", astar_safety_distance="robot")

    def prepared():
        return evaluate.Prepared(names=["a", "b"], seeds=np.zeros(2, np.int64),
                                 data=SimpleNamespace(scenario_key="k", scenarios=[], configs=[]),
                                 cache_dir=str(tmp_path / "cache"))
    key = evaluate.PlanKey(None, 0.2)
    first = evaluate.plans_for(prepared(), cfg, key)
    (path,) = (tmp_path / "cache").glob("plans-*.npz")
    good = path.read_bytes()
    assert evaluate.plans_for(prepared(), cfg, key).expanded.tolist() == [7, 9]
    assert len(calls) == 1  # read back from the file
    damaged = [good[:100], b"garbage", b"", good[:-40],
               np.lib.format.magic(1, 0) + good[8:200]]  # truncated, not a zip, an .npy header
    buf = __import__("io").BytesIO()
    np.savez(buf, found=np.ones(3, bool), counts=np.array([5]), flat=np.zeros((1, 2)),
             length=np.ones(3), expanded=np.ones(3), margin=np.ones(3))
    damaged.append(buf.getvalue())  # a zip whose arrays do not fit together
    for i, data in enumerate(damaged):
        path.write_bytes(data)
        ps = evaluate.plans_for(prepared(), cfg, key)
        assert len(calls) == 2 + i, i
        assert ps.found.tolist() == first.found.tolist()
        assert [k.shape for k in ps.key_nodes] == [(3, 2), (0, 2)]
        assert path.read_bytes() == good  # replaced by a good file


# ------------------------------------------------------------------ jaxnav compare refusals
COMPARE_TOML = """
name = "tiny-compare"
reference = "grid"
[scenarios]
generator = "warehouse"
count = 2
seed = 21
[scenarios.options]
size_m = [14.0, 14.0]
[test]
count = 2
seed = 22
[objective]
success = 1.0
[baselines]
paper = true
defaults = true
[methods.grid]
method = "grid"
[methods.grid.space]
alpha = [0.05]
"""


@pytest.mark.parametrize("status,same_config,resume", [
    ("complete", False, False), ("complete", False, True),  # the grid's space changed
    ("running", True, False),  # an interrupted tuning sweep, no --resume
])
def test_compare_refusal_writes_nothing(tmp_path, status, same_config, resume):
    """A comparison whose tuning store refuses it is refused before the test scenarios, the
    baselines' best.json or their test evaluations are written."""
    from jaxnav.sweep.compare import _method_config, load_compare_config, run_comparison
    cfg_path = write_cfg(tmp_path, COMPARE_TOML, "c.toml")
    out = tmp_path / "out"
    grid = _method_config(load_compare_config(cfg_path), "grid")
    h = grid.config_hash() if same_config else "0" * 64
    (out / "grid" / "chunks").mkdir(parents=True)
    store.atomic_write_json(out / "grid" / "manifest.json",
                            {"config_hash": h, "status": status,
                             "chunk_plan": {"n_points": 1, "n_scenarios": 2,
                                            "chunk_episodes": 2}})
    (out / "test" / "paper").mkdir(parents=True)
    store.atomic_write_json(out / "test" / "paper" / "manifest.json",
                            {"config_hash": "1" * 64, "status": "complete"})
    before = snapshot(out)
    dirs = sorted(p for p in out.rglob("*") if p.is_dir())
    with pytest.raises(ConfigError) as e:
        run_comparison(cfg_path, out, resume=resume, quiet=True)
    assert e.value.file == os.fspath(out / "grid" / "manifest.json"), str(e.value)
    if not resume:
        assert "--out" in str(e.value)
        if same_config:
            assert "--resume" in str(e.value)
    assert snapshot(out) == before
    assert sorted(p for p in out.rglob("*") if p.is_dir()) == dirs


def test_gradient_resume_refuses_a_damaged_chunk_or_checkpoint(tmp_path):
    """A gradient run's past evaluation cannot be redone alone: a damaged chunk (or checkpoint)
    refuses the resume, naming the file, before anything is written."""
    from jaxnav.sweep.config import parse_sweep_config
    cfg = parse_sweep_config({
        "scenarios": {"generator": "warehouse", "count": 4, "seed": 0},
        "search": {"method": "gradient", "space": {"alpha": {"lo": 0.01, "hi": 0.3}},
                   "gradient": {"steps": 1, "batch_size": 1, "holdout_count": 1}}})
    out = tmp_path / "g"
    store.atomic_write_json(out / "manifest.json", {"config_hash": cfg.config_hash(),
                                                    "status": "complete"})
    store.write_chunk(out, 0, {"point_id": np.zeros(1, np.int64),
                               "scenario_id": np.zeros(1, np.int64)})
    (out / "gradient_state.npz").write_bytes(b"PK\x03\x04 truncated")
    store.chunk_path(out, 1).write_bytes(b"garbage")
    before = snapshot(out)
    with pytest.raises(ConfigError) as e:
        run_sweep(cfg, out, resume=True, quiet=True)
    assert e.value.file.endswith("gradient_state.npz"), str(e.value)
    assert snapshot(out) == before
    (out / "gradient_state.npz").unlink()
    store.atomic_write_json(out / "manifest.json", {"config_hash": cfg.config_hash(),
                                                    "status": "running"})
    before = snapshot(out)
    with pytest.raises(ConfigError) as e:
        run_sweep(cfg, out, resume=True, quiet=True)
    assert e.value.file.endswith("chunk-00001.parquet") and "damaged" in str(e.value)
    assert snapshot(out) == before
