"""The sweep driver: config -> points -> chunk plan -> chunks (local or Ray) -> store -> summary.

:func:`run_sweep` is what ``jaxnav sweep`` calls. ``method =
"gradient"`` is handed to :func:`jaxnav.sweep.gradient.run_gradient` (same folder layout, same
:class:`SweepResult`).
"""

from __future__ import annotations

import os
import time
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from jaxnav.errors import ConfigError
from jaxnav.sweep import store
from jaxnav.sweep.config import PARAM_NAMES, SweepConfig, load_sweep_config, parse_sweep_config
from jaxnav.sweep.manifest import MANIFEST_FORMAT, SweepResult, run_versions, utc_now
from jaxnav.sweep.progress import Progress
from jaxnav.sweep.space import ChunkPlan, make_chunk_plan, parameter_points
from jaxnav.sweep.summary import best_point, episode_objective, summarise

BACKENDS = ("local", "ray")
_HOST_DEVICES_FLAG = "--xla_force_host_platform_device_count"


def use_host_devices(n: int) -> int:
    """Split this process's CPU into ``n`` JAX devices (XLA's
    ``--xla_force_host_platform_device_count``), so that the sweep's lanes run on ``n`` cores:
    XLA runs one CPU device's episode step on one core. Must come before JAX starts its
    backends (call it first thing, as ``jaxnav bench sweep`` does); returns the device count
    then in effect.

    Rows agree with a one-device run in outcome and to float rounding (each device's lanes
    compile for their own shape), not bit for bit; ``jaxnav simulate`` runs on one device.
    """
    import jax._src.xla_bridge as xb
    n = int(n)
    if n < 1:
        raise ConfigError(f"must be >= 1, got {n}", field="devices")
    if xb.backends_are_initialized():
        import jax
        have = len(jax.local_devices())
        if n != have:
            raise ConfigError(f"JAX already started with {have} device(s); set XLA_FLAGS="
                              f"{_HOST_DEVICES_FLAG}={n} before it starts", field="devices")
        return have
    flags = [f for f in os.environ.get("XLA_FLAGS", "").split()
             if not f.startswith(_HOST_DEVICES_FLAG)]
    if n > 1:
        flags.append(f"{_HOST_DEVICES_FLAG}={n}")
    os.environ["XLA_FLAGS"] = " ".join(flags)
    return n


def _coerce_config(config_or_path) -> SweepConfig:
    if isinstance(config_or_path, SweepConfig):
        return config_or_path
    if isinstance(config_or_path, Mapping):
        return parse_sweep_config(dict(config_or_path))
    if isinstance(config_or_path, (str, os.PathLike)):
        return load_sweep_config(config_or_path)
    raise ConfigError(f"expected a SweepConfig, a dict or a TOML path, got "
                      f"{type(config_or_path).__name__}", field="config")


def default_out_dir(cfg: SweepConfig) -> Path:
    stem = Path(cfg.source).stem if cfg.source else (cfg.name or "sweep")
    return Path("out") / "sweeps" / stem


def evaluate_chunk(evaluator, prepared, cfg: SweepConfig, points: dict, plan: ChunkPlan,
                   k: int) -> dict:
    """Rows of chunk ``k`` as columns ``{name: array (n_k,)}`` (parameters, ids, metrics,
    objective). Depends on ``k`` and the config only."""
    pid, sid = plan.chunk(k)
    params = {name: points[name][pid] for name in PARAM_NAMES}
    metrics = evaluator.evaluate(prepared, cfg, params, sid)
    n = len(pid)
    for m, v in metrics.items():
        if len(v) != n:
            raise RuntimeError(f"evaluator returned {len(v)} values of {m!r} for {n} episodes")
    cols = {"point_id": pid, "scenario_id": sid,
            "scenario": np.asarray(prepared.names, dtype=object)[sid],
            "seed": np.asarray(prepared.seeds, dtype=np.int64)[sid]}
    cols.update(params)
    cols.update(metrics)
    cols["objective"] = episode_objective(metrics, cfg.objective)
    return cols


def check_sweep_dir(cfg: SweepConfig, out_dir, resume: bool) -> dict | None:
    """Whether ``cfg`` may run in ``out_dir`` (with ``resume``), decided without writing: the old
    manifest to resume, None for a fresh folder, or the ``ConfigError`` :func:`run_sweep` would
    raise (a file in the way, a sweep already there without ``resume``, a changed config, a
    manifest that is not one or whose chunk plan does not fit the config). Grid/random and
    gradient alike (:func:`jaxnav.sweep.gradient.check_gradient_dir`)."""
    out = Path(out_dir)
    if cfg.method == "gradient":
        from jaxnav.sweep.gradient import check_gradient_dir
        return check_gradient_dir(cfg, out, resume)
    old = store.check_resume(out, cfg.config_hash(), resume)
    if old is not None:
        manifest_path = out / store.MANIFEST
        plan = store.plan_from_manifest(old, manifest_path)
        n_points = len(parameter_points(cfg)["alpha"])
        if (plan.n_points, plan.n_scenarios) != (n_points, cfg.scenarios.n_scenarios):
            raise ConfigError("chunk plan does not match the config", file=manifest_path,
                              field="chunk_plan")
    return old


def run_sweep(config_or_path, out_dir=None, resume: bool = False, backend: str = "local",
              quiet: bool = False, *, evaluator=None, ray_address: str | None = None,
              plots: bool = True) -> SweepResult:
    """Run (or resume) a sweep and write the results store.

    Args:
        config_or_path: a sweep TOML path, a :class:`SweepConfig` or the TOML as a dict.
        out_dir: results folder (default ``out/sweeps/<config stem>``).
        resume: continue the sweep already in ``out_dir`` (its manifest's config hash must
            match); finished chunks are kept, the rest run.
        backend: ``"local"`` (this process, all its JAX devices) or ``"ray"`` (chunks as Ray
            tasks; connects to ``ray_address`` or ``RAY_ADDRESS`` or starts a local Ray).
        quiet: no progress on stderr.
        evaluator: stand-in for the simulator (tests); default :class:`SimEvaluator`.
        plots: write ``plots/*.png``.

    Raises:
        ConfigError: bad config, a folder that already holds another (or the same, without
            ``resume``) sweep, a changed config on resume. Nothing in ``out_dir`` is touched then.
    """
    t0 = time.perf_counter()
    cfg = _coerce_config(config_or_path)
    if backend not in BACKENDS:
        raise ConfigError(f"must be one of {', '.join(BACKENDS)}, got {backend!r}",
                          field="backend")
    if cfg.method == "gradient":
        # A sequential optimisation in this process (the soft episodes use its JAX devices).
        if backend != "local":
            raise ConfigError("method gradient runs in this process: use --backend local",
                              field="backend")
        from jaxnav.sweep.gradient import run_gradient
        out = Path(out_dir) if out_dir is not None else default_out_dir(cfg)
        return run_gradient(cfg, out, resume=resume, quiet=quiet, evaluator=evaluator,
                            plots=plots)
    if evaluator is None:
        from jaxnav.sweep.evaluate import default_evaluator
        evaluator = default_evaluator()
    out = Path(out_dir) if out_dir is not None else default_out_dir(cfg)

    points = parameter_points(cfg)
    n_points = len(points["alpha"])
    chash = cfg.config_hash()
    manifest_path = out / store.MANIFEST

    # ---- decide before writing anything: a refusal leaves the folder exactly as it was
    old = check_sweep_dir(cfg, out, resume)
    if old is not None:
        plan = store.plan_from_manifest(old, manifest_path)
    else:
        plan = make_chunk_plan(cfg, n_points, evaluator.bytes_per_episode(cfg))

    done = {k for k in store.finished_chunks(out) if k < plan.n_chunks}
    # A chunk file that cannot be read (or holds other rows than the plan's) is not finished:
    # it is computed again and replaced atomically, like any pending chunk.
    damaged = store.damaged_chunks(out, plan, done) if old is not None else {}
    done -= set(damaged)
    pending = [k for k in range(plan.n_chunks) if k not in done]
    done_eps = sum(len(plan.chunk(k)[0]) for k in done)
    progress = Progress(plan.total, done_eps, quiet=quiet)
    if damaged:  # one line, whatever the number
        what = "; ".join(f"{store.chunk_path(out, k).name}: {why}"
                         for k, why in sorted(damaged.items())[:3])
        more = f"; and {len(damaged) - 3} more" if len(damaged) > 3 else ""
        progress.message(f"{len(damaged)} damaged chunk file(s) in {out / store.CHUNK_DIR} "
                         f"({what}{more}): computing them again")
    prepared = None
    if pending:
        # Scenarios are generated or loaded before anything is written: a problem found here
        # (a bad generator option, a scenario file, D too small for a map) leaves no trace.
        progress.message(f"{n_points} points x {plan.n_scenarios} scenarios = {plan.total} "
                         f"episodes in {plan.n_chunks} chunks of {plan.chunk_episodes} "
                         f"({len(pending)} to run, backend {backend}); preparing scenarios")
        prepared = evaluator.prepare(cfg)
        if prepared.n_scenarios != plan.n_scenarios:
            raise RuntimeError(f"evaluator prepared {prepared.n_scenarios} scenarios, the plan "
                               f"has {plan.n_scenarios}")
        prepared.cache_dir = os.fspath(out / "cache")

    out.mkdir(parents=True, exist_ok=True)
    store.remove_stale_temporaries(out)
    manifest = dict(old) if old is not None else {
        "format": MANIFEST_FORMAT,
        "config_hash": chash,
        "config": cfg.to_dict(),
        "source": cfg.source,
        "started_at": utc_now(),
        "chunk_plan": plan.to_dict(),
        "n_points": n_points,
        "swept": list(cfg.swept),
    }
    manifest.update(run_versions())
    manifest.update(status="running", ended_at=None, backend=backend,
                    evaluator=evaluator.describe())
    if old is not None:
        manifest["resumed_at"] = [*old.get("resumed_at", []), utc_now()]
    store.atomic_write_json(manifest_path, manifest)

    if pending:
        progress.restart()  # the rate counts simulation, not scenario generation
        if backend == "local":
            _run_local(evaluator, prepared, cfg, points, plan, pending, out, progress)
        else:
            _run_ray(evaluator, prepared, cfg, points, plan, pending, out, progress, ray_address)
    progress.close()

    # ---- finalise: summary, best, plots, manifest
    df = store.load_results(out)
    if len(df) != plan.total:
        raise RuntimeError(f"store holds {len(df)} rows, the plan {plan.total}")
    summary = summarise(df)
    store.atomic_write_text(out / store.SUMMARY, summary.to_csv(index=False))
    best = best_point(summary, method=cfg.method, config_hash=chash)
    store.atomic_write_json(out / store.BEST, best)
    written = []
    if plots:
        from jaxnav.sweep.plots import make_plots
        written = make_plots(df, summary, cfg, out / store.PLOTS)
    manifest.update(status="complete", ended_at=utc_now(), columns=list(df.columns),
                    episodes=len(df), best_point_id=best["point_id"])
    store.atomic_write_json(manifest_path, manifest)
    return SweepResult(out_dir=out, config=cfg, summary=summary, best=best, episodes=len(df),
                       episodes_run=plan.total - done_eps, chunks_run=len(pending),
                       chunks_skipped=len(done), wall_s=time.perf_counter() - t0, plots=written)


def _run_local(evaluator, prepared, cfg, points, plan, pending, out, progress):
    for k in pending:
        cols = evaluate_chunk(evaluator, prepared, cfg, points, plan, k)
        store.write_chunk(out, k, cols)
        progress.update(len(cols["point_id"]))


def _ray_chunk(evaluator, prepared, cfg, points, plan, k):
    """Body of one Ray task: the same function the local backend calls."""
    return k, evaluate_chunk(evaluator, prepared, cfg, points, plan, k)


def _run_ray(evaluator, prepared, cfg, points, plan, pending, out, progress, address):
    try:
        import ray
    except ImportError:
        raise ConfigError("the ray backend needs Ray: pip install 'jaxnav[ray]'",
                          field="backend") from None
    started = False
    if not ray.is_initialized():
        # ray.init() itself honours RAY_ADDRESS; without it, a local instance is started.
        kwargs = {"include_dashboard": False, "log_to_driver": False}
        if address:
            kwargs["address"] = address
        if progress.quiet:  # --quiet: nothing from Ray either (its INFO lines, fork warnings)
            import logging
            import warnings
            kwargs["logging_level"] = logging.ERROR
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                ray.init(**kwargs)
        else:
            ray.init(**kwargs)
        started = True
    try:
        if hasattr(evaluator, "preplan"):
            # global paths once, on the driver, so that workers only simulate
            evaluator.preplan(prepared, cfg, points)
        task = ray.remote(num_cpus=1, max_retries=2)(_ray_chunk)
        refs = [ray.put(x) for x in (evaluator, prepared, cfg, points, plan)]
        width = max(2, 2 * int(ray.cluster_resources().get("CPU", 1)))
        queue = list(pending)
        in_flight = []
        while queue or in_flight:
            while queue and len(in_flight) < width:
                in_flight.append(task.remote(*refs, queue.pop(0)))
            ready, in_flight = ray.wait(in_flight, num_returns=1)
            k, cols = ray.get(ready[0])
            store.write_chunk(out, k, cols)
            progress.update(len(cols["point_id"]))
    finally:
        if started:
            ray.shutdown()
