"""``simulate``: plan globally on the CPU, then run every scenario's episode in one batched call.

``planner=`` names a pipeline of :mod:`jaxnav.pipelines` (or is a
:class:`~jaxnav.pipelines.Pipeline`): ``"improved"`` (improved A* + improved DWA, with
replanning: when a static obstacle that was not on the map (``static``, any ``appear_at``) is
perceived (present and within the sensor range) and blocks the rest of the route (comes within
its radius + the robot radius + ``safety_distance`` of it), the episode is replanned from where
the robot is, with that obstacle (and every other static one perceived so far) marked on the
map; ``replans`` counts them), ``"traditional"`` (traditional A* + traditional DWA, no
replanning), ``"astar-apf"`` and ``"rrt-dwa"``. A pipeline may bring its own local controller
(same signature as ``jaxnav.dwa.dwa_step``).
"""

from __future__ import annotations

import dataclasses
import os
import time
from collections.abc import Sequence

import numpy as np

from jaxnav.dwa.types import DWAConfig, DWAParams, decimal_float32
from jaxnav.errors import ConfigError
from jaxnav.pipelines import GlobalPlan, Pipeline, ReplanRequest, get_pipeline
from jaxnav.pipelines.planning import astar_plans
from jaxnav.sim.batching import (
    auto_subdivide,
    batch_scenarios,
    batch_shapes,
    robot_config,
    steps_for,
)
from jaxnav.sim.driver import pad_chunk, run_blocks, run_chunked
from jaxnav.sim.scenario import Scenario, scenarios_from, static_clearance
from jaxnav.sim.types import REASONS, SimOptions

#: Control steps between two replanning checks (1 s at dt 0.1 s).
REPLAN_BLOCK_STEPS = 10
#: Key-node slots added to a batch that may replan (a detour has more nodes).
REPLAN_EXTRA_NODES = 16
#: Shapes of a batch are rounded up to multiples of this (nearby sizes share one compilation).
SHAPE_MULTIPLE = 8


def has_static(scenario: Scenario) -> bool:
    """Whether ``scenario`` has a static obstacle that is not on its map (what replanning
    reacts to)."""
    return any(o.kind == "static" for o in scenario.obstacles)


def _tree_take(out, n):
    import jax
    return jax.tree.map(lambda x: np.asarray(x)[:n], out)


# ------------------------------------------------------------------------------ A* pipelines
# ------------------------------------------------------------------------------ replanning
class _Replanner:
    """The ``between_blocks`` hook of :func:`jaxnav.sim.driver.run_blocks` for one chunk."""

    def __init__(self, pipe, params, config, scenarios, batch, real=None):
        from jaxnav.sim.obstacles import STATIC
        self.pipe, self.params, self.config = pipe, params, config
        self.scenarios = scenarios
        self.batch = batch
        tr = batch.tracks
        self.static = np.asarray(tr.valid) & (np.asarray(tr.kind) == STATIC)  # shape=(E, K)
        if real is not None:
            self.static[real:] = False  # padding episodes never replan
        self.handled = np.zeros_like(self.static)
        self.failures = np.zeros(len(scenarios), np.int64)

    def __call__(self, carry, t):
        from jaxnav.sim.batching import route_nodes
        from jaxnav.sim.route_following import route_suffix
        tr = self.batch.tracks
        p0 = np.asarray(tr.p0, np.float64)
        radius = np.asarray(tr.radius, np.float64)
        appear = np.asarray(tr.appear_at, np.float64)
        xy = np.asarray(carry.robot.pose[:, :2], np.float64)
        rr = float(self.config.robot_radius)
        margin = float(self.params.safety_distance)
        sensor = float(self.config.sensor_range)
        requests, which = [], []
        for e in range(len(self.scenarios)):
            if carry.done[e]:
                continue
            gap = np.hypot(*(p0[e] - xy[e]).T) - radius[e]
            seen = self.static[e] & ~self.handled[e] & (appear[e] <= t + 1e-6) & (gap <= sensor)
            if not seen.any():
                continue
            self.handled[e] |= seen
            i, n = int(carry.key_index[e]), int(carry.n_key_nodes[e])
            route = np.concatenate([xy[e][None], np.asarray(carry.key_nodes[e][i:n],
                                                           np.float64)])
            blocks = [k for k in np.nonzero(seen)[0]
                      if _polyline_distance(route, p0[e, k]) < radius[e, k] + rr + margin]
            if not blocks:
                continue
            known = self.static[e] & self.handled[e]
            discs = tuple((float(p0[e, k, 0]), float(p0[e, k, 1]), float(radius[e, k]))
                          for k in np.nonzero(known)[0])
            requests.append(ReplanRequest(self.scenarios[e], self.config, xy[e].copy(), discs))
            which.append(e)
        if not requests:
            return None
        answers = self.pipe.replan(requests, self.params)
        m = carry.key_nodes.shape[1]
        key_nodes = np.array(carry.key_nodes)
        n_nodes = np.array(carry.n_key_nodes)
        origin = np.array(carry.route_origin)
        key_index = np.array(carry.key_index)
        replans = np.array(carry.replans)
        best = np.array(carry.best_remaining)
        last_t = np.array(carry.last_progress_t)
        for e, kn in zip(which, answers):
            if kn is None:
                self.failures[e] += 1
                continue
            s = self.scenarios[e]
            route = route_nodes(kn, s.grid, xy[e], s.goal)
            if len(route) > m:  # keep the first m - 1 nodes and the goal (documented)
                route = np.concatenate([route[:m - 1], route[-1:]])
            nodes = np.repeat(route[-1:], m, axis=0)
            nodes[:len(route)] = route
            key_nodes[e] = nodes
            n_nodes[e] = len(route)
            origin[e] = xy[e]
            key_index[e] = 0
            replans[e] += 1
            suffix = np.asarray(route_suffix(nodes.astype(np.float32), np.int32(len(route))))
            best[e] = np.hypot(*(xy[e] - route[0])) + suffix[0]
            last_t[e] = t
        f32 = np.float32
        return carry._replace(key_nodes=key_nodes.astype(f32), n_key_nodes=n_nodes.astype(
            np.int32), route_origin=origin.astype(f32), key_index=key_index.astype(np.int32),
            replans=replans.astype(np.int32), best_remaining=best.astype(f32),
            last_progress_t=last_t.astype(f32))


def _polyline_distance(route, point) -> float:
    """Distance (m) from ``point`` (2,) to the polyline ``route`` (N, 2)."""
    a, b = route[:-1], route[1:]
    if len(a) == 0:
        return float(np.hypot(*(point - route[0])))
    ab = b - a
    L2 = np.maximum(np.sum(ab * ab, axis=1), 1e-18)
    u = np.clip(np.sum((point - a) * ab, axis=1) / L2, 0.0, 1.0)
    q = a + u[:, None] * ab
    return float(np.min(np.hypot(*(point - q).T)))


# ------------------------------------------------------------------------------ simulate
def as_params(params) -> DWAParams:
    """``DWAParams`` from a DWAParams, a mapping of overrides (validated), or None (defaults)."""
    if params is None:
        return DWAParams.default()
    if isinstance(params, DWAParams):
        return params
    if isinstance(params, dict):
        return DWAParams.default(**params)
    raise ConfigError(f"must be DWAParams, a dict or None, got {type(params).__name__}",
                      field="params")


def _label(s: Scenario, i: int) -> str:
    return s.name or (os.fspath(s.file) if s.file else f"scenario[{i}]")


def dwa_config_for(planner: str, overrides=()) -> DWAConfig:
    """The pipeline's DWA configuration with ``overrides`` (a dict or pairs of static
    :class:`DWAConfig` fields, e.g. ``{"rollout": "ramp_omega"}``) applied: what ``jaxnav
    simulate --dwa`` and a sweep's ``[planner.dwa]`` run. Bad values raise ``ConfigError``
    naming the field."""
    base = get_pipeline(planner).dwa_config()
    overrides = dict(overrides)
    unknown = sorted(set(overrides) - {f.name for f in dataclasses.fields(DWAConfig)})
    if unknown:
        raise ConfigError(f"unknown DWA option; known: "
                          f"{', '.join(f.name for f in dataclasses.fields(DWAConfig))}",
                          field=unknown[0])
    if "max_obstacles" in overrides:  # episode_configs pads to the scenarios' obstacles
        raise ConfigError("is set by the scenarios' obstacles", field="max_obstacles")
    return dataclasses.replace(base, **overrides) if overrides else base


def episode_configs(scenarios: Sequence[Scenario], base: DWAConfig) -> list[DWAConfig]:
    """The DWA configuration of each scenario's episode: ``base`` with the scenario's ``robot``
    overrides, and one obstacle padding for all (the most obstacles of any scenario, at least
    ``base.max_obstacles``), so that groups differ only where the robot does."""
    configs = []
    for s in scenarios:
        c = robot_config(base, s.robot)
        if len(s.obstacles) > c.max_obstacles:
            c = dataclasses.replace(c, max_obstacles=len(s.obstacles))
        configs.append(c)
    k = max([base.max_obstacles] + [c.max_obstacles for c in configs])
    return [dataclasses.replace(c, max_obstacles=k) for c in configs]


def global_plans(scenarios: Sequence[Scenario], planner: str = "improved", params=None, *,
                 configs: Sequence[DWAConfig] | None = None, config: DWAConfig | None = None,
                 astar_config=None) -> list[GlobalPlan]:
    """The global plan of every scenario, as :func:`simulate` plans it (CPU; A* queries in
    parallel through ``plan_many``).

    Args:
        scenarios: S scenarios.
        planner: a registered pipeline name.
        params: ``DWAParams`` / dict / None (:func:`as_params`); the A* pipelines read
            ``safety_distance`` (the configuration-space margin, :func:`plan_margins`).
        configs: the episodes' DWA configurations (:func:`episode_configs`); default: from
            ``config`` (default: the pipeline's) and the scenarios.
        astar_config: plan with this ``AStarConfig`` instead of the pipeline's own (same
            configuration space and margins); only for A* pipelines (``Pipeline.astar``).
    """
    scenarios = list(scenarios)
    if not scenarios:
        return []
    pipe = get_pipeline(planner)
    p = as_params(params)
    if configs is None:
        configs = episode_configs(scenarios, config if config is not None
                                  else pipe.dwa_config())
    if astar_config is None:
        return pipe.plan(scenarios, p, list(configs))
    if pipe.astar is None:
        raise ConfigError(f"planner {planner!r} does not plan with A*: no astar_config",
                          field="astar_config")
    return astar_plans(scenarios, astar_config, p, list(configs))


def sim_options(planner: str = "improved", options: SimOptions | None = None) -> SimOptions:
    """The :class:`SimOptions` :func:`simulate` runs ``planner``'s episodes with: ``options``
    (default: early exit on) with the pipeline's controller."""
    pipe = get_pipeline(planner)
    opts = options if options is not None else SimOptions(early_exit=True)
    if pipe.controller is not None and opts.controller is None:
        opts = dataclasses.replace(opts, controller=pipe.controller)
    return opts


def episode_shapes(scenarios: Sequence[Scenario], key_nodes_list, *,
                   replanning: bool = False) -> dict:
    """Padded batch shapes (:func:`jaxnav.sim.batching.batch_shapes`) rounded up to
    :data:`SHAPE_MULTIPLE`, with the DWA world the padded map times the subdivision: maps that
    pad to one map shape (a 15- and a 16-cell corridor) then share one world shape, hence one
    compilation. ``replanning`` adds :data:`REPLAN_EXTRA_NODES` key-node slots."""
    shapes = batch_shapes(scenarios, key_nodes_list, multiple=SHAPE_MULTIPLE)
    k = max(auto_subdivide(s.grid.resolution, shape=s.grid.shape) for s in scenarios)
    (h, w), (hw, ww) = shapes["map"], shapes["world"]
    shapes["world"] = (max(hw, h * k), max(ww, w * k))
    if replanning:
        shapes["key_nodes"] += REPLAN_EXTRA_NODES
    return shapes


def run_planned(scenarios: Sequence[Scenario], key_nodes_list, params, config: DWAConfig,
                planner: str = "improved", *, options: SimOptions | None = None,
                keep_trajectory: bool = False, chunk_size: int = 256, replan: bool = True,
                shapes: dict | None = None):
    """The episodes of scenarios that share one DWA configuration, each following its global
    plan's key nodes, as :func:`simulate` runs them: chunks of ``chunk_size`` (padded, so
    that every chunk compiles once); a chunk with a static obstacle not on the map runs in
    blocks of :data:`REPLAN_BLOCK_STEPS` with the pipeline's replanning between them (when
    the pipeline replans and ``replan``).

    Args:
        scenarios: E scenarios (their robot overrides already in ``config``).
        key_nodes_list: E arrays ``(M_i, 2)`` m, the global plans' key nodes.
        params: one ``DWAParams`` (or dict / None) for every episode.
        config: the episodes' DWA configuration (:func:`episode_configs`).
        planner: the pipeline (its controller and replanning).
        options: as :func:`sim_options`.
        shapes: padded shapes (default :func:`episode_shapes` of these scenarios).

    Returns:
        ``(out, replan_failures)``: :class:`jaxnav.sim.types.EpisodeOutput` with NumPy
        leaves of leading size E, and the failed replans per episode, int64 ``(E,)``.
    """
    import jax
    pipe = get_pipeline(planner)
    p = as_params(params)
    opts = sim_options(planner, options)
    scenarios = list(scenarios)
    kns = list(key_nodes_list)
    replanning = pipe.replan is not None and replan
    if shapes is None:
        shapes = episode_shapes(scenarios, kns, replanning=replanning)
    max_steps = steps_for(scenarios, config.dt, multiple=opts.block_steps)
    # Replanning looks between blocks: short ones, so that it reacts within a second or so.
    block_opts = dataclasses.replace(opts, block_steps=min(opts.block_steps,
                                                           REPLAN_BLOCK_STEPS))
    outs, fails = [], []
    size = max(1, min(chunk_size, len(scenarios)))
    for lo in range(0, len(scenarios), size):
        chunk = scenarios[lo:lo + size]
        batch = batch_scenarios(chunk, kns[lo:lo + size], config, shapes=shapes)
        if replanning and any(has_static(s) for s in chunk):
            padded = pad_chunk(batch, size)
            hook = _Replanner(pipe, p, config, chunk + [chunk[-1]] * (size - len(chunk)),
                              padded, real=len(chunk))
            out = run_blocks(p, config, padded, max_steps, options=block_opts,
                             keep_trajectory=keep_trajectory, between_blocks=hook)
            outs.append(_tree_take(out, len(chunk)))
            fails.append(hook.failures[:len(chunk)])
        else:
            outs.append(run_chunked(p, config, batch, max_steps, chunk_size=size,
                                    options=opts, keep_trajectory=keep_trajectory,
                                    pad_chunks=True))
            fails.append(np.zeros(len(chunk), np.int64))
    out = jax.tree.map(lambda *xs: np.concatenate(xs), *outs)
    return out, np.concatenate(fails)


def simulate(scenarios: Sequence[Scenario | str | os.PathLike] | Scenario | str | os.PathLike,
             planner: str | Pipeline = "improved", params=None, *, config: DWAConfig | None = None,
             keep_trajectory: bool = True, chunk_size: int = 256,
             options: SimOptions | None = None, replan: bool = True) -> list[dict]:
    """Plan and simulate scenarios; one result dict per scenario, in order.

    The steps are public, for drivers that run many of these (``jaxnav.sweep``):
    :func:`episode_configs`, :func:`global_plans`, :func:`run_planned`.

    Args:
        scenarios: Scenario objects and/or paths of ``jaxnav-scenario/1`` files (or one of them).
        planner: a registered pipeline name (``"improved"``, ``"traditional"``,
            ``"astar-apf"``, ``"rrt-dwa"``; :func:`jaxnav.pipelines.pipelines`) or a
            :class:`~jaxnav.pipelines.Pipeline`.
        params: ``DWAParams``, a dict of overrides of the defaults, or None.
        config: base DWA configuration (default: the pipeline's); each scenario's ``robot``
            overrides (radius, limits) are applied on top.
        keep_trajectory: include ``trajectory`` rows (otherwise ``trajectory`` is None).
        chunk_size: episodes per compiled call (bounds memory; 10 000 episodes run as chunks).
        options: :class:`SimOptions` (default: early exit on).
        replan: let pipelines that can (``"improved"``) replan around static obstacles that were
            not on the map (module docstring); False runs the paper's integration as printed.

    Returns:
        dicts with the episode-result keys of the result format: ``scenario, planner, success,
        collision, reason, travel_time, path_length, min_clearance, steps, robot_radius,
        goal_tolerance, compute_time_s, global_path, key_nodes, trajectory``; and extras: ``stuck``,
        ``truncated``, ``recovering_steps``, ``max_stall_s``, ``cumulative_abs_domega`` (rad/s),
        ``cumulative_abs_dheading`` (rad), ``turn_angle_deg``, ``replans``,
        ``replan_failures``, ``recovery_turn_steps``, ``recovery_back_off_steps``,
        ``recovery_wait_steps``, ``plan_margin`` (m beyond the robot radius the global path
        keeps, None = planned on the raw map), ``min_static_clearance``,
        ``min_obstacle_clearance`` (None without obstacles), ``final_goal_distance``,
        ``plan_time_s``, ``sim_time_s``, ``plan_*`` metrics and ``params``.
        ``compute_time_s`` is the scenario's planning wall time plus its share (1/E of its
        batch) of the simulation wall time, compilation included.
    """
    if isinstance(scenarios, (Scenario, str, os.PathLike)):
        scenarios = [scenarios]
    scenarios = scenarios_from(list(scenarios))
    if not scenarios:
        return []
    pipe = get_pipeline(planner)
    planner = pipe.name  # the results' name; the object itself runs
    p = as_params(params)
    configs = episode_configs(scenarios, config if config is not None else pipe.dwa_config())
    plans = global_plans(scenarios, pipe, p, configs=configs)
    results: list[dict | None] = [None] * len(scenarios)
    groups: dict[DWAConfig, list[int]] = {}
    for i, (s, pl) in enumerate(zip(scenarios, plans)):
        if pl.found:
            groups.setdefault(configs[i], []).append(i)
        else:
            results[i] = _no_path_result(s, i, planner, p, configs[i], pl, keep_trajectory)

    for cfg, idx in groups.items():
        t0 = time.perf_counter()
        out, failures = run_planned([scenarios[i] for i in idx], [plans[i].key_nodes
                                                                  for i in idx],
                                    p, cfg, pipe, options=options,
                                    keep_trajectory=keep_trajectory, chunk_size=chunk_size,
                                    replan=replan)
        share = (time.perf_counter() - t0) / len(idx)
        for e, i in enumerate(idx):
            results[i] = _result(scenarios[i], i, planner, p, cfg, plans[i], out, e,
                                 keep_trajectory, share)
            results[i]["replan_failures"] = int(failures[e])
    return results


def _tolerance(s: Scenario, p: DWAParams) -> float:
    return float(s.goal_tolerance) if s.goal_tolerance is not None \
        else decimal_float32(p.goal_tolerance)


def _common(s, i, planner, p, cfg, pl: GlobalPlan):
    return {
        "scenario": _label(s, i),
        "planner": planner,
        "robot_radius": float(cfg.robot_radius),
        "goal_tolerance": _tolerance(s, p),
        "global_path": np.asarray(pl.path, float).tolist(),
        "key_nodes": np.asarray(pl.key_nodes, float).tolist(),
    }


def start_clearances(s: Scenario, config: DWAConfig) -> tuple[float, float | None]:
    """Clearance (m) of the robot disc at the start at t = 0 to the static map and to the
    obstacles present then (None: none present): what an episode that is not simulated (no
    path) reports."""
    from jaxnav.sim.obstacles import obstacle_positions, obstacles_present, tracks_from_specs
    static = static_clearance(s.grid, s.start[:2]) - config.robot_radius
    obst = None
    if s.obstacles:
        tr = tracks_from_specs(s.obstacles, len(s.obstacles))
        pos = np.asarray(obstacle_positions(tr, 0.0))
        present = np.asarray(obstacles_present(tr, 0.0))
        gaps = np.hypot(*(pos - np.asarray(s.start[:2])).T) - tr.radius - config.robot_radius
        obst = float(gaps[present].min()) if present.any() else None
    return static, obst


def obstacle_lists(rows, n: int) -> list:
    """A result's ``obstacles``: per trajectory row, per obstacle (the first ``n`` slots of
    ``rows``, (T, K, 2) with NaN while absent) ``[x, y]`` or None."""
    rows = np.asarray(rows, np.float64)[:, :n]
    return [[None if np.isnan(p[0]) else [float(p[0]), float(p[1])] for p in row]
            for row in rows]


def start_obstacles(s: Scenario) -> list:
    """The obstacles' row at t = 0 (``[x, y]`` or None while absent)."""
    from jaxnav.sim.obstacles import obstacle_positions, obstacles_present, tracks_from_specs
    if not s.obstacles:
        return []
    tr = tracks_from_specs(s.obstacles, len(s.obstacles))
    pos = np.asarray(obstacle_positions(tr, 0.0), np.float32)
    pos[~np.asarray(obstacles_present(tr, 0.0))] = np.nan
    return obstacle_lists(pos[None], len(s.obstacles))[0]


def _no_path_result(s, i, planner, p, cfg, pl, keep_trajectory):
    # Nothing moves: the robot stands at the start; report its clearance there at t = 0.
    static, obst = start_clearances(s, cfg)
    r = _common(s, i, planner, p, cfg, pl)
    r.update({
        "success": False, "collision": False, "reason": "no_path", "travel_time": 0.0,
        "path_length": 0.0, "min_clearance": min(static, obst) if obst is not None else static,
        "steps": 0, "compute_time_s": pl.plan_time_s,
        "trajectory": [[0.0, *map(float, s.start), 0.0, 0.0]] if keep_trajectory else None,
        "obstacles": [start_obstacles(s)] if keep_trajectory else None,
        "collision_at_fault": False,
        "stuck": False, "truncated": False, "recovering_steps": 0, "max_stall_s": 0.0,
        "replans": 0, "replan_failures": 0, "recovery_turn_steps": 0,
        "recovery_back_off_steps": 0, "recovery_wait_steps": 0,
        "cumulative_abs_domega": 0.0, "cumulative_abs_dheading": 0.0, "turn_angle_deg": 0.0,
        "min_static_clearance": static, "min_obstacle_clearance": obst,
        "final_goal_distance": float(np.hypot(s.start[0] - s.goal[0], s.start[1] - s.goal[1])),
        "plan_time_s": pl.plan_time_s, "sim_time_s": 0.0, **pl.metrics,
        "params": p.to_decimal_dict(),
    })
    return r


def _result(s, i, planner, p, cfg, pl, out, e, keep_trajectory, share):
    def f(name):
        return float(np.asarray(getattr(out, name))[e])
    steps = int(out.steps[e])
    obst = f("min_obstacle_clearance")
    r = _common(s, i, planner, p, cfg, pl)
    r.update({
        "success": bool(out.success[e]), "collision": bool(out.collision[e]),
        "reason": REASONS[int(out.reason[e])], "travel_time": f("travel_time"),
        "path_length": f("path_length"), "min_clearance": f("min_clearance"), "steps": steps,
        "compute_time_s": pl.plan_time_s + share,
        "trajectory": (np.asarray(out.trajectory[e][:steps + 1], np.float64).tolist()
                       if keep_trajectory else None),
        "obstacles": (obstacle_lists(out.obstacle_rows[e][:steps + 1], len(s.obstacles))
                      if keep_trajectory else None),
        "collision_at_fault": bool(out.collision_at_fault[e]),
        "stuck": bool(out.stuck[e]), "truncated": bool(out.truncated[e]),
        "recovering_steps": int(out.recovering_steps[e]), "max_stall_s": f("max_stall_s"),
        "replans": int(out.replans[e]),
        "recovery_turn_steps": int(out.recovery_turn_steps[e]),
        "recovery_back_off_steps": int(out.recovery_back_off_steps[e]),
        "recovery_wait_steps": int(out.recovery_wait_steps[e]),
        "cumulative_abs_domega": f("cumulative_abs_domega"),
        "cumulative_abs_dheading": f("cumulative_abs_dheading"),
        "turn_angle_deg": float(np.degrees(f("cumulative_abs_dheading"))),
        "min_static_clearance": f("min_static_clearance"),
        "min_obstacle_clearance": obst if np.isfinite(obst) else None,
        "final_goal_distance": f("final_goal_distance"),
        "plan_time_s": pl.plan_time_s, "sim_time_s": share, **pl.metrics,
        "params": p.to_decimal_dict(),
    })
    return r
