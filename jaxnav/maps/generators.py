"""Seeded map generators: uniform random obstacles (the paper's setting), textile-warehouse
layouts, and the BARN worlds.

Every generator takes ``seed``: an int, a ``numpy.random.SeedSequence`` or a
``numpy.random.Generator``. The same seed gives the same map. Batch functions give map ``i`` the
child ``SeedSequence(seed, spawn_key=(i,))`` (what ``SeedSequence(seed).spawn`` yields), so any one
map of a batch can be rebuilt alone. ``grid.meta`` records the generator, its parameters and seed.
"""

from __future__ import annotations

import csv
import functools
import inspect
import math
import operator
import os
from collections.abc import Iterable
from pathlib import Path

import numba
import numpy as np

from jaxnav.errors import ConfigError, MapFormatError
from jaxnav.grid import Grid
from jaxnav.maps.bench_data import ENV_VAR, barn_dir

SeedLike = int | np.random.SeedSequence | np.random.Generator

#: The paper's random maps (section IV): 50x50 cells of 1 m, 20-30 % obstacles.
PAPER_UNIFORM = {"width": 50, "height": 50, "density": 0.25}
BARN_WORLDS = 300
BARN_RESOLUTION = 0.15  # m per cell

_ORIENTATIONS = ("random", "horizontal", "vertical")


# ================================================================================== uniform
def uniform(width: int, height: int, density: float, seed: SeedLike, *,
            resolution: float = 1.0, keep_free: Iterable = (),
            border_walls: bool = False) -> Grid:
    """Random obstacles: exactly ``round(density * n)`` of the ``n`` eligible cells blocked.

    Args:
        width, height: map size in cells.
        density: obstacle fraction in [0, 1] of the eligible cells (all cells, less the border
            when ``border_walls``, less ``keep_free``).
        seed: int, SeedSequence or Generator.
        resolution: cell side, metres.
        keep_free: cells ``(x, y)`` forced free (e.g. start and goal), even on a border wall.
        border_walls: block the outer ring of cells.

    Returns:
        a Grid ``(height, width)`` with ``meta["generator"] == "uniform"``.
    """
    w, h = _positive_int(width, "width"), _positive_int(height, "height")
    density = _fraction(density, "density")
    resolution = _positive_float(resolution, "resolution")
    keep = _cells(keep_free, w, h, "keep_free")
    rng, seed_meta = _rng(seed)
    occ = np.zeros((h, w), dtype=bool)
    if border_walls:
        occ[[0, -1], :] = True
        occ[:, [0, -1]] = True
    eligible = ~occ
    eligible[keep[:, 1], keep[:, 0]] = False
    idx = np.flatnonzero(eligible)
    occ.flat[rng.choice(idx, size=round(density * idx.size), replace=False)] = True
    occ[keep[:, 1], keep[:, 0]] = False
    meta = {"generator": "uniform", **seed_meta, "width": w, "height": h, "density": density,
            "resolution": resolution, "keep_free": keep.tolist(), "border_walls": bool(border_walls)}
    return Grid(occ, resolution, meta=meta)


def uniform_many(count: int, width: int, height: int, density: float, seed: SeedLike,
                 **params) -> list[Grid]:
    """``count`` maps from :func:`uniform`; map ``i`` uses child seed ``i`` of ``seed``."""
    return [uniform(width, height, density, s, **params) for s in _children(seed, count)]


# ================================================================================== warehouse
def warehouse(seed: SeedLike, *, size_m=(24.0, 24.0), resolution: float = 0.25,
              aisle_width_m: float = 2.0, rack_depth_m: float = 1.0, rack_length_m: float = 6.0,
              cross_aisle_m: float = 2.0, loading_area_m: float = 3.0,
              clutter_density: float = 0.02, clutter_size_m=(0.5, 1.0), walls: bool = True,
              orientation: str = "random", min_passage_m: float = 0.6) -> Grid:
    """A textile-warehouse floor: racks in rows, aisles, a loading area and clutter.

    Layout, in the frame where racks run along x ("horizontal"): one-cell outer walls; rows of
    rack blocks (two back-to-back racks of ``rack_depth_m`` each) separated by aisles of at least
    ``aisle_width_m``; every row cut into ``rack_length_m`` segments by cross-aisles of at least
    ``cross_aisle_m``, with a cross-aisle at both ends (space left over widens the outer aisles);
    a free loading area ``loading_area_m`` deep along one end of the aisles. "vertical" transposes
    this; which end holds the loading area, and with "random" the orientation, come from the seed.

    Clutter (pallets, fabric rolls) is axis-aligned boxes with sides drawn in ``clutter_size_m``,
    placed on aisle cells until ``clutter_density`` of the free area is covered. A box is dropped
    if afterwards (a) the free cells are no longer one 4-connected component, or (b) a robot
    square of ``min_passage_m`` can no longer travel through the whole map, or (c) along any
    aisle or cross-aisle the box touches, end to end within that aisle: no aisle is ever sealed.

    Args:
        seed: int, SeedSequence or Generator.
        size_m: ``(width_m, height_m)`` of the final map, metres.
        resolution: cell side, metres. Other lengths are rounded to whole cells.
        aisle_width_m, cross_aisle_m: least widths, metres; at least ``min_passage_m``.
        rack_depth_m, rack_length_m: one rack's depth and one segment's length, metres.
        loading_area_m: depth of the free loading area, metres (0: none).
        clutter_density: fraction of the free area covered by clutter, in [0, 1].
        clutter_size_m: ``(min, max)`` side of a clutter box, metres.
        walls: one-cell outer walls.
        orientation: "horizontal" (racks along x), "vertical" or "random".
        min_passage_m: robot width that every aisle must still let through, metres.

    Returns:
        a Grid of ``(round(height_m/res), round(width_m/res))`` cells. ``meta`` holds the
        parameters, the orientation, ``loading_side`` (left/right/top/bottom; top is y = 0) and
        cell rectangles ``[x0, y0, x1, y1]`` (half-open): ``loading_area_cells``, ``racks_cells``,
        ``aisles_cells``, ``cross_aisles_cells``; ``clutter_cells`` and ``clutter_pieces``.

    Raises:
        ConfigError: a parameter is out of range (the field names it).
    """
    p = _warehouse_params(size_m, resolution, aisle_width_m, rack_depth_m, rack_length_m,
                          cross_aisle_m, loading_area_m, clutter_density, clutter_size_m,
                          min_passage_m, orientation)
    rng, seed_meta = _rng(seed)
    vertical_bit, flip_bit = (bool(b) for b in rng.integers(2, size=2))
    vertical = vertical_bit if orientation == "random" else orientation == "vertical"
    width, height = p["cells"]
    wc, hc = (height, width) if vertical else (width, height)  # canonical frame: racks along x
    layout = _warehouse_layout(wc, hc, 1 if walls else 0, p["aisle"], p["depth"], p["rack_len"],
                               p["cross"], p["load"])
    occ = layout["occupancy"]
    target = round(p["clutter_density"] * int((~occ).sum()))
    placed = pieces = 0
    if target > 0:
        placed, pieces = _clutter(occ, layout, target, p["clutter"], p["passage"], rng)

    def transform(r):
        x0, y0, x1, y1 = r
        if flip_bit:
            x0, x1 = wc - x1, wc - x0
        return [y0, x0, y1, x1] if vertical else [x0, y0, x1, y1]

    if flip_bit:
        occ = occ[:, ::-1]
    if vertical:
        occ = occ.T
    side = ("right" if flip_bit else "left") if not vertical else ("bottom" if flip_bit else "top")
    meta = {
        "generator": "warehouse", **seed_meta, "size_m": [float(v) for v in size_m],
        "resolution": p["resolution"], "aisle_width_m": float(aisle_width_m),
        "rack_depth_m": float(rack_depth_m), "rack_length_m": float(rack_length_m),
        "cross_aisle_m": float(cross_aisle_m), "loading_area_m": float(loading_area_m),
        "clutter_density": p["clutter_density"], "clutter_size_m": [float(v) for v in clutter_size_m],
        "walls": bool(walls), "min_passage_m": float(min_passage_m),
        "orientation": "vertical" if vertical else "horizontal", "loading_side": side,
        "loading_area_cells": transform(layout["loading"]) if p["load"] else None,
        "racks_cells": [transform(r) for r in layout["racks"]],
        "aisles_cells": [transform(r) for r in layout["aisles"]],
        "cross_aisles_cells": [transform(r) for r in layout["cross_aisles"]],
        "clutter_cells": int(placed), "clutter_pieces": int(pieces),
    }
    return Grid(occ, p["resolution"], meta=meta)


def warehouse_many(count: int, seed: SeedLike, **params) -> list[Grid]:
    """``count`` maps from :func:`warehouse`; map ``i`` uses child seed ``i`` of ``seed``."""
    return [warehouse(s, **params) for s in _children(seed, count)]


def _warehouse_params(size_m, resolution, aisle_width_m, rack_depth_m, rack_length_m,
                      cross_aisle_m, loading_area_m, clutter_density, clutter_size_m,
                      min_passage_m, orientation) -> dict:
    """Validate the warehouse parameters and convert lengths to cells."""
    res = _positive_float(resolution, "resolution")
    size = _pair(size_m, "size_m")
    clutter = _pair(clutter_size_m, "clutter_size_m")
    if clutter[0] > clutter[1]:
        raise ConfigError(f"minimum {clutter[0]} exceeds maximum {clutter[1]}",
                          field="clutter_size_m")
    if orientation not in _ORIENTATIONS:
        raise ConfigError(f"must be one of {', '.join(_ORIENTATIONS)}, got {orientation!r}",
                          field="orientation")
    loading = float(loading_area_m) if _is_number(loading_area_m) else math.nan
    if not (math.isfinite(loading) and loading >= 0):
        raise ConfigError(f"must be a finite number >= 0, got {loading_area_m!r}",
                          field="loading_area_m")
    passage = math.ceil(_positive_float(min_passage_m, "min_passage_m") / res - 1e-9)
    lengths = {"aisle_width_m": aisle_width_m, "rack_depth_m": rack_depth_m,
               "rack_length_m": rack_length_m, "cross_aisle_m": cross_aisle_m}
    cells = {}
    for field, value in lengths.items():
        cells[field] = round(_positive_float(value, field) / res)
        if cells[field] < 1:
            raise ConfigError(f"{value} m is narrower than one cell ({res} m)", field=field)
    for field in ("aisle_width_m", "cross_aisle_m"):
        if cells[field] < passage:  # else clutter could never pass the aisle checks
            raise ConfigError(f"{lengths[field]} m ({cells[field]} cells) is narrower than "
                              f"min_passage_m {min_passage_m} m ({passage} cells)", field=field)
    return {"resolution": res, "cells": (round(size[0] / res), round(size[1] / res)),
            "aisle": cells["aisle_width_m"], "depth": cells["rack_depth_m"],
            "rack_len": cells["rack_length_m"], "cross": cells["cross_aisle_m"],
            "load": round(loading / res), "passage": passage,
            "clutter_density": _fraction(clutter_density, "clutter_density"),
            "clutter": (max(1, round(clutter[0] / res)), max(1, round(clutter[1] / res)))}


def _warehouse_layout(wc: int, hc: int, wall: int, aisle: int, depth: int, rack_len: int,
                      cross: int, load: int) -> dict:
    """Racks, aisles and loading area in the canonical frame (racks along x, loading at low x).

    Rectangles are ``(x0, y0, x1, y1)`` half-open cell ranges.
    """
    inner_w, inner_h = wc - 2 * wall, hc - 2 * wall
    n_rows = (inner_h - aisle) // (2 * depth + aisle)
    zone_x0 = wall + load
    n_segs = (inner_w - load - cross) // (rack_len + cross)
    if n_rows < 1 or n_segs < 1:
        need_x = (2 * wall + load + 2 * cross + rack_len)
        need_y = (2 * wall + 2 * aisle + 2 * depth)
        raise ConfigError(f"too small for one rack segment: the rack frame needs at least "
                          f"{need_x}x{need_y} cells, got {wc}x{hc}", field="size_m")
    y_first = wall + aisle + (inner_h - aisle - n_rows * (2 * depth + aisle)) // 2
    x_first = zone_x0 + cross + (inner_w - load - cross - n_segs * (rack_len + cross)) // 2
    row_ys = [y_first + i * (2 * depth + aisle) for i in range(n_rows)]
    seg_xs = [x_first + j * (rack_len + cross) for j in range(n_segs)]

    occ = np.zeros((hc, wc), dtype=bool)
    if wall:
        occ[:wall, :] = occ[hc - wall:, :] = True
        occ[:, :wall] = occ[:, wc - wall:] = True
    racks = []
    for y0 in row_ys:
        for x0 in seg_xs:
            occ[y0:y0 + 2 * depth, x0:x0 + rack_len] = True
            racks += [(x0, y0, x0 + rack_len, y0 + depth),
                      (x0, y0 + depth, x0 + rack_len, y0 + 2 * depth)]
    ys = [wall, *[y + 2 * depth for y in row_ys]]
    ye = [*row_ys, hc - wall]
    aisles = [(zone_x0, a, wc - wall, b) for a, b in zip(ys, ye)]
    xs = [zone_x0, *[x + rack_len for x in seg_xs]]
    xe = [*seg_xs, wc - wall]
    cross_aisles = [(a, wall, b, hc - wall) for a, b in zip(xs, xe)]
    zone = ~occ
    zone[:, :zone_x0] = False  # the loading area stays clear
    return {"occupancy": occ, "zone": zone, "racks": racks, "aisles": aisles,
            "cross_aisles": cross_aisles, "loading": (wall, wall, zone_x0, hc - wall)}


def _clutter(occ: np.ndarray, layout: dict, target: int, size_cells: tuple[int, int],
             passage: int, rng: np.random.Generator) -> tuple[int, int]:
    """Place clutter boxes in ``occ`` (in place); returns (cells blocked, boxes placed)."""
    lo, hi = size_cells
    n_cand = 2 * math.ceil(target / (lo * lo)) + 16  # enough even if some are dropped
    zone_idx = np.flatnonzero(layout["zone"])
    cy, cx = np.divmod(zone_idx[rng.integers(zone_idx.size, size=n_cand)], occ.shape[1])
    cw = rng.integers(lo, hi + 1, size=n_cand)
    ch = rng.integers(lo, hi + 1, size=n_cand)
    corridors = np.array(layout["aisles"] + layout["cross_aisles"], dtype=np.int64)
    return _place_clutter(occ, layout["zone"], cx, cy, cw, ch, target, passage, corridors)


@numba.njit(cache=True)
def _place_clutter(occ, zone, cx, cy, cw, ch, target, passage, corridors):
    h, w = occ.shape
    placed = 0
    pieces = 0
    for i in range(cx.size):
        if placed >= target:
            break
        x0, y0 = cx[i] - cw[i] // 2, cy[i] - ch[i] // 2
        x1, y1 = x0 + cw[i], y0 + ch[i]
        if x0 < 0 or y0 < 0 or x1 > w or y1 > h:
            continue
        if not np.all(zone[y0:y1, x0:x1]) or np.any(occ[y0:y1, x0:x1]):
            continue
        occ[y0:y1, x0:x1] = True
        ok = (_still_connected(occ, x0, y0, x1, y1, 1, 0, 0, w, h)
              and _still_connected(occ, x0, y0, x1, y1, passage, 0, 0, w, h))
        for k in range(corridors.shape[0]):
            if not ok:
                break
            a0, b0, a1, b1 = corridors[k, 0], corridors[k, 1], corridors[k, 2], corridors[k, 3]
            if a0 < x1 and x0 < a1 and b0 < y1 and y0 < b1:
                ok = _still_connected(occ, x0, y0, x1, y1, passage, a0, b0, a1, b1)
        if ok:
            placed += (x1 - x0) * (y1 - y0)
            pieces += 1
        else:
            occ[y0:y1, x0:x1] = False
    return placed, pieces


@numba.njit(cache=True)
def _still_connected(occ, x0, y0, x1, y1, g, rx0, ry0, rx1, ry1):
    """Whether the free ``g x g`` windows inside rectangle [rx0, rx1) x [ry0, ry1) still form one
    4-connected set after box [x0, x1) x [y0, y1) was blocked, given that they did before.

    Fast path: the box removes the windows overlapping it, a rectangle in window space. If the
    free windows on the ring around that rectangle form one unbroken run, any route through the
    box can go round it along the ring, so nothing was cut off. Otherwise search in full.
    """
    xa, ya, xb, yb = x0 - g, y0 - g, x1, y1  # the ring, in window top-left coordinates
    n = 2 * (xb - xa) + 2 * (yb - ya)
    free = np.empty(n, dtype=np.bool_)
    for k in range(n):
        if k < xb - xa:
            wx, wy = xa + k, ya
        elif k < (xb - xa) + (yb - ya):
            wx, wy = xb, ya + k - (xb - xa)
        elif k < 2 * (xb - xa) + (yb - ya):
            wx, wy = xb - (k - (xb - xa) - (yb - ya)), yb
        else:
            wx, wy = xa, yb - (k - 2 * (xb - xa) - (yb - ya))
        free[k] = _window_free(occ, wx, wy, g, rx0, ry0, rx1, ry1)
    runs = 0
    for k in range(n):
        if free[k] and not free[k - 1]:  # k - 1 = -1 wraps round to the last position
            runs += 1
    if runs == 1 or (runs == 0 and free[0]):
        return True
    return _windows_connected(occ, rx0, ry0, rx1, ry1, g)


@numba.njit(cache=True)
def _window_free(occ, wx, wy, g, rx0, ry0, rx1, ry1):
    """Whether the ``g x g`` window with top-left cell (wx, wy) lies in the rectangle, all free."""
    if wx < rx0 or wy < ry0 or wx + g > rx1 or wy + g > ry1:
        return False
    for y in range(wy, wy + g):
        for x in range(wx, wx + g):
            if occ[y, x]:
                return False
    return True


@numba.njit(cache=True)
def _windows_connected(occ, x0, y0, x1, y1, g):
    """Whether the free ``g x g`` windows inside rectangle [x0, x1) x [y0, y1) exist and form one
    4-connected set (a robot square of side g can reach every such pose from every other)."""
    rw, rh = x1 - x0, y1 - y0
    if rw < g or rh < g:
        return False
    # Summed-area table of blocked cells, then fit[y, x] = window with top-left (x, y) is free.
    s = np.zeros((rh + 1, rw + 1), dtype=np.int32)
    for y in range(rh):
        row = 0
        for x in range(rw):
            row += occ[y0 + y, x0 + x]
            s[y + 1, x + 1] = s[y, x + 1] + row
    fw, fh = rw - g + 1, rh - g + 1
    fit = np.empty(fh * fw, dtype=np.bool_)
    total = 0
    for y in range(fh):
        for x in range(fw):
            f = s[y + g, x + g] - s[y, x + g] - s[y + g, x] + s[y, x] == 0
            fit[y * fw + x] = f
            total += f
    if total == 0:
        return False
    start = 0
    while not fit[start]:
        start += 1
    queue = np.empty(total, dtype=np.int64)
    queue[0] = start
    fit[start] = False  # fit doubles as "not yet visited"
    head, tail = 0, 1
    while head < tail:
        q = queue[head]
        head += 1
        y = q // fw
        x = q - y * fw
        if x + 1 < fw and fit[q + 1]:
            fit[q + 1] = False
            queue[tail] = q + 1
            tail += 1
        if x > 0 and fit[q - 1]:
            fit[q - 1] = False
            queue[tail] = q - 1
            tail += 1
        if y + 1 < fh and fit[q + fw]:
            fit[q + fw] = False
            queue[tail] = q + fw
            tail += 1
        if y > 0 and fit[q - fw]:
            fit[q - fw] = False
            queue[tail] = q - fw
            tail += 1
    return tail == total


# ================================================================================== BARN
def barn(index: int, data_dir: str | os.PathLike | None = None) -> Grid:
    """BARN world ``index`` (0..299): 30x30 cells of 0.15 m, 1 = obstacle.

    ``meta`` holds ``index``, ``source``, ``reference_path`` (list of ``[x, y]`` cells, the BARN
    reference path with its repeated points dropped) and ``path_length_m_runpy`` (metres, from
    ``barn_summary.csv``).

    Args:
        data_dir: the ``barn/`` folder; default ``jaxnav.maps.bench_data.barn_dir()``.
    """
    root, i = _barn_root(data_dir), _barn_index(index)
    path = root / "grid_files" / f"grid_{i}.npy"
    occ = _load_array(path)
    if occ.ndim != 2:
        raise MapFormatError(f"must be a 2-D array, got shape {occ.shape}", file=path,
                             field="shape")
    meta = {"generator": "barn", "index": i, "source": str(path),
            "reference_path": _barn_path(root, i).tolist(),
            "path_length_m_runpy": _barn_summary(str(root))[i]}
    return Grid(occ != 0, BARN_RESOLUTION, meta=meta)


def barn_start_goal(index: int, data_dir: str | os.PathLike | None = None
                    ) -> tuple[tuple[int, int], tuple[int, int]]:
    """Start (column-0 side) and goal (column-29 side) cells ``(x, y)`` of BARN world ``index``:
    the first and last points of its reference path."""
    path = _barn_path(_barn_root(data_dir), _barn_index(index))
    return (int(path[0, 0]), int(path[0, 1])), (int(path[-1, 0]), int(path[-1, 1]))


def _barn_root(data_dir) -> Path:
    root = Path(data_dir) if data_dir is not None else barn_dir()
    if root is None or not (root / "grid_files").is_dir():
        where = "no benchmark data folder found" if root is None else f"{root}/grid_files missing"
        raise MapFormatError(f"BARN data not found ({where}); set {ENV_VAR} or pass data_dir",
                             file=None if root is None else root, field="data_dir")
    return root


def _barn_index(index) -> int:
    if isinstance(index, bool) or not isinstance(index, (int, np.integer)):
        raise ConfigError(f"must be an integer, got {index!r}", field="index")
    if not 0 <= index < BARN_WORLDS:
        raise ConfigError(f"must lie in 0..{BARN_WORLDS - 1}, got {index}", field="index")
    return int(index)


def _barn_path(root: Path, i: int) -> np.ndarray:
    """Reference path, int64 ``(n, 2)`` of ``(x, y)`` cells, consecutive duplicates removed."""
    file = root / "path_files" / f"path_{i}.npy"
    rc = _load_array(file)
    if rc.ndim != 2 or rc.shape[1] != 2 or len(rc) == 0:
        raise MapFormatError(f"must have shape (n, 2), got {rc.shape}", file=file, field="shape")
    xy = rc[:, ::-1].astype(np.int64)  # (row, col) -> (x=col, y=row)
    keep = np.ones(len(xy), dtype=bool)
    keep[1:] = np.any(xy[1:] != xy[:-1], axis=1)
    return xy[keep]


@functools.lru_cache(maxsize=4)
def _barn_summary(root: str) -> dict[int, float]:
    """world_idx -> path_length_m_runpy (metres)."""
    file = Path(root) / "barn_summary.csv"
    if not file.is_file():
        raise MapFormatError("file not found", file=file)
    with open(file, newline="") as f:
        rows = list(csv.DictReader(f))
    try:
        return {int(r["world_idx"]): float(r["path_length_m_runpy"]) for r in rows}
    except (KeyError, ValueError, TypeError) as e:
        raise MapFormatError(f"bad or missing column ({e})", file=file,
                             field="path_length_m_runpy") from None


def _load_array(path: Path) -> np.ndarray:
    if not path.is_file():
        raise MapFormatError("file not found", file=path)
    try:
        return np.load(path, allow_pickle=False)
    except (ValueError, OSError, EOFError) as e:
        raise MapFormatError(f"not a readable .npy array ({e})", file=path, field="data") from None


# ================================================================================== generate
def generate(kind: str, count: int, seed: SeedLike, **params) -> list[Grid]:
    """``count`` maps of one kind, for the command line.

    - ``"uniform"``: :func:`uniform_many`; width, height, density default to the paper's
      50x50 cells at 0.25.
    - ``"warehouse"``: :func:`warehouse_many`.
    - ``"barn"``: BARN worlds ``params["indices"]``, or else ``count`` distinct worlds drawn with
      ``seed`` (in increasing order); ``data_dir`` as in :func:`barn`.

    Raises:
        ConfigError: unknown kind or parameter, bad count.
    """
    count = _count(count)
    if kind == "uniform":
        _check_params(params, uniform, skip=("seed",))
        full = {**PAPER_UNIFORM, **params}
        return uniform_many(count, full.pop("width"), full.pop("height"), full.pop("density"),
                            seed, **full)
    if kind == "warehouse":
        _check_params(params, warehouse, skip=("seed",))
        return warehouse_many(count, seed, **params)
    if kind == "barn":
        _check_params(params, None, allowed=("indices", "data_dir"))
        indices = params.get("indices")
        if indices is None:
            if count > BARN_WORLDS:
                raise ConfigError(f"at most {BARN_WORLDS} BARN worlds, got {count}",
                                  field="count")
            rng, _ = _rng(seed)
            indices = sorted(int(i) for i in rng.choice(BARN_WORLDS, size=count, replace=False))
        return [barn(i, params.get("data_dir")) for i in indices]
    raise ConfigError(f"must be one of uniform, warehouse, barn, got {kind!r}", field="kind")


def _check_params(params: dict, fn, skip=(), allowed=()) -> None:
    names = set(allowed) or set(inspect.signature(fn).parameters) - set(skip)
    for name in params:
        if name not in names:
            raise ConfigError(f"unknown parameter; expected one of {', '.join(sorted(names))}",
                              field=name)


# ================================================================================== helpers
def _rng(seed: SeedLike) -> tuple[np.random.Generator, dict]:
    """A Generator and the meta entries that let the map be rebuilt."""
    if isinstance(seed, np.random.Generator):
        return seed, {"seed": None}
    if isinstance(seed, np.random.SeedSequence):
        return np.random.default_rng(seed), {"seed": seed.entropy,
                                             "spawn_key": list(seed.spawn_key)}
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ConfigError(f"must be a non-negative integer, SeedSequence or Generator, got "
                          f"{seed!r}", field="seed")
    return np.random.default_rng(int(seed)), {"seed": int(seed)}


def _children(seed: SeedLike, count: int) -> list:
    count = _count(count)
    if isinstance(seed, np.random.Generator):
        return seed.spawn(count)
    if isinstance(seed, np.random.SeedSequence):
        return seed.spawn(count)
    _rng(seed)  # validates
    return [np.random.SeedSequence(int(seed), spawn_key=(i,)) for i in range(count)]


def _count(count) -> int:
    if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count < 0:
        raise ConfigError(f"must be a non-negative integer, got {count!r}", field="count")
    return int(count)


def _is_number(v) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)


def _positive_float(v, field: str) -> float:
    if not _is_number(v) or not math.isfinite(v) or v <= 0:
        raise ConfigError(f"must be a positive finite number, got {v!r}", field=field)
    return float(v)


def _positive_int(v, field: str) -> int:
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v <= 0:
        raise ConfigError(f"must be a positive integer, got {v!r}", field=field)
    return int(v)


def _fraction(v, field: str) -> float:
    if not _is_number(v) or not 0.0 <= v <= 1.0:
        raise ConfigError(f"must be a number in [0, 1], got {v!r}", field=field)
    return float(v)


def _pair(v, field: str) -> tuple[float, float]:
    try:
        a, b = v
    except (TypeError, ValueError):
        raise ConfigError(f"must be a pair of numbers, got {v!r}", field=field) from None
    return _positive_float(a, field), _positive_float(b, field)


def _cells(cells, w: int, h: int, field: str) -> np.ndarray:
    """Cells ``(x, y)`` as int64 ``(K, 2)``, checked to lie in a ``w x h`` map."""
    try:
        out = np.array([(operator.index(x), operator.index(y)) for x, y in cells],
                       dtype=np.int64).reshape(-1, 2)
    except (TypeError, ValueError):
        raise ConfigError(f"must be a list of (x, y) integer cells, got {cells!r}",
                          field=field) from None
    bad = (out[:, 0] < 0) | (out[:, 0] >= w) | (out[:, 1] < 0) | (out[:, 1] >= h)
    if bad.any():
        raise ConfigError(f"cell {tuple(int(v) for v in out[bad][0])} lies outside the {w}x{h} "
                          "map", field=field)
    return out
