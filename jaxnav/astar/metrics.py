"""Path metrics of paper Table 1 for a polyline in metres.

Planning time and expanded nodes come from the search (:class:`jaxnav.astar.PlanResult`); the rest
are computed here from the polyline:

* ``length``: sum of segment lengths, m;
* ``turns``: interior vertices whose heading change exceeds ``TURN_EPS`` (1e-6 rad);
* ``turn_angle_deg``: sum over vertices of the absolute heading change, degrees (each change
  wrapped to [-180, 180]);
* ``min_clearance``: min distance from the polyline to the nearest blocked cell square, the
  outside of the map counting as blocked, m (exact; 0 when the path touches an obstacle).

Zero-length segments (repeated vertices) are skipped for headings.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

from jaxnav.geometry import polyline_clearance

#: A vertex counts as a turn when its heading change exceeds this (radians).
TURN_EPS = 1e-6


class PathMetrics(NamedTuple):
    length: float  # m
    turns: int  # count of vertices with heading change > TURN_EPS
    turn_angle_deg: float  # degrees, sum of |heading change|
    min_clearance: float  # m, to the nearest blocked cell square / the outside


def polyline_length(points) -> float:
    """Length (m) of a polyline ``(M, 2)`` metres; 0 for fewer than two vertices."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if len(p) < 2:
        return 0.0
    return float(np.sum(np.hypot(*np.diff(p, axis=0).T)))


def heading_changes(points) -> np.ndarray:
    """Signed heading change (rad, in [-pi, pi]) at each interior vertex, ``(K,)``.

    Repeated vertices are dropped first, so ``K = (distinct vertices) - 2`` (or 0).
    """
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if len(p) >= 2:
        d = np.diff(p, axis=0)
        keep = np.hypot(d[:, 0], d[:, 1]) > 0
        d = d[keep]
    else:
        d = np.zeros((0, 2))
    if len(d) < 2:
        return np.zeros(0)
    h = np.arctan2(d[:, 1], d[:, 0])
    dh = np.diff(h)
    return (dh + math.pi) % (2 * math.pi) - math.pi


@numba.njit(cache=True, nogil=True)
def polyline_stats(p, eps):
    """(length, turns, sum |heading change| rad) of a polyline, repeated vertices skipped."""
    n = p.shape[0]
    length = 0.0
    turns = 0
    total = 0.0
    have = False
    prev = 0.0
    for i in range(n - 1):
        dx = p[i + 1, 0] - p[i, 0]
        dy = p[i + 1, 1] - p[i, 1]
        seg = math.hypot(dx, dy)
        if seg <= 0.0:
            continue
        length += seg
        h = math.atan2(dy, dx)
        if have:
            d = (h - prev + math.pi) % (2.0 * math.pi) - math.pi
            d = abs(d)
            total += d
            if d > eps:
                turns += 1
        prev = h
        have = True
    return length, turns, total


def path_metrics(grid, points) -> PathMetrics:
    """Length, turns, cumulative turn angle and min clearance of a polyline on ``grid``."""
    p = np.ascontiguousarray(np.asarray(points, dtype=np.float64).reshape(-1, 2))
    length, turns, total = polyline_stats(p, TURN_EPS)
    return PathMetrics(length=float(length), turns=int(turns),
                       turn_angle_deg=float(math.degrees(total)),
                       min_clearance=polyline_clearance(grid, p) if len(p) else math.nan)


@numba.njit(cache=True, nogil=True)
def _cells_length(c):
    diag = 0
    for i in range(c.shape[0] - 1):
        if c[i + 1, 0] != c[i, 0] and c[i + 1, 1] != c[i, 1]:
            diag += 1
    return (c.shape[0] - 1 - diag) + diag * math.sqrt(2.0)


def cells_length(cells, resolution: float = 1.0) -> float:
    """Exact length (m) of an 8-connected cell path: straight steps res, diagonal sqrt2 res."""
    c = np.ascontiguousarray(np.asarray(cells, dtype=np.int64).reshape(-1, 2))
    if len(c) < 2:
        return 0.0
    return float(_cells_length(c)) * resolution
