"""Per-point summary of a sweep's rows, the best point, and the objective.

The per-episode objective is ``sum_m weight_m * metric_m`` over the ``[objective]`` table, with
booleans as 0/1. A metric that is undefined for an episode (NaN, e.g. ``travel_time`` of an
episode whose planner found no path, if the simulator reports it so) contributes 0, so that one
episode cannot turn a point's mean into NaN; the rates in the summary still show such episodes.

``summary.csv``, one row per ``point_id``:

===========================  ===================================================================
column                       meaning
===========================  ===================================================================
<every DWAParams field>      the point's parameters
episodes                     episodes evaluated for the point
success_rate                 fraction of episodes with reason ``goal``
collision_rate               fraction with a collision
collision_at_fault_rate      fraction with a collision while the robot moved, or with a wall
timeout_rate                 fraction that ran out of time (``reason == "timeout"``)
stuck_rate                   fraction flagged ``stuck`` (if the simulator reports it)
no_path_rate                 fraction where the global planner found no path
travel_time_mean/_p95        s, over successful episodes only (NaN if none succeeded)
path_length_mean             m, over successful episodes only
min_clearance_p5             m, 5th percentile of the per-episode minimum clearance
objective_mean               mean per-episode objective
objective_std                sample standard deviation (ddof 1)
objective_ci_low/_high       95 % confidence interval of the mean: normal approximation,
                             mean -/+ 1.96 * std / sqrt(episodes) (NaN for one episode)
===========================  ===================================================================

The best point is the one with the highest ``objective_mean`` (ties: lowest ``point_id``).
"""

from __future__ import annotations

import numpy as np

from jaxnav.sweep.config import PARAM_NAMES

Z95 = 1.959963984540054


def episode_objective(columns: dict, objective) -> np.ndarray:
    """Per-episode score, float64 ``(n,)``; ``columns`` maps metric name -> array ``(n,)``."""
    n = len(next(iter(columns.values())))
    score = np.zeros(n, dtype=np.float64)
    for metric, weight in objective:
        x = np.asarray(columns[metric], dtype=np.float64)
        score += weight * np.where(np.isfinite(x), x, 0.0)
    return score


def _rate(g, col):
    if col in g:
        return g[col].astype(float).mean()
    return np.nan


def summarise(df):
    """The per-point summary table (``pandas.DataFrame``, one row per point, sorted by id)."""
    import pandas as pd

    rows = []
    for pid, g in df.groupby("point_id", sort=True):
        n = len(g)
        ok = g["success"].astype(bool).to_numpy()
        tt = g["travel_time"].to_numpy(dtype=np.float64)[ok]
        pl = g["path_length"].to_numpy(dtype=np.float64)[ok] if "path_length" in g else []
        clr = g["min_clearance"].to_numpy(dtype=np.float64)
        clr = clr[np.isfinite(clr)]
        obj = g["objective"].to_numpy(dtype=np.float64)
        mean = float(obj.mean())
        std = float(obj.std(ddof=1)) if n > 1 else float("nan")
        half = Z95 * std / np.sqrt(n) if n > 1 else float("nan")
        row = {"point_id": int(pid)}
        for k in PARAM_NAMES:
            row[k] = float(g[k].iloc[0])
        row.update(
            episodes=n,
            success_rate=_rate(g, "success"),
            collision_rate=_rate(g, "collision"),
            collision_at_fault_rate=_rate(g, "collision_at_fault"),
            timeout_rate=float((g["reason"] == "timeout").mean()) if "reason" in g
            else _rate(g, "timeout"),
            stuck_rate=_rate(g, "stuck"),
            no_path_rate=_rate(g, "no_path"),
            travel_time_mean=float(tt.mean()) if tt.size else float("nan"),
            travel_time_p95=float(np.percentile(tt, 95)) if tt.size else float("nan"),
            path_length_mean=float(np.mean(pl)) if len(pl) else float("nan"),
            min_clearance_p5=float(np.percentile(clr, 5)) if clr.size else float("nan"),
            objective_mean=mean,
            objective_std=std,
            objective_ci_low=mean - half,
            objective_ci_high=mean + half,
        )
        rows.append(row)
    return pd.DataFrame(rows)


def best_point(summary, *, method: str | None = None, config_hash: str | None = None) -> dict:
    """``best.json`` content: the point with the highest mean objective.

    Matches :func:`jaxnav.params.load_params_file`: ``{"params": {every DWAParams field},
    "objective", "objective_ci", "episodes_evaluated", "point_id", "method", "config_hash"}``.
    """
    obj = summary["objective_mean"].to_numpy(dtype=np.float64)
    i = int(np.argmax(np.where(np.isfinite(obj), obj, -np.inf)))
    r = summary.iloc[i]
    lo, hi = float(r["objective_ci_low"]), float(r["objective_ci_high"])
    out = {
        "params": {k: float(r[k]) for k in PARAM_NAMES},
        "objective": float(r["objective_mean"]),
        "objective_ci": [lo if np.isfinite(lo) else None, hi if np.isfinite(hi) else None],
        "episodes_evaluated": int(r["episodes"]),
        "point_id": int(r["point_id"]),
    }
    if method is not None:
        out["method"] = method
    if config_hash is not None:
        out["config_hash"] = config_hash
    return out


def pareto_front(success: np.ndarray, travel_time: np.ndarray) -> np.ndarray:
    """Indices of points not dominated (higher success and lower mean travel time), sorted by
    travel time. Points with NaN travel time (nothing succeeded) are never on the front."""
    s = np.asarray(success, dtype=np.float64)
    t = np.asarray(travel_time, dtype=np.float64)
    idx = [i for i in range(len(s)) if np.isfinite(t[i]) and np.isfinite(s[i])]
    front = []
    for i in idx:
        dominated = any((s[j] >= s[i] and t[j] <= t[i]) and (s[j] > s[i] or t[j] < t[i])
                        for j in idx)
        if not dominated:
            front.append(i)
    return np.array(sorted(front, key=lambda i: (t[i], -s[i])), dtype=np.int64)
