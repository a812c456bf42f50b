"""Sweep TOML validation and search-space expansion (no simulator involved)."""

import itertools
import math

import numpy as np
import pytest

from jaxnav.errors import ConfigError
from jaxnav.sweep.config import PARAM_NAMES, load_sweep_config, parse_sweep_config
from jaxnav.sweep.space import ChunkPlan, make_chunk_plan, parameter_points


def base(**over):
    cfg = {
        "scenarios": {"generator": "warehouse", "count": 10, "seed": 0},
        "planner": {"name": "improved"},
        "search": {"method": "grid", "space": {"alpha": [0.02, 0.05]}},
        "objective": {"success": 1.0, "travel_time": -0.01, "collision": -1.0},
    }
    for path, value in over.items():
        keys = path.split(".")
        t = cfg
        for k in keys[:-1]:
            t = t.setdefault(k, {})
        if value is _DELETE:
            del t[keys[-1]]
        else:
            t[keys[-1]] = value
    return cfg


_DELETE = object()


def test_valid_config_defaults():
    cfg = parse_sweep_config(base())
    assert cfg.method == "grid" and cfg.planner == "improved"
    assert cfg.swept == ("alpha",)
    assert cfg.base["delta"] == 0.2 and cfg.base["gamma"] == 0.1  # paper baseline, exact
    pts = parameter_points(cfg)
    assert set(pts) == set(PARAM_NAMES)
    np.testing.assert_array_equal(pts["alpha"], [0.02, 0.05])
    np.testing.assert_array_equal(pts["delta"], [0.2, 0.2])


@pytest.mark.parametrize("path,value,field", [
    ("bogus", 1, "bogus"),
    ("search.space.alpah", [0.1], "search.space.alpah"),
    ("search.method", "annealing", "search.method"),
    # gradient is a valid method; what is wrong is a space with nothing to tune (only lists,
    # the outer search): the user fixes the space, so the error names it
    ("search.method", "gradient", "search.space"),
    ("search.space", {}, "search.space"),
    ("search.space.alpha", [], "search.space.alpha"),
    ("search.space.alpha", {"lo": 0.5, "hi": 0.1, "num": 3}, "search.space.alpha.lo"),
    ("search.space.alpha", {"lo": 0.1, "hi": 0.5}, "search.space.alpha.num"),  # grid needs num
    ("search.space.alpha", {"lo": 0.1, "hi": 0.5, "num": 3, "step": 1},
     "search.space.alpha.step"),
    ("search.space.alpha", {"lo": 0.0, "hi": 0.5, "num": 3, "log": True},
     "search.space.alpha.lo"),
    ("search.space.alpha", [0.1, math.nan], "search.space.alpha[1]"),
    ("search.space.alpha", [-0.1], "search.space.alpha[0]"),
    ("search.space.goal_tolerance", [0.0], "search.space.goal_tolerance[0]"),
    ("search.space.alpha", "0.1", "search.space.alpha"),
    ("search.samples", 0, "search.samples"),
    ("scenarios.count", -5, "scenarios.count"),
    ("scenarios.count", 2.5, "scenarios.count"),
    ("scenarios.count", True, "scenarios.count"),
    ("scenarios.generator", "forest", "scenarios.generator"),
    ("scenarios.seed", -1, "scenarios.seed"),
    ("scenarios.colour", "red", "scenarios.colour"),
    ("planner.name", "rrt", "planner.name"),
    ("objective.sucess", 1.0, "objective.sucess"),
    ("objective.success", math.inf, "objective.success"),
    ("objective", {}, "objective"),
    ("params.alpha", 0.1, "params.alpha"),  # both swept and fixed
    ("params.nope", 0.1, "params.nope"),
    ("run.chunk_episodes", 0, "run.chunk_episodes"),
    ("run.workers", 4, "run.workers"),
    ("planner.dwa.rolout", "ramp", "planner.dwa.rolout"),
    ("planner.dwa.rollout", "accelerate", "planner.dwa.rollout"),
    ("planner.dwa.horizon", 0, "planner.dwa.horizon"),
    ("planner.dwa.max_obstacles", 8, "planner.dwa.max_obstacles"),  # follows the scenarios
    ("planner.dwa", 3, "planner.dwa"),
])
def test_bad_config_names_the_key(path, value, field):
    with pytest.raises(ConfigError) as e:
        parse_sweep_config(base(**{path: value}), file="x.toml")
    assert e.value.field == field, str(e.value)
    assert str(e.value).startswith(f"x.toml: {field}: ")


def test_missing_sections():
    with pytest.raises(ConfigError) as e:
        parse_sweep_config(base(search=_DELETE))
    assert e.value.field == "search"
    with pytest.raises(ConfigError) as e:
        parse_sweep_config(base(scenarios=_DELETE))
    assert e.value.field == "scenarios"


def test_toml_file_nan_glob_and_relative_paths(tmp_path):
    (tmp_path / "scn").mkdir()
    for i in range(3):
        (tmp_path / "scn" / f"s{i}.json").write_text("{}")
    good = tmp_path / "good.toml"
    good.write_text('[scenarios]\nfiles = "scn/*.json"\n'
                    '[search]\nmethod = "random"\nsamples = 4\n'
                    '[search.space]\nalpha = {lo = 0.01, hi = 0.2, log = true}\n')
    cfg = load_sweep_config(good)
    assert cfg.scenarios.n_scenarios == 3
    assert all(p.startswith(str(tmp_path)) for p in cfg.scenarios.files)

    nomatch = tmp_path / "nomatch.toml"
    nomatch.write_text(good.read_text().replace("scn/*.json", "nothing/*.json"))
    with pytest.raises(ConfigError) as e:
        load_sweep_config(nomatch)
    assert e.value.field == "scenarios.files" and e.value.file == str(nomatch)

    nan = tmp_path / "nan.toml"
    nan.write_text(good.read_text().replace("hi = 0.2", "hi = nan"))
    with pytest.raises(ConfigError) as e:
        load_sweep_config(nan)
    assert e.value.field == "search.space.alpha.hi"

    broken = tmp_path / "broken.toml"
    broken.write_text("[scenarios\n")
    with pytest.raises(ConfigError) as e:
        load_sweep_config(broken)
    assert e.value.file == str(broken)
    with pytest.raises(ConfigError):
        load_sweep_config(tmp_path / "absent.toml")


def test_grid_is_the_cartesian_product_in_toml_order():
    cfg = parse_sweep_config(base(**{
        "search.space": {"alpha": [0.01, 0.02], "delta": {"lo": 0.1, "hi": 0.3, "num": 3},
                         "gamma": {"lo": 0.01, "hi": 1.0, "num": 3, "log": True}}}))
    pts = parameter_points(cfg)
    expect = list(itertools.product([0.01, 0.02], [0.1, 0.2, 0.3], [0.01, 0.1, 1.0]))
    got = list(zip(pts["alpha"], pts["delta"], pts["gamma"]))
    np.testing.assert_allclose(np.array(got), np.array(expect), rtol=1e-12)
    assert (pts["safety_distance"] == cfg.base["safety_distance"]).all()


def test_random_is_seeded_in_range_and_prefix_stable():
    space = {"alpha": {"lo": 0.01, "hi": 0.2, "log": True}, "delta": {"lo": 0.1, "hi": 0.4},
             "gamma": [0.05, 0.1, 0.2]}
    mk = lambda n, seed: parameter_points(parse_sweep_config(base(**{
        "search.method": "random", "search.samples": n, "search.seed": seed,
        "search.space": space})))
    a, b, c = mk(200, 7), mk(200, 7), mk(50, 7)
    for k in PARAM_NAMES:
        np.testing.assert_array_equal(a[k], b[k])
        np.testing.assert_array_equal(a[k][:50], c[k])
    assert not np.array_equal(mk(200, 8)["alpha"], a["alpha"])
    assert a["alpha"].min() >= 0.01 and a["alpha"].max() <= 0.2
    assert a["delta"].min() >= 0.1 and a["delta"].max() < 0.4
    assert set(a["gamma"]) == {0.05, 0.1, 0.2}
    # log-uniform: about half the samples below the geometric mean
    frac = np.mean(a["alpha"] < math.sqrt(0.01 * 0.2))
    assert 0.35 < frac < 0.65


def test_chunk_plan_covers_every_pair_once():
    plan = ChunkPlan(n_points=7, n_scenarios=13, chunk_episodes=10)
    seen = np.concatenate([plan.chunk(k)[0] * 13 + plan.chunk(k)[1]
                           for k in range(plan.n_chunks)])
    np.testing.assert_array_equal(seen, np.arange(7 * 13))
    assert ChunkPlan.from_dict(plan.to_dict()) == plan
    with pytest.raises(IndexError):
        plan.chunk(plan.n_chunks)


def test_auto_chunk_size_depends_on_config_only():
    cfg = parse_sweep_config(base(**{"scenarios.count": 5000, "run.memory_mb": 256}))
    p1 = make_chunk_plan(cfg, 2, bytes_per_episode=100_000)
    assert p1.chunk_episodes % 64 == 0 and p1.chunk_episodes * 100_000 <= 256 * 2**20
    assert make_chunk_plan(cfg, 2, 100_000) == p1


def test_config_hash_tracks_what_changes_rows(tmp_path):
    h = parse_sweep_config(base()).config_hash()
    assert parse_sweep_config(base()).config_hash() == h
    assert parse_sweep_config(base(**{"scenarios.seed": 1})).config_hash() != h
    assert parse_sweep_config(base(**{"search.space.alpha": [0.02, 0.06]})).config_hash() != h
    assert parse_sweep_config(base(**{"objective.success": 2.0})).config_hash() != h
    # [planner.dwa] changes the rows; an empty one is the pipeline's configuration
    ramp = parse_sweep_config(base(**{"planner.dwa.rollout": "ramp"}))
    assert ramp.config_hash() != h and ramp.dwa == (("rollout", "ramp"),)
    assert parse_sweep_config(base(**{"planner.dwa": {}})).config_hash() == h


def test_every_shipped_sweep_file_is_valid():
    """What users copy from sweeps/ parses: sweep files and method comparisons alike."""
    import tomllib
    from pathlib import Path

    from jaxnav.sweep.compare import _method_config, load_compare_config
    files = sorted((Path(__file__).parents[1] / "sweeps").glob("*.toml"))
    assert len(files) >= 7
    for f in files:
        if "methods" in tomllib.loads(f.read_text()):
            cfg = load_compare_config(f)
            assert all(_method_config(cfg, m).method for m in cfg["methods"]), f
        else:
            assert load_sweep_config(f).method in ("grid", "random", "gradient"), f


@pytest.mark.parametrize("gen,name,value,field", [
    ("warehouse", "time_base_s", "ten", "time_base_s"),
    ("warehouse", "time_factor", [1.5], "time_factor"),
    ("warehouse", "time_factor", -1.0, "time_factor"),
    ("warehouse", "a_max", 0.0, "a_max"),  # a division by zero in the generator
    ("warehouse", "walls", "yes", "walls"),  # a string is truthy: not a boolean
    ("warehouse", "walls", 1, "walls"),
    ("warehouse", "size_m", [10.0], "size_m"),
    ("warehouse", "size_m", 10.0, "size_m"),
    ("warehouse", "size_m", [10.0, "x"], "size_m[1]"),
    ("warehouse", "speed", [0.8, 0.2], "speed"),
    ("warehouse", "radius", [0.3, float("nan")], "radius[1]"),
    ("warehouse", "n_obstacles", [1.5, 3], "n_obstacles[0]"),  # would be truncated to 1
    ("warehouse", "n_obstacles", [3, 1], "n_obstacles"),
    ("warehouse", "max_tries", 2.0, "max_tries"),
    ("warehouse", "clutter_density", True, "clutter_density"),
    ("warehouse", "orientation", "diagonal", "orientation"),
    ("warehouse", "with_labels", True, "with_labels"),  # the sweep needs the scenarios only
    ("warehouse", "density", 0.2, "density"),  # uniform's, not warehouse's
    ("uniform", "width", 20.5, "width"),
    ("uniform", "border_walls", "no", "border_walls"),
    ("uniform", "keep_free", [[1, 2], [3]], "keep_free[1]"),
])
def test_generator_options_are_type_checked(gen, name, value, field):
    with pytest.raises(ConfigError) as e:
        parse_sweep_config(base(**{"scenarios.generator": gen, f"scenarios.options.{name}":
                                   value}), file="s.toml")
    assert e.value.field == f"scenarios.options.{field}" and e.value.file == "s.toml", str(e.value)


def test_valid_generator_options_keep_their_hash():
    opts = {"size_m": [14.0, 14], "time_base_s": 10, "time_factor": 1.5, "walls": False,
            "n_obstacles": [0, 2], "orientation": "vertical", "speed": [0.2, 0.8]}
    cfg = parse_sweep_config(base(**{"scenarios.options": dict(opts)}))
    assert dict(cfg.scenarios.options) == opts  # as written (the hash of older sweeps holds)
    u = parse_sweep_config(base(**{"scenarios.generator": "uniform", "scenarios.options": {
        "width": 12, "height": 10, "density": 0.1, "keep_free": [[0, 0], [11, 9]],
        "border_walls": True}}))
    assert u.scenarios.generator == "uniform"
    with pytest.raises(ConfigError) as e:  # BARN worlds are not generated: no options
        parse_sweep_config(base(**{"scenarios.generator": "barn", "scenarios.count": 2,
                                   "scenarios.options": {"walls": True}}))
    assert e.value.field == "scenarios.options"


def test_option_table_matches_the_generators():
    """Every keyword jaxnav.sweep.evaluate.load_scenarios passes on has a type in the config."""
    import inspect

    from jaxnav import maps
    from jaxnav.sim.generator import generate_scenarios
    from jaxnav.sweep.config import generator_options
    own = set(inspect.signature(generate_scenarios).parameters)
    for gen, fn in (("warehouse", maps.warehouse), ("uniform", maps.uniform)):
        names = (own | set(inspect.signature(fn).parameters)) - {"kind", "count", "seed",
                                                                 "map_params"}
        assert set(generator_options(gen)) == names, gen


def test_comparison_options_are_type_checked(tmp_path):
    from jaxnav.sweep.compare import load_compare_config
    text = """
[scenarios]
generator = "warehouse"
count = 2
seed = 0
[scenarios.options]
walls = "yes"
[test]
count = 2
seed = 1
[objective]
success = 1.0
[methods.grid]
method = "grid"
[methods.grid.space]
alpha = [0.05]
"""
    (tmp_path / "c.toml").write_text(text)
    with pytest.raises(ConfigError) as e:
        load_compare_config(tmp_path / "c.toml")
    assert e.value.field == "scenarios.options.walls" and e.value.file.endswith("c.toml")
