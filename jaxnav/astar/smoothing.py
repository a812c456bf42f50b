"""Path smoothing with a safety distance (paper section II.D) and key-node extraction.

The raw A* path visits cell centres. Smoothing removes intermediate nodes where the straight
segment between two path nodes is shorter than the path between them (always true unless they are
collinear) and *safe*: every blocked cell centre (the ring just outside the map included) is
farther than the safety distance ``D`` from the segment, by the true point-to-segment distance
(:func:`jaxnav.geometry.segment_clear`; eq. 6-8 as printed measure to the infinite line and divide
by zero on vertical segments).

"Bidirectional" (the paper's word) is implemented as two greedy line-of-sight passes:

* forward: from the current node, extend the segment node by node along the path while it stays
  safe; keep the last safe node and continue from it;
* backward: the same from the goal towards the start;
* and each pass once more over the other's result. The shortest of the four polylines is kept
  (ties: fewer nodes, then the forward one).

A segment between two consecutive raw nodes (one grid step) is always kept, safe or not: it is what
the search allowed, and dropping it would disconnect the path. With ``D < 1`` cell and no corner
cutting every raw step is safe anyway (it passes blocked centres at >= 1 cell).

Key nodes are the nodes that remain, in metres, start first and goal last, with collinear nodes
dropped.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from jaxnav.geometry import greedy_line_of_sight


@numba.njit(cache=True, nogil=True)
def _collinear_keep(p, tol):
    """Indices of the vertices :func:`drop_collinear` keeps."""
    n = p.shape[0]
    idx = np.empty(n, dtype=np.int64)
    m = 0
    if n == 0:
        return idx[:0]
    idx[0] = 0
    m = 1
    for i in range(1, n):  # drop repeated points
        if math.hypot(p[i, 0] - p[idx[m - 1], 0], p[i, 1] - p[idx[m - 1], 1]) > tol:
            idx[m] = i
            m += 1
    if m <= 2:
        if m == 1 and n > 1:
            return idx[:1]
        return idx[:m].copy()
    out = np.empty(m, dtype=np.int64)
    out[0] = idx[0]
    k = 1
    for j in range(1, m - 1):
        a = idx[j - 1]
        b = idx[j]
        c = idx[j + 1]
        ux = p[b, 0] - p[a, 0]
        uy = p[b, 1] - p[a, 1]
        vx = p[c, 0] - p[b, 0]
        vy = p[c, 1] - p[b, 1]
        cross = ux * vy - uy * vx
        dot = ux * vx + uy * vy
        if abs(cross) > tol * math.hypot(ux, uy) * math.hypot(vx, vy) or dot <= 0.0:
            out[k] = b
            k += 1
    out[k] = idx[m - 1]
    return out[:k + 1]


def drop_collinear(points: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """Remove repeated points and interior vertices where the polyline goes straight on.

    ``points`` ``(M, 2)``; returns ``(K, 2)`` with both ends kept. A vertex goes when the segments
    before and after it point the same way (``|cross| <= tol |u| |v|`` and ``dot > 0``); a
    reversal (dot < 0) is kept.
    """
    p = np.ascontiguousarray(np.asarray(points, dtype=np.float64).reshape(-1, 2))
    return p[_collinear_keep(p, float(tol))]


@numba.njit(cache=True, nogil=True)
def _length(p):
    total = 0.0
    for i in range(p.shape[0] - 1):
        total += math.hypot(p[i + 1, 0] - p[i, 0], p[i + 1, 1] - p[i, 1])
    return total


def smooth_path(grid, cells, safety_distance: float) -> np.ndarray:
    """Bidirectional smoothing of a raw cell path; returns the key nodes ``(M, 2)`` metres.

    Args:
        grid: the :class:`jaxnav.Grid` planned on.
        cells: ``(N, 2)`` int cells (x, y), start..goal, consecutive cells 8-adjacent.
        safety_distance: D in metres (the caller checks D > res/2).
    """
    cells = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
    pts = np.ascontiguousarray(grid.cell_to_world(cells))
    if len(pts) <= 2:
        return pts
    occ = grid.occupancy
    res = grid.resolution
    d = float(safety_distance)

    def forward(p):
        return p[greedy_line_of_sight(occ, res, p, d)]

    def backward(p):
        return np.ascontiguousarray(forward(np.ascontiguousarray(p[::-1]))[::-1])

    f = forward(pts)
    b = backward(pts)
    candidates = [f, b, backward(f), forward(b)]
    best = min(range(4), key=lambda i: (round(_length(candidates[i]), 9), len(candidates[i]), i))
    return drop_collinear(candidates[best])


@numba.njit(cache=True, nogil=True)
def turning_points(cells, res):
    """Ends and turning points of an 8-connected cell path ``(N, 2)`` int64, as cell centres in
    metres ``(M, 2)``, and the path's exact length (m). Repeated cells are skipped."""
    n = cells.shape[0]
    keep = np.empty(n, dtype=np.int64)
    m = 0
    length = 0.0
    if n == 0:
        return np.empty((0, 2)), 0.0
    keep[0] = 0
    m = 1
    pdx = 0
    pdy = 0
    last = 0
    for i in range(1, n):
        dx = cells[i, 0] - cells[last, 0]
        dy = cells[i, 1] - cells[last, 1]
        if dx == 0 and dy == 0:
            continue
        length += math.sqrt(2.0) if (dx != 0 and dy != 0) else 1.0
        if last > 0 and (dx != pdx or dy != pdy):
            keep[m] = last
            m += 1
        pdx = dx
        pdy = dy
        last = i
    if last > 0:
        keep[m] = last
        m += 1
    out = np.empty((m, 2))
    for j in range(m):
        out[j, 0] = (cells[keep[j], 0] + 0.5) * res
        out[j, 1] = (cells[keep[j], 1] + 0.5) * res
    return out, length * res


def key_nodes_of_cells(grid, cells) -> np.ndarray:
    """Key nodes of an unsmoothed path: its ends and turning points, ``(M, 2)`` metres."""
    cells = np.ascontiguousarray(np.asarray(cells, dtype=np.int64).reshape(-1, 2))
    return turning_points(cells, float(grid.resolution))[0]
