"""Summary statistics for the reproduction tables: means with spread, relative changes.

Everything is deterministic given its inputs (the bootstrap takes an explicit Generator).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

#: Two-sided 95 % Student-t quantiles t_{0.975, df} for df = 1..30 (then coarser steps).
_T975 = (12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179,
         2.160, 2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064,
         2.060, 2.056, 2.052, 2.048, 2.045, 2.042)


def t975(df: int) -> float:
    """Student-t 0.975 quantile (two-sided 95 %) for ``df`` degrees of freedom; nan below 1."""
    if df < 1:
        return math.nan
    if df <= 30:
        return _T975[df - 1]
    if df <= 40:
        return 2.021
    if df <= 60:
        return 2.000
    if df <= 120:
        return 1.980
    return 1.960


def finite(x) -> np.ndarray:
    """``x`` as a 1-D float array without NaN / inf."""
    a = np.asarray(x, dtype=float).ravel()
    return a[np.isfinite(a)]


def describe(x) -> dict:
    """``n``, ``mean``, ``std`` (sample, ddof 1) and ``ci95`` (half-width of the t interval of
    the mean) of the finite values of ``x``; nan where undefined."""
    a = finite(x)
    n = int(a.size)
    if n == 0:
        return {"n": 0, "mean": math.nan, "std": math.nan, "ci95": math.nan}
    std = float(a.std(ddof=1)) if n > 1 else math.nan
    return {"n": n, "mean": float(a.mean()), "std": std,
            "ci95": t975(n - 1) * std / math.sqrt(n) if n > 1 else math.nan}


def pct_change(new: float, old: float) -> float:
    """``100 * (new / old - 1)``; nan when ``old`` is 0 or either is not finite."""
    if not (math.isfinite(new) and math.isfinite(old)) or old == 0:
        return math.nan
    return 100.0 * (new / old - 1.0)


def mean_group_change(old_groups: Sequence, new_groups: Sequence) -> float:
    """Mean over groups of the change of the group means (%), the paper's "average" (its
    -17.2 % planning time, -49.4 % turns and -2.0 % length are means of the five per-group
    changes). Groups whose change is undefined are left out."""
    ch = [pct_change(float(np.mean(n)), float(np.mean(o)))
          for o, n in zip(old_groups, new_groups) if len(o) and len(n)]
    ch = [c for c in ch if math.isfinite(c)]
    return float(np.mean(ch)) if ch else math.nan


def bootstrap_change_ci(old_groups: Sequence, new_groups: Sequence, rng: np.random.Generator,
                        resamples: int = 1000) -> float:
    """Half-width (1.96 x bootstrap standard error) of :func:`mean_group_change`.

    ``old_groups[k]`` and ``new_groups[k]`` are paired arrays (same queries in the same order);
    each resample draws queries with replacement within every group, the same draw for both.
    """
    old_groups = [np.asarray(o, float) for o in old_groups]
    new_groups = [np.asarray(n, float) for n in new_groups]
    sizes = [len(o) for o in old_groups]
    if resamples < 2 or not any(sizes):
        return math.nan
    vals = []
    for _ in range(resamples):
        olds, news = [], []
        for o, n, m in zip(old_groups, new_groups, sizes):
            if m == 0:
                continue
            idx = rng.integers(0, m, size=m)
            olds.append(o[idx])
            news.append(n[idx])
        v = mean_group_change(olds, news)
        if math.isfinite(v):
            vals.append(v)
    if len(vals) < 2:
        return math.nan
    return 1.96 * float(np.std(vals, ddof=1))


def quantiles(x, qs=(0.05, 0.25, 0.5, 0.75)) -> dict:
    """Named quantiles (``p05``, ``p25``, ``median``, ``p75``) and ``min``/``max`` of ``x``."""
    a = finite(x)
    names = {0.05: "p05", 0.25: "p25", 0.5: "median", 0.75: "p75", 0.95: "p95"}
    if a.size == 0:
        return {"min": math.nan, "max": math.nan, **{names[q]: math.nan for q in qs}}
    out = {"min": float(a.min()), "max": float(a.max())}
    for q in qs:
        out[names[q]] = float(np.quantile(a, q))
    return out


def rate(flags) -> float:
    """Fraction of True in ``flags`` (nan for none)."""
    a = np.asarray(list(flags), dtype=bool)
    return float(a.mean()) if a.size else math.nan
