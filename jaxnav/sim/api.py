"""``simulate``: plan globally on the CPU, then run every scenario's episode in one batched call.

Pipelines (``planner=``) pair a global planner with a local-planner configuration:

- ``"improved"``: improved A* (``AStarConfig.improved(safety_distance=D)``, D = robot radius +
  half a cell, so a key-node segment whose blocked cell centres are all farther than D keeps the
  robot disc off their squares for most geometry; on the paper's 1 m cells with a 0.3 m robot
  this is A*'s own default 0.8 x resolution) + improved DWA (``DWAConfig.improved()``: heads for
  the next key node).
- ``"traditional"``: traditional A* (``AStarConfig.traditional()``) + traditional DWA
  (``DWAConfig.traditional()``: heads for the final goal; the key nodes are still computed and
  reported).

Further pipelines (``"astar-apf"``, ``"rrt-dwa"``) are added with :func:`register_pipeline`; a
pipeline may bring its own local controller (same signature as ``jaxnav.dwa.dwa_step``).
"""

from __future__ import annotations

import dataclasses
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from jaxnav.dwa.types import DWAConfig, DWAParams
from jaxnav.errors import ConfigError
from jaxnav.sim.episode import (
    REASONS,
    SimOptions,
    batch_scenarios,
    batch_shapes,
    robot_config,
    run_chunked,
    steps_for,
)
from jaxnav.sim.scenario import Scenario, scenarios_from, static_clearance


@dataclass(frozen=True)
class GlobalPlan:
    """What a global planner hands the simulator, for one scenario."""

    found: bool
    path: np.ndarray  # shape=(N, 2), float64, m: the planned path (cell centres)
    key_nodes: np.ndarray  # shape=(M, 2), float64, m: the path skeleton the robot follows
    plan_time_s: float  # s, wall
    metrics: dict = field(default_factory=dict)  # plan_* extras for the result (JSON-able)


@dataclass(frozen=True)
class Pipeline:
    """A named global planner + local planner combination.

    Attributes:
        name: the ``planner=`` value.
        plan: ``plan(scenarios, params, configs) -> list[GlobalPlan]`` (CPU; ``configs`` are the
            per-scenario DWA configurations, robot overrides applied).
        dwa_config: factory of the base local-planner configuration.
        controller: local controller with ``dwa_step``'s signature, or None for ``dwa_step``.
    """

    name: str
    plan: Callable[[Sequence[Scenario], DWAParams, Sequence[DWAConfig]], list[GlobalPlan]]
    dwa_config: Callable[[], DWAConfig]
    controller: Callable | None = None


_PIPELINES: dict[str, Pipeline] = {}
#: Names DESIGN reserves whose implementation lands later.
_PLANNED = {"astar-apf": "A* + artificial potential field", "rrt-dwa": "RRT + DWA"}


def register_pipeline(pipeline: Pipeline, *, replace: bool = False) -> None:
    """Make ``pipeline`` available as ``simulate(..., planner=pipeline.name)``."""
    if pipeline.name in _PIPELINES and not replace:
        raise ConfigError(f"planner {pipeline.name!r} is already registered", field="planner")
    _PIPELINES[pipeline.name] = pipeline


def pipelines() -> list[str]:
    """Registered planner names."""
    return sorted(_PIPELINES)


def get_pipeline(name: str) -> Pipeline:
    if name not in _PIPELINES and name in _PLANNED:
        import jaxnav.baselines  # noqa: F401  (registers the paper's comparison pipelines)
    if name in _PIPELINES:
        return _PIPELINES[name]
    if name in _PLANNED:
        raise ConfigError(f"planner {name!r} ({_PLANNED[name]}) is not implemented yet; "
                          f"available: {', '.join(pipelines())}", field="planner")
    raise ConfigError(f"unknown planner {name!r}; available: {', '.join(pipelines())}",
                      field="planner")


# ------------------------------------------------------------------------------ A* pipelines
def _astar_plans(scenarios, astar_configs) -> list[GlobalPlan]:
    """A* for every scenario from its start cell to its goal cell; queries sharing a
    configuration go through ``plan_many`` together (parallel over CPU cores)."""
    from jaxnav.astar import plan_many
    cells = [(tuple(int(c) for c in s.grid.world_to_cell(s.start[:2])),
              tuple(int(c) for c in s.grid.world_to_cell(s.goal))) for s in scenarios]
    by_config: dict = {}
    for i, cfg in enumerate(astar_configs):
        by_config.setdefault(cfg, []).append(i)
    results = [None] * len(scenarios)
    for cfg, idx in by_config.items():
        t0 = time.perf_counter()
        got = plan_many([scenarios[i].grid for i in idx], [cells[i][0] for i in idx],
                        [cells[i][1] for i in idx], cfg)
        wall = (time.perf_counter() - t0) / len(idx)
        for i, res in zip(idx, got):
            results[i] = (res, wall)
    return [_global_plan(s.grid, res, wall) for s, (res, wall) in zip(scenarios, results)]


def _global_plan(grid, res, wall) -> GlobalPlan:
    found = bool(res.found)
    cells = np.asarray(res.cells if found else np.zeros((0, 2)), np.int64).reshape(-1, 2)
    path = grid.cell_to_world(cells) if len(cells) else np.zeros((0, 2))
    key_nodes = np.asarray(res.key_nodes if found else np.zeros((0, 2)),
                           np.float64).reshape(-1, 2)
    metrics = {"plan_found": found}
    for name in ("length", "turns", "turn_angle_deg", "expanded", "min_clearance"):
        v = getattr(res, name, None)
        if v is None or not np.isfinite(v):
            metrics[f"plan_{name}"] = None
        else:
            metrics[f"plan_{name}"] = int(v) if name in ("turns", "expanded") else float(v)
    t = getattr(res, "plan_time_s", None)
    return GlobalPlan(found, path, key_nodes, float(t if t is not None else wall), metrics)


def improved_safety_distance(grid, robot_radius: float) -> float:
    """D (m) for improved A* smoothing: robot radius + half a cell (> res/2 as eq. 9 needs)."""
    return float(robot_radius) + 0.5 * grid.resolution


def _plan_improved(scenarios, params, configs):
    from jaxnav.astar import AStarConfig
    cfgs = [AStarConfig.improved(safety_distance=improved_safety_distance(s.grid, c.robot_radius))
            for s, c in zip(scenarios, configs)]
    return _astar_plans(scenarios, cfgs)


def _plan_traditional(scenarios, params, configs):
    from jaxnav.astar import AStarConfig
    return _astar_plans(scenarios, [AStarConfig.traditional()] * len(scenarios))


register_pipeline(Pipeline("improved", _plan_improved, DWAConfig.improved))
register_pipeline(Pipeline("traditional", _plan_traditional, DWAConfig.traditional))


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


def simulate(scenarios: Sequence[Scenario | str | os.PathLike] | Scenario | str | os.PathLike,
             planner: str = "improved", params=None, *, config: DWAConfig | None = None,
             keep_trajectory: bool = True, chunk_size: int = 256,
             options: SimOptions | None = None) -> list[dict]:
    """Plan and simulate scenarios; one result dict per scenario, in order.

    Args:
        scenarios: Scenario objects and/or paths of ``jaxnav-scenario/1`` files (or one of them).
        planner: a registered pipeline name (``"improved"``, ``"traditional"``).
        params: ``DWAParams``, a dict of overrides of the defaults, or None.
        config: base DWA configuration (default: the pipeline's); each scenario's ``robot``
            overrides (radius, limits) are applied on top.
        keep_trajectory: include ``trajectory`` rows (otherwise ``trajectory`` is None).
        chunk_size: episodes per compiled call (bounds memory; 10 000 episodes run as chunks).
        options: :class:`SimOptions` (default: early exit on).

    Returns:
        dicts with DESIGN §4's episode-result keys: ``scenario, planner, success, collision,
        reason, travel_time, path_length, min_clearance, steps, robot_radius, goal_tolerance,
        compute_time_s, global_path, key_nodes, trajectory``; and extras: ``stuck``,
        ``truncated``, ``recovering_steps``, ``max_stall_s``, ``cumulative_abs_domega`` (rad/s),
        ``cumulative_abs_dheading`` (rad), ``turn_angle_deg``, ``min_static_clearance``,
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
    p = as_params(params)
    base = config if config is not None else pipe.dwa_config()
    opts = options if options is not None else SimOptions(early_exit=True)
    if pipe.controller is not None and opts.controller is None:
        opts = dataclasses.replace(opts, controller=pipe.controller)
    configs = []
    for s in scenarios:
        c = robot_config(base, s.robot)
        if len(s.obstacles) > c.max_obstacles:
            c = dataclasses.replace(c, max_obstacles=len(s.obstacles))
        configs.append(c)
    # One obstacle padding for all, so that groups differ only where the robot does.
    k = max(c.max_obstacles for c in configs)
    configs = [dataclasses.replace(c, max_obstacles=k) for c in configs]

    plans = pipe.plan(scenarios, p, configs)
    results: list[dict | None] = [None] * len(scenarios)
    groups: dict[DWAConfig, list[int]] = {}
    for i, (s, pl) in enumerate(zip(scenarios, plans)):
        if pl.found:
            groups.setdefault(configs[i], []).append(i)
        else:
            results[i] = _no_path_result(s, i, planner, p, configs[i], pl, keep_trajectory)

    for cfg, idx in groups.items():
        group = [scenarios[i] for i in idx]
        kns = [plans[i].key_nodes for i in idx]
        shapes = batch_shapes(group, kns, multiple=8)
        max_steps = steps_for(group, cfg.dt, multiple=opts.block_steps)
        t0 = time.perf_counter()
        outs = []
        size = max(1, min(chunk_size, len(idx)))
        for lo in range(0, len(idx), size):
            batch = batch_scenarios(group[lo:lo + size], kns[lo:lo + size], cfg, shapes=shapes)
            outs.append(run_chunked(p, cfg, batch, max_steps, chunk_size=size, options=opts,
                                    keep_trajectory=keep_trajectory, pad_chunks=True))
        sim_wall = time.perf_counter() - t0
        share = sim_wall / len(idx)
        j = 0
        for out in outs:
            for e in range(int(out.steps.shape[0])):
                i = idx[j]
                results[i] = _result(scenarios[i], i, planner, p, cfg, plans[i], out, e,
                                     keep_trajectory, share)
                j += 1
    return results


def _tolerance(s: Scenario, p: DWAParams) -> float:
    return float(s.goal_tolerance if s.goal_tolerance is not None else p.goal_tolerance)


def _common(s, i, planner, p, cfg, pl: GlobalPlan):
    return {
        "scenario": _label(s, i),
        "planner": planner,
        "robot_radius": float(cfg.robot_radius),
        "goal_tolerance": _tolerance(s, p),
        "global_path": np.asarray(pl.path, float).tolist(),
        "key_nodes": np.asarray(pl.key_nodes, float).tolist(),
    }


def _no_path_result(s, i, planner, p, cfg, pl, keep_trajectory):
    from jaxnav.sim.obstacles import obstacle_positions, obstacles_present, tracks_from_specs
    # Nothing moves: the robot stands at the start; report its clearance there at t = 0.
    static = static_clearance(s.grid, s.start[:2]) - cfg.robot_radius
    obst = None
    if s.obstacles:
        tr = tracks_from_specs(s.obstacles, len(s.obstacles))
        pos = np.asarray(obstacle_positions(tr, 0.0))
        present = np.asarray(obstacles_present(tr, 0.0))
        gaps = np.hypot(*(pos - np.asarray(s.start[:2])).T) - tr.radius - cfg.robot_radius
        obst = float(gaps[present].min()) if present.any() else None
    r = _common(s, i, planner, p, cfg, pl)
    r.update({
        "success": False, "collision": False, "reason": "no_path", "travel_time": 0.0,
        "path_length": 0.0, "min_clearance": min(static, obst) if obst is not None else static,
        "steps": 0, "compute_time_s": pl.plan_time_s,
        "trajectory": [[0.0, *map(float, s.start), 0.0, 0.0]] if keep_trajectory else None,
        "stuck": False, "truncated": False, "recovering_steps": 0, "max_stall_s": 0.0,
        "cumulative_abs_domega": 0.0, "cumulative_abs_dheading": 0.0, "turn_angle_deg": 0.0,
        "min_static_clearance": static, "min_obstacle_clearance": obst,
        "final_goal_distance": float(np.hypot(s.start[0] - s.goal[0], s.start[1] - s.goal[1])),
        "plan_time_s": pl.plan_time_s, "sim_time_s": 0.0, **pl.metrics,
        "params": p.to_dict(),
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
        "stuck": bool(out.stuck[e]), "truncated": bool(out.truncated[e]),
        "recovering_steps": int(out.recovering_steps[e]), "max_stall_s": f("max_stall_s"),
        "cumulative_abs_domega": f("cumulative_abs_domega"),
        "cumulative_abs_dheading": f("cumulative_abs_dheading"),
        "turn_angle_deg": float(np.degrees(f("cumulative_abs_dheading"))),
        "min_static_clearance": f("min_static_clearance"),
        "min_obstacle_clearance": obst if np.isfinite(obst) else None,
        "final_goal_distance": f("final_goal_distance"),
        "plan_time_s": pl.plan_time_s, "sim_time_s": share, **pl.metrics,
        "params": p.to_dict(),
    })
    return r
