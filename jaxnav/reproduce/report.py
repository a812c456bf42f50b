"""CSV tables and the Markdown report of a reproduction run."""

from __future__ import annotations

import csv
import math
import os
from dataclasses import asdict

from jaxnav.reproduce.paper import (
    PAPER_CHANGES,
    PAPER_MACHINE,
    PAPER_SAFETY_MARGIN_M,
    PAPER_TABLE1,
    PAPER_TABLE2,
)


# ==================================================================================== CSV
def _cell(v):
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "" if math.isnan(v) else f"{v:.8g}"
    return v


def columns(rows: list[dict]) -> list[str]:
    """Every key of ``rows`` in order of first appearance."""
    cols: list[str] = []
    seen = set()
    for r in rows:
        for k in r:
            if k not in seen:
                seen.add(k)
                cols.append(k)
    return cols


def write_csv(rows: list[dict], path: str | os.PathLike) -> None:
    """Rows as CSV (union of the keys as columns; NaN and missing values empty)."""
    cols = columns(rows)
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(cols)
        for r in rows:
            w.writerow([_cell(r.get(c)) for c in cols])


# ==================================================================================== helpers
def _ok(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def f(v, digits: int = 2, signed: bool = False) -> str:
    """A number for a Markdown table ("n/a" when missing)."""
    if not _ok(v):
        return "n/a"
    return f"{v:+.{digits}f}" if signed else f"{v:.{digits}f}"


def pm(mean, spread, digits: int = 2) -> str:
    if not _ok(mean):
        return "n/a"
    return f"{mean:.{digits}f} ± {spread:.{digits}f}" if _ok(spread) else f"{mean:.{digits}f}"


def pct(v, ci=None) -> str:
    if not _ok(v):
        return "n/a"
    return f"{v:+.1f} % (± {ci:.1f})" if _ok(ci) else f"{v:+.1f} %"


def rate(v) -> str:
    return f"{100 * v:.0f} %" if _ok(v) else "n/a"


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    return (["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
            + ["| " + " | ".join(str(c) for c in r) + " |" for r in rows])


def _find(rows, **kw):
    for r in rows:
        if all(r.get(k) == v for k, v in kw.items()):
            return r
    return {}


T1_LABELS = (("plan_time_ms", "planning time (ms)", 3), ("length_m", "path length (m)", 2),
             ("turns", "turns", 2), ("turn_angle_deg", "turn angle (deg)", 1),
             ("expanded_cells", "expanded cells", 1), ("expanded", "expanded states", 1),
             ("min_clearance_m", "min clearance (m)", 3))


# ==================================================================================== headline
def headline(tables: dict, t1_extra: dict) -> dict:
    """The numbers a reader looks at first, ours beside the paper's."""
    t1 = tables["table1.csv"]
    ch = _find(t1, group="mean", algorithm="change_pct")
    out = {"table1_mean_change_pct": {m: ch.get(f"{m}_mean") for m, _, _ in T1_LABELS},
           "table1_pooled_change_pct": t1_extra["pooled"],
           "table1_paper_change_pct": {"plan_time_ms": PAPER_CHANGES["plan_time_s"],
                                       "length_m": PAPER_CHANGES["length"],
                                       "turns": PAPER_CHANGES["turns"],
                                       "turn_angle_deg": PAPER_CHANGES["turn_angle_deg"],
                                       "expanded_cells": PAPER_CHANGES["expanded_cells"]}}
    t2 = tables["table2.csv"]
    c2 = _find(t2, algorithm="change_pct_improved_vs_traditional", basis="paired_success")
    out["table2_change_pct"] = {m: c2.get(f"{m}_mean") for m in
                                ("travel_time_s", "path_length_m", "compute_time_ms")}
    out["table2_paper_change_pct"] = {"travel_time_s": -14.7, "path_length_m": -21.1}
    out["table2_success_rate"] = {a: _find(t2, algorithm=a, basis="paired_success").get(
        "success_rate") for a in ("traditional", "traditional_dwa_on_improved_astar",
                                  "improved")}
    out["table1_2"] = {r["planner"]: {"status": r["status"],
                                      "success_rate": r.get("success_rate"),
                                      "collision_rate": r.get("collision_rate"),
                                      "path_length_m": r.get("path_length_m_mean"),
                                      "plan_time_ms": r.get("plan_time_ms_mean")}
                       for r in tables["table1_2.csv"]}
    rob = tables["robustness.csv"]
    out["robustness_min_obstacle_clearance_m"] = {
        f"{r['planner']}@x{r['speed_factor']:g}": None for r in rob}
    for key in list(out["robustness_min_obstacle_clearance_m"]):
        p, fac = key.split("@x")
        vals = [r["min_obstacle_clearance_m_min"] for r in rob
                if r["planner"] == p and f"{r['speed_factor']:g}" == fac
                and _ok(r["min_obstacle_clearance_m_min"])]
        out["robustness_min_obstacle_clearance_m"][key] = min(vals) if vals else None
    return out


# ==================================================================================== report
def render(tables: dict, t1_extra: dict, meta: dict, files: list[str]) -> str:
    """The Markdown report."""
    sz = meta["sizes"]
    m = meta["machine"]
    command = ("jaxnav reproduce" + (" --quick" if meta["quick"] else "")
               + (f" --seed {meta['seeds'].seed}" if meta["seeds"].seed else ""))
    if meta.get("overrides"):
        command += f"`, sizes overridden: `{meta['overrides']}"
    L: list[str] = []
    L += ["# Reproduction of the paper's experiments (section IV)", "",
          ('"Path Planning Research for Textile Warehouse AGV Based on Integrated Improved A* and '
          'DWA Algorithms": Table 1, Table 2, Table 1-2, Figs. 5-6 and 9-10, the robustness claim '
          "and an ablation of every improvement, on seeded inputs, ours beside the paper's "
          "numbers."), "",
          (f"- Command: `{command}` "
          f"(`jaxnav.reproduce.run_reproduce(out_dir, quick={meta['quick']}, "
          f"seed={meta['seeds'].seed})`); wall time {meta['wall_s']:.0f} s."),
          (f"- Machine: {m['cpu']}, {m['cores']} cores ({m['usable_cores']} usable), "
          f"{m['system']}; Python {m['python']}, JAX {m['jax']} (CPU), numba {m['numba']}, "
          f"NumPy {m['numpy']}. Load average at start {m['load_average_start']}, end "
          f"{m['load_average_end']} (the machine is shared: wall-clock numbers are noisy)."),
          f"- The paper's machine: {PAPER_MACHINE}.",
          f"- Seeds (all derived from seed {meta['seeds'].seed}): "
          + ", ".join(f"{k} {v}" for k, v in meta["seeds"].as_dict().items() if k != "seed")
          + ". The same seed gives the same numbers in every column except the wall-clock ones "
          "(`plan_time_*`, `compute_time_*`).",
          (f"- Counts: {meta['counts']['table1_queries']} Table 1 queries "
          f"({sz.maps_per_group} maps x 5 groups), {meta['counts']['table2_scenarios']} Table 2 "
          f"scenarios, {meta['counts']['table1_2_scenarios']} Table 1-2 scenarios, "
          f"{meta['counts']['robustness_scenarios']} robustness scenarios "
          f"({len(sz.speeds)} speeds x 2 x {sz.robustness_per_speed}). Generated scenarios "
          "in which a moving obstacle appears overlapping the robot's start disc are "
          f"degenerate and skipped: {meta['counts'].get('table2_skipped', 0)} for Table 2, "
          f"{meta['counts'].get('robustness_skipped', 0)} for robustness (the next generated "
          "scenarios take their place)."),
          ("- Spread: `± x` after a mean is the sample standard deviation; after a relative "
          "change it is the 95 % half-width (1.96 x bootstrap standard error, "
          f"{sz.bootstrap} paired resamples). CSV columns `*_ci95` are 95 % t-interval "
          "half-widths of the means."), ""]
    mism = {k: v for k, v in meta.get("mismatches", {}).items() if v}
    if mism:
        L += [(f"- **Warning**: episodes whose outcome differed between the two runs of one batch "
              f"(compile run and timing run): {mism}."), ""]
    L += _table1_section(tables["table1.csv"], t1_extra, sz)
    L += _density_section(tables["table1_density.csv"], sz)
    L += _table1_figures()
    L += _table2_section(tables["table2.csv"])
    L += _table1_2_section(tables["table1_2.csv"])
    L += _figs_section(meta)
    L += _robustness_section(tables["robustness.csv"], sz)
    L += _ablation_section(tables["ablation.csv"])
    L += _differs_section(tables, t1_extra, meta)
    L += ["## Files", ""] + [f"- `{x}`" for x in files] + [""]
    L += ["## Settings", "", "```", *[f"{k} = {v!r}" for k, v in asdict(sz).items()], "```", ""]
    return "\n".join(L)


def _paper_num(v, key, digits):
    if not _ok(v):
        return ""
    return f"{v:.2f} s" if key == "plan_time_ms" else f(v, digits)


def more_less(v, more: str = "more", less: str = "fewer") -> str:
    """``+12.3 %`` -> "12.3 % more", ``-4 %`` -> "4.0 % fewer"."""
    if not _ok(v):
        return "n/a"
    return f"{abs(v):.1f} % {more if v > 0 else less}"


def _density_section(rows, sz) -> list[str]:
    L = [("**Sensitivity to the obstacle density** (improved vs traditional, mean of the "
         f"per-group changes, {sz.maps_per_group} maps per density; `trad/octile` = traditional "
         "length over the obstacle-free octile distance, how obstructed the maps are, the "
         "paper's Table 1 giving 1.00, 1.00, 1.00, 1.03 and 1.11 for its five groups):"), ""]
    body = []
    for r in rows:
        body.append([f"{r['density']:.0%}" + (" (main)" if math.isclose(r["density"], sz.density)
                                               else ""),
                     f"{r['solved_by_both']}/{r['queries']}", f(r["traditional_over_octile"], 3)]
                    + [pct(r[f"{k}_change_pct"]) for k in ("plan_time_ms", "length_m", "turns",
                                                           "turn_angle_deg", "expanded_cells")])
    L += _table(["density", "solved", "trad/octile", "planning time", "length", "turns",
                 "turn angle", "expanded cells"], body)
    L += ["", ("paper (claimed averages): planning time -17.2 %, length -2.0 %, turns -49.4 %, "
          "turn angle -73.8 %, expanded -61.5 %."), ""]
    return L


def _table1_section(t1, extra, sz) -> list[str]:
    L = ["## Table 1: improved vs traditional A* (50x50, 1 m cells)", "",
         (f"{sz.maps_per_group} seeded uniform random maps at {sz.density:.0%} obstacles "
         "(the paper's maps are not published; its figures show roughly 20-30 % single-cell "
         "obstacles and we take the low end because its traditional A* lengths of groups 1-3 "
         "are the obstacle-free octile distances, i.e. sparse maps; other densities below), "
         "each used for the "
         "paper's five start/goal groups (1-based (2,2)/(18,20), (16,30)/(49,47), (26,2)/(48,48), "
         "(38,49)/(3,3), (3,48)/(48,2); 0-based in the CSV), with every cell within "
         f"{sz.keep_radius} of a start or goal kept free. Traditional A*: 8-connected, corner "
         "cutting, weight 1. Improved A*: `AStarConfig.improved()` (adaptive weight eq. 5 with P "
         "per query, child-node screening, kinematic constraint R_min = 0.5 cell, bidirectional "
         "smoothing with D = 0.8 cell). Means over the queries both solve. Planning time: "
         f"search + smoothing wall time of the compiled (numba) kernel, fastest of "
         f"{sz.plan_reps} runs; the paper's are MATLAB seconds (shown in ms beside ours). "
         "Expanded cells = distinct grid cells expanded (the paper's grey \"search space\"); "
         "expanded states counts (cell, heading) states with the kinematic constraint."), ""]
    rows = []
    for g in range(1, 6):
        t = _find(t1, group=str(g), algorithm="traditional")
        i = _find(t1, group=str(g), algorithm="improved")
        c = _find(t1, group=str(g), algorithm="change_pct")
        if not t:
            continue
        p = PAPER_TABLE1[g]
        for k, (key, label, d) in enumerate(T1_LABELS):
            pt, pi, pc = t.get(f"paper_{key}"), i.get(f"paper_{key}"), c.get(f"paper_{key}")
            if key == "plan_time_ms":  # the paper's are MATLAB seconds
                pt, pi = (pt / 1e3 if _ok(pt) else pt), (pi / 1e3 if _ok(pi) else pi)
            rows.append([f"{g}" if k == 0 else "",
                         f"({t['start']})/({t['goal']}), {t['solved_by_both']}/{t['queries']}"
                         if k == 0 else "", label,
                         pm(t[f"{key}_mean"], t[f"{key}_std"], d),
                         pm(i[f"{key}_mean"], i[f"{key}_std"], d),
                         pct(c[f"{key}_mean"], c[f"{key}_ci95"]),
                         _paper_num(pt, key, d), _paper_num(pi, key, d),
                         pct(pc) if _ok(pc) else ""])
        del p
    L += _table(["group", "start/goal (0-based), solved", "metric", "traditional (ours)",
                 "improved (ours)", "change (ours)", "paper trad.", "paper impr.",
                 "paper change"], rows)
    c = _find(t1, group="mean", algorithm="change_pct")
    wins = extra["wins"]
    L += ["", ("**Averages over the five groups** (mean of the per-group changes, as the paper "
          "averages; its turn-angle figure, -73.8 %, is the change of the five-group total "
          "2295 -> 601.13 deg instead, the mean of its per-group changes being -75.6 %):"), ""]
    rows = []
    for key, label, _ in T1_LABELS:
        paper_key = {"plan_time_ms": "plan_time_s", "length_m": "length",
                     "turn_angle_deg": "turn_angle_deg", "turns": "turns",
                     "expanded_cells": "expanded_cells"}.get(key)
        rows.append([label, pct(c.get(f"{key}_mean"), c.get(f"{key}_ci95")),
                     pct(extra["pooled"].get(key)),
                     f"{rate(wins[key]['lower'])} / {rate(wins[key]['higher'])}",
                     pct(PAPER_CHANGES[paper_key]) if paper_key else ""])
    L += _table(["metric", "ours: mean of group changes", "ours: change of pooled means",
                 "queries improved lower / higher", "paper (claimed average)"], rows)
    return L + [""]


def _table1_figures() -> list[str]:
    L: list[str] = []
    L += ["![Fig. 5 analogue](fig5_groups.png)", "",
          ("Fig. 5 analogue: one map per group (the first where both planners succeed); red "
          "dashed traditional, blue solid improved, grey the cells improved A* expanded. "
          "Per-group files: `fig5_group1.png` ... `fig5_group5.png`."), "",
          "![Fig. 6 analogue](fig6_search_space.png)", "",
          "Fig. 6 analogue (group 5): the cells each planner expanded.", ""]
    return L


_T2_COLS = (("travel_time_s", "travel time (s)", 1), ("path_length_m", "path length (m)", 2),
            ("global_path_nodes", "global path nodes", 1), ("key_nodes", "key nodes", 1),
            ("trajectory_points", "trajectory points", 0),
            ("min_clearance_m", "min clearance (m)", 3),
            ("compute_time_ms", "compute time (ms)", 1))


def _table2_section(t2) -> list[str]:
    n = _find(t2, algorithm="traditional", basis="paired_success")
    L = ["## Table 2: traditional vs improved DWA (20x20, 1 m cells, moving obstacles)", "",
         (f"{n.get('episodes', 0)} seeded scenarios from `generate_scenarios(\"uniform\", ...)`: "
         "20x20 maps at 20 % obstacles, far-apart connected start and goal, 1-4 moving obstacles "
         "(crossing, head-on or weaving at 0.2-0.8 m/s) that appear after planning and meet the "
         "planned path about when the robot gets there; time limit 2.5 x the generator's "
         "(15 s + twice the route at 0.65 m/s), since the paper's own runs average 0.23-0.25 "
         "m/s, which the generator's limit would cut off. The paper's limits and weights "
         "(v_max 1 m/s, omega_max 20 deg/s, a_max 0.2 m/s^2, 50 deg/s^2; alpha 0.05, delta 0.2, "
         "gamma 0.1). Travel time is simulated seconds (the paper's \"planning time\" column, "
         "123.5 s for a 30 m path, is the travel time). Nodes: global path nodes = cells of the "
         "A* path, key nodes = the smoothed skeleton, trajectory points = control steps + 1 "
         "(dt 0.1 s); the paper's 67 \"path nodes\" are the same for both algorithms, which fits "
         "the global path of one shared planner. Compute time: planning wall time plus the "
         "episode's share of the batched simulation's wall time, from a second run after "
         "compilation."), "",
         (f"Rates over all episodes; metrics over the {n.get('n_metrics', 0)} scenarios that all "
         "three variants finish at the goal (paired)."), ""]
    rows = []
    for algo in ("traditional", "traditional_dwa_on_improved_astar", "improved"):
        r = _find(t2, algorithm=algo, basis="paired_success")
        rows.append([algo.replace("_", " "), rate(r.get("success_rate")),
                     rate(r.get("collision_rate")), rate(r.get("timeout_rate")),
                     rate(r.get("stuck_rate"))]
                    + [pm(r.get(f"{k}_mean"), r.get(f"{k}_std"), d) for k, _, d in _T2_COLS])
    for ref in ("traditional", "traditional_dwa_on_improved_astar"):
        r = _find(t2, algorithm=f"change_pct_improved_vs_{ref}", basis="paired_success")
        rows.append([f"improved vs {ref.replace('_', ' ')}", "", "", "", ""]
                    + [pct(r.get(f"{k}_mean"), r.get(f"{k}_ci95")) for k, _, _ in _T2_COLS])
    L += _table(["algorithm", "success", "collision", "timeout", "stuck"]
                + [lab for _, lab, _ in _T2_COLS], rows)
    a = _find(t2, algorithm="change_pct_improved_vs_traditional", basis="all_episodes")
    L += ["", (f"Over all episodes whatever their outcome, improved vs traditional: travel time "
          f"{pct(a.get('travel_time_s_mean'))}, path length {pct(a.get('path_length_m_mean'))}."),
          "", "The paper (one scenario):", ""]
    pt = PAPER_TABLE2
    L += _table(["algorithm", "travel time (s)", "path length (m)", "path nodes"],
                [["traditional DWA", pt["traditional"]["travel_time_s"],
                  pt["traditional"]["path_length_m"], pt["traditional"]["nodes"]],
                 ["improved DWA", pt["improved"]["travel_time_s"],
                  pt["improved"]["path_length_m"], pt["improved"]["nodes"]],
                 ["change", "-14.7 %", "-21.1 %", "0 %"]])
    return L + [""]


def _table1_2_section(t12) -> list[str]:
    L = ["## Table 1-2: improved A*-DWA vs A*-APF vs RRT-DWA (group 3 with moving obstacles)", "",
         ("Group 3 ((26,2) -> (48,48) 1-based) on the Table 1 maps where improved A* finds a path, "
         "two moving obstacles each (crossing or head-on, 0.2-0.8 m/s, meeting the improved "
         "route at 20-50 % and 55-85 % of its length when a robot at 0.6 m/s would; time limit "
         "2.5 x (15 s + twice the route at 0.65 m/s)). Planning "
         "time: the global planner's wall time. Path length, travel time and oscillation over "
         "each planner's successful episodes (the paired column over the scenarios every "
         "available planner finishes). Oscillation: heading reversals = sign changes of omega "
         "between control steps with |omega| > 0.05 rad/s (steps below are skipped), and the "
         "cumulative |delta heading| of the run. The paper's table is not in its text; it "
         "claims RRT-DWA plans ~24 % longer and A*-APF's path is 4.5 % longer (improved = "
         "-4.5 %), with oscillation in narrow passages. The last row is a control: the "
         "improved pipeline on the same scenarios without the moving obstacles."), ""]
    rows = []
    for r in t12:
        if r["status"] != "ok":
            rows.append([r["planner"], r["status"]] + [""] * 9 + [r["paper_claim"]])
            continue
        rows.append([r["planner"], f"{r['successes']}/{r['episodes']}",
                     rate(r.get("success_rate")), rate(r.get("collision_rate")),
                     pm(r.get("plan_time_ms_mean"), r.get("plan_time_ms_std"), 2),
                     pct(r.get("plan_time_ms_vs_improved_pct")),
                     pm(r.get("path_length_m_mean"), r.get("path_length_m_std"), 2),
                     f(r.get("path_length_paired_m_mean"), 2)
                     + f" ({r.get('paired_success')})",
                     pm(r.get("heading_reversals_mean"), r.get("heading_reversals_std"), 1),
                     pm(r.get("heading_change_deg_mean"), r.get("heading_change_deg_std"), 0),
                     pm(r.get("min_clearance_m_mean"), r.get("min_clearance_m_std"), 3),
                     r["paper_claim"]])
    L += _table(["planner", "successes", "success", "collision", "planning time (ms)",
                 "vs improved", "path length (m)", "paired length (m) (n)", "heading reversals",
                 "cum. |dheading| (deg)", "min clearance (m)", "paper"], rows)
    return L + [""]


def _figs_section(meta) -> list[str]:
    fi = meta["figure"]
    rows = fi["rows"]
    L = ["## Figs. 9-10: the integrated planners with two moving obstacles (20x20)", "",
         (f"Map `{fi['map']}` (20x20, 20 % obstacles, start (1,1), goal (18,18)); the improved "
         f"route is {fi['route_length_m']:.1f} m. One obstacle crosses the route at 35 % of its "
         "length at 0.3 m/s, one comes head-on at 70 % at 0.5 m/s (paper Fig. 10), timed from an "
         "obstacle-free improved run (which "
         f"{'reached the goal' if fi['obstacle_free_success'] else 'did not reach the goal'} in "
         f"{fi['obstacle_free_travel_time_s']:.1f} s) so that they meet the robot there "
         f"(t = {fi['meeting_times_s'][0]:.1f} s and {fi['meeting_times_s'][1]:.1f} s)."), ""]
    L += _table(["planner", "outcome", "travel time (s)", "path length (m)", "min clearance (m)",
                 "min clearance to obstacles (m)"],
                [[p, r["reason"], f(r["travel_time_s"], 1), f(r["path_length_m"], 2),
                  f(r["min_clearance_m"], 3), f(r["min_obstacle_clearance_m"], 3)]
                 for p, r in rows.items()])
    L += ["", "![Fig. 9 analogue](fig9_traditional.png)", "",
          ("Fig. 9 analogue: traditional A* + traditional DWA (animation: "
          "`fig9_traditional.gif`)."), "", "![Fig. 10 analogue](fig10_improved.png)", "",
          ("Fig. 10 analogue: improved A* + improved DWA, (a)-(d) at a quarter, half, three "
          "quarters and the end of the run (animation: `fig10_improved.gif`)."), ""]
    return L


def _robustness_section(rob, sz) -> list[str]:
    L = ["## Robustness: obstacle speed 0.2-0.8 m/s and +50 %", "",
         (f"For each speed v in {list(sz.speeds)} m/s, {sz.robustness_per_speed} generated 20x20 "
         "scenarios with two obstacles at exactly v (crossing, head-on or weaving, meeting the "
         "planned path), and the same scenarios (maps, starts, goals, meeting points and times) "
         "with the obstacles at 1.5 v. Minimum clearance: robot disc to the obstacle discs "
         "(negative = overlap) over the run; the paper claims >= 0.3 m even at +50 %."), ""]
    rows = []
    for r in rob:
        rows.append([r["planner"], f(r["speed_mps"], 1), f"x{r['speed_factor']:g}",
                     r["episodes"], rate(r["success_rate"]), rate(r["collision_rate"]),
                     f(r["min_obstacle_clearance_m_min"], 3),
                     f(r["min_obstacle_clearance_m_p05"], 3),
                     f(r["min_obstacle_clearance_m_median"], 3),
                     rate(r["obstacle_clearance_ge_0_3m_rate"]),
                     f(r["min_clearance_m_median"], 3)])
    L += _table(["planner", "speed (m/s)", "factor", "episodes", "success", "collision",
                 "obstacle clearance min", "p05", "median", ">= 0.3 m",
                 "clearance to anything, median"], rows)
    L += ["", "![robustness](robustness.png)", ""]
    for p in sorted({r["planner"] for r in rob}):
        for fac in (1.0, 1.5):
            sel = [r for r in rob if r["planner"] == p and r["speed_factor"] == fac]
            mins = [r["min_obstacle_clearance_m_min"] for r in sel
                    if _ok(r["min_obstacle_clearance_m_min"])]
            share = [r["obstacle_clearance_ge_0_3m_rate"] for r in sel
                     if _ok(r["obstacle_clearance_ge_0_3m_rate"])]
            if mins:
                L.append(f"- {p}, x{fac:g}: smallest clearance to a moving obstacle "
                         f"{min(mins):.3f} m; episodes keeping >= {PAPER_SAFETY_MARGIN_M} m: "
                         f"{rate(sum(share) / len(share))} (mean over speeds).")
    return L + [""]


def _ablation_section(abl) -> list[str]:
    L = ["## Ablation: each improvement switched off in turn", "",
         ("A* (Table 1 queries that every configuration solves; change vs the full improved "
         "configuration):"), ""]
    rows = []
    for r in abl:
        if r["stage"] != "astar":
            continue
        rows.append([r["component"], f"`{r['config']}`", rate(r["solved_rate"]),
                     f(r["length_m_mean"], 2) + f" ({pct(r['length_m_vs_improved_pct'])})",
                     f(r["turns_mean"], 2) + f" ({pct(r['turns_vs_improved_pct'])})",
                     f(r["turn_angle_deg_mean"], 1)
                     + f" ({pct(r['turn_angle_deg_vs_improved_pct'])})",
                     f(r["expanded_cells_mean"], 1)
                     + f" ({pct(r['expanded_cells_vs_improved_pct'])})",
                     f(r["plan_time_ms_mean"], 3) + f" ({pct(r['plan_time_ms_vs_improved_pct'])})",
                     f(r["min_clearance_m_mean"], 3)])
    L += _table(["switched off", "config", "solved", "length (m)", "turns", "turn angle (deg)",
                 "expanded cells", "planning time (ms)", "min clearance (m)"], rows)
    L += ["", ("DWA (improved A* path; Table 2 scenarios; travel time and length over the "
          "episodes every variant finishes):"), ""]
    rows = []
    for r in abl:
        if r["stage"] != "dwa":
            continue
        rows.append([r["component"], f"`{r['config']}`", rate(r["success_rate"]),
                     rate(r["collision_rate"]), rate(r["stuck_rate"]),
                     f(r["travel_time_s_mean"], 1)
                     + f" ({pct(r['travel_time_s_vs_improved_pct'])})",
                     f(r["path_length_m_mean"], 2)
                     + f" ({pct(r['path_length_m_vs_improved_pct'])})",
                     f(r["min_obstacle_clearance_m_mean"], 3), f(r["heading_reversals_mean"], 1)])
    L += _table(["switched off", "config", "success", "collision", "stuck", "travel time (s)",
                 "path length (m)", "mean min clearance to obstacles (m)", "heading reversals"],
                rows)
    return L + [""]


def _differs_section(tables, extra, meta) -> list[str]:
    t1 = tables["table1.csv"]
    c = _find(t1, group="mean", algorithm="change_pct")
    abl = {r["component"]: r for r in tables["ablation.csv"] if r["stage"] == "astar"}
    dabl = {r["component"]: r for r in tables["ablation.csv"] if r["stage"] == "dwa"}
    dens = tables["table1_density.csv"]
    t2 = tables["table2.csv"]
    sz = meta["sizes"]
    L = ["## Where our reproduction differs from the paper and why", ""]
    L.append(f"- **Inputs.** The paper's maps and scenarios are not published; it reports one "
             f"map per group and one DWA scenario. We draw {sz.maps_per_group} seeded uniform "
             f"random maps at {sz.density:.0%} and many seeded scenarios and report means with "
             "spread, so a per-group number of ours is an average over maps, not the paper's "
             "single instance. The paper's traditional A* lengths of groups 1-3 (24.63, 40.04, "
             "55.11 m) are exactly the obstacle-free octile distances and groups 4-5 are 3 % and "
             "11 % above them; on our uniform random maps traditional A*, which may cut "
             "corners, stays within "
             + ", ".join(f"{100 * (r['traditional_over_octile'] - 1):.1f} %"
                         for r in dens if _ok(r["traditional_over_octile"]))
             + " of the octile distance at "
             + ", ".join(f"{r['density']:.0%}" for r in dens if _ok(r["traditional_over_octile"]))
             + " obstacles, so the paper's maps block the diagonal more than single random cells "
             "do (larger or clustered obstacles) and its baseline paths detour more: room that "
             "improved A* can win back and our maps do not offer.")
    lt = c.get("length_m_mean")
    if _ok(lt):
        parts = []
        for comp, lab in (("adaptive_weight", "without the adaptive weight"),
                          ("child_node_screening", "with corner cutting allowed again"),
                          ("kinematic_constraint", "without the kinematic constraint"),
                          ("smoothing", "without smoothing")):
            v = abl.get(comp, {}).get("length_m_vs_improved_pct")
            if _ok(v):
                parts.append(f"{lab} {pct(v)}")
        shorter = [r for r in dens if _ok(r["length_m_change_pct"])
                   and r["length_m_change_pct"] < 0]
        L.append(f"- **Path length.** Improved A* changes the path length by {pct(lt)} on "
                 f"average at {sz.density:.0%} (paper -2.0 %; pooled "
                 f"{pct(extra['pooled'].get('length_m'))}). Traditional A* is optimal on its "
                 "graph (8-connected with corner cutting), so improved A* can only be shorter "
                 "where smoothing's any-angle segments beat it; the weighted heuristic "
                 "(1 - ln P >= 1 makes the search greedy), the ban on corner cutting (diagonal "
                 "squeezes between two blocked cells, frequent on uniform random maps) and the "
                 "turning-radius constraint lengthen it. Ablation, length vs the full improved "
                 "planner: " + "; ".join(parts) + ". "
                 + ("Improved paths are shorter on average only at "
                    + ", ".join(f"{r['density']:.0%}" for r in shorter) + " obstacles."
                    if shorter else "Improved paths are not shorter on average at any density "
                    "we tried."))
    pt = c.get("plan_time_ms_mean")
    ec = c.get("expanded_cells_mean")
    es_ = c.get("expanded_mean")
    if _ok(pt):
        L.append(f"- **Planning time.** Ours is the wall time of a compiled numba kernel, "
                 f"fractions of a millisecond on a 50x50 map, against the paper's 1.7-3.6 s in "
                 f"MATLAB; only the relative change compares: {pct(pt)} vs the paper's -17.2 %. "
                 f"The improved search expands {more_less(ec)} distinct cells (paper 61.5 % "
                 f"fewer) and {more_less(es_)} search states (the kinematic constraint makes the "
                 "state (cell, incoming heading)), but each query also pays for the eq. 2 "
                 "obstacle count, a binary heap instead of the bucket queue (non-integer "
                 "weighted keys) and the smoothing pass with its segment-clearance checks; on a "
                 "50x50 map these fixed costs outweigh the smaller search, so the time "
                 + ("does not fall." if pt > 0 else "falls less than the search space."))
    tu, ta = c.get("turns_mean"), c.get("turn_angle_deg_mean")
    if _ok(tu):
        sm = abl.get("smoothing", {})
        L.append(f"- **Turns and turn angle.** {pct(tu)} turns and {pct(ta)} cumulative turn "
                 "angle on average (paper -49.4 % and -73.8 %). Without smoothing the improved "
                 f"planner makes {pct(sm.get('turns_vs_improved_pct'))} turns vs with it: "
                 "smoothing is what removes turns, and a smoothed segment must keep D = 0.8 "
                 "cell from every blocked cell centre, while traditional A* runs straight "
                 "diagonals through corner gaps that improved A* may not use. The paper's "
                 "turn-angle average is the change of its five-group total, not the mean of its "
                 "per-group changes (-75.6 %); we give both averages.")
    p2 = _find(t2, algorithm="change_pct_improved_vs_traditional", basis="paired_success")
    s2 = {a: _find(t2, algorithm=a, basis="paired_success") for a in
          ("traditional", "traditional_dwa_on_improved_astar", "improved")}
    L.append(f"- **Table 2.** The paper compares two DWAs on one scenario; we run "
             f"{s2['traditional'].get('episodes', 0)} and compare the means over the "
             f"{s2['traditional'].get('n_metrics', 0)} that all variants finish: travel time "
             f"{pct(p2.get('travel_time_s_mean'))} and path length "
             f"{pct(p2.get('path_length_m_mean'))} (paper -14.7 % and -21.1 %). Success rates: "
             f"traditional {rate(s2['traditional'].get('success_rate'))}, traditional DWA on the "
             f"improved path {rate(s2['traditional_dwa_on_improved_astar'].get('success_rate'))}, "
             f"improved {rate(s2['improved'].get('success_rate'))}. A comparison restricted to "
             "runs all variants finish hides the failures, which is why the rates are beside "
             "it. The paper's traditional DWA also follows the improved A* path (its Fig. 7); "
             "our `traditional` pipeline plans with traditional A*, but the traditional DWA "
             "heads for the final goal and never looks at the path, so only the reported path "
             "differs; the row `traditional dwa on improved astar` is the paper's exact setup. "
             "The paper's 67 \"path nodes\" (equal for both) fit the shared global path; we "
             "report global path cells, key nodes and trajectory points.")
    si = s2["improved"]
    if _ok(si.get("success_rate")) and si["success_rate"] < 0.5:
        fi = meta.get("figure", {})
        L.append(f"- **The simulated robot mostly does not arrive.** In this build the improved "
                 f"A* + DWA reaches the goal in {rate(si.get('success_rate'))} of the Table 2 "
                 f"episodes (collision {rate(si.get('collision_rate'))}, stuck "
                 f"{rate(si.get('stuck_rate'))}, timeout {rate(si.get('timeout_rate'))}); even "
                 "without moving obstacles the Figs. 9-10 map's run "
                 + ("reached" if fi.get("obstacle_free_success") else "did not reach")
                 + " the goal. The paper's 1 m cells leave a 0.3 m robot 0.2 m on each side "
                 "of a one-cell aisle, tight for a DWA at the paper's limits (20 deg/s, "
                 "50 deg/s^2); the episode rows say whether runs end stuck, in contact or out "
                 "of time. The DWA comparisons here "
                 "(Table 2, Table 1-2, robustness, DWA ablation) therefore describe failures "
                 "more than the paper's successful runs, and their paired metrics cover few or "
                 "no episodes. They are what this simulator measures, not a reproduction of the "
                 "paper's DWA numbers.")
    t12 = {r["planner"]: r for r in tables["table1_2.csv"]}
    missing = [p for p, r in t12.items() if r["status"] != "ok"]
    text = ("- **Table 1-2.** The paper's Table 1-2 is not in its text; we compare with the two "
            "relative claims it states (RRT-DWA ~24 % longer planning time, A*-APF path 4.5 % "
            "longer than improved).")
    if missing:
        text += (f" {', '.join(missing)}: "
                 f"{'; '.join(t12[p]['status'] for p in missing)} in this build, so those rows "
                 "are empty.")
    imp = t12.get("improved", {})
    for p, key, what, claim in (
            ("rrt-dwa", "plan_time_ms_vs_improved_pct", "planning time", "+24 %"),
            ("astar-apf", "path_length_paired_m_vs_improved_pct", "path length (paired)",
             "+4.7 %")):
        r = t12.get(p, {})
        if r.get("status") == "ok" and imp.get("status") == "ok":
            text += (f" {p}: {what} {pct(r.get(key))} vs improved (paper {claim}), success "
                     f"{rate(r.get('success_rate'))} vs {rate(imp.get('success_rate'))}.")
    ctl = t12.get("improved-no-moving-obstacles", {})
    if ctl.get("status") == "ok" and imp.get("status") == "ok":
        text += (f" Without the moving obstacles the improved pipeline reaches the goal in "
                 f"{rate(ctl.get('success_rate'))} of the same scenarios (collision "
                 f"{rate(ctl.get('collision_rate'))}, stuck {rate(ctl.get('stuck_rate'))}) "
                 f"against {rate(imp.get('success_rate'))} with them"
                 + (": most failures happen on the static 50x50 map itself, before the "
                    "moving obstacles matter." if _ok(ctl.get("success_rate"))
                    and ctl["success_rate"] < 0.5 else "."))
    L.append(text)
    rob = tables["robustness.csv"]
    for planner in ("improved",):
        sel15 = [r for r in rob if r["planner"] == planner and r["speed_factor"] == 1.5]
        mins = [r["min_obstacle_clearance_m_min"] for r in sel15
                if _ok(r["min_obstacle_clearance_m_min"])]
        share = [r["obstacle_clearance_ge_0_3m_rate"] for r in sel15
                 if _ok(r["obstacle_clearance_ge_0_3m_rate"])]
        cols = [r["collision_rate"] for r in sel15 if _ok(r["collision_rate"])]
        if not mins:
            continue
        holds = min(mins) >= PAPER_SAFETY_MARGIN_M
        L.append(f"- **Safety margin.** At +50 % obstacle speed the improved planner's smallest "
                 f"clearance to a moving obstacle over all our scenarios is {min(mins):.3f} m, "
                 f"{rate(sum(share) / len(share))} of its episodes keep >= 0.3 m and the "
                 f"collision rate per speed is up to {rate(max(cols) if cols else math.nan)}: "
                 f"the paper's '>= 0.3 m even at +50 %' "
                 + ("holds on our scenarios." if holds else
                    "does not hold on every one of our scenarios. The paper shows one scenario; "
                    "ours are many seeded encounters timed to meet the robot head-on or across "
                    "its path, at the paper's robot limits (1 m/s, 0.2 m/s^2, 20 deg/s, "
                    "50 deg/s^2), and the obstacles do not give way (their motion is fixed by "
                    "the scenario), so a robot that stops can still be reached."))
    none_, pred = dabl.get("none", {}), dabl.get("predict_obstacles", {})
    if none_ and pred:
        L.append(f"- **DWA improvements.** Without obstacle prediction the collision rate is "
                 f"{rate(pred.get('collision_rate'))} (with: {rate(none_.get('collision_rate'))});"
                 " heading to the final goal instead of the next key node: success "
                 f"{rate(dabl.get('heading_to_key_node', {}).get('success_rate'))} (with: "
                 f"{rate(none_.get('success_rate'))}); without the density-scaled alpha: success "
                 f"{rate(dabl.get('density_scaled_alpha', {}).get('success_rate'))}. The paper "
                 "gives no formula for the density factor; ours is "
                 "`alpha * exp(density_factor * (density_reference - rho))`.")
    L.append("- **Compute time.** The simulator runs a batch of episodes in one compiled JAX "
             "call on the CPU; an episode's compute time is its planning time plus its share of "
             "the batch's wall time in a second, already compiled run, not comparable with the "
             "paper's per-run MATLAB timings.")
    L.append("")
    return L
