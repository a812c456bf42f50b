"""Exact line of sight: the jitted, vmapped JAX kernel against the float64 NumPy reference on random
maps and segments (near-touches excluded by a tolerance check), the closed-square boundary rule on
hand-built maps and on exactly computable corner passes, jit against no-jit, and compile-once."""

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxnav.geometry import segment_box_distance
from jaxnav.sim.clearance import row_blocked_neighbours
from jaxnav.sim.sensing import line_of_sight, line_of_sight_numpy, sees

H, W = 12, 17
SEEDS = range(30)
RESOLUTIONS = (1.0, 0.25)
EPS = 1e-6  # m: queries this close to a touch may go either way

_batched = jax.jit(jax.vmap(line_of_sight, in_axes=(0, 0, None, None)))


def _random_map(seed, fraction=0.25):
    return np.random.default_rng(seed).random((H, W)) < fraction


def _segments(rng, occ, res):
    """Random segments (N, 2, 2), m, as float32 values: general, horizontal, vertical, diagonal
    through cell corners nudged off them, zero-length, ends in blocked cells, leaving the map."""
    lo, hi = np.array([-0.5, -0.5]) * res, np.array([W + 0.5, H + 0.5]) * res
    inner_hi = np.array([W, H]) * res
    segs = []
    a = rng.uniform(0, inner_hi, (40, 2))
    segs.append(np.stack([a, rng.uniform(0, inner_hi, (40, 2))], 1))  # general
    a = rng.uniform(0, inner_hi, (15, 2))
    b = np.stack([rng.uniform(0, inner_hi[0], 15), a[:, 1]], 1)
    segs.append(np.stack([a, b], 1))  # horizontal
    a = rng.uniform(0, inner_hi, (15, 2))
    b = np.stack([a[:, 0], rng.uniform(0, inner_hi[1], 15)], 1)
    segs.append(np.stack([a, b], 1))  # vertical
    # Diagonals from cell centres (through cell corners), nudged off the corners by 1e-3 cell.
    c = (rng.integers(0, [W, H], (30, 2)) + 0.5) * res
    k = rng.integers(1, 6, (30, 1)) * rng.choice([-1, 1], (30, 2))
    nudge = rng.choice([-1e-3, 1e-3], (30, 1)) * res * np.sign(k)[:, ::-1] * np.array([1, -1])
    segs.append(np.stack([c + nudge, c + k * res + nudge], 1))
    a = rng.uniform(0, inner_hi, (10, 2))
    segs.append(np.stack([a, a], 1))  # zero-length
    ys, xs = np.nonzero(occ)
    pick = rng.integers(0, len(xs), 10)
    a = (np.stack([xs[pick], ys[pick]], 1) + rng.uniform(0.1, 0.9, (10, 2))) * res
    segs.append(np.stack([a, rng.uniform(0, inner_hi, (10, 2))], 1))  # one end blocked
    a = rng.uniform(0, inner_hi, (10, 2))
    segs.append(np.stack([a, rng.uniform(lo, hi, (10, 2))], 1))  # may leave the map
    out = rng.uniform(lo, hi, (10, 2))
    out[:, 0] = np.where(rng.random(10) < 0.5, -0.3 * res, (W + 0.3) * res)
    segs.append(np.stack([rng.uniform(0, inner_hi, (10, 2)), out], 1))  # leaves the map
    return np.concatenate(segs).astype(np.float32)


def _ambiguous(occ, res, a, b):
    """True when moving the blocked squares' edges and the map's edge by ``EPS`` could change
    the answer: neither robustly blocked nor robustly clear."""
    ext = np.array([W, H]) * res
    pmin, pmax = np.minimum(a, b), np.maximum(a, b)
    if np.any(pmin < -EPS) or np.any(pmax > ext + EPS):
        return False  # clearly leaves the map
    edge_clear = bool(np.all(pmin > EPS) and np.all(pmax < ext - EPS))
    near = False
    c0 = np.floor(pmin / res).astype(int) - 1
    c1 = np.floor(pmax / res).astype(int) + 1
    for y, x in zip(*np.nonzero(occ)):
        if not (c0[0] <= x <= c1[0] and c0[1] <= y <= c1[1]):
            continue  # a cell away from the bounding box
        x0, y0, x1, y1 = x * res, y * res, (x + 1) * res, (y + 1) * res
        if segment_box_distance(a[0], a[1], b[0], b[1], x0 + EPS, y0 + EPS, x1 - EPS,
                                y1 - EPS) == 0.0:
            return False  # clearly crosses a blocked square
        if segment_box_distance(a[0], a[1], b[0], b[1], x0, y0, x1, y1) <= EPS:
            near = True
    return near or not edge_clear


@pytest.mark.parametrize("res", RESOLUTIONS)
def test_random_maps_match_numpy_reference(res):
    checked = excluded = clear = 0
    for seed in SEEDS:
        rng = np.random.default_rng(1000 + seed)
        occ = _random_map(seed)
        _, right = row_blocked_neighbours(occ)
        segs = _segments(rng, occ, res)
        got = np.asarray(_batched(jnp.asarray(segs[:, 0]), jnp.asarray(segs[:, 1]),
                                  jnp.asarray(right), jnp.float32(res)))
        for (a, b), g in zip(segs.astype(np.float64), got):
            if _ambiguous(occ, res, a, b):
                excluded += 1
                continue
            want = line_of_sight_numpy(occ, res, a, b)
            assert bool(g) == want, (seed, res, a.tolist(), b.tolist())
            checked += 1
            clear += want
    assert excluded < 0.01 * checked
    assert 0.05 * checked < clear < 0.95 * checked  # both outcomes exercised


@pytest.mark.parametrize("res", RESOLUTIONS)
def test_exact_corner_passes_follow_closed_square_rule(res):
    """Centre-to-centre segments along the axes and the diagonals (slopes +-1, +-2, +-1/2) pass
    exactly along cell edges and through corners; the arithmetic is exact there, so kernel and
    reference agree with no exclusion, touches included."""
    offsets = [(k * sx, k * sy * m) for k in (1, 2, 3, 5) for sx in (-1, 1) for sy in (-1, 1)
               for m in (0, 1)] + [(0, k) for k in (-3, 1, 4)]
    offsets += [(2 * sx, sy) for sx in (-1, 1) for sy in (-1, 1)]
    offsets += [(sx, 2 * sy) for sx in (-1, 1) for sy in (-1, 1)]
    touched_blocked = 0
    for seed in range(10):
        occ = _random_map(seed)
        _, right = row_blocked_neighbours(occ)
        rng = np.random.default_rng(seed)
        c = rng.integers(0, [W, H], (len(offsets), 2))
        a = (c + 0.5) * res
        b = (c + np.array(offsets) + 0.5) * res
        for edge in (False, True):  # centre-to-centre, then corner-to-corner
            aa, bb = (a - 0.5 * res, b - 0.5 * res) if edge else (a, b)
            got = np.asarray(_batched(jnp.asarray(aa, jnp.float32), jnp.asarray(bb, jnp.float32),
                                      jnp.asarray(right), jnp.float32(res)))
            for p, q, g in zip(aa, bb, got):
                want = line_of_sight_numpy(occ, res, p, q)
                assert bool(g) == want, (seed, res, p.tolist(), q.tolist())
                touched_blocked += _ambiguous(occ, res, p, q) and not want
    assert touched_blocked > 0  # some queries were decided by a touch alone


def _grid(blocked, h=5, w=5):
    occ = np.zeros((h, w), bool)
    for x, y in blocked:
        occ[y, x] = True
    return occ


_single = jax.jit(line_of_sight)


def _los(occ, a, b, res=1.0):
    _, right = row_blocked_neighbours(occ)
    got = bool(_single(jnp.asarray(a, jnp.float32), jnp.asarray(b, jnp.float32),
                       jnp.asarray(right), jnp.float32(res)))
    assert got == line_of_sight_numpy(occ, res, a, b)
    return got


def test_wall_blocks_and_gap_lets_through():
    wall = _grid([(2, y) for y in range(5)])
    assert not _los(wall, (0.5, 2.5), (4.5, 2.5))
    assert not _los(wall, (0.5, 0.7), (4.5, 3.9))
    gap = _grid([(2, y) for y in (0, 1, 3, 4)])
    assert _los(gap, (0.5, 2.5), (4.5, 2.5))
    assert _los(gap, (0.5, 2.2), (4.5, 2.8))
    assert not _los(gap, (0.5, 1.5), (4.5, 4.5))  # slants into the wall's blocked cells
    # Scaled to 0.25 m cells, the same.
    assert _los(gap, (0.125, 0.625), (1.125, 0.625), res=0.25)
    assert not _los(wall, (0.125, 0.625), (1.125, 0.625), res=0.25)


def test_corner_graze_blocks_and_near_miss_does_not():
    occ = _grid([(1, 1)])
    # From the centre of (0, 1) to that of (1, 2) through the corner (1, 2) of the blocked (1, 1).
    assert not _los(occ, (0.5, 1.5), (1.5, 2.5))
    assert _los(occ, (0.5, 1.501), (1.499, 2.5))  # a hair above the corner
    assert not _los(occ, (0.5, 1.499), (1.501, 2.5))  # a hair into the blocked cell
    # Two blocked cells touching at a corner: no slipping through between them.
    diag = _grid([(1, 0), (0, 1)])
    assert not _los(diag, (0.5, 0.5), (1.5, 1.5))
    assert _los(diag, (1.5, 1.5), (2.5, 2.5))
    # Along a blocked cell's edge counts as touching it.
    assert not _los(occ, (0.5, 2.0), (3.5, 2.0))
    assert _los(occ, (0.5, 2.01), (3.5, 2.01))


def test_degenerate_segments():
    occ = _grid([(1, 1)])
    assert _los(occ, (2.5, 2.5), (2.5, 2.5))  # zero length, free cell
    assert not _los(occ, (1.5, 1.5), (1.5, 1.5))  # zero length, blocked cell
    assert not _los(occ, (1.5, 2.0), (1.5, 2.0))  # on the blocked cell's edge
    assert _los(occ, (3.0, 3.0), (3.0, 3.0))  # on a corner of four free cells
    assert not _los(occ, (-0.5, 2.5), (2.5, 2.5))  # starts outside
    assert not _los(occ, (2.5, 2.5), (2.5, 5.5))  # leaves the map
    assert not _los(occ, (0.0, 3.5), (3.5, 3.5))  # on the map's edge
    assert _los(occ, (2.5, 0.5), (2.5, 4.5))  # vertical, free column
    assert not _los(occ, (1.5, 0.5), (1.5, 4.5))  # vertical, through the blocked cell
    assert _los(occ, (0.5, 3.5), (4.5, 3.5 + 1e-30))  # all but horizontal
    assert _los(occ, (2.5, 0.5), (2.5 + 1e-30, 4.5))  # all but vertical


def test_no_nan_or_crash_on_exact_boundaries():
    occ = _random_map(3)
    _, right = row_blocked_neighbours(occ)
    pts = np.stack(np.meshgrid(np.arange(0, W + 1, 0.5), np.arange(0, H + 1, 0.5)), -1)
    pts = pts.reshape(-1, 2).astype(np.float32)
    rng = np.random.default_rng(0)
    a, b = pts[rng.integers(0, len(pts), 500)], pts[rng.integers(0, len(pts), 500)]
    got = np.asarray(_batched(jnp.asarray(a), jnp.asarray(b), jnp.asarray(right),
                              jnp.float32(1.0)))
    assert got.dtype == bool and got.shape == (500,)
    agree = np.mean([bool(g) == line_of_sight_numpy(occ, 1.0, p, q)
                     for p, q, g in zip(a, b, got)])
    assert agree == 1.0  # half-cell grid points: exact in float32, so even touches agree


def test_jit_equals_no_jit_and_sees():
    occ = _random_map(7)
    _, right = row_blocked_neighbours(occ)
    segs = _segments(np.random.default_rng(7), occ, 0.25)
    a, b = jnp.asarray(segs[:, 0]), jnp.asarray(segs[:, 1])
    right_j, res = jnp.asarray(right), jnp.float32(0.25)
    eager = np.asarray(jax.vmap(line_of_sight, in_axes=(0, 0, None, None))(a, b, right_j, res))
    np.testing.assert_array_equal(np.asarray(_batched(a, b, right_j, res)), eager)
    for i in range(0, len(segs), 40):  # unbatched, unjitted
        assert bool(line_of_sight(a[i], b[i], right_j, res)) == eager[i]
    obs, targets = segs[0, 0], segs[:25, 1]
    want = np.array([line_of_sight_numpy(occ, 0.25, obs, t) for t in targets])
    np.testing.assert_array_equal(np.asarray(jax.jit(sees)(obs, targets, right_j, res)), want)


def test_compiles_once_across_inputs():
    chex.clear_trace_counter()
    counted = chex.assert_max_traces(line_of_sight, n=1)
    f = jax.jit(counted)
    rng = np.random.default_rng(1)
    for seed in range(4):
        occ = _random_map(seed)
        _, right = row_blocked_neighbours(occ)
        res = (1.0, 0.25, 0.1, 0.5)[seed]
        a, b = rng.uniform(0, 3, (2, 2)).astype(np.float32)
        f(jnp.asarray(a), jnp.asarray(b), jnp.asarray(right), jnp.float32(res)).block_until_ready()
    assert f._cache_size() == 1


@pytest.mark.parametrize("rows", [1, 3, 6, H - 1])
def test_row_window_equals_full_scan_where_it_fits(rows):
    """A window of ``rows`` rows gives the full scan's answer on every segment whose touched rows
    it holds, and "not in sight" on every other one (the caller sizes it to the sensor range)."""
    win = jax.jit(jax.vmap(lambda a, b, r, s: line_of_sight(a, b, r, s, rows),
                           in_axes=(0, 0, None, None)))
    seen_fit = seen_not = False
    for seed in range(6):
        occ = _random_map(seed)
        _, right = row_blocked_neighbours(occ)
        res = RESOLUTIONS[seed % 2]
        segs = _segments(np.random.default_rng(100 + seed), occ, res)
        a, b = jnp.asarray(segs[:, 0]), jnp.asarray(segs[:, 1])
        full = np.asarray(_batched(a, b, jnp.asarray(right), jnp.float32(res)))
        got = np.asarray(win(a, b, jnp.asarray(right), jnp.float32(res)))
        ymin = np.minimum(segs[:, 0, 1], segs[:, 1, 1]) / res
        ymax = np.maximum(segs[:, 0, 1], segs[:, 1, 1]) / res
        span = np.floor(ymax) - np.maximum(np.ceil(ymin) - 1, 0) + 1  # rows touched
        fits = span <= rows
        seen_fit, seen_not = seen_fit or fits.any(), seen_not or (~fits).any()
        np.testing.assert_array_equal(got[fits], full[fits])
        assert not got[~fits].any()
    assert seen_fit and seen_not
