"""The occupancy grid every stage of jaxnav works on.

Conventions (``docs/architecture.md``): cells are ``(x, y)`` = (column, row), arrays are indexed
``occ[y, x]``, row 0 is the first line of a map file. Cell ``(x, y)`` covers ``[x*res, (x+1)*res) ×
[y*res, (y+1)*res)`` in world metres; its centre is ``((x+0.5)*res, (y+0.5)*res)``. Everything
outside the map counts as blocked: the map border is a wall.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numba
import numpy as np

from jaxnav.errors import ConfigError, MapFormatError

#: Characters of a MovingAI ``.map`` row: passable and blocked.
FREE_CHARS = frozenset(".GS")
BLOCKED_CHARS = frozenset("@OTW")


@dataclass(frozen=True, eq=False)
class Grid:
    """A 2-D occupancy grid with metric resolution.

    Attributes:
        occupancy: bool array, shape ``(H, W)``, indexed ``[y, x]``; True = blocked.
        resolution: cell side in metres (> 0).
        meta: provenance (source file, generator and its parameters, ROS origin...); not used
            by any computation.
    """

    occupancy: np.ndarray  # shape=(H, W), bool, [y, x]
    resolution: float = 1.0  # m per cell
    meta: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self):
        occ = np.asarray(self.occupancy)
        if occ.ndim != 2 or occ.shape[0] == 0 or occ.shape[1] == 0:
            raise MapFormatError(f"must be a non-empty 2-D array, got shape {occ.shape}",
                                 field="occupancy")
        if occ.dtype != bool:
            if not (np.issubdtype(occ.dtype, np.integer) or np.issubdtype(occ.dtype, np.bool_)
                    or np.issubdtype(occ.dtype, np.floating)):
                raise MapFormatError(f"dtype {occ.dtype} is not boolean or numeric",
                                     field="occupancy")
            if np.issubdtype(occ.dtype, np.floating) and not np.all(np.isfinite(occ)):
                raise MapFormatError("contains NaN or infinity", field="occupancy")
            occ = occ != 0
        occ = np.ascontiguousarray(occ)
        occ.setflags(write=False)
        object.__setattr__(self, "occupancy", occ)
        res = self.resolution
        try:
            res = float(res)
        except (TypeError, ValueError):
            raise MapFormatError(f"must be a number, got {self.resolution!r}",
                                 field="resolution") from None
        if not math.isfinite(res) or res <= 0:
            raise MapFormatError(f"must be a positive finite number, got {res}",
                                 field="resolution")
        object.__setattr__(self, "resolution", res)
        object.__setattr__(self, "meta", MappingProxyType(dict(self.meta)))

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_rows(cls, rows: Sequence[str], resolution: float = 1.0, *, file=None,
                  field_name: str = "rows", meta: Mapping[str, Any] | None = None) -> Grid:
        """Build a grid from MovingAI-style character rows (row 0 is y = 0)."""
        if isinstance(rows, str) or not isinstance(rows, Sequence) or len(rows) == 0:
            raise MapFormatError("must be a non-empty list of strings", file=file,
                                 field=field_name)
        width = None
        occ = []
        for y, row in enumerate(rows):
            if not isinstance(row, str):
                raise MapFormatError(f"row {y} is not a string", file=file, field=field_name)
            if width is None:
                width = len(row)
            if width == 0:
                raise MapFormatError(f"row {y} is empty: rows need at least one character",
                                     file=file, field=field_name)
            if len(row) != width:
                raise MapFormatError(f"row {y} has {len(row)} characters, expected {width}"
                                     " (ragged rows)", file=file, field=field_name)
            bad = set(row) - FREE_CHARS - BLOCKED_CHARS
            if bad:
                raise MapFormatError(f"row {y} has unknown characters {sorted(bad)!r}",
                                     file=file, field=field_name)
            occ.append([c in BLOCKED_CHARS for c in row])
        return cls(np.array(occ, dtype=bool), resolution, meta=meta or {})

    def to_rows(self) -> list[str]:
        """Rows of ``.`` (free) and ``@`` (blocked), row 0 first."""
        return ["".join("@" if b else "." for b in row) for row in self.occupancy]

    def with_occupancy(self, occupancy: np.ndarray) -> Grid:
        """The same resolution and meta, other occupancy (e.g. with a new obstacle marked)."""
        return Grid(occupancy, self.resolution, meta=self.meta)

    # ------------------------------------------------------------------ shape
    @property
    def height(self) -> int:
        return self.occupancy.shape[0]

    @property
    def width(self) -> int:
        return self.occupancy.shape[1]

    @property
    def shape(self) -> tuple[int, int]:
        """``(H, W)``."""
        return self.occupancy.shape

    @property
    def size_m(self) -> tuple[float, float]:
        """World extent ``(width_m, height_m)``."""
        return self.width * self.resolution, self.height * self.resolution

    # ------------------------------------------------------------------ transforms
    def in_bounds(self, cells) -> np.ndarray:
        """Whether integer cells ``(..., 2)`` as ``(x, y)`` lie inside the map."""
        c = np.asarray(cells)
        return (c[..., 0] >= 0) & (c[..., 0] < self.width) & (c[..., 1] >= 0) & (
            c[..., 1] < self.height)

    def is_free(self, cells) -> np.ndarray:
        """Whether cells ``(..., 2)`` are inside the map and not blocked."""
        c = np.asarray(cells, dtype=np.int64)
        inside = self.in_bounds(c)
        xs = np.clip(c[..., 0], 0, self.width - 1)
        ys = np.clip(c[..., 1], 0, self.height - 1)
        return inside & ~self.occupancy[ys, xs]

    def cell_to_world(self, cells) -> np.ndarray:
        """Cell centres in metres, ``(..., 2)`` float64."""
        return (np.asarray(cells, dtype=np.float64) + 0.5) * self.resolution

    def world_to_cell(self, points) -> np.ndarray:
        """The cell containing each world point, ``(..., 2)`` int64 (may lie outside the map)."""
        return np.floor(np.asarray(points, dtype=np.float64) / self.resolution).astype(np.int64)

    # ------------------------------------------------------------------ derived fields
    @functools.cached_property
    def distance_field(self) -> np.ndarray:
        """Metres from each cell centre to the nearest blocked cell square, ``(H, W)`` float64.

        Blocked cells hold 0. The area outside the map counts as blocked, so a free cell on the
        border is ``res/2`` from the wall. Exact (not the centre-to-centre EDT): the distance to a
        square is ``|max(|d| - res/2, 0)|`` per axis, and since that is monotone in ``|d|`` the
        minimum separates into a row pass and a column pass.

        For any point ``p`` in cell ``c``, ``distance_field[c] - |p - centre(c)|`` is a lower bound on
        the clearance of ``p`` (the field is 1-Lipschitz), which is what the DWA relies on.
        """
        padded = np.ones((self.height + 2, self.width + 2), dtype=np.bool_)
        padded[1:-1, 1:-1] = self.occupancy
        d = _square_distance_field(padded)[1:-1, 1:-1] * self.resolution
        d.setflags(write=False)
        return d

    def subdivided_distance_field(self, subdivide: int, dtype=np.float64) -> np.ndarray:
        """:attr:`distance_field` of this map with each cell split into ``subdivide x subdivide``
        cells of side ``res / subdivide`` (the same blocked set), ``(H*s, W*s)`` metres.

        Equal, bit for bit, to ``Grid(np.repeat(np.repeat(occ, s, 0), s, 1), res / s)
        .distance_field`` (cast to ``dtype``: float64, or float32 as the DWA's worlds hold it,
        written directly instead of through a float64 array and a cast), but computed on the
        coarse cells: the row pass runs once per coarse row, and the column pass takes its
        minimum over coarse rows (two lower envelopes of ``H + 2`` parabolas, one per side)
        instead of over fine ones. About half the time at ``s = 5`` (the DWA's worlds of
        0.25 m maps); not cached.
        """
        s = int(subdivide)
        if s != subdivide or s < 1:
            raise ConfigError(f"must be a positive integer, got {subdivide!r}", field="subdivide")
        dtype = np.dtype(dtype)
        if dtype not in (np.float64, np.float32):
            raise ConfigError(f"must be float64 or float32, got {dtype}", field="dtype")
        if s == 1:
            return np.array(self.distance_field, dtype=dtype)
        out = np.empty((self.height * s, self.width * s), dtype=dtype)
        _subdivided_square_distance_field(self.occupancy, s, self.resolution / s, out)
        return out

    def integral_image_as(self, dtype) -> np.ndarray:
        """:attr:`integral_image` in ``dtype`` (a new array; the same values as a cast), summed
        in that type where it holds every count exactly (float32: fewer than 2^24 cells), which
        saves the int64 table and the cast (the DWA's float32 worlds)."""
        dtype = np.dtype(dtype)
        h, w = self.shape
        if dtype == np.float32 and h * w < 2 ** 24:
            out = np.zeros((h + 1, w + 1), dtype=dtype)
            _integral_image_into(self.occupancy, out)
            return out
        return self.integral_image.astype(dtype)

    @functools.cached_property
    def integral_image(self) -> np.ndarray:
        """Summed-area table of blocked cells, ``(H+1, W+1)`` int64: ``S[y, x]`` counts rows < y, cols < x."""
        s = _integral_image(self.occupancy)
        s.setflags(write=False)
        return s

    def obstacle_count(self, a, b) -> np.ndarray:
        """Blocked cells in the rectangle with corner cells ``a`` and ``b`` (inclusive, any order).

        O(1) per rectangle through the integral image; vectorised over leading axes of
        ``a``/``b`` ``(..., 2)``. Corners are clipped to the map.
        """
        a = np.asarray(a, dtype=np.int64)
        b = np.asarray(b, dtype=np.int64)
        x0 = np.clip(np.minimum(a[..., 0], b[..., 0]), 0, self.width - 1)
        x1 = np.clip(np.maximum(a[..., 0], b[..., 0]), 0, self.width - 1) + 1
        y0 = np.clip(np.minimum(a[..., 1], b[..., 1]), 0, self.height - 1)
        y1 = np.clip(np.maximum(a[..., 1], b[..., 1]), 0, self.height - 1) + 1
        s = self.integral_image
        return s[y1, x1] - s[y0, x1] - s[y1, x0] + s[y0, x0]

    def obstacle_rate(self, a, b) -> np.ndarray:
        """Paper eq. 2: blocked cells over the area of the rectangle spanned by cells ``a``, ``b``."""
        a = np.asarray(a, dtype=np.int64)
        b = np.asarray(b, dtype=np.int64)
        area = (np.abs(a[..., 0] - b[..., 0]) + 1) * (np.abs(a[..., 1] - b[..., 1]) + 1)
        return self.obstacle_count(a, b) / area

    @property
    def density(self) -> float:
        """Fraction of blocked cells in the whole map."""
        return float(self.occupancy.mean())

    def __repr__(self) -> str:
        return (f"Grid({self.width}x{self.height} cells, {self.resolution:g} m/cell, "
                f"{100 * self.density:.1f}% blocked)")


@numba.njit(cache=True, nogil=True)
def _integral_image(occ):
    """Summed-area table of ``occ`` (H, W) bool: (H+1, W+1) int64, one pass."""
    h, w = occ.shape
    s = np.zeros((h + 1, w + 1), dtype=np.int64)
    _integral_image_into(occ, s)
    return s


@numba.njit(cache=True, nogil=True)
def _integral_image_into(occ, s):
    """Fill ``s`` (H+1, W+1), zeros in row 0 and column 0, with the summed-area table of ``occ``
    in ``s``'s dtype (exact while every count is)."""
    h, w = occ.shape
    for y in range(h):
        run = 0
        for x in range(w):
            run += occ[y, x]
            s[y + 1, x + 1] = s[y, x + 1] + run


@numba.njit(cache=True, nogil=True)  # nogil: sweep rows are built in a thread
def _square_distance_field(blocked):
    """Distance in cells from each cell centre to the nearest blocked unit square."""
    h, w = blocked.shape
    big = float(h + w + 1)
    # Row pass: per cell, the 1-D distance (in cells, centre to centre) to the nearest blocked
    # cell in the same row; then g(d) = max(d - 0.5, 0) is the per-axis distance to its square.
    gx = np.empty((h, w), dtype=np.float64)
    for y in range(h):
        last = -1.0e9
        for x in range(w):
            if blocked[y, x]:
                last = x
            gx[y, x] = x - last
        last = 1.0e9
        for x in range(w - 1, -1, -1):
            if blocked[y, x]:
                last = x
            d = last - x
            if d < gx[y, x]:
                gx[y, x] = d
        for x in range(w):
            d = gx[y, x]
            gx[y, x] = max(d - 0.5, 0.0) if d < big else big
    # Column pass: min over rows y' of gx[y', x]^2 + g(|y' - y|)^2 with g(0) = 0 and g(k) =
    # |k| - 1/2 otherwise. For y' < y that is ((y - 1/2) - y')^2, for y' > y (y' - (y + 1/2))^2:
    # the lower envelope of the parabolas f(y') + (t - y')^2 (Felzenszwalb & Huttenlocher),
    # evaluated at the half-integers t = y -+ 1/2, gives them (it also offers each site at a cost
    # above its true one for the wrong side, which never wins the minimum), and y' = y adds
    # f(y). O(h) per column.
    out = np.empty((h, w), dtype=np.float64)
    f = np.empty(h, dtype=np.float64)
    v = np.empty(h, dtype=np.int64)
    z = np.empty(h + 1, dtype=np.float64)
    half = np.empty(h + 1, dtype=np.float64)  # half[i] = envelope at t = i - 1/2
    rows = np.arange(h).astype(np.float64)
    for x in range(w):
        for y in range(h):
            f[y] = gx[y, x] * gx[y, x]
        _parabola_envelope(rows, f, v, z)
        k = 0
        for i in range(h + 1):
            t = i - 0.5
            while z[k + 1] < t:
                k += 1
            p = v[k]
            best = (t - p) * (t - p) + f[p]
            if k + 1 <= h - 1 and z[k + 1] < np.inf:  # a neighbour within rounding of the cut
                p2 = v[k + 1]
                best = min(best, (t - p2) * (t - p2) + f[p2])
            half[i] = best
        for y in range(h):
            out[y, x] = math.sqrt(min(f[y], half[y], half[y + 1]))
    return out


@numba.njit(cache=True, nogil=True)
def _parabola_envelope(pos, f, v, z):
    """Lower envelope of the parabolas ``f[i] + (t - pos[i])^2`` (``pos`` increasing), as in
    :func:`_square_distance_field`: on return the envelope's sites are ``v[:k + 1]``, site ``v[j]``
    winning for ``z[j] <= t <= z[j + 1]``."""
    k = 0
    v[0] = 0
    z[0] = -np.inf
    z[1] = np.inf
    for q in range(1, pos.shape[0]):
        while True:  # z[0] = -inf ends the loop at k = 0 at the latest
            p = v[k]
            sct = ((f[q] + pos[q] * pos[q]) - (f[p] + pos[p] * pos[p])) / (2.0 * (pos[q] - pos[p]))
            if sct > z[k]:
                break
            k -= 1
        k += 1
        v[k] = q
        z[k] = sct
        z[k + 1] = np.inf


@numba.njit(cache=True, nogil=True)
def _subdivided_square_distance_field(blocked, s, scale, out):
    """Distance from each fine cell centre to the nearest blocked square, for the coarse map
    ``blocked`` (H, W) split into ``s x s`` fine cells, outside blocked, written to ``out``
    (H*s, W*s) as ``sqrt(d2) * scale`` (``scale`` = the fine cell side: metres) in ``out``'s
    dtype: the float64 product, then its cast, as NumPy would compute them.

    Fine units throughout (fine centres at integers), so every squared distance is a sum of
    two squared half-integers, exact in float64, and the minimum equals that of
    :func:`_square_distance_field` on the fine map bit for bit. Row pass: the fine column ``xf``
    in free coarse cell ``X`` of row ``Y`` is ``xf - (s Xl + s - 1/2)`` from the nearest blocked
    cell ``Xl`` on its left and ``(s Xr - 1/2) - xf`` from ``Xr`` on its right. Column pass: with
    ``f[Y]`` the squared row-pass value, the fine row ``yf`` of coarse row ``Yc`` has
    ``min(f[Yc], min_Y f[Y] + (yf - a_Y)^2, min_Y f[Y] + (yf - b_Y)^2)`` for the lower edges
    ``a_Y = s Y + s - 1/2`` and upper edges ``b_Y = s Y - 1/2``: each envelope also offers the
    rows on its wrong side, at more than their true cost, so they never win wrongly."""
    hc, wc = blocked.shape
    hf, wf = hc * s, wc * s
    gx = np.zeros((hc + 2, wf), dtype=np.float64)  # rows 0 and hc + 1: the outside, blocked
    left = np.empty(wc, dtype=np.int64)
    right = np.empty(wc, dtype=np.int64)
    for y in range(hc):
        last = -1
        for x in range(wc):
            if blocked[y, x]:
                last = x
            left[x] = last
        last = wc
        for x in range(wc - 1, -1, -1):
            if blocked[y, x]:
                last = x
            right[x] = last
        for xf in range(wf):
            x = xf // s
            if not blocked[y, x]:
                dl = float(xf - (s * left[x] + s - 1))
                dr = float(s * right[x] - xf)
                gx[y + 1, xf] = min(dl, dr) - 0.5
    n = hc + 2
    pa = np.empty(n, dtype=np.float64)
    pb = np.empty(n, dtype=np.float64)
    for i in range(n):
        pa[i] = s * (i - 1) + s - 0.5
        pb[i] = s * (i - 1) - 0.5
    f = np.empty(n, dtype=np.float64)
    va = np.empty(n, dtype=np.int64)
    za = np.empty(n + 1, dtype=np.float64)
    vb = np.empty(n, dtype=np.int64)
    zb = np.empty(n + 1, dtype=np.float64)
    for xf in range(wf):
        for i in range(n):
            f[i] = gx[i, xf] * gx[i, xf]
        _parabola_envelope(pa, f, va, za)
        _parabola_envelope(pb, f, vb, zb)
        ka = 0
        kb = 0
        for yf in range(hf):
            t = float(yf)
            while za[ka + 1] < t:
                ka += 1
            while zb[kb + 1] < t:
                kb += 1
            p = va[ka]
            best = (t - pa[p]) * (t - pa[p]) + f[p]
            p = vb[kb]
            best = min(best, (t - pb[p]) * (t - pb[p]) + f[p], f[yf // s + 1])
            out[yf, xf] = math.sqrt(best) * scale
