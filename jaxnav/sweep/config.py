"""Sweep definitions: the TOML a user writes, validated into a frozen :class:`SweepConfig`.

A sweep file (see ``sweeps/*.toml`` for commented examples)::

    [scenarios]                      # what to drive on
    generator = "warehouse"          # warehouse | uniform | traffic | barn, or files = "*.json"
    count = 2000
    seed = 0
    [planner]
    name = "improved"                # improved | traditional
    astar_safety_distance = "safety_distance"   # A* smoothing D: the point's safety_distance,
                                     # "robot" (exactly as jaxnav simulate plans), or m
    [search]
    method = "grid"                  # grid | random | gradient
    samples = 64                     # random only
    seed = 0
    [search.space]                   # any DWAParams field
    alpha = [0.02, 0.05, 0.1]        # a list: these values
    delta = {lo = 0.1, hi = 0.4, num = 4}           # a range (grid needs num)
    gamma = {lo = 0.01, hi = 1.0, log = true}       # log-uniform (random) / geometric (grid)
    [search.gradient]                # gradient only (jaxnav.sweep.gradient; all keys optional)
    optimizer = "adam"               # adam | adamw | sgd | rmsprop
    learning_rate = 0.1              # in the unconstrained (sigmoid-logit) space
    steps = 40                       # optimisation steps (per outer point)
    batch_size = 8                   # training scenarios per step
    temperature = {start = 0.5, end = 0.05}          # soft-selection temperature, geometric
    eval_every = 10                  # steps between hard evaluations on the held-out scenarios
    patience = 3                     # evaluations without improvement before stopping (0: never)
    holdout_fraction = 0.25          # or holdout_count = 40
    [params]                         # optional: base values of fields not swept
    goal_tolerance = 0.3
    [objective]                      # score = sum of weight * per-episode metric
    success = 1.0
    travel_time = -0.01
    collision = -1.0
    [run]                            # optional
    chunk_episodes = 512             # episodes per chunk file (default: sized to memory_mb)
    memory_mb = 2048

Every key is checked; unknown keys, wrong types, NaN/inf, empty spaces, ``lo > hi``, negative
counts and globs that match nothing raise :class:`jaxnav.errors.ConfigError` naming the file and
the dotted key path (``search.space.alpah``).
"""

from __future__ import annotations

import glob
import hashlib
import json
import math
import os
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from jaxnav.dwa.types import DWAParams
from jaxnav.errors import ConfigError

#: Every DWAParams field a sweep may vary, and its default (the paper's baseline).
PARAM_NAMES: tuple[str, ...] = DWAParams._fields

GENERATORS = ("warehouse", "uniform", "traffic", "barn")
PLANNERS = ("improved", "traditional")
#: How the improved A*'s smoothing safety distance D is chosen (``[planner]
#: astar_safety_distance``): "safety_distance" = the point's DWAParams.safety_distance (so sweeping
#: it re-plans), "robot" = exactly as ``jaxnav simulate`` plans (A*'s default D), or metres. In
#: every mode the configuration-space margin of the global plan is the point's safety_distance,
#: as in ``jaxnav simulate`` (jaxnav.pipelines.plan_margins), so each D value is planned once.
ASTAR_D_MODES = ("safety_distance", "robot")
METHODS = ("grid", "random", "gradient")

#: Optimisers ``[search.gradient] optimizer`` may name (optax functions of the same name).
GRADIENT_OPTIMIZERS = ("adam", "adamw", "sgd", "rmsprop")
#: How the gradient search starts: the base value of each tuned field ([params] or the default,
#: moved inside its range if need be) or the centre of its range; or a table of start values.
GRADIENT_INITS = ("base", "center")
#: Fields a gradient search may not tune continuously: they get no useful gradient
#: (``key_node_switch`` switches discretely) or tuning them would redefine success
#: (``goal_tolerance``). A list of values (an outer search) is allowed.
NOT_DIFFERENTIABLE = ("goal_tolerance", "key_node_switch")

#: Per-episode metrics an objective may weigh; all are numeric (booleans count as 0/1). The
#: evaluator adapter (:mod:`jaxnav.sweep.evaluate`) guarantees each is a column of the results.
EPISODE_METRICS: tuple[str, ...] = (
    "success", "collision", "collision_at_fault", "timeout", "stuck", "no_path", "truncated",
    "travel_time", "path_length", "min_clearance", "min_static_clearance",
    "min_obstacle_clearance", "steps", "recovering_steps", "max_stall_s", "turn_angle_deg",
    "final_goal_distance", "plan_length", "plan_expanded", "key_nodes",
)

DEFAULT_OBJECTIVE = {"success": 1.0, "travel_time": -0.01, "collision": -1.0}

#: Default memory budget for one chunk of episodes (results plus the simulator's working set).
DEFAULT_MEMORY_MB = 2048

BARN_WORLDS = 300


# ------------------------------------------------------------------------------ value types
@dataclass(frozen=True)
class Dimension:
    """One axis of the search space.

    ``values`` (a list in the TOML) or a range ``[lo, hi]``: uniform, or log-uniform with
    ``log``; for grid search a range becomes ``num`` points (linear or geometric spacing).
    """

    name: str
    values: tuple[float, ...] | None = None
    lo: float | None = None
    hi: float | None = None
    log: bool = False
    num: int | None = None

    @property
    def is_range(self) -> bool:
        return self.values is None

    def to_dict(self) -> dict:
        if self.values is not None:
            return {"values": list(self.values)}
        d: dict[str, Any] = {"lo": self.lo, "hi": self.hi, "log": self.log}
        if self.num is not None:
            d["num"] = self.num
        return d


@dataclass(frozen=True)
class ScenarioSpec:
    """Where the scenarios come from: a generator (``kind``, ``count``, ``seed``) or files."""

    generator: str | None = None
    count: int = 0
    seed: int = 0
    files: tuple[str, ...] = ()  # absolute paths, sorted
    pattern: str | None = None  # the glob as written
    data_dir: str | None = None  # barn only: folder with grid_files/ and path_files/
    options: tuple[tuple[str, Any], ...] = ()  # generator keyword arguments

    @property
    def n_scenarios(self) -> int:
        return len(self.files) if self.files else self.count


@dataclass(frozen=True)
class GradientSpec:
    """``[search.gradient]``: the optimiser and the relaxation (see :mod:`jaxnav.sweep.gradient`).

    Every field has a default; :meth:`to_dict` is hashed into the config (method gradient only).
    """

    optimizer: str = "adam"
    learning_rate: float = 0.1  # step size in the unconstrained (logit) space
    steps: int = 40  # optimisation steps per outer point
    batch_size: int = 8  # training scenarios per step
    temperature_start: float = 0.5  # soft-selection temperature (units of the score spread)
    temperature_end: float = 0.05  # geometric interpolation from start to end over the steps
    eval_every: int = 10  # steps between hard evaluations on the held-out scenarios
    patience: int = 3  # evaluations without improvement before stopping; 0 = never
    holdout_fraction: float = 0.25  # share of the scenarios held out for evaluation
    holdout_count: int | None = None  # or an exact number (overrides the fraction)
    seed: int = 0  # split and minibatches (default: search.seed)
    # "base" | "center" | start values ((name, value) pairs sorted by name)
    init: str | tuple[tuple[str, float], ...] = "base"
    clip_norm: float = 1.0  # per-episode gradient norm clip (unconstrained space); 0 = none
    gradient_decay: float = 0.95  # SoftOptions.gradient_decay
    geometry_gradient: str = "full"  # SoftOptions.geometry_gradient
    progress_weight: float = 0.5  # loss += weight * expected remaining route / route length
    clearance_weight: float = 0.0  # loss += weight * clearance penalty (m)
    contact_softness_m: float = 0.05
    goal_softness_m: float = 0.1
    clearance_margin_m: float = 0.1
    max_soft_steps: int | None = None  # cap on the soft episode's scan length; None = time limit
    # a later hard evaluation replaces the incumbent only if its gain, paired by held-out
    # scenario, exceeds this many standard errors (0: a higher mean, the first versions' rule)
    min_gain_se: float = 0.0

    def start_values(self) -> dict[str, float]:
        """The start values given as ``init = {name = value, ...}`` ({} for "base"/"center")."""
        return {} if isinstance(self.init, str) else dict(self.init)

    def to_dict(self) -> dict:
        d = {f.name: getattr(self, f.name) for f in fields(self)}
        if not isinstance(self.init, str):
            d["init"] = dict(self.init)
        if not self.min_gain_se:  # absent at its default: configs (and hashes) as before it
            del d["min_gain_se"]
        return d


@dataclass(frozen=True)
class SweepConfig:
    """A validated sweep. Frozen; :meth:`to_dict` is what the manifest stores and hashes."""

    scenarios: ScenarioSpec
    planner: str = "improved"
    astar_safety_distance: str | float = "safety_distance"
    method: str = "grid"
    samples: int = 64
    search_seed: int = 0
    space: tuple[Dimension, ...] = ()
    base_params: tuple[tuple[str, float], ...] = ()  # every DWAParams field: default or [params]
    objective: tuple[tuple[str, float], ...] = tuple(DEFAULT_OBJECTIVE.items())
    chunk_episodes: int | None = None  # None: sized from memory_mb by the evaluator
    memory_mb: int = DEFAULT_MEMORY_MB
    name: str | None = None
    source: str | None = None  # the TOML file, if any (not hashed: a copy elsewhere resumes)
    gradient: GradientSpec | None = None  # [search.gradient], method gradient only
    # [planner.dwa]: static DWAConfig fields over the pipeline's (rollout, margins, horizon...)
    dwa: tuple[tuple[str, Any], ...] = ()
    extra: dict = field(default_factory=dict, compare=False, hash=False)

    @property
    def swept(self) -> tuple[str, ...]:
        return tuple(d.name for d in self.space)

    @property
    def base(self) -> dict[str, float]:
        return dict(self.base_params)

    def to_dict(self) -> dict:
        """Plain JSON: the normalised configuration (files with their content hashes)."""
        sc = self.scenarios
        scen: dict[str, Any]
        if sc.files:
            scen = {"files": [_file_entry(p) for p in sc.files], "pattern": sc.pattern}
        else:
            scen = {"generator": sc.generator, "count": sc.count, "seed": sc.seed,
                    "options": dict(sc.options)}
            if sc.generator == "barn":
                scen["data_dir"] = sc.data_dir
        search = {"method": self.method, "samples": self.samples, "seed": self.search_seed,
                  "space": {d.name: d.to_dict() for d in self.space}}
        if self.gradient is not None:  # only then: grid/random hashes stay as they were
            search["gradient"] = self.gradient.to_dict()
        return {
            "format": "jaxnav-sweep/1",
            "name": self.name,
            "scenarios": scen,
            "planner": {"name": self.planner,
                        "astar_safety_distance": self.astar_safety_distance,
                        # only when set: configurations without it keep their hashes
                        **({"dwa": dict(self.dwa)} if self.dwa else {})},
            "search": search,
            "params": dict(self.base_params),
            "objective": dict(self.objective),
            "run": {"chunk_episodes": self.chunk_episodes, "memory_mb": self.memory_mb},
        }

    def config_hash(self) -> str:
        """sha256 of the normalised config: equal hashes = the same rows (resume checks it)."""
        text = json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()


def _file_entry(path: str) -> dict:
    data = Path(path).read_bytes()
    return {"path": path, "sha256": hashlib.sha256(data).hexdigest()}


# ------------------------------------------------------------------------------ loading
def read_toml(path, what: str = "file") -> dict:
    """The table in a TOML file; a missing, unreadable or malformed file is a ``ConfigError``
    naming it (``what`` says what it should have been, e.g. ``"sweep file"``)."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{what} not found", file=path)
    try:
        return tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"cannot parse TOML: {e}", file=path) from None
    except UnicodeDecodeError:
        raise ConfigError("not a UTF-8 text file", file=path) from None


def load_sweep_config(path) -> SweepConfig:
    """Read and validate a sweep TOML. Relative paths in it are relative to its folder."""
    path = Path(path)
    data = read_toml(path, "sweep file")
    return parse_sweep_config(data, file=path, base_dir=path.parent)


def parse_sweep_config(data: dict, *, file=None, base_dir=None) -> SweepConfig:
    """Validate a sweep given as a dict (the parsed TOML)."""
    v = _Validator(file)
    base_dir = Path(base_dir) if base_dir is not None else Path.cwd()
    v.table(data, "")
    v.keys(data, "", {"name", "description", "scenarios", "planner", "search", "params",
                      "objective", "run"})
    name = v.opt_str(data, "name", "")
    v.opt_str(data, "description", "")

    scen = _parse_scenarios(v, data.get("scenarios"), base_dir)

    planner_t = data.get("planner", {})
    v.table(planner_t, "planner")
    v.keys(planner_t, "planner", {"name", "astar_safety_distance", "dwa"})
    planner = planner_t.get("name", "improved")
    v.choice(planner, "planner.name", PLANNERS)
    dwa = _parse_dwa(v, planner_t.get("dwa", {}), planner)
    astar_d = planner_t.get("astar_safety_distance", "safety_distance")
    if isinstance(astar_d, str):
        v.choice(astar_d, "planner.astar_safety_distance", ASTAR_D_MODES)
    else:
        astar_d = v.number(astar_d, "planner.astar_safety_distance")
        if astar_d <= 0:
            v.fail(f"must be > 0 (metres), got {astar_d}", "planner.astar_safety_distance")

    search_t = data.get("search")
    if search_t is None:
        raise ConfigError("missing section [search]", file=file, field="search")
    v.table(search_t, "search")
    v.keys(search_t, "search", {"method", "samples", "seed", "space", "gradient"})
    method = search_t.get("method", "grid")
    v.choice(method, "search.method", METHODS)
    samples = v.int(search_t.get("samples", 64), "search.samples", lo=1)
    search_seed = v.int(search_t.get("seed", 0), "search.seed", lo=0)
    gradient = None
    if method == "gradient":
        gradient = _parse_gradient(v, search_t.get("gradient", {}), search_seed)
    elif "gradient" in search_t:
        v.fail("only for method = \"gradient\"", "search.gradient")

    params_t = data.get("params", {})
    v.table(params_t, "params")
    base = DWAParams.default().to_decimal_dict()  # the decimal defaults (0.1, not 0.1000000015)
    for k, x in params_t.items():
        if k not in base:
            raise ConfigError(f"unknown parameter (known: {', '.join(PARAM_NAMES)})",
                              file=file, field=f"params.{k}")
        base[k] = v.number(x, f"params.{k}")
    v.params_ok(base, "params")

    space = _parse_space(v, search_t.get("space"), method, base)
    for d in space:
        if d.name in params_t:
            raise ConfigError(f"'{d.name}' is both swept (search.space) and fixed ([params])",
                              file=file, field=f"params.{d.name}")
    if method == "gradient":
        _check_gradient_space(v, space, planner, astar_d)
        _check_gradient_start(v, space, gradient)

    obj_t = data.get("objective", DEFAULT_OBJECTIVE)
    v.table(obj_t, "objective")
    if not obj_t:
        raise ConfigError("empty objective: give at least one metric weight", file=file,
                          field="objective")
    objective = []
    for k, x in obj_t.items():
        if k not in EPISODE_METRICS:
            raise ConfigError(f"unknown metric (known: {', '.join(EPISODE_METRICS)})",
                              file=file, field=f"objective.{k}")
        objective.append((k, v.number(x, f"objective.{k}")))

    run_t = data.get("run", {})
    v.table(run_t, "run")
    v.keys(run_t, "run", {"chunk_episodes", "memory_mb"})
    chunk = run_t.get("chunk_episodes")
    chunk = None if chunk is None else v.int(chunk, "run.chunk_episodes", lo=1)
    memory_mb = v.int(run_t.get("memory_mb", DEFAULT_MEMORY_MB), "run.memory_mb", lo=64)

    return SweepConfig(scenarios=scen, planner=planner, astar_safety_distance=astar_d,
                       method=method, samples=samples,
                       search_seed=search_seed, space=tuple(space),
                       base_params=tuple((k, float(base[k])) for k in PARAM_NAMES),
                       objective=tuple(objective), chunk_episodes=chunk, memory_mb=memory_mb,
                       name=name, source=None if file is None else os.fspath(file),
                       gradient=gradient, dwa=dwa)


def _parse_dwa(v: _Validator, t, planner: str) -> tuple[tuple[str, Any], ...]:
    """``[planner.dwa]``: DWAConfig fields (static: each value compiles its own program), checked
    by building the configuration (errors name ``planner.dwa.<field>``)."""
    from jaxnav.sim.api import dwa_config_for
    v.table(t, "planner.dwa")
    try:
        built = dwa_config_for(planner, t)
    except ConfigError as e:
        v.fail(e.problem, f"planner.dwa.{e.field}" if e.field else "planner.dwa")
    # the values as the configuration holds them (25 and 25.0 for a float field: one hash)
    return tuple(sorted((k, getattr(built, k)) for k in t))


def _parse_gradient(v: _Validator, t, default_seed: int) -> GradientSpec:
    """``[search.gradient]``: every key optional, each checked (errors name the dotted key)."""
    key = "search.gradient"
    v.table(t, key)
    names = {f.name for f in fields(GradientSpec)} - {"temperature_start", "temperature_end"}
    v.keys(t, key, names | {"temperature"})
    d = GradientSpec()
    out: dict[str, Any] = {}
    if "optimizer" in t:
        v.choice(t["optimizer"], f"{key}.optimizer", GRADIENT_OPTIMIZERS)
        out["optimizer"] = t["optimizer"]
    if "init" in t:
        init = t["init"]
        if isinstance(init, dict):  # start values of tuned ranges; checked against the space later
            if not init:
                v.fail('an empty table: give start values {alpha = 0.1, ...} or leave init out '
                       '("base")', f"{key}.init")
            for k, x in init.items():
                if k not in PARAM_NAMES:
                    v.fail(f"unknown parameter (known: {', '.join(PARAM_NAMES)})",
                           f"{key}.init.{k}")
            out["init"] = tuple(sorted((k, v.number(x, f"{key}.init.{k}"))
                                       for k, x in init.items()))
        else:
            if not isinstance(init, str) or init not in GRADIENT_INITS:
                v.fail(f"must be one of {', '.join(GRADIENT_INITS)} or a table of start values "
                       f"{{alpha = 0.1, ...}}, got {init!r}", f"{key}.init")
            out["init"] = init
    if "geometry_gradient" in t:
        from jaxnav.sim.soft import GEOMETRY_GRADIENTS
        v.choice(t["geometry_gradient"], f"{key}.geometry_gradient", GEOMETRY_GRADIENTS)
        out["geometry_gradient"] = t["geometry_gradient"]
    for name, lo in (("steps", 1), ("batch_size", 1), ("eval_every", 1), ("patience", 0),
                     ("holdout_count", 1), ("seed", 0), ("max_soft_steps", 1)):
        if name in t:
            out[name] = v.int(t[name], f"{key}.{name}", lo=lo)
    positive = ("learning_rate", "contact_softness_m", "goal_softness_m")
    for name in positive + ("clip_norm", "progress_weight", "clearance_weight",
                            "clearance_margin_m", "holdout_fraction", "gradient_decay",
                            "min_gain_se"):
        if name not in t:
            continue
        x = v.number(t[name], f"{key}.{name}")
        if name in positive and x <= 0:
            v.fail(f"must be > 0, got {x}", f"{key}.{name}")
        if name in ("clip_norm", "progress_weight", "clearance_weight", "min_gain_se") and x < 0:
            v.fail(f"must be >= 0, got {x}", f"{key}.{name}")
        if name == "holdout_fraction" and not 0 < x < 1:
            v.fail(f"must lie in (0, 1), got {x}", f"{key}.{name}")
        if name == "gradient_decay" and not 0 <= x <= 1:
            v.fail(f"must lie in [0, 1], got {x}", f"{key}.{name}")
        out[name] = x
    if "temperature" in t:
        temp = t["temperature"]
        if isinstance(temp, dict):
            v.keys(temp, f"{key}.temperature", {"start", "end"})
            start = v.number(temp.get("start", d.temperature_start), f"{key}.temperature.start")
            end = v.number(temp.get("end", d.temperature_end), f"{key}.temperature.end")
            for k, x in (("start", start), ("end", end)):
                if x <= 0:
                    v.fail(f"must be > 0, got {x}", f"{key}.temperature.{k}")
        else:
            start = end = v.number(temp, f"{key}.temperature")
            if start <= 0:
                v.fail(f"must be > 0 (or a table {{start, end}}), got {start}",
                       f"{key}.temperature")
        out["temperature_start"], out["temperature_end"] = start, end
    out.setdefault("seed", default_seed)
    return GradientSpec(**out)


def _check_gradient_space(v: _Validator, space, planner: str, astar_d) -> None:
    """A gradient search tunes the ranges and runs an outer search over the lists."""
    if not any(d.is_range for d in space):
        v.fail("a gradient search needs at least one range {lo, hi} to tune (lists are an "
               "outer search over fixed values)", "search.space")
    for d in space:
        key = f"search.space.{d.name}"
        if not d.is_range:
            continue
        if d.num is not None:
            v.fail("num has no meaning in a gradient search (the range bounds the tuned value)",
                   f"{key}.num")
        if d.name in NOT_DIFFERENTIABLE:
            v.fail(f"{d.name} cannot be tuned by gradient (it "
                   + ("defines success" if d.name == "goal_tolerance" else "switches discretely")
                   + "): give a list of values for an outer search, or fix it in [params]", key)
        if d.lo == d.hi:
            v.fail(f"empty range (lo = hi = {d.lo}): fix the value in [params] instead", key)
        if d.name == "safety_distance":
            # Global plans are made in the robot's configuration space with the margin
            # safety_distance (jaxnav.pipelines.plan_margins, as jaxnav simulate plans; with
            # astar_safety_distance = "safety_distance" also the A* smoothing distance), so D
            # moves the global path by discrete jumps the soft episode cannot see: one D per
            # outer point, its paths planned once, alpha/delta/gamma tuned by gradient inside.
            v.fail("safety_distance (D) sets the global plan's configuration-space margin, "
                   "which changes the path discretely: give a list of D values (an outer "
                   "search, paths planned once per D, the other ranges tuned by gradient for "
                   "each) or fix it in [params]", key)


def _check_gradient_start(v: _Validator, space, gradient: GradientSpec) -> None:
    """``init = {name = value}`` names only tuned ranges, each value inside its range."""
    ranges = {d.name: d for d in space if d.is_range}
    for name, x in gradient.start_values().items():
        key = f"search.gradient.init.{name}"
        d = ranges.get(name)
        if d is None:
            v.fail("a start value needs a range {lo, hi} in search.space to tune"
                   + (" (it is a list there: an outer search)" if any(
                       e.name == name for e in space) else ""), key)
        if not d.lo <= x <= d.hi:
            v.fail(f"must lie in the range [{d.lo}, {d.hi}], got {x}", key)


def _parse_scenarios(v: _Validator, t, base_dir: Path) -> ScenarioSpec:
    if t is None:
        raise ConfigError("missing section [scenarios]", file=v.file, field="scenarios")
    v.table(t, "scenarios")
    v.keys(t, "scenarios", {"generator", "count", "seed", "files", "data_dir", "options"})
    if "files" in t:
        for k in ("generator", "count", "seed", "data_dir", "options"):
            if k in t:
                raise ConfigError("give either files or a generator, not both", file=v.file,
                                  field=f"scenarios.{k}")
        pattern = t["files"]
        if not isinstance(pattern, str) or not pattern.strip():
            raise ConfigError(f"must be a glob string, got {pattern!r}", file=v.file,
                              field="scenarios.files")
        full = pattern if os.path.isabs(pattern) else os.fspath(base_dir / pattern)
        matches = sorted(os.path.abspath(p) for p in glob.glob(full, recursive=True)
                         if os.path.isfile(p))
        if not matches:
            raise ConfigError(f"glob {pattern!r} matches no file (relative to {base_dir})",
                              file=v.file, field="scenarios.files")
        return ScenarioSpec(files=tuple(matches), pattern=pattern)
    if "generator" not in t:
        raise ConfigError("give a generator (warehouse|uniform|traffic|barn) or files",
                          file=v.file,
                          field="scenarios.generator")
    gen = t["generator"]
    v.choice(gen, "scenarios.generator", GENERATORS)
    default_count = BARN_WORLDS if gen == "barn" else None
    if "count" not in t and default_count is None:
        raise ConfigError("missing (number of scenarios)", file=v.file, field="scenarios.count")
    count = v.int(t.get("count", default_count), "scenarios.count", lo=1)
    seed = v.int(t.get("seed", 0), "scenarios.seed", lo=0)
    options = t.get("options", {})
    v.table(options, "scenarios.options")
    if options and gen == "barn":
        v.fail("the barn worlds take no generator options (warehouse, uniform and traffic "
               "do)",
               "scenarios.options")
    _check_options(v, gen, options)
    data_dir = None
    if gen == "barn":
        if count > BARN_WORLDS:
            raise ConfigError(f"BARN has {BARN_WORLDS} worlds, got count = {count}",
                              file=v.file, field="scenarios.count")
        if "data_dir" in t:
            dd = t["data_dir"]
            if not isinstance(dd, str):
                raise ConfigError(f"must be a path string, got {dd!r}", file=v.file,
                                  field="scenarios.data_dir")
            d = Path(dd) if os.path.isabs(dd) else base_dir / dd
        else:
            from jaxnav.maps.bench_data import barn_dir
            d = barn_dir()
            if d is None:
                raise ConfigError("BARN data not found: set scenarios.data_dir or "
                                  "JAXNAV_BENCH_DIR", file=v.file, field="scenarios.data_dir")
        if not (d / "grid_files").is_dir() or not (d / "path_files").is_dir():
            raise ConfigError(f"{d} has no grid_files/ and path_files/", file=v.file,
                              field="scenarios.data_dir")
        data_dir = os.path.abspath(d)
    elif "data_dir" in t:
        raise ConfigError("only for generator = \"barn\"", file=v.file,
                          field="scenarios.data_dir")
    return ScenarioSpec(generator=gen, count=count, seed=seed, data_dir=data_dir,
                        options=tuple(sorted(options.items())))


# ------------------------------------------------------------------------------ generator options
# [scenarios.options]: keyword arguments of jaxnav.sim.generator.generate_scenarios (for traffic:
# jaxnav.sim.traffic.traffic_scenarios) and of the map generator it calls (jaxnav.maps.warehouse
# / uniform), each with its type: ("number", lo, strict) = a finite number >= lo (> lo if
# strict); ("int", lo); ("bool",); ("pair", positive, ordered) = two finite numbers (each > 0 if
# positive, else >= 0 if positive is "nonneg"; low <= high if ordered); ("count_pair",) = two
# integers 0 <= low <= high; ("choice", options); ("choices", options) = a non-empty list of
# them; ("cells",) = a list of [x, y] integer cells.
# The generators check ranges too (errors mapped to scenarios.options.NAME by
# jaxnav.sweep.evaluate.load_scenarios); checking types here catches what they would let through
# (a string is truthy, [1.5] is not a number) and fails before anything runs.
GENERATE_OPTIONS: dict[str, tuple] = {
    "n_obstacles": ("count_pair",), "appearing": ("count_pair",),
    "speed": ("pair", True, True), "radius": ("pair", True, True),
    "nominal_speed": ("pair", True, True), "appearing_radius": ("pair", True, True),
    "min_distance_m": ("number", 0.0, False), "robot_radius": ("number", 0.0, True),
    "clearance_margin": ("number", 0.0, False), "a_max": ("number", 0.0, True),
    "time_base_s": ("number", 0.0, False), "time_factor": ("number", 0.0, False),
    "goal_tolerance": ("number", 0.0, True), "max_tries": ("int", 1),
    "appear_clearance": ("number", 0.0, False), "pass_margin": ("number", 0.0, False),
    "wall_margin": ("number", 0.0, False), "with_labels": ("bool",),
}
_TRAFFIC_OPTIONS: dict[str, tuple] = {
    "n_agents": ("count_pair",), "person_share": ("fraction",),
    "person_radius": ("pair", True, True), "person_speed": ("pair", True, True),
    "person_reactive": ("fraction",), "vehicle_radius": ("pair", True, True),
    "vehicle_speed": ("pair", True, True), "vehicle_reactive": ("fraction",),
    "yield_gap": ("pair", "nonneg", True),
    "encounters": ("choices", ("crossing", "head_on", "overtaking", "passing")),
    "nominal_speed": ("pair", True, True), "lead_s": ("pair", True, True),
    "stay_share": ("fraction",), "robot_radius": ("number", 0.0, True),
    "v_max": ("number", 0.0, True), "a_max": ("number", 0.0, True),
    "omega_max": ("number", 0.0, True), "clearance_margin": ("number", 0.0, False),
    "min_distance_m": ("number", 0.0, False), "time_base_s": ("number", 0.0, False),
    "time_factor": ("number", 0.0, False), "goal_tolerance": ("number", 0.0, True),
    "solve_margin": ("number", 0.0, False), "agent_gap": ("number", 0.0, False),
    "redraws": ("int", 1), "max_tries": ("int", 1),
    "with_labels": ("bool",),
}
_MAP_OPTIONS: dict[str, dict[str, tuple]] = {
    "warehouse": {
        "size_m": ("pair", True, False), "resolution": ("number", 0.0, True),
        "aisle_width_m": ("number", 0.0, True), "rack_depth_m": ("number", 0.0, True),
        "rack_length_m": ("number", 0.0, True), "cross_aisle_m": ("number", 0.0, True),
        "loading_area_m": ("number", 0.0, False), "clutter_density": ("fraction",),
        "clutter_size_m": ("pair", True, True), "walls": ("bool",),
        "orientation": ("choice", ("random", "horizontal", "vertical")),
        "min_passage_m": ("number", 0.0, True),
    },
    "uniform": {
        "width": ("int", 1), "height": ("int", 1), "density": ("fraction",),
        "resolution": ("number", 0.0, True), "keep_free": ("cells",), "border_walls": ("bool",),
    },
}


def generator_options(generator: str) -> dict[str, tuple]:
    """The ``[scenarios.options]`` a ``warehouse``, ``uniform`` or ``traffic`` sweep may set,
    with their types (see ``GENERATE_OPTIONS``); traffic scenarios are on warehouse maps."""
    if generator == "traffic":
        return {**_TRAFFIC_OPTIONS, **_MAP_OPTIONS["warehouse"]}
    return {**GENERATE_OPTIONS, **_MAP_OPTIONS[generator]}


def check_generator_options(generator: str, options: dict, *, field: str = "option",
                            file=None) -> None:
    """Check generator keyword options (``jaxnav generate --option``, ``[scenarios.options]``)
    as a sweep does: each known to the ``warehouse``, ``uniform`` or ``traffic`` generator and
    of its type.
    Errors are :class:`ConfigError` naming ``field NAME`` (``--option speed``)."""
    _check_options(_Validator(file), generator, options, prefix=field + " ")


def _check_options(v: _Validator, gen: str, options: dict,
                   prefix: str = "scenarios.options.") -> None:
    """Each ``[scenarios.options]`` key known to the generator and of its type (errors name
    ``prefix + NAME``)."""
    if gen not in _MAP_OPTIONS and gen != "traffic":
        return
    known = generator_options(gen)
    for name, x in options.items():
        key = f"{prefix}{name}"
        kind = known.get(name)
        if kind is None:
            v.fail(f"unknown option of the {gen} generator (known: "
                   f"{', '.join(sorted(known))})", key)
        tag = kind[0]
        if tag == "number":
            lo, strict = kind[1], kind[2]
            x = v.number(x, key)
            if x < lo or (strict and x == lo):
                v.fail(f"must be {'>' if strict else '>='} {lo:g}, got {x:g}", key)
        elif tag == "fraction":
            x = v.number(x, key)
            if not 0.0 <= x <= 1.0:
                v.fail(f"must lie in [0, 1], got {x:g}", key)
        elif tag == "int":
            v.int(x, key, lo=kind[1])
        elif tag == "bool":
            if not isinstance(x, bool):
                v.fail(f"must be true or false, got {x!r}", key)
            if name == "with_labels" and x:
                v.fail("only the scenarios are used here: leave with_labels out (or false)",
                       key)
        elif tag == "choice":
            v.choice(x, key, kind[1])
        elif tag == "choices":
            if not isinstance(x, list) or not x:
                v.fail(f"must be a non-empty list of {', '.join(kind[1])}, got {x!r}", key)
            for i, y in enumerate(x):
                v.choice(y, f"{key}[{i}]", kind[1])
        elif tag in ("pair", "count_pair"):
            if not isinstance(x, list) or len(x) != 2:
                v.fail(f"must be a pair [low, high] of "
                       f"{'integers' if tag == 'count_pair' else 'numbers'}, got {x!r}", key)
            if tag == "count_pair":
                a, b = (v.int(y, f"{key}[{i}]", lo=0) for i, y in enumerate(x))
                if a > b:
                    v.fail(f"low ({a}) > high ({b})", key)
                continue
            a, b = (v.number(y, f"{key}[{i}]") for i, y in enumerate(x))
            for i, y in enumerate((a, b)):
                if kind[1] == "nonneg" and y < 0:
                    v.fail(f"must be >= 0, got {y:g}", f"{key}[{i}]")
                elif kind[1] is True and y <= 0:
                    v.fail(f"must be > 0, got {y:g}", f"{key}[{i}]")
            if kind[2] and a > b:
                v.fail(f"low ({a:g}) > high ({b:g})", key)
        elif tag == "cells":
            if not isinstance(x, list):
                v.fail(f"must be a list of [x, y] integer cells, got {x!r}", key)
            for i, c in enumerate(x):
                if not isinstance(c, list) or len(c) != 2:
                    v.fail(f"must be an [x, y] integer cell, got {c!r}", f"{key}[{i}]")
                for y in c:
                    v.int(y, f"{key}[{i}]", lo=0)


def _parse_space(v: _Validator, t, method: str, base: dict) -> list[Dimension]:
    if t is None:
        raise ConfigError("missing: the parameters to vary", file=v.file, field="search.space")
    v.table(t, "search.space")
    if not t:
        raise ConfigError("empty search space: vary at least one parameter", file=v.file,
                          field="search.space")
    dims = []
    for name, spec in t.items():
        key = f"search.space.{name}"
        if name not in PARAM_NAMES:
            raise ConfigError(f"unknown parameter (known: {', '.join(PARAM_NAMES)})",
                              file=v.file, field=key)
        if isinstance(spec, list):
            if not spec:
                raise ConfigError("empty list of values", file=v.file, field=key)
            vals = tuple(v.number(x, f"{key}[{i}]") for i, x in enumerate(spec))
            for i, x in enumerate(vals):
                v.params_ok({**base, name: x}, f"{key}[{i}]")
            dims.append(Dimension(name, values=vals))
        elif isinstance(spec, dict):
            v.keys(spec, key, {"lo", "hi", "log", "num"})
            for k in ("lo", "hi"):
                if k not in spec:
                    raise ConfigError("a range needs both lo and hi", file=v.file,
                                      field=f"{key}.{k}")
            lo = v.number(spec["lo"], f"{key}.lo")
            hi = v.number(spec["hi"], f"{key}.hi")
            if lo > hi:
                raise ConfigError(f"lo ({lo}) > hi ({hi})", file=v.file, field=f"{key}.lo")
            log = spec.get("log", False)
            if not isinstance(log, bool):
                raise ConfigError(f"must be true or false, got {log!r}", file=v.file,
                                  field=f"{key}.log")
            if log and lo <= 0:
                raise ConfigError(f"log range needs lo > 0, got {lo}", file=v.file,
                                  field=f"{key}.lo")
            num = spec.get("num")
            if num is not None:
                num = v.int(num, f"{key}.num", lo=1)
            elif method == "grid":
                raise ConfigError("a range in a grid search needs num (number of points)",
                                  file=v.file, field=f"{key}.num")
            v.params_ok({**base, name: lo}, f"{key}.lo")
            v.params_ok({**base, name: hi}, f"{key}.hi")
            dims.append(Dimension(name, lo=lo, hi=hi, log=log, num=num))
        else:
            raise ConfigError("must be a list of values or a table {lo, hi}", file=v.file,
                              field=key)
    return dims


class _Validator:
    """Small type checks whose errors name the file and the dotted key path."""

    def __init__(self, file):
        self.file = file

    def fail(self, problem, key):
        raise ConfigError(problem, file=self.file, field=key or None)

    def table(self, t, key):
        if not isinstance(t, dict):
            self.fail(f"must be a table, got {type(t).__name__}", key)

    def keys(self, t, key, allowed):
        for k in t:
            if k not in allowed:
                self.fail(f"unknown key (allowed: {', '.join(sorted(allowed))})",
                          f"{key}.{k}" if key else k)

    def opt_str(self, t, k, key):
        x = t.get(k)
        if x is not None and not isinstance(x, str):
            self.fail(f"must be a string, got {x!r}", f"{key}.{k}" if key else k)
        return x

    def choice(self, x, key, options):
        if not isinstance(x, str) or x not in options:
            self.fail(f"must be one of {', '.join(options)}, got {x!r}", key)

    def number(self, x, key) -> float:
        if isinstance(x, bool) or not isinstance(x, (int, float)):
            self.fail(f"must be a number, got {x!r}", key)
        x = float(x)
        if not math.isfinite(x):
            self.fail(f"must be finite, got {x}", key)
        return x

    def int(self, x, key, lo=None) -> int:
        if isinstance(x, bool) or not isinstance(x, int):
            self.fail(f"must be an integer, got {x!r}", key)
        if lo is not None and x < lo:
            self.fail(f"must be >= {lo}, got {x}", key)
        return int(x)

    def params_ok(self, values: dict, key):
        try:
            DWAParams.from_dict(values)
        except ConfigError as e:
            self.fail(f"{e.field}: {e.problem}" if e.field else e.problem, key)
