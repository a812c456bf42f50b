"""Write the analysis notebooks (``python notebooks/build_notebooks.py``).

The notebooks are generated from this file so that they stay reviewable as code; the ``.ipynb``
files are committed without outputs. Each runs top to bottom; ``JAXNAV_QUICK=1`` selects tiny
settings (what ``tests/test_notebooks.py`` runs), and ``JAXNAV_NOTEBOOK_OUT`` the folder they
write into (default ``out/notebooks``).
"""

from __future__ import annotations

from pathlib import Path

import nbformat
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook

HERE = Path(__file__).resolve().parent

SETUP = '''\
import os
from pathlib import Path

os.environ.setdefault("JAX_PLATFORMS", "cpu")
QUICK = os.environ.get("JAXNAV_QUICK", "0") not in ("", "0")
OUT = Path(os.environ.get("JAXNAV_NOTEBOOK_OUT", "out/notebooks")) / {name!r}
OUT.mkdir(parents=True, exist_ok=True)

import jaxnav.viz.episode  # noqa: F401  (sets the Agg backend; figures are shown with display)
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from IPython.display import Image, Markdown, display

import jaxnav
print("quick" if QUICK else "full", "settings; writing into", OUT)'''


def nb(cells, name):
    for i, c in enumerate(cells):  # stable ids: regenerating leaves unchanged cells unchanged
        c["id"] = f"{name.split('_')[0]}-{i:02d}"
    book = new_notebook(cells=cells, metadata={
        "kernelspec": {"display_name": "Python 3 (ipykernel)", "language": "python",
                       "name": "python3"},
        "language_info": {"name": "python"}})
    nbformat.validate(book)
    nbformat.write(book, HERE / name)


def md(text):
    return new_markdown_cell(text)


def code(text):
    return new_code_cell(text)


# ------------------------------------------------------------------------------ 01
def reproduction():
    return nb([
        md("# 01 · Reproducing the paper\n\n"
           "The paper's Table 1 (traditional vs improved A* on 50×50 maps, five start/goal "
           "groups), Table 2 (traditional vs improved DWA), Table 1-2 (the integrated planner "
           "against A*-APF and RRT-DWA) and its figures, through "
           "`jaxnav.reproduce.run_reproduce`: ours beside the paper's numbers. The paper's maps "
           "are not published, so every row is a mean over seeded random maps with its spread."
           "\n\n`JAXNAV_QUICK=1` runs a handful of maps per table (seconds, numbers only "
           "indicative); without it the full counts run (`jaxnav reproduce` does the same)."),
        code(SETUP.format(name="01_paper_reproduction")),
        code('''\
from jaxnav.reproduce import run_reproduce

if QUICK:
    tiny = dict(maps_per_group=2, sensitivity_densities=(0.2,), dwa_scenarios=3,
                comparison_scenarios=2, robustness_per_speed=1, speeds=(0.5,), gif_frames=8,
                bootstrap=50, timing_rerun=False)
    result = run_reproduce(OUT / "reproduce", quick=True, seed=0, progress=False, **tiny)
else:
    result = run_reproduce(OUT / "reproduce", quick=False, seed=0, progress=False)
rep = Path(result["out_dir"])
print(f"{result['wall_s']:.0f} s; files:", ", ".join(result["files"]))'''),
        md("## Table 1: traditional vs improved A*\n\nPlanning time, length, turns, "
           "cumulative turn angle and expanded nodes per start/goal group, ours beside the "
           "paper's."),
        code('''\
t1 = pd.read_csv(rep / "table1.csv")
t1'''),
        md("## Table 2 and Table 1-2: the local planners and the integrated comparison"),
        code('''\
display(pd.read_csv(rep / "table2.csv"))
display(pd.read_csv(rep / "table1_2.csv"))'''),
        md("## Ablation and robustness\n\nEach improvement switched on alone; and the "
           "minimum clearance as obstacles speed up by 50 % (the paper claims ≥ 0.3 m)."),
        code('''\
display(pd.read_csv(rep / "ablation.csv"))
display(pd.read_csv(rep / "robustness.csv"))'''),
        md("## Figures"),
        code('''\
for png in sorted(rep.glob("*.png")):
    print(png.name)
    display(Image(filename=str(png), width=520))'''),
        md("## The report\n\n`report.md` puts the relative changes beside the paper's "
           "(−17.2 % planning time, −49.4 % turns, −73.8 % turn angle, −2.0 % length, −61.5 % "
           "expanded nodes; DWA −14.7 % time, −21.1 % length) and says where we differ."),
        code('''\
display(Markdown((rep / "report.md").read_text()))'''),
    ], "01_paper_reproduction.ipynb")


# ------------------------------------------------------------------------------ 02
def sweep_analysis():
    return nb([
        md("# 02 · Sweep analysis\n\n"
           "A small grid sweep over the DWA weights with `jaxnav.sweep.run_sweep`, the results "
           "store loaded into pandas with `jaxnav.sweep.load_results`, and the usual views: "
           "heatmaps, the success/travel-time Pareto front, one-parameter sensitivity with "
           "95 % intervals, and the failure cases drawn with "
           "`jaxnav.viz.episode.plot_episode`."),
        code(SETUP.format(name="02_sweep_analysis")),
        code('''\
from jaxnav.sweep import load_results, run_sweep

n_scn = 4 if QUICK else 60
options = {"size_m": [14.0, 14.0], "time_base_s": 10.0,
           "time_factor": 1.5}
sweep = {
    "name": "notebook-grid",
    "scenarios": {"generator": "traffic", "count": n_scn, "seed": 3, "options": options},
    "planner": {"name": "improved", "astar_safety_distance": "robot"},
    "search": {"method": "grid", "space": {
        "alpha": [0.03, 0.1] if QUICK else [0.02, 0.05, 0.1, 0.2],
        "delta": [0.1, 0.3] if QUICK else [0.05, 0.1, 0.2, 0.4]}},
    "objective": {"success": 1.0, "travel_time": -0.01, "collision": -1.0},
}
res = run_sweep(sweep, OUT / "grid", resume=(OUT / "grid" / "manifest.json").exists(),
                quiet=True)
df = load_results(OUT / "grid")
print(f"{res.episodes} episodes, {len(res.summary)} points; best point {res.best['point_id']}"
      f" objective {res.best['objective']:.3f}")
df.head()'''),
        md("## Per-point summary\n\nOne row per parameter point (the `summary.csv` of the "
           "store): rates, travel time of the successful episodes, objective with its 95 % "
           "interval."),
        code('''\
cols = ["point_id", "alpha", "delta", "episodes", "success_rate", "collision_rate",
        "timeout_rate", "travel_time_mean", "objective_mean", "objective_ci_low",
        "objective_ci_high"]
res.summary[cols].sort_values("objective_mean", ascending=False)'''),
        md("## Heatmaps: objective and success over alpha × delta"),
        code('''\
fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
for ax, metric in zip(axes, ["objective", "success"]):
    grid = df.pivot_table(index="delta", columns="alpha", values=metric, aggfunc="mean")
    im = ax.imshow(grid.to_numpy(), origin="lower", cmap="viridis", aspect="auto")
    ax.set_xticks(range(grid.shape[1]), [f"{a:g}" for a in grid.columns])
    ax.set_yticks(range(grid.shape[0]), [f"{d:g}" for d in grid.index])
    for (i, j), v in np.ndenumerate(grid.to_numpy()):
        ax.text(j, i, f"{v:.2f}", ha="center", va="center", color="w", fontsize=8)
    ax.set_xlabel("alpha (heading)")
    ax.set_ylabel("delta (clearance)")
    ax.set_title(f"mean {metric}")
    fig.colorbar(im, ax=ax)
display(fig)
plt.close(fig)'''),
        md("## Pareto front: success vs travel time\n\nA point is on the front when no other "
           "point has both a higher success rate and a lower mean travel time."),
        code('''\
from jaxnav.sweep.summary import pareto_front

s = res.summary
front = pareto_front(s["success_rate"].to_numpy(), s["travel_time_mean"].to_numpy())
fig, ax = plt.subplots(figsize=(5.5, 4))
sc = ax.scatter(s["travel_time_mean"], s["success_rate"], c=s["objective_mean"], cmap="viridis")
if len(front):
    ax.plot(s["travel_time_mean"].iloc[front], s["success_rate"].iloc[front], "r-o", ms=4,
            label="Pareto front")
    ax.legend()
ax.set_xlabel("mean travel time of successful episodes (s)")
ax.set_ylabel("success rate")
fig.colorbar(sc, ax=ax, label="mean objective")
display(fig)
plt.close(fig)
s.iloc[front][["point_id", "alpha", "delta", "success_rate", "travel_time_mean"]]'''),
        md("## Sensitivity: mean objective per value, 95 % interval over the episodes"),
        code('''\
from jaxnav.sweep.summary import Z95

fig, axes = plt.subplots(1, 2, figsize=(10, 3.4))
for ax, p in zip(axes, ["alpha", "delta"]):
    g = df.groupby(p)["objective"]
    m, sd, n = g.mean(), g.std(ddof=1), g.count()
    ax.errorbar(m.index, m, yerr=Z95 * sd / np.sqrt(n), fmt="-o", capsize=3)
    ax.set_xscale("log")
    ax.set_xlabel(p)
    ax.set_ylabel("mean objective")
    ax.grid(alpha=0.3)
display(fig)
plt.close(fig)'''),
        md("## Outcomes by point\n\nWhy episodes fail: collisions, timeouts (and the stuck "
           "ones among them), per point."),
        code('''\
pd.crosstab([df["alpha"], df["delta"]], df["reason"], margins=True)'''),
        md("## Failure cases of the best point\n\nThe scenarios are regenerated from the "
           "sweep's seed (scenario *i* depends on (seed, *i*) only), simulated again with the "
           "best point's parameters keeping the trajectory, and drawn."),
        code('''\
from jaxnav.params import load_params_file
from jaxnav.sim import generate_scenarios, simulate
from jaxnav.viz.episode import plot_episode

best = load_params_file(OUT / "grid" / "best.json")
rows = df[df["point_id"] == res.best["point_id"]]
failed = rows[~rows["success"].astype(bool)]
pick = failed.head(2) if len(failed) else rows.head(1)
scenarios = generate_scenarios("traffic", n_scn, 3, **options)
chosen = [scenarios[i] for i in pick["scenario_id"]]
runs = simulate(chosen, "improved", params=best)
fig, axes = plt.subplots(1, len(runs), figsize=(6 * len(runs), 6), squeeze=False)
by_id = rows.set_index("scenario_id")
for ax, sid, r, scn in zip(axes[0], pick["scenario_id"], runs, chosen):
    plot_episode(r, scn, ax=ax)
    assert r["reason"] == by_id.loc[sid, "reason"]  # the very episode the store holds
display(fig)
plt.close(fig)'''),
    ], "02_sweep_analysis.ipynb")


# ------------------------------------------------------------------------------ 03
def gradient_tuning():
    return nb([
        md("# 03 · Gradient tuning\n\n"
           "`method = \"gradient\"` tunes alpha, delta, gamma and the DWA's soft margin D by "
           "gradient descent through the differentiable episode (`jaxnav.sim.soft`: softmax "
           "selection over the admissible candidates with an annealed temperature, smooth "
           "collision and goal probabilities), evaluating the hard planner on held-out "
           "scenarios as it goes. Here: the loss curves, the parameter trajectories, tuned vs "
           "default parameters on held-out maps, and a tuned run drawn."),
        code(SETUP.format(name="03_gradient_tuning")),
        code('''\
from jaxnav.sweep import load_results, run_sweep
from jaxnav.sweep.gradient import load_gradient_log

n_scn = 6 if QUICK else 120
options = {"size_m": [14.0, 14.0], "time_base_s": 10.0,
           "time_factor": 1.5}
sweep = {
    "name": "notebook-gradient",
    "scenarios": {"generator": "warehouse", "count": n_scn, "seed": 5, "options": options},
    "planner": {"name": "improved", "astar_safety_distance": "robot"},
    "search": {"method": "gradient", "space": {
        "alpha": {"lo": 0.01, "hi": 0.3, "log": True},
        "delta": {"lo": 0.05, "hi": 0.5, "log": True},
        "gamma": {"lo": 0.02, "hi": 0.3, "log": True},
        # D plans the global path (discrete): a list is an outer search, one run per D
        "safety_distance": [0.15] if QUICK else [0.1, 0.2]},
        "gradient": {"steps": 2 if QUICK else 20, "batch_size": 2 if QUICK else 8,
                     "eval_every": 1 if QUICK else 10, "holdout_count": 2 if QUICK else 30,
                     "learning_rate": 0.15, "temperature": {"start": 0.2, "end": 0.02},
                     "patience": 0}},
    "objective": {"success": 1.0, "travel_time": -0.01, "collision": -1.0},
}
res = run_sweep(sweep, OUT / "gradient", resume=(OUT / "gradient" / "manifest.json").exists(),
                quiet=True)
log = load_gradient_log(OUT / "gradient")
print(f"episodes simulated: {res.best['episodes_evaluated']} "
      f"({res.best['held_out']['episodes_soft']} soft, {res.best['held_out']['episodes_hard']}"
      f" hard); best evaluation at step {res.best['held_out']['step']}")
log'''),
        md("## Loss, gradient norm and held-out objective per step\n\nThe loss is the soft "
           "episode's (negated objective plus the progress shaping term) on each step's "
           "minibatch; the held-out objective is the hard planner's on scenarios never "
           "trained on."),
        code('''\
fig, axes = plt.subplots(1, 4, figsize=(16, 3.3))
for o, g in log.groupby("outer_id"):  # one line per outer point (D value)
    label = f"outer {o}"
    axes[0].plot(g["step"], g["loss"], "-o", ms=3, label=label)
    axes[1].semilogy(g["step"], g["grad_norm"], "-o", ms=3, label=f"{label}: applied")
    axes[1].semilogy(g["step"], g["grad_norm_raw"], "--", label=f"{label}: median per episode")
    ev = g[g["eval_point_id"] >= 0]
    axes[2].plot(ev["step"], ev["holdout_objective"], "-o", label=label)
axes[0].set_title("training loss (soft)")
axes[1].legend(fontsize=7)
axes[1].set_title("gradient norm")
axes[2].set_title("held-out objective (hard)")
axes[3].semilogy(log["step"], log["temperature"], "-")
axes[3].set_title("temperature")
for ax in axes:
    ax.set_xlabel("step")
    ax.grid(alpha=0.3)
display(fig)
plt.close(fig)'''),
        md("## Parameter trajectories (inside their bounds), one line per D"),
        code('''\
names = ["alpha", "delta", "gamma"]
d_values = [d.values for d in res.config.space if d.name == "safety_distance"][0]
fig, axes = plt.subplots(1, 3, figsize=(13, 3.2))
for ax, n in zip(axes, names):
    for o, g in log.groupby("outer_id"):
        ax.plot(g["step"], g[n], "-o", ms=3, label=f"D = {d_values[o]:g} m")
    dim = next(d for d in res.config.space if d.name == n)
    ax.axhline(dim.lo, ls=":", color="0.5")
    ax.axhline(dim.hi, ls=":", color="0.5")
    ax.set_yscale("log")
    ax.set_title(n)
    ax.set_xlabel("step")
axes[0].legend(fontsize=7)
display(fig)
plt.close(fig)'''),
        md("## Tuned vs defaults on the held-out maps\n\nBoth parameter sets driven by the "
           "hard planner (`jaxnav.simulate`) on the held-out scenarios. The tuned row equals "
           "the stored evaluation of `best.json` (same episodes)."),
        code('''\
from jaxnav.dwa import DWAParams
from jaxnav.params import load_params_file
from jaxnav.sim import generate_scenarios, simulate
from jaxnav.sweep.compare import mean_ci, wilson

held = res.best["held_out"]["scenario_ids"]
scenarios = generate_scenarios("warehouse", n_scn, 5, **options)
held_scn = [scenarios[i] for i in held]
tuned = load_params_file(OUT / "gradient" / "best.json")
rows = []
runs = {}
for label, p in [("defaults", DWAParams.default()), ("gradient-tuned", tuned)]:
    r = simulate(held_scn, "improved", params=p)
    runs[label] = r
    ok = np.array([x["success"] for x in r])
    obj = np.array([float(x["success"]) - 0.01 * x["travel_time"] - float(x["collision"])
                    for x in r])
    m, lo, hi = mean_ci(obj)
    slo, shi = wilson(int(ok.sum()), len(ok))
    rows.append({"params": label, "episodes": len(r), "success": ok.mean(),
                 "success 95% CI": f"[{slo:.2f}, {shi:.2f}]",
                 "collision": np.mean([x["collision"] for x in r]), "objective": m,
                 "objective 95% CI": f"[{lo:.3f}, {hi:.3f}]"})
table = pd.DataFrame(rows)
stored = load_results(OUT / "gradient")
stored = stored[stored["point_id"] == res.best["point_id"]]
assert abs(table.loc[1, "objective"] - stored["objective"].mean()) < 1e-9
table'''),
        md("## A tuned run"),
        code('''\
from jaxnav.viz.episode import plot_episode

r = runs["gradient-tuned"]
i = int(np.argmax([x["success"] for x in r]))  # a success if there is one
fig, ax = plt.subplots(figsize=(6.5, 6.5))
plot_episode(r[i], held_scn[i], ax=ax)
display(fig)
plt.close(fig)'''),
        md("## Method comparison (held-out test scenarios)\n\n"
           "`jaxnav compare sweeps/compare_methods.toml --out out/compare` tunes grid, random "
           "and gradient on the same training scenarios and drives each best on test scenarios "
           "no method saw (paper defaults beside them); the table below is read from its "
           "`comparison.csv` when that run exists (see `docs/measurements/compare_methods.md`)."),
        code('''\
cmp = Path(os.environ.get("JAXNAV_COMPARE_OUT", "out/compare")) / "comparison.csv"
if cmp.is_file():
    t = pd.read_csv(cmp)
    display(t[["method", "success_rate", "collision_rate", "travel_time_mean",
               "objective_mean", "objective_ci_low", "objective_ci_high", "objective_vs_ref",
               "tuning_episodes", "tuning_episodes_vs_ref"]])
else:
    print(f"no {cmp}: run `jaxnav compare sweeps/compare_methods.toml --out out/compare`")'''),
        md("## The store's own figures"),
        code('''\
for png in ["gradient_curves.png", "gradient_params.png"]:
    display(Image(filename=str(OUT / "gradient" / "plots" / png), width=760))'''),
    ], "03_gradient_tuning.ipynb")


if __name__ == "__main__":
    reproduction()
    sweep_analysis()
    gradient_tuning()
    print("wrote", ", ".join(sorted(p.name for p in HERE.glob("*.ipynb"))))
