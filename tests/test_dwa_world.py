"""Static world construction, the clearance lower bound, local density and input validation."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxnav.dwa import (
    DWAConfig,
    DWAParams,
    local_density,
    stack_static_worlds,
    static_clearance,
    static_world_from_grid,
)
from jaxnav.dwa.critics.heading import scaled_alpha
from jaxnav.errors import ConfigError
from jaxnav.grid import Grid

jax.config.update("jax_numpy_rank_promotion", "raise")


def exact_distance(points, occ, res):
    """Brute force: distance from points to the nearest blocked square; outside is blocked."""
    h, w = occ.shape
    ring = np.ones((h + 2, w + 2), dtype=bool)
    ring[1:-1, 1:-1] = occ
    by, bx = np.nonzero(ring)
    lo_x, lo_y = (bx - 1) * res, (by - 1) * res  # square [lo, lo + res) in world metres
    px, py = points[:, 0:1], points[:, 1:2]
    dx = np.maximum(np.maximum(lo_x - px, px - (lo_x + res)), 0.0)
    dy = np.maximum(np.maximum(lo_y - py, py - (lo_y + res)), 0.0)
    d = np.sqrt(dx * dx + dy * dy).min(axis=1)
    inside = (px[:, 0] >= 0) & (px[:, 0] < w * res) & (py[:, 0] >= 0) & (py[:, 0] < h * res)
    return np.where(inside, d, 0.0)


@pytest.mark.parametrize("res,subdivide", [(0.25, 1), (1.0, 1), (1.0, 4)])
def test_static_clearance_is_a_valid_tight_lower_bound(res, subdivide):
    rng = np.random.default_rng(3)
    occ = rng.random((16, 20)) < 0.2
    world = static_world_from_grid(Grid(occ, res), subdivide=subdivide)
    pts = rng.uniform(-0.5 * res, np.array([21, 17]) * res, (4000, 2))
    pts[:50] = np.round(pts[:50] / res) * res  # exactly on cell boundaries and corners
    got = np.asarray(static_clearance(jnp.asarray(pts[:, 0], jnp.float32),
                                      jnp.asarray(pts[:, 1], jnp.float32), world))
    exact = exact_distance(pts, occ, res)
    assert np.all(got <= exact + 1e-5)  # never overestimates
    fine = res / subdivide
    # Loses at most 2 |p - centre| <= a cell diagonal (Lipschitz bound used once each way).
    assert np.all(got >= exact - fine * math.sqrt(2) - 1e-5)
    assert np.all(got[exact == 0] <= 1e-6)  # blocked or off the map: no clearance


def test_subdivision_keeps_the_map_and_padding_keeps_the_field():
    occ = np.zeros((5, 7), dtype=bool)
    occ[2, 3] = True
    g = Grid(occ, 0.5)
    w4 = static_world_from_grid(g, subdivide=4)
    assert w4.occupancy.shape == (20, 28) and float(w4.resolution) == 0.125
    assert int(np.asarray(w4.occupancy).sum()) == 16
    base = static_world_from_grid(g)
    padded = static_world_from_grid(g, pad_to=(9, 10))
    assert padded.distance_field.shape == (9, 10)
    np.testing.assert_allclose(np.asarray(padded.distance_field)[:5, :7],
                               np.asarray(base.distance_field), atol=1e-7)
    assert np.asarray(padded.occupancy)[5:, :].all() and np.asarray(padded.occupancy)[:, 7:].all()
    batch = stack_static_worlds([g, Grid(np.zeros((8, 3), bool), 0.25)])
    assert batch.distance_field.shape == (2, 8, 7) and batch.resolution.shape == (2,)


def test_world_field_from_coarse_cells_equals_the_fine_grid_with_any_padding():
    # whole coarse cells of padding use Grid.subdivided_distance_field, other padding the fine
    # grid: the same floats either way
    from jaxnav.dwa.world import _world_grid, static_world_arrays
    rng = np.random.default_rng(5)
    for _ in range(25):
        h, w = (int(v) for v in rng.integers(1, 20, 2))
        s = int(rng.integers(1, 6))
        g = Grid(rng.random((h, w)) < rng.uniform(0, 0.5), float(rng.choice([0.25, 1.0])))
        pad = None if rng.random() < 0.3 else (h * s + int(rng.integers(0, 3)) * s
                                               + int(rng.integers(0, 2)), w * s)
        got = static_world_arrays(g, pad, subdivide=s).distance_field
        want = _world_grid(g, pad, s).distance_field.astype(np.float32)
        assert got.dtype == np.float32 and np.array_equal(got, want), (h, w, s, pad)


def test_local_density_matches_brute_force_and_ignores_padding():
    rng = np.random.default_rng(8)
    occ = rng.random((30, 25)) < 0.3
    res, sensor = 0.5, 2.6  # r = 5 cells
    world = static_world_from_grid(Grid(occ, res))
    padded = static_world_from_grid(Grid(occ, res), pad_to=(40, 41))
    for xy in rng.uniform(-1.0, 14.0, (40, 2)):
        cx, cy = int(np.floor(xy[0] / res)), int(np.floor(xy[1] / res))
        blocked = 0
        for y in range(cy - 5, cy + 6):
            for x in range(cx - 5, cx + 6):
                inside = 0 <= x < 25 and 0 <= y < 30
                blocked += int(occ[y, x]) if inside else 1
        want = blocked / 121
        p = jnp.asarray(xy, jnp.float32)
        np.testing.assert_allclose(float(local_density(p, world, sensor)), want, atol=1e-6)
        np.testing.assert_allclose(float(local_density(p, padded, sensor)), want, atol=1e-6)


def test_density_scaling_is_decreasing_and_switchable():
    params = DWAParams.default(alpha=0.05, density_factor=2.0)
    on, off = DWAConfig.improved(density_reference=0.2), DWAConfig.traditional()
    rhos = jnp.linspace(0.0, 1.0, 11)
    a = np.asarray(jax.vmap(lambda r: scaled_alpha(params, on, r))(rhos))
    assert np.all(np.diff(a) < 0)
    np.testing.assert_allclose(a[2], 0.05, rtol=1e-6)  # unchanged at rho = density_reference
    np.testing.assert_allclose(a[0], 0.05 * math.exp(0.4), rtol=1e-6)
    assert float(scaled_alpha(params, off, 0.9)) == pytest.approx(0.05)


@pytest.mark.parametrize("field,value", [
    ("dt", float("nan")), ("a_max", -0.2), ("v_max", 0.0), ("n_v", 0), ("horizon", 2.5),
    ("omega_max", float("inf")), ("robot_radius", -0.1), ("density_reference", 1.5),
    ("sensor_range", "far"), ("rollout", "accelerating"), ("normalisation", "max"),
    ("horizon", 25.0), ("n_v", True), ("dt", True), ("predict_obstacles", 1),
])
def test_bad_config_names_the_field(field, value):
    with pytest.raises(ConfigError) as e:
        DWAConfig(**{field: value})
    assert e.value.field == field


def test_integer_values_of_float_fields_are_the_same_configuration():
    assert DWAConfig(v_max=1) == DWAConfig(v_max=1.0)
    assert isinstance(DWAConfig(v_max=1).v_max, float)
    assert hash(DWAConfig(a_max=1)) == hash(DWAConfig(a_max=1.0))


def test_v_min_above_v_max_is_an_error():
    with pytest.raises(ConfigError) as e:
        DWAConfig(v_min=0.5, v_max=0.4)
    assert e.value.field == "v_min"


@pytest.mark.parametrize("field,value", [
    ("alpha", float("nan")), ("delta", -1.0), ("safety_distance", -0.1),
    ("density_factor", float("inf")), ("goal_tolerance", 0.0), ("gamma", "x"),
])
def test_bad_params_name_the_field(field, value):
    with pytest.raises(ConfigError) as e:
        DWAParams.default(**{field: value})
    assert e.value.field == field


def test_bad_world_arguments():
    g = Grid(np.zeros((4, 4), bool), 1.0)
    with pytest.raises(ConfigError) as e:
        static_world_from_grid(g, pad_to=(3, 8))
    assert e.value.field == "pad_to"
    with pytest.raises(ConfigError) as e:
        static_world_from_grid(g, subdivide=0)
    assert e.value.field == "subdivide"
