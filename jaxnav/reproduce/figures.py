"""Figures of the reproduction (PNG, and GIFs for Figs. 9-10), drawn with :mod:`jaxnav.viz`."""

from __future__ import annotations

import math
import os
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from jaxnav.viz.episode import animate_episode, plot_episode
from jaxnav.viz.paths import draw_grid, draw_plan, plot_plans


def _mark_ends(ax, grid, start, goal, k=None):
    for cell, marker, colour, lab in ((start, "^", "tab:green", "S"), (goal, "*", "tab:orange",
                                                                        "G")):
        p = grid.cell_to_world(cell)
        ax.plot(p[0], p[1], marker, color=colour, markersize=11, markeredgecolor="k",
                linestyle="none")
        ax.annotate(f"{lab}{k if k is not None else ''}", p, textcoords="offset points",
                    xytext=(5, 5), fontsize=8)


def table1_figures(plans: dict[int, dict], out_dir: Path) -> list[str]:
    """Fig. 5 analogue (one panel per group: map, improved A*'s searched cells grey, traditional
    red dashed, improved blue solid), one PNG per group, and a Fig. 6 analogue (group 5: the
    searched cells of each planner side by side). ``plans[group]`` from
    :func:`jaxnav.reproduce.experiments.replan_with_search_space`."""
    written = []
    for k, p in sorted(plans.items()):
        path = out_dir / f"fig5_group{k}.png"
        plot_plans(p["grid"], p["results"], path, start=p["start"], goal=p["goal"],
                   title=f"Group {k}: ({p['start'][0] + 1},{p['start'][1] + 1}) -> "
                         f"({p['goal'][0] + 1},{p['goal'][1] + 1}) (1-based); grey = improved "
                         "A* searched cells", show_expanded="improved")
        written.append(path.name)
    n = len(plans)
    if n:
        cols = min(3, n)
        rows = math.ceil(n / cols)
        fig, axes = plt.subplots(rows, cols, figsize=(4.6 * cols, 4.9 * rows), squeeze=False)
        for ax in axes.ravel()[n:]:
            ax.axis("off")
        for ax, (k, p) in zip(axes.ravel(), sorted(plans.items())):
            draw_grid(ax, p["grid"], expanded=p["results"]["improved"].expanded_mask)
            for name in ("traditional", "improved"):
                draw_plan(ax, p["grid"], p["results"][name], name)
            _mark_ends(ax, p["grid"], p["start"], p["goal"], k)
            t, i = p["results"]["traditional"], p["results"]["improved"]
            ax.set_title(f"({chr(96 + k)}) group {k}: {t.length:.1f} m / {t.turns} turns vs "
                         f"{i.length:.1f} m / {i.turns} turns", fontsize=8)
            ax.set_xlabel("")
            ax.set_ylabel("")
        fig.suptitle("Traditional A* (red dashed) vs improved A* (blue solid); grey: cells the "
                     "improved search expanded", fontsize=10)
        fig.tight_layout()
        path = out_dir / "fig5_groups.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.insert(0, path.name)
    last = plans.get(5) or (plans[max(plans)] if plans else None)
    if last is not None:
        fig, axes = plt.subplots(1, 2, figsize=(11, 5.8))
        for ax, name in zip(axes, ("traditional", "improved")):
            r = last["results"][name]
            draw_grid(ax, last["grid"], expanded=r.expanded_mask)
            draw_plan(ax, last["grid"], r, name)
            _mark_ends(ax, last["grid"], last["start"], last["goal"])
            ax.set_title(f"{name} A*: {r.expanded_cells} cells searched (grey), "
                         f"{r.expanded} states", fontsize=9)
        fig.tight_layout()
        path = out_dir / "fig6_search_space.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path.name)
    return written


def _truncated(result: dict, t: float) -> dict:
    tr = [row for row in result["trajectory"] if row[0] <= t + 1e-9]
    return {**result, "trajectory": tr}


def episode_figures(results: dict[str, dict], scenario, out_dir: Path, *,
                    gif_frames: int = 120) -> list[str]:
    """Figs. 9-10 analogues: per planner a PNG of snapshots (traditional: 2, improved: 4, as
    the paper's panels) and an animated GIF."""
    written = []
    for planner, fig_no, panels in (("traditional", 9, 2), ("improved", 10, 4)):
        r = results.get(planner)
        if r is None or not r.get("trajectory"):
            continue
        t_end = float(r["trajectory"][-1][0])
        times = [t_end * (j + 1) / panels for j in range(panels)]
        fig, axes = plt.subplots(1, panels, figsize=(4.3 * panels, 4.9), squeeze=False)
        for j, (ax, t) in enumerate(zip(axes.ravel(), times)):
            plot_episode(_truncated(r, t), scenario, ax=ax,
                         title=f"({chr(97 + j)}) t = {t:.1f} s")
        axes.ravel()[0].legend(loc="upper center", bbox_to_anchor=(panels / 2 + 0.1, -0.12),
                               fontsize=7, ncol=5)
        fig.suptitle(f"{planner} A* + {planner} DWA: {r['reason']}, {r['travel_time']:.1f} s, "
                     f"{r['path_length']:.1f} m, min clearance {r['min_clearance']:.2f} m "
                     "(obstacles: crossing 0.3 m/s, head-on 0.5 m/s)", fontsize=9)
        png = out_dir / f"fig{fig_no}_{planner}.png"
        fig.savefig(png, dpi=100, bbox_inches="tight")
        plt.close(fig)
        gif = out_dir / f"fig{fig_no}_{planner}.gif"
        animate_episode(r, scenario, gif, max_frames=gif_frames, dpi=60)
        written += [png.name, gif.name]
    return written


def robustness_figure(rows_by_planner: dict[str, dict], out_path: str | os.PathLike,
                      margin: float = 0.3) -> str:
    """Box plots of the minimum clearance to the moving obstacles per obstacle speed, at the
    drawn speed and at +50 %, one panel per planner. ``rows_by_planner[p][(v, f)]`` are the
    values."""
    planners = list(rows_by_planner)
    fig, axes = plt.subplots(1, len(planners), figsize=(6.2 * len(planners), 4.4), sharey=True,
                             squeeze=False)
    for ax, p in zip(axes.ravel(), planners):
        data = rows_by_planner[p]
        speeds = sorted({v for v, _ in data})
        for f, colour, off in ((1.0, "tab:blue", -0.17), (1.5, "tab:red", 0.17)):
            vals = [np.asarray([x for x in data.get((v, f), []) if np.isfinite(x)])
                    for v in speeds]
            pos = np.arange(len(speeds)) + off
            keep = [j for j, a in enumerate(vals) if a.size]
            if keep:
                bp = ax.boxplot([vals[j] for j in keep], positions=pos[keep], widths=0.3,
                                patch_artist=True, manage_ticks=False)
                for b in bp["boxes"]:
                    b.set_facecolor(colour)
                    b.set_alpha(0.45)
            ax.plot([], [], "s", color=colour, alpha=0.6,
                    label="drawn speed" if f == 1.0 else "+50 % speed")
        ax.axhline(margin, color="k", linestyle="--", linewidth=1,
                   label=f"paper's claimed margin {margin} m")
        ax.axhline(0.0, color="tab:red", linestyle=":", linewidth=1, label="contact")
        ax.set_xticks(np.arange(len(speeds)))
        ax.set_xticklabels([f"{v:.1f}" for v in speeds])
        ax.set_xlabel("obstacle speed drawn (m/s)")
        ax.set_title(f"{p} A* + {p} DWA", fontsize=10)
        ax.legend(fontsize=7)
    axes.ravel()[0].set_ylabel("min clearance to moving obstacles (m)")
    fig.tight_layout()
    fig.savefig(out_path, dpi=110)
    plt.close(fig)
    return Path(out_path).name
