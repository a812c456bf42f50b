"""jaxnav.sweep.compare: the comparison file's checks, the interval formulas, and a tiny
end-to-end comparison whose rows jaxnav.simulate reproduces from each method's best.json."""

import json
import math

import numpy as np
import pytest

pytest.importorskip("pyarrow")
pd = pytest.importorskip("pandas")

from jaxnav.cli import main
from jaxnav.errors import ConfigError
from jaxnav.sweep.compare import load_compare_config, mean_ci, run_comparison, wilson

TOML = """
name = "tiny-compare"
reference = "grid"
[scenarios]
files = "train/*.json"
[test]
files = "test/*.json"
[planner]
name = "improved"
astar_safety_distance = "robot"
[objective]
success = 1.0
travel_time = -0.01
collision = -1.0
[baselines]
paper = true
defaults = false
[methods.grid]
method = "grid"
[methods.grid.space]
alpha = [0.03, 0.1]
[methods.random]
method = "random"
samples = 2
[methods.random.space]
alpha = {lo = 0.01, hi = 0.3, log = true}
[methods.gradient]
method = "gradient"
[methods.gradient.space]
alpha = {lo = 0.01, hi = 0.3, log = true}
delta = {lo = 0.05, hi = 0.5, log = true}
[methods.gradient.gradient]
steps = 2
batch_size = 2
eval_every = 1
holdout_count = 2
"""


def test_wilson_and_mean_intervals():
    lo, hi = wilson(5, 10)  # the textbook value for 5 / 10
    assert lo == pytest.approx(0.2366, abs=1e-4) and hi == pytest.approx(0.7634, abs=1e-4)
    lo, hi = wilson(0, 20)
    assert lo == 0.0 and hi == pytest.approx(0.1611, abs=1e-4)
    assert all(math.isnan(x) for x in wilson(0, 0))
    x = np.array([1.0, 2.0, 3.0, 4.0])
    m, lo, hi = mean_ci(x)
    half = 1.959963984540054 * np.std(x, ddof=1) / 2
    assert (m, lo, hi) == pytest.approx((2.5, 2.5 - half, 2.5 + half))
    assert math.isnan(mean_ci([1.0])[1]) and math.isnan(mean_ci([])[0])


@pytest.fixture()
def folder(tmp_path):
    (tmp_path / "train").mkdir()
    (tmp_path / "test").mkdir()
    from jaxnav.sim.examples import room_scenarios
    from jaxnav.sim.scenario import save_scenario
    for i, s in enumerate(room_scenarios(6, 3, time_limit=12.0)[0]):
        save_scenario(s, tmp_path / "train" / f"room{i}.json")
    for i, s in enumerate(room_scenarios(4, 4, time_limit=12.0)[0]):
        save_scenario(s, tmp_path / "test" / f"room{i}.json")
    return tmp_path


@pytest.mark.parametrize("edit,field", [
    (("", "bogus = 1\n"), "bogus"),
    (("reference = \"grid\"", "reference = \"annealing\""), "reference"),
    (("paper = true", "papr = true"), "baselines.papr"),
    (("alpha = [0.03, 0.1]", "alpha = [0.03, -0.1]"), "methods.grid.space.alpha[1]"),
    (("steps = 2", "steps = 0"), "methods.gradient.gradient.steps"),
    (("files = \"test/*.json\"", "count = 3"), "test.count"),
])
def test_bad_comparison_file_names_the_key(folder, edit, field):
    old, new = edit
    text = TOML.replace(old, new, 1) if old else new + TOML
    (folder / "c.toml").write_text(text)
    with pytest.raises(ConfigError) as e:
        load_compare_config(folder / "c.toml")
    assert e.value.field == field, str(e.value)
    assert main(["compare", str(folder / "c.toml"), "--quiet"]) == 2


def test_generated_test_set_needs_another_seed(folder):
    text = (TOML.replace('files = "train/*.json"', 'generator = "warehouse"\ncount = 3\nseed = 5')
            .replace('files = "test/*.json"', "count = 3\nseed = 5"))
    (folder / "c.toml").write_text(text)
    with pytest.raises(ConfigError) as e:
        load_compare_config(folder / "c.toml")
    assert e.value.field == "test.seed"


def test_tiny_comparison_table_and_reproduction(folder):
    from jaxnav.params import load_params_file
    from jaxnav.sim import load_scenario, simulate
    from jaxnav.sweep import load_results
    (folder / "c.toml").write_text(TOML)
    res = run_comparison(folder / "c.toml", folder / "out", quiet=True)
    t = res.table.set_index("method")
    assert list(t.index) == ["paper", "grid", "random", "gradient"]
    assert list(t["kind"]) == ["baseline", "grid", "random", "gradient"]
    assert (t["test_episodes"] == 4).all()
    # tuning cost: grid 2 points x 6, random 2 x 6, gradient 2 x 2 soft + 3 x 2 hard, paper 0
    assert list(t["tuning_episodes"]) == [0, 12, 12, 10]
    assert t.loc["gradient", "tuning_episodes_vs_ref"] == pytest.approx(10 / 12)
    assert t.loc["grid", "objective_vs_ref"] == pytest.approx(0.0)
    out = folder / "out"
    for name in ("comparison.csv", "comparison.md", "comparison.json"):
        assert (out / name).is_file()
    md = (out / "comparison.md").read_text()
    assert "| gradient (gradient) |" in md and "Δ objective vs grid" in md
    summary = json.loads((out / "comparison.json").read_text())
    assert summary["reference"] == "grid" and len(summary["rows"]) == 4
    files = sorted((folder / "test").glob("*.json"))
    scenarios = [load_scenario(f) for f in files]
    for name in ("gradient", "paper"):
        params = load_params_file(out / name / "best.json")
        ref = simulate(scenarios, "improved", params=params, keep_trajectory=False)
        rows = load_results(out / "test" / name).sort_values("scenario_id")
        assert [r["reason"] for r in ref] == list(rows["reason"])
        assert [r["steps"] for r in ref] == list(rows["steps"])
        obj = np.mean([float(r["success"]) - 0.01 * r["travel_time"] - float(r["collision"])
                       for r in ref])
        assert obj == pytest.approx(t.loc[name, "objective_mean"], abs=1e-9)
        succ = np.mean([r["success"] for r in ref])
        assert succ == pytest.approx(t.loc[name, "success_rate"])
    # a second call reuses every finished sweep and test evaluation
    again = run_comparison(folder / "c.toml", folder / "out", quiet=True)
    assert not any(r.episodes_run for r in again.runs.values())
    pd.testing.assert_frame_equal(again.table.drop(columns=["tuning_wall_s"]),
                                  res.table.drop(columns=["tuning_wall_s"]))
