"""Episode figures like the paper's Figs. 7-10, and animations (matplotlib Agg + pillow).

Paper style (section IV.C): black blocks are the static map; the dashed line is the global path;
red dots are the key nodes; the solid blue line is the robot's travel path; dynamic obstacles
are yellow discs with their tracks in red; the triangle marks the start.
"""

from __future__ import annotations

import io
import math
import os

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Circle

from jaxnav.viz.paths import draw_grid

_REASON_COLOURS = {"goal": "tab:green", "collision": "tab:red", "timeout": "tab:orange",
                   "no_path": "tab:gray"}


def _trajectory(result) -> np.ndarray:
    tr = result.get("trajectory")
    if tr is None or len(tr) == 0:
        return np.zeros((0, 6))
    return np.asarray(tr, dtype=float).reshape(-1, 6)


def _obstacle_track(o, times):
    """Positions ``(T, 2)`` at ``times`` and whether present."""
    pts = np.array([o.position_at(t) for t in times]).reshape(-1, 2)
    return pts, times >= o.appear_at


def _draw_static(ax, result, scenario):
    draw_grid(ax, scenario.grid)
    gp = np.asarray(result.get("global_path") or np.zeros((0, 2)), float).reshape(-1, 2)
    kn = np.asarray(result.get("key_nodes") or np.zeros((0, 2)), float).reshape(-1, 2)
    if len(gp):
        ax.plot(gp[:, 0], gp[:, 1], "--", color="0.35", linewidth=1.3, label="global path")
    if len(kn):
        ax.plot(kn[:, 0], kn[:, 1], "o", color="red", markersize=4.5, label="key nodes",
                zorder=5)
    sx, sy, sth = scenario.start
    # The y axis points down the screen, so a heading theta shows at -theta; a triangle marker
    # rotated by a points at 90 + a degrees.
    ax.plot(sx, sy, marker=(3, 0, -math.degrees(sth) - 90), color="tab:green", markersize=13,
            markeredgecolor="k", linestyle="none", label="start", zorder=6)
    ax.plot(*scenario.goal, "*", color="tab:orange", markersize=15, markeredgecolor="k",
            linestyle="none", label="goal", zorder=6)
    tol = result.get("goal_tolerance")
    if tol:
        ax.add_patch(Circle(scenario.goal, tol, fill=False, color="tab:orange", linestyle=":"))


def _title(result, scenario):
    r = result.get("reason", "?")
    parts = [f"{result.get('scenario', scenario.label)} [{result.get('planner', '')}]", r]
    if result.get("travel_time") is not None:
        parts.append(f"{result['travel_time']:.1f} s")
    if result.get("path_length") is not None:
        parts.append(f"{result['path_length']:.1f} m")
    if result.get("min_clearance") is not None:
        parts.append(f"clearance {result['min_clearance']:.2f} m")
    return ", ".join(parts)


def plot_episode(result: dict, scenario, path_png: str | os.PathLike | None = None, *,
                 ax=None, title: str | None = None, track_step_s: float = 0.2,
                 dpi: int = 130):
    """Draw one episode: map, global path (dashed), key nodes (red dots), travel path (solid),
    obstacle tracks (red) and discs at the end of the run (yellow), start triangle, goal.

    Args:
        result: a :func:`jaxnav.sim.simulate` result (needs ``trajectory`` for the travel path).
        scenario: the :class:`Scenario` it ran.
        path_png: where to write the PNG (None: just draw on ``ax``).
        ax: draw into this axes instead of a new figure.
    Returns:
        the path written, or the axes when ``path_png`` is None.
    """
    own = ax is None
    if own:
        g = scenario.grid
        fig, ax = plt.subplots(figsize=(7, 7 * g.height / max(g.width, 1) + 0.8))
    _draw_static(ax, result, scenario)
    tr = _trajectory(result)
    t_end = float(tr[-1, 0]) if len(tr) else float(result.get("travel_time") or 0.0)
    times = np.arange(0.0, t_end + 1e-9, track_step_s)
    if len(times) == 0:
        times = np.zeros(1)
    for j, o in enumerate(scenario.obstacles):
        pts, present = _obstacle_track(o, times)
        if present.any():
            ax.plot(pts[present, 0], pts[present, 1], "-", color="red", linewidth=1.0,
                    alpha=0.8, label="obstacle tracks" if j == 0 else None)
            end = o.position_at(t_end)
            if t_end >= o.appear_at:
                ax.add_patch(Circle(end, o.radius, facecolor="gold", edgecolor="k", zorder=4))
    if len(tr):
        colour = _REASON_COLOURS.get(result.get("reason"), "tab:blue")
        ax.plot(tr[:, 1], tr[:, 2], "-", color="tab:blue", linewidth=2.0, label="travel path")
        ax.add_patch(Circle(tr[-1, 1:3], result.get("robot_radius", 0.3), facecolor="none",
                            edgecolor=colour, linewidth=1.5, zorder=6))
    ax.set_title(title or _title(result, scenario), fontsize=9)
    if own:
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.08), fontsize=8, ncol=4)
        fig.tight_layout()
        if path_png is None:
            return ax
        fig.savefig(path_png, dpi=dpi)
        plt.close(fig)
        return path_png
    if path_png is not None:
        ax.figure.savefig(path_png, dpi=dpi)
    return ax if path_png is None else path_png


def animate_episode(result: dict, scenario, path_gif: str | os.PathLike, *, fps: int = 10,
                    max_frames: int = 120, dpi: int = 80):
    """Write an animated GIF of the run: robot disc, its trail, obstacles at each instant.

    Frames are sampled evenly from the trajectory (at most ``max_frames``).
    """
    from PIL import Image
    tr = _trajectory(result)
    if len(tr) == 0:
        raise ValueError("the result has no trajectory (simulate with keep_trajectory=True)")
    idx = np.unique(np.linspace(0, len(tr) - 1, min(max_frames, len(tr))).round().astype(int))
    g = scenario.grid
    fig, ax = plt.subplots(figsize=(6, 6 * g.height / max(g.width, 1) + 0.5))
    _draw_static(ax, result, scenario)
    radius = result.get("robot_radius", 0.3)
    trail, = ax.plot([], [], "-", color="tab:blue", linewidth=2.0)
    robot = Circle((tr[0, 1], tr[0, 2]), radius, facecolor="tab:blue", alpha=0.6, zorder=7)
    ax.add_patch(robot)
    heading, = ax.plot([], [], "-", color="k", linewidth=1.5, zorder=8)
    discs = []
    for o in scenario.obstacles:
        c = Circle(o.position_at(0.0), o.radius, facecolor="gold", edgecolor="k", zorder=6)
        ax.add_patch(c)
        discs.append(c)
    frames = []
    for k in idx:
        t, x, y, th = tr[k, :4]
        trail.set_data(tr[:k + 1, 1], tr[:k + 1, 2])
        robot.center = (x, y)
        heading.set_data([x, x + radius * math.cos(th)], [y, y + radius * math.sin(th)])
        for o, c in zip(scenario.obstacles, discs):
            c.center = tuple(o.position_at(t))
            c.set_visible(t >= o.appear_at)
        ax.set_title(f"t = {t:5.1f} s   v = {tr[k, 4]:.2f} m/s   omega = {tr[k, 5]:+.2f} rad/s",
                     fontsize=9)
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=dpi)
        buf.seek(0)
        frames.append(Image.open(buf).convert("P", palette=Image.ADAPTIVE))
    plt.close(fig)
    frames[0].save(path_gif, save_all=True, append_images=frames[1:],
                   duration=max(1, int(1000 / fps)), loop=0)
    return path_gif
