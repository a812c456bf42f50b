"""`jaxnav.reproduce`: the paper's experiments end to end on a tiny setting, run twice.

One module-scoped pair of runs (same seed, two folders) feeds every test: the files are all
written, the CSVs have their columns and rows, the numbers repeat (wall-clock columns aside), and
the report carries the paper's numbers and the "differs" section. The statistics helpers are
checked against plain NumPy / hand-computed references.
"""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest

from jaxnav.reproduce import stats
from jaxnav.reproduce.experiments import heading_reversals, octile_m
from jaxnav.reproduce.paper import PAPER_GROUPS, groups_0based, table1_changes

# A setting small enough for the test suite (the compile of each simulator batch dominates).
TINY = {"maps_per_group": 2, "dwa_scenarios": 2, "comparison_scenarios": 2,
        "robustness_per_speed": 1, "speeds": (0.3, 0.6), "sensitivity_densities": (0.2, 0.3),
        "gif_frames": 6, "bootstrap": 30, "timing_rerun": False,
        "navigation_scenarios": 2}

CSV_FILES = ("table1.csv", "table2.csv", "table1_2.csv", "ablation.csv", "robustness.csv",
             "table1_density.csv")
FIGURES = ("fig5_groups.png", "fig6_search_space.png", "fig9_traditional.png",
           "fig9_traditional.gif", "fig10_improved.png", "fig10_improved.gif", "robustness.png")


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    from jaxnav.reproduce import run_reproduce
    a = tmp_path_factory.mktemp("repro_a")
    b = tmp_path_factory.mktemp("repro_b")
    ra = run_reproduce(a, quick=True, seed=3, progress=False, **TINY)
    rb = run_reproduce(b, quick=True, seed=3, progress=False, **TINY)
    return (a, ra), (b, rb)


def _read(path):
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    with open(path, newline="") as f:
        header = next(csv.reader(f))
    return header, rows


def _without_timing(header, rows):
    from jaxnav.reproduce import TIMING_COLUMN_MARKERS
    keep = [c for c in header if not any(m in c for m in TIMING_COLUMN_MARKERS)]
    return keep, [[r[c] for c in keep] for r in rows]


@pytest.mark.slow
def test_every_file_is_written(runs):
    (a, ra), _ = runs
    for name in ("report.md", "summary.json", *CSV_FILES, *FIGURES, *(f"fig5_group{k}.png" for k in range(1, 6))):
        p = a / name
        assert p.is_file() and p.stat().st_size > 0, name
        assert name in ra["files"], name
    for name in FIGURES:
        head = (a / name).read_bytes()[:8]
        assert head.startswith(b"\x89PNG") if name.endswith(".png") else head.startswith(b"GIF8")


@pytest.mark.slow
def test_table1_columns_and_rows(runs):
    (a, _), _ = runs
    header, rows = _read(a / "table1.csv")
    for col in ("group", "start", "goal", "algorithm", "queries", "solved_by_both",
                "plan_time_ms_mean", "length_m_mean", "length_m_std", "length_m_ci95",
                "turns_mean", "turn_angle_deg_mean", "expanded_mean", "expanded_cells_mean",
                "paper_length_m", "paper_turns", "paper_plan_time_ms"):
        assert col in header, col
    assert [(r["group"], r["algorithm"]) for r in rows] == [
        (g, a) for g in ("1", "2", "3", "4", "5", "mean")
        for a in ("traditional", "improved", "change_pct")]
    # 0-based cells of the paper's groups
    for r, ((sx, sy), (gx, gy)) in zip(rows[::3], groups_0based()):
        assert (r["start"], r["goal"]) == (f"{sx},{sy}", f"{gx},{gy}")
    assert all(int(r["queries"]) == TINY["maps_per_group"] for r in rows[:15])
    # the paper's Table 1 numbers beside ours
    g3 = next(r for r in rows if r["group"] == "3" and r["algorithm"] == "traditional")
    assert float(g3["paper_length_m"]) == pytest.approx(55.11)
    assert float(g3["paper_turns"]) == 17
    mean_change = next(r for r in rows if r["group"] == "mean" and r["algorithm"] == "change_pct")
    assert float(mean_change["paper_turns"]) == pytest.approx(-49.4)
    assert float(mean_change["paper_expanded_cells"]) == pytest.approx(-61.5)


@pytest.mark.slow
def test_table1_change_row_is_the_change_of_the_means(runs):
    (a, _), _ = runs
    _, rows = _read(a / "table1.csv")
    for g in ("1", "2", "3", "4", "5"):
        t, i, c = (next(r for r in rows if r["group"] == g and r["algorithm"] == x)
                   for x in ("traditional", "improved", "change_pct"))
        if t["length_m_mean"] and i["length_m_mean"]:
            expect = 100 * (float(i["length_m_mean"]) / float(t["length_m_mean"]) - 1)
            assert float(c["length_m_mean"]) == pytest.approx(expect, rel=1e-6, abs=1e-6)


@pytest.mark.slow
def test_other_tables_columns_and_rows(runs):
    (a, _), _ = runs
    header, rows = _read(a / "table2.csv")
    for col in ("algorithm", "basis", "episodes", "success_rate", "collision_rate",
                "travel_time_s_mean", "path_length_m_mean", "global_path_nodes_mean",
                "key_nodes_mean", "trajectory_points_mean", "compute_time_ms_mean",
                "paper_travel_time_s", "paper_path_length_m", "paper_nodes"):
        assert col in header, col
    algos = [r["algorithm"] for r in rows]
    for x in ("traditional", "traditional_dwa_on_improved_astar", "improved",
              "change_pct_improved_vs_traditional"):
        assert x in algos
    assert all(int(r["episodes"]) == TINY["dwa_scenarios"] for r in rows)
    trad = next(r for r in rows if r["algorithm"] == "traditional")
    assert float(trad["paper_travel_time_s"]) == pytest.approx(123.545)

    header, rows = _read(a / "table1_2.csv")
    for col in ("planner", "status", "success_rate", "collision_rate", "plan_time_ms_mean",
                "path_length_m_mean", "heading_reversals_mean", "heading_change_deg_mean",
                "paper_claim"):
        assert col in header, col
    planners = [r["planner"] for r in rows]
    assert planners[:3] == ["improved", "astar-apf", "rrt-dwa"]
    # the control (improved without the moving obstacles) follows when improved ran
    assert planners[3:] == (["improved-no-moving-obstacles"] if rows[0]["status"] == "ok"
                            else [])
    for r in rows:  # either it ran on every scenario or the row says why not
        assert r["status"] == "ok" and int(r["episodes"]) == TINY["comparison_scenarios"] \
            or r["status"].startswith(("not available", "error"))

    header, rows = _read(a / "ablation.csv")
    assert header[:3] == ["stage", "component", "config"]
    got = [(r["stage"], r["component"]) for r in rows]
    assert got == [("astar", c) for c in ("none", "adaptive_weight", "child_node_screening",
                                          "kinematic_constraint", "smoothing", "all")] + [
        ("dwa", c) for c in ("none", "heading_to_key_node", "density_scaled_alpha",
                             "predict_obstacles", "all")]
    assert float(rows[0]["length_m_vs_improved_pct"]) == 0.0

    header, rows = _read(a / "robustness.csv")
    for col in ("planner", "speed_mps", "speed_factor", "obstacle_speed_mps", "episodes",
                "success_rate", "collision_rate", "min_obstacle_clearance_m_min",
                "min_obstacle_clearance_m_median", "min_clearance_m_median",
                "obstacle_clearance_ge_0_3m_rate"):
        assert col in header, col
    keys = {(r["planner"], float(r["speed_mps"]), float(r["speed_factor"])) for r in rows}
    assert keys == {(p, v, f) for p in ("traditional", "improved") for v in TINY["speeds"]
                    for f in (1.0, 1.5)}
    for r in rows:
        assert float(r["obstacle_speed_mps"]) == pytest.approx(
            float(r["speed_mps"]) * float(r["speed_factor"]))

    header, rows = _read(a / "table1_density.csv")
    assert [float(r["density"]) for r in rows] == list(TINY["sensitivity_densities"])
    assert "length_m_change_pct" in header and "traditional_over_octile" in header
    for r in rows:  # traditional A* can never beat the obstacle-free octile distance
        assert float(r["traditional_over_octile"]) >= 1.0 - 1e-9


@pytest.mark.slow
def test_same_seed_same_numbers(runs):
    (a, _), (b, _) = runs
    for name in CSV_FILES:
        ha, ra = _without_timing(*_read(a / name))
        hb, rb = _without_timing(*_read(b / name))
        assert ha == hb, name
        assert ra == rb, name


@pytest.mark.slow
def test_navigation_table_is_verified_and_seeded(runs):
    (a, ra), (b, _) = runs
    header, rows = _read(a / "navigation" / "navigation.csv")
    assert [r["planner"] for r in rows] == ["improved", "traditional", "astar-apf", "rrt-dwa"]
    for r in rows:
        n = int(r["episodes"])
        assert n == 2
        rates = [float(r[f"{k}_rate"]) for k in ("success", "collision", "timeout", "no_path")]
        assert sum(rates) == pytest.approx(1.0)
        assert int(r["successes_verified"]) == round(float(r["success_rate"]) * n)
        assert int(r["verify_problems"]) == 0
    assert _without_timing(header, rows) == _without_timing(*_read(b / "navigation" /
                                                                   "navigation.csv"))
    assert "Navigation on generated warehouses" in (a / "report.md").read_text()
    for planner in ("improved", "rrt-dwa"):  # the results are there to be rechecked
        assert (a / "navigation" / "results" / f"{planner}.jsonl").is_file()
        assert (a / "navigation" / "stress" / "results" / f"{planner}.jsonl").is_file()
    for r in rows:  # at-fault collisions are a part of the collisions
        assert float(r["collision_at_fault_rate"]) <= float(r["collision_rate"])
    # the ghost family's improved failures, each with a witness search (seeded: the same files)
    import json
    header, rows = _read(a / "navigation" / "stress" / "navigation.csv")
    nav = json.loads((a / "navigation" / "navigation.json").read_text())
    solv = nav["stress"]["solvability"]
    assert solv["planner"] == "improved"
    assert solv["failures"] == round((1 - float(rows[0]["success_rate"])) * 2)
    assert solv["witnessed"] + len(solv["not_found"]) + len(solv["rejected"]) == solv["failures"]
    wa, wb = (d / "navigation" / "stress" / "results" / "witness.jsonl" for d in (a, b))
    assert wa.read_text() == wb.read_text()
    assert len(wa.read_text().splitlines()) == solv["witnessed"]
    # and each of its collisions from the first sighting of what hit it
    assert solv["collisions"] == round(float(rows[0]["collision_rate"]) * 2)
    assert solv["escape_at_sighting"] + len(solv["no_escape_at_sighting"]) + len(
        solv["map_or_unsighted"]) == solv["collisions"]
    sa, sb = (d / "navigation" / "stress" / "results" / "sightings.jsonl" for d in (a, b))
    assert sa.read_text() == sb.read_text()
    assert len(sa.read_text().splitlines()) == solv["collisions"]


def test_witnesses_report_each_collision_from_its_sighting(tmp_path):
    """The navigation run's failure analysis on a synthetic collision (the slow runs above have
    too few episodes to be sure of one): an obstacle that appears 1 m ahead of a robot at
    1 m/s, which a witness from the start avoids but no escape from the sighting can."""
    import json

    from jaxnav.grid import Grid
    from jaxnav.reproduce.navigation import _markdown, _witnesses
    from jaxnav.sim.scenario import ObstacleSpec, Scenario, save_scenario
    scn = Scenario(grid=Grid(np.zeros((12, 80), bool), 0.25), start=(1.0, 1.5, 0.0),
                   goal=(10.0, 1.5), obstacles=(ObstacleSpec("static", (6.0, 1.5), radius=0.3,
                                                             appear_at=4.0),),
                   time_limit=40.0, goal_tolerance=0.3, name="ambush")
    f = save_scenario(scn, tmp_path / "ambush.json")
    rows = [[t, 1.0 + t, 1.5, 0.0, 1.0, 0.0] for t in np.arange(0.0, 4.5 + 1e-9, 0.1)]
    result = {"scenario": "ambush", "success": False, "collision": True, "reason": "collision",
              "trajectory": rows}
    (tmp_path / "results").mkdir()
    solv = _witnesses(tmp_path, [f], "improved", [result], lambda *a: None)
    assert solv["failures"] == 1 and solv["collisions"] == 1
    assert solv["escape_at_sighting"] == 0 and solv["no_escape_at_sighting"] == ["ambush"]
    assert solv["witnessed"] == 1  # knowing the future from the start, it can be avoided
    line, = (tmp_path / "results" / "sightings.jsonl").read_text().splitlines()
    assert json.loads(line)["sighted_at"] == pytest.approx(4.0)
    md = _markdown([], {}, {}, 1, 0, solv)
    assert "in 0 of improved's 1 collisions" in md and "No escape found for: ambush" in md


@pytest.mark.slow
def test_timing_columns_are_the_only_ones_dropped(runs):
    (a, _), _ = runs
    header, _ = _read(a / "table1.csv")
    kept, _ = _without_timing(header, [])
    assert "length_m_mean" in kept and "plan_time_ms_mean" not in kept
    header, _ = _read(a / "table2.csv")
    kept, _ = _without_timing(header, [])
    assert "travel_time_s_mean" in kept and "compute_time_ms_mean" not in kept


@pytest.mark.slow
def test_report_has_the_papers_numbers_and_the_differs_section(runs):
    (a, ra), _ = runs
    text = (a / "report.md").read_text()
    for s in ("-17.2 %", "-49.4 %", "-73.8 %", "-2.0 %", "-61.5 %", "123.545", "105.367",
              "30.025", "23.695", "-14.7 %", "-21.1 %", "55.11", "71.90",
              "## Where our reproduction differs from the paper and why", "Machine:", "cores",
              "Seeds", "fig5_groups.png", "fig10_improved.png", "robustness.png"):
        assert s in text, s
    assert text.count("](fig") >= 4  # figures embedded
    h = ra["headline"]
    assert set(h["table1_mean_change_pct"]) >= {"length_m", "turns", "expanded_cells"}
    import json
    raw = (a / "summary.json").read_text()
    assert "NaN" not in raw and "Infinity" not in raw  # strict JSON
    summary = json.loads(raw)
    assert summary["seeds"]["seed"] == 3 and summary["counts"]["table2_scenarios"] == 2


# ---------------------------------------------------------------------------------- helpers
def test_describe_against_numpy():
    x = np.array([1.0, 4.0, 2.5, 7.0, np.nan])
    d = stats.describe(x)
    a = x[:4]
    assert d["n"] == 4 and d["mean"] == pytest.approx(a.mean())
    assert d["std"] == pytest.approx(a.std(ddof=1))
    assert d["ci95"] == pytest.approx(3.182 * a.std(ddof=1) / 2)  # t_{0.975, 3}
    assert math.isnan(stats.describe([])["mean"]) and math.isnan(stats.describe([1.0])["std"])


def test_mean_group_change_reproduces_the_papers_averages():
    # The paper's averages are means of its per-group changes (time, turns, length)...
    ch = table1_changes()
    for key, claim in (("plan_time_s", -17.2), ("turns", -49.4), ("length", -2.0)):
        assert np.mean([ch[g][key] for g in ch]) == pytest.approx(claim, abs=0.06)
    # ... the turn angle is the change of the five-group total
    from jaxnav.reproduce.paper import PAPER_TABLE1
    t = sum(PAPER_TABLE1[g]["traditional"][3] for g in PAPER_TABLE1)
    i = sum(PAPER_TABLE1[g]["improved"][3] for g in PAPER_TABLE1)
    assert 100 * (i / t - 1) == pytest.approx(-73.8, abs=0.05)
    old = [[2.0, 4.0], [10.0]]
    new = [[1.0, 2.0], [12.0]]
    assert stats.mean_group_change(old, new) == pytest.approx(((-50.0) + 20.0) / 2)


def test_bootstrap_is_seeded_and_zero_for_constant_ratios():
    old = [np.arange(1.0, 11.0)]
    new = [2 * np.arange(1.0, 11.0)]
    ci = stats.bootstrap_change_ci(old, new, np.random.default_rng(0), 200)
    assert ci == pytest.approx(0.0, abs=1e-9)  # +100 % in every resample
    noisy = [np.arange(1.0, 11.0) * np.linspace(0.5, 1.5, 10)]
    a = stats.bootstrap_change_ci(old, noisy, np.random.default_rng(1), 200)
    b = stats.bootstrap_change_ci(old, noisy, np.random.default_rng(1), 200)
    assert a == b and a > 0


def test_heading_reversals_counts_sign_changes_above_threshold():
    assert heading_reversals([0.1, 0.2, -0.1, -0.2, 0.3]) == 2
    assert heading_reversals([0.1, 0.01, -0.01, 0.2]) == 0  # small omegas are skipped
    assert heading_reversals([0.1, 0.0, -0.1]) == 1
    assert heading_reversals([]) == 0


def test_octile_and_groups():
    assert groups_0based()[0] == ((1, 1), (17, 19))
    assert len(groups_0based()) == len(PAPER_GROUPS) == 5
    # The paper's traditional lengths of groups 1-3 equal the obstacle-free octile distance.
    for g, expect in ((0, 24.63), (1, 40.04), (2, 55.11)):
        s, t = groups_0based()[g]
        assert octile_m(s, t) == pytest.approx(expect, abs=0.005)
