"""Generators (uniform, warehouse, BARN), batch seeding, connectivity and start/goal sampling.

Independent references: ``scipy.ndimage.label`` for components, a ``minimum_filter`` for the
robot-sized passages, plain NumPy for densities and distances.
"""

import numpy as np
import pytest
from scipy import ndimage

from jaxnav.errors import ConfigError, MapFormatError, PlanningError
from jaxnav.maps import (
    barn,
    barn_start_goal,
    connected,
    generate,
    label_free,
    random_free_cell,
    random_start_goal,
    uniform,
    uniform_many,
    warehouse,
    warehouse_many,
)

CROSS = ndimage.generate_binary_structure(2, 1)  # 4-connected
FULL = np.ones((3, 3), dtype=bool)  # 8-connected, corners may be cut


def _components(free, structure):
    return ndimage.label(free, structure=structure)[1]


def _windows_components(free, g):
    """Components of the poses (top-left cell) of a g x g robot square on free cells."""
    fit = np.lib.stride_tricks.sliding_window_view(free, (g, g)).all(axis=(2, 3))
    return _components(fit, CROSS)


def _same_partition(ours, ref):
    """Label arrays describe the same partition of the free cells."""
    free = ref > 0
    assert np.array_equal(ours >= 0, free)
    pairs = set(zip(ours[free].tolist(), ref[free].tolist()))
    return len(pairs) == len(set(ours[free].tolist())) == len(set(ref[free].tolist()))


# ------------------------------------------------------------------------------ connectivity
@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("corner_cutting", [False, True])
def test_label_free_matches_scipy(seed, corner_cutting):
    rng = np.random.default_rng(seed)
    occ = rng.random((23, 31)) < rng.uniform(0.3, 0.55)
    ours = label_free(occ, corner_cutting=corner_cutting)
    assert ours.dtype == np.int32 and ours.shape == occ.shape
    # No corner cutting: a diagonal step needs both orthogonal cells free, so it can always be
    # replaced by two straight steps: the components are the 4-connected ones.
    ref, n = ndimage.label(~occ, structure=FULL if corner_cutting else CROSS)
    assert ours.max() + 1 == n
    assert _same_partition(ours, ref)


def test_diagonal_rules_differ():
    occ = np.array([[False, True], [True, False]])
    assert connected(occ, (0, 0), (1, 1), corner_cutting=True)
    assert not connected(occ, (0, 0), (1, 1))
    occ = np.array([[False, False], [True, False]])  # one side open: still no corner cutting
    assert connected(occ, (0, 0), (1, 1))


def test_connected_false_for_blocked_or_outside():
    occ = np.zeros((3, 3), dtype=bool)
    occ[1, 1] = True
    assert not connected(occ, (1, 1), (0, 0))
    assert not connected(occ, (0, 0), (3, 0))
    assert connected(occ, (0, 0), (2, 2))


def test_random_free_cell():
    grid = uniform(20, 10, 0.4, 3)
    mask = np.zeros(grid.shape, dtype=bool)
    mask[:, :5] = True
    for s in range(30):
        x, y = random_free_cell(grid, s, within=mask)
        assert not grid.occupancy[y, x] and x < 5
    with pytest.raises(PlanningError):
        random_free_cell(np.ones((3, 3), dtype=bool), 0)


@pytest.mark.parametrize("seed", range(10))
def test_random_start_goal_connected_and_far(seed):
    grid = uniform(30, 30, 0.35, seed, resolution=0.5)
    ref = ndimage.label(~grid.occupancy, structure=CROSS)[0]
    (sx, sy), (gx, gy) = random_start_goal(grid, seed, min_distance_m=6.0)
    assert not grid.occupancy[sy, sx] and not grid.occupancy[gy, gx]
    assert ref[sy, sx] == ref[gy, gx]
    assert np.hypot(sx - gx, sy - gy) * grid.resolution >= 6.0


def test_random_start_goal_impossible_raises():
    grid = uniform(10, 10, 0.0, 0)
    with pytest.raises(PlanningError, match="min_distance_m"):
        random_start_goal(grid, 0, min_distance_m=100.0, max_tries=5)


# ------------------------------------------------------------------------------ uniform
def test_uniform_deterministic_and_seed_dependent():
    a, b, c = uniform(50, 50, 0.25, 1), uniform(50, 50, 0.25, 1), uniform(50, 50, 0.25, 2)
    assert np.array_equal(a.occupancy, b.occupancy)
    assert not np.array_equal(a.occupancy, c.occupancy)
    assert a.meta["generator"] == "uniform" and a.meta["seed"] == 1 and a.meta["density"] == 0.25


@pytest.mark.parametrize("density", [0.0, 0.2, 0.3, 1.0])
def test_uniform_density(density):
    grid = uniform(50, 50, density, 5)
    assert grid.shape == (50, 50) and grid.resolution == 1.0
    assert abs(grid.occupancy.mean() - density) <= 1 / 2500


def test_uniform_keep_free_and_border_walls():
    keep = [(1, 1), (47, 18), (0, 0)]  # (0, 0) lies on the border: keep_free wins
    grid = uniform(50, 20, 0.9, 4, keep_free=keep, border_walls=True, resolution=0.5)
    occ = grid.occupancy
    assert grid.shape == (20, 50) and grid.resolution == 0.5
    assert not any(occ[y, x] for x, y in keep)
    border = np.ones_like(occ)
    border[1:-1, 1:-1] = False
    border[0, 0] = False
    assert occ[border].all()
    # exactly round(density * eligible) of the interior, less the two kept interior cells
    assert occ[1:-1, 1:-1].sum() == round(0.9 * (48 * 18 - 2))


def test_uniform_many_children_reproducible():
    grids = uniform_many(4, 12, 8, 0.3, 9)
    assert len(grids) == 4
    again = uniform(12, 8, 0.3, np.random.SeedSequence(9, spawn_key=(2,)))
    assert np.array_equal(grids[2].occupancy, again.occupancy)
    assert len({g.occupancy.tobytes() for g in grids}) == 4
    assert [g.meta["spawn_key"] for g in grids] == [[0], [1], [2], [3]]


@pytest.mark.parametrize("kwargs, field", [
    ({"width": 0}, "width"), ({"height": 2.5}, "height"), ({"density": 1.5}, "density"),
    ({"seed": -1}, "seed"), ({"seed": "x"}, "seed"), ({"resolution": 0.0}, "resolution"),
    ({"keep_free": [(50, 0)]}, "keep_free"), ({"keep_free": [(0.5, 1)]}, "keep_free"),
])
def test_uniform_bad_params(kwargs, field):
    args = {"width": 50, "height": 50, "density": 0.2, "seed": 0, **kwargs}
    with pytest.raises(ConfigError) as info:
        uniform(**args)
    assert info.value.field == field and field in str(info.value)


# ------------------------------------------------------------------------------ warehouse
def test_warehouse_deterministic_and_seed_dependent():
    a, b, c = warehouse(3), warehouse(3), warehouse(4)
    assert np.array_equal(a.occupancy, b.occupancy) and a.meta == b.meta
    assert not np.array_equal(a.occupancy, c.occupancy)
    assert a.meta["generator"] == "warehouse" and a.meta["seed"] == 3


def _check_warehouse(grid, passage_cells):
    occ = grid.occupancy
    meta = grid.meta
    # outer walls
    assert occ[0].all() and occ[-1].all() and occ[:, 0].all() and occ[:, -1].all()
    # racks are blocked and there are several of them
    assert len(meta["racks_cells"]) >= 4
    for x0, y0, x1, y1 in meta["racks_cells"]:
        assert occ[y0:y1, x0:x1].all()
    # the loading area is free, non-empty, and lies along the side meta names
    x0, y0, x1, y1 = meta["loading_area_cells"]
    assert (x1 - x0) * (y1 - y0) > 0 and not occ[y0:y1, x0:x1].any()
    h, w = occ.shape
    side = {"left": x0 == 1, "right": x1 == w - 1, "top": y0 == 1, "bottom": y1 == h - 1}
    assert side[meta["loading_side"]]
    # free space: one component without corner cutting (scipy and ours)
    assert _components(~occ, CROSS) == 1
    assert label_free(occ).max() == 0
    # a robot square of min_passage_m still reaches everywhere it can stand ...
    assert _windows_components(~occ, passage_cells) == 1
    # ... and no aisle or cross-aisle is sealed: each is passable end to end within itself
    for x0, y0, x1, y1 in meta["aisles_cells"] + meta["cross_aisles_cells"]:
        assert _windows_components(~occ[y0:y1, x0:x1], passage_cells) == 1


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("orientation", ["horizontal", "vertical"])
def test_warehouse_structure(seed, orientation):
    grid = warehouse(seed, orientation=orientation)
    assert grid.shape == (96, 96) and grid.resolution == 0.25
    assert grid.meta["orientation"] == orientation
    _check_warehouse(grid, passage_cells=3)
    # racks run along x when horizontal, along y when vertical
    x0, y0, x1, y1 = grid.meta["racks_cells"][0]
    assert ((x1 - x0) > (y1 - y0)) == (orientation == "horizontal")


@pytest.mark.parametrize("seed", range(6))
def test_warehouse_heavy_clutter_never_seals(seed):
    # Ten times the default clutter, with boxes up to 2 m: the checks must reject many.
    grid = warehouse(seed, clutter_density=0.2, clutter_size_m=(0.25, 2.0),
                     size_m=(20.0, 14.0), aisle_width_m=1.5)
    assert grid.shape == (56, 80)
    _check_warehouse(grid, passage_cells=3)


def test_warehouse_clutter_amount():
    grid = warehouse(1, clutter_density=0.05)
    free_before = int((~grid.occupancy).sum()) + grid.meta["clutter_cells"]
    target = round(0.05 * free_before)
    assert target <= grid.meta["clutter_cells"] < target + 16  # at most one 4x4 box over
    assert grid.meta["clutter_pieces"] > 0
    bare = warehouse(1, clutter_density=0.0)
    assert bare.meta["clutter_cells"] == 0
    assert int(grid.occupancy.sum() - bare.occupancy.sum()) == grid.meta["clutter_cells"]


def test_warehouse_size_and_no_walls():
    grid = warehouse(0, size_m=(30.0, 12.0), resolution=0.5, walls=False,
                     orientation="horizontal", loading_area_m=0.0)
    assert grid.shape == (24, 60) and grid.meta["loading_area_cells"] is None
    assert not grid.occupancy[0].all()


def test_warehouse_many_children_reproducible():
    grids = warehouse_many(3, 11, clutter_density=0.03)
    again = warehouse(np.random.SeedSequence(11, spawn_key=(1,)), clutter_density=0.03)
    assert np.array_equal(grids[1].occupancy, again.occupancy)
    assert len({g.occupancy.tobytes() for g in grids}) == 3


@pytest.mark.parametrize("kwargs, field", [
    ({"aisle_width_m": 0.1}, "aisle_width_m"),
    ({"aisle_width_m": 0.5}, "aisle_width_m"),  # narrower than min_passage_m
    ({"cross_aisle_m": -1.0}, "cross_aisle_m"),
    ({"rack_depth_m": 0.0}, "rack_depth_m"),
    ({"rack_length_m": float("nan")}, "rack_length_m"),
    ({"size_m": (3.0, 3.0)}, "size_m"),
    ({"size_m": (24.0,)}, "size_m"),
    ({"size_m": (24.0, -1.0)}, "size_m"),
    ({"resolution": 0}, "resolution"),
    ({"loading_area_m": -1.0}, "loading_area_m"),
    ({"clutter_density": 1.5}, "clutter_density"),
    ({"clutter_size_m": (1.0, 0.5)}, "clutter_size_m"),
    ({"orientation": "diagonal"}, "orientation"),
    ({"min_passage_m": 0.0}, "min_passage_m"),
])
def test_warehouse_bad_params(kwargs, field):
    with pytest.raises(ConfigError) as info:
        warehouse(0, **kwargs)
    assert info.value.field == field and field in str(info.value)


# ------------------------------------------------------------------------------ BARN
def test_barn_grid_and_reference_path(bench):
    grid = barn(0, bench / "barn")
    assert grid.shape == (30, 30) and grid.resolution == 0.15
    raw = np.load(bench / "barn" / "grid_files" / "grid_0.npy")
    assert np.array_equal(grid.occupancy, raw == 1)
    path = np.asarray(grid.meta["reference_path"])  # (x, y) cells
    assert path.ndim == 2 and path.shape[1] == 2
    assert not grid.occupancy[path[:, 1], path[:, 0]].any()  # on free cells
    steps = np.abs(np.diff(path, axis=0))
    assert steps.max() == 1 and steps.sum(axis=1).min() >= 1  # 8-connected, no repeats
    assert grid.meta["path_length_m_runpy"] == pytest.approx(13.4318)
    start, goal = barn_start_goal(0, bench / "barn")
    assert start == (0, 26) and start == tuple(path[0]) and goal == tuple(path[-1])
    assert goal[0] == 29 and connected(grid, start, goal)


def test_barn_default_dir_and_errors(bench, tmp_path):
    assert np.array_equal(barn(299).occupancy, barn(299, bench / "barn").occupancy)
    for bad in (-1, 300, 1.0, True):
        with pytest.raises(ConfigError, match="index"):
            barn(bad)
    with pytest.raises(MapFormatError) as info:
        barn(0, tmp_path / "missing")
    assert "data_dir" in str(info.value) and "missing" in str(info.value)


def test_generate_barn(bench):
    grids = generate("barn", 3, 5)
    idx = [g.meta["index"] for g in grids]
    assert len(set(idx)) == 3 and idx == sorted(idx)
    assert [g.meta["index"] for g in generate("barn", 3, 5)] == idx
    assert [g.meta["index"] for g in generate("barn", 0, 5, indices=[7, 2])] == [7, 2]


# ------------------------------------------------------------------------------ generate
def test_generate_dispatch():
    u = generate("uniform", 2, 3)
    assert [g.shape for g in u] == [(50, 50)] * 2 and u[0].meta["density"] == 0.25
    assert np.array_equal(u[1].occupancy, uniform_many(2, 50, 50, 0.25, 3)[1].occupancy)
    w = generate("warehouse", 2, 3, size_m=(16.0, 16.0))
    assert w[0].shape == (64, 64)
    assert np.array_equal(w[0].occupancy, warehouse_many(1, 3, size_m=(16.0, 16.0))[0].occupancy)


@pytest.mark.parametrize("args, kwargs, field", [
    (("maze", 1, 0), {}, "kind"),
    (("uniform", -1, 0), {}, "count"),
    (("uniform", 1, 0), {"colour": 1}, "colour"),
    (("warehouse", 1, 0), {"density": 0.2}, "density"),
    (("barn", 301, 0), {}, "count"),
])
def test_generate_bad(args, kwargs, field):
    with pytest.raises(ConfigError) as info:
        generate(*args, **kwargs)
    assert info.value.field == field
