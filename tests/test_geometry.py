"""jaxnav.geometry against brute force NumPy."""

import numpy as np
import pytest

from jaxnav.geometry import (
    point_segment_distance,
    points_polyline_distance,
    polyline_clearance,
    segment_clear,
    segment_distance_to_centres,
    segment_distance_to_squares,
)
from jaxnav.grid import Grid


def _dense(a, b, n=4001):
    t = np.linspace(0.0, 1.0, n)[:, None]
    return np.asarray(a, float) + t * (np.asarray(b, float) - np.asarray(a, float))


def _brute_point_segment(p, a, b):
    return np.min(np.hypot(*(_dense(a, b) - p).T))


def _blocked_centres(grid, ring=True):
    occ = grid.occupancy
    h, w = occ.shape
    if ring:
        pad = np.ones((h + 2, w + 2), bool)
        pad[1:-1, 1:-1] = occ
        ys, xs = np.nonzero(pad)
        xs, ys = xs - 1, ys - 1
    else:
        ys, xs = np.nonzero(occ)
    return (np.stack([xs, ys], 1) + 0.5) * grid.resolution


def _box_dist(pts, x0, y0, x1, y1):
    ex = np.maximum.reduce([x0 - pts[:, 0], np.zeros(len(pts)), pts[:, 0] - x1])
    ey = np.maximum.reduce([y0 - pts[:, 1], np.zeros(len(pts)), pts[:, 1] - y1])
    return np.hypot(ex, ey)


def _brute_squares(grid, a, b):
    """Min over dense samples of the segment of the distance to blocked squares / outside."""
    pts = _dense(a, b)
    r = grid.resolution
    h, w = grid.shape
    best = np.min(np.minimum.reduce([pts[:, 0], pts[:, 1], w * r - pts[:, 0], h * r - pts[:, 1]]))
    best = max(best, 0.0)
    for y, x in zip(*np.nonzero(grid.occupancy)):
        best = min(best, _box_dist(pts, x * r, y * r, (x + 1) * r, (y + 1) * r).min())
    return best


def test_point_segment_distance_matches_dense_sampling():
    rng = np.random.default_rng(0)
    for _ in range(200):
        p, a, b = rng.uniform(-3, 3, (3, 2))
        if rng.random() < 0.2:
            b = a.copy()  # degenerate segment
        if rng.random() < 0.2:
            b[0] = a[0]  # vertical: eq. 6-8 as printed would divide by zero here
        d = point_segment_distance(p, a, b)
        assert d == pytest.approx(_brute_point_segment(p, a, b), abs=2e-3)


def test_point_segment_distance_is_not_the_line_distance():
    # beyond the end the distance is to the end point, not to the infinite line
    d = point_segment_distance([3.0, 1.0], [0.0, 0.0], [1.0, 0.0])
    assert d == pytest.approx(np.hypot(2, 1))
    assert point_segment_distance([0.0, 5.0], [0.0, 0.0], [0.0, 1.0]) == pytest.approx(4.0)


def test_point_segment_distance_broadcasts():
    rng = np.random.default_rng(1)
    p = rng.uniform(-2, 2, (7, 5, 2))
    a = rng.uniform(-2, 2, (5, 2))
    b = rng.uniform(-2, 2, (5, 2))
    d = point_segment_distance(p, a, b)
    assert d.shape == (7, 5)
    assert d[3, 2] == pytest.approx(point_segment_distance(p[3, 2], a[2], b[2]))


def test_points_polyline_distance():
    rng = np.random.default_rng(2)
    poly = rng.uniform(0, 5, (6, 2))
    pts = rng.uniform(-1, 6, (30, 2))
    d = points_polyline_distance(pts, poly)
    dense = np.concatenate([_dense(poly[i], poly[i + 1]) for i in range(len(poly) - 1)])
    brute = np.min(np.hypot(pts[:, None, 0] - dense[None, :, 0],
                            pts[:, None, 1] - dense[None, :, 1]), axis=1)
    np.testing.assert_allclose(d, brute, atol=5e-3)
    one = points_polyline_distance(pts[:2], poly[:1])[0]
    assert one == pytest.approx(np.hypot(*(pts[0] - poly[0])))


@pytest.mark.parametrize("res", [1.0, 0.25])
def test_segment_distances_match_brute_force(res):
    rng = np.random.default_rng(3)
    occ = rng.random((9, 11)) < 0.25
    grid = Grid(occ, res)
    centres = _blocked_centres(grid)
    inner = _blocked_centres(grid, ring=False)
    for _ in range(60):
        a, b = rng.uniform(0, 1, (2, 2)) * np.array(grid.size_m)
        if rng.random() < 0.2:
            b[1] = a[1]  # horizontal
        exact = point_segment_distance(centres, a, b).min()
        radius = rng.uniform(0.2, 4.0) * res
        got = segment_distance_to_centres(grid, a, b, radius)
        if exact <= radius:
            assert got == pytest.approx(exact, abs=1e-12)
        else:
            assert got == np.inf
        got_in = segment_distance_to_centres(grid, a, b, 100.0, outside=False)
        assert got_in == pytest.approx(point_segment_distance(inner, a, b).min(), abs=1e-12)
        D = rng.uniform(0.3, 2.0) * res
        assert segment_clear(grid, a, b, D) == bool(exact > D * (1 + 1e-9))
        sq = _brute_squares(grid, a, b)
        got_sq = segment_distance_to_squares(grid, a, b, 100.0)
        # dense sampling overestimates by at most half the sample spacing
        assert got_sq <= sq + 1e-9
        assert got_sq >= sq - np.hypot(*(b - a)) / 4000 - 1e-9


def test_segment_clear_at_exactly_D_is_unsafe():
    occ = np.zeros((6, 6), bool)
    occ[1, 1] = True  # centre (1.5, 1.5) lies exactly 0.2 from the 3-4-5 segment below
    grid = Grid(occ)
    a, b = np.array([0.5, 0.5]), np.array([4.5, 3.5])
    assert point_segment_distance([1.5, 1.5], a, b) == pytest.approx(0.2, abs=1e-15)
    assert not segment_clear(grid, a, b, 0.2)
    assert segment_clear(grid, a, b, 0.2 * (1 - 1e-6))


def test_segment_through_blocked_square_is_zero():
    occ = np.zeros((5, 5), bool)
    occ[2, 2] = True
    grid = Grid(occ)
    assert segment_distance_to_squares(grid, [0.5, 2.5], [4.5, 2.5], 10.0) == 0.0
    # just grazing the corner: distance 0 at the vertex (2, 2)
    assert segment_distance_to_squares(grid, [1.0, 1.0], [3.0, 3.0], 10.0) == 0.0
    assert not segment_clear(grid, [0.5, 2.5], [4.5, 2.5], 0.51)


def test_polyline_clearance_matches_distance_field_and_brute_force():
    rng = np.random.default_rng(4)
    occ = rng.random((12, 10)) < 0.2
    grid = Grid(occ, 0.5)
    ys, xs = np.nonzero(~occ)
    for i in range(0, len(xs), 7):  # single points at free cell centres: the distance field
        p = grid.cell_to_world([xs[i], ys[i]])
        assert polyline_clearance(grid, p[None]) == pytest.approx(grid.distance_field[ys[i], xs[i]])
    for _ in range(20):
        poly = rng.uniform(0, 1, (4, 2)) * np.array(grid.size_m)
        brute = min(_brute_squares(grid, poly[i], poly[i + 1]) for i in range(3))
        got = polyline_clearance(grid, poly)
        assert brute - 0.01 <= got <= brute + 1e-9
