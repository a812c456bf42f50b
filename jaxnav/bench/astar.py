"""`jaxnav bench astar`: the global planner measured side by side.

One run measures, on the same machine and the same queries:

* **random256**: per-query wall time of ``plan`` (validation, search, smoothing and metrics) for
  ``traditional``, ``optimal`` and ``improved`` beside ``pyastar2d.astar_path`` (C++, 8-connected,
  weights 1 / inf) on seeded 256x256 uniform random maps at 25 % obstacles, connected start/goal
  pairs at least half the map diagonal apart; expanded nodes beside it. Ratios are ours/pyastar2d
  per query, then the median. Each query is timed ``reps`` times, interleaved, and its fastest
  run kept (the machine may be shared).
* **movingai**: the same on every line of the four ``warehouse-*-even-1.scen`` files, plus the
  largest ``|length - optimal_length|`` of ``optimal``.
* **paper50**: traditional vs improved on paper-style 50x50 maps (1 m cells) at 20, 25 and 30 %
  obstacles, the five start/goal groups of Table 1 (1-based there, 0-based here), over seeded maps;
  queries that both planners solve (planning time: fastest of 3 runs). Means, spread and relative
  changes beside the paper's, and an ablation (each improvement alone, and improved less each) at
  25 %.
* **plan_many**: speed-up of ``plan_many`` at 2 workers against 1 on the random256 queries.
* **memory_1024**: peak RSS of a fresh process planning one corner-to-corner query on a
  1024x1024 map at 25 %, against the same process without the query.

Note: pyastar2d solves a different problem (every move costs 1, Chebyshev heuristic); ours uses the
jaxnav's graph (diagonal sqrt 2) and the paper's Euclidean heuristic, which is weaker there, so
traditional A* expands more nodes than pyastar2d pops. Quote ratios with the machine named.
"""

from __future__ import annotations

import json
import math
import os
import statistics
import subprocess
import sys
import time

import numpy as np

from jaxnav.astar import AStarConfig, plan, plan_many
from jaxnav.astar.planner import default_workers
from jaxnav.grid import Grid
from jaxnav.reproduce.astar50 import paired_runs
from jaxnav.reproduce.machine import load_average as _load
from jaxnav.reproduce.machine import machine as _machine
from jaxnav.reproduce.paper import PAPER_CHANGES, PAPER_GROUPS

#: ``expanded`` counts search states (with the kinematic constraint a cell once per incoming
#: heading); ``expanded_cells`` counts distinct grid cells, the paper's "search space" (Fig. 6).
METRICS = ("expanded", "expanded_cells", "length", "turns", "turn_angle_deg", "min_clearance",
           "plan_time_s")
CONFIGS = ("traditional", "optimal", "improved")


def _config(name: str) -> AStarConfig:
    return getattr(AStarConfig, name)()


def _uniform(width, height, density, seed, keep_free=()):
    try:
        from jaxnav.maps import uniform
    except ImportError:  # pragma: no cover - before jaxnav.maps.generators landed
        rng = np.random.default_rng(seed)
        occ = rng.random((height, width)) < density
        for x, y in keep_free:
            occ[y, x] = False
        return Grid(occ)
    return uniform(width, height, density, seed, keep_free=keep_free)


def _pyastar():
    try:
        import pyastar2d
    except ImportError:
        return None
    return pyastar2d


def _median(xs):
    xs = [x for x in xs if x is not None and math.isfinite(x)]
    return statistics.median(xs) if xs else None


def _pct(new, old):
    return None if old in (None, 0) or new is None else 100.0 * (new / old - 1.0)


# ---------------------------------------------------------------------------------- side by side
def _side_by_side(queries, reps: int) -> dict:
    """Time ``plan`` per config and pyastar2d on ``queries`` = [(grid, start, goal), ...]."""
    pa = _pyastar()
    weights = {}
    configs = {name: _config(name) for name in CONFIGS}
    for grid, s, g in queries[:1]:  # compile outside the timing
        for c in configs.values():
            plan(grid, s, g, c)
    t_ours = {n: [] for n in CONFIGS}
    t_search = {n: [] for n in CONFIGS}
    expanded = {n: [] for n in CONFIGS}
    expanded_cells = {n: [] for n in CONFIGS}
    found = {n: 0 for n in CONFIGS}
    t_pa = []
    for grid, s, g in queries:
        if pa is not None and id(grid) not in weights:
            weights.clear()
            weights[id(grid)] = np.where(grid.occupancy, np.inf, 1.0).astype(np.float32)
        best = {n: math.inf for n in CONFIGS}
        best_search = {n: math.inf for n in CONFIGS}
        best_pa = math.inf
        res = {}
        for _ in range(reps):
            for n, c in configs.items():
                t0 = time.perf_counter()
                r = plan(grid, s, g, c)
                best[n] = min(best[n], time.perf_counter() - t0)
                best_search[n] = min(best_search[n], r.plan_time_s)
                res[n] = r
            if pa is not None:
                w = weights[id(grid)]
                t0 = time.perf_counter()
                pa.astar_path(w, (s[1], s[0]), (g[1], g[0]), allow_diagonal=True)
                best_pa = min(best_pa, time.perf_counter() - t0)
        for n in CONFIGS:
            t_ours[n].append(best[n])
            t_search[n].append(best_search[n])
            expanded[n].append(res[n].expanded)
            expanded_cells[n].append(res[n].expanded_cells)
            found[n] += bool(res[n].found)
        t_pa.append(best_pa if pa is not None else None)
    out = {"queries": len(queries), "reps": reps, "pyastar2d_ms": None, "configs": {}}
    if pa is not None:
        out["pyastar2d_ms"] = 1e3 * _median(t_pa)
    for n in CONFIGS:
        entry = {"found": found[n], "median_ms": 1e3 * _median(t_ours[n]),
                 "median_search_ms": 1e3 * _median(t_search[n]),
                 "median_expanded": _median(expanded[n]),
                 "mean_expanded": float(np.mean(expanded[n])),
                 "median_expanded_cells": _median(expanded_cells[n]),
                 "median_ratio_vs_pyastar2d": None, "median_search_ratio_vs_pyastar2d": None}
        if pa is not None:
            entry["median_ratio_vs_pyastar2d"] = _median(
                [a / b for a, b in zip(t_ours[n], t_pa)])
            entry["median_search_ratio_vs_pyastar2d"] = _median(
                [a / b for a, b in zip(t_search[n], t_pa)])
        out["configs"][n] = entry
    return out


def random256_queries(n_maps: int, per_map: int, seed: int = 0, size: int = 256,
                      density: float = 0.25):
    """Seeded ``size``x``size`` maps with connected (no corner cutting) far-apart pairs."""
    from jaxnav.maps import random_start_goal
    rng = np.random.default_rng(seed)
    queries = []
    for i in range(n_maps):
        grid = _uniform(size, size, density, seed * 1000 + i)
        for _ in range(per_map):
            s, g = random_start_goal(grid, rng, min_distance_m=0.5 * size * math.sqrt(2) *
                                     grid.resolution, corner_cutting=False, max_tries=1000)
            queries.append((grid, s, g))
    return queries


def movingai_queries(stride: int = 1):
    """Every ``stride``-th line of the warehouse-*-even-1.scen files: ([(grid, s, g)], [opt])."""
    from jaxnav.maps import load_map, load_scen, movingai_dir
    d = movingai_dir()
    if d is None:
        return None, None
    queries, optimal = [], []
    for scen in sorted((d / "scen").glob("warehouse-*-even-1.scen")):
        grid = load_map(d / "maps" / scen.name.replace("-even-1.scen", ".map"))
        for t in load_scen(scen)[::stride]:
            queries.append((grid, t.start, t.goal))
            optimal.append(t.optimal_length)
    return queries, optimal


# ---------------------------------------------------------------------------------- paper 50x50
def _paper_runs(configs: dict, n_maps: int, density: float, seed: int, reps: int = 3) -> dict:
    """Queries that every config solves, as ``rows[name]`` arrays ``(n, len(METRICS))``."""
    queries = paired_runs(configs, n_maps, density, seed, reps=reps)
    rows = {n: [] for n in configs}
    for q in queries:
        if q.all_found():
            for n, r in q.results.items():
                rows[n].append([getattr(r, m) for m in METRICS])
    return {"attempted": len(queries),
            "rows": {n: np.array(v, dtype=float).reshape(-1, len(METRICS))
                     for n, v in rows.items()}}


def _summary(rows: np.ndarray) -> dict:
    return {m: {"mean": float(rows[:, k].mean()), "std": float(rows[:, k].std()),
                "median": float(np.median(rows[:, k]))} if len(rows) else None
            for k, m in enumerate(METRICS)}


def bench_paper50(n_maps: int = 50, densities=(0.2, 0.25, 0.3), seed: int = 1,
                  ablation_density: float = 0.25) -> dict:
    base = {"traditional": AStarConfig.traditional(), "improved": AStarConfig.improved()}
    out = {"maps": n_maps, "groups": [list(map(list, g)) for g in PAPER_GROUPS],
           "paper_change_pct": PAPER_CHANGES, "densities": {}}
    for dens in densities:
        run = _paper_runs(base, n_maps, dens, seed)
        t, i = run["rows"]["traditional"], run["rows"]["improved"]
        entry = {"attempted": run["attempted"], "solved_by_both": len(t),
                 "traditional": _summary(t), "improved": _summary(i), "change_pct": {},
                 "median_paired_change_pct": {}}
        for k, m in enumerate(METRICS):
            if len(t):
                entry["change_pct"][m] = _pct(float(i[:, k].mean()), float(t[:, k].mean()))
                ok = t[:, k] > 0
                entry["median_paired_change_pct"][m] = (
                    float(np.median(100 * (i[ok, k] / t[ok, k] - 1))) if ok.any() else None)
        out["densities"][str(dens)] = entry
    trad = AStarConfig.traditional()
    imp = AStarConfig.improved()
    ablation = {
        "traditional": trad,
        "+adaptive(query)": trad.replace(adaptive_weight="query"),
        "+adaptive(node)": trad.replace(adaptive_weight="node"),
        "+screening": trad.replace(corner_cutting=False),
        "+kinematic": trad.replace(kinematic=True),
        "+smoothing": trad.replace(smoothing=True),
        "improved": imp,
        "improved-adaptive": imp.replace(adaptive_weight="off"),
        "improved-screening": imp.replace(corner_cutting=True),
        "improved-kinematic": imp.replace(kinematic=False),
        "improved-smoothing": imp.replace(smoothing=False),
        "improved,R_min=0.75res": imp.replace(min_turn_radius_m=0.75),
    }
    run = _paper_runs(ablation, n_maps, ablation_density, seed)
    ref = run["rows"]["traditional"]
    out["ablation"] = {"density": ablation_density, "solved_by_all": len(ref), "configs": {}}
    for n, rows in run["rows"].items():
        out["ablation"]["configs"][n] = {
            m: (_pct(float(rows[:, k].mean()), float(ref[:, k].mean())) if len(rows) else None)
            for k, m in enumerate(METRICS)}
        out["ablation"]["configs"][n]["mean_expanded"] = float(rows[:, 0].mean()) if len(rows) \
            else None
    return out


# ---------------------------------------------------------------------------------- plan_many
def bench_plan_many(queries, reps: int = 5, config: str = "traditional") -> dict:
    grids = [q[0] for q in queries]
    starts = [q[1] for q in queries]
    goals = [q[2] for q in queries]
    cfg = _config(config)
    plan_many(grids[:2], starts[:2], goals[:2], cfg, workers=2)
    times = {}
    for workers in (1, 2):
        best = math.inf
        for _ in range(reps):
            t0 = time.perf_counter()
            plan_many(grids, starts, goals, cfg, workers=workers)
            best = min(best, time.perf_counter() - t0)
        times[workers] = best
    return {"config": config, "queries": len(queries), "time_1_worker_s": times[1],
            "time_2_workers_s": times[2], "speedup_2_vs_1": times[1] / times[2],
            "cores_available": default_workers()}


# ---------------------------------------------------------------------------------- memory
_MEM_SCRIPT = r"""
import json, resource, sys, time
import numpy as np
from jaxnav.astar import AStarConfig, plan
from jaxnav.grid import Grid
name, do_plan = sys.argv[1], sys.argv[2] == "1"
occ = np.random.default_rng(0).random((1024, 1024)) < 0.25
occ[:3, :3] = False
occ[-3:, -3:] = False
grid = Grid(occ)
cfg = {"traditional": AStarConfig.traditional(), "improved": AStarConfig.improved(),
       "optimal": AStarConfig.optimal(),
       "kinematic_weight1": AStarConfig.optimal().replace(kinematic=True)}[name]
plan(Grid(np.zeros((4, 4), bool)), (0, 0), (3, 3), cfg)  # compile / load the kernels
out = {"config": name}
if do_plan:
    t0 = time.perf_counter()
    r = plan(grid, (0, 0), (1023, 1023), cfg)
    out.update(found=r.found, expanded=r.expanded, seconds=time.perf_counter() - t0)
out["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
print(json.dumps(out))
"""


def _run_mem(name: str, do_plan: bool) -> dict:
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    p = subprocess.run([sys.executable, "-c", _MEM_SCRIPT, name, "1" if do_plan else "0"],
                       capture_output=True, text=True, env=env, timeout=600)
    if p.returncode != 0:
        return {"config": name, "error": p.stderr.strip().splitlines()[-1:]}
    return json.loads(p.stdout.strip().splitlines()[-1])


def bench_memory_1024(configs=("traditional", "improved", "kinematic_weight1")) -> dict:
    """Peak RSS of one 1024x1024 query per config, each in a fresh process."""
    baseline = _run_mem("traditional", False)
    out = {"map": "1024x1024, 25 % uniform, (0,0)->(1023,1023)",
           "baseline_peak_rss_mb": baseline.get("peak_rss_mb"), "configs": {}}
    cells = 1026 * 1026
    bytes_per_state = {"bucket": 4 + 8 + 8 + 4 + 4 + 1, "heap": 4 + 8 + 4 + 1}
    for name in configs:
        r = _run_mem(name, True)
        if "peak_rss_mb" in r and out["baseline_peak_rss_mb"] is not None:
            r["increment_mb"] = r["peak_rss_mb"] - out["baseline_peak_rss_mb"]
        kin = name in ("improved", "kinematic_weight1")
        queue = "heap" if name == "improved" else "bucket"
        r["workspace_mb"] = (8 if kin else 1) * cells * bytes_per_state[queue] / 2**20
        out["configs"][name] = r
    return out


# ---------------------------------------------------------------------------------- entry points
def run_astar_bench(quick: bool = False, *, seed: int = 0) -> dict:
    """Run every measurement; returns a JSON-able dict (see the module docstring)."""
    t_start = time.perf_counter()
    pa = _pyastar()
    result = {"machine": _machine(), "quick": quick, "load_average": _load(),
              "pyastar2d": None if pa is None else getattr(pa, "__version__", "installed")}
    n_maps, per_map, reps = (4, 3, 2) if quick else (20, 5, 3)
    queries = random256_queries(n_maps, per_map, seed)
    result["random256"] = {"maps": n_maps, "per_map": per_map, "density": 0.25,
                           **_side_by_side(queries, reps)}
    mq, opt = movingai_queries(stride=25 if quick else 1)
    if mq is None:
        result["movingai"] = None
    else:
        entry = _side_by_side(mq, 1 if quick else 2)
        lengths = plan_many([q[0] for q in mq], [q[1] for q in mq], [q[2] for q in mq],
                            AStarConfig.optimal())
        err = [abs(r.length / q[0].resolution - o) for r, q, o in zip(lengths, mq, opt)]
        entry["optimal_max_abs_error"] = float(max(err))
        result["movingai"] = {"files": "warehouse-*-even-1.scen", **entry}
    result["paper50"] = bench_paper50(n_maps=10 if quick else 50)
    result["plan_many"] = bench_plan_many(queries, reps=2 if quick else 5)
    result["memory_1024"] = bench_memory_1024(("traditional", "improved") if quick else
                                              ("traditional", "improved", "kinematic_weight1"))
    result["load_average_end"] = _load()
    result["bench_seconds"] = time.perf_counter() - t_start
    return result


def _f(x, fmt="{:.2f}"):
    return "n/a" if x is None else fmt.format(x)


def format_astar_table(result: dict) -> str:
    """Markdown tables of a :func:`run_astar_bench` result (for the README)."""
    lines = [f"Machine: {result['machine']}; load average at start {result.get('load_average')}, "
             f"end {result.get('load_average_end')}; pyastar2d: "
             f"{result['pyastar2d'] or 'not installed'}.", ""]
    for key, title in (("random256", "256x256 random maps, 25 % obstacles"),
                       ("movingai", "MovingAI warehouse-*-even-1.scen")):
        r = result.get(key)
        if not r:
            continue
        lines += [f"**{title}** ({r['queries']} queries, fastest of {r['reps']} runs each; "
                  f"pyastar2d median {_f(r['pyastar2d_ms'], '{:.3f}')} ms)", "",
                  "| planner | found | median ms (plan) | median ms (search) | ratio vs pyastar2d "
                  "(plan) | ratio (search) | median expanded (cells) |",
                  "|---|---|---|---|---|---|---|"]
        for n, c in r["configs"].items():
            lines.append(f"| {n} | {c['found']}/{r['queries']} | {_f(c['median_ms'], '{:.3f}')} | "
                         f"{_f(c['median_search_ms'], '{:.3f}')} | "
                         f"{_f(c['median_ratio_vs_pyastar2d'])} | "
                         f"{_f(c['median_search_ratio_vs_pyastar2d'])} | "
                         f"{_f(c['median_expanded'], '{:.0f}')} "
                         f"({_f(c['median_expanded_cells'], '{:.0f}')}) |")
        if "optimal_max_abs_error" in r:
            lines.append(f"\n`optimal` max |length - optimal_length|: "
                         f"{r['optimal_max_abs_error']:.2e} cells")
        lines.append("")
    p = result["paper50"]
    lines += [f"**Paper-style 50x50 maps** ({p['maps']} seeded maps x 5 Table 1 groups; "
              "queries both solve; change = improved vs traditional, ratio of means)", "",
              "| obstacles | solved | metric | traditional mean ± sd | improved mean ± sd | "
              "change % | paper % |", "|---|---|---|---|---|---|---|"]
    for dens, e in p["densities"].items():
        for m in METRICS:
            t, i = e["traditional"], e["improved"]
            if t is None:
                continue
            scale, unit = (1e3, " ms") if m == "plan_time_s" else (1, "")
            lines.append(
                f"| {float(dens):.0%} | {e['solved_by_both']}/{e['attempted']} | {m}{unit} | "
                f"{t[m]['mean'] * scale:.3g} ± {t[m]['std'] * scale:.2g} | "
                f"{i[m]['mean'] * scale:.3g} ± {i[m]['std'] * scale:.2g} | "
                f"{_f(e['change_pct'].get(m), '{:+.1f}')} | "
                f"{_f(PAPER_CHANGES.get(m), '{:+.1f}')} |")
    a = p["ablation"]
    lines += ["", f"**Ablation** at {a['density']:.0%} ({a['solved_by_all']} queries all solve; "
              "% vs traditional)", "",
              "| config | expanded | expanded cells | length | turns | turn angle | time |",
              "|---|---|---|---|---|---|---|"]
    for n, c in a["configs"].items():
        lines.append(f"| {n} | {_f(c['expanded'], '{:+.1f}')} | "
                     f"{_f(c['expanded_cells'], '{:+.1f}')} | {_f(c['length'], '{:+.1f}')} | "
                     f"{_f(c['turns'], '{:+.1f}')} | {_f(c['turn_angle_deg'], '{:+.1f}')} | "
                     f"{_f(c['plan_time_s'], '{:+.1f}')} |")
    m = result["plan_many"]
    lines += ["", f"**plan_many** ({m['config']}, {m['queries']} random256 queries): "
              f"1 worker {m['time_1_worker_s']:.3f} s, 2 workers {m['time_2_workers_s']:.3f} s, "
              f"speed-up {m['speedup_2_vs_1']:.2f}x ({m['cores_available']} cores available)", ""]
    mem = result["memory_1024"]
    lines += [f"**Memory, {mem['map']}** (fresh process each; baseline without the query "
              f"{_f(mem['baseline_peak_rss_mb'], '{:.0f}')} MB)", "",
              "| config | found | expanded | s | peak RSS MB | increment MB | workspace MB |",
              "|---|---|---|---|---|---|---|"]
    for n, c in mem["configs"].items():
        lines.append(f"| {n} | {c.get('found')} | {c.get('expanded')} | "
                     f"{_f(c.get('seconds'))} | {_f(c.get('peak_rss_mb'), '{:.0f}')} | "
                     f"{_f(c.get('increment_mb'), '{:.0f}')} | "
                     f"{_f(c.get('workspace_mb'), '{:.0f}')} |")
    return "\n".join(lines) + "\n"
