"""Exact line of sight on the occupancy grid: does a straight segment cross no blocked cell?

:func:`line_of_sight` (JAX, one query; vmap it, or use :func:`sees`) scans all rows at once: the
segment's part in a row's strip spans a run of columns, which holds a blocked cell iff the nearest
blocked column at or right of its first one (``blocked_right``, from
:func:`jaxnav.sim.clearance.row_blocked_neighbours`) is within it. O(H) per query, no sampling;
with ``rows`` given, O(rows): only the window of rows from the segment's lowest one is scanned.
:func:`line_of_sight_numpy` is the float64 host reference (Liang-Barsky, cell by cell).

Boundary rule: blocked cells are *closed* squares and the map's edge belongs to the (blocked)
outside, so any touch blocks: in sight iff the segment lies strictly inside the map and meets no
blocked square, not even at a corner (no slipping between diagonal blocked cells). A zero-length
segment is a point. Within float32 rounding (~1e-6 m) of a touch either answer may come.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

# |dy| below this counts as horizontal (avoids dividing by a denormal that XLA may flush to 0).
_FLAT = 1e-20


def line_of_sight(a: jax.Array, b: jax.Array, blocked_right: jax.Array,
                  resolution: jax.Array, rows: int | None = None) -> jax.Array:
    """True iff the closed segment ``a``-``b`` (each ``(2,)``, m) stays strictly inside the map
    and meets no blocked cell square (closed squares: touching blocks). Shape ``()``, bool.

    Args:
        a, b: shape=(2,), m.
        blocked_right: int ``(H, W)``: per cell the nearest blocked column at or right of it in
            its row, ``W`` if none (:func:`jaxnav.sim.clearance.row_blocked_neighbours`).
        resolution: shape=(), m per cell (may be traced).
        rows: static; scan only this many map rows, from the lowest the segment touches. A
            segment that touches more rows is reported *not* in sight. None: every row.
    """
    h, w = blocked_right.shape
    res = jnp.asarray(resolution, jnp.float32)
    a = jnp.asarray(a, jnp.float32)
    b = jnp.asarray(b, jnp.float32)
    ax, ay, bx, by = a[0], a[1], b[0], b[1]
    dx, dy = bx - ax, by - ay
    xmin, xmax = jnp.minimum(ax, bx), jnp.maximum(ax, bx)
    ymin, ymax = jnp.minimum(ay, by), jnp.maximum(ay, by)
    inside = (xmin > 0) & (xmax < w * res) & (ymin > 0) & (ymax < h * res)

    if rows is None or rows >= h:
        row = jnp.arange(h)  # shape=(R,): the rows scanned
        fits = jnp.bool_(True)
    else:
        # Rows whose closed strip meets [ymin, ymax]: ceil(ymin/res) - 1 .. floor(ymax/res).
        first = jnp.clip(jnp.ceil(ymin / res) - 1.0, 0, h - rows).astype(jnp.int32)
        row = first + jnp.arange(rows)
        fits = jnp.floor(ymax / res) <= (first + rows - 1).astype(jnp.float32)
    lo = row.astype(jnp.float32) * res  # shape=(R,): the rows' lower and upper edges, m
    hi = (row + 1).astype(jnp.float32) * res
    touched = (lo <= ymax) & (ymin <= hi)  # closed strip meets the segment's y-range
    # The segment's x-range over y in [max(lo, ymin), min(hi, ymax)]: x(y) = ax + (y - ay) dx/dy
    # (exact at the ends, and for slopes like 1 or 2 at every cell corner); all of it if flat.
    flat = jnp.abs(dy) < _FLAT
    slope = dx / jnp.where(flat, 1.0, dy)

    def x_at(y):
        x = jnp.clip(ax + (y - ay) * slope, xmin, xmax)
        return jnp.where(y == ay, ax, jnp.where(y == by, bx, x))

    x0, x1 = x_at(jnp.maximum(lo, ymin)), x_at(jnp.minimum(hi, ymax))
    xa = jnp.where(flat, xmin, jnp.minimum(x0, x1))
    xb = jnp.where(flat, xmax, jnp.maximum(x0, x1))
    # Columns whose closed square [c, c+1] * res meets [xa, xb]: ceil(xa/res)-1 .. floor(xb/res).
    c_lo = jnp.clip(jnp.ceil(xa / res) - 1.0, 0, w - 1).astype(jnp.int32)
    c_hi = jnp.clip(jnp.floor(xb / res), 0, w - 1).astype(jnp.int32)
    nearest = blocked_right[row, c_lo].astype(jnp.int32)  # shape=(R,)
    hit = touched & (nearest <= c_hi)
    return inside & fits & ~jnp.any(hit)


def sees(observer_xy: jax.Array, targets_xy: jax.Array, blocked_right: jax.Array,
         resolution: jax.Array, rows: int | None = None) -> jax.Array:
    """:func:`line_of_sight` from ``observer_xy`` ``(2,)`` to each of ``targets_xy`` ``(K, 2)``
    (m). Shape ``(K,)``, bool."""
    one = lambda b: line_of_sight(observer_xy, b, blocked_right, resolution, rows)
    return jax.vmap(one)(targets_xy)


def _segment_meets_box(ax, ay, dx, dy, x0, y0, x1, y1) -> np.ndarray:
    """Liang-Barsky: does the closed segment ``a + t d``, ``t in [0, 1]``, meet each closed box
    ``[x0, x1] x [y0, y1]`` (arrays, float64)? Bool, the boxes' shape."""
    t_in = np.zeros(np.shape(x0))
    t_out = np.ones(np.shape(x0))
    ok = np.ones(np.shape(x0), bool)
    for p, q in ((-dx, ax - x0), (dx, x1 - ax), (-dy, ay - y0), (dy, y1 - ay)):
        if p == 0.0:
            ok &= q >= 0.0  # parallel to this side: must be on the inner side of it
        else:
            t = q / p
            if p < 0.0:
                t_in = np.maximum(t_in, t)
            else:
                t_out = np.minimum(t_out, t)
    return ok & (t_in <= t_out)


def line_of_sight_numpy(occupancy: np.ndarray, resolution: float, a, b) -> bool:
    """Host reference for :func:`line_of_sight` (float64; same boundary rule): the segment must
    lie strictly inside the map, and Liang-Barsky clipping against every blocked closed square in
    its bounding box (one cell wider) must find no intersection."""
    occ = np.asarray(occupancy, bool)
    h, w = occ.shape
    res = float(resolution)
    ax, ay, bx, by = float(a[0]), float(a[1]), float(b[0]), float(b[1])
    if not (min(ax, bx) > 0 and max(ax, bx) < w * res and min(ay, by) > 0
            and max(ay, by) < h * res):
        return False
    cx0 = max(int(np.floor(min(ax, bx) / res)) - 1, 0)
    cx1 = min(int(np.floor(max(ax, bx) / res)) + 1, w - 1)
    cy0 = max(int(np.floor(min(ay, by) / res)) - 1, 0)
    cy1 = min(int(np.floor(max(ay, by) / res)) + 1, h - 1)
    ys, xs = np.nonzero(occ[cy0:cy1 + 1, cx0:cx1 + 1])
    if len(xs) == 0:
        return True
    xs, ys = (xs + cx0).astype(np.float64), (ys + cy0).astype(np.float64)
    meets = _segment_meets_box(ax, ay, bx - ax, by - ay, xs * res, ys * res, (xs + 1) * res,
                               (ys + 1) * res)
    return not bool(meets.any())


__all__ = ["line_of_sight", "line_of_sight_numpy", "sees"]
