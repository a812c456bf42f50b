"""Does the soft (differentiable) episode rank parameter points like the hard planner?

For every point of a finished grid sweep of a method comparison, the mean soft objective
(``jaxnav.sim.soft``, at the given temperatures) over the same training scenarios, against the
mean hard objective of the sweep's own rows; prints Spearman rank correlations and writes a CSV.

    python experiments/soft_rank_check.py sweeps/compare_methods_time.toml out/compare-time/grid \
        --temperatures 0.02,0.2 --csv out/rank.csv

The grid method of the comparison TOML must be the one that wrote the store.
"""

from __future__ import annotations

import argparse
import time


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("compare_toml")
    ap.add_argument("grid_store")
    ap.add_argument("--method", default="grid")
    ap.add_argument("--temperatures", default="0.02")
    ap.add_argument("--csv", default=None)
    args = ap.parse_args(argv)

    import jax.numpy as jnp
    import pandas as pd
    from scipy.stats import spearmanr

    from jaxnav.dwa.types import DWAParams
    from jaxnav.sim.soft import SoftOptions, soft_batch_jit, soft_objective
    from jaxnav.sweep import load_results
    from jaxnav.sweep.compare import _method_config, load_compare_config
    from jaxnav.sweep.evaluate import planned_episode_batch
    from jaxnav.sweep.summary import episode_objective

    temps = [float(t) for t in args.temperatures.split(",")]
    cfg = _method_config(load_compare_config(args.compare_toml), args.method)
    objective = tuple(cfg.objective)
    df = load_results(args.grid_store)
    swept = list(cfg.swept)
    points = df.groupby("point_id")[swept + ["safety_distance"]].first()
    batch, idx, prepared = planned_episode_batch(cfg, float(points["safety_distance"].iloc[0]))
    data = prepared.data
    config = data.configs[0]
    base = dict(cfg.base_params)

    rows = df[df["scenario_id"].isin(idx)]
    hard = rows.assign(o=episode_objective({k: rows[k].to_numpy(float) for k, _ in objective},
                                           objective)).groupby("point_id")["o"].mean()
    out = pd.DataFrame({"hard": hard})
    t0 = time.perf_counter()
    for tau in temps:
        soft = {}
        for pid, r in points.iterrows():
            p = DWAParams(**{k: jnp.float32(base[k]) for k in DWAParams._fields})._replace(
                **{k: jnp.float32(r[k]) for k in swept})
            o = soft_batch_jit(p, config, batch, int(data.max_steps), jnp.float32(tau),
                               SoftOptions())
            soft[pid] = float(jnp.mean(soft_objective(o, objective)))
        out[f"soft_t{tau}"] = pd.Series(soft)
        rho = spearmanr(out["hard"], out[f"soft_t{tau}"]).statistic
        top = out["hard"].sort_values(ascending=False).index[: len(out) // 2]
        rho_top = spearmanr(out.loc[top, "hard"], out.loc[top, f"soft_t{tau}"]).statistic
        best = out["hard"].idxmax()
        soft_rank = int(out[f"soft_t{tau}"].rank(ascending=False)[best])
        print(f"temperature {tau}: Spearman {rho:.3f} over {len(out)} points, {rho_top:.3f} over "
              f"the better half; the hard best (point {best}) is #{soft_rank} by the soft "
              f"objective ({time.perf_counter() - t0:.0f} s)")
    if args.csv:
        out.to_csv(args.csv)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
