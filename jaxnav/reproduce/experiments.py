"""The paper's experiments (section IV) on seeded inputs: one function per table or figure.

Each ``run_*`` function computes; each ``*_rows`` function turns its result into CSV rows (plain
dicts, the same keys on every row of a table). Nothing here writes files or draws: see
:mod:`jaxnav.reproduce.figures` and :mod:`jaxnav.reproduce.report`.

Wall-clock columns end in ``_ms`` and start with ``plan_time`` or ``compute_time``
(:data:`TIMING_COLUMN_MARKERS`); everything else is a deterministic function of the seed.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from jaxnav.astar import AStarConfig, plan
from jaxnav.reproduce import stats
from jaxnav.reproduce.astar50 import paired_runs, paper_map
from jaxnav.reproduce.paper import (
    PAPER_CHANGES,
    PAPER_TABLE1,
    PAPER_TABLE1_2,
    PAPER_TABLE1_2_CHANGES,
    PAPER_TABLE2,
    groups_0based,
    table1_changes,
)

#: Substrings that mark wall-clock columns (dropped when comparing two runs of one seed).
TIMING_COLUMN_MARKERS = ("plan_time", "compute_time")

#: |omega| (rad/s) above which a turn counts for the oscillation measure: about 1/7 of the
#: paper's omega_max (20 deg/s = 0.349 rad/s), above the DWA's angular sampling step.
OMEGA_REVERSAL_THRESHOLD = 0.05

Log = Callable[[str], None]


def _quiet(msg: str) -> None:
    pass


# ==================================================================================== sizes
@dataclass(frozen=True)
class ReproduceSizes:
    """How much of everything to run. :meth:`full` and :meth:`quick` are the two presets.

    Attributes:
        maps_per_group: Table 1 maps (each serves all five groups).
        density: obstacle fraction of the 50x50 maps (Table 1 and Table 1-2). 0.2: the low end
            of the 20-30 % the paper's Figs. 5-6 suggest, because its own traditional A* lengths
            equal the obstacle-free octile distance in groups 1-3 (sparse maps).
        sensitivity_densities: Table 1's traditional-vs-improved changes are also measured at
            these densities (``maps_per_group`` maps each).
        keep_radius: cells within this Chebyshev distance of a group's start/goal are kept free.
        plan_reps: each A* query is timed this many times, fastest kept.
        dwa_scenarios: Table 2 scenarios (20x20) and the DWA ablation's.
        comparison_scenarios: Table 1-2 scenarios (50x50, group 3).
        robustness_per_speed: scenarios per obstacle speed (each also at +50 %).
        speeds: obstacle speeds (m/s) of the robustness study.
        gif_frames: frames per GIF (Figs. 9-10).
        bootstrap: resamples for the confidence intervals of relative changes.
        timing_rerun: simulate every batch twice and report the second (compiled) run's times.
        navigation_scenarios: generated 24 x 24 m warehouse scenarios on which the four
            planners are compared and verified (:mod:`jaxnav.reproduce.navigation`).
    """

    maps_per_group: int = 100
    density: float = 0.2
    sensitivity_densities: tuple = (0.1, 0.15, 0.2, 0.25, 0.3)
    keep_radius: int = 1
    plan_reps: int = 3
    dwa_scenarios: int = 50
    comparison_scenarios: int = 50
    robustness_per_speed: int = 20
    speeds: tuple = (0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8)
    gif_frames: int = 120
    bootstrap: int = 1000
    timing_rerun: bool = True
    navigation_scenarios: int = 200

    @classmethod
    def full(cls, **overrides) -> ReproduceSizes:
        return cls(**overrides)

    @classmethod
    def quick(cls, **overrides) -> ReproduceSizes:
        values = {"maps_per_group": 5, "dwa_scenarios": 8, "comparison_scenarios": 4,
                  "robustness_per_speed": 3, "speeds": (0.2, 0.5, 0.8), "gif_frames": 40,
                  "bootstrap": 200, "navigation_scenarios": 12}
        values.update(overrides)
        return cls(**values)


@dataclass(frozen=True)
class Seeds:
    """The seeds every input is drawn from, all derived from the one ``seed`` of a run."""

    seed: int

    @property
    def table1_maps(self) -> int:  # map i = uniform(50, 50, density, table1_maps * 1000 + i)
        return self.seed

    @property
    def table2(self) -> int:  # generate_scenarios("uniform", n, table2)
        return 10_000 + self.seed

    @property
    def robustness(self) -> int:  # generate_scenarios("uniform", n, robustness, speed=(v, v))
        return 20_000 + self.seed

    @property
    def figure(self) -> int:  # Figs. 9-10 map candidates: uniform(20, 20, 0.2, figure * 100 + k)
        return 30_000 + self.seed

    @property
    def navigation(self) -> int:  # generate_scenarios("warehouse", n, navigation)
        return 7 + self.seed

    @property
    def table1_2_obstacles(self) -> int:  # SeedSequence(table1_2_obstacles, spawn_key=(i,))
        return 40_000 + self.seed

    @property
    def bootstrap(self) -> int:
        return 50_000 + self.seed

    def as_dict(self) -> dict:
        return {k: getattr(self, k) for k in ("seed", "table1_maps", "table2", "robustness",
                                              "figure", "table1_2_obstacles", "bootstrap")}


# ==================================================================================== Table 1
#: Ablation of the A* improvements: each switched off in turn from the improved configuration.
ASTAR_ABLATION = (
    ("none", "AStarConfig.improved()", {}),
    ("adaptive_weight", 'AStarConfig.improved(adaptive_weight="off")', {"adaptive_weight": "off"}),
    ("child_node_screening", "AStarConfig.improved(corner_cutting=True)",
     {"corner_cutting": True}),
    ("kinematic_constraint", "AStarConfig.improved(kinematic=False)", {"kinematic": False}),
    ("smoothing", "AStarConfig.improved(smoothing=False)", {"smoothing": False}),
)

#: (CSV name, PlanResult attribute, scale) of the Table 1 metrics.
ASTAR_METRICS = (("plan_time_ms", "plan_time_s", 1e3), ("length_m", "length", 1.0),
                 ("turns", "turns", 1.0), ("turn_angle_deg", "turn_angle_deg", 1.0),
                 ("expanded", "expanded", 1.0), ("expanded_cells", "expanded_cells", 1.0),
                 ("min_clearance_m", "min_clearance", 1.0))
#: Our metric -> the paper's Table 1 field / claimed-average key.
_PAPER_T1 = {"plan_time_ms": "plan_time_s", "length_m": "length", "turns": "turns",
             "turn_angle_deg": "turn_angle_deg", "expanded_cells": "expanded_cells"}


def astar_configs() -> dict[str, AStarConfig]:
    """Traditional, improved and the improved-less-one ablation configurations, by name."""
    out = {"traditional": AStarConfig.traditional()}
    for component, _, change in ASTAR_ABLATION:
        out["improved" if component == "none" else f"improved-{component}"] = \
            AStarConfig.improved(**change)
    return out


def run_astar(sizes: ReproduceSizes, seeds: Seeds, log: Log = _quiet) -> list:
    """Table 1 and the A* ablation: every configuration on every (map, group) query."""
    def progress(i, n):
        if i == n or i % max(1, n // 5) == 0:
            log(f"table 1: map {i}/{n} planned ({len(astar_configs())} configurations, "
                f"fastest of {sizes.plan_reps})")
    return paired_runs(astar_configs(), sizes.maps_per_group, sizes.density, seeds.table1_maps,
                       reps=sizes.plan_reps, keep_radius=sizes.keep_radius, progress=progress)


def _metric(res, attr, scale):
    return float(getattr(res, attr)) * scale


def _fmt_cell(c) -> str:
    return f"{c[0]},{c[1]}"


def table1_rows(queries, sizes: ReproduceSizes, seeds: Seeds) -> list[dict]:
    """Per group (1-5, then ``mean``): traditional, improved and ``change_pct`` rows.

    Means over the queries both planners solve; spread: sample std and the 95 % t interval's
    half-width; change rows: change of the means (%), its 95 % bootstrap half-width, and the
    paper's change (recomputed from its Table 1; for the ``mean`` group, its claimed averages).
    The ``mean`` group's traditional/improved rows pool all queries; its change row is the mean
    of the five per-group changes, as the paper averages.
    """
    rng = np.random.default_rng(seeds.bootstrap)
    paper_ch = table1_changes()
    groups = groups_0based()
    rows = []
    per_group = {}
    for k, (s, g) in enumerate(groups, start=1):
        qs = [q for q in queries if q.group == k]
        both = [q for q in qs if q.all_found(("traditional", "improved"))]
        per_group[k] = both
        rows += _t1_group_rows(str(k), _fmt_cell(s), _fmt_cell(g), len(qs), both, rng, sizes,
                               paper=PAPER_TABLE1[k], paper_change=paper_ch[k])
    allq = [q for k in per_group for q in per_group[k]]
    rows += _t1_group_rows("mean", "", "", len(queries), allq, rng, sizes, paper=None,
                           paper_change={_PAPER_T1[m]: PAPER_CHANGES[_PAPER_T1[m]]
                                         for m in _PAPER_T1},
                           groups=[per_group[k] for k in per_group])
    return rows


def _t1_group_rows(group, start, goal, attempted, both, rng, sizes, *, paper, paper_change,
                   groups=None):
    base = {"group": group, "start": start, "goal": goal, "queries": attempted,
            "solved_by_both": len(both)}
    out = []
    for algo in ("traditional", "improved"):
        row = {**base, "algorithm": algo}
        for name, attr, scale in ASTAR_METRICS:
            d = stats.describe([_metric(q.results[algo], attr, scale) for q in both])
            row.update({f"{name}_mean": d["mean"], f"{name}_std": d["std"],
                        f"{name}_ci95": d["ci95"]})
        for name, key in _PAPER_T1.items():
            row[f"paper_{name}"] = _paper_t1_value(paper, algo, key)
        out.append(row)
    row = {**base, "algorithm": "change_pct"}
    group_sets = groups if groups is not None else [both]
    for name, attr, scale in ASTAR_METRICS:
        old = [[_metric(q.results["traditional"], attr, scale) for q in gq] for gq in group_sets]
        new = [[_metric(q.results["improved"], attr, scale) for q in gq] for gq in group_sets]
        row[f"{name}_mean"] = stats.mean_group_change(old, new)
        row[f"{name}_std"] = math.nan
        row[f"{name}_ci95"] = stats.bootstrap_change_ci(old, new, rng, sizes.bootstrap)
    for name, key in _PAPER_T1.items():
        v = paper_change.get(key, math.nan)
        row[f"paper_{name}"] = v
    out.append(row)
    return out


def _paper_t1_value(paper, algo, key):
    if paper is None or key == "expanded_cells":
        return math.nan
    idx = ("plan_time_s", "length", "turns", "turn_angle_deg").index(key)
    v = float(paper[algo][idx])
    return v * 1e3 if key == "plan_time_s" else v  # in ms beside our ms


def pooled_changes(queries) -> dict:
    """Change (%) of the pooled means over all queries both solve (the other way to average)."""
    both = [q for q in queries if q.all_found(("traditional", "improved"))]
    out = {}
    for name, attr, scale in ASTAR_METRICS:
        t = [_metric(q.results["traditional"], attr, scale) for q in both]
        i = [_metric(q.results["improved"], attr, scale) for q in both]
        out[name] = stats.pct_change(float(np.mean(i)), float(np.mean(t))) if both else math.nan
    return out


def win_rates(queries) -> dict:
    """Fraction of queries (both solved) where improved is strictly lower / higher than
    traditional, per metric."""
    both = [q for q in queries if q.all_found(("traditional", "improved"))]
    out = {}
    for name, attr, scale in ASTAR_METRICS:
        t = np.array([_metric(q.results["traditional"], attr, scale) for q in both])
        i = np.array([_metric(q.results["improved"], attr, scale) for q in both])
        out[name] = {"lower": float(np.mean(i < t - 1e-9)) if both else math.nan,
                     "higher": float(np.mean(i > t + 1e-9)) if both else math.nan}
    return out


def astar_ablation_rows(queries) -> list[dict]:
    """A* rows of ``ablation.csv``: queries every configuration solves."""
    names = list(astar_configs())
    common = [q for q in queries if q.all_found(names)]
    ref = {m: float(np.mean([_metric(q.results["improved"], a, s) for q in common]))
           if common else math.nan for m, a, s in ASTAR_METRICS}
    trad = {m: float(np.mean([_metric(q.results["traditional"], a, s) for q in common]))
            if common else math.nan for m, a, s in ASTAR_METRICS}
    rows = []
    entries = [(c, d, "improved" if c == "none" else f"improved-{c}") for c, d, _ in
               ASTAR_ABLATION] + [("all", "AStarConfig.traditional()", "traditional")]
    for component, desc, name in entries:
        row = {"stage": "astar", "component": component, "config": desc,
               "episodes_or_queries": len(common),
               "solved_rate": stats.rate(q.results[name].found for q in queries)}
        for m, a, s in ASTAR_METRICS:
            v = float(np.mean([_metric(q.results[name], a, s) for q in common])) if common \
                else math.nan
            row[f"{m}_mean"] = v
            row[f"{m}_vs_improved_pct"] = stats.pct_change(v, ref[m])
            row[f"{m}_vs_traditional_pct"] = stats.pct_change(v, trad[m])
        rows.append(row)
    return rows


def octile_m(start, goal, resolution: float = 1.0) -> float:
    """Length of the shortest obstacle-free 8-connected path between two cells (m)."""
    dx, dy = abs(goal[0] - start[0]), abs(goal[1] - start[1])
    return (max(dx, dy) - min(dx, dy) + math.sqrt(2.0) * min(dx, dy)) * resolution


def density_rows(sizes: ReproduceSizes, seeds: Seeds, main_queries, log: Log = _quiet
                 ) -> list[dict]:
    """Table 1's averaged changes at every density of ``sizes.sensitivity_densities`` (the main
    density reuses ``main_queries``), with how obstructed the maps are: the traditional length
    over the obstacle-free octile distance (the paper's Table 1: 1.00, 1.00, 1.00, 1.03, 1.11)."""
    cfgs = {n: c for n, c in astar_configs().items() if n in ("traditional", "improved")}
    rows = []
    for d in sizes.sensitivity_densities:
        if math.isclose(d, sizes.density):
            qs = main_queries
        else:
            qs = paired_runs(cfgs, sizes.maps_per_group, d, seeds.table1_maps,
                             reps=sizes.plan_reps, keep_radius=sizes.keep_radius)
        both = [q for q in qs if q.all_found(("traditional", "improved"))]
        row = {"density": d, "queries": len(qs), "solved_by_both": len(both),
               "traditional_over_octile": float(np.mean(
                   [q.results["traditional"].length / octile_m(q.start, q.goal) for q in both]))
               if both else math.nan}
        pooled = pooled_changes(qs)
        for name, attr, scale in ASTAR_METRICS:
            old = [[_metric(q.results["traditional"], attr, scale) for q in both if q.group == g]
                   for g in range(1, 6)]
            new = [[_metric(q.results["improved"], attr, scale) for q in both if q.group == g]
                   for g in range(1, 6)]
            row[f"{name}_change_pct"] = stats.mean_group_change(old, new)
            row[f"{name}_pooled_change_pct"] = pooled[name]
        rows.append(row)
    log(f"table 1: density sensitivity at {list(sizes.sensitivity_densities)} done")
    return rows


def figure_queries(queries) -> dict[int, object]:
    """Per group, the first map where both planners succeed (for the Fig. 5-6 style plots)."""
    out = {}
    for q in queries:
        if q.group not in out and q.all_found(("traditional", "improved")):
            out[q.group] = q
    return out


def replan_with_search_space(query, sizes: ReproduceSizes, seeds: Seeds) -> dict:
    """Traditional and improved plans of one query with ``expanded_mask`` (paper Fig. 6)."""
    grid = paper_map(query.map_index, sizes.density, seeds.table1_maps, sizes.keep_radius)
    cfgs = astar_configs()
    return {"grid": grid, "start": query.start, "goal": query.goal,
            "results": {n: plan(grid, query.start, query.goal, cfgs[n], record_expanded=True)
                        for n in ("traditional", "improved")}}


# ==================================================================================== episodes
def heading_reversals(omega, threshold: float = OMEGA_REVERSAL_THRESHOLD) -> int:
    """Oscillation: sign changes of omega between consecutive control steps with
    ``|omega| > threshold`` (steps below the threshold are skipped, not counted as a sign)."""
    w = np.asarray(omega, float)
    s = np.sign(w[np.abs(w) > threshold])
    return int(np.count_nonzero(s[1:] != s[:-1])) if s.size > 1 else 0


def _nan(v):
    return math.nan if v is None else float(v)


def episode_row(r: dict) -> dict:
    """The numbers we keep of one :func:`jaxnav.simulate` result (trajectory dropped)."""
    tr = np.asarray(r.get("trajectory") or np.zeros((0, 6)), float).reshape(-1, 6)
    return {
        "scenario": r["scenario"], "planner": r["planner"], "reason": r["reason"],
        "success": bool(r["success"]), "collision": bool(r["collision"]),
        "stuck": bool(r.get("stuck", False)), "timeout": r["reason"] == "timeout",
        "no_path": r["reason"] == "no_path",
        "travel_time_s": float(r["travel_time"]), "path_length_m": float(r["path_length"]),
        "min_clearance_m": _nan(r["min_clearance"]),
        "min_obstacle_clearance_m": _nan(r.get("min_obstacle_clearance")),
        "global_path_nodes": len(r.get("global_path") or ()),
        "key_nodes": len(r.get("key_nodes") or ()),
        "trajectory_points": len(tr) if len(tr) else int(r["steps"]) + 1,
        "heading_reversals": heading_reversals(tr[:, 5]) if len(tr) else 0,
        "heading_change_deg": math.degrees(float(r.get("cumulative_abs_dheading") or 0.0)),
        "plan_time_ms": 1e3 * float(r.get("plan_time_s") or 0.0),
        "compute_time_ms": 1e3 * float(r["compute_time_s"]),
    }


_CHECKED = ("success", "collision", "reason", "travel_time_s", "path_length_m",
            "min_clearance_m")


@dataclass
class SimRun:
    """Episode rows of one ``simulate`` call, and the full results of the ones asked for."""

    rows: list[dict]
    kept: dict[int, dict]
    mismatches: int = 0  # episodes whose outcome differed between the two timing runs
    error: str | None = None


def run_sim(scenarios: Sequence, planner: str, *, config=None, keep: Sequence[int] = (),
            timing_rerun: bool = True, log: Log = _quiet, label: str = "") -> SimRun:
    """``simulate`` the scenarios; with ``timing_rerun`` twice, reporting the second run's wall
    times (the first compiles) and counting episodes whose outcome differs between the two."""
    from jaxnav.sim import simulate
    first = simulate(list(scenarios), planner=planner, config=config)
    rows = [episode_row(r) for r in first]
    kept = {i: first[i] for i in keep}
    del first
    mismatches = 0
    if timing_rerun:
        second = simulate(list(scenarios), planner=planner, config=config,
                          keep_trajectory=True)
        for row, r in zip(rows, second):
            again = episode_row(r)
            if any(not _same(row[k], again[k]) for k in _CHECKED):
                mismatches += 1
            row["plan_time_ms"] = again["plan_time_ms"]
            row["compute_time_ms"] = again["compute_time_ms"]
        del second
    ok = sum(r["success"] for r in rows)
    log(f"{label or planner}: {len(rows)} episodes simulated, {ok} reached the goal")
    return SimRun(rows, kept, mismatches)


def _same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return (math.isnan(a) and math.isnan(b)) or a == b
    return a == b


def planner_available(name: str) -> str | None:
    """None when ``name`` is a registered simulate planner, else why not."""
    from jaxnav.errors import JaxnavError
    from jaxnav.sim import get_pipeline
    try:
        get_pipeline(name)
    except JaxnavError as e:
        return f"not available ({getattr(e, 'problem', None) or e})"
    except Exception as e:  # noqa: BLE001 - a baseline that fails to import is reported
        return f"not available ({type(e).__name__}: {e})"
    return None


# ==================================================================================== scenarios
def route_of(start_xy, key_nodes, goal_xy) -> np.ndarray:
    """Start, key nodes and goal as one polyline ``(P, 2)`` metres, repeated points dropped."""
    pts = [np.asarray(start_xy, float)]
    for k in list(np.asarray(key_nodes, float).reshape(-1, 2)) + [np.asarray(goal_xy, float)]:
        if np.hypot(*(k - pts[-1])) > 1e-9:
            pts.append(k)
    return np.array(pts)


def point_on_route(route, s: float):
    """Point, unit tangent and the length of the segment left beyond arc length ``s``."""
    seg = np.diff(route, axis=0)
    lens = np.hypot(seg[:, 0], seg[:, 1])
    cum = np.concatenate([[0.0], np.cumsum(lens)])
    j = int(np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(lens) - 1))
    u = (s - cum[j]) / max(lens[j], 1e-12)
    return route[j] + u * seg[j], seg[j] / max(lens[j], 1e-12), float(cum[j + 1] - s)


def arrival_time(s: float, speed: float, a_max: float = 0.2) -> float:
    """Time (s) to cover ``s`` m from rest: accelerate at ``a_max`` to ``speed``, then cruise."""
    ramp = speed / a_max
    if s <= 0.5 * speed * ramp:
        return math.sqrt(2 * s / a_max)
    return ramp + (s - 0.5 * speed * ramp) / speed


def meeting_obstacle(route, fraction: float, motion: str, speed: float, t_meet: float, *,
                     radius: float = 0.3, side: float = 1.0, visible_s: float = 6.0):
    """A linear obstacle that is at the route point at ``fraction`` of its length at ``t_meet``.

    ``crossing``: perpendicular to the route there (from the ``side`` of the left normal);
    ``head_on``: along the route towards the robot, appearing no farther ahead than the straight
    stretch beyond the meeting point. It appears ``visible_s`` (head-on: at most that) before
    the meeting (or at t = 0), i.e. after the global plan was made.
    """
    from jaxnav.sim import ObstacleSpec
    length = float(np.hypot(*np.diff(route, axis=0).T).sum())
    point, tangent, ahead = point_on_route(route, fraction * length)
    if motion == "crossing":
        direction = -np.array([-tangent[1], tangent[0]]) * side
        visible = visible_s
    elif motion == "head_on":
        direction = -tangent
        visible = float(np.clip(ahead / speed, 2.0, visible_s))
    else:
        raise ValueError(f"unknown motion {motion!r}")
    v = direction * speed
    p0 = point - v * t_meet
    return ObstacleSpec(kind="linear", position=(float(p0[0]), float(p0[1])),
                        velocity=(float(v[0]), float(v[1])), radius=float(radius),
                        appear_at=max(0.0, round(t_meet - visible, 1)))


def _improved_plan(grid, s_cell, g_cell):
    from jaxnav.pipelines.planning import improved_safety_distance
    from jaxnav.sim.scenario import DEFAULT_ROBOT_RADIUS
    cfg = AStarConfig.improved(safety_distance=improved_safety_distance(grid,
                                                                        DEFAULT_ROBOT_RADIUS))
    return plan(grid, s_cell, g_cell, cfg)


#: Time limits are this many times the scenario generator's (15 s + twice the route at 0.65 m/s):
#: the paper's own Table 2 runs average 0.23-0.25 m/s (105-124 s for 24-30 m), which the
#: generator's limit (~0.26 m/s on a 20 m route) would cut off; 2.5x allows ~0.1 m/s.
TIME_LIMIT_FACTOR = 2.5


def _time_limit(length: float, nominal: float = 0.65) -> float:
    # the scenario generator's rule, times TIME_LIMIT_FACTOR
    return float(math.ceil(TIME_LIMIT_FACTOR * (15.0 + 2.0 * length / nominal)))


def _longer(scenario):
    """``scenario`` with its (generated) time limit times :data:`TIME_LIMIT_FACTOR`."""
    return scenario.with_(time_limit=float(math.ceil(TIME_LIMIT_FACTOR * scenario.time_limit)))


def table1_2_scenarios(sizes: ReproduceSizes, seeds: Seeds, log: Log = _quiet) -> list:
    """Group 3 ((26,2) -> (48,48), 1-based) on the Table 1 maps, with two moving obstacles each.

    For map ``i`` (skipped when improved A* finds no path): obstacles drawn from
    ``SeedSequence(seeds.table1_2_obstacles, spawn_key=(i,))``: motion crossing or head-on,
    speed U(0.2, 0.8) m/s, radius U(0.25, 0.4) m, meeting the improved A* route at U(20, 50) %
    and U(55, 85) % of its length when a robot at a nominal 0.6 m/s (from rest at 0.2 m/s^2)
    would get there.
    """
    from jaxnav.sim import Scenario
    (s_cell, g_cell) = groups_0based()[2]
    out = []
    i = 0
    while len(out) < sizes.comparison_scenarios and i < 20 * sizes.comparison_scenarios + 20:
        grid = paper_map(i, sizes.density, seeds.table1_maps, sizes.keep_radius)
        res = _improved_plan(grid, s_cell, g_cell)
        if res.found:
            rng = np.random.default_rng(np.random.SeedSequence(seeds.table1_2_obstacles,
                                                               spawn_key=(i,)))
            start_xy, goal_xy = grid.cell_to_world(s_cell), grid.cell_to_world(g_cell)
            route = route_of(start_xy, res.key_nodes, goal_xy)
            length = float(np.hypot(*np.diff(route, axis=0).T).sum())
            obstacles = []
            for lo, hi in ((0.2, 0.5), (0.55, 0.85)):
                f = float(rng.uniform(lo, hi))
                motion = ("crossing", "head_on")[int(rng.integers(2))]
                speed = float(rng.uniform(0.2, 0.8))
                radius = round(float(rng.uniform(0.25, 0.4)), 3)
                side = 1.0 if rng.random() < 0.5 else -1.0
                obstacles.append(meeting_obstacle(route, f, motion, speed,
                                                  arrival_time(f * length, 0.6), radius=radius,
                                                  side=side))
            d = route[1] - route[0]
            out.append(Scenario(grid=grid, start=(float(start_xy[0]), float(start_xy[1]),
                                                  float(math.atan2(d[1], d[0]))),
                                goal=(float(goal_xy[0]), float(goal_xy[1])),
                                obstacles=tuple(obstacles), time_limit=_time_limit(length),
                                name=f"group3-map{i:03d}"))
        i += 1
    log(f"table 1-2: {len(out)} group-3 scenarios on the first {i} Table 1 maps")
    return out


def overlaps_start(scenario) -> bool:
    """Whether a dynamic obstacle appears overlapping the robot's start disc (a degenerate
    scenario: the robot is hit before it can move)."""
    x, y = scenario.start[:2]
    r = scenario.robot_radius
    for o in scenario.obstacles:
        p = o.position_at(o.appear_at)
        if math.hypot(p[0] - x, p[1] - y) < o.radius + r:
            return True
    return False


def _valid_prefix(make, count: int) -> tuple[list[int], int]:
    """Indices of the first ``count`` scenarios that ``make(n)`` (the first ``n`` generated, a
    prefix-stable family) yields without :func:`overlaps_start` in any of its variants, and
    how many were skipped. ``make(n)`` returns a list of variant lists."""
    n = count + max(2, count // 5)
    while True:
        variants = make(n)
        ok = [i for i in range(n) if not any(overlaps_start(v[i]) for v in variants)]
        if len(ok) >= count or n > 4 * count + 20:
            keep = ok[:count]
            return keep, (keep[-1] + 1 - len(keep)) if keep else n
        n *= 2


def table2_scenarios(sizes: ReproduceSizes, seeds: Seeds) -> tuple[list, int]:
    """20x20 maps (1 m cells, 20 % obstacles) with 1-4 moving obstacles that meet the planned
    path after planning: :func:`jaxnav.sim.generate_scenarios` with its defaults, less any
    whose obstacle appears on the robot's start (returned: the scenarios, how many skipped)."""
    from jaxnav.sim import generate_scenarios
    cache = {}

    def make(n):
        cache[n] = generate_scenarios("uniform", n, seeds.table2)
        return [cache[n]]
    keep, skipped = _valid_prefix(make, sizes.dwa_scenarios)
    scns = cache[max(cache)]
    return [_longer(scns[i].with_(name=f"t2-{i:03d}")) for i in keep], skipped


def robustness_scenarios(sizes: ReproduceSizes, seeds: Seeds
                         ) -> tuple[list[tuple[float, float, object]], int]:
    """``(speed, factor, scenario)``: for every speed v, ``robustness_per_speed`` generated
    scenarios with two obstacles at exactly v m/s, and the same scenarios (same maps, starts,
    goals, meeting points and times, motions, radii) with the obstacles at 1.5 v; scenarios
    where an obstacle appears on the robot's start at either speed are skipped (returned: the
    triples, how many skipped in all)."""
    from jaxnav.sim import generate_scenarios
    out, skipped_all = [], 0
    for v in sizes.speeds:
        cache = {}

        def make(n, v=v, cache=cache):
            cache[n] = [generate_scenarios("uniform", n, seeds.robustness,
                                           speed=(round(v * f, 6), round(v * f, 6)),
                                           n_obstacles=(2, 2)) for f in (1.0, 1.5)]
            return cache[n]
        keep, skipped = _valid_prefix(make, sizes.robustness_per_speed)
        skipped_all += skipped
        variants = cache[max(cache)]
        for factor, scns in zip((1.0, 1.5), variants):
            out += [(float(v), factor,
                     _longer(scns[i].with_(name=f"rob-v{v:.2f}-x{factor:g}-{i:03d}")))
                    for i in keep]
    return out, skipped_all


def figure_candidates(seeds: Seeds, count: int = 8):
    """Obstacle-free 20x20 scenarios (1 m cells, 20 % obstacles), start (1,1) -> goal (18,18),
    each with its improved A* route of at least 20 m; the Figs. 9-10 map is chosen among them."""
    from jaxnav.maps import uniform
    from jaxnav.sim import Scenario
    keep = [(x, y) for cx, cy in ((1, 1), (18, 18)) for x in range(cx - 1, cx + 2)
            for y in range(cy - 1, cy + 2)]
    out = []
    k = 0
    while len(out) < count and k < 200:
        grid = uniform(20, 20, 0.2, seeds.figure * 100 + k, keep_free=keep)
        res = _improved_plan(grid, (1, 1), (18, 18))
        if res.found and res.length >= 20.0:
            s_xy, g_xy = grid.cell_to_world((1, 1)), grid.cell_to_world((18, 18))
            route = route_of(s_xy, res.key_nodes, g_xy)
            d = route[1] - route[0]
            out.append((Scenario(grid=grid, start=(float(s_xy[0]), float(s_xy[1]),
                                                   float(math.atan2(d[1], d[0]))),
                                 goal=(float(g_xy[0]), float(g_xy[1])), obstacles=(),
                                 time_limit=_time_limit(res.length), name=f"fig-map{k}"),
                        route))
        k += 1
    return out


def figure_scenario(seeds: Seeds, log: Log = _quiet):
    """The Figs. 9-10 scenario: the first candidate map the improved planner crosses without
    obstacles; then one obstacle crossing the route at 35 % of its length at 0.3 m/s and one
    head-on at 70 % at 0.5 m/s (paper Fig. 10), timed from that obstacle-free run so that they
    meet the robot there.

    Returns ``(scenario, info)``.
    """
    from jaxnav.sim import simulate
    cands = figure_candidates(seeds)
    free = simulate([c[0] for c in cands], planner="improved")
    pick = next((j for j, r in enumerate(free) if r["success"]), 0)
    scn, route = cands[pick]
    tr = np.asarray(free[pick]["trajectory"], float)
    length = float(np.hypot(*np.diff(route, axis=0).T).sum())
    obstacles, meets = [], []
    for (motion, speed), frac, side in ((("crossing", 0.3), 0.35, 1.0),
                                        (("head_on", 0.5), 0.70, 1.0)):
        point, _, _ = point_on_route(route, frac * length)
        if free[pick]["success"]:
            t_meet = float(tr[np.argmin(np.hypot(tr[:, 1] - point[0], tr[:, 2] - point[1])), 0])
        else:
            t_meet = arrival_time(frac * length, 0.6)
        meets.append(t_meet)
        obstacles.append(meeting_obstacle(route, frac, motion, speed, t_meet, radius=0.3,
                                          side=side))
    info = {"map": scn.name, "obstacle_free_success": bool(free[pick]["success"]),
            "obstacle_free_travel_time_s": float(free[pick]["travel_time"]),
            "meeting_times_s": meets, "route_length_m": length}
    outcome = "reached the goal" if info["obstacle_free_success"] else "failed"
    log(f"figs 9-10: {scn.name}, obstacle-free run {outcome}"
        f" in {info['obstacle_free_travel_time_s']:.1f} s; obstacles meet it at "
        f"{meets[0]:.1f} s and {meets[1]:.1f} s")
    return dataclasses.replace(scn, obstacles=tuple(obstacles), name="fig9-10"), info


# ==================================================================================== Table 2
#: (CSV name, episode-row key) of the continuous episode metrics.
EPISODE_METRICS = ("travel_time_s", "path_length_m", "global_path_nodes", "key_nodes",
                   "trajectory_points", "min_clearance_m", "min_obstacle_clearance_m",
                   "heading_reversals", "heading_change_deg", "plan_time_ms", "compute_time_ms")
RATES = ("success", "collision", "timeout", "stuck", "no_path")

#: Table 2 rows: (algorithm, what it is).
TABLE2_ALGORITHMS = (
    ("traditional", 'simulate(planner="traditional"): traditional A* + traditional DWA'),
    ("traditional_dwa_on_improved_astar",
     ('simulate(planner="improved", config=DWAConfig.traditional()): the paper\'s Table 2 setup '
     "(both DWAs track the improved A* path)")),
    ("improved", 'simulate(planner="improved"): improved A* + improved DWA'),
)


def _episode_stats(rows, subset=None) -> dict:
    """Rates over all ``rows``; metric means/spread over ``subset`` (indices) of them."""
    out = {"episodes": len(rows)}
    for r in RATES:
        out[f"{r}_rate"] = stats.rate(x[r] for x in rows)
    sub = rows if subset is None else [rows[i] for i in subset]
    out["n_metrics"] = len(sub)
    for m in EPISODE_METRICS:
        d = stats.describe([x[m] for x in sub])
        out[f"{m}_mean"], out[f"{m}_std"], out[f"{m}_ci95"] = d["mean"], d["std"], d["ci95"]
    return out


def table2_rows(runs: dict[str, list[dict]], sizes: ReproduceSizes, seeds: Seeds) -> list[dict]:
    """Rows per algorithm (rates over all episodes; metrics over the episodes every algorithm
    finishes at the goal, ``paired``), then ``all_episodes`` rows (metrics over every episode
    whatever its outcome), then the improved-vs-traditional ``change_pct`` rows."""
    rng = np.random.default_rng(seeds.bootstrap + 2)
    names = [a for a, _ in TABLE2_ALGORITHMS]
    n = len(runs[names[0]])
    paired = [i for i in range(n) if all(runs[a][i]["success"] for a in names)]
    rows = []
    for basis, subset in (("paired_success", paired), ("all_episodes", None)):
        for algo, desc in TABLE2_ALGORITHMS:
            p = PAPER_TABLE2.get(algo if algo != "traditional_dwa_on_improved_astar"
                                 else "traditional", {})
            rows.append({"algorithm": algo, "basis": basis, "description": desc,
                         **_episode_stats(runs[algo], subset),
                         "paper_travel_time_s": p.get("travel_time_s", math.nan),
                         "paper_path_length_m": p.get("path_length_m", math.nan),
                         "paper_nodes": p.get("nodes", math.nan)})
    for ref in ("traditional", "traditional_dwa_on_improved_astar"):
        for basis, subset in (("paired_success", paired), ("all_episodes", list(range(n)))):
            row = {"algorithm": f"change_pct_improved_vs_{ref}", "basis": basis,
                   "description": f"improved vs {ref}, change of the means (%)",
                   "episodes": n}
            for r in RATES:
                row[f"{r}_rate"] = (stats.rate(x[r] for x in runs["improved"])
                                    - stats.rate(x[r] for x in runs[ref]))
            row["n_metrics"] = len(subset)
            for m in EPISODE_METRICS:
                old = [[runs[ref][i][m] for i in subset]]
                new = [[runs["improved"][i][m] for i in subset]]
                ok = len(subset) > 0
                row[f"{m}_mean"] = stats.mean_group_change(old, new) if ok else math.nan
                row[f"{m}_std"] = math.nan
                row[f"{m}_ci95"] = (stats.bootstrap_change_ci(old, new, rng, sizes.bootstrap)
                                    if ok else math.nan)
            row.update({"paper_travel_time_s": PAPER_TABLE2["change_pct"]["travel_time_s"],
                        "paper_path_length_m": PAPER_TABLE2["change_pct"]["path_length_m"],
                        "paper_nodes": PAPER_TABLE2["change_pct"]["nodes"]})
            rows.append(row)
    return rows


#: DWA ablation: each improvement switched off in turn from ``DWAConfig.improved()``.
DWA_ABLATION = (
    ("none", "DWAConfig.improved()", {}),
    ("heading_to_key_node", "DWAConfig.improved(heading_to_key_node=False)",
     {"heading_to_key_node": False}),
    ("density_scaled_alpha", "DWAConfig.improved(density_scaled_alpha=False)",
     {"density_scaled_alpha": False}),
    ("predict_obstacles", "DWAConfig.improved(predict_obstacles=False)",
     {"predict_obstacles": False}),
    ("all", "DWAConfig.traditional()", None),
)


def dwa_ablation_rows(runs: dict[str, list[dict]]) -> list[dict]:
    """DWA rows of ``ablation.csv`` (improved A* for all; Table 2 scenarios): rates over all
    episodes, travel time / path length over the episodes every variant finishes, clearance
    over all."""
    names = [c for c, _, _ in DWA_ABLATION]
    n = len(runs["none"])
    common = [i for i in range(n) if all(runs[c][i]["success"] for c in names)]
    means = {c: {m: float(np.mean([runs[c][i][m] for i in common])) if common else math.nan
                 for m in ("travel_time_s", "path_length_m", "compute_time_ms")}
             for c in names}
    rows = []
    for component, desc, _ in DWA_ABLATION:
        rr = runs[component]
        row = {"stage": "dwa", "component": component, "config": desc,
               "episodes_or_queries": n, "paired_success": len(common)}
        for r in RATES:
            row[f"{r}_rate"] = stats.rate(x[r] for x in rr)
        for m in ("travel_time_s", "path_length_m", "compute_time_ms"):
            row[f"{m}_mean"] = means[component][m]
            row[f"{m}_vs_improved_pct"] = stats.pct_change(means[component][m], means["none"][m])
        for m in ("min_clearance_m", "min_obstacle_clearance_m", "heading_reversals"):
            row[f"{m}_mean"] = stats.describe([x[m] for x in rr])["mean"]
        rows.append(row)
    return rows


# ==================================================================================== Table 1-2
TABLE1_2_PLANNERS = ("improved", "astar-apf", "rrt-dwa")
#: Control row of Table 1-2: the improved pipeline on the same scenarios without the moving
#: obstacles (separates failures on the static map from failures against the obstacles).
TABLE1_2_CONTROL = "improved-no-moving-obstacles"


def table1_2_rows(runs: dict[str, SimRun | str]) -> list[dict]:
    """One row per planner (then the :data:`TABLE1_2_CONTROL` row when given): rates and
    planning time over all episodes; path length, travel time and oscillation over the
    planner's successful episodes; ``path_length_paired`` over the scenarios every available
    planner (not the control) finishes. ``runs[name]`` is a :class:`SimRun` or a
    string saying why the planner is not available."""
    avail = [p for p in TABLE1_2_PLANNERS if isinstance(runs.get(p), SimRun)]
    n = max((len(runs[p].rows) for p in avail), default=0)
    paired = [i for i in range(n) if all(runs[p].rows[i]["success"] for p in avail)]
    ref = {}
    rows = []
    for p in (*TABLE1_2_PLANNERS, TABLE1_2_CONTROL):
        run = runs.get(p)
        if p == TABLE1_2_CONTROL and run is None:
            continue
        row = {"planner": p, "status": "ok" if isinstance(run, SimRun) else str(run),
               "paper_claim": PAPER_TABLE1_2.get(p, "control (not in the paper)")}
        if isinstance(run, SimRun):
            rr = run.rows
            succ = [x for x in rr if x["success"]]
            row.update({"episodes": len(rr), "successes": len(succ)})
            for r in RATES:
                row[f"{r}_rate"] = stats.rate(x[r] for x in rr)
            for m, basis in (("plan_time_ms", rr), ("compute_time_ms", rr),
                             ("min_clearance_m", rr), ("min_obstacle_clearance_m", rr),
                             ("path_length_m", succ), ("travel_time_s", succ),
                             ("heading_reversals", succ), ("heading_change_deg", succ)):
                d = stats.describe([x[m] for x in basis])
                row[f"{m}_mean"], row[f"{m}_std"], row[f"{m}_ci95"] = (d["mean"], d["std"],
                                                                       d["ci95"])
            row["paired_success"] = len(paired)
            row["path_length_paired_m_mean"] = (float(np.mean([rr[i]["path_length_m"]
                                                               for i in paired]))
                                                if paired else math.nan)
            row["heading_reversals_per_10m_mean"] = (
                10.0 * float(np.mean([x["heading_reversals"] / max(x["path_length_m"], 1e-9)
                                      for x in succ])) if succ else math.nan)
        ref[p] = row
        rows.append(row)
    base = ref["improved"]
    for row in rows:
        for m in ("plan_time_ms_mean", "path_length_paired_m_mean", "path_length_m_mean",
                  "heading_reversals_mean"):
            key = m.replace("_mean", "_vs_improved_pct")
            row[key] = (stats.pct_change(row[m], base[m])
                        if m in row and m in base else math.nan)
        claims = PAPER_TABLE1_2_CHANGES.get(row["planner"], {})
        row["paper_plan_time_vs_improved_pct"] = claims.get("plan_time_ms", math.nan)
        row["paper_path_length_vs_improved_pct"] = claims.get("path_length_m", math.nan)
    return rows


# ==================================================================================== robustness
def robustness_rows(labels: list[tuple[float, float]], runs: dict[str, list[dict]]) -> list[dict]:
    """Per planner, speed and factor: rates and the distribution of the minimum clearance
    (to anything, and to the moving obstacles only) over the episodes."""
    from jaxnav.reproduce.paper import PAPER_SAFETY_MARGIN_M
    rows = []
    for planner, rr in runs.items():
        keys = sorted(set(labels))
        for v, f in keys:
            sel = [x for (lv, lf), x in zip(labels, rr) if (lv, lf) == (v, f)]
            row = {"planner": planner, "speed_mps": v, "speed_factor": f,
                   "obstacle_speed_mps": round(v * f, 6), "episodes": len(sel)}
            for r in RATES:
                row[f"{r}_rate"] = stats.rate(x[r] for x in sel)
            for m in ("min_clearance_m", "min_obstacle_clearance_m"):
                vals = [x[m] for x in sel]
                q = stats.quantiles(vals)
                row[f"{m}_mean"] = stats.describe(vals)["mean"]
                for k in ("min", "p05", "p25", "median", "p75", "max"):
                    row[f"{m}_{k}"] = q[k]
            oc = stats.finite([x["min_obstacle_clearance_m"] for x in sel])
            row["obstacle_clearance_ge_0_3m_rate"] = (float(np.mean(oc >= PAPER_SAFETY_MARGIN_M))
                                                      if oc.size else math.nan)
            rows.append(row)
    return rows
