"""``method = "gradient"``: tune DWA parameters by gradient descent through the soft episode.

What a run does (:func:`run_gradient`, reached through :func:`jaxnav.sweep.run_sweep`):

1. **Scenarios** come from the config as for any sweep (generator or files) and are split once,
   reproducibly (``[search.gradient] seed``), into *training* scenarios and *held-out* ones
   (``holdout_count``, else ``holdout_fraction`` of them).
2. **Outer search**: every ``[search.space]`` entry given as a *list* is held fixed within a
   run and searched over outside it (the Cartesian product, last list fastest); the *ranges*
   ``{lo, hi[, log]}`` are tuned by gradient. This is how D's discrete effect is handled: the
   global path is planned in the robot's configuration space with the margin
   ``safety_distance`` (as ``jaxnav simulate`` plans; with ``[planner] astar_safety_distance =
   "safety_distance"`` it is also the improved A*'s smoothing distance), so D moves the path by
   jumps that no soft episode can see. D may therefore only be a list (or fixed in
   ``[params]``): one outer point per D, its global paths planned once (and cached, as for a
   grid sweep), and alpha, delta, gamma tuned by gradient for each; the best evaluation over
   all outer points wins. Within an outer point the soft episodes and the hard evaluations use
   the same D, so the DWA's own use of D (its soft clearance margin) is the outer value too.
3. **Parameterisation**: a tuned field with range ``[lo, hi]`` is ``lo + (hi - lo) sigmoid(z)``
   (``log = true``: ``exp`` of that in log space), so every step stays inside the bounds and z is
   unconstrained. Start (``init``): the base value (``[params]`` or the default), the range's
   centre (``"center"``), or the values of a table ``init = {alpha = 0.2, ...}`` (tuned ranges
   only; the others start at their base), each moved inside ``[5 %, 95 %]`` of its range so
   that the sigmoid is not flat.
4. **Steps**: each takes a minibatch of ``batch_size`` training scenarios (drawn by ``(seed,
   outer, step)``, so a run is reproducible and resumable), runs the soft episodes
   (:func:`jaxnav.sim.soft.soft_episode`) at the step's temperature (geometric from
   ``temperature.start`` to ``temperature.end`` over ``steps``) and descends

       loss = -soft objective + progress_weight * E[remaining route] / route length
              + clearance_weight * clearance penalty

   (the soft objective relaxes the sweep's ``[objective]``; see :data:`SOFT_METRICS`), averaged
   over the minibatch after clipping each episode's gradient to norm ``clip_norm`` in z (a few
   chaotic episodes must not set the direction), with the optax ``optimizer`` at
   ``learning_rate``.
5. **Evaluation**: at step 0 and every ``eval_every`` steps (and after the last), the *hard*
   planner (argmax DWA, the sweep's own evaluator, i.e. exactly what ``jaxnav simulate`` runs)
   drives every held-out scenario with the current parameters. The best evaluation so far is the
   result; ``patience`` evaluations without improvement stop the outer point early. With
   ``min_gain_se > 0`` an evaluation counts as an improvement only if its gain over the
   incumbent, paired by held-out scenario, exceeds that many standard errors
   (:func:`replaces_incumbent`; the result is then :func:`select_evaluation` over all
   evaluations in order): on a flat objective the plain rule keeps whichever noisy evaluation
   came out highest, this one keeps the start unless the held-out data show a gain. Patience
   compares within an outer point; the result walks all evaluations, so with several outer
   points a later one wins only by a shown gain over the incumbent reached before it (the
   order of the list values matters then).

**Store** (same folder layout as grid/random; ``jaxnav.sweep.load_results`` works unchanged):

- ``chunks/chunk-NNNNN.parquet``: the rows of evaluation ``NNNNN``, one per held-out scenario,
  with the usual columns (``point_id`` = the evaluation's index, parameters, metrics,
  ``objective``) plus ``outer_id`` and ``step``;
- ``summary.csv``: one row per evaluation (per-point summary, as for other methods);
- ``best.json``: the best evaluation (with ``min_gain_se``: the one :func:`select_evaluation`
  returns; ``jaxnav simulate --params`` reads it), with
  ``episodes_evaluated`` = every episode simulated, soft (training) and hard (evaluation), and
  ``held_out``: the held-out scenarios and the figures measured on them;
- ``gradient_log.parquet``: one row per optimisation step, :data:`LOG_COLUMNS`;
- ``gradient_state.npz``: the optimiser's checkpoint at the last evaluation (``--resume``
  continues from there);
- ``plots/``: the usual figures over the evaluated points plus ``gradient_curves.png`` (loss,
  gradient norm, held-out objective) and ``gradient_params.png`` (trajectories).
"""

from __future__ import annotations

import dataclasses
import io
import itertools
import math
import sys
import time
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from jaxnav.errors import ConfigError
from jaxnav.sweep import store
from jaxnav.sweep.config import PARAM_NAMES, Dimension, SweepConfig
from jaxnav.sweep.manifest import MANIFEST_FORMAT, SweepResult, run_versions, utc_now

LOG = "gradient_log.parquet"
#: What ``np.load`` of a damaged checkpoint raises (truncated, not a zip, wrong members).
_UNREADABLE_CHECKPOINT = (OSError, ValueError, KeyError, TypeError, AttributeError, EOFError,
                          zipfile.BadZipFile)
#: Median ``|g| / SE`` over an outer point's steps below which the run says its descent was noise.
NOISY_SNR = 1.0
STATE = "gradient_state.npz"
STATE_FORMAT = "jaxnav-gradient-state/1"

#: Columns of ``gradient_log.parquet`` (plus one column per tuned parameter, its value at the
#: start of the step).
LOG_COLUMNS = (
    "outer_id",  # outer point (lists of the space), 0-based
    "step",  # optimisation step within the outer point (0-based)
    "temperature",  # soft-selection temperature of the step
    "loss",  # mean training loss of the minibatch (before the update)
    "soft_objective",  # mean soft objective of the minibatch
    "soft_success",  # mean soft success probability
    "soft_collision",  # mean soft collision probability
    "soft_travel_time",  # s, mean expected travel time
    "grad_norm",  # norm of the applied (clipped, averaged) gradient in z
    "grad_se",  # standard error of that mean over the minibatch's episodes (norm over z)
    "grad_snr",  # grad_norm / grad_se: below ~1 the step's direction is mostly noise
    "grad_norm_raw",  # median per-episode gradient norm before clipping
    "clipped",  # episodes whose gradient was clipped
    "holdout_objective",  # hard objective on the held-out scenarios (NaN: not evaluated)
    "holdout_success_rate",
    "eval_point_id",  # point_id of that evaluation (-1: none)
    "episodes_total",  # episodes simulated so far (soft + hard), this step's included
    "wall_s",  # s since the run started
)


# ------------------------------------------------------------------------------ pieces
@dataclass(frozen=True)
class Reparam:
    """Bounded <-> unconstrained parameters: ``x = lo + (hi - lo) sigmoid(z)`` (linear), or the
    same in log space (``log``)."""

    names: tuple[str, ...]
    lo: tuple[float, ...]
    hi: tuple[float, ...]
    log: tuple[bool, ...]

    @classmethod
    def from_space(cls, space) -> Reparam:
        ranges = [d for d in space if d.is_range]
        return cls(tuple(d.name for d in ranges), tuple(float(d.lo) for d in ranges),
                   tuple(float(d.hi) for d in ranges), tuple(bool(d.log) for d in ranges))

    def _bounds(self, xp):
        lo = xp.asarray(self.lo)
        hi = xp.asarray(self.hi)
        lg = np.asarray(self.log)
        lo = xp.where(lg, xp.log(xp.where(lg, lo, 1.0)), lo)
        hi = xp.where(lg, xp.log(xp.where(lg, hi, 1.0)), hi)
        return lo, hi, lg

    def values(self, z):
        """Parameter values for ``z`` (shape=(d,)); jax-traceable."""
        import jax
        import jax.numpy as jnp
        lo, hi, lg = self._bounds(jnp)
        u = lo + (hi - lo) * jax.nn.sigmoid(z)
        return jnp.where(lg, jnp.exp(u), u)

    def values_np(self, z) -> np.ndarray:
        lo, hi, lg = self._bounds(np)
        u = lo + (hi - lo) / (1.0 + np.exp(-np.asarray(z, np.float64)))
        return np.where(lg, np.exp(u), u)

    def to_z(self, x, inside: float = 0.05) -> np.ndarray:
        """The z of values ``x``, each first moved into ``[inside, 1 - inside]`` of its range."""
        lo, hi, lg = self._bounds(np)
        x = np.asarray(x, np.float64)
        u = np.where(lg, np.log(np.maximum(x, 1e-300)), x)
        f = np.clip((u - lo) / (hi - lo), inside, 1.0 - inside)
        return np.log(f / (1.0 - f))


def replaces_incumbent(new, incumbent, min_gain_se: float) -> bool:
    """Whether an evaluation with per-scenario objectives ``new`` replaces the one with
    ``incumbent`` (the same held-out scenarios, in the same order): its mean gain is positive
    and, when ``min_gain_se > 0``, above ``min_gain_se`` standard errors of the paired
    differences (with fewer than two scenarios no gain can be shown then)."""
    new = np.asarray(new, np.float64)
    incumbent = np.asarray(incumbent, np.float64)
    if min_gain_se <= 0:  # a higher mean (compared as means, so ties stay ties)
        return bool(np.mean(new) > np.mean(incumbent))
    diff = new - incumbent
    gain = float(np.mean(diff))
    if not gain > 0 or len(diff) < 2:
        return False
    se = float(np.std(diff, ddof=1)) / math.sqrt(len(diff))
    return gain > min_gain_se * se


def select_evaluation(df, min_gain_se: float) -> int:
    """The ``point_id`` of the evaluation a run returns, from its store rows ``df``: walking the
    evaluations in order (all outer points, in their order: the start is the first outer
    point's step 0), each replaces the incumbent when :func:`replaces_incumbent` says so (with
    ``min_gain_se = 0``: the first with the highest mean objective)."""
    best, best_obj = None, None
    for pid, g in df.sort_values(["point_id", "scenario_id"]).groupby("point_id", sort=True):
        obj = g["objective"].to_numpy(np.float64)
        if best is None or replaces_incumbent(obj, best_obj, min_gain_se):
            best, best_obj = int(pid), obj
    return best


def start_z(spec, reparam: Reparam, base: dict) -> np.ndarray:
    """An outer point's starting z (float32): ``init = "center"`` the ranges' centres, else the
    base values with ``init = {name = value}`` over them, each moved inside its range's
    ``[5 %, 95 %]`` (:meth:`Reparam.to_z`)."""
    if spec.init == "center":
        return np.zeros(len(reparam.names), np.float32)
    start = dict(base, **spec.start_values())
    return reparam.to_z([start[n] for n in reparam.names]).astype(np.float32)


def outer_points(space) -> list[dict]:
    """The outer search: every combination of the list dimensions, ``[{}]`` when none."""
    lists = [d for d in space if not d.is_range]
    if not lists:
        return [{}]
    return [dict(zip([d.name for d in lists], combo))
            for combo in itertools.product(*[d.values for d in lists])]


def split_scenarios(n: int, spec) -> tuple[np.ndarray, np.ndarray]:
    """``(train_ids, holdout_ids)``, sorted int64 arrays: a seeded permutation of ``0..n-1``."""
    if spec.holdout_count is not None:
        k = int(spec.holdout_count)
    else:
        k = max(1, round(spec.holdout_fraction * n))
    if k >= n:
        raise ConfigError(f"holding out {k} of {n} scenarios leaves none to train on",
                          field="search.gradient.holdout_count"
                          if spec.holdout_count is not None
                          else "search.gradient.holdout_fraction")
    perm = np.random.default_rng([int(spec.seed), 0x5EED]).permutation(n)
    return np.sort(perm[k:]).astype(np.int64), np.sort(perm[:k]).astype(np.int64)


def temperature_at(spec, step: int) -> float:
    """Geometric schedule: ``start`` at step 0, ``end`` at the last step (and after it: the
    final evaluation's log row, which trains no more)."""
    if spec.steps <= 1:
        return float(spec.temperature_start)
    f = min(step, spec.steps - 1) / (spec.steps - 1)
    return float(spec.temperature_start * (spec.temperature_end / spec.temperature_start) ** f)


def minibatch(spec, train: np.ndarray, outer: int, step: int) -> np.ndarray:
    """Training scenario ids of one step (depends on ``(seed, outer, step)`` only)."""
    rng = np.random.default_rng([int(spec.seed), 0xBA7C, outer, step])
    b = int(spec.batch_size)
    return np.sort(rng.choice(train, size=b, replace=len(train) < b)).astype(np.int64)


def make_optimizer(spec):
    import optax
    fn = getattr(optax, spec.optimizer)
    return fn(spec.learning_rate)


def evaluation_view(cfg: SweepConfig, values: dict | None = None) -> SweepConfig:
    """The config as a one-point grid (the evaluator's view: scenarios, planner and D rule are
    the run's; the points are the outer D values), so the sweep evaluator prepares, plans and
    simulates exactly as for a grid sweep."""
    space = []
    values = values or {}
    for d in cfg.space:
        if d.is_range:
            x = values.get(d.name, dict(cfg.base_params)[d.name])
            space.append(Dimension(d.name, values=(float(x),)))
        else:
            space.append(d)
    return dataclasses.replace(cfg, method="grid", space=tuple(space), gradient=None)


def _log(quiet, msg):
    if not quiet:
        print(f"jaxnav sweep (gradient): {msg}", file=sys.stderr, flush=True)


# ------------------------------------------------------------------------------ training
def clipped_mean_gradient(g, ok, clip: float):
    """The step's gradient from per-episode gradients ``g`` (shape=(B, d)): each finite one
    (``ok``, shape=(B,)) clipped to norm ``clip`` (0: not clipped), then averaged.

    Returns ``(mean (d,), standard error, norms (B,), n_ok)``: the standard error is the norm of
    the per-coordinate standard errors of that mean over the episodes (NaN below two finite
    episodes). ``|mean| / standard error`` below about 1 means the minibatch does not determine
    the direction: the step is mostly noise (docs/measurements/compare_methods.md).
    """
    import jax.numpy as jnp
    g = jnp.where(ok[:, None], g, 0.0)
    norm = jnp.sqrt(jnp.sum(g * g, axis=1))
    if clip > 0:
        scale = jnp.minimum(1.0, clip / jnp.maximum(norm, 1e-30))
    else:
        scale = jnp.ones_like(norm)
    gc = g * scale[:, None]
    n = jnp.sum(ok)
    n_ok = jnp.maximum(n, 1)
    mean = jnp.sum(gc, axis=0) / n_ok
    dev = jnp.where(ok[:, None], gc - mean[None, :], 0.0)
    var = jnp.sum(dev * dev, axis=0) / jnp.maximum(n - 1, 1)  # per coordinate, unbiased
    se = jnp.where(n >= 2, jnp.sqrt(jnp.sum(var) / n_ok), jnp.nan)
    return mean, se, norm, n_ok


class _Trainer:
    """The jitted soft-episode gradient: ``step(z, fixed, batch, temperature) -> (mean clipped
    gradient in z, stats)``; ``fixed`` = the DWAParams of the outer point (traced, so outer
    points share one compilation)."""

    def __init__(self, cfg: SweepConfig, reparam: Reparam, config, max_steps: int):
        import jax
        import jax.numpy as jnp

        from jaxnav.sim.soft import SoftOptions, soft_episode, soft_objective

        spec = cfg.gradient
        opts = SoftOptions(contact_softness_m=spec.contact_softness_m,
                           goal_softness_m=spec.goal_softness_m,
                           clearance_margin_m=spec.clearance_margin_m,
                           clearance_penalty=spec.clearance_weight > 0,
                           geometry_gradient=spec.geometry_gradient,
                           gradient_decay=spec.gradient_decay)
        objective = tuple(cfg.objective)
        pw, cw = float(spec.progress_weight), float(spec.clearance_weight)
        clip = float(spec.clip_norm)
        names = reparam.names

        def episode_loss(z, fixed, ep, tau):
            x = reparam.values(z)
            p = fixed._replace(**{n: x[i] for i, n in enumerate(names)})
            o = soft_episode(p, config, ep, max_steps, tau, opts)
            obj = soft_objective(o, objective)
            loss = -obj + pw * o.remaining_fraction + cw * o.clearance_penalty
            return loss, (obj, o.success, o.collision, o.travel_time)

        per_episode = jax.vmap(jax.value_and_grad(episode_loss, has_aux=True),
                               in_axes=(None, None, 0, None))

        def step(z, fixed, batch, tau):
            (loss, (obj, succ, coll, tt)), g = per_episode(z, fixed, batch, tau)  # g: (B, d)
            ok = jnp.all(jnp.isfinite(g), axis=1) & jnp.isfinite(loss)
            mean_g, se, norm, n_ok = clipped_mean_gradient(g, ok, clip)
            grad_norm = jnp.sqrt(jnp.sum(mean_g * mean_g))
            stats = {"loss": jnp.sum(jnp.where(ok, loss, 0.0)) / n_ok,
                     "soft_objective": jnp.mean(obj), "soft_success": jnp.mean(succ),
                     "soft_collision": jnp.mean(coll), "soft_travel_time": jnp.mean(tt),
                     "grad_norm": grad_norm, "grad_se": se, "grad_snr": grad_norm / se,
                     "grad_norm_raw": jnp.median(norm),
                     "clipped": jnp.sum((norm > clip) & ok) if clip > 0 else jnp.int32(0),
                     "nonfinite": jnp.sum(~ok)}
            return mean_g, stats

        self.step = jax.jit(step)

    @staticmethod
    def fixed(base: dict):
        import jax.numpy as jnp

        from jaxnav.dwa.types import DWAParams
        return DWAParams(**{k: jnp.float32(base[k]) for k in PARAM_NAMES})


#: Trainers by (spec, objective, reparam, DWA config, steps): runs in one process share the
#: compilation (notebooks, tests, the method comparison).
_TRAINERS: dict = {}
_TRAINER_FIELDS = ("contact_softness_m", "goal_softness_m", "clearance_margin_m",
                   "clearance_weight", "geometry_gradient", "gradient_decay", "progress_weight",
                   "clip_norm")


def _to_host(tree):
    import jax
    return jax.tree.map(lambda x: np.asarray(x), tree)


# ------------------------------------------------------------------------------ checkpoint
def _save_state(out: Path, state: dict, opt_state) -> None:
    import jax
    leaves = jax.tree.leaves(opt_state)
    arrays = {f"opt_{i}": np.asarray(x) for i, x in enumerate(leaves)}
    meta = {k: v for k, v in state.items()}
    import json
    buf = io.BytesIO()
    np.savez(buf, meta=np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8),
             z=np.asarray(state["z"], np.float32), **arrays)
    store.atomic_write_bytes(out / STATE, buf.getvalue())


def _load_state(out: Path, opt_template):
    import jax
    p = out / STATE
    if not p.is_file():
        return None, None
    try:
        with np.load(p, allow_pickle=False) as f:
            meta = _checkpoint_meta(f, p)
            z = np.asarray(f["z"], np.float32)
            leaves, treedef = jax.tree.flatten(opt_template)
            new = [np.asarray(f[f"opt_{i}"]).astype(np.asarray(x).dtype).reshape(np.shape(x))
                   for i, x in enumerate(leaves)]
    except ConfigError:  # not one of ours (a ValueError too: not "unreadable")
        raise
    except _UNREADABLE_CHECKPOINT as e:
        raise ConfigError(f"unreadable gradient checkpoint: {e}", file=p) from None
    meta["z"] = z
    return meta, jax.tree.unflatten(treedef, new)


def _write_log(out: Path, rows: list[dict]) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq
    buf = io.BytesIO()
    if rows:
        cols = {k: [r[k] for r in rows] for k in rows[0]}
        table = pa.table(cols)
    else:
        table = pa.table({k: pa.array([], pa.float64()) for k in LOG_COLUMNS})
    pq.write_table(table, buf, compression="zstd")
    store.atomic_write_bytes(out / LOG, buf.getvalue())


def load_gradient_log(out_dir):
    """``gradient_log.parquet`` of a gradient run as a ``pandas.DataFrame`` (one row per step)."""
    import pyarrow.parquet as pq
    p = Path(out_dir) / LOG
    if not p.is_file():
        raise ConfigError("no gradient_log.parquet (not a gradient run?)", file=Path(out_dir))
    import pyarrow as pa
    try:
        return pq.read_table(p).to_pandas()
    except (OSError, pa.ArrowException) as e:
        raise ConfigError(f"damaged gradient log ({type(e).__name__})", file=p) from None


def check_gradient_dir(cfg: SweepConfig, out: Path, resume: bool) -> dict | None:
    """:func:`jaxnav.sweep.runner.check_sweep_dir` for a gradient search: the old manifest,
    None, or a ``ConfigError``; writes nothing. A chunk file (a past hard evaluation) that
    cannot be read refuses the resume: unlike a grid point, one evaluation cannot be redone
    alone (it depends on the optimisation before it)."""
    old = store.check_resume(out, cfg.config_hash(), resume)
    if old is not None:
        if old.get("status") == "complete" or (out / STATE).is_file():
            _final_counts(out)  # what finishing (or resuming) reads: damaged -> refused here
        for k in sorted(store.finished_chunks(out)):
            try:
                store.read_chunk_table(out, k)
            except ConfigError as e:
                raise ConfigError(f"{e.problem}: a gradient run cannot redo one past "
                                  "evaluation; restore the file or start again in another "
                                  "--out", file=e.file) from None
    return old


# ------------------------------------------------------------------------------ the run
def run_gradient(cfg: SweepConfig, out_dir, resume: bool = False, quiet: bool = False, *,
                 evaluator=None, plots: bool = True):
    """Run (or resume) a gradient search; returns a :class:`jaxnav.sweep.SweepResult`.

    Same contract as :func:`jaxnav.sweep.run_sweep` (which calls this for ``method =
    "gradient"``): a folder that already holds a run needs ``resume`` and the same config hash;
    a refusal leaves the folder as it was. ``evaluator`` must be the simulator's
    (:class:`jaxnav.sweep.evaluate.SimEvaluator`, the default): the soft episodes need its
    scenarios and global paths.
    """

    from jaxnav.sweep.evaluate import SimData, SimEvaluator
    from jaxnav.sweep.summary import best_point, summarise

    t0 = time.perf_counter()
    spec = cfg.gradient
    if spec is None:
        raise ConfigError("not a gradient config", field="search.method")
    evaluator = evaluator or SimEvaluator()
    out = Path(out_dir)
    chash = cfg.config_hash()
    manifest_path = out / store.MANIFEST
    old = check_gradient_dir(cfg, out, resume)

    reparam = Reparam.from_space(cfg.space)
    outers = outer_points(cfg.space)
    view = evaluation_view(cfg)
    n_total = cfg.scenarios.n_scenarios
    train_all, holdout = split_scenarios(n_total, spec)

    complete = old is not None and old.get("status") == "complete"
    prepared = None
    if not complete:
        _log(quiet, f"{len(outers)} outer point(s) x up to {spec.steps} steps of "
                    f"{spec.batch_size} soft episodes; {len(train_all)} training / "
                    f"{len(holdout)} held-out scenarios; preparing scenarios")
        prepared = evaluator.prepare(view)
        if not isinstance(getattr(prepared, "data", None), SimData):
            raise ConfigError("the gradient method needs the simulator's evaluator "
                              "(jaxnav.sweep.evaluate.SimEvaluator)", field="evaluator")
        if prepared.n_scenarios != n_total:
            raise RuntimeError(f"evaluator prepared {prepared.n_scenarios} scenarios, the "
                               f"config has {n_total}")
        prepared.cache_dir = str(out / "cache")
        configs = {prepared.data.configs[i] for i in range(n_total)}
        if len(configs) != 1:
            raise ConfigError("gradient tuning needs one robot configuration for every scenario "
                              f"(these have {len(configs)}: scenarios override the robot)",
                              field="scenarios")

    out.mkdir(parents=True, exist_ok=True)
    store.remove_stale_temporaries(out)
    manifest = dict(old) if old is not None else {
        "format": MANIFEST_FORMAT, "config_hash": chash, "config": cfg.to_dict(),
        "source": cfg.source, "started_at": utc_now(), "swept": list(cfg.swept),
        "gradient": {"tuned": list(reparam.names), "outer_points": outers,
                     "train_ids": train_all.tolist(), "holdout_ids": holdout.tolist()},
    }
    manifest.update(run_versions())
    manifest.update(backend="local", evaluator=evaluator.describe())
    if not complete:
        manifest.update(status="running", ended_at=None)
        if old is not None:
            manifest["resumed_at"] = [*old.get("resumed_at", []), utc_now()]
    store.atomic_write_json(manifest_path, manifest)

    episodes_run = 0
    chunks_run = 0
    if not complete:
        episodes_run, chunks_run = _optimise(cfg, out, prepared, evaluator, view, reparam,
                                             outers, train_all, holdout, quiet, t0, resume)

    # ---- finalise: summary, best, plots, manifest (also re-done on resume of a finished run)
    df = store.load_results(out)
    summary = summarise(df)
    store.atomic_write_text(out / store.SUMMARY, summary.to_csv(index=False))
    log = load_gradient_log(out)
    state_meta = _final_counts(out)
    if cfg.gradient.min_gain_se > 0:
        chosen = select_evaluation(df, cfg.gradient.min_gain_se)
        best = best_point(summary[summary["point_id"] == chosen], method="gradient",
                          config_hash=chash)
    else:
        best = best_point(summary, method="gradient", config_hash=chash)
    pid = best["point_id"]
    rows = df[df["point_id"] == pid]
    srow = summary[summary["point_id"] == pid].iloc[0]
    best["episodes_evaluated"] = int(state_meta["episodes_soft"] + state_meta["episodes_hard"])

    def _f(x):
        x = float(x)
        return x if math.isfinite(x) else None

    best["held_out"] = {
        "scenario_ids": [int(i) for i in rows["scenario_id"]],
        "scenarios": [str(s) for s in rows["scenario"]],
        "episodes": len(rows),
        "objective": _f(srow["objective_mean"]),
        "objective_ci": [_f(srow["objective_ci_low"]), _f(srow["objective_ci_high"])],
        "success_rate": _f(srow["success_rate"]),
        "collision_rate": _f(srow["collision_rate"]),
        "timeout_rate": _f(srow["timeout_rate"]),
        "travel_time_mean": _f(srow["travel_time_mean"]),
        "outer_id": int(rows["outer_id"].iloc[0]),
        "step": int(rows["step"].iloc[0]),
        "episodes_soft": int(state_meta["episodes_soft"]),
        "episodes_hard": int(state_meta["episodes_hard"]),
    }
    store.atomic_write_json(out / store.BEST, best)
    written = []
    if plots:
        from jaxnav.sweep.plots import make_plots
        written = make_plots(df, summary, cfg, out / store.PLOTS)
        written += gradient_plots(log, reparam, out / store.PLOTS, summary=summary)
    manifest.update(status="complete", ended_at=utc_now(), columns=list(df.columns),
                    episodes=len(df), best_point_id=pid,
                    episodes_evaluated=best["episodes_evaluated"],
                    episodes_soft=int(state_meta["episodes_soft"]),
                    episodes_hard=int(state_meta["episodes_hard"]))
    store.atomic_write_json(manifest_path, manifest)
    return SweepResult(out_dir=out, config=cfg, summary=summary, best=best, episodes=len(df),
                       episodes_run=episodes_run, chunks_run=chunks_run,
                       chunks_skipped=len(store.finished_chunks(out)) - chunks_run,
                       wall_s=time.perf_counter() - t0, plots=written)


def _checkpoint_meta(f, p: Path) -> dict:
    """The ``meta`` record of an open checkpoint ``f`` (from ``p``); not one of ours: a
    ``ConfigError``."""
    import json
    meta = json.loads(bytes(f["meta"]).decode())
    if not isinstance(meta, dict) or meta.get("format") != STATE_FORMAT:
        raise ConfigError("not a gradient checkpoint", file=p)
    return meta


def _final_counts(out: Path) -> dict:
    """The checkpoint's counters; a missing or damaged checkpoint is a ``ConfigError``."""
    p = out / STATE
    try:
        with np.load(p, allow_pickle=False) as f:
            return _checkpoint_meta(f, p)
    except ConfigError:  # not one of ours (a ValueError too: not "unreadable")
        raise
    except _UNREADABLE_CHECKPOINT as e:
        raise ConfigError(f"unreadable gradient checkpoint ({type(e).__name__}: {e})",
                          file=p) from None


def _evaluation_objectives(out: Path, pid: int) -> np.ndarray:
    """Per-scenario objectives of evaluation ``pid`` (its chunk), by scenario id."""
    t = store.read_chunk(out, pid).sort_values("scenario_id")
    return t["objective"].to_numpy(np.float64)


def _optimise(cfg, out, prepared, evaluator, view, reparam, outers, train_all, holdout, quiet,
              t0, resume):
    """The outer loop and the optimisation steps; writes chunks, the log and checkpoints.

    The checkpoint (``gradient_state.npz``) is written right after every evaluation: the outer
    point, the step, z and the optimiser state *before* that step's update, the best held-out
    objective of the outer point, its evaluation (``best_pid``; with ``min_gain_se`` its rows
    are reread from that chunk) and the patience count. A resumed run restarts there: it drops
    the chunks and log rows written after it and redoes them (minibatches depend on (seed,
    outer, step) only). Returns (episodes simulated by this call, chunks written by this call).
    """
    import jax.numpy as jnp
    import optax

    from jaxnav.sim.batching import batch_scenarios, route_nodes
    from jaxnav.sweep.evaluate import pad_key_nodes, plan_key, plans_for
    from jaxnav.sweep.summary import episode_objective

    spec = cfg.gradient
    data = prepared.data
    config = data.configs[0]
    max_steps = int(data.max_steps)
    if spec.max_soft_steps is not None:
        max_steps = min(max_steps, int(spec.max_soft_steps))
    opt = make_optimizer(spec)
    d = len(reparam.names)
    base0 = dict(cfg.base_params)
    nan = float("nan")

    template = opt.init(jnp.zeros(d, jnp.float32))
    meta, opt_state = _load_state(out, template) if resume else (None, None)
    log_rows: list[dict] = []
    if meta is not None:
        try:
            log_rows = load_gradient_log(out).to_dict("records")
        except ConfigError:
            log_rows = []
        pos = (meta["outer_id"], meta["step"])
        log_rows = [r for r in log_rows if (r["outer_id"], r["step"]) < pos]
        for r in log_rows:  # a log written before a column existed: NaN there
            for c in LOG_COLUMNS:
                r.setdefault(c, nan)
        for k in store.finished_chunks(out):
            if k >= meta["n_evals"]:
                store.chunk_path(out, k).unlink()
    else:
        meta = {"format": STATE_FORMAT, "outer_id": 0, "step": 0, "n_evals": 0,
                "episodes_soft": 0, "episodes_hard": 0, "best": None, "bad": 0,
                "z": None, "last_eval": None}
        for k in store.finished_chunks(out):  # a run restarted before its first checkpoint
            store.chunk_path(out, k).unlink()
    episodes_run = chunks_run = 0
    n_hold = len(holdout)
    gate = spec.min_gain_se > 0  # paired held-out gains decide improvements (patience)

    def checkpoint():
        _write_log(out, log_rows)
        _save_state(out, meta, opt_state)

    trainer = None
    for o in range(meta["outer_id"], len(outers)):
        values = outers[o]
        base = dict(base0, **values)
        if meta["z"] is None:  # a fresh outer point
            z = start_z(spec, reparam, base)
            opt_state = opt.init(jnp.asarray(z))
            s, best_o, bad, last_eval = 0, None, 0, None
            best_vals = None
        else:  # resumed right after the evaluation at (o, meta["step"])
            z = np.asarray(meta["z"], np.float32)
            s, best_o, bad = int(meta["step"]), meta["best"], int(meta["bad"])
            last_eval = meta["last_eval"]
            best_vals = None
            if gate and meta.get("best_pid") is not None:
                best_vals = _evaluation_objectives(out, int(meta["best_pid"]))

        # ---- training data for this outer point: global paths planned once for its D
        D = plan_key(view, base["safety_distance"])
        ps = plans_for(prepared, view, D)
        train = np.array([i for i in train_all if ps.found[i]], np.int64)
        if len(train) == 0:
            raise ConfigError(f"no training scenario has a global path (A* D = {D})",
                              field="scenarios")
        scns = [data.scenarios[i] for i in train]
        kns = [ps.key_nodes[i] for i in train]
        m = max(len(route_nodes(k, sc.grid, sc.start, sc.goal)) for k, sc in zip(kns, scns))
        shapes = dict(data.shapes, key_nodes=pad_key_nodes(m))
        host = batch_scenarios(scns, kns, config, shapes=shapes)
        row_of = {int(i): j for j, i in enumerate(train)}
        if trainer is None:
            key = (tuple(getattr(spec, f) for f in _TRAINER_FIELDS), tuple(cfg.objective),
                   reparam, config, max_steps)
            trainer = _TRAINERS.get(key)
            if trainer is None:
                trainer = _TRAINERS[key] = _Trainer(cfg, reparam, config, max_steps)
        fixed_params = _Trainer.fixed(base)
        fixed = "".join(f" {k}={v:g}" for k, v in values.items())
        _log(quiet, f"outer point {o + 1}/{len(outers)}{fixed}: {len(train)} training "
                    f"scenarios with a path, soft episodes of {max_steps} steps")

        while True:
            x = reparam.values_np(z)
            due = s % spec.eval_every == 0 or s >= spec.steps
            if due and (last_eval is None or last_eval[0] != s):
                # ---- hard evaluation on the held-out scenarios
                pid = meta["n_evals"]
                params = {k: np.full(n_hold, base[k], np.float64) for k in PARAM_NAMES}
                for i, n in enumerate(reparam.names):
                    # float32, as the simulator holds it, written as its shortest decimal
                    # (best.json then reads back to the very same float32)
                    params[n] = np.full(n_hold, float(str(np.float32(x[i]))), np.float64)
                metrics = evaluator.evaluate(prepared, view, params, holdout)
                cols = {"point_id": np.full(n_hold, pid, np.int64), "scenario_id": holdout,
                        "scenario": np.asarray(prepared.names, dtype=object)[holdout],
                        "seed": np.asarray(prepared.seeds, dtype=np.int64)[holdout]}
                cols.update(params)
                cols.update(metrics)
                cols["objective"] = episode_objective(metrics, cfg.objective)
                cols["outer_id"] = np.full(n_hold, o, np.int64)
                cols["step"] = np.full(n_hold, s, np.int64)
                store.write_chunk(out, pid, cols)
                chunks_run += 1
                episodes_run += n_hold
                meta["episodes_hard"] += n_hold
                meta["n_evals"] = pid + 1
                obj = float(np.mean(cols["objective"]))
                succ = float(np.mean(np.asarray(metrics["success"], float)))
                last_eval = [s, pid, obj, succ]
                # the gate's rows by scenario id, as _evaluation_objectives reads them back
                vals = (np.asarray(cols["objective"], np.float64)[np.argsort(holdout)]
                        if gate else None)
                if best_o is None or (replaces_incumbent(vals, best_vals, spec.min_gain_se)
                                      if gate else obj > best_o):
                    best_o, best_vals, bad = obj, vals, 0
                    meta["best_pid"] = pid
                else:
                    bad += 1
                shown = ", ".join(f"{n}={v:.4g}" for n, v in zip(reparam.names, x))
                _log(quiet, f"  step {s:4d}: held-out objective {obj:.4f}, success {succ:.3f} "
                            f"({shown})")
                meta.update(outer_id=o, step=s, z=z.tolist(), best=best_o, bad=bad,
                            last_eval=last_eval)
                checkpoint()
            ev = last_eval if last_eval is not None and last_eval[0] == s else None
            row = {"outer_id": o, "step": s, "temperature": temperature_at(spec, s),
                   "loss": nan, "soft_objective": nan, "soft_success": nan,
                   "soft_collision": nan, "soft_travel_time": nan, "grad_norm": nan,
                   "grad_se": nan, "grad_snr": nan, "grad_norm_raw": nan, "clipped": 0,
                   "holdout_objective": ev[2] if ev else nan,
                   "holdout_success_rate": ev[3] if ev else nan,
                   "eval_point_id": ev[1] if ev else -1}
            if s >= spec.steps or (spec.patience > 0 and bad >= spec.patience):
                # the evaluation that ends the outer point has no training step after it
                row.update(episodes_total=meta["episodes_soft"] + meta["episodes_hard"],
                           wall_s=time.perf_counter() - t0, **dict(zip(reparam.names,
                                                                       map(float, x))))
                log_rows.append(row)
                break
            # ---- one optimisation step
            ids = minibatch(spec, train, o, s)
            batch = host.take([row_of[int(i)] for i in ids])
            tau = temperature_at(spec, s)
            g, stats = trainer.step(jnp.asarray(z), fixed_params, batch, jnp.float32(tau))
            stats = {k: float(v) for k, v in _to_host(stats).items()}
            meta["episodes_soft"] += len(ids)
            episodes_run += len(ids)
            updates, opt_state = opt.update(g, opt_state, jnp.asarray(z))
            z = np.asarray(optax.apply_updates(jnp.asarray(z), updates), np.float32)
            row.update({k: stats[k] for k in ("loss", "soft_objective", "soft_success",
                                              "soft_collision", "soft_travel_time",
                                              "grad_norm", "grad_se", "grad_snr",
                                              "grad_norm_raw")})
            row["clipped"] = int(stats["clipped"])
            row.update(episodes_total=meta["episodes_soft"] + meta["episodes_hard"],
                       wall_s=time.perf_counter() - t0, **dict(zip(reparam.names,
                                                                   map(float, x))))
            log_rows.append(row)
            _log(quiet, f"  step {s:4d}: loss {stats['loss']:.4f}, |g| "
                        f"{stats['grad_norm']:.3g} (|g|/SE {stats['grad_snr']:.2g}), "
                        f"temperature {tau:.3g}")
            s += 1
        snr = [r["grad_snr"] for r in log_rows
               if r["outer_id"] == o and np.isfinite(r["grad_snr"])]
        if snr and float(np.median(snr)) < NOISY_SNR:
            _log(quiet, f"outer point {o}: the gradient was mostly noise (median |g|/SE "
                        f"{float(np.median(snr)):.2g} over {len(snr)} steps), so the descent "
                        "was close to a random walk; a larger batch_size or a higher "
                        "temperature gives a steadier direction")
        meta.update(outer_id=o + 1, step=0, z=None, best=None, bad=0, last_eval=None,
                    best_pid=None)
        checkpoint()
    checkpoint()
    return episodes_run, chunks_run


# ------------------------------------------------------------------------------ plots
def gradient_plots(log, reparam: Reparam, plot_dir, summary=None) -> list[Path]:
    """``gradient_curves.png`` (training loss, gradient norm, held-out objective per step) and
    ``gradient_params.png`` (each tuned parameter per step, one line per outer point)."""
    import matplotlib
    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    plot_dir = Path(plot_dir)
    plot_dir.mkdir(parents=True, exist_ok=True)
    written = []

    def save(fig, name):
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
        plt.close(fig)
        written.append(store.atomic_write_bytes(plot_dir / name, buf.getvalue()))

    if len(log) == 0:
        return written
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.4))
    for o, g in log.groupby("outer_id"):
        label = f"outer {o}"
        axes[0].plot(g["step"], g["loss"], "-", lw=1, label=label)
        line, = axes[1].semilogy(g["step"], np.maximum(g["grad_norm"], 1e-12), "-", lw=1,
                                 label=label)
        if "grad_se" in g:
            axes[1].semilogy(g["step"], np.maximum(g["grad_se"], 1e-12), ":", lw=1,
                             color=line.get_color())
        ev = g[np.isfinite(g["holdout_objective"])]
        axes[2].plot(ev["step"], ev["holdout_objective"], "-o", ms=3, label=label)
    axes[0].set_title("training loss (soft)")
    axes[1].set_title("gradient norm (clipped mean)\ndotted: its standard error")
    axes[2].set_title("held-out objective (hard planner)")
    for ax in axes:
        ax.set_xlabel("step")
        ax.grid(alpha=0.3)
    if log["outer_id"].nunique() > 1:
        axes[2].legend(fontsize=7)
    save(fig, "gradient_curves.png")

    names = [n for n in reparam.names if n in log.columns]
    if names:
        fig, axes = plt.subplots(1, len(names), figsize=(3.6 * len(names), 3.2), squeeze=False)
        for ax, n in zip(axes[0], names):
            for o, g in log.groupby("outer_id"):
                ax.plot(g["step"], g[n], "-", lw=1.2, label=f"outer {o}")
            i = reparam.names.index(n)
            ax.axhline(reparam.lo[i], color="0.6", lw=0.8, ls=":")
            ax.axhline(reparam.hi[i], color="0.6", lw=0.8, ls=":")
            if reparam.log[i]:
                ax.set_yscale("log")
            ax.set_title(n)
            ax.set_xlabel("step")
            ax.grid(alpha=0.3)
        save(fig, "gradient_params.png")
    return written


__all__ = ["LOG", "LOG_COLUMNS", "Reparam", "evaluation_view", "gradient_plots",
           "load_gradient_log", "make_optimizer", "minibatch", "outer_points", "run_gradient",
           "replaces_incumbent", "select_evaluation", "split_scenarios", "start_z",
           "temperature_at"]
