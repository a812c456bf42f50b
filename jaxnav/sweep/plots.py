"""Figures next to the summary (matplotlib, Agg backend; no display needed).

- ``heatmap_<a>_<b>.png``: mean objective over each pair of swept parameters (the other
  parameters averaged over: the mean of all episodes in the cell).
- ``pareto.png``: success rate against mean travel time (successful episodes), one dot per
  point, the Pareto front (higher success, lower time) drawn as a line, the best point ringed.
- ``sensitivity_<p>.png``: mean objective per value of one parameter with its 95 % CI
  (normal approximation over the episodes at that value).

A parameter with at most 12 distinct values is treated as discrete (grid search); otherwise
its values are cut into 8 bins (geometric when its range is log-scaled).
"""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np

from jaxnav.sweep.summary import Z95, pareto_front

MAX_DISCRETE = 12
N_BINS = 8


def _levels(values: np.ndarray, log: bool):
    """(label per row, ordered level centres) for one parameter."""
    uniq = np.unique(values)
    if len(uniq) <= MAX_DISCRETE:
        idx = np.searchsorted(uniq, values)
        return idx, uniq
    lo, hi = float(values.min()), float(values.max())
    edges = np.geomspace(lo, hi, N_BINS + 1) if log and lo > 0 else np.linspace(lo, hi,
                                                                                N_BINS + 1)
    idx = np.clip(np.searchsorted(edges, values, side="right") - 1, 0, N_BINS - 1)
    centres = np.sqrt(edges[:-1] * edges[1:]) if log and lo > 0 else 0.5 * (edges[:-1]
                                                                             + edges[1:])
    return idx, centres


def _fmt(x: float) -> str:
    return f"{x:.3g}"


def make_plots(df, summary, cfg, plot_dir) -> list[Path]:
    """Write every figure; returns their paths. ``df`` = all rows, ``summary`` = per point."""
    import matplotlib.pyplot as plt

    from jaxnav.sweep.store import atomic_write_bytes

    plot_dir = Path(plot_dir)
    plot_dir.mkdir(parents=True, exist_ok=True)
    logs = {d.name: d.log for d in cfg.space}
    swept = [d.name for d in cfg.space]
    obj = df["objective"].to_numpy(dtype=np.float64)
    written = []

    def save(fig, name):
        import io
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
        plt.close(fig)
        written.append(atomic_write_bytes(plot_dir / name, buf.getvalue()))

    levels = {p: _levels(df[p].to_numpy(dtype=np.float64), logs.get(p, False)) for p in swept}

    # ---- heatmaps over parameter pairs
    for a, b in itertools.combinations(swept, 2):
        ia, ca = levels[a]
        ib, cb = levels[b]
        total = np.zeros((len(cb), len(ca)))
        count = np.zeros((len(cb), len(ca)))
        np.add.at(total, (ib, ia), obj)
        np.add.at(count, (ib, ia), 1)
        with np.errstate(invalid="ignore"):
            mean = np.where(count > 0, total / np.maximum(count, 1), np.nan)
        fig, ax = plt.subplots(figsize=(1.2 + 0.6 * len(ca), 1.0 + 0.5 * len(cb)))
        im = ax.imshow(mean, origin="lower", aspect="auto", cmap="viridis")
        ax.set_xticks(range(len(ca)), [_fmt(x) for x in ca], rotation=45, ha="right")
        ax.set_yticks(range(len(cb)), [_fmt(x) for x in cb])
        ax.set_xlabel(a)
        ax.set_ylabel(b)
        if mean.size <= 150:
            for (y, x), v in np.ndenumerate(mean):
                if np.isfinite(v):
                    ax.text(x, y, f"{v:.2f}", ha="center", va="center", fontsize=7,
                            color="white")
        fig.colorbar(im, ax=ax, label="mean objective")
        ax.set_title(f"objective over {a} x {b}")
        save(fig, f"heatmap_{a}_{b}.png")

    # ---- success vs travel time, Pareto front
    s = summary["success_rate"].to_numpy(dtype=np.float64)
    t = summary["travel_time_mean"].to_numpy(dtype=np.float64)
    front = pareto_front(s, t)
    fig, ax = plt.subplots(figsize=(5.5, 4.0))
    sc = ax.scatter(t, s, c=summary["objective_mean"], cmap="viridis", s=18, zorder=2)
    if len(front):
        ax.plot(t[front], s[front], "-o", color="crimson", ms=4, lw=1.2, zorder=3,
                label="Pareto front")
    ib = int(np.nanargmax(summary["objective_mean"].to_numpy(dtype=np.float64)))
    if np.isfinite(t[ib]):
        ax.scatter([t[ib]], [s[ib]], s=120, facecolors="none", edgecolors="k", zorder=4,
                   label="best objective")
    ax.set_xlabel("mean travel time of successful episodes (s)")
    ax.set_ylabel("success rate")
    ax.grid(alpha=0.3)
    fig.colorbar(sc, ax=ax, label="mean objective")
    if len(front):
        ax.legend(loc="best", fontsize=8)
    ax.set_title("success vs travel time")
    save(fig, "pareto.png")

    # ---- one-parameter sensitivity curves
    for p in swept:
        idx, centres = levels[p]
        means, halves, xs = [], [], []
        for j, c in enumerate(centres):
            o = obj[idx == j]
            if o.size == 0:
                continue
            xs.append(c)
            means.append(o.mean())
            halves.append(Z95 * o.std(ddof=1) / np.sqrt(o.size) if o.size > 1 else 0.0)
        fig, ax = plt.subplots(figsize=(5.0, 3.5))
        ax.errorbar(xs, means, yerr=halves, fmt="-o", capsize=3, ms=4)
        if logs.get(p):
            ax.set_xscale("log")
        ax.set_xlabel(p)
        ax.set_ylabel("mean objective (95 % CI)")
        ax.grid(alpha=0.3)
        ax.set_title(f"sensitivity to {p}")
        save(fig, f"sensitivity_{p}.png")
    return written
