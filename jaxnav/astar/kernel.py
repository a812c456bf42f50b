"""The A* search as compiled numba kernels (CPU, ``nogil``), over cells or (cell, heading).

Graph: 8-connected grid, straight step 1 cell, diagonal step sqrt 2 cells (the caller scales by the
resolution). Directions ``k = 0..7`` are ``(dx, dy)`` = E, SE, S, SW, W, NW, N, NE, i.e. heading
``k * 45 deg`` from +x towards +y (the conventions of ``docs/architecture.md``). The occupancy is
padded with a ring of blocked cells so that neighbour tests need no bounds checks.

Search:

* priority ``f = g + w(n) * h(n)``, ``h`` the Euclidean distance to the goal in cells (eq. 4),
  ``w(n)`` the heuristic weight, times ``1 - ln P(n)`` with the per-node adaptive weight (eq. 2 + 5,
  P floored at one cell of its rectangle);
* **tie-breaking**: among equal ``f`` the larger ``g`` (the node farther along its path) is popped
  first; remaining exact ties go to the most recently pushed node (bucket queue) or to heap order
  (binary heap), both deterministic;
* a state is closed when popped and never reopened (with an effective weight <= 1 and no per-node
  factor the heuristic is consistent, so this is exact; weighted variants are the usual weighted A*
  without reopening);
* ``expanded`` counts states popped and expanded (their children generated); the goal, popped
  last, is not expanded and not counted.

Open list, two implementations with the same order:

* **binary heap** with decrease-key over flat int32 state ids (``pos`` holds each open state's heap
  slot), for any weight;
* **bucket queue** for consistent heuristics (effective weight <= 1, no per-node factor): f values
  of open states then lie in ``[f_min, f_min + (1 + w) sqrt 2]``, so a circular array of
  ``NB`` buckets ``1/INV`` cells wide covers them; each bucket is an intrusive doubly linked list
  and a pop takes the exact minimum (f, then larger g) of the first non-empty bucket. On 256x256
  random maps this is about 3x faster than the heap (fewer dependent loads per operation).

Per-state arrays (``stamp``, ``g``, queue links, ``parent``) are reused across queries through a
generation stamp: ``stamp[s] == 2*gen`` marks s open, ``2*gen + 1`` closed, anything else untouched
this query, so nothing is cleared between queries. ``parent`` holds an int8 direction (the step into
the cell, or with headings the parent's incoming direction), which is enough to walk back.

Kinematic variant: the state is ``(cell, incoming direction)``, id ``cell * 8 + d``; a transition
``d_in -> d_out`` is allowed iff ``allowed[d_in, d_out]`` (see :func:`turn_radius_table` for the
radius each transition needs). The start
has no incoming heading (every first step allowed) unless a start direction is given. Any state on
the goal cell ends the search.

Dominance pruning (headings only, exact): the successors of a state ``(c, d)`` depend on ``d`` only
through the set of steps allowed after it. Each cell keeps the union ``cmask`` of those sets over
its expanded states and the largest ``g`` ``cg`` among them; a state whose allowed set lies inside
``cmask`` with ``g >= cg`` can do nothing those states did not already do at no greater cost, so it
is neither pushed nor, if already queued, expanded. ``expanded`` counts the states actually
expanded; ``cells_expanded`` the distinct cells (the paper's "search space").

Array indices are cast to unsigned before indexing: numba then skips its negative-index wraparound
code, which made the inner loop about 15 % slower.
"""

from __future__ import annotations

import functools
import math
import threading
import weakref

import numba
import numpy as np
from numba import uint64 as _U

#: Direction k as (dx, dy) cells; heading k * 45 deg.
DX = np.array([1, 1, 0, -1, -1, -1, 0, 1], dtype=np.int64)
DY = np.array([0, 1, 1, 1, 0, -1, -1, -1], dtype=np.int64)
STEP = np.array([1.0 if k % 2 == 0 else math.sqrt(2.0) for k in range(8)])

#: Bucket queue: buckets per cell of f, and bucket count (a power of two). The window
#: NB / INV = 4 cells must exceed the largest f increase of one step, (1 + w) * sqrt 2 <= 2.83.
BUCKET_INV = 2048.0
BUCKET_COUNT = 8192

#: Workspaces up to this many states (per thread) are kept between queries; bigger ones are
#: allocated per call (np.zeros pages are only paid for where the search touches them).
CACHE_MAX_STATES = 1 << 22


def turn_radius_table() -> np.ndarray:
    """Radius (cells) a robot needs to take step ``d_in`` then step ``d_out``: ``(8, 8)`` float64.

    Definition (tangent arc): the robot follows the path's polyline through cell centres and rounds
    each vertex with a circular arc tangent to both steps that starts and ends no farther than half
    a step from the vertex (so the arcs of consecutive vertices never overlap). The largest such arc
    has radius ``R = (min(l_in, l_out) / 2) / tan(delta / 2)`` for a heading change ``delta``
    and step lengths ``l`` (1 or sqrt 2 cells). Straight on is ``inf``; reversing is 0. Per unit
    cell: 45 deg turns 1.207, diagonal-to-diagonal 90 deg 0.707, orthogonal 90 deg 0.5, 135 deg
    0.207.
    """
    out = np.empty((8, 8))
    for a in range(8):
        for b in range(8):
            turn = min((b - a) % 8, (a - b) % 8)  # multiples of 45 deg
            if turn == 0:
                out[a, b] = np.inf
            elif turn == 4:
                out[a, b] = 0.0
            else:
                half = min(STEP[a], STEP[b]) / 2.0
                out[a, b] = half / math.tan(turn * math.pi / 8.0)
    return out


_RADIUS = turn_radius_table()
_RADIUS.setflags(write=False)
#: The largest radius of any turning transition (45 deg turns): R_min above it forbids all turns.
MAX_TURN_RADIUS_CELLS = float(np.max(_RADIUS[np.isfinite(_RADIUS)]))


@functools.lru_cache(maxsize=64)
def _allowed(min_radius_cells: float) -> np.ndarray:
    out = (_RADIUS >= min_radius_cells * (1.0 - 1e-9)).astype(np.uint8)
    out.setflags(write=False)
    return out


@functools.lru_cache(maxsize=64)
def _masks(table_bytes: bytes) -> np.ndarray:
    t = np.frombuffer(table_bytes, dtype=np.uint8).reshape(8, 8)
    out = np.array([sum(int(t[d, k]) << k for k in range(8)) for d in range(8)], dtype=np.uint8)
    out.setflags(write=False)
    return out


def turn_masks(allowed: np.ndarray) -> np.ndarray:
    """``(8,)`` uint8: bit ``k`` of entry ``d`` set where step ``k`` may follow step ``d``."""
    return _masks(np.ascontiguousarray(allowed, dtype=np.uint8).tobytes())


def turn_allowed_table(min_radius_cells: float) -> np.ndarray:
    """``(8, 8)`` uint8, ``[d_in, d_out]``: 1 where the radius >= R_min (relative tol. 1e-9).

    Read-only and cached per radius.
    """
    return _allowed(float(min_radius_cells))


# ----------------------------------------------------------------------------- small pieces
@numba.njit(cache=True, nogil=True)
def _steps(wp):
    """Per direction: dx, dy, padded flat offset, cost (cells)."""
    dxs = np.empty(8, dtype=np.int64)
    dys = np.empty(8, dtype=np.int64)
    offs = np.empty(8, dtype=np.int64)
    cost = np.empty(8)
    for k in range(8):
        dxs[k] = 1 if (k == 0 or k == 1 or k == 7) else (-1 if (k == 3 or k == 4 or k == 5) else 0)
        dys[k] = 1 if (k == 1 or k == 2 or k == 3) else (-1 if (k == 5 or k == 6 or k == 7) else 0)
        offs[k] = dys[k] * wp + dxs[k]
        cost[k] = 1.0 if (k & 1) == 0 else math.sqrt(2.0)
    return dxs, dys, offs, cost


@numba.njit(cache=True, nogil=True)
def _adaptive(ii, x, y, gx, gy):
    """``1 - ln P`` for the rectangle of cells (x, y)..(gx, gy) (unpadded, inclusive), with P
    floored at one cell: ``P = max(N, 1) / area``."""
    x0 = min(x, gx)
    x1 = max(x, gx) + 1
    y0 = min(y, gy)
    y1 = max(y, gy) + 1
    cnt = ii[y1, x1] - ii[y0, x1] - ii[y1, x0] + ii[y0, x0]
    cnt = max(cnt, 1)
    area = (x1 - x0) * (y1 - y0)
    return 1.0 - math.log(cnt / area)


@numba.njit(cache=True, nogil=True)
def adaptive_factor_kernel(ii, cells, goal):
    """``1 - ln P`` for each cell of ``cells (N, 2)`` towards ``goal`` (the per-node formula)."""
    out = np.empty(cells.shape[0])
    for i in range(cells.shape[0]):
        out[i] = _adaptive(ii, cells[i, 0], cells[i, 1], goal[0], goal[1])
    return out


@numba.njit(cache=True, nogil=True)
def _grow(a, n):
    b = np.empty(2 * a.shape[0], dtype=a.dtype)
    b[:n] = a[:n]
    return b


@numba.njit(cache=True, nogil=True)
def _walk_back(par, end, offs, wp, sh):
    """Cells ``(N, 2)`` (unpadded x, y) from the start to state ``end``."""
    kmask = 7 if sh == 3 else 0
    m = 1
    s = end
    while par[_U(s)] >= 0:
        c = s >> sh
        d = (s & 7) if sh == 3 else par[_U(s)]
        s = ((c - offs[d]) << sh) | (par[_U(s)] & kmask)
        m += 1
    path = np.empty((m, 2), dtype=np.int64)
    s = end
    for i in range(m - 1, -1, -1):
        c = s >> sh
        path[i, 0] = c % wp - 1
        path[i, 1] = c // wp - 1
        if i > 0:
            d = (s & 7) if sh == 3 else par[_U(s)]
            s = ((c - offs[d]) << sh) | (par[_U(s)] & kmask)
    return path


# ----------------------------------------------------------------------------- bucket queue
@numba.njit(cache=True, nogil=True)
def astar_bucket_cells(free, wp, start, goal, w, corner_cut, stamp, g, pf, pn, pp, par, gen):
    """:func:`astar_bucket` specialised to cell states (no headings): the hot path of traditional
    and optimal A*, written out once more because a runtime ``kin`` flag cost ~10 %."""
    dxs, dys, offs, cost = _steps(wp)
    head = np.full(BUCKET_COUNT, -1, dtype=np.int32)
    bmask = BUCKET_COUNT - 1
    inv = BUCKET_INV
    inv_wp = 1.0 / wp
    gx = goal % wp
    gy = goal // wp
    so = 2 * gen
    sc = 2 * gen + 1
    hx = float(start % wp - gx)
    hy = float(start // wp - gy)
    f0 = w * math.sqrt(hx * hx + hy * hy)
    cur = int(f0 * inv)
    u0 = _U(start)
    stamp[u0] = so
    g[u0] = 0.0
    pf[u0] = f0
    pn[u0] = -1
    pp[u0] = -1
    par[u0] = -1
    head[_U(cur & bmask)] = start
    count = 1
    expanded = 0
    found = False
    while count > 0:
        hb = _U(cur & bmask)
        while head[hb] == -1:
            cur += 1
            hb = _U(cur & bmask)
        s = head[hb]
        bf = pf[_U(s)]
        bg = g[_U(s)]
        e = pn[_U(s)]
        while e != -1:
            ue = _U(e)
            fe = pf[ue]
            if fe < bf or (fe == bf and g[ue] > bg):
                s = e
                bf = fe
                bg = g[ue]
            e = pn[ue]
        us = _U(s)
        a = pp[us]
        b = pn[us]
        if a == -1:
            head[hb] = b
        else:
            pn[_U(a)] = b
        if b != -1:
            pp[_U(b)] = a
        count -= 1
        stamp[us] = sc
        if s == goal:
            found = True
            break
        expanded += 1
        # y = s // wp without an integer division (exact after the correction)
        y = int(s * inv_wp)
        x = s - y * wp
        if x < 0:
            y -= 1
            x += wp
        elif x >= wp:
            y += 1
            x -= wp
        for k in range(8):
            t = s + offs[k]
            if free[_U(t)] == 0:
                continue
            if (k & 1) == 1 and not corner_cut:
                if free[_U(s + offs[k - 1])] == 0 or free[_U(s + offs[(k + 1) & 7])] == 0:
                    continue
            ut = _U(t)
            ng = bg + cost[k]
            st = stamp[ut]
            if st == sc:
                continue
            if st == so:
                if ng >= g[ut]:
                    continue
                a = pp[ut]
                b = pn[ut]
                if a == -1:
                    bi = int(pf[ut] * inv)
                    if bi < cur:
                        bi = cur
                    head[_U(bi & bmask)] = b
                else:
                    pn[_U(a)] = b
                if b != -1:
                    pp[_U(b)] = a
                count -= 1
            dx = float(x + dxs[k] - gx)
            dy = float(y + dys[k] - gy)
            f = ng + w * math.sqrt(dx * dx + dy * dy)
            stamp[ut] = so
            g[ut] = ng
            pf[ut] = f
            par[ut] = k
            bi = int(f * inv)
            if bi < cur:
                bi = cur
            hb2 = _U(bi & bmask)
            h0 = head[hb2]
            pn[ut] = h0
            pp[ut] = -1
            if h0 != -1:
                pp[_U(h0)] = t
            head[hb2] = t
            count += 1
    if not found:
        return False, expanded, expanded, np.empty((0, 2), dtype=np.int64)
    return True, expanded, expanded, _walk_back(par, goal, offs, wp, 0)


@numba.njit(cache=True, nogil=True)
def astar_bucket(free, wp, start, goal, w, corner_cut, kin, allowed, amask, start_dir, stamp, g,
                 pf, pn, pp, par, cstamp, cmask, cg, gen):
    """A* with the bucket queue; needs a consistent heuristic (``0 <= w <= 1``).

    Args:
        free: uint8 ``(Hp*Wp,)`` padded occupancy, 1 = free, a ring of 0 around the map.
        wp: padded width ``W + 2``.
        start, goal: padded flat cell indices.
        w: heuristic weight, ``0 <= w <= 1``.
        corner_cut: allow diagonal steps beside blocked orthogonal cells.
        kin: search (cell, incoming direction) states with the turn table ``allowed``
            (uint8 ``(8, 8)``, ``[d_in, d_out]``); ``start_dir`` -1 = no start heading.
        stamp, g, pf, pn, pp, par: workspace (int32, float64, float64, int32, int32, int8), at
            least ``Hp*Wp`` states long (``8*Hp*Wp`` with ``kin``).
        gen: this query's generation (>= 1).
    Returns:
        ``(found, expanded, cells_expanded, path)``: states expanded, distinct cells among them,
        and the path ``(N, 2)`` int64 unpadded cells start..goal (empty when not found).
    """
    dxs, dys, offs, cost = _steps(wp)
    sh = 3 if kin else 0
    kmask = 7 if kin else 0
    head = np.full(BUCKET_COUNT, -1, dtype=np.int32)
    bmask = BUCKET_COUNT - 1
    inv = BUCKET_INV
    gx = goal % wp
    gy = goal // wp
    so = 2 * gen
    sc = 2 * gen + 1
    hx = float(start % wp - gx)
    hy = float(start // wp - gy)
    f0 = w * math.sqrt(hx * hx + hy * hy)
    cur = int(f0 * inv)
    s0 = (start << sh) | (start_dir if (kin and start_dir >= 0) else 0)
    u0 = _U(s0)
    stamp[u0] = so
    g[u0] = 0.0
    pf[u0] = f0
    pn[u0] = -1
    pp[u0] = -1
    par[u0] = -1
    head[_U(cur & bmask)] = s0
    count = 1
    expanded = 0
    cells_expanded = 0
    end = -1
    wpu = _U(wp)
    while count > 0:
        hb = _U(cur & bmask)
        while head[hb] == -1:
            cur += 1
            hb = _U(cur & bmask)
        # exact minimum of the bucket: f, then larger g
        s = head[hb]
        bf = pf[_U(s)]
        bg = g[_U(s)]
        e = pn[_U(s)]
        while e != -1:
            ue = _U(e)
            fe = pf[ue]
            if fe < bf or (fe == bf and g[ue] > bg):
                s = e
                bf = fe
                bg = g[ue]
            e = pn[ue]
        us = _U(s)
        a = pp[us]
        b = pn[us]
        if a == -1:
            head[hb] = b
        else:
            pn[_U(a)] = b
        if b != -1:
            pp[_U(b)] = a
        count -= 1
        c = s >> sh
        if c == goal:
            stamp[us] = sc
            end = s
            break
        stamp[us] = sc
        din = s & 7
        any_turn = (not kin) or (s == s0 and start_dir < 0)
        uc = _U(c)
        if kin:
            am = 255 if any_turn else int(amask[din])
            if cstamp[uc] == gen:
                cm = int(cmask[uc])
                if (am & (255 - cm)) == 0 and cg[uc] <= bg:
                    continue  # dominated: states of this cell already expanded cover it
                cmask[uc] = cm | am
                if bg > cg[uc]:
                    cg[uc] = bg
            else:
                cstamp[uc] = gen
                cmask[uc] = am
                cg[uc] = bg
                cells_expanded += 1
        expanded += 1
        x = int(uc % wpu)
        y = int(uc // wpu)
        for k in range(8):
            if not any_turn and allowed[din, k] == 0:
                continue
            tc = c + offs[k]
            if free[_U(tc)] == 0:
                continue
            if (k & 1) == 1 and not corner_cut:
                if free[_U(c + offs[k - 1])] == 0 or free[_U(c + offs[(k + 1) & 7])] == 0:
                    continue
            if kin:
                utc = _U(tc)
                if (cstamp[utc] == gen and (int(amask[k]) & (255 - int(cmask[utc]))) == 0
                        and cg[utc] <= bg + cost[k]):
                    continue  # dominated before it is even pushed
            t = (tc << sh) | (k & kmask)
            ut = _U(t)
            ng = bg + cost[k]
            st = stamp[ut]
            if st == sc:
                continue
            if st == so:
                if ng >= g[ut]:
                    continue
                # unlink t from its bucket (which is max(int(f * inv), cur))
                a = pp[ut]
                b = pn[ut]
                if a == -1:
                    bi = int(pf[ut] * inv)
                    bi = max(bi, cur)
                    head[_U(bi & bmask)] = b
                else:
                    pn[_U(a)] = b
                if b != -1:
                    pp[_U(b)] = a
                count -= 1
            dx = float(x + dxs[k] - gx)
            dy = float(y + dys[k] - gy)
            f = ng + w * math.sqrt(dx * dx + dy * dy)
            stamp[ut] = so
            g[ut] = ng
            pf[ut] = f
            par[ut] = din if kin else k
            bi = int(f * inv)
            bi = max(bi, cur)
            hb2 = _U(bi & bmask)
            h0 = head[hb2]
            pn[ut] = h0
            pp[ut] = -1
            if h0 != -1:
                pp[_U(h0)] = t
            head[hb2] = t
            count += 1
    if not kin:
        cells_expanded = expanded
    if end < 0:
        return False, expanded, cells_expanded, np.empty((0, 2), dtype=np.int64)
    return True, expanded, cells_expanded, _walk_back(par, end, offs, wp, sh)


# ----------------------------------------------------------------------------- binary heap
@numba.njit(cache=True, nogil=True)
def _sift_up(hs, hf, hg, pos, i):
    s = hs[i]
    f = hf[i]
    gg = hg[i]
    while i > 0:
        p = (i - 1) >> 1
        fp = hf[p]
        if f < fp or (f == fp and gg > hg[p]):
            hs[i] = hs[p]
            hf[i] = fp
            hg[i] = hg[p]
            pos[_U(hs[i])] = i
            i = p
        else:
            break
    hs[i] = s
    hf[i] = f
    hg[i] = gg
    pos[_U(s)] = i


@numba.njit(cache=True, nogil=True)
def _sift_down(hs, hf, hg, pos, n, i):
    s = hs[i]
    f = hf[i]
    gg = hg[i]
    while True:
        c = 2 * i + 1
        if c >= n:
            break
        if c + 1 < n and (hf[c + 1] < hf[c] or (hf[c + 1] == hf[c] and hg[c + 1] > hg[c])):
            c += 1
        fc = hf[c]
        if fc < f or (fc == f and hg[c] > gg):
            hs[i] = hs[c]
            hf[i] = fc
            hg[i] = hg[c]
            pos[_U(hs[i])] = i
            i = c
        else:
            break
    hs[i] = s
    hf[i] = f
    hg[i] = gg
    pos[_U(s)] = i


@numba.njit(cache=True, nogil=True)
def astar_heap(free, wp, start, goal, w, node_adaptive, ii, corner_cut, kin, allowed, amask,
               start_dir, stamp, g, pos, par, cstamp, cmask, cg, gen):
    """A* with a binary heap (any weight, optional per-node adaptive factor).

    Arguments as :func:`astar_bucket`, plus ``node_adaptive`` (multiply the weight by
    ``1 - ln P(node)``) with ``ii`` the int64 ``(H+1, W+1)`` integral image of the unpadded map, and
    ``pos`` (int32) the heap slot of each open state instead of the bucket links.
    """
    dxs, dys, offs, cost = _steps(wp)
    sh = 3 if kin else 0
    kmask = 7 if kin else 0
    cap = 4096
    hs = np.empty(cap, dtype=np.int32)
    hf = np.empty(cap)
    hg = np.empty(cap)
    gx = goal % wp
    gy = goal // wp
    so = 2 * gen
    sc = 2 * gen + 1
    sx = start % wp
    sy = start // wp
    hx = float(sx - gx)
    hy = float(sy - gy)
    wn = w * _adaptive(ii, sx - 1, sy - 1, gx - 1, gy - 1) if node_adaptive else w
    s0 = (start << sh) | (start_dir if (kin and start_dir >= 0) else 0)
    u0 = _U(s0)
    stamp[u0] = so
    g[u0] = 0.0
    par[u0] = -1
    hs[0] = s0
    hf[0] = wn * math.sqrt(hx * hx + hy * hy)
    hg[0] = 0.0
    pos[u0] = 0
    n = 1
    expanded = 0
    cells_expanded = 0
    end = -1
    wpu = _U(wp)
    while n > 0:
        s = hs[0]
        gs = hg[0]
        n -= 1
        if n > 0:
            hs[0] = hs[n]
            hf[0] = hf[n]
            hg[0] = hg[n]
            _sift_down(hs, hf, hg, pos, n, 0)
        us = _U(s)
        c = s >> sh
        if c == goal:
            stamp[us] = sc
            end = s
            break
        stamp[us] = sc
        din = s & 7
        any_turn = (not kin) or (s == s0 and start_dir < 0)
        uc = _U(c)
        if kin:
            am = 255 if any_turn else int(amask[din])
            if cstamp[uc] == gen:
                cm = int(cmask[uc])
                if (am & (255 - cm)) == 0 and cg[uc] <= gs:
                    continue  # dominated: states of this cell already expanded cover it
                cmask[uc] = cm | am
                if gs > cg[uc]:
                    cg[uc] = gs
            else:
                cstamp[uc] = gen
                cmask[uc] = am
                cg[uc] = gs
                cells_expanded += 1
        expanded += 1
        x = int(uc % wpu)
        y = int(uc // wpu)
        for k in range(8):
            if not any_turn and allowed[din, k] == 0:
                continue
            tc = c + offs[k]
            if free[_U(tc)] == 0:
                continue
            if (k & 1) == 1 and not corner_cut:
                if free[_U(c + offs[k - 1])] == 0 or free[_U(c + offs[(k + 1) & 7])] == 0:
                    continue
            if kin:
                utc = _U(tc)
                if (cstamp[utc] == gen and (int(amask[k]) & (255 - int(cmask[utc]))) == 0
                        and cg[utc] <= gs + cost[k]):
                    continue  # dominated before it is even pushed
            t = (tc << sh) | (k & kmask)
            ut = _U(t)
            ng = gs + cost[k]
            st = stamp[ut]
            if st == sc:
                continue
            if st == so and ng >= g[ut]:
                continue
            tx = x + dxs[k]
            ty = y + dys[k]
            dx = float(tx - gx)
            dy = float(ty - gy)
            wt = w * _adaptive(ii, tx - 1, ty - 1, gx - 1, gy - 1) if node_adaptive else w
            f = ng + wt * math.sqrt(dx * dx + dy * dy)
            g[ut] = ng
            par[ut] = din if kin else k
            if st == so:
                pt = pos[ut]
                hf[pt] = f
                hg[pt] = ng
                _sift_up(hs, hf, hg, pos, pt)
            else:
                stamp[ut] = so
                if n == hs.shape[0]:
                    hs = _grow(hs, n)
                    hf = _grow(hf, n)
                    hg = _grow(hg, n)
                hs[n] = t
                hf[n] = f
                hg[n] = ng
                n += 1
                _sift_up(hs, hf, hg, pos, n - 1)
    if not kin:
        cells_expanded = expanded
    if end < 0:
        return False, expanded, cells_expanded, np.empty((0, 2), dtype=np.int64)
    return True, expanded, cells_expanded, _walk_back(par, end, offs, wp, sh)


@numba.njit(cache=True, nogil=True)
def _closed_mask(stamp, gen, ncells, per_cell, wp, h, w):
    out = np.zeros((h, w), dtype=np.bool_)
    sc = 2 * gen + 1
    for c in range(ncells):
        for d in range(per_cell):
            if stamp[c * per_cell + d] == sc:
                out[c // wp - 1, c % wp - 1] = True
    return out


# ----------------------------------------------------------------------------- Python side
class Workspace:
    """Per-thread search buffers, reused across queries through a generation stamp.

    Per state: ``stamp`` int32, ``g`` float64, ``pos`` int32 (heap slot / bucket ``next``),
    ``par`` int8, and for the bucket queue ``pf`` float64 and ``pp`` int32. Per cell, with headings
    only: ``cstamp`` int32, ``cmask`` uint8, ``cg`` float64 (the dominance record). The generation
    only grows (a reset would make old stamps match again), so arrays can be replaced one by one.
    """

    _DTYPES = {"stamp": np.int32, "cstamp": np.int32, "pos": np.int32, "pp": np.int32,
               "par": np.int8, "cmask": np.uint8, "g": np.float64, "pf": np.float64,
               "cg": np.float64}
    _STAMPS = ("stamp", "cstamp")

    def __init__(self):
        self.gen = 0
        self.arrays: dict[str, np.ndarray] = {}

    def begin(self) -> int:
        """A new query's generation (>= 1)."""
        self.gen += 1
        if self.gen >= 2**30 - 1:
            for k in self._STAMPS:
                if k in self.arrays:
                    self.arrays[k][:] = 0
            self.gen = 1
        return self.gen

    def get(self, name: str, n: int) -> np.ndarray:
        """Array ``name`` with at least ``n`` entries (stamps zero where never used)."""
        a = self.arrays.get(name)
        if a is not None and a.shape[0] >= n:
            return a
        dtype = self._DTYPES[name]
        if n > CACHE_MAX_STATES:
            # Too big to keep: fresh and zeroed (calloc'd pages are paid only where touched).
            return np.zeros(n, dtype) if name in self._STAMPS else np.empty(n, dtype)
        size = min(max(n, 2 * (0 if a is None else a.shape[0])), CACHE_MAX_STATES)
        a = np.zeros(size, dtype) if name in self._STAMPS else np.empty(size, dtype)
        self.arrays[name] = a
        return a


_local = threading.local()
_padded_cache: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
_padded_lock = threading.Lock()
_NO_TURNS = np.ones((8, 8), dtype=np.uint8)
_NO_MASK = np.full(8, 255, dtype=np.uint8)
_EMPTY_II = np.zeros((1, 1), dtype=np.int64)
_DUMMY_I32 = np.zeros(1, dtype=np.int32)
_DUMMY_U8 = np.zeros(1, dtype=np.uint8)
_DUMMY_F64 = np.zeros(1)


def workspace() -> Workspace:
    """This thread's workspace."""
    ws = getattr(_local, "ws", None)
    if ws is None:
        ws = _local.ws = Workspace()
    return ws


def padded_free(grid) -> np.ndarray:
    """uint8 ``((H+2)*(W+2),)``: 1 = free, with a blocked ring; cached per Grid."""
    with _padded_lock:
        arr = _padded_cache.get(grid)
    if arr is None:
        p = np.zeros((grid.height + 2, grid.width + 2), dtype=np.uint8)
        p[1:-1, 1:-1] = ~grid.occupancy
        arr = p.ravel()
        arr.setflags(write=False)
        with _padded_lock:
            _padded_cache[grid] = arr
    return arr


def uses_bucket_queue(weight: float, node_adaptive: bool) -> bool:
    """Whether the search can use the bucket queue (the heuristic is then consistent)."""
    return (not node_adaptive) and 0.0 <= weight <= 1.0


def search(grid, start, goal, *, corner_cutting: bool, weight: float, node_adaptive: bool,
           turn_allowed: np.ndarray | None = None, start_dir: int = -1,
           record_expanded: bool = False, queue: str = "auto"):
    """One search on ``grid`` from cell ``start`` to ``goal`` (x, y), both assumed free.

    Args:
        weight: heuristic weight (times the per-query adaptive factor, if any).
        node_adaptive: multiply the weight by ``1 - ln P(node)`` per node.
        turn_allowed: uint8 ``(8, 8)`` turn table; None = cell states, no turn constraint.
        start_dir: direction 0..7 the robot faces at the start, -1 = free (with turn_allowed).
        record_expanded: also return the ``(H, W)`` bool mask of expanded cells.
        queue: ``"auto"`` (bucket queue when the heuristic is consistent, else heap), ``"heap"``
            or ``"bucket"`` (tests use these to check both against the same reference).
    Returns:
        ``(found, expanded, expanded_cells, cells (N, 2) int64, expanded_mask or None)``:
        states expanded, distinct grid cells among them (equal without headings), the path.
    """
    free = padded_free(grid)
    wp = grid.width + 2
    sp = (int(start[1]) + 1) * wp + int(start[0]) + 1
    gp = (int(goal[1]) + 1) * wp + int(goal[0]) + 1
    ncells = free.shape[0]
    kin = turn_allowed is not None
    per_cell = 8 if kin else 1
    allowed = turn_allowed if kin else _NO_TURNS
    if queue == "auto":
        bucket = uses_bucket_queue(weight, node_adaptive)
    elif queue in ("heap", "bucket"):
        bucket = queue == "bucket"
        if bucket and not uses_bucket_queue(weight, node_adaptive):
            raise ValueError("the bucket queue needs 0 <= weight <= 1 and no per-node factor")
    else:
        raise ValueError(f"queue must be 'auto', 'heap' or 'bucket', got {queue!r}")
    ws = workspace()
    gen = ws.begin()
    n = per_cell * ncells
    stamp, g, pos, par = (ws.get(k, n) for k in ("stamp", "g", "pos", "par"))
    if kin:
        amask = turn_masks(allowed)
        cstamp, cmask, cg = ws.get("cstamp", ncells), ws.get("cmask", ncells), ws.get("cg", ncells)
    else:
        amask, cstamp, cmask, cg = _NO_MASK, _DUMMY_I32, _DUMMY_U8, _DUMMY_F64
    if bucket and not kin:
        out = astar_bucket_cells(free, wp, sp, gp, float(weight), bool(corner_cutting), stamp, g,
                                 ws.get("pf", n), pos, ws.get("pp", n), par, gen)
    elif bucket:
        out = astar_bucket(free, wp, sp, gp, float(weight), bool(corner_cutting), kin, allowed,
                           amask, int(start_dir), stamp, g, ws.get("pf", n), pos, ws.get("pp", n),
                           par, cstamp, cmask, cg, gen)
    else:
        ii = grid.integral_image if node_adaptive else _EMPTY_II
        out = astar_heap(free, wp, sp, gp, float(weight), bool(node_adaptive), ii,
                         bool(corner_cutting), kin, allowed, amask, int(start_dir), stamp, g, pos,
                         par, cstamp, cmask, cg, gen)
    found, expanded, cells_expanded, path = out
    mask = None
    if record_expanded:
        mask = _closed_mask(stamp, gen, ncells, per_cell, wp, grid.height, grid.width)
        if found:  # the goal is popped (closed) but not expanded
            mask[int(goal[1]), int(goal[0])] = False
    return bool(found), int(expanded), int(cells_expanded), path, mask
