"""The sweep's adapter over the simulator: scenarios, cached global plans, and episodes run by
:mod:`jaxnav.sim.driver` (all in one call, or recycled lanes over the local devices).

An evaluator has four methods; the driver (:mod:`jaxnav.sweep.runner`) needs nothing else, so a
stand-in (:class:`jaxnav.sweep.synthetic.SyntheticEvaluator`) can replace the simulator in tests:

- ``describe() -> dict``: what goes into the manifest.
- ``bytes_per_episode(cfg) -> int``: memory one episode of a chunk needs (sizes chunks).
- ``prepare(cfg) -> Prepared``: load or generate the scenarios (picklable; shipped to Ray).
- ``evaluate(prepared, cfg, params, scenario_id) -> {metric: array (E,)}``: run ``E`` episodes,
  episode ``e`` on scenario ``scenario_id[e]`` with the parameters ``params[field][e]`` (float64
  ``(E,)`` per DWAParams field). Each episode's outcome must depend on its own (parameters,
  scenario) only, never on the other episodes of the call: that is what makes chunks
  reproducible and resume exact.
"""

from __future__ import annotations

import hashlib
import io
import math
import time
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from jaxnav.errors import ConfigError
from jaxnav.sim.driver import (
    DEFAULT_LANE_BLOCK_STEPS,
    DEFAULT_LANES,
    run_fixed,
    run_recycled,
)


@dataclass
class Prepared:
    """Scenarios ready to evaluate.

    Attributes:
        names: scenario names, ``S`` strings (``scenario`` column).
        seeds: int64 ``(S,)``, the seed each scenario was generated from (``seed`` column).
        data: evaluator-specific (for the simulator: the scenario list and the path cache).
    """

    names: list[str]
    seeds: np.ndarray  # shape=(S,), int64
    data: Any = None
    cache: dict = field(default_factory=dict)  # in-process cache (global paths per D)
    cache_dir: str | None = None  # on-disk cache beside the results (set by the driver)

    @property
    def n_scenarios(self) -> int:
        return len(self.names)


def default_evaluator():
    """The simulator-backed evaluator."""
    return SimEvaluator()


# ------------------------------------------------------------------------------ scenarios
#: BARN time limit: ``BARN_TIME_BASE_S + BARN_TIME_FACTOR * L / v_max`` for the reference path
#: length L (m), in the spirit of the BARN score's clip at 8 x the optimal time.
BARN_TIME_BASE_S = 15.0
BARN_TIME_FACTOR = 4.0


#: m beyond the robot radius that a BARN start keeps from walls (the sim rejects overlap).
BARN_START_MARGIN = 0.02


def barn_scenarios(count: int, data_dir=None, v_max: float = 1.0, robot_radius: float = 0.3):
    """Scenarios on BARN worlds ``0 .. count-1`` from their reference paths (static worlds, no
    moving obstacles).

    The reference path starts in column 0 at the map's edge, where the robot disc would overlap
    the outside (a wall here), so the start is the first reference-path cell whose clearance
    exceeds ``robot_radius + BARN_START_MARGIN`` (the cell of most clearance if none does), with
    the heading towards the reference point 3 cells further on. The goal is the path's last
    cell (column 29). Time limit: ``BARN_TIME_BASE_S + BARN_TIME_FACTOR * L / v_max`` with L
    the BARN reference length (``path_length_m_runpy``), like the BARN score's cap at 8 x the
    optimal time.
    """
    from jaxnav.maps import barn, barn_start_goal
    from jaxnav.sim.scenario import Scenario, static_clearance
    out = []
    for i in range(count):
        grid = barn(i, data_dir)
        _, (gx, gy) = barn_start_goal(i, data_dir)
        ref = np.asarray(grid.meta["reference_path"], dtype=np.int64).reshape(-1, 2)
        pts = grid.cell_to_world(ref)
        clear = np.array([static_clearance(grid, p) for p in pts])
        ok = np.flatnonzero(clear > robot_radius + BARN_START_MARGIN)
        j = int(ok[0]) if len(ok) else int(np.argmax(clear))
        start = pts[j]
        d = pts[min(len(pts) - 1, j + 3)] - start
        theta = float(math.atan2(d[1], d[0])) if np.any(d) else 0.0
        length = float(grid.meta.get("path_length_m_runpy") or
                       np.hypot(*np.diff(pts, axis=0).T).sum())
        limit = float(math.ceil(BARN_TIME_BASE_S + BARN_TIME_FACTOR * length / v_max))
        goal = grid.cell_to_world((gx, gy))
        out.append(Scenario(grid=grid, start=(float(start[0]), float(start[1]), theta),
                            goal=(float(goal[0]), float(goal[1])), obstacles=(),
                            time_limit=limit, name=f"barn-{i:03d}"))
    return out


def load_scenarios(cfg) -> tuple[list, np.ndarray]:
    """The config's scenarios and their ``seed`` column (-1 where none: files, BARN)."""
    sc = cfg.scenarios
    if sc.files:
        from jaxnav.sim.scenario import load_scenario
        scenarios = [load_scenario(p) for p in sc.files]
        return scenarios, np.full(len(scenarios), -1, np.int64)
    if sc.generator == "barn":
        return barn_scenarios(sc.count, sc.data_dir), np.full(sc.count, -1, np.int64)
    from jaxnav.sim.generator import generate_scenarios
    from jaxnav.sweep.config import generator_options
    allowed = set(generator_options(sc.generator))
    for k in dict(sc.options):
        if k not in allowed:
            raise ConfigError(f"unknown option of the {sc.generator} generator (known: "
                              f"{', '.join(sorted(allowed))})", file=cfg.source,
                              field=f"scenarios.options.{k}")
    try:
        scenarios = generate_scenarios(sc.generator, sc.count, sc.seed, **dict(sc.options))
    except ConfigError as e:
        raise ConfigError(e.problem, file=cfg.source,
                          field=f"scenarios.options.{e.field}" if e.field else
                          "scenarios") from None
    return scenarios, np.full(sc.count, sc.seed, np.int64)


# ------------------------------------------------------------------------------ global paths
@dataclass
class PlanSet:
    """Global plans of all S scenarios for one :class:`PlanKey`, as ``jaxnav simulate`` makes
    them (:func:`jaxnav.sim.api.global_plans`)."""

    found: np.ndarray  # shape=(S,), bool
    key_nodes: list  # S arrays (M_i, 2), float64, m
    length: np.ndarray  # shape=(S,), float64, m (NaN when not found)
    expanded: np.ndarray  # shape=(S,), int64
    margin: np.ndarray | None = None  # shape=(S,), float64, m beyond the robot radius the
    # configuration space kept (NaN: planned on the raw map or not found)

    def to_bytes(self) -> bytes:
        counts = np.array([len(k) for k in self.key_nodes], np.int64)
        flat = (np.concatenate(self.key_nodes) if counts.sum() else np.zeros((0, 2)))
        margin = self.margin if self.margin is not None else np.full(len(counts), np.nan)
        buf = io.BytesIO()
        np.savez(buf, found=self.found, counts=counts, flat=flat, length=self.length,
                 expanded=self.expanded, margin=margin)
        return buf.getvalue()

    @classmethod
    def from_file(cls, path) -> PlanSet:
        """Read :meth:`to_bytes`'s file; one whose arrays do not fit together is a ValueError
        (a truncated or damaged one raises what ``numpy.load`` raises: OSError, ValueError,
        EOFError or ``zipfile.BadZipFile``)."""
        z = np.load(path, allow_pickle=False)
        if not isinstance(z, np.lib.npyio.NpzFile):  # a bare .npy array
            raise ValueError("not a plan cache (.npz) file")
        with z:
            counts, flat = np.asarray(z["counts"]), np.asarray(z["flat"])
            found, length, expanded, margin = (np.asarray(z[k]) for k in
                                               ("found", "length", "expanded", "margin"))
            s = len(counts)
            if (counts.ndim != 1 or flat.ndim != 2 or flat.shape[1] != 2
                    or (counts < 0).any() or int(counts.sum()) != len(flat)
                    or any(a.shape != (s,) for a in (found, length, expanded, margin))):
                raise ValueError("plan cache arrays do not fit together")
            offs = np.concatenate([[0], np.cumsum(counts)])
            nodes = [flat[offs[i]:offs[i + 1]] for i in range(s)]
            return cls(found, nodes, length, expanded, margin)

    @classmethod
    def from_plans(cls, plans) -> PlanSet:
        """From ``GlobalPlan`` objects (:func:`jaxnav.sim.api.global_plans`)."""
        def metric(pl, name, default):
            v = pl.metrics.get(name)
            return default if v is None else v
        return cls(
            found=np.array([bool(pl.found) for pl in plans], bool),
            key_nodes=[np.asarray(pl.key_nodes, np.float64).reshape(-1, 2) if pl.found
                       else np.zeros((0, 2)) for pl in plans],
            length=np.array([float(metric(pl, "plan_length", np.nan)) if pl.found else np.nan
                             for pl in plans], np.float64),
            expanded=np.array([int(metric(pl, "plan_expanded", 0)) for pl in plans], np.int64),
            margin=np.array([float(metric(pl, "plan_margin", np.nan)) if pl.found else np.nan
                             for pl in plans], np.float64))


class PlanKey(NamedTuple):
    """What a sweep point's global plans depend on (one :class:`PlanSet` per distinct key).

    ``jaxnav simulate`` plans in the robot's configuration space with the margin
    ``params.safety_distance`` (:func:`jaxnav.pipelines.plan_margins`) and the pipeline's own
    A* configuration; ``[planner] astar_safety_distance`` may set the improved A*'s smoothing
    distance D instead (:data:`jaxnav.sweep.config.ASTAR_D_MODES`).
    """

    astar_d: float | None  # m: improved A* smoothing D; None = the pipeline's A* (as simulate)
    safety_distance: float  # m, float32-exact: the point's soft margin (configuration space)

    def __str__(self) -> str:
        d = "simulate's" if self.astar_d is None else f"{self.astar_d:g} m"
        return f"D {d}, margin {self.safety_distance:g} m"


def plan_key(cfg, safety_distance) -> PlanKey:
    """The :class:`PlanKey` of a point with this ``safety_distance`` (m).

    - ``"robot"`` (and the traditional planner, which does not smooth): exactly as ``jaxnav
      simulate`` plans, so rows equal ``simulate``'s;
    - ``"safety_distance"``: the improved A* smooths with D = the point's safety_distance;
    - a number: D = that many metres.

    The configuration-space margin is the point's safety_distance in every mode (as in
    ``simulate``), so a sweep over safety_distance plans once per value.
    """
    sd = float(np.float32(safety_distance))  # what DWAParams holds, hence what simulate plans
    mode = cfg.astar_safety_distance
    if cfg.planner == "traditional" or mode == "robot":
        return PlanKey(None, sd)
    if mode == "safety_distance":
        return PlanKey(float(safety_distance), sd)
    return PlanKey(float(mode), sd)


def _plan_all(scenarios, configs, cfg, key: PlanKey) -> PlanSet:
    """Every scenario's global plan for ``key``, through the function ``simulate`` plans with."""
    from jaxnav.dwa.types import DWAParams
    from jaxnav.sim.api import global_plans
    astar = None
    if key.astar_d is not None:
        from jaxnav.astar import AStarConfig
        astar = AStarConfig.improved(safety_distance=key.astar_d)
    params = DWAParams.default(safety_distance=key.safety_distance)
    plans = global_plans(scenarios, cfg.planner, params, configs=configs, astar_config=astar)
    return PlanSet.from_plans(plans)


#: Bumped when the plans change for the same key (older cache files are not read).
PLAN_CACHE_VERSION = 2


def plans_for(prepared: Prepared, cfg, key: PlanKey) -> PlanSet:
    """Global plans for ``key`` (:func:`plan_key`), from memory, the on-disk cache
    (``OUT/cache/``) or planned now."""
    if not isinstance(key, PlanKey):
        raise TypeError(f"plans_for needs a PlanKey (plan_key(cfg, safety_distance)), got "
                        f"{key!r}")
    ck = ("plans", key)
    if ck in prepared.cache:
        return prepared.cache[ck]
    data: SimData = prepared.data
    path = None
    if prepared.cache_dir is not None:
        tag = hashlib.sha256(repr((PLAN_CACHE_VERSION, data.scenario_key, cfg.planner,
                                   cfg.astar_safety_distance, tuple(key))).encode()
                             ).hexdigest()[:16]
        path = Path(prepared.cache_dir) / f"plans-{tag}.npz"
        if path.is_file():
            try:
                ps = PlanSet.from_file(path)
                if len(ps.found) == prepared.n_scenarios:
                    prepared.cache[ck] = ps
                    return ps
            except (OSError, ValueError, KeyError, IndexError, EOFError, zipfile.BadZipFile):
                pass  # unreadable (truncated, not a zip, damaged member): plan again
    ps = _plan_all(data.scenarios, data.configs, cfg, key)
    if path is not None:
        from jaxnav.sweep.store import atomic_write_bytes
        atomic_write_bytes(path, ps.to_bytes())
    prepared.cache[ck] = ps
    return ps


# ------------------------------------------------------------------------------ simulation
@dataclass
class SimData:
    """What the simulator evaluator keeps per sweep (inside :class:`Prepared`)."""

    scenarios: list  # S jaxnav.sim.Scenario
    configs: list  # S DWAConfig (robot overrides applied, common obstacle padding)
    shapes: dict  # map / world shapes shared by every batch
    max_steps: int  # control steps covering every time limit
    scenario_key: str  # identifies the scenario set (cache file names)


def planned_episode_batch(cfg, safety_distance: float):
    """Every scenario of ``cfg`` that has a global path at ``safety_distance``, padded into one
    device :class:`jaxnav.sim.types.EpisodeBatch` (key nodes to a multiple of 8), for analyses
    that run the soft episode over them (``experiments/soft_*_check.py``).

    Returns ``(batch, scenario_ids, prepared)``; the DWA configuration is
    ``prepared.data.configs[0]`` and the step limit ``prepared.data.max_steps``."""
    import jax
    import jax.numpy as jnp

    from jaxnav.sim.batching import batch_scenarios, route_nodes
    prepared = SimEvaluator().prepare(cfg)
    data = prepared.data
    plans = plans_for(prepared, cfg, plan_key(cfg, float(safety_distance)))
    ids = [i for i in range(len(data.scenarios)) if plans.found[i]]
    scns = [data.scenarios[i] for i in ids]
    kns = [plans.key_nodes[i] for i in ids]
    m = max(len(route_nodes(k, s.grid, s.start, s.goal)) for k, s in zip(kns, scns))
    shapes = dict(data.shapes, key_nodes=pad_key_nodes(m))
    batch = batch_scenarios(scns, kns, data.configs[0], shapes=shapes)
    return jax.tree.map(jnp.asarray, batch), ids, prepared


#: Most episodes per call of the replanning runner (:meth:`SimEvaluator._run_replanning`).
REPLAN_CHUNK = 64


def pad_key_nodes(m: int) -> int:
    return int(-(-m // 8) * 8)


#: The parts of :attr:`SimEvaluator.timings`.
TIMED_PARTS = ("planning", "first_block", "blocks", "finish", "rows")


class SimEvaluator:
    """Episodes exactly as ``jaxnav simulate`` runs them (rows equal its results), many at a
    time.

    - Scenarios: ``generate_scenarios(kind, count, seed, **options)`` for warehouse/uniform,
      :func:`barn_scenarios` for BARN, ``load_scenario`` for files; DWA configurations from
      :func:`jaxnav.sim.api.episode_configs`.
    - Global paths: :func:`jaxnav.sim.api.global_plans` (configuration-space A*, ``plan_many``
      in parallel on the CPU) once per :class:`PlanKey` (the point's safety_distance, and the
      A* smoothing D of ``[planner] astar_safety_distance``, see :func:`plan_key`), cached in
      memory and in ``OUT/cache/plans-*.npz`` (so a resumed sweep does not plan again).
    - Episodes on scenarios with a static obstacle that is not on the map (which the improved
      pipeline replans around) run through :func:`jaxnav.sim.api.run_planned`, simulate's own
      runner, one call per parameter point.
    - Every other episode takes a lane: ``lanes`` per local JAX device step together in blocks
      of ``block_steps`` control steps (``sim_step``, vmapped); after each block the lanes whose
      episode ended take the next ones (:func:`jaxnav.sim.driver.run_recycled`). Each lane's
      episode is computed as if alone, so its row does not depend on the other episodes of the
      chunk.
    - An episode whose planner finds no path is not simulated: reason ``no_path``, travel time
      and path length 0, clearance at the start, as ``jaxnav.sim.simulate`` reports it.
    """

    name = "jaxnav.sim"

    def __init__(self, early_exit: bool = True, lanes: int | None = DEFAULT_LANES,
                 block_steps: int | None = DEFAULT_LANE_BLOCK_STEPS):
        self.early_exit = early_exit
        self.lanes = lanes  # None/0: one vmapped call per group instead of lane recycling
        self.block_steps = block_steps  # control steps between two recycling checks
        # Wall seconds by part, summed over this evaluator's lane-runner calls (jaxnav bench
        # sweep reports them): planning (global paths), first_block (the first block of each
        # group and chunk: the compilation shows here), blocks (the later blocks, with what
        # dispatched asynchronously before them), finish (episode outputs), rows (built in the
        # background thread, overlapping the rest). Admissions on the host are not timed; the
        # replanning and fixed-batch paths record planning only.
        self.timings: dict[str, float] = dict.fromkeys(TIMED_PARTS, 0.0)

    def __getstate__(self):
        return {"early_exit": self.early_exit, "lanes": self.lanes,
                "block_steps": self.block_steps}

    def __setstate__(self, state):
        self.__init__(**state)

    def describe(self) -> dict:
        return {"evaluator": self.name, "early_exit": self.early_exit, "lanes": self.lanes,
                "block_steps": self.block_steps}

    def bytes_per_episode(self, cfg) -> int:
        """1 MiB, conservatively: lanes hold their episodes' rows (the DWA world of a 24 x 24 m
        warehouse at 5x subdivision, ~2.1 MB each) for ``lanes`` episodes at a time only; what a
        chunk holds per episode is its outputs. Measured: 1.0 GB peak RSS for a 1 000-episode
        chunk (docs/measurements/bench_sweep.md)."""
        return 1 << 20

    def prepare(self, cfg) -> Prepared:
        from jaxnav.sim.api import dwa_config_for, episode_configs, episode_shapes
        from jaxnav.sim.batching import steps_for
        from jaxnav.sweep.space import parameter_points
        scenarios, seeds = load_scenarios(cfg)
        base = dwa_config_for(cfg.planner, cfg.dwa)
        configs = episode_configs(scenarios, base)
        shapes = episode_shapes(scenarios, [None] * len(scenarios))
        max_steps = steps_for(scenarios, base.dt, multiple=50)
        ds = [k.astar_d for k in {plan_key(cfg, sd)
                                  for sd in parameter_points(cfg)["safety_distance"]}
              if k.astar_d is not None]
        if ds:
            d_min = min(ds)
            half = max(s.grid.resolution for s in scenarios) / 2
            if d_min <= half:
                key = ("planner.astar_safety_distance"
                       if not isinstance(cfg.astar_safety_distance, str)
                       else "search.space.safety_distance" if "safety_distance" in cfg.swept
                       else "params.safety_distance")
                raise ConfigError(
                    f"{d_min} m is the improved A*'s smoothing distance D here and must exceed "
                    f"half a cell ({half} m, eq. 9); raise it or set [planner] "
                    "astar_safety_distance = \"robot\"", file=cfg.source, field=key)
        names = [s.name or f"scenario-{i:05d}" for i, s in enumerate(scenarios)]
        key = hashlib.sha256(cfg.config_hash().encode()).hexdigest()[:16]
        return Prepared(names=names, seeds=seeds,
                        data=SimData(scenarios, configs, shapes, max_steps, key))

    def preplan(self, prepared, cfg, points) -> None:
        """Plan every distinct :class:`PlanKey` of the sweep now (the Ray backend ships the
        plans)."""
        keys = {plan_key(cfg, sd) for sd in points["safety_distance"]}
        for key in sorted(keys, key=lambda k: (k.astar_d is None, k.astar_d or 0.0,
                                               k.safety_distance)):
            plans_for(prepared, cfg, key)

    def evaluate(self, prepared, cfg, params, scenario_id) -> dict:
        import jax

        from jaxnav.dwa.types import DWAParams
        from jaxnav.pipelines import get_pipeline
        from jaxnav.sim.api import has_static, sim_options, start_clearances
        from jaxnav.sim.batching import route_nodes
        from jaxnav.sim.types import REASONS, SimOptions

        data: SimData = prepared.data
        scenario_id = np.asarray(scenario_id, np.int64)
        n = len(scenario_id)
        keys = [plan_key(cfg, x) for x in np.asarray(params["safety_distance"])]
        t_plan = time.perf_counter()
        plan_of = {k: plans_for(prepared, cfg, k) for k in set(keys)}
        self.timings["planning"] += time.perf_counter() - t_plan
        found = np.array([plan_of[keys[e]].found[scenario_id[e]] for e in range(n)], bool)
        out = _empty_metrics(n)
        for e in range(n):
            ps = plan_of[keys[e]]
            i = scenario_id[e]
            out["plan_length"][e] = ps.length[i]
            out["plan_expanded"][e] = ps.expanded[i]
            out["key_nodes"][e] = len(ps.key_nodes[i])
            if not found[e]:  # not simulated, reported as simulate reports it
                s = data.scenarios[i]
                static, obst = start_clearances(s, data.configs[i])
                out["reason"][e] = "no_path"
                out["no_path"][e] = True
                out["min_static_clearance"][e] = static
                out["min_clearance"][e] = static if obst is None else min(static, obst)
                out["min_obstacle_clearance"][e] = np.nan if obst is None else obst
                out["final_goal_distance"][e] = float(np.hypot(s.start[0] - s.goal[0],
                                                               s.start[1] - s.goal[1]))
        options = sim_options(cfg.planner, SimOptions(early_exit=self.early_exit))
        replans = get_pipeline(cfg.planner).replan is not None
        # Episodes on scenarios with a static obstacle that is not on the map replan as in
        # simulate: they run through simulate's own runner, one call per parameter point.
        # The rest share lanes whatever their parameters.
        groups: dict = {}
        for e in np.flatnonzero(found):
            i = scenario_id[e]
            point = (tuple(float(params[k][e]) for k in DWAParams._fields)
                     if replans and has_static(data.scenarios[i]) else None)
            groups.setdefault((data.configs[i], point), []).append(e)
        n_dev = len(jax.local_devices())
        for (config, point), idx in groups.items():
            idx = np.asarray(idx)
            scns = [data.scenarios[scenario_id[e]] for e in idx]
            kns = [plan_of[keys[e]].key_nodes[scenario_id[e]] for e in idx]
            if point is not None:
                res = self._run_replanning(config, cfg.planner, point, scns, kns)
            else:
                m = max(len(route_nodes(k, s.grid, s.start, s.goal)) for k, s in zip(kns, scns))
                shapes = dict(data.shapes, key_nodes=pad_key_nodes(m))
                p_all = {k: np.asarray(params[k], np.float64)[idx] for k in DWAParams._fields}
                if self.lanes:
                    res = run_recycled(config, data.max_steps, options, scns, kns, shapes,
                                       p_all, n, n_dev, lanes=self.lanes,
                                       block_steps=self.block_steps, timings=self.timings)
                else:
                    res = run_fixed(config, data.max_steps, options, scns, kns, shapes, p_all,
                                    n, n_dev)
            reason = np.asarray(res.reason)
            out["success"][idx] = res.success
            out["collision"][idx] = res.collision
            out["collision_at_fault"][idx] = res.collision_at_fault
            out["timeout"][idx] = reason == REASONS.index("timeout")
            out["reason"][idx] = np.asarray(REASONS, dtype=object)[reason]
            for name in ("stuck", "truncated", "travel_time", "path_length", "min_clearance",
                         "min_static_clearance", "steps", "recovering_steps", "max_stall_s",
                         "final_goal_distance"):
                out[name][idx] = getattr(res, name)
            mo = np.asarray(res.min_obstacle_clearance, np.float64)
            out["min_obstacle_clearance"][idx] = np.where(np.isfinite(mo), mo, np.nan)
            out["turn_angle_deg"][idx] = np.degrees(np.asarray(res.cumulative_abs_dheading,
                                                               np.float64))
        return out

    def _run_replanning(self, config, planner, point, scns, kns):
        """Episodes of one parameter point that may replan, through ``simulate``'s runner
        (:func:`jaxnav.sim.api.run_planned`). The group is padded (repeating its last episode)
        to a power of two, at most :data:`REPLAN_CHUNK`, so that few sizes compile."""
        import jax

        from jaxnav.dwa.types import DWAParams
        from jaxnav.sim.api import run_planned
        g = len(scns)
        size = min(REPLAN_CHUNK, 1 << max(3, (g - 1).bit_length()))
        pad = -(-g // size) * size - g
        p = DWAParams.from_dict(dict(zip(DWAParams._fields, point)))
        res, _ = run_planned(scns + [scns[-1]] * pad, kns + [kns[-1]] * pad, p, config,
                             planner, chunk_size=size)
        return jax.tree.map(lambda x: np.asarray(x)[:g], res)

def _empty_metrics(n: int) -> dict:
    b = lambda: np.zeros(n, bool)
    f = lambda: np.zeros(n, np.float64)
    i = lambda: np.zeros(n, np.int64)
    return {
        "success": b(), "collision": b(), "collision_at_fault": b(), "timeout": b(),
        "stuck": b(), "no_path": b(),
        "truncated": b(), "reason": np.full(n, "no_path", dtype=object),
        "travel_time": f(), "path_length": f(), "min_clearance": f(),
        "min_static_clearance": f(), "min_obstacle_clearance": np.full(n, np.nan),
        "steps": i(), "recovering_steps": i(), "max_stall_s": f(), "turn_angle_deg": f(),
        "final_goal_distance": f(), "plan_length": np.full(n, np.nan), "plan_expanded": i(),
        "key_nodes": i(),
    }
