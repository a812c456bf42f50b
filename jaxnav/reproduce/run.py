"""``run_reproduce``: every experiment of the paper's section IV, written into one folder."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import platform
import sys
import time
from pathlib import Path

from jaxnav.astar.planner import default_workers
from jaxnav.reproduce import experiments as ex
from jaxnav.reproduce import figures, report
from jaxnav.reproduce.experiments import TIMING_COLUMN_MARKERS, ReproduceSizes, Seeds
from jaxnav.reproduce.machine import cpu_model, load_average

__all__ = ["CSV_FILES", "TIMING_COLUMN_MARKERS", "ReproduceSizes", "run_reproduce"]

#: The CSV tables ``run_reproduce`` writes.
CSV_FILES = ("table1.csv", "table2.csv", "table1_2.csv", "ablation.csv", "robustness.csv",
             "table1_density.csv")


class _Progress:
    def __init__(self, enabled: bool):
        self.enabled = enabled
        self.t0 = time.perf_counter()

    def __call__(self, msg: str) -> None:
        if self.enabled:
            print(f"[reproduce {time.perf_counter() - self.t0:6.1f} s] {msg}", file=sys.stderr,
                  flush=True)


def _versions() -> dict:
    import jax
    import numba
    import numpy
    return {"python": platform.python_version(), "jax": jax.__version__,
            "numba": numba.__version__, "numpy": numpy.__version__}


def run_reproduce(out_dir, quick: bool = False, seed: int = 0, progress: bool = True,
                  **sizes) -> dict:
    """Reproduce the paper's Table 1, Table 2, Table 1-2, Figs. 5-6 and 9-10, the robustness claim
    and an ablation of every improvement, ours beside the paper's numbers.

    Args:
        out_dir: folder to write into (created): ``report.md``, ``summary.json`` (headline
            numbers, counts, seeds, machine, wall time), ``table1.csv``, ``table2.csv``,
            ``table1_2.csv``, ``ablation.csv``, ``robustness.csv``, ``table1_density.csv``,
            PNG figures and GIFs (Figs. 9-10).
        quick: small counts (:meth:`ReproduceSizes.quick`, ~2-3 minutes on 2 cores) instead of
            the full ones (:meth:`ReproduceSizes.full`).
        seed: every input (maps, scenarios, obstacles, bootstrap) derives from it
            (:class:`jaxnav.reproduce.experiments.Seeds`); the same seed gives the same numbers
            except the wall-clock columns (:data:`TIMING_COLUMN_MARKERS`).
        progress: progress lines on stderr.
        sizes: overrides of :class:`ReproduceSizes` fields (e.g. ``maps_per_group=2``).

    Returns:
        ``{"out_dir", "files", "sizes", "seeds", "wall_s", "headline", "tables"}``: the files
        written (names), the counts and seeds used, the wall time, the headline numbers, and the
        CSV rows of every table.
    """
    t_start = time.perf_counter()
    log = _Progress(progress)
    sz = ReproduceSizes.quick(**sizes) if quick else ReproduceSizes.full(**sizes)
    seeds = Seeds(int(seed))
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    os.environ.setdefault("MPLBACKEND", "Agg")
    meta = {"machine": {"cpu": cpu_model(), "cores": os.cpu_count(),
                        "usable_cores": default_workers(), "system": platform.platform(),
                        "load_average_start": load_average(), **_versions()},
            "quick": quick, "sizes": sz, "seeds": seeds, "overrides": dict(sizes)}
    log(f"{'quick' if quick else 'full'} run, seed {seed}, into {out}")
    files: list[str] = []

    # ---------------------------------------------------------------- Table 1 + A* ablation
    queries = ex.run_astar(sz, seeds, log)
    t1 = ex.table1_rows(queries, sz, seeds)
    t1_extra = {"pooled": ex.pooled_changes(queries), "wins": ex.win_rates(queries)}
    fig_q = ex.figure_queries(queries)
    plans = {k: ex.replan_with_search_space(q, sz, seeds) for k, q in fig_q.items()}
    files += figures.table1_figures(plans, out)
    abl_astar = ex.astar_ablation_rows(queries)
    t1_dens = ex.density_rows(sz, seeds, queries, log)
    log("table 1: done; figures 5-6 written")

    # ---------------------------------------------------------------- 20x20 scenarios
    t2_scn, t2_skipped = ex.table2_scenarios(sz, seeds)
    fig_scn, fig_info = ex.figure_scenario(seeds, log)
    rob, rob_skipped = ex.robustness_scenarios(sz, seeds)
    scns20 = t2_scn + [fig_scn] + [s for _, _, s in rob]
    n2, i_fig = len(t2_scn), len(t2_scn)
    rob_idx = list(range(n2 + 1, len(scns20)))
    log(f"20x20: {n2} Table 2 scenarios, the Figs. 9-10 scenario and {len(rob)} robustness "
        f"scenarios ({len(sz.speeds)} speeds x 2 x {sz.robustness_per_speed}); skipped as "
        f"degenerate (an obstacle appears on the robot's start): {t2_skipped} Table 2, "
        f"{rob_skipped} robustness")
    sims20 = {}
    for planner in ("traditional", "improved"):
        sims20[planner] = ex.run_sim(scns20, planner, keep=(i_fig,),
                                     timing_rerun=sz.timing_rerun, log=log,
                                     label=f"20x20 {planner}")
    from jaxnav.dwa import DWAConfig
    dwa_runs = {"none": sims20["improved"].rows[:n2]}
    mismatches = {f"20x20 {p}": r.mismatches for p, r in sims20.items()}
    for component, desc, change in ex.DWA_ABLATION[1:]:
        cfg = DWAConfig.traditional() if change is None else DWAConfig.improved(**change)
        r = ex.run_sim(t2_scn, "improved", config=cfg, timing_rerun=sz.timing_rerun, log=log,
                       label=f"DWA ablation {desc}")
        dwa_runs[component] = r.rows
        mismatches[f"DWA ablation {component}"] = r.mismatches
    t2 = ex.table2_rows({"traditional": sims20["traditional"].rows[:n2],
                         "traditional_dwa_on_improved_astar": dwa_runs["all"],
                         "improved": sims20["improved"].rows[:n2]}, sz, seeds)
    abl = abl_astar + ex.dwa_ablation_rows(dwa_runs)

    fig_results = {p: sims20[p].kept[i_fig] for p in sims20}
    files += figures.episode_figures(fig_results, fig_scn, out, gif_frames=sz.gif_frames)
    fig_rows = {p: ex.episode_row(r) for p, r in fig_results.items()}
    log("figs 9-10: written")

    labels = [(v, f) for v, f, _ in rob]
    rob_runs = {p: [sims20[p].rows[i] for i in rob_idx] for p in sims20}
    rob_rows = ex.robustness_rows(labels, rob_runs)
    box = {p: {} for p in rob_runs}
    for p, rr in rob_runs.items():
        for lab, x in zip(labels, rr):
            box[p].setdefault(lab, []).append(x["min_obstacle_clearance_m"])
    files.append(figures.robustness_figure(box, out / "robustness.png"))
    log("robustness: written")

    # ---------------------------------------------------------------- Table 1-2
    t12_scn = ex.table1_2_scenarios(sz, seeds, log)
    t12_runs: dict = {}
    for p in ex.TABLE1_2_PLANNERS:
        why = ex.planner_available(p)
        if why is not None:
            t12_runs[p] = why
            log(f"table 1-2: {p} {why}")
            continue
        try:
            r = ex.run_sim(t12_scn, p, timing_rerun=sz.timing_rerun, log=log,
                           label=f"table 1-2 {p}")
            t12_runs[p] = r
            mismatches[f"table 1-2 {p}"] = r.mismatches
        except Exception as e:  # noqa: BLE001 - a failing baseline is reported, not fatal
            t12_runs[p] = f"error ({type(e).__name__}: {e})"
            log(f"table 1-2: {p} failed: {type(e).__name__}: {e}")
    if isinstance(t12_runs.get("improved"), ex.SimRun):
        free = [dataclasses.replace(s, obstacles=()) for s in t12_scn]
        r = ex.run_sim(free, "improved", timing_rerun=sz.timing_rerun, log=log,
                       label="table 1-2 improved without the moving obstacles")
        t12_runs[ex.TABLE1_2_CONTROL] = r
        mismatches[f"table 1-2 {ex.TABLE1_2_CONTROL}"] = r.mismatches
    t12 = ex.table1_2_rows(t12_runs)

    # ---------------------------------------------------------------- navigation
    from jaxnav.reproduce.navigation import run_navigation
    nav = run_navigation(out / "navigation", count=sz.navigation_scenarios,
                         seed=seeds.navigation, progress=progress)
    log("navigation: written")

    # ---------------------------------------------------------------- write
    tables = {"table1.csv": t1, "table2.csv": t2, "table1_2.csv": t12, "ablation.csv": abl,
              "robustness.csv": rob_rows, "table1_density.csv": t1_dens}
    for name, rows in tables.items():
        report.write_csv(rows, out / name)
    files = ["report.md", "summary.json", *CSV_FILES, *files,
             *(f"navigation/{f}" for f in nav["files"])]
    meta["machine"]["load_average_end"] = load_average()
    meta["wall_s"] = time.perf_counter() - t_start
    meta["mismatches"] = mismatches
    meta["figure"] = {**fig_info, "rows": fig_rows}
    meta["counts"] = {"table1_queries": len(queries), "table2_scenarios": n2,
                      "table1_2_scenarios": len(t12_scn), "robustness_scenarios": len(rob),
                      "table2_skipped": t2_skipped, "robustness_skipped": rob_skipped}
    text = report.render(tables, t1_extra, meta, files)
    text += ("\n## Navigation on generated warehouses (beyond the paper)\n\n" + nav["markdown"]
             + "\nScenarios, every planner's results and `navigation.csv` are in `navigation/`; "
             "`jaxnav verify navigation/results/improved.jsonl navigation/scenarios/*.json` "
             "rechecks them.\n")
    (out / "report.md").write_text(text)
    wall = time.perf_counter() - t_start
    head = report.headline(tables, t1_extra)
    summary = {"quick": quick, "seeds": seeds.as_dict(), "sizes": dataclasses.asdict(sz),
               "counts": meta["counts"], "machine": meta["machine"], "wall_s": wall,
               "mismatches": mismatches, "headline": head, "navigation": nav["rows"]}
    (out / "summary.json").write_text(json.dumps(_json_safe(summary), indent=1) + "\n")
    log(f"done in {wall:.1f} s: {len(files)} files in {out}")
    return {"out_dir": str(out), "files": files, "sizes": sz, "seeds": seeds.as_dict(),
            "wall_s": wall, "headline": head, "tables": tables}


def _json_safe(x):
    """NaN / inf as None, tuples as lists (strict JSON)."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {str(k): _json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_safe(v) for v in x]
    return x
