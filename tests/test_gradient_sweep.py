"""method = "gradient": config keys and their errors, the bounded parameterisation, the split,
an end-to-end run on tiny room scenarios (store layout, episode counts, best.json reproduced
by jaxnav.simulate), resume after an interruption, and the outer search over A*'s D."""

import json
import math

import numpy as np
import pytest

pytest.importorskip("pyarrow")
pytest.importorskip("pandas")

from jaxnav.errors import ConfigError
from jaxnav.params import load_params_file
from jaxnav.sweep import load_results, run_sweep, store
from jaxnav.sweep.config import Dimension, GradientSpec, parse_sweep_config
from jaxnav.sweep.gradient import (
    LOG_COLUMNS,
    Reparam,
    clipped_mean_gradient,
    load_gradient_log,
    minibatch,
    outer_points,
    replaces_incumbent,
    select_evaluation,
    split_scenarios,
    start_z,
    temperature_at,
)

_DELETE = object()


def base(**over):
    cfg = {
        "scenarios": {"generator": "warehouse", "count": 10, "seed": 0},
        "planner": {"name": "improved", "astar_safety_distance": "robot"},
        "search": {"method": "gradient",
                   "space": {"alpha": {"lo": 0.01, "hi": 0.3, "log": True},
                             "delta": {"lo": 0.05, "hi": 0.5, "log": True}}},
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


# ------------------------------------------------------------------------------ config
def test_gradient_config_defaults_and_keys():
    cfg = parse_sweep_config(base(**{"search.seed": 7}))
    assert cfg.method == "gradient" and cfg.gradient == GradientSpec(seed=7)
    assert cfg.to_dict()["search"]["gradient"]["optimizer"] == "adam"
    cfg = parse_sweep_config(base(**{"search.gradient": {
        "optimizer": "sgd", "learning_rate": 0.5, "steps": 3, "batch_size": 2,
        "temperature": {"start": 1.0, "end": 0.1}, "eval_every": 1, "patience": 0,
        "holdout_count": 3, "seed": 4, "init": "center", "clip_norm": 0.0,
        "gradient_decay": 1.0, "geometry_gradient": "none", "max_soft_steps": 50}}))
    g = cfg.gradient
    assert (g.optimizer, g.steps, g.temperature_start, g.temperature_end, g.holdout_count,
            g.init, g.geometry_gradient, g.max_soft_steps) == ("sgd", 3, 1.0, 0.1, 3, "center",
                                                               "none", 50)
    constant = parse_sweep_config(base(**{"search.gradient.temperature": 0.2})).gradient
    assert constant.temperature_start == constant.temperature_end == 0.2
    # other methods' configs (and so their hashes) carry no gradient section
    grid = parse_sweep_config(base(**{"search.method": "grid",
                                      "search.space": {"alpha": [0.05]}}))
    assert grid.gradient is None and "gradient" not in grid.to_dict()["search"]
    # the gradient settings are part of the hash
    assert (parse_sweep_config(base()).config_hash()
            != parse_sweep_config(base(**{"search.gradient.steps": 3})).config_hash())


@pytest.mark.parametrize("path,value,field", [
    ("search.gradient.steps", 0, "search.gradient.steps"),
    ("search.gradient.batch_size", 1.5, "search.gradient.batch_size"),
    ("search.gradient.optimizer", "lbfgs", "search.gradient.optimizer"),
    ("search.gradient.learning_rate", 0.0, "search.gradient.learning_rate"),
    ("search.gradient.learning_rate", math.nan, "search.gradient.learning_rate"),
    ("search.gradient.temperature", {"start": 0.0, "end": 0.1},
     "search.gradient.temperature.start"),
    ("search.gradient.temperature", {"start": 1.0, "stop": 0.1},
     "search.gradient.temperature.stop"),
    ("search.gradient.temperature", -1.0, "search.gradient.temperature"),
    ("search.gradient.holdout_fraction", 1.0, "search.gradient.holdout_fraction"),
    ("search.gradient.holdout_count", 0, "search.gradient.holdout_count"),
    ("search.gradient.patience", -1, "search.gradient.patience"),
    ("search.gradient.gradient_decay", 2.0, "search.gradient.gradient_decay"),
    ("search.gradient.geometry_gradient", "some", "search.gradient.geometry_gradient"),
    ("search.gradient.init", "random", "search.gradient.init"),
    ("search.gradient.lr", 0.1, "search.gradient.lr"),
    ("search.gradient.init", {"alpha": 0.5}, "search.gradient.init.alpha"),  # outside its range
    ("search.gradient.init", {"gamma": 0.1}, "search.gradient.init.gamma"),  # not tuned
    ("search.gradient.init", {"alfa": 0.1}, "search.gradient.init.alfa"),
    ("search.gradient.init", {"alpha": "low"}, "search.gradient.init.alpha"),
    ("search.gradient.init", {}, "search.gradient.init"),
    ("search.gradient.init", 3, "search.gradient.init"),
    ("search.gradient.min_gain_se", -1.0, "search.gradient.min_gain_se"),
    ("search.gradient.min_gain_se", "2", "search.gradient.min_gain_se"),
    ("search.gradient.min_gain_se", math.nan, "search.gradient.min_gain_se"),
    ("search.space.alpha", {"lo": 0.01, "hi": 0.3, "num": 4}, "search.space.alpha.num"),
    ("search.space.goal_tolerance", {"lo": 0.2, "hi": 0.5}, "search.space.goal_tolerance"),
    ("search.space.key_node_switch", {"lo": 0.4, "hi": 0.8}, "search.space.key_node_switch"),
    ("search.space.delta", {"lo": 0.2, "hi": 0.2}, "search.space.delta"),
    ("search.space", {"alpha": [0.05, 0.1]}, "search.space"),  # nothing to tune
    # D sets the global plan's configuration-space margin (and, tied to A*'s smoothing
    # distance, that too): it changes the path discretely, so lists only, in every A* mode
    ("search.space.safety_distance", {"lo": 0.1, "hi": 0.5}, "search.space.safety_distance"),
])
def test_bad_gradient_config_names_the_key(path, value, field):
    with pytest.raises(ConfigError) as e:
        parse_sweep_config(base(**{path: value}), file="x.toml")
    assert e.value.field == field, str(e.value)


def test_start_values_start_the_descent_there():
    cfg = parse_sweep_config(base(**{"search.gradient.init": {"alpha": 0.2}}))
    assert cfg.gradient.start_values() == {"alpha": 0.2}
    # the order of the keys does not matter
    assert (parse_sweep_config(base(**{"search.gradient.init": {"delta": 0.1, "alpha": 0.2}}))
            == parse_sweep_config(base(**{"search.gradient.init": {"alpha": 0.2, "delta": 0.1}})))
    assert cfg.to_dict()["search"]["gradient"]["init"] == {"alpha": 0.2}
    assert cfg.config_hash() != parse_sweep_config(base()).config_hash()
    reparam = Reparam.from_space(cfg.space)
    start = {"alpha": 0.05, "delta": 0.2}  # the base values
    x = reparam.values_np(start_z(cfg.gradient, reparam, start))
    np.testing.assert_allclose(x, [0.2, 0.2], rtol=1e-5)  # alpha from init, delta from the base
    x = reparam.values_np(start_z(parse_sweep_config(base()).gradient, reparam, start))
    np.testing.assert_allclose(x, [0.05, 0.2], rtol=1e-5)
    centre = start_z(parse_sweep_config(base(**{"search.gradient.init": "center"})).gradient,
                     reparam, start)
    np.testing.assert_array_equal(centre, [0.0, 0.0])
    # a list dimension is an outer search, not a start
    with pytest.raises(ConfigError) as e:
        parse_sweep_config(base(**{"search.space.gamma": [0.1, 0.2],
                                   "search.gradient.init": {"gamma": 0.1}}))
    assert e.value.field == "search.gradient.init.gamma" and "outer search" in e.value.problem


def test_gradient_table_only_with_method_gradient():
    with pytest.raises(ConfigError) as e:
        parse_sweep_config(base(**{"search.method": "grid", "search.space": {"alpha": [0.1]},
                                   "search.gradient": {"steps": 3}}))
    assert e.value.field == "search.gradient"


@pytest.mark.parametrize("mode", ["robot", "safety_distance", 0.4])
def test_d_as_a_range_is_refused_in_every_astar_mode(mode):
    with pytest.raises(ConfigError) as e:
        parse_sweep_config(base(**{"planner.astar_safety_distance": mode,
                                   "search.space.safety_distance": {"lo": 0.1, "hi": 0.5}}))
    assert e.value.field == "search.space.safety_distance"
    assert "list" in e.value.problem


def test_tied_d_as_a_list_is_an_outer_search():
    cfg = parse_sweep_config(base(**{"planner.astar_safety_distance": "safety_distance",
                                     "search.space.safety_distance": [0.3, 0.45]}))
    assert outer_points(cfg.space) == [{"safety_distance": 0.3}, {"safety_distance": 0.45}]
    assert outer_points(parse_sweep_config(base()).space) == [{}]


# ------------------------------------------------------------------------------ pieces
def test_reparam_stays_in_bounds_and_round_trips():
    r = Reparam.from_space([Dimension("alpha", lo=0.01, hi=0.3, log=True),
                            Dimension("delta", lo=0.05, hi=0.5)])
    z = np.array([[-50.0, 50.0], [0.0, 0.0], [3.0, -2.0]])
    for zi in z:
        x = r.values_np(zi)
        assert 0.01 <= x[0] <= 0.3 and 0.05 <= x[1] <= 0.5
        np.testing.assert_allclose(np.asarray(r.values(zi.astype(np.float32))), x, rtol=1e-5)
    np.testing.assert_allclose(r.values_np([0.0, 0.0]), [math.sqrt(0.01 * 0.3), 0.275])
    x = np.array([0.05, 0.2])
    np.testing.assert_allclose(r.values_np(r.to_z(x)), x, rtol=1e-9)
    # a start on the bound moves inside (the sigmoid is not flat there)
    np.testing.assert_allclose(r.values_np(r.to_z([0.3, 0.05]))[1], 0.05 + 0.05 * 0.45)


def test_split_minibatch_and_temperature_are_reproducible():
    spec = GradientSpec(holdout_fraction=0.25, seed=3, batch_size=4, steps=11)
    tr, ho = split_scenarios(20, spec)
    assert len(ho) == 5 and len(tr) == 15 and not set(tr) & set(ho)
    assert sorted([*tr, *ho]) == list(range(20))
    t2, h2 = split_scenarios(20, spec)
    assert list(tr) == list(t2) and list(ho) == list(h2)
    assert list(split_scenarios(20, GradientSpec(holdout_count=2))[1]) != list(ho)
    b = minibatch(spec, tr, 0, 5)
    assert len(b) == 4 and set(b) <= set(tr) and len(set(b)) == 4
    assert list(b) == list(minibatch(spec, tr, 0, 5))
    assert list(b) != list(minibatch(spec, tr, 0, 6))
    assert temperature_at(spec, 0) == pytest.approx(0.5)
    assert temperature_at(spec, 10) == pytest.approx(0.05)
    assert temperature_at(spec, 5) == pytest.approx(math.sqrt(0.5 * 0.05))
    assert temperature_at(spec, 11) == pytest.approx(0.05)  # the final evaluation's row
    with pytest.raises(ConfigError):
        split_scenarios(3, GradientSpec(holdout_count=3))


# ------------------------------------------------------------------------------ end to end
TOML = """
[scenarios]
files = "scn/*.json"
[planner]
name = "improved"
astar_safety_distance = "robot"
[planner.dwa]             # the paper's DWA without the traffic rules: the data these tests read
give_way = false
blind_corner_caution = false
step_aside = false
[search]
method = "gradient"
[search.space]
alpha = {lo = 0.01, hi = 0.3, log = true}
delta = {lo = 0.05, hi = 0.6, log = true}
[search.gradient]
steps = 4
batch_size = 2
eval_every = 2
holdout_count = 2
temperature = {start = 0.5, end = 0.1}
learning_rate = 0.3
patience = 0
[objective]
success = 1.0
travel_time = -0.01
collision = -1.0
"""
N_SCENARIOS = 6


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    from jaxnav.sim.examples import room_scenarios
    from jaxnav.sim.scenario import save_scenario
    root = tmp_path_factory.mktemp("grad")
    (root / "scn").mkdir()
    for i, s in enumerate(room_scenarios(N_SCENARIOS, 3, time_limit=12.0)[0]):
        save_scenario(s, root / "scn" / f"room{i}.json")
    cfg = root / "gradient.toml"
    cfg.write_text(TOML)
    res = run_sweep(cfg, root / "ref", quiet=True, plots=True)
    return root, cfg, res


def test_store_layout_log_and_episode_counts(tiny):
    root, _, res = tiny
    out = root / "ref"
    for name in ("manifest.json", "summary.csv", "best.json", "gradient_log.parquet",
                 "plots/gradient_curves.png", "plots/gradient_params.png"):
        assert (out / name).is_file(), name
    df = load_results(out)
    # evaluations at steps 0, 2, 4: three points of 2 held-out episodes each
    assert sorted(df["point_id"].unique()) == [0, 1, 2]
    assert list(df.groupby("point_id")["step"].first()) == [0, 2, 4]
    assert len(df) == res.episodes == 6
    log = load_gradient_log(out)
    assert set(LOG_COLUMNS) <= set(log.columns) and {"alpha", "delta"} <= set(log.columns)
    assert list(log["step"]) == [0, 1, 2, 3, 4]
    assert np.all(np.isfinite(log["loss"].iloc[:4])) and np.isnan(log["loss"].iloc[4])
    assert np.all(np.isfinite(log["grad_norm"].iloc[:4]))
    # 2 training episodes per step: a standard error, and the ratio the run reports
    se = log["grad_se"].iloc[:4].to_numpy()
    assert np.all(np.isfinite(se)) and np.all(se >= 0)
    np.testing.assert_allclose(log["grad_snr"].iloc[:4], log["grad_norm"].iloc[:4] / se,
                               rtol=1e-5)
    assert list(log["eval_point_id"]) == [0, -1, 1, -1, 2]
    evaluated = log[log["eval_point_id"] >= 0]
    means = df.groupby("point_id")["objective"].mean()
    np.testing.assert_allclose(evaluated["holdout_objective"], means.to_numpy())
    # parameters stay inside their bounds; the logged ones are those evaluated
    assert log["alpha"].between(0.01, 0.3).all() and log["delta"].between(0.05, 0.6).all()
    for _, r in evaluated.iterrows():
        row = df[df["point_id"] == r["eval_point_id"]].iloc[0]
        assert row["alpha"] == pytest.approx(r["alpha"], rel=1e-6)
    best = json.loads((out / "best.json").read_text())
    soft, hard = 4 * 2, 3 * 2
    assert best["episodes_evaluated"] == soft + hard == log["episodes_total"].iloc[-1]
    assert best["held_out"]["episodes_soft"] == soft
    assert best["held_out"]["episodes_hard"] == hard
    assert best["method"] == "gradient"
    assert best["objective"] == pytest.approx(means.max())
    assert best["point_id"] == int(means.idxmax())
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["status"] == "complete" and manifest["episodes_evaluated"] == soft + hard
    held = manifest["gradient"]["holdout_ids"]
    assert held == best["held_out"]["scenario_ids"] and len(held) == 2
    assert set(held).isdisjoint(manifest["gradient"]["train_ids"])


def test_best_json_reproduces_the_held_out_evaluation_with_simulate(tiny):
    """jaxnav simulate --params best.json on the held-out scenarios = the stored rows."""
    from jaxnav.sim import load_scenario, simulate
    root, _, _ = tiny
    out = root / "ref"
    best = json.loads((out / "best.json").read_text())
    params = load_params_file(out / "best.json")
    files = sorted((root / "scn").glob("*.json"))
    held = [load_scenario(files[i]) for i in best["held_out"]["scenario_ids"]]
    ref = simulate(held, "improved", params=params, keep_trajectory=False)
    rows = load_results(out)
    rows = rows[rows["point_id"] == best["point_id"]].sort_values("scenario_id")
    assert [r["scenario"] for r in ref] == list(rows["scenario"])
    for (_, row), r in zip(rows.iterrows(), ref):
        # outcomes exactly; clearance to float rounding (the sweep's lanes and simulate's batch
        # pad to different shapes, which XLA may round differently)
        assert row["reason"] == r["reason"] and row["steps"] == r["steps"]
        assert row["travel_time"] == pytest.approx(r["travel_time"], abs=1e-5)
        assert row["min_clearance"] == pytest.approx(r["min_clearance"], abs=2e-3)
    from jaxnav.sweep.summary import episode_objective
    obj = episode_objective({k: np.array([r[k] for r in ref], float)
                             for k in ("success", "travel_time", "collision")},
                            (("success", 1.0), ("travel_time", -0.01), ("collision", -1.0)))
    assert obj.mean() == pytest.approx(best["held_out"]["objective"], abs=1e-9)


class _Interrupting:
    """The simulator's evaluator, interrupted at its n-th evaluation (a kill mid-run)."""

    def __init__(self, n):
        from jaxnav.sweep.evaluate import SimEvaluator
        self.inner, self.n, self.calls = SimEvaluator(), n, 0

    def __getattr__(self, name):
        return getattr(self.inner, name)

    def evaluate(self, *a, **k):
        self.calls += 1
        if self.calls == self.n:
            raise KeyboardInterrupt
        return self.inner.evaluate(*a, **k)


def test_resume_after_an_interruption_gives_the_same_run(tiny):
    root, cfg, _ = tiny
    out = root / "resumed"
    with pytest.raises(KeyboardInterrupt):
        run_sweep(cfg, out, quiet=True, plots=False, evaluator=_Interrupting(3))
    assert json.loads((out / "manifest.json").read_text())["status"] == "running"
    with pytest.raises(ConfigError):  # a folder holding a run needs --resume
        run_sweep(cfg, out, quiet=True, plots=False)
    res = run_sweep(cfg, out, resume=True, quiet=True, plots=False)
    assert res.episodes_run == 2 * 2 + 2  # steps 2, 3 and the evaluation at step 4
    a, b = load_results(root / "ref"), load_results(out)
    assert list(a.columns) == list(b.columns)
    for col in ("point_id", "scenario_id", "alpha", "delta", "reason", "steps", "objective"):
        assert list(a[col]) == list(b[col]), col
    la, lb = load_gradient_log(root / "ref"), load_gradient_log(out)
    for col in ("step", "alpha", "delta", "eval_point_id", "episodes_total"):
        np.testing.assert_allclose(la[col], lb[col], rtol=1e-6)
    ba = json.loads((root / "ref" / "best.json").read_text())
    bb = json.loads((out / "best.json").read_text())
    assert ba["params"] == bb["params"] and ba["episodes_evaluated"] == bb["episodes_evaluated"]
    # resuming a finished run recomputes nothing
    again = run_sweep(cfg, out, resume=True, quiet=True, plots=False)
    assert again.episodes_run == 0 and again.best["params"] == bb["params"]


def test_replacing_the_incumbent_needs_a_shown_gain():
    rng = np.random.default_rng(0)
    inc = rng.normal(size=200)
    noise = rng.normal(scale=0.5, size=200)
    noise -= noise.mean()
    noisy = inc + 0.02 + noise  # mean gain 0.02, SE of the gain ~0.035
    clear = inc + 0.2 + noise
    assert replaces_incumbent(noisy, inc, 0.0) and not replaces_incumbent(noisy, inc, 2.0)
    assert replaces_incumbent(clear, inc, 2.0)
    assert not replaces_incumbent(inc, inc, 0.0)  # a tie keeps the incumbent
    assert not replaces_incumbent([1.0, 0.0], [0.0, 1.0], 0.0)  # equal means, other scenarios
    assert not replaces_incumbent(inc - 0.1, inc, 0.0)
    # one scenario: any gain with min_gain_se = 0, none can be shown otherwise
    assert replaces_incumbent([1.0], [0.0], 0.0) and not replaces_incumbent([1.0], [0.0], 1.0)
    # by hand: gains 0.1, 0.3 -> mean 0.2, SE = std(ddof=1) / sqrt(2) = 0.1
    assert replaces_incumbent([0.1, 0.3], [0.0, 0.0], 1.99)
    assert not replaces_incumbent([0.1, 0.3], [0.0, 0.0], 2.01)


def test_select_evaluation_walks_the_evaluations_in_order():
    import pandas as pd
    base_obj = np.array([0.0, 1.0, 0.0, 1.0])
    rows = []
    for pid, shift in enumerate([0.0, 0.05, -0.2, 0.05]):
        noise = np.array([0.5, -0.5, 0.4, -0.4]) * (pid % 2)
        for sid, x in enumerate(base_obj + shift + noise):
            rows.append({"point_id": pid, "scenario_id": sid, "objective": x})
    df = pd.DataFrame(rows).sample(frac=1.0, random_state=1)  # order of rows does not matter
    means = df.groupby("point_id")["objective"].mean()
    assert select_evaluation(df, 0.0) == int(means.idxmax()) == 1  # first of the tied best
    assert select_evaluation(df, 2.0) == 0  # +0.05 with noise 0.45: not shown


def test_a_gated_run_keeps_its_start_and_stops_on_patience(tiny):
    """min_gain_se: the same descent (patience 0: the same rows), but best.json stays at the start
    unless a gain is shown; with patience, unshown gains count as no improvement; resumable."""
    root, _, _ = tiny
    # an objective that differs between evaluations on the two held-out scenarios (the tiny
    # run's episodes all time out, so its success/time/collision objective ties everywhere)
    toml = TOML.replace("success = 1.0\ntravel_time = -0.01\ncollision = -1.0",
                        "final_goal_distance = -1.0")
    (root / "plain.toml").write_text(toml)
    plain = run_sweep(root / "plain.toml", root / "plain", quiet=True, plots=False)
    gated_toml = toml.replace("[search.gradient]\n", "[search.gradient]\nmin_gain_se = 100.0\n")
    (root / "gated.toml").write_text(gated_toml)
    gated = run_sweep(root / "gated.toml", root / "gated", quiet=True, plots=False)
    a, b = load_results(root / "plain"), load_results(root / "gated")
    for col in ("point_id", "scenario_id", "alpha", "delta", "reason", "steps", "objective"):
        assert list(a[col]) == list(b[col]), col
    means = a.groupby("point_id")["objective"].mean()
    assert plain.best["point_id"] == int(means.idxmax()) != 0  # the ungated rule: the highest
    assert gated.best["point_id"] == 0 and gated.best["held_out"]["step"] == 0
    first = a[a["point_id"] == 0].iloc[0]
    assert gated.best["params"]["alpha"] == pytest.approx(first["alpha"])
    # the walk against paired t statistics computed here
    obj = {p: g.sort_values("scenario_id")["objective"].to_numpy()
           for p, g in a.groupby("point_id")}
    t_stat = {p: np.mean(obj[p] - obj[0]) / (np.std(obj[p] - obj[0], ddof=1) / np.sqrt(2))
              for p in (1, 2)}
    k = float(np.mean(list(t_stat.values())))  # between the two when they differ
    expect = 0
    for p in (1, 2):
        d = obj[p] - obj[expect]
        if np.mean(d) > 0 and np.mean(d) > k * np.std(d, ddof=1) / np.sqrt(2):
            expect = p
    assert expect == 2  # these data: step 2 (point 1) shows less gain over step 0 than step 4
    assert select_evaluation(a, k) == expect
    # the default leaves the config (and its hash) as before the key existed
    assert "min_gain_se" not in parse_sweep_config(base()).to_dict()["search"]["gradient"]
    # patience 1: the evaluation at step 2 cannot show a gain over step 0, so the run stops
    # there (without the gate it would go on: step 2 scores higher)
    assert means[1] > means[0]
    (root / "gated_patience.toml").write_text(gated_toml.replace("patience = 0", "patience = 1"))
    out = root / "gated_patience"
    with pytest.raises(KeyboardInterrupt):  # killed at the second evaluation, then resumed
        run_sweep(root / "gated_patience.toml", out, quiet=True, plots=False,
                  evaluator=_Interrupting(2))
    stopped = run_sweep(root / "gated_patience.toml", out, resume=True, quiet=True, plots=False)
    df = load_results(out)
    assert list(df.groupby("point_id")["step"].first()) == [0, 2]
    assert stopped.best["point_id"] == 0


def test_outer_search_over_astar_d_plans_once_per_d(tiny):
    root, _, _ = tiny
    toml = (TOML.replace('astar_safety_distance = "robot"',
                         'astar_safety_distance = "safety_distance"')
            .replace("[search.gradient]", "safety_distance = [0.3, 0.45]\n[search.gradient]")
            .replace("steps = 4", "steps = 1").replace("eval_every = 2", "eval_every = 1"))
    cfg = root / "outer.toml"
    cfg.write_text(toml)
    res = run_sweep(cfg, root / "outer", quiet=True, plots=False)
    df = load_results(root / "outer")
    # two outer points, each evaluated at steps 0 and 1, with its own (fixed) D
    assert sorted(df["outer_id"].unique()) == [0, 1]
    assert list(df.groupby("point_id")["safety_distance"].first()) == [0.3, 0.3, 0.45, 0.45]
    assert len(list((root / "outer" / "cache").glob("plans-*.npz"))) == 2
    log = load_gradient_log(root / "outer")
    assert list(zip(log["outer_id"], log["step"])) == [(0, 0), (0, 1), (1, 0), (1, 1)]
    assert res.best["params"]["safety_distance"] in (0.3, 0.45)
    assert res.best["episodes_evaluated"] == 2 * (1 * 2) + 4 * 2
    assert store.read_manifest(root / "outer")["gradient"]["outer_points"] == [
        {"safety_distance": 0.3}, {"safety_distance": 0.45}]


def test_clipped_mean_gradient_against_numpy():
    rng = np.random.default_rng(4)
    g = rng.normal(size=(9, 3)).astype(np.float32) * rng.uniform(0.1, 5, size=(9, 1))
    g = g.astype(np.float32)
    ok = np.ones(9, bool)
    ok[[2, 7]] = False
    g[2, 1] = np.nan  # a non-finite episode is left out, whatever it holds
    for clip in (0.0, 1.0):
        mean, se, norm, n_ok = (np.asarray(a) for a in clipped_mean_gradient(g, ok, clip))
        h = g[ok].astype(np.float64)
        if clip > 0:
            h = h * np.minimum(1.0, clip / np.linalg.norm(h, axis=1))[:, None]
        ref_se = np.sqrt(np.sum(np.var(h, axis=0, ddof=1) / len(h)))
        np.testing.assert_allclose(mean, h.mean(0), rtol=1e-5, atol=1e-7)
        np.testing.assert_allclose(se, ref_se, rtol=1e-5)
        assert int(n_ok) == 7 and norm[2] == 0.0
    # one finite episode: no standard error
    one = np.zeros(9, bool)
    one[0] = True
    assert np.isnan(float(clipped_mean_gradient(g, one, 1.0)[1]))
