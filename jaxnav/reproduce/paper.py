"""The paper's published numbers (section IV), as printed, for the tables we reproduce.

Pure data: no imports beyond the standard library, so that the benchmarks can use it too.
Cells are 1-based ``(x, y)`` as printed in Table 1; :func:`groups_0based` subtracts 1.
"""

from __future__ import annotations

#: Table 1 start/goal groups, 1-based (x, y) as printed.
PAPER_GROUPS = (((2, 2), (18, 20)), ((16, 30), (49, 47)), ((26, 2), (48, 48)),
                ((38, 49), (3, 3)), ((3, 48), (48, 2)))

#: Section IV.A / V: improved vs traditional A*, the claimed average relative changes (%).
#: ``expanded`` / ``expanded_cells``: the "search space" (Fig. 6 grey cells), claimed -61.5 %.
PAPER_CHANGES = {"plan_time_s": -17.2, "turns": -49.4, "turn_angle_deg": -73.8, "length": -2.0,
                 "expanded": -61.5, "expanded_cells": -61.5}

#: Table 1 as printed: per group, per algorithm: planning time (s, MATLAB R2023b on an
#: i5-9300H), path length (m), turns, cumulative turn angle (deg). Expanded nodes are not printed.
PAPER_TABLE1 = {
    1: {"traditional": (1.89, 24.63, 3, 135.0), "improved": (1.72, 24.08, 0, 0.0)},
    2: {"traditional": (2.41, 40.04, 7, 315.0), "improved": (2.03, 38.50, 2, 41.1)},
    3: {"traditional": (2.79, 55.11, 17, 765.0), "improved": (2.14, 54.18, 5, 210.9)},
    4: {"traditional": (3.02, 62.25, 4, 180.0), "improved": (2.64, 60.51, 6, 96.13)},
    5: {"traditional": (3.58, 71.67, 20, 900.0), "improved": (2.68, 71.90, 9, 253.0)},
}
TABLE1_FIELDS = ("plan_time_s", "length", "turns", "turn_angle_deg")

#: Table 2 (20x20, 1 m cells): traditional vs improved DWA. The column the paper calls
#: "planning time" is the travel time of the run (123.5 s for a ~30 m path); both runs report
#: 67 "path nodes".
PAPER_TABLE2 = {"traditional": {"travel_time_s": 123.545, "path_length_m": 30.025, "nodes": 67},
                "improved": {"travel_time_s": 105.367, "path_length_m": 23.695, "nodes": 67},
                "change_pct": {"travel_time_s": -14.7, "path_length_m": -21.1, "nodes": 0.0}}

#: Table 1-2 (group 3 with dynamic obstacles): the paper's table is not in the text we have;
#: the text claims RRT-DWA plans ~24 % longer than improved A*-DWA and that improved A*-DWA's
#: path is 4.5 % shorter than A*-APF's, without APF's oscillation in narrow passages.
PAPER_TABLE1_2 = {"improved": "reference",
                  "astar-apf": "path 4.5 % longer than improved (improved = -4.5 %); oscillates",
                  "rrt-dwa": "planning time ~24 % longer than improved"}
PAPER_TABLE1_2_CHANGES = {"astar-apf": {"path_length_m": 100.0 / 95.5 * 100.0 - 100.0},
                          "rrt-dwa": {"plan_time_ms": 24.0}}

#: Section IV.C: obstacles at 0.2-0.8 m/s; a safety margin of at least 0.3 m even at +50 % speed.
PAPER_SPEEDS_MPS = (0.2, 0.8)
PAPER_SAFETY_MARGIN_M = 0.3
PAPER_SPEED_FACTOR = 1.5
#: Fig. 10: one obstacle crossing the path at 0.3 m/s, one head-on at 0.5 m/s.
PAPER_FIG10_OBSTACLES = (("crossing", 0.3), ("head_on", 0.5))

#: The paper's machine (section IV).
PAPER_MACHINE = ("Windows 11, Intel Core i5-9300H @ 2.40 GHz, 16 GB RAM, MATLAB R2023b")


def groups_0based() -> list[tuple[tuple[int, int], tuple[int, int]]]:
    """Table 1 groups as 0-based ``((sx, sy), (gx, gy))`` cells."""
    return [((a[0] - 1, a[1] - 1), (b[0] - 1, b[1] - 1)) for a, b in PAPER_GROUPS]


def table1_changes() -> dict[int, dict[str, float]]:
    """Per group, improved vs traditional (%), recomputed from the printed Table 1."""
    out = {}
    for g, row in PAPER_TABLE1.items():
        t, i = row["traditional"], row["improved"]
        out[g] = {f: (100.0 * (b / a - 1.0) if a else float("nan"))
                  for f, a, b in zip(TABLE1_FIELDS, t, i)}
    return out
