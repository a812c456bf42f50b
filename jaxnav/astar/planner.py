"""`plan` and `plan_many`: the global planner's public entry points.

``plan(grid, start, goal, config)`` searches the grid (compiled kernel, :mod:`jaxnav.astar.kernel`),
smooths the raw cell path if the config says so (:mod:`jaxnav.astar.smoothing`) and measures it
(:mod:`jaxnav.astar.metrics`). ``plan_many`` runs many queries over CPU cores with threads: the
kernels release the GIL (``nogil=True``), the threads share nothing but the read-only grids, and
each thread keeps its own search buffers.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import NamedTuple

import numpy as np

from jaxnav.astar import kernel
from jaxnav.astar.config import AStarConfig
from jaxnav.astar.metrics import TURN_EPS, polyline_stats
from jaxnav.astar.smoothing import smooth_path, turning_points
from jaxnav.errors import ConfigError, PlanningError
from jaxnav.geometry import polyline_clearance_kernel


class PlanResult(NamedTuple):
    """One planning query's outcome (immutable).

    The final path is the key-node polyline: with smoothing, the smoothed skeleton; without, the
    ends and turning points of the raw cell path (the same polyline as the raw path). ``length``,
    ``turns``, ``turn_angle_deg`` and ``min_clearance`` describe that final path.

    When the goal is unreachable: ``found=False``, ``cells`` and ``key_nodes`` are empty ``(0, 2)``,
    ``length = raw_length = inf``, ``turns = 0``, ``turn_angle_deg = 0.0``, ``min_clearance = nan``;
    ``expanded``, ``expanded_cells`` and ``plan_time_s`` are still reported.
    """

    found: bool
    cells: np.ndarray  # shape=(N, 2), int64, cells (x, y), start..goal
    key_nodes: np.ndarray  # shape=(M, 2), float64, metres, start centre first, goal centre last
    length: float  # m, key-node polyline
    raw_length: float  # m, raw cell path
    expanded: int  # search states popped and expanded (the goal is popped, not expanded)
    turns: int  # vertices of the final path with heading change > 1e-6 rad
    turn_angle_deg: float  # degrees, sum of |heading change| over the final path
    min_clearance: float  # m, final path to the nearest blocked cell square (outside = blocked)
    plan_time_s: float  # s, wall time of search + smoothing (eq. 2 weight included; the
    #                     kernels are compiled or loaded beforehand, untimed)
    config: AStarConfig
    expanded_cells: int = 0  # distinct grid cells expanded (= expanded without headings); the
    #                          paper's "search space" (Fig. 6 grey cells)
    expanded_mask: np.ndarray | None = None  # shape=(H, W), bool, [y, x]; with record_expanded

    def summary(self) -> dict:
        """Scalars as a plain dict (JSON-able; inf/nan left as floats)."""
        return {"found": self.found, "length": self.length, "raw_length": self.raw_length,
                "expanded": self.expanded, "expanded_cells": self.expanded_cells,
                "turns": self.turns, "turn_angle_deg": self.turn_angle_deg,
                "min_clearance": self.min_clearance, "plan_time_s": self.plan_time_s,
                "key_nodes": len(self.key_nodes), "cells": len(self.cells)}


# ----------------------------------------------------------------------------- validation
def _cell(grid, value, name: str) -> tuple[int, int]:
    if (type(value) in (tuple, list) and len(value) == 2 and type(value[0]) is int
            and type(value[1]) is int):
        x, y = value  # fast path for the common case
    else:
        arr = _cell_array(value, name)
        x, y = int(arr[0]), int(arr[1])
    h, w = grid.occupancy.shape
    if not (0 <= x < w and 0 <= y < h):
        raise PlanningError(f"cell ({x}, {y}) is outside the {w}x{h} map", field=name)
    if grid.occupancy[y, x]:
        raise PlanningError(f"cell ({x}, {y}) is blocked", field=name)
    return x, y


def _cell_array(value, name: str) -> np.ndarray:
    try:
        arr = np.asarray(value)
    except Exception:  # noqa: BLE001 - any unconvertible object is bad input
        arr = None
    if arr is None or arr.shape != (2,) or not (np.issubdtype(arr.dtype, np.integer) or (
            np.issubdtype(arr.dtype, np.floating) and np.all(np.isfinite(arr))
            and np.all(arr == np.round(arr)))):
        raise PlanningError(f"must be an integer cell (x, y), got {value!r}", field=name)
    return arr


def _check_config(grid, config: AStarConfig) -> None:
    res = grid.resolution
    if config.safety_distance is not None and config.safety_distance <= res / 2:
        raise ConfigError(f"{config.safety_distance:g} m must exceed half the cell side "
                          f"(res/2 = {res / 2:g} m, paper eq. 9)", field="safety_distance")
    r = config.turn_radius_for(res)
    if r is not None and r > kernel.MAX_TURN_RADIUS_CELLS * res * (1 + 1e-9):
        raise ConfigError(
            f"{r:g} m exceeds {kernel.MAX_TURN_RADIUS_CELLS:.3f} x the cell side "
            f"({kernel.MAX_TURN_RADIUS_CELLS * res:.3g} m), the largest radius a grid turn can "
            "have: no path could turn. Leave it None (1 cell) or give a smaller radius",
            field="min_turn_radius_m")


def _start_dir(start_heading) -> int:
    if start_heading is None:
        return -1
    try:
        h = float(start_heading)
    except (TypeError, ValueError):
        raise PlanningError(f"must be a heading in radians, got {start_heading!r}",
                            field="start_heading") from None
    if not math.isfinite(h):
        raise PlanningError(f"must be finite, got {h}", field="start_heading")
    return int(round(h / (math.pi / 4))) % 8


# ----------------------------------------------------------------------------- plan
_LOADED: set = set()  # kernel variants run once in this process (see _load_kernels)


def _load_kernels(grid, config: AStarConfig, record_expanded: bool) -> None:
    """Run the variants of the compiled kernels that ``config`` may use once, untimed, on a
    small free grid: numba compiles, or loads from its cache, each variant on its first call
    (about 0.6 s), which would otherwise show in the first query's ``plan_time_s``.

    The search queue (bucket or heap) follows the heuristic weight
    (:func:`jaxnav.astar.kernel.uses_bucket_queue`); with ``adaptive_weight = "query"`` each
    query's factor decides, so both are run (and the factor's own kernel)."""
    node = config.adaptive_weight == "node"
    query = config.adaptive_weight == "query"
    kinds = ("bucket", "heap") if query else (
        "bucket" if kernel.uses_bucket_queue(config.heuristic_weight, node) else "heap",)
    common = (node, query, config.turn_radius_for(grid.resolution) is None, config.smoothing,
              bool(record_expanded))
    for kind in kinds:
        key = (kind,) + common
        if key in _LOADED:
            continue
        from jaxnav.grid import Grid
        small = Grid(np.zeros((16, 16), dtype=bool), grid.resolution)
        if query:  # the factor's kernel, then the queue forced by the weight
            _plan_checked(small, (1, 1), (14, 14), config, -1, record_expanded)
        warm = dataclasses.replace(config, heuristic_weight=1.0 if kind == "bucket" else 2.0,
                                   adaptive_weight="off" if query else config.adaptive_weight)
        _plan_checked(small, (1, 1), (14, 14), warm, -1, record_expanded)
        _LOADED.add(key)


def _plan_checked(grid, start, goal, config: AStarConfig, start_dir: int,
                  record_expanded: bool) -> PlanResult:
    """``plan`` after validation (start/goal free cells, config checked against the grid)."""
    t0 = time.perf_counter()
    res = grid.resolution
    weight = config.heuristic_weight
    node_adaptive = config.adaptive_weight == "node"
    if config.adaptive_weight == "query":
        weight *= float(kernel.adaptive_factor_kernel(
            grid.integral_image, np.array([start], dtype=np.int64),
            np.array(goal, dtype=np.int64))[0])
    r = config.turn_radius_for(res)
    allowed = None if r is None else kernel.turn_allowed_table(r / res)
    found, expanded, expanded_cells, cells, mask = kernel.search(
        grid, start, goal, corner_cutting=config.corner_cutting, weight=weight,
        node_adaptive=node_adaptive, turn_allowed=allowed, start_dir=start_dir,
        record_expanded=record_expanded)
    if not found:
        elapsed = time.perf_counter() - t0
        return PlanResult(False, np.zeros((0, 2), dtype=np.int64), np.zeros((0, 2)), math.inf,
                          math.inf, expanded, 0, 0.0, math.nan, elapsed, config, expanded_cells,
                          mask)
    turning, raw_length = turning_points(cells, res)
    key = smooth_path(grid, cells, config.safety_distance_for(res)) if config.smoothing \
        else turning
    elapsed = time.perf_counter() - t0
    length, turns, angle = polyline_stats(key, TURN_EPS)
    clearance = polyline_clearance_kernel(grid.occupancy, res, key)
    return PlanResult(True, cells, key, float(length), float(raw_length), expanded, int(turns),
                      math.degrees(angle), float(clearance), elapsed, config, expanded_cells,
                      mask)


def plan(grid, start, goal, config: AStarConfig | None = None, *, start_heading=None,
         record_expanded: bool = False) -> PlanResult:
    """Plan a global path on ``grid`` from cell ``start`` to cell ``goal`` (both ``(x, y)``).

    Args:
        grid: a :class:`jaxnav.Grid`.
        start, goal: integer cells ``(x, y)``; must be inside the map and free.
        config: an :class:`AStarConfig`; None = ``AStarConfig.improved()``.
        start_heading: radians, the robot's heading at the start (rounded to the nearest of the
            8 grid directions); only used with the kinematic constraint. None = any first step.
        record_expanded: also fill ``PlanResult.expanded_mask`` (the search space, paper Fig. 6).
    Returns:
        A :class:`PlanResult` (``found=False`` when the goal cannot be reached).
    Raises:
        PlanningError: ``start``/``goal`` not a cell, outside the map or blocked.
        ConfigError: ``safety_distance <= res/2``, or ``min_turn_radius_m`` too large to turn.
    """
    config = AStarConfig.improved() if config is None else config
    if not isinstance(config, AStarConfig):
        raise ConfigError(f"must be an AStarConfig, got {type(config).__name__}", field="config")
    _check_config(grid, config)
    s = _cell(grid, start, "start")
    g = _cell(grid, goal, "goal")
    d = _start_dir(start_heading)
    _load_kernels(grid, config, record_expanded)
    return _plan_checked(grid, s, g, config, d, record_expanded)


def default_workers() -> int:
    """CPU cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def plan_many(grids_or_grid, starts, goals, config: AStarConfig | None = None,
              workers: int | None = None, *, start_headings=None,
              record_expanded: bool = False) -> list[PlanResult]:
    """Plan many queries in parallel over CPU cores; same results as calling :func:`plan` on each.

    Args:
        grids_or_grid: one Grid for all queries, or a sequence of one Grid per query.
        starts, goals: ``(n, 2)`` integer cells (x, y).
        config: as for :func:`plan` (one config for all queries).
        workers: threads; None = all cores this process may use; 1 = sequential.
        start_headings: None, or ``n`` headings (radians or None each).
    Returns:
        ``n`` results, in query order.
    Raises:
        PlanningError / ConfigError as :func:`plan`, before anything runs; the message says which
        query.
    """
    config = AStarConfig.improved() if config is None else config
    if not isinstance(config, AStarConfig):
        raise ConfigError(f"must be an AStarConfig, got {type(config).__name__}", field="config")
    starts = list(starts)
    goals = list(goals)
    n = len(starts)
    if len(goals) != n:
        raise PlanningError(f"{n} starts but {len(goals)} goals", field="goals")
    if isinstance(grids_or_grid, Sequence):
        grids = list(grids_or_grid)
        if len(grids) != n:
            raise PlanningError(f"{len(grids)} grids for {n} queries", field="grids")
    else:
        grids = [grids_or_grid] * n
    if start_headings is None:
        heads = [None] * n
    else:
        heads = list(start_headings)
        if len(heads) != n:
            raise PlanningError(f"{len(heads)} headings for {n} queries", field="start_headings")
    jobs = []
    checked = set()
    for i in range(n):
        grid = grids[i]
        if id(grid) not in checked:
            _check_config(grid, config)
            checked.add(id(grid))
        try:
            s = _cell(grid, starts[i], "start")
            g = _cell(grid, goals[i], "goal")
            d = _start_dir(heads[i])
        except PlanningError as e:
            raise PlanningError(f"query {i}: {e.problem}", field=e.field) from None
        jobs.append((grid, s, g, d))
    if workers is None:
        workers = default_workers()
    workers = int(workers)
    if workers < 1:
        raise ConfigError(f"must be >= 1, got {workers}", field="workers")

    for grid in {j[0].resolution: j[0] for j in jobs}.values():  # the variant per cell size
        _load_kernels(grid, config, record_expanded)

    def run(idx):
        return [_plan_checked(jobs[i][0], jobs[i][1], jobs[i][2], config, jobs[i][3],
                              record_expanded) for i in idx]

    if workers == 1 or n <= 1:
        return run(range(n))
    # Chunks small enough to balance uneven queries, large enough to amortise the pool's overhead.
    size = max(1, n // (workers * 8))
    chunks = [range(i, min(n, i + size)) for i in range(0, n, size)]
    out: list[PlanResult] = []
    with ThreadPoolExecutor(max_workers=min(workers, len(chunks))) as pool:
        for part in pool.map(run, chunks):
            out.extend(part)
    return out
