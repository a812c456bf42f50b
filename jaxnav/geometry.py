"""Low-level 2-D geometry shared by the global planner, the metrics and the local planner.

All coordinates are world metres in the ``(x, y)`` frame of ``docs/architecture.md`` (cell ``(x,
y)`` covers ``[x*res, (x+1)*res) × [y*res, (y+1)*res)``). Everything outside the map counts as
blocked (the border is a wall), as in :class:`jaxnav.grid.Grid`.

Two obstacle models are offered, because the paper and the metrics use different ones:

* **cell centres** (paper §II.D, eq. 6-9): an obstacle is the centre point of a blocked cell; a
  segment is safe when every such point is farther than the safety distance ``D``. The cells just
  outside the map (the ring ``x = -1``, ``x = W``, ``y = -1``, ``y = H``) count as blocked cells.
* **cell squares** (the clearance metric): an obstacle is the closed square of a blocked cell, and
  the region outside the map is one big obstacle.

Grid scans only visit cells near the segment: for each column (or row, along the segment's major
axis) the cells whose centre can lie within the query radius, a subset of the segment's bounding box
dilated by the radius. A scan that finds nothing within the radius returns ``inf``.
"""

from __future__ import annotations

import math

import numba
import numpy as np

#: ``sqrt(2)/2``: the distance from a cell centre to its corners, in cells (a square lies within
#: ``r`` of a point only if its centre lies within ``r + SQRT1_2*res``).
SQRT1_2 = math.sqrt(0.5)


# ----------------------------------------------------------------------------- NumPy, vectorised
def point_segment_distance(points, a, b) -> np.ndarray:
    """True Euclidean distance from points to segments ``[a, b]`` (not to the infinite line).

    Args:
        points: ``(..., 2)`` float, metres.
        a, b: ``(..., 2)`` segment ends, broadcast against ``points``. ``a == b`` is a point.
    Returns:
        ``(...)`` float64 metres.
    """
    p = np.asarray(points, dtype=np.float64)
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    ab = b - a
    ap = p - a
    den = np.sum(ab * ab, axis=-1)
    num = np.sum(ap * ab, axis=-1)
    # A degenerate segment projects everything onto its one point (t = 0).
    t = np.where(den > 0, num / np.where(den > 0, den, 1.0), 0.0)
    t = np.clip(t, 0.0, 1.0)
    closest = a + t[..., None] * ab
    return np.sqrt(np.sum((p - closest) ** 2, axis=-1))


def points_polyline_distance(points, polyline) -> np.ndarray:
    """Minimum distance from each point to a polyline.

    Args:
        points: ``(N, 2)`` metres.
        polyline: ``(M, 2)`` vertices, ``M >= 1`` (one vertex is a point).
    Returns:
        ``(N,)`` float64 metres.
    """
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    q = np.asarray(polyline, dtype=np.float64).reshape(-1, 2)
    if len(q) == 0:
        raise ValueError("polyline has no vertices")
    if len(q) == 1:
        return np.sqrt(np.sum((p - q[0]) ** 2, axis=-1))
    d = point_segment_distance(p[:, None, :], q[None, :-1, :], q[None, 1:, :])  # (N, M-1)
    return d.min(axis=1)


# ----------------------------------------------------------------------------- compiled kernels
@numba.njit(cache=True, nogil=True, inline="always")
def _pt_seg(px, py, ax, ay, bx, by):
    """Point-to-segment distance (scalar)."""
    dx = bx - ax
    dy = by - ay
    den = dx * dx + dy * dy
    t = 0.0
    if den > 0.0:
        t = ((px - ax) * dx + (py - ay) * dy) / den
        if t < 0.0:
            t = 0.0
        elif t > 1.0:
            t = 1.0
    ex = ax + t * dx - px
    ey = ay + t * dy - py
    return math.sqrt(ex * ex + ey * ey)


@numba.njit(cache=True, nogil=True, inline="always")
def _pt_box(px, py, x0, y0, x1, y1):
    """Point-to-closed-box distance (0 inside)."""
    ex = max(x0 - px, 0.0, px - x1)
    ey = max(y0 - py, 0.0, py - y1)
    return math.sqrt(ex * ex + ey * ey)


@numba.njit(cache=True, nogil=True)
def _seg_hits_box(ax, ay, bx, by, x0, y0, x1, y1):
    """Liang-Barsky: does the closed segment meet the closed box?"""
    t0 = 0.0
    t1 = 1.0
    dx = bx - ax
    dy = by - ay
    for k in range(4):
        if k == 0:
            p, q = -dx, ax - x0
        elif k == 1:
            p, q = dx, x1 - ax
        elif k == 2:
            p, q = -dy, ay - y0
        else:
            p, q = dy, y1 - ay
        if p == 0.0:
            if q < 0.0:
                return False
        else:
            r = q / p
            if p < 0.0:
                if r > t1:
                    return False
                t0 = max(t0, r)
            else:
                if r < t0:
                    return False
                t1 = min(t1, r)
    return True


@numba.njit(cache=True, nogil=True)
def segment_box_distance(ax, ay, bx, by, x0, y0, x1, y1):
    """Segment-to-closed-box distance (numba; m, any unit): 0 if they meet, else the min over the segment's ends to
    the box and the box's corners to the segment (exact for disjoint convex sets)."""
    if _seg_hits_box(ax, ay, bx, by, x0, y0, x1, y1):
        return 0.0
    d = min(_pt_box(ax, ay, x0, y0, x1, y1), _pt_box(bx, by, x0, y0, x1, y1))
    d = min(d, _pt_seg(x0, y0, ax, ay, bx, by))
    d = min(d, _pt_seg(x1, y0, ax, ay, bx, by))
    d = min(d, _pt_seg(x0, y1, ax, ay, bx, by))
    d = min(d, _pt_seg(x1, y1, ax, ay, bx, by))
    return d


@numba.njit(cache=True, nogil=True)
def _is_blocked(occ, cx, cy):
    h, w = occ.shape
    if cx < 0 or cy < 0 or cx >= w or cy >= h:
        return True
    return occ[cy, cx]


@numba.njit(cache=True, nogil=True)
def segment_obstacle_distance(occ, res, ax, ay, bx, by, radius, squares, ring, stop_below):
    """Min distance from segment ``[a, b]`` (metres) to blocked cells within ``radius``.

    Args:
        occ: bool ``(H, W)`` occupancy, ``[y, x]``.
        res: cell side, m.
        radius: only obstacles within this distance are looked for (m).
        squares: True = distance to blocked cell squares and to the outside of the map; False =
            distance to blocked cell centres (the outside ring of cells included when ``ring``).
        ring: with ``squares=False``, whether the ring of cells just outside the map counts.
        stop_below: return as soon as a distance ``<= stop_below`` is found (a yes/no test needs
            no exact minimum); pass ``-1.0`` for the exact minimum.
    Returns:
        The minimum distance found (m), or ``inf`` when nothing lies within ``radius``.
    """
    h, w = occ.shape
    best = math.inf
    if squares:
        # The outside of the map is the complement of a convex box: inside it the distance to
        # the complement is concave along a segment, so its minimum is at an end.
        for k in range(2):
            px = ax if k == 0 else bx
            py = ay if k == 0 else by
            e = min(px, py, w * res - px, h * res - py)
            e = max(e, 0.0)
            best = min(best, e)
        if best <= stop_below:
            return best
    # Work in cell units: centre of cell c is at c + 0.5.
    sax = ax / res - 0.5
    say = ay / res - 0.5
    sbx = bx / res - 0.5
    sby = by / res - 0.5
    rc = radius / res + (SQRT1_2 if squares else 0.0)
    # Iterate along the major axis so that every line of cells visits O(radius + 1) cells.
    swap = abs(sby - say) > abs(sbx - sax)
    if swap:
        sax, say = say, sax
        sbx, sby = sby, sbx
    if sax > sbx:
        sax, sbx = sbx, sax
        say, sby = sby, say
    lo_u = int(math.ceil(sax - rc))
    hi_u = int(math.floor(sbx + rc))
    nu = h if swap else w
    nv = w if swap else h
    lim = 0 if (squares or not ring) else 1
    lo_u = max(lo_u, -lim)
    hi_u = min(hi_u, nu - 1 + lim)
    du = sbx - sax
    for u in range(lo_u, hi_u + 1):
        # v-range of the segment over u' in [u - rc, u + rc] (clamped to the segment), dilated.
        u0 = max(u - rc, sax)
        u1 = min(u + rc, sbx)
        if u0 > u1:
            # Column lies beyond an end: only the nearer end matters.
            u0 = sax if u < sax else sbx
            u1 = u0
        if du > 0.0:
            v0 = say + (u0 - sax) / du * (sby - say)
            v1 = say + (u1 - sax) / du * (sby - say)
        else:
            v0 = say
            v1 = sby
        vlo = int(math.ceil(min(v0, v1) - rc))
        vhi = int(math.floor(max(v0, v1) + rc))
        vlo = max(vlo, -lim)
        vhi = min(vhi, nv - 1 + lim)
        for v in range(vlo, vhi + 1):
            cx = v if swap else u
            cy = u if swap else v
            if not _is_blocked(occ, cx, cy):
                continue
            if squares:
                d = segment_box_distance(ax, ay, bx, by, cx * res, cy * res, (cx + 1) * res, (cy + 1) * res)
            else:
                d = _pt_seg((cx + 0.5) * res, (cy + 0.5) * res, ax, ay, bx, by)
            if d < best:
                best = d
                if best <= stop_below:
                    return best
    return best if best <= radius else math.inf


@numba.njit(cache=True, nogil=True)
def segment_clear_kernel(occ, res, ax, ay, bx, by, safety):
    """True when every blocked cell centre (outside ring included) is farther than ``safety``.

    The comparison keeps a relative margin of 1e-9: cell-centred geometry often puts a centre at
    exactly ``D`` (e.g. 0.8 from a 3-4-5 segment), where rounding would otherwise decide.
    """
    limit = safety * (1.0 + 1e-9)
    d = segment_obstacle_distance(occ, res, ax, ay, bx, by, limit, False, True, limit)
    return d > limit


@numba.njit(cache=True, nogil=True)
def greedy_line_of_sight(occ, res, pts, safety):
    """Shortcut a polyline ``pts (N, 2)`` (m) greedily: from each kept vertex, extend the segment
    vertex by vertex while :func:`segment_clear_kernel` holds, keep the last clear one, repeat.

    Returns the indices of the kept vertices (first and last included). A segment to the very next
    vertex is kept even if it is not clear. (Here rather than in :mod:`jaxnav.astar.smoothing`
    because numba's cache only tracks the file a function is defined in.)
    """
    n = pts.shape[0]
    keep = np.empty(n, dtype=np.int64)
    m = 0
    keep[m] = 0
    m += 1
    i = 0
    while i < n - 1:
        j = i + 1
        while j + 1 < n and segment_clear_kernel(occ, res, pts[i, 0], pts[i, 1], pts[j + 1, 0],
                                                 pts[j + 1, 1], safety):
            j += 1
        keep[m] = j
        m += 1
        i = j
    return keep[:m]


@numba.njit(cache=True, nogil=True)
def polyline_clearance_kernel(occ, res, pts):
    """Exact min distance from a polyline ``(M, 2)`` (metres) to blocked squares / the outside.

    Doubles the search radius from one cell until something is found within it; every square
    within the radius is visited, so the first hit is the exact minimum.
    """
    m = pts.shape[0]
    radius = res
    while True:
        best = math.inf
        if m == 1:
            best = segment_obstacle_distance(occ, res, pts[0, 0], pts[0, 1], pts[0, 0],
                                             pts[0, 1], radius, True, False, -1.0)
        for i in range(m - 1):
            d = segment_obstacle_distance(occ, res, pts[i, 0], pts[i, 1], pts[i + 1, 0],
                                          pts[i + 1, 1], radius, True, False, -1.0)
            best = min(best, d)
        if best <= radius:
            return best
        radius *= 2.0


# ----------------------------------------------------------------------------- Grid-level API
def segment_distance_to_squares(grid, a, b, radius: float) -> float:
    """Distance (m) from segment ``[a, b]`` (metres) to the nearest blocked cell square or the
    outside of the map, or ``inf`` if none lies within ``radius`` (m)."""
    return float(segment_obstacle_distance(grid.occupancy, grid.resolution, float(a[0]),
                                           float(a[1]), float(b[0]), float(b[1]), float(radius),
                                           True, False, -1.0))


def segment_distance_to_centres(grid, a, b, radius: float, *, outside: bool = True) -> float:
    """Distance (m) from segment ``[a, b]`` to the nearest blocked cell centre (with ``outside``,
    the ring of cells just outside the map counts as blocked), or ``inf`` beyond ``radius``."""
    return float(segment_obstacle_distance(grid.occupancy, grid.resolution, float(a[0]),
                                           float(a[1]), float(b[0]), float(b[1]), float(radius),
                                           False, bool(outside), -1.0))


def segment_clear(grid, a, b, D: float) -> bool:
    """Paper §II.D safety test: every blocked cell centre is farther than ``D`` from ``[a, b]``.

    ``a``, ``b`` in metres; the true point-to-segment distance is used (eq. 6-8 as printed give
    the distance to the infinite line and divide by zero on vertical segments). Cells just
    outside the map count as blocked. Distances within a relative 1e-9 of ``D`` count as unsafe.
    """
    return bool(segment_clear_kernel(grid.occupancy, grid.resolution, float(a[0]), float(a[1]),
                                     float(b[0]), float(b[1]), float(D)))


def polyline_clearance(grid, polyline) -> float:
    """Exact min distance (m) from a polyline ``(M, 2)`` metres to blocked cell squares, the
    outside of the map counting as blocked. 0 if the polyline touches an obstacle."""
    pts = np.ascontiguousarray(np.asarray(polyline, dtype=np.float64).reshape(-1, 2))
    if len(pts) == 0:
        raise ValueError("polyline has no vertices")
    return float(polyline_clearance_kernel(grid.occupancy, grid.resolution, pts))
