"""Connected components of free space, connectivity queries and random start/goal pairs.

Two neighbour rules, as the planners use them:
- ``corner_cutting=False`` (MovingAI rule, the default): 8-connected, but a diagonal step needs
  both orthogonally adjacent cells free. Such a step can always be replaced by two orthogonal
  ones, so the components equal the 4-connected ones; the kernel still applies the rule itself.
- ``corner_cutting=True``: plain 8-connected; a diagonal step may pass between two blocked cells.
"""

from __future__ import annotations

import numba
import numpy as np

from jaxnav.errors import PlanningError
from jaxnav.grid import Grid

_DX = np.array([1, -1, 0, 0, 1, 1, -1, -1], dtype=np.int64)
_DY = np.array([0, 0, 1, -1, 1, -1, 1, -1], dtype=np.int64)


def label_free(occupancy, corner_cutting: bool = False) -> np.ndarray:
    """Label the connected components of free cells.

    Args:
        occupancy: bool ``(H, W)``, ``[y, x]``, True = blocked (or a :class:`Grid`).
        corner_cutting: the neighbour rule (module docstring).

    Returns:
        int32 ``(H, W)``: component id ``0..n-1`` (numbered in row-major order of each
        component's first cell) on free cells, -1 on blocked cells.
    """
    occ = _occupancy(occupancy)
    return _label(occ, bool(corner_cutting), _DX, _DY)


def connected(grid, a, b, corner_cutting: bool = False) -> bool:
    """Whether free cells ``a`` and ``b`` (``(x, y)``) are joined by free space.

    False when either cell is blocked or outside the map.
    """
    occ = _occupancy(grid)
    h, w = occ.shape
    (ax, ay), (bx, by) = (int(v) for v in a), (int(v) for v in b)
    if not (0 <= ax < w and 0 <= ay < h and 0 <= bx < w and 0 <= by < h):
        return False
    if occ[ay, ax] or occ[by, bx]:
        return False
    labels = _label(occ, bool(corner_cutting), _DX, _DY)
    return bool(labels[ay, ax] == labels[by, bx])


def random_free_cell(grid, rng, *, within: np.ndarray | None = None) -> tuple[int, int]:
    """A uniformly drawn free cell ``(x, y)``.

    Args:
        grid: a :class:`Grid` or bool occupancy ``(H, W)``.
        rng: ``numpy.random.Generator`` or int seed.
        within: optional bool ``(H, W)`` mask restricting the choice.

    Raises:
        PlanningError: no free cell (inside ``within``).
    """
    rng = np.random.default_rng(rng)
    free = ~_occupancy(grid)
    if within is not None:
        free &= np.asarray(within, dtype=bool)
    idx = np.flatnonzero(free)
    if idx.size == 0:
        raise PlanningError("the map has no free cell to draw from", field="occupancy")
    y, x = divmod(int(idx[rng.integers(idx.size)]), free.shape[1])
    return x, y


def random_start_goal(grid, rng, min_distance_m: float = 0.0, corner_cutting: bool = False,
                      max_tries: int = 100) -> tuple[tuple[int, int], tuple[int, int]]:
    """A start and goal cell ``(x, y)``, free, connected, at least ``min_distance_m`` apart.

    The distance is Euclidean between cell centres in metres (``grid.resolution`` per cell; 1 m
    for a bare array). Each try draws a start uniformly over free cells, then a goal uniformly
    over the other cells of its component that are far enough away.

    Args:
        grid: a :class:`Grid` or bool occupancy ``(H, W)``.
        rng: ``numpy.random.Generator`` or int seed.
        min_distance_m: least straight-line start-goal distance, metres.
        corner_cutting: the neighbour rule that defines "connected" (module docstring).
        max_tries: starts drawn before giving up.

    Returns:
        ``((start_x, start_y), (goal_x, goal_y))``, Python ints.

    Raises:
        PlanningError: no pair found in ``max_tries`` starts (e.g. the distance is larger than
            any component allows).
    """
    rng = np.random.default_rng(rng)
    occ = _occupancy(grid)
    res = grid.resolution if isinstance(grid, Grid) else 1.0
    labels = _label(occ, bool(corner_cutting), _DX, _DY)
    ys, xs = np.nonzero(labels >= 0)
    if xs.size == 0:
        raise PlanningError("the map has no free cell", field="occupancy")
    comp = labels[ys, xs]
    for _ in range(int(max_tries)):
        i = int(rng.integers(xs.size))
        far = (comp == comp[i]) & (np.hypot(xs - xs[i], ys - ys[i]) * res >= min_distance_m)
        far[i] = False  # the goal is never the start itself
        cand = np.flatnonzero(far)
        if cand.size:
            j = int(cand[rng.integers(cand.size)])
            return (int(xs[i]), int(ys[i])), (int(xs[j]), int(ys[j]))
    raise PlanningError(f"no connected start/goal pair at least {min_distance_m} m apart found "
                        f"in {max_tries} tries", field="min_distance_m")


def _occupancy(grid) -> np.ndarray:
    occ = grid.occupancy if isinstance(grid, Grid) else np.asarray(grid)
    if occ.ndim != 2:
        raise ValueError(f"occupancy must be 2-D, got shape {occ.shape}")
    return np.ascontiguousarray(occ, dtype=np.bool_)


@numba.njit(cache=True)
def _label(blocked, corner_cutting, dx, dy):
    """Breadth-first labelling; see :func:`label_free`."""
    h, w = blocked.shape
    labels = np.full((h, w), -1, dtype=np.int32)
    queue = np.empty(h * w, dtype=np.int64)
    n = 0
    for sy in range(h):
        for sx in range(w):
            if blocked[sy, sx] or labels[sy, sx] >= 0:
                continue
            labels[sy, sx] = n
            queue[0] = sy * w + sx
            head, tail = 0, 1
            while head < tail:
                y, x = divmod(queue[head], w)
                head += 1
                for k in range(8):
                    nx, ny = x + dx[k], y + dy[k]
                    if nx < 0 or nx >= w or ny < 0 or ny >= h:
                        continue
                    if blocked[ny, nx] or labels[ny, nx] >= 0:
                        continue
                    if k >= 4 and not corner_cutting and (blocked[y, nx] or blocked[ny, x]):
                        continue
                    labels[ny, nx] = n
                    queue[tail] = ny * w + nx
                    tail += 1
            n += 1
    return labels
