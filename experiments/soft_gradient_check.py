"""How informative is the soft episode's gradient? Full-batch derivatives with their noise.

For one point of parameter space (default: the paper's weights), the derivative of the mean soft
objective (and of the progress shaping term) with respect to log alpha, log delta and log gamma
over all training scenarios of a method comparison, with the standard error over the episodes:

    python experiments/soft_gradient_check.py sweeps/compare_methods_time.toml \
        --temperature 0.02 --gradient-decay 0.95 --point 0.05,0.2,0.1

``--smooth SIGMA --samples K``: the derivative of the Gaussian-smoothed objective instead,
``E_eps f(log x + SIGMA eps)``, each episode's derivative averaged over K perturbed points of its
own (the pathwise estimate), to see whether smoothing at the scale of a useful parameter change
gives a derivative that the episodes' noise does not drown.

Results are in docs/measurements/compare_methods.md. The scenarios and paths are
the comparison grid method's (its D).
"""

from __future__ import annotations

import argparse
import time


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("compare_toml")
    ap.add_argument("--method", default="grid", help="method whose scenarios and D are used")
    ap.add_argument("--temperature", type=float, default=0.02)
    ap.add_argument("--gradient-decay", type=float, default=1.0)
    ap.add_argument("--point", default="0.05,0.2,0.1", help="alpha,delta,gamma")
    ap.add_argument("--smooth", type=float, default=0.0,
                    help="sigma of the Gaussian smoothing in log units (0: none)")
    ap.add_argument("--samples", type=int, default=1, help="perturbed points per episode")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)

    import jax
    import jax.numpy as jnp
    import numpy as np

    from jaxnav.dwa.types import DWAParams
    from jaxnav.sim.soft import SoftOptions, soft_episode, soft_objective
    from jaxnav.sweep.compare import _method_config, load_compare_config
    from jaxnav.sweep.evaluate import planned_episode_batch

    cfg = _method_config(load_compare_config(args.compare_toml), args.method)
    objective = tuple(cfg.objective)
    base = dict(cfg.base_params)
    batch, _, prepared = planned_episode_batch(cfg, float(base["safety_distance"]))
    data = prepared.data
    config = data.configs[0]
    fixed = DWAParams(**{k: jnp.float32(base[k]) for k in DWAParams._fields})
    names = ("alpha", "delta", "gamma")
    opts = SoftOptions(gradient_decay=args.gradient_decay)
    tau = jnp.float32(args.temperature)

    def parts(log_x, ep):
        x = jnp.exp(log_x)
        p = fixed._replace(**{n: x[i] for i, n in enumerate(names)})
        o = soft_episode(p, config, ep, int(data.max_steps), tau, opts)
        return jnp.stack([soft_objective(o, objective), o.remaining_fraction])

    jac = jax.jit(jax.vmap(jax.jacrev(parts), in_axes=(None, 0)))
    val = jax.jit(jax.vmap(parts, in_axes=(None, 0)))
    log_x = jnp.log(jnp.asarray([float(v) for v in args.point.split(",")], jnp.float32))
    t0 = time.perf_counter()
    if args.smooth > 0:
        jac_at = jax.jit(jax.vmap(jax.jacrev(parts), in_axes=(0, 0)))
        val_at = jax.jit(jax.vmap(parts, in_axes=(0, 0)))
        rng = np.random.default_rng(args.seed)
        n_ep = int(jax.tree.leaves(batch)[0].shape[0])
        Js, Vs = [], []
        for _ in range(max(1, args.samples)):
            eps = rng.standard_normal((n_ep, 3)).astype(np.float32)
            at = log_x[None, :] + args.smooth * eps
            Js.append(np.asarray(jac_at(at, batch)))
            Vs.append(np.asarray(val_at(at, batch)))
        J, V = np.mean(Js, axis=0), np.mean(Vs, axis=0)  # per episode, over its K points
    else:
        J = np.asarray(jac(log_x, batch))  # (episodes, 2, 3)
        V = np.asarray(val(log_x, batch))
    ok = np.all(np.isfinite(J.reshape(len(J), -1)), axis=1)
    n = int(ok.sum())
    g, se = J[ok, 0].mean(0), J[ok, 0].std(0) / np.sqrt(n)
    print(f"point {args.point} temperature {args.temperature} gradient_decay "
          f"{args.gradient_decay} smooth {args.smooth} x {args.samples}: soft objective {V[:, 0].mean():.4f}, remaining fraction "
          f"{V[:, 1].mean():.4f} over {n}/{len(J)} episodes ({time.perf_counter() - t0:.0f} s)")
    print("  d objective / d log(alpha, delta, gamma):", np.round(g, 3), "+-", np.round(se, 3))
    print("  d remaining fraction / d log(...):", np.round(J[ok, 1].mean(0), 3))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
