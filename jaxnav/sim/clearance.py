"""Exact clearance of the robot disc, as the simulator measures it (not the DWA's lower bound).

Static part: the exact Euclidean distance from a point to the nearest blocked cell square, the
outside of the map counting as blocked. The DWA scores candidates with a cheap
distance-field lower bound; the simulator must report the true value (the result's
``min_clearance``) and detect contact exactly, so it uses a row scan:

For every row ``y'`` the nearest blocked square along x to a point in column ``cx`` is the nearest
blocked column at or left of ``cx`` or at or right of it (the per-axis distance
``max(|dx| - res/2, 0)`` is monotone in the column offset). Precomputing those two columns per cell
(``blocked_left``/``blocked_right``, with the columns ``-1`` and ``W`` outside the map as
sentinels, which are blocked) makes the exact distance one gather per row: O(H) per query, exact,
with no window whose size would depend on the resolution. The rows ``-1`` and ``H`` outside the map
add the distances to the top and bottom edges.

A point outside the map, or inside a blocked cell, has distance 0; the disc clearance is that
distance minus the robot radius (so it ranges down to ``-radius`` on overlap).

The clearance to moving obstacles is :mod:`jaxnav.sim.obstacle_clearance`'s.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

# Squared distances below this are floored before sqrt so the gradient stays finite at contact.
_TINY2 = 1e-12


def row_blocked_neighbours(occupancy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per cell, the nearest blocked column at or left of it and at or right of it, same row.

    Args:
        occupancy: bool ``(H, W)``, ``[y, x]``, True = blocked.
    Returns:
        ``(left, right)``: int16 ``(H, W)``; ``-1`` / ``W`` when only the outside of the map is
        there (the outside counts as blocked).
    """
    occ = np.asarray(occupancy, bool)
    h, w = occ.shape
    if w + 1 > np.iinfo(np.int16).max:
        raise ValueError(f"maps wider than {np.iinfo(np.int16).max - 1} cells are not supported")
    cols = np.broadcast_to(np.arange(w), (h, w))
    left = np.maximum.accumulate(np.where(occ, cols, -1), axis=1)
    right = np.minimum.accumulate(np.where(occ, cols, w)[:, ::-1], axis=1)[:, ::-1]
    return left.astype(np.int16), right.astype(np.int16)


def _axis_gap(c, p, res):
    """Distance (m) along one axis from coordinate ``p`` to the cell interval ``[c, c+1) * res``."""
    lo = c * res
    return jnp.maximum(jnp.maximum(lo - p, p - (lo + res)), 0.0)


def exact_static_distance(xy: jax.Array, blocked_left: jax.Array, blocked_right: jax.Array,
                          resolution: jax.Array) -> jax.Array:
    """Exact distance (m) from the point ``xy`` ``(2,)`` to the nearest blocked square or the
    outside of the map; 0 inside a blocked cell or outside the map. Shape ``()``, float32.

    Args:
        xy: shape=(2,), m.
        blocked_left, blocked_right: ``(H, W)`` from :func:`row_blocked_neighbours`.
        resolution: shape=(), m per cell.
    """
    h, w = blocked_left.shape
    res = jnp.asarray(resolution, jnp.float32)
    x, y = xy[0], xy[1]
    fx = jnp.floor(x / res)
    inside = (x >= 0) & (x < w * res) & (y >= 0) & (y < h * res)
    cx = jnp.clip(fx, 0, w - 1).astype(jnp.int32)
    left = blocked_left[:, cx].astype(jnp.float32)  # shape=(H,)
    right = blocked_right[:, cx].astype(jnp.float32)  # shape=(H,)
    gx = jnp.minimum(_axis_gap(left, x, res), _axis_gap(right, x, res))  # shape=(H,)
    gy = _axis_gap(jnp.arange(h, dtype=jnp.float32), y, res)  # shape=(H,)
    d2 = jnp.min(gx * gx + gy * gy)
    edge = jnp.minimum(y, h * res - y)  # rows -1 and H: the outside above and below
    d2 = jnp.minimum(d2, edge * edge)
    d = jnp.sqrt(jnp.maximum(d2, _TINY2))
    return jnp.where(inside & (d2 > _TINY2), d, 0.0)


def static_distance_numpy(occupancy: np.ndarray, resolution: float, xy) -> float:
    """Host twin of :func:`exact_static_distance` (float64, brute force over blocked squares)."""
    occ = np.asarray(occupancy, bool)
    h, w = occ.shape
    x, y = float(xy[0]), float(xy[1])
    res = float(resolution)
    if not (0 <= x < w * res and 0 <= y < h * res):
        return 0.0
    best = min(x, w * res - x, y, h * res - y)
    ys, xs = np.nonzero(occ)
    if len(xs):
        dx = np.maximum(np.maximum(xs * res - x, x - (xs + 1) * res), 0.0)
        dy = np.maximum(np.maximum(ys * res - y, y - (ys + 1) * res), 0.0)
        best = min(best, float(np.sqrt(dx * dx + dy * dy).min()))
    return best


__all__ = ["exact_static_distance", "row_blocked_neighbours", "static_distance_numpy"]
