"""Method comparison: the paper's defaults vs grid vs random vs gradient, on held-out scenarios.

    from jaxnav.sweep.compare import run_comparison
    res = run_comparison("sweeps/compare_methods.toml", "out/compare")
    print(res.markdown)

    jaxnav compare sweeps/compare_methods.toml --out out/compare

Protocol. Every tuning method runs as an ordinary sweep (``jaxnav.sweep.run_sweep``) on the
*training* scenarios (``[scenarios]``) and picks its best point as it always does (grid/random:
highest mean objective over the training scenarios; gradient: best hard evaluation on its own
held-out part of them). Then each method's best parameters -- and the untuned baselines -- are
evaluated with the hard planner on the same *test* scenarios (``[test]``), which no method has
seen: an independent draw of the same generator and options with another seed (or files). The
test scenarios are written to ``OUT/scenarios/test/*.json``, so that ``jaxnav simulate
OUT/scenarios/test/*.json --params OUT/<method>/best.json --json`` reproduces a row of the table.

File (every key checked; errors name the dotted key)::

    name = "compare-methods"
    [scenarios]          # the training scenarios, as in a sweep (generator + count + seed, or files)
    [test]               # count + seed (same generator and options as [scenarios]), or files
    [planner]            # as in a sweep, shared by every method
    [params]             # optional base values, shared
    [objective]          # shared
    [run]                # optional, shared
    [baselines]          # untuned rows: paper = true, defaults = true (both default to true)
    [methods.grid]       # a sweep's [search] table: method, samples, seed, space, gradient
    [methods.random]
    [methods.gradient]
    reference = "grid"   # the row others are compared with (paired objective difference)

Output ``OUT/``: ``<method>/`` (each sweep's store, with ``best.json``), ``test/<method>/``
(the test evaluation of each, a one-point sweep store), ``comparison.csv``, ``comparison.md``,
``comparison.json``.

Table columns: held-out success and collision rates (Wilson 95 % intervals), mean travel time of
the successful episodes and mean objective (normal-approximation 95 % intervals, as in the
sweep summary), the objective difference to the reference row paired by test scenario (95 %
interval), the episodes each method simulated to tune (grid/random: points x training
scenarios; gradient: soft training episodes + hard evaluations; baselines 0) and that as a
fraction of the reference's.
"""

from __future__ import annotations

import copy
import json
import math
import os
import platform
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from jaxnav.errors import ConfigError
from jaxnav.outputs import jsonable
from jaxnav.sweep.config import PARAM_NAMES, read_toml
from jaxnav.sweep.summary import Z95

FORMAT = "jaxnav-compare/1"
TOP_KEYS = {"name", "description", "scenarios", "test", "planner", "params", "objective", "run",
            "baselines", "methods", "reference"}
BASELINES = ("paper", "defaults")


@dataclass
class ComparisonResult:
    """What :func:`run_comparison` returns."""

    out_dir: Path
    table: object  # pandas.DataFrame, one row per method (comparison.csv)
    markdown: str  # comparison.md
    summary: dict  # comparison.json
    wall_s: float
    runs: dict = field(default_factory=dict)  # method -> SweepResult of its tuning sweep


# ------------------------------------------------------------------------------ config
def _fail(problem, file, key):
    raise ConfigError(problem, file=file, field=key)


def load_compare_config(path) -> dict:
    """Read and check a comparison TOML; returns the plain dict (with ``_file``/``_dir``)."""
    path = Path(path)
    data = read_toml(path, "comparison file")
    for k in data:
        if k not in TOP_KEYS:
            _fail(f"unknown key (allowed: {', '.join(sorted(TOP_KEYS))})", path, k)
    for k in ("scenarios", "test", "methods", "objective"):
        if k not in data:
            _fail("missing section", path, k)
    for k in ("scenarios", "test", "planner", "params", "objective", "run", "baselines",
              "methods"):
        if k in data and not isinstance(data[k], dict):
            _fail("must be a table", path, k)
    test = data["test"]
    allowed = {"files"} if "files" in test else {"count", "seed"}
    for k in test:
        if k not in allowed:
            _fail("give either files or count + seed" if k in {"files", "count", "seed"}
                  else f"unknown key (allowed: {', '.join(sorted(allowed))})", path, f"test.{k}")
    if "files" not in test:
        if "generator" not in data["scenarios"]:
            _fail("a generated test set needs [scenarios] generator (or give test.files)",
                  path, "test.count")
        for k in ("count", "seed"):
            if k not in test:
                _fail("missing", path, f"test.{k}")
            if isinstance(test[k], bool) or not isinstance(test[k], int) or test[k] < (
                    1 if k == "count" else 0):
                _fail(f"must be an integer >= {1 if k == 'count' else 0}, got {test[k]!r}",
                      path, f"test.{k}")
        if test["seed"] == data["scenarios"].get("seed", 0):
            _fail("the test seed must differ from the training seed (the same seed gives the "
                  "same scenarios)", path, "test.seed")
    base = data.get("baselines", {})
    for k, v in base.items():
        if k not in BASELINES:
            _fail(f"unknown baseline (known: {', '.join(BASELINES)})", path, f"baselines.{k}")
        if not isinstance(v, bool):
            _fail(f"must be true or false, got {v!r}", path, f"baselines.{k}")
    methods = data["methods"]
    if not methods:
        _fail("no method to compare", path, "methods")
    for name, t in methods.items():
        if not isinstance(t, dict):
            _fail("must be a table (a sweep's [search])", path, f"methods.{name}")
        if name in BASELINES:
            _fail("a baseline's name", path, f"methods.{name}")
    ref = data.get("reference", "grid" if "grid" in methods else next(iter(methods)))
    rows = [b for b in BASELINES if base.get(b, True)] + list(methods)
    if ref not in rows:
        _fail(f"no such row (rows: {', '.join(rows)})", path, "reference")
    out = dict(data)
    out["reference"] = ref
    out["_file"] = os.fspath(path)
    out["_dir"] = os.fspath(path.parent.resolve())
    # every method's sweep parses now: a bad key fails before anything runs
    for name in methods:
        _method_config(out, name)
    return out


def _sweep_dict(cfg: dict, search: dict, name: str, scenarios: dict) -> dict:
    d = {"name": f"{cfg.get('name') or 'compare'}-{name}", "scenarios": scenarios,
         "search": search, "objective": cfg["objective"]}
    for k in ("planner", "params", "run"):
        if k in cfg:
            d[k] = cfg[k]
    return d


def _parse(d: dict, cfg: dict, prefix: str):
    """A sweep dict -> SweepConfig; errors name the comparison file's keys."""
    from jaxnav.sweep.config import parse_sweep_config
    try:
        return parse_sweep_config(copy.deepcopy(d), file=cfg["_file"], base_dir=cfg["_dir"])
    except ConfigError as e:
        f = e.field or ""
        if f.startswith("search"):
            f = prefix + f[len("search"):]
        raise ConfigError(e.problem, file=cfg["_file"], field=f or None) from None


def _method_config(cfg: dict, name: str):
    d = _sweep_dict(cfg, cfg["methods"][name], name, cfg["scenarios"])
    return _parse(d, cfg, f"methods.{name}")


def baseline_params(cfg: dict, which: str) -> dict:
    """The untuned rows' parameters: ``paper`` = :meth:`DWAParams.paper` (the paper's weights
    and sigma as printed; :meth:`DWAParams.default` where that does not exist), ``defaults`` =
    the sweeps' base values (:meth:`DWAParams.default` + ``[params]``)."""
    from jaxnav.dwa.types import DWAParams
    if which == "paper":
        p = DWAParams.paper() if hasattr(DWAParams, "paper") else DWAParams.default()
        return p.to_decimal_dict()
    # the base of any of the sweeps: default + [params]
    first = next(iter(cfg["methods"]))
    return dict(_method_config(cfg, first).base_params)


# ------------------------------------------------------------------------------ statistics
def wilson(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a proportion ``k / n`` (NaN, NaN for n = 0)."""
    if n == 0:
        return float("nan"), float("nan")
    p = k / n
    den = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return max(0.0, centre - half), min(1.0, centre + half)


def mean_ci(x) -> tuple[float, float, float]:
    """Mean and its normal-approximation 95 % interval (NaN bounds for fewer than 2 values)."""
    x = np.asarray(x, np.float64)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return float("nan"), float("nan"), float("nan")
    m = float(x.mean())
    if x.size < 2:
        return m, float("nan"), float("nan")
    half = Z95 * float(x.std(ddof=1)) / math.sqrt(x.size)
    return m, m - half, m + half


def _fmt(m, lo=None, hi=None, digits=3):
    if m is None or not np.isfinite(m):
        return "–"
    s = f"{m:.{digits}f}"
    if lo is not None and np.isfinite(lo) and np.isfinite(hi):
        s += f" [{lo:.{digits}f}, {hi:.{digits}f}]"
    return s


# ------------------------------------------------------------------------------ the run
def _test_scenarios(cfg: dict, out: Path, quiet: bool):
    """The test set: ``(absolute glob, write)``, where ``write()`` writes the generated files
    once (a no-op when they are there already or the test set is files). The scenarios are
    generated here, before anything is written, so a generator error leaves no trace."""
    test = cfg["test"]
    if "files" in test:
        pat = test["files"]
        return (pat if os.path.isabs(pat) else os.fspath(Path(cfg["_dir"]) / pat)), lambda: None
    from jaxnav.sim.generator import write_scenarios
    from jaxnav.sweep.evaluate import load_scenarios
    folder = out / "scenarios" / "test"
    stamp = out / "scenarios" / "test-source.json"  # what the folder was generated from
    sc = dict(cfg["scenarios"], count=test["count"], seed=test["seed"])
    key = json.dumps(sc, sort_keys=True)
    pattern = os.fspath(folder.resolve() / "*.json")
    if stamp.is_file() and stamp.read_text() == key:
        return pattern, lambda: None
    if not quiet:
        print(f"jaxnav compare: writing {test['count']} test scenarios (seed "
              f"{test['seed']}) to {folder}", file=sys.stderr)
    view = _parse(_sweep_dict(cfg, {"method": "grid", "space": {"alpha": [0.05]}}, "test",
                              sc), cfg, "test")
    scenarios, _ = load_scenarios(view)

    def write():
        folder.mkdir(parents=True, exist_ok=True)
        for p in folder.glob("*.json"):
            p.unlink()
        write_scenarios(scenarios, folder)
        from jaxnav.sweep.store import atomic_write_text
        atomic_write_text(stamp, key)
    return pattern, write


def _evaluate_on_test(cfg: dict, name: str, params: dict, pattern: str, out: Path,
                      resume: bool, quiet: bool):
    """The hard planner with ``params`` on the test scenarios: a one-point sweep store."""
    from jaxnav.sweep.runner import run_sweep
    params = {k: float(params[k]) for k in PARAM_NAMES}
    d = _sweep_dict(cfg, {"method": "grid", "space": {"alpha": [params["alpha"]]}},
                    f"test-{name}", {"files": pattern})
    d["params"] = {k: v for k, v in params.items() if k != "alpha"}
    sweep = _parse(d, cfg, f"test.{name}")
    dest = out / "test" / name
    from jaxnav.sweep import store
    from jaxnav.sweep.runner import check_sweep_dir
    done = store.read_manifest(dest)
    same = done is not None and done.get("config_hash") == sweep.config_hash()
    if same:
        try:
            check_sweep_dir(sweep, dest, True)
        except ConfigError:  # a manifest damaged by hand: redo the evaluation
            same = False
    if done is not None and not same:
        import shutil
        shutil.rmtree(dest)  # ours: the evaluation of parameters that have changed since
    return run_sweep(sweep, dest, resume=same, quiet=True, plots=False)


def _finished(dest: Path, sweep) -> bool:
    """``dest`` holds this tuning sweep, complete (reused without ``resume``)."""
    from jaxnav.sweep import store
    old = store.read_manifest(dest)
    return (old is not None and old.get("status") == "complete"
            and old.get("config_hash") == sweep.config_hash())


def _check_stores(cfg: dict, out: Path, rows: list, resume: bool) -> None:
    """Raise the ``ConfigError`` that some store under ``out`` would raise part-way through the
    run -- a tuning sweep already there and unfinished without ``resume``, one whose config has
    changed, a manifest that is not one, a file where a folder goes -- before anything is
    written. Test evaluations of other parameters are recomputed (ours to replace), so for them
    only what could not be replaced refuses: an unreadable manifest, chunks without one."""
    from jaxnav.sweep import store
    from jaxnav.sweep.runner import check_sweep_dir
    store.require_folder_or_absent(out)
    for name in rows:
        dest = out / name
        store.require_folder_or_absent(dest)
        if name not in BASELINES:
            sweep = _method_config(cfg, name)
            check_sweep_dir(sweep, dest, resume or _finished(dest, sweep))
        test = out / "test" / name
        store.require_folder_or_absent(test)
        if store.read_manifest(test) is None and store.finished_chunks(test):
            raise ConfigError("holds chunk files but no manifest.json: not a test evaluation "
                              "this driver wrote; choose another --out", file=test)


def run_comparison(config_path, out_dir=None, *, resume: bool = False, quiet: bool = False,
                   methods=None) -> ComparisonResult:
    """Run the comparison in ``config_path`` into ``out_dir`` (default ``out/compare/<stem>``).

    A tuning sweep already complete with the same config is reused, with or without ``resume``
    (so rerunning a comparison only redoes what changed); ``resume`` also continues an
    interrupted one -- without it, an unfinished tuning sweep in ``out_dir`` is refused, as
    ``jaxnav sweep`` refuses one. A tuning sweep whose config changed is refused either way.
    Test evaluations already complete with the same parameters are reused; those of other
    parameters are recomputed. Every refusal (``ConfigError``) comes before anything is written.
    ``methods``: a subset of the rows to run (default all).
    """
    import pandas as pd

    from jaxnav.sweep import load_results, store
    from jaxnav.sweep.runner import run_sweep

    t0 = time.perf_counter()
    cfg = load_compare_config(config_path)
    out = Path(out_dir) if out_dir is not None else Path("out") / "compare" / Path(
        config_path).stem
    rows_wanted = [b for b in BASELINES if cfg.get("baselines", {}).get(b, True)]
    rows_wanted += list(cfg["methods"])
    if methods is not None:
        unknown = sorted(set(methods) - set(rows_wanted))
        if unknown:
            raise ConfigError(f"no such row(s) {unknown} (rows: {', '.join(rows_wanted)})",
                              field="methods")
        rows_wanted = [r for r in rows_wanted if r in methods or r == cfg["reference"]]
    # every store this run would write, checked before any is: a refusal changes no file
    _check_stores(cfg, out, rows_wanted, resume)
    pattern, write_test_scenarios = _test_scenarios(cfg, out, quiet)
    out.mkdir(parents=True, exist_ok=True)
    write_test_scenarios()

    entries = {}
    runs = {}
    for name in rows_wanted:
        t1 = time.perf_counter()
        if name in BASELINES:
            params = baseline_params(cfg, name)
            kind, tuning_eps, tune_wall = "baseline", 0, 0.0
            dest = out / name
            dest.mkdir(parents=True, exist_ok=True)
            best = {"params": params, "method": "baseline"}
            store.atomic_write_json(dest / store.BEST, best)
        else:
            sweep = _method_config(cfg, name)
            dest = out / name
            if not quiet:
                print(f"jaxnav compare: tuning {name} ({sweep.method})", file=sys.stderr)
            res = run_sweep(sweep, dest, resume=resume or _finished(dest, sweep), quiet=quiet)
            runs[name] = res
            best = res.best
            params = best["params"]
            kind = sweep.method
            tune_wall = float(res.wall_s) if res.episodes_run else float("nan")
            if sweep.method == "gradient":
                tuning_eps = int(best["episodes_evaluated"])
            else:
                tuning_eps = len(load_results(dest))
        t2 = time.perf_counter()
        if not quiet:
            print(f"jaxnav compare: evaluating {name} on the test scenarios", file=sys.stderr)
        test = _evaluate_on_test(cfg, name, params, pattern, out, resume, quiet)
        entries[name] = {"kind": kind, "params": params, "tuning_episodes": tuning_eps,
                         "tuning_wall_s": tune_wall, "test_wall_s": time.perf_counter() - t2,
                         "dir": os.fspath(dest), "test_dir": os.fspath(out / "test" / name),
                         "wall_s": time.perf_counter() - t1, "test": test}

    # ---- the table
    ref = cfg["reference"]
    dfs = {n: load_results(e["test_dir"]) for n, e in entries.items()}
    ref_df = dfs.get(ref)
    ref_eps = entries[ref]["tuning_episodes"] if ref in entries else None
    rows = []
    for name, e in entries.items():
        df = dfs[name]
        n = len(df)
        ok = df["success"].astype(bool).to_numpy()
        coll = df["collision"].astype(bool).to_numpy()
        s_lo, s_hi = wilson(int(ok.sum()), n)
        c_lo, c_hi = wilson(int(coll.sum()), n)
        tt = mean_ci(df["travel_time"].to_numpy(np.float64)[ok])
        ob = mean_ci(df["objective"].to_numpy(np.float64))
        row = {"method": name, "kind": e["kind"], "test_episodes": n,
               "success_rate": ok.mean() if n else float("nan"), "success_ci_low": s_lo,
               "success_ci_high": s_hi,
               "collision_rate": coll.mean() if n else float("nan"),
               "collision_ci_low": c_lo, "collision_ci_high": c_hi,
               "timeout_rate": float((df["reason"] == "timeout").mean()) if n else float("nan"),
               "travel_time_mean": tt[0], "travel_time_ci_low": tt[1],
               "travel_time_ci_high": tt[2],
               "objective_mean": ob[0], "objective_ci_low": ob[1], "objective_ci_high": ob[2]}
        if ref_df is not None:
            a = df.sort_values("scenario_id")["objective"].to_numpy(np.float64)
            b = ref_df.sort_values("scenario_id")["objective"].to_numpy(np.float64)
            d = mean_ci(a - b)
            row.update(objective_vs_ref=d[0], objective_vs_ref_ci_low=d[1],
                       objective_vs_ref_ci_high=d[2])
        row["tuning_episodes"] = e["tuning_episodes"]
        row["tuning_episodes_vs_ref"] = (e["tuning_episodes"] / ref_eps if ref_eps else
                                         float("nan"))
        row["tuning_wall_s"] = e["tuning_wall_s"]
        for k in PARAM_NAMES:
            row[k] = float(e["params"][k])
        rows.append(row)
    table = pd.DataFrame(rows)
    wall = time.perf_counter() - t0
    md = _markdown(table, cfg, ref, wall, config_path, out)
    summary = {
        "format": FORMAT, "config": {k: v for k, v in cfg.items() if not k.startswith("_")},
        "config_file": cfg["_file"], "reference": ref, "test_scenarios": pattern,
        "wall_s": wall, "machine": f"{platform.node()} ({platform.machine()}, "
                                   f"{os.cpu_count()} CPUs)",
        "command": f"jaxnav compare {config_path} --out {out}",
        "rows": json.loads(table.to_json(orient="records")),
        "runs": {n: {k: v for k, v in e.items() if k != "test"} for n, e in entries.items()},
    }
    store.atomic_write_text(out / "comparison.csv", table.to_csv(index=False))
    store.atomic_write_text(out / "comparison.md", md)
    store.atomic_write_json(out / "comparison.json", jsonable(summary))
    return ComparisonResult(out_dir=out, table=table, markdown=md, summary=summary,
                            wall_s=wall, runs=runs)


def _markdown(table, cfg, ref, wall, config_path, out) -> str:
    lines = [f"# Method comparison: {cfg.get('name') or Path(config_path).stem}", "",
             (f"Held-out test scenarios: {int(table['test_episodes'].max())} "
             f"(never used for tuning), hard planner. 95 % intervals: Wilson for rates, normal "
             f"approximation for means; Δ objective is paired by test scenario against "
             f"`{ref}`. Travel time: successful episodes only."), "",
             (f"Command: `jaxnav compare {config_path} --out {out}` ({wall:.0f} s wall for "
             f"this run on {platform.node()}, {os.cpu_count()} CPUs; stores already complete "
             "were reused and take no time here)."), "",
             ("| method | success | collision | travel time (s) | objective | Δ objective vs "
             f"{ref} | tuning episodes | vs {ref} |"),
             "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for _, r in table.iterrows():
        delta = (_fmt(r.get("objective_vs_ref"), r.get("objective_vs_ref_ci_low"),
                      r.get("objective_vs_ref_ci_high"))
                 if r["method"] != ref else "–")
        ratio = r["tuning_episodes_vs_ref"]
        lines.append(
            f"| {r['method']} ({r['kind']}) "
            f"| {_fmt(r['success_rate'], r['success_ci_low'], r['success_ci_high'])} "
            f"| {_fmt(r['collision_rate'], r['collision_ci_low'], r['collision_ci_high'])} "
            f"| {_fmt(r['travel_time_mean'], r['travel_time_ci_low'], r['travel_time_ci_high'], 1)} "
            f"| {_fmt(r['objective_mean'], r['objective_ci_low'], r['objective_ci_high'])} "
            f"| {delta} | {int(r['tuning_episodes'])} "
            f"| {'–' if not np.isfinite(ratio) else f'{100 * ratio:.1f} %'} |")
    lines += ["", "Parameters:", "",
              "| method | " + " | ".join(PARAM_NAMES) + " |",
              "| --- " * (len(PARAM_NAMES) + 1) + "|"]
    for _, r in table.iterrows():
        lines.append(f"| {r['method']} | " + " | ".join(f"{r[k]:.4g}" for k in PARAM_NAMES)
                     + " |")
    return "\n".join(lines) + "\n"


__all__ = ["ComparisonResult", "baseline_params", "load_compare_config", "mean_ci",
           "run_comparison", "wilson"]
