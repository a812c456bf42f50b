"""AStarConfig: presets, validation, resolution-relative defaults."""

import math

import numpy as np
import pytest

from jaxnav.astar import AStarConfig, plan
from jaxnav.astar.config import DEFAULT_SAFETY_CELLS, DEFAULT_TURN_RADIUS_CELLS
from jaxnav.errors import ConfigError
from jaxnav.grid import Grid


def test_presets():
    t = AStarConfig.traditional()
    assert (t.heuristic_weight, t.adaptive_weight, t.corner_cutting, t.uses_kinematic,
            t.smoothing) == (1.0, "off", True, False, False)
    o = AStarConfig.optimal()
    assert (o.heuristic_weight, o.adaptive_weight, o.corner_cutting, o.uses_kinematic,
            o.smoothing) == (1.0, "off", False, False, False)
    i = AStarConfig.improved()
    assert i.adaptive_weight in ("query", "node") and not i.corner_cutting
    assert i.uses_kinematic and i.smoothing
    assert i.turn_radius_for(0.5) == pytest.approx(DEFAULT_TURN_RADIUS_CELLS * 0.5)
    assert i.safety_distance_for(0.5) == pytest.approx(DEFAULT_SAFETY_CELLS * 0.5)


def test_improved_overrides():
    c = AStarConfig.improved(safety_distance=0.8)
    assert c.safety_distance == 0.8 and c.safety_distance_for(1.0) == 0.8
    assert AStarConfig.improved(smoothing=False).smoothing is False
    assert not AStarConfig.improved(kinematic=False).uses_kinematic
    assert AStarConfig.improved(min_turn_radius_m=0.3).turn_radius_for(1.0) == 0.3
    # giving a radius switches the constraint on
    assert AStarConfig(min_turn_radius_m=0.4).uses_kinematic
    with pytest.raises(ConfigError) as e:
        AStarConfig.improved(weight=2.0)
    assert e.value.field == "weight"


def test_frozen_hashable_and_replace():
    c = AStarConfig.improved()
    assert hash(c) == hash(AStarConfig.improved()) and c == AStarConfig.improved()
    with pytest.raises(AttributeError):
        c.heuristic_weight = 2.0
    assert c.replace(heuristic_weight=2.0).heuristic_weight == 2.0
    with pytest.raises(ConfigError):
        c.replace(heuristic_weight=-1.0)
    assert c.to_dict()["adaptive_weight"] == c.adaptive_weight


@pytest.mark.parametrize("kwargs, field", [
    (dict(heuristic_weight=-0.5), "heuristic_weight"),
    (dict(heuristic_weight=math.nan), "heuristic_weight"),
    (dict(heuristic_weight=math.inf), "heuristic_weight"),
    (dict(heuristic_weight="heavy"), "heuristic_weight"),
    (dict(adaptive_weight="sometimes"), "adaptive_weight"),
    (dict(adaptive_weight=None), "adaptive_weight"),
    (dict(corner_cutting="no"), "corner_cutting"),
    (dict(smoothing=1), "smoothing"),
    (dict(kinematic="yes"), "kinematic"),
    (dict(min_turn_radius_m=-1.0), "min_turn_radius_m"),
    (dict(min_turn_radius_m=math.nan), "min_turn_radius_m"),
    (dict(safety_distance=0.0), "safety_distance"),
    (dict(safety_distance=-0.3), "safety_distance"),
    (dict(safety_distance=math.nan), "safety_distance"),
])
def test_bad_fields_raise_config_error_naming_the_field(kwargs, field):
    with pytest.raises(ConfigError) as e:
        AStarConfig(**kwargs)
    assert e.value.field == field
    assert field in str(e.value)


def test_numpy_bools_and_numbers_accepted():
    c = AStarConfig(heuristic_weight=np.float32(1.5), corner_cutting=np.bool_(True))
    assert c.heuristic_weight == 1.5 and c.corner_cutting is True


@pytest.mark.parametrize("res", [1.0, 0.2])
def test_safety_distance_at_most_half_a_cell_rejected_by_plan(res):
    grid = Grid(np.zeros((6, 6), bool), res)
    with pytest.raises(ConfigError) as e:
        plan(grid, (0, 0), (5, 5), AStarConfig.improved(safety_distance=res / 2))
    assert e.value.field == "safety_distance"
    plan(grid, (0, 0), (5, 5), AStarConfig.improved(safety_distance=res / 2 * 1.01))


def test_turn_radius_too_large_for_the_grid_rejected_by_plan():
    grid = Grid(np.zeros((6, 6), bool), 0.1)
    with pytest.raises(ConfigError) as e:
        plan(grid, (0, 0), (5, 5), AStarConfig.improved(min_turn_radius_m=1.0))
    assert e.value.field == "min_turn_radius_m"
    # the resolution-relative default works on any grid
    assert plan(grid, (0, 0), (5, 3), AStarConfig.improved()).found
