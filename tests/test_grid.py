"""Grid: distance field and obstacle rates against brute force; transforms; bad input."""

import numpy as np
import pytest

from jaxnav import Grid, MapFormatError
from jaxnav.errors import ConfigError


def _brute_distance(occ, res):
    h, w = occ.shape
    pad = np.ones((h + 2, w + 2), bool)
    pad[1:-1, 1:-1] = occ
    by, bx = np.nonzero(pad)
    out = np.zeros((h, w))
    for y in range(h):
        for x in range(w):
            dx = np.maximum(np.abs(bx - (x + 1)) - 0.5, 0)
            dy = np.maximum(np.abs(by - (y + 1)) - 0.5, 0)
            out[y, x] = np.hypot(dx, dy).min() * res
    return out


@pytest.mark.parametrize("seed", range(8))
def test_distance_field_matches_brute_force(seed):
    rng = np.random.default_rng(seed)
    occ = rng.random((rng.integers(1, 25), rng.integers(1, 25))) < rng.uniform(0, 0.4)
    g = Grid(occ, 0.25)
    np.testing.assert_allclose(g.distance_field, _brute_distance(occ, 0.25), atol=1e-12)
    assert np.all(g.distance_field[occ] == 0)


def test_distance_field_is_a_clearance_lower_bound():
    rng = np.random.default_rng(3)
    occ = rng.random((15, 18)) < 0.2
    g = Grid(occ, 0.5)
    pts = rng.uniform(0, [18 * 0.5, 15 * 0.5], size=(300, 2))
    cells = g.world_to_cell(pts)
    bound = g.distance_field[cells[:, 1], cells[:, 0]] - np.linalg.norm(
        pts - g.cell_to_world(cells), axis=1)
    pad = np.ones((17, 20), bool)
    pad[1:-1, 1:-1] = occ
    by, bx = np.nonzero(pad)
    lo_x, lo_y = (bx - 1) * 0.5, (by - 1) * 0.5
    for p, b in zip(pts, bound):
        dx = np.maximum(np.maximum(lo_x - p[0], p[0] - lo_x - 0.5), 0)
        dy = np.maximum(np.maximum(lo_y - p[1], p[1] - lo_y - 0.5), 0)
        assert b <= np.hypot(dx, dy).min() + 1e-9


@pytest.mark.parametrize("seed", range(6))
def test_subdivided_distance_field_matches_brute_force_and_the_fine_grid_bit_for_bit(seed):
    rng = np.random.default_rng(100 + seed)
    h, w = rng.integers(1, 14, 2)
    s = int(rng.integers(2, 6))
    occ = rng.random((h, w)) < rng.uniform(0, 0.5)
    g = Grid(occ, 0.25)
    got = g.subdivided_distance_field(s)
    fine_occ = np.repeat(np.repeat(occ, s, axis=0), s, axis=1)
    fine = Grid(fine_occ, 0.25 / s)
    assert got.shape == (h * s, w * s)
    # the same floats as the fine grid's own field (what the DWA's worlds used to be built from)
    assert np.array_equal(got, fine.distance_field)
    np.testing.assert_allclose(got, _brute_distance(fine_occ, 0.25 / s), atol=1e-12)
    assert np.array_equal(g.subdivided_distance_field(1), g.distance_field)
    with pytest.raises(ConfigError, match="subdivide"):
        g.subdivided_distance_field(0)


def test_subdivided_distance_field_on_larger_maps_equals_the_fine_grid():
    # long corridors and open floors (many parabolas per envelope), both cell sizes of the DWA
    rng = np.random.default_rng(7)
    for h, w, s, p in ((60, 45, 5, 0.3), (33, 70, 4, 0.05), (50, 50, 3, 0.6)):
        occ = rng.random((h, w)) < p
        occ[:, w // 2] = False  # a long free column
        fine = Grid(np.repeat(np.repeat(occ, s, axis=0), s, axis=1), 1.0 / s)
        assert np.array_equal(Grid(occ, 1.0).subdivided_distance_field(s), fine.distance_field)


def test_float32_fields_are_the_float64_fields_cast():
    # the DWA's worlds take the float32 variants, written directly: the same floats as a cast
    rng = np.random.default_rng(11)
    for h, w, s in ((23, 31, 5), (8, 5, 3), (12, 12, 1)):
        g = Grid(rng.random((h, w)) < 0.3, 0.25)
        f32 = g.subdivided_distance_field(s, np.float32)
        assert f32.dtype == np.float32
        assert np.array_equal(f32, g.subdivided_distance_field(s).astype(np.float32))
        ii = g.integral_image_as(np.float32)
        assert ii.dtype == np.float32 and np.array_equal(ii, g.integral_image.astype(np.float32))
        # brute force: S[y, x] counts the blocked cells in rows < y, columns < x
        y, x = rng.integers(0, h + 1), rng.integers(0, w + 1)
        assert ii[y, x] == g.occupancy[:y, :x].sum()
    with pytest.raises(ConfigError, match="dtype"):
        g.subdivided_distance_field(3, np.int32)


def test_obstacle_rate_matches_brute_force():
    rng = np.random.default_rng(0)
    occ = rng.random((20, 30)) < 0.3
    g = Grid(occ)
    a = rng.integers(0, [30, 20], size=(200, 2))
    b = rng.integers(0, [30, 20], size=(200, 2))
    counts = g.obstacle_count(a, b)
    rates = g.obstacle_rate(a, b)
    for (ax, ay), (bx, by), c, r in zip(a, b, counts, rates):
        sub = occ[min(ay, by):max(ay, by) + 1, min(ax, bx):max(ax, bx) + 1]
        assert c == sub.sum()
        assert r == pytest.approx(sub.mean())


def test_transforms_follow_design_conventions():
    g = Grid.from_rows(["..@", "...."[:3]], resolution=0.5)
    assert g.shape == (2, 3) and g.occupancy[0, 2]  # row 0 is the first line, [y, x]
    np.testing.assert_allclose(g.cell_to_world([2, 1]), [1.25, 0.75])
    np.testing.assert_array_equal(g.world_to_cell([[1.25, 0.75], [0.0, 0.99]]), [[2, 1], [0, 1]])
    assert g.is_free([[0, 0], [2, 0], [3, 0], [-1, 0]]).tolist() == [True, False, False, False]
    assert Grid.from_rows(g.to_rows(), 0.5).occupancy.tolist() == g.occupancy.tolist()


@pytest.mark.parametrize("occ, res, field", [
    (np.zeros((0, 3)), 1.0, "occupancy"),
    (np.zeros(5), 1.0, "occupancy"),
    (np.array([[np.nan]]), 1.0, "occupancy"),
    (np.zeros((2, 2)), 0.0, "resolution"),
    (np.zeros((2, 2)), -1.0, "resolution"),
    (np.zeros((2, 2)), float("nan"), "resolution"),
    (np.zeros((2, 2)), "a", "resolution"),
])
def test_bad_grids_name_the_field(occ, res, field):
    with pytest.raises(MapFormatError, match=field):
        Grid(occ, res)


@pytest.mark.parametrize("rows, what", [(["..", "..."], "ragged"), ([".x"], "unknown"),
                                        ([], "non-empty")])
def test_bad_rows(rows, what):
    with pytest.raises(MapFormatError, match=what):
        Grid.from_rows(rows, file="m.json", field_name="map.rows")
