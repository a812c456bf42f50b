"""The main job behind ``make demo``: a warehouse map, traditional vs improved A*, a figure and a
metrics table in ``out/``."""

from __future__ import annotations

import csv
import sys
from pathlib import Path

import numpy as np

METRICS = ("length", "turns", "turn_angle_deg", "expanded", "min_clearance", "plan_time_s")


def _say(msg: str) -> None:
    print(f"[demo] {msg}", file=sys.stderr, flush=True)


def plan_comparison(out: Path, seed: int = 0) -> dict:
    """Plan traditional and improved A* on one generated warehouse map; write PNG, CSV, Markdown."""
    from jaxnav.astar import AStarConfig, plan
    from jaxnav.maps import random_start_goal, save_map, warehouse
    from jaxnav.viz.paths import plot_plans

    grid = warehouse(seed)
    rng = np.random.default_rng(seed)
    start, goal = random_start_goal(grid, rng, min_distance_m=0.6 * min(grid.size_m))
    start, goal = tuple(int(v) for v in start), tuple(int(v) for v in goal)
    configs = {"traditional": AStarConfig.traditional(), "improved": AStarConfig.improved()}
    for config in configs.values():  # warm the compiled kernels so plan times are steady-state
        plan(grid, start, goal, config)
    results = {name: plan(grid, start, goal, c, record_expanded=True)
               for name, c in configs.items()}
    save_map(grid, out / "warehouse.map")
    png = plot_plans(grid, results, out / "astar_paths.png", start=start, goal=goal,
                     title=f"warehouse seed {seed}: traditional vs improved A*")
    rows = [{"planner": name, **{m: getattr(r, m) for m in METRICS}}
            for name, r in results.items()]
    with open(out / "astar_metrics.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["planner", *METRICS])
        w.writeheader()
        w.writerows(rows)
    md = ["| planner | length (m) | turns | turn angle (deg) | expanded | min clearance (m) "
          "| plan time (ms) |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        md.append(f"| {r['planner']} | {r['length']:.2f} | {r['turns']} | "
                  f"{r['turn_angle_deg']:.1f} | {r['expanded']} | {r['min_clearance']:.3f} | "
                  f"{1e3 * r['plan_time_s']:.2f} |")
    (out / "astar_metrics.md").write_text("\n".join(md) + "\n")
    _say(f"start {start} goal {goal} on {grid!r}")
    print("\n".join(md))
    return {"png": png, "table": out / "astar_metrics.md"}


def run_demo(out: Path, *, reproduce: bool = True, sweep: bool = True) -> dict:
    """A* comparison, then the paper's experiments (quick) and a small sweep."""
    out.mkdir(parents=True, exist_ok=True)
    _say("1/3 planning traditional and improved A* on a generated warehouse map ...")
    files = plan_comparison(out)
    if reproduce:
        from jaxnav.reproduce import run_reproduce
        _say("2/3 reproducing the paper's experiments (quick settings) ...")
        run_reproduce(out / "reproduce", quick=True, seed=0)
        files["report"] = out / "reproduce" / "report.md"
    if sweep:
        from jaxnav.sweep import run_sweep
        _say("3/3 a small sweep over alpha (sweeps/smoke.toml) ...")
        smoke = Path(__file__).resolve().parent.parent / "sweeps" / "smoke.toml"
        if smoke.is_file():
            res = run_sweep(smoke, out / "sweep", resume=(out / "sweep").exists())
            files["best"] = res.out_dir / "best.json"
            files["summary"] = res.out_dir / "summary.csv"
    _say("done. Output in " + f"{out}/:")
    for name, path in files.items():
        _say(f"  {name:8s} {path}")
    return files
