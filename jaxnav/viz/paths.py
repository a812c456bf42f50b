"""Global-path figures like the paper's Figs. 5-6: map, searched cells, paths and key nodes."""

from __future__ import annotations

import os
from collections.abc import Mapping

import matplotlib.pyplot as plt
import numpy as np

#: Paper style: traditional red dashed, improved blue solid.
STYLES = {
    "traditional": dict(color="tab:red", linestyle="--", linewidth=1.8),
    "improved": dict(color="tab:blue", linestyle="-", linewidth=2.0),
    "optimal": dict(color="tab:green", linestyle="-.", linewidth=1.6),
}


def draw_grid(ax, grid, *, expanded: np.ndarray | None = None):
    """Draw blocked cells black (and searched cells grey) in world metres, row 0 at the top."""
    h, w = grid.shape
    img = np.ones((h, w, 3))
    if expanded is not None:
        img[np.asarray(expanded, dtype=bool)] = (0.82, 0.82, 0.82)
    img[grid.occupancy] = (0.0, 0.0, 0.0)
    ax.imshow(img, extent=(0, w * grid.resolution, h * grid.resolution, 0),
              interpolation="nearest")
    ax.set_xlim(0, w * grid.resolution)
    ax.set_ylim(h * grid.resolution, 0)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")


def draw_plan(ax, grid, res, label: str, style: Mapping | None = None):
    """A plan's final path (key-node polyline) and its key nodes."""
    if not res.found:
        return
    style = dict(STYLES.get(label, {}), **(style or {}))
    kn = np.asarray(res.key_nodes)
    ax.plot(kn[:, 0], kn[:, 1], label=f"{label}: {res.length:.1f} m, {res.turns} turns, "
            f"{res.expanded} expanded", **style)
    ax.plot(kn[:, 0], kn[:, 1], "o", color=style.get("color", "k"), markersize=3.5)


def plot_plans(grid, results: Mapping, path: str | os.PathLike, *, start=None, goal=None,
               title: str | None = None, show_expanded: str | None = "improved"):
    """Write a PNG comparing plans. ``results`` maps a planner name to its ``PlanResult``.

    Cells expanded by the planner named ``show_expanded`` are shaded grey when its result
    carries ``expanded_mask`` (the paper's Fig. 6 "search space").
    """
    fig, ax = plt.subplots(figsize=(7, 7 * grid.height / max(grid.width, 1) + 0.6))
    exp = getattr(results.get(show_expanded), "expanded_mask", None) if show_expanded else None
    draw_grid(ax, grid, expanded=exp)
    for name, res in results.items():
        draw_plan(ax, grid, res, name)
    for cell, marker, colour, lab in ((start, "^", "tab:green", "start"),
                                      (goal, "*", "tab:orange", "goal")):
        if cell is not None:
            p = grid.cell_to_world(cell)
            ax.plot(p[0], p[1], marker, color=colour, markersize=12, label=lab,
                    markeredgecolor="k")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.1), fontsize=8, ncol=2)
    ax.set_title(title or f"{grid.width}x{grid.height} cells, {grid.resolution:g} m/cell")
    fig.tight_layout()
    fig.savefig(path, dpi=130, bbox_inches="tight")  # the title and the legend below included
    plt.close(fig)
    return path
