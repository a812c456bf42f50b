"""Scenarios: one navigation task each, and the ``jaxnav-scenario/1`` JSON format.

A :class:`Scenario` is a host-side, frozen description: the static map, the start pose, the goal,
the dynamic obstacles (whose motion is fixed by the file, whatever the robot does), the time limit
and optional robot overrides. The simulator turns a batch of them into padded device arrays
(:mod:`jaxnav.sim.driver`).

File format (every key below is checked; unknown keys are errors at every level)::

    {
      "format": "jaxnav-scenario/1",                       # required, exactly this
      "map": {"rows": ["#####", ...], "resolution": 1.0}   # or {"file": "x.map", "resolution": r}
      "start": {"x": 1.5, "y": 1.5, "theta": 0.0},         # metres, radians
      "goal": {"x": 3.5, "y": 1.5},                        # metres
      "obstacles": [ ... ],                                # required, may be []
      "time_limit": 120.0,                                 # s, > 0
      "robot": {"radius": 0.3, "v_max": 1.0, ...},         # optional
      "goal_tolerance": 0.3,                               # optional, m, > 0
      "name": "..."                                        # optional
    }

- ``map.rows`` use ``.map`` characters (``.GS`` free, ``@OTW`` blocked; ``#`` is accepted as
  blocked too); row 0 is ``y = 0``. ``map.resolution`` (m per cell, > 0)
  is required with ``rows``; with ``file`` (relative to the JSON's folder, or absolute; any format
  :func:`jaxnav.maps.load_map` reads) it is optional and overrides the file's own.
- Obstacle kinds and their keys (``appear_at`` optional everywhere, default 0 s, >= 0):
  ``linear``: position, velocity, radius; ``sinusoidal``: position, velocity, amplitude, period,
  radius (velocity non-zero: it fixes the weaving normal; period > 0); ``static``: position,
  radius; ``route``: waypoints (``[[x, y], ...]``, at least one), speed (m/s, >= 0), radius,
  optional ``at_end`` (``"stay"``, the default, or ``"vanish"``), ``reactive`` (default false)
  and ``yield_gap`` (m, >= 0, default :data:`DEFAULT_YIELD_GAP`). Radii > 0. A route's disc must
  not overlap a blocked square or leave the map anywhere along it (the error names the segment).
- ``robot`` keys: ``radius`` (m) and the limits named as in :class:`jaxnav.dwa.DWAConfig`:
  ``v_max``, ``v_min`` (m/s), ``omega_max`` (rad/s), ``a_max`` (m/s^2), ``alpha_max`` (rad/s^2).
- The start disc (robot radius, the scenario's or the default 0.3 m) must not overlap a blocked
  square or leave the map; the goal must lie in a free cell of the map.

Every problem raises :class:`jaxnav.errors.ScenarioError` with the file and the field path
(``obstacles[2].radius``, ``map.rows``, ``start.x``...).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from jaxnav.errors import JaxnavError, ScenarioError
from jaxnav.grid import Grid

FORMAT = "jaxnav-scenario/1"

#: Obstacle kinds, in the order of their integer codes in :class:`jaxnav.sim.ObstacleTracks`.
OBSTACLE_KINDS = ("linear", "sinusoidal", "static", "route")
#: What a ``route`` agent does at its last waypoint.
AT_END = ("stay", "vanish")
#: m: a reactive route agent's ``yield_gap`` when the file gives none.
DEFAULT_YIELD_GAP = 1.0

#: Robot radius (m) assumed when a scenario does not set one (``DWAConfig().robot_radius``).
DEFAULT_ROBOT_RADIUS = 0.3

#: Keys a ``robot`` table may hold. All are DWAConfig fields except ``radius``.
ROBOT_KEYS = ("radius", "v_max", "v_min", "omega_max", "a_max", "alpha_max")

#: Largest magnitude of any number in a scenario file (1 000 km, 11.6 days, 1 000 km/s).
NUMBER_MAX = 1.0e6
_TOP_REQUIRED = ("format", "map", "start", "goal", "obstacles", "time_limit")
_TOP_OPTIONAL = ("robot", "goal_tolerance", "name")
_OBSTACLE_KEYS = {
    "linear": (("kind", "position", "velocity", "radius"), ("appear_at",)),
    "sinusoidal": (("kind", "position", "velocity", "amplitude", "period", "radius"),
                   ("appear_at",)),
    "static": (("kind", "position", "radius"), ("appear_at",)),
    "route": (("kind", "waypoints", "speed", "radius"),
              ("appear_at", "at_end", "reactive", "yield_gap")),
}
# '#' is what the format's example uses for walls; Grid.from_rows speaks MovingAI, so translate.
_ROW_ALIASES = str.maketrans({"#": "@"})


@dataclass(frozen=True)
class ObstacleSpec:
    """One dynamic obstacle (a disc). Motion is a function of time only:

    - ``linear``: ``p(t) = position + velocity * t``
    - ``sinusoidal``: ``p(t) = position + velocity * t + amplitude * sin(2 pi t / period) * n``,
      ``n = (-v_y, v_x) / |v|``
    - ``static``: ``p(t) = position``

    - ``route``: a warehouse agent walking the polyline ``waypoints`` at ``speed`` from
      ``appear_at`` on (its clock starts there); at the end it stays or vanishes (``at_end``);
      a ``reactive`` one holds still while the robot is close ahead of it (``yield_gap``; the
      rule is in :mod:`jaxnav.sim.obstacles`). ``position`` is its first waypoint.

    Every kind is absent before ``appear_at`` (s) and present from then on; the motion clock of
    the first three is the episode's, not time since appearance.
    """

    kind: str  # one of OBSTACLE_KINDS
    position: tuple[float, float]  # m, p0 (position at t = 0 of the motion law)
    velocity: tuple[float, float] = (0.0, 0.0)  # m/s
    radius: float = 0.3  # m, > 0
    amplitude: float = 0.0  # m, sinusoidal only
    period: float = 1.0  # s, sinusoidal only, > 0
    appear_at: float = 0.0  # s, >= 0
    waypoints: tuple[tuple[float, float], ...] = ()  # m, route only (position = the first)
    speed: float = 0.0  # m/s, route only
    at_end: str = "stay"  # route only: "stay" | "vanish"
    reactive: bool = False  # route only: yields to the robot
    yield_gap: float = DEFAULT_YIELD_GAP  # m, route only

    def __post_init__(self):
        if self.waypoints:
            wp = tuple((float(x), float(y)) for x, y in self.waypoints)
            object.__setattr__(self, "waypoints", wp)
            object.__setattr__(self, "position", wp[0])

    @property
    def route_length(self) -> float:
        """m: the polyline's length (0 for the other kinds)."""
        if len(self.waypoints) < 2:
            return 0.0
        return float(np.hypot(*np.diff(np.asarray(self.waypoints), axis=0).T).sum())

    def route_point(self, s: float) -> np.ndarray:
        """``(2,)`` float64 m: the point ``s`` m along the route (clipped to its ends)."""
        wp = np.asarray(self.waypoints, float)
        if len(wp) == 1:
            return wp[0].copy()
        seg = np.hypot(*np.diff(wp, axis=0).T)
        cum = np.concatenate([[0.0], np.cumsum(seg)])
        s = min(max(float(s), 0.0), float(cum[-1]))
        j = int(np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(seg) - 1))
        f = 0.0 if seg[j] == 0 else (s - cum[j]) / seg[j]
        return wp[j] + f * (wp[j + 1] - wp[j])

    def position_at(self, t: float) -> np.ndarray:
        """``(2,)`` float64 metres at time ``t`` (s), ignoring ``appear_at`` (a route agent: as
        if it never held, from its first waypoint at ``appear_at``)."""
        if self.kind == "route":
            return self.route_point(self.speed * max(t - self.appear_at, 0.0))
        p = np.asarray(self.position, float) + np.asarray(self.velocity, float) * t
        if self.kind == "sinusoidal":
            v = np.asarray(self.velocity, float)
            n = np.array([-v[1], v[0]]) / np.hypot(*v)
            p = p + self.amplitude * math.sin(2 * math.pi * t / self.period) * n
        return p


@dataclass(frozen=True, eq=False)
class Scenario:
    """One navigation task (host side, immutable).

    Attributes:
        grid: the static map.
        start: ``(x m, y m, theta rad)``.
        goal: ``(x m, y m)``.
        obstacles: dynamic obstacles.
        time_limit: s; the episode ends with reason ``timeout`` when reached.
        robot: overrides of the robot radius (m) and limits (keys in :data:`ROBOT_KEYS`).
        goal_tolerance: m, or None to use the parameter set's ``goal_tolerance``.
        name: a label for results (defaults to the file's stem when loaded).
        file: where it was loaded from, if anywhere.
    """

    grid: Grid
    start: tuple[float, float, float]
    goal: tuple[float, float]
    obstacles: tuple[ObstacleSpec, ...] = ()
    time_limit: float = 120.0
    robot: Mapping[str, float] = field(default_factory=dict)
    goal_tolerance: float | None = None
    name: str | None = None
    file: str | None = None

    def __post_init__(self):
        object.__setattr__(self, "start", tuple(float(v) for v in self.start))
        object.__setattr__(self, "goal", tuple(float(v) for v in self.goal))
        object.__setattr__(self, "obstacles", tuple(self.obstacles))
        object.__setattr__(self, "robot", dict(self.robot))

    @property
    def robot_radius(self) -> float:
        """m: the scenario's robot radius, or :data:`DEFAULT_ROBOT_RADIUS`."""
        return float(self.robot.get("radius", DEFAULT_ROBOT_RADIUS))

    @property
    def label(self) -> str:
        """What results call this scenario: its name, else its file, else ``"scenario"``."""
        return self.name or self.file or "scenario"

    def validate(self) -> Scenario:
        """Check the scenario as :func:`scenario_from_dict` does (round trip through a dict)."""
        scenario_from_dict(scenario_to_dict(self), file=self.file)
        return self

    def with_(self, **changes) -> Scenario:
        """A copy with some attributes replaced (not validated; call :meth:`validate`)."""
        return replace(self, **changes)


# ------------------------------------------------------------------------------------ loading
def load_scenario(path: str | os.PathLike) -> Scenario:
    """Read and validate a ``jaxnav-scenario/1`` JSON file.

    Raises:
        ScenarioError: naming the file and the field path (invalid JSON: line and column).
    """
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise ScenarioError("file not found", file=path) from None
    except IsADirectoryError:
        raise ScenarioError("is a folder, expected a scenario file", file=path) from None
    except (OSError, UnicodeDecodeError) as e:
        raise ScenarioError(f"cannot read: {e}", file=path) from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as e:
        raise ScenarioError(f"invalid JSON at line {e.lineno}, column {e.colno}: {e.msg}",
                            file=path) from None
    scn = scenario_from_dict(data, file=path, base_dir=path.parent)
    if scn.name is None:
        scn = replace(scn, name=path.stem)
    return scn


def scenario_from_dict(d: Any, *, file=None, base_dir=None) -> Scenario:
    """Validate a parsed ``jaxnav-scenario/1`` object and build a :class:`Scenario`.

    Args:
        d: the parsed JSON object.
        file: named in errors and kept as ``Scenario.file``.
        base_dir: folder that a relative ``map.file`` is resolved against (default: ``file``'s
            folder, else the working directory).
    """
    file = None if file is None else os.fspath(file)
    if base_dir is None:
        base_dir = Path(file).parent if file is not None else Path.cwd()
    v = _Validator(file)
    v.table(d, None, _TOP_REQUIRED, _TOP_OPTIONAL)
    if d["format"] != FORMAT:
        v.fail("format", f"must be {FORMAT!r}, got {d['format']!r}")

    robot = _robot(v, d.get("robot", {}))
    radius = float(robot.get("radius", DEFAULT_ROBOT_RADIUS))
    grid = _map(v, d["map"], Path(base_dir))

    s = d["start"]
    v.table(s, "start", ("x", "y", "theta"), ())
    start = (v.number(s["x"], "start.x"), v.number(s["y"], "start.y"),
             v.number(s["theta"], "start.theta"))
    g = d["goal"]
    v.table(g, "goal", ("x", "y"), ())
    goal = (v.number(g["x"], "goal.x"), v.number(g["y"], "goal.y"))
    _check_start(v, grid, start, radius)
    _check_goal(v, grid, goal)

    obstacles = d["obstacles"]
    if not isinstance(obstacles, list):
        v.fail("obstacles", f"must be a list, got {type(obstacles).__name__}")
    specs = tuple(_obstacle(v, o, f"obstacles[{i}]", grid) for i, o in enumerate(obstacles))

    time_limit = v.number(d["time_limit"], "time_limit", positive=True)
    goal_tolerance = None
    if "goal_tolerance" in d:
        goal_tolerance = v.number(d["goal_tolerance"], "goal_tolerance", positive=True)
    name = None
    if "name" in d:
        if not isinstance(d["name"], str) or not d["name"]:
            v.fail("name", f"must be a non-empty string, got {d['name']!r}")
        name = d["name"]
    return Scenario(grid=grid, start=start, goal=goal, obstacles=specs, time_limit=time_limit,
                    robot=robot, goal_tolerance=goal_tolerance, name=name, file=file)


class _Validator:
    """Raises ScenarioError for one file, with field paths."""

    def __init__(self, file):
        self.file = file

    def fail(self, field_path, problem):
        raise ScenarioError(problem, file=self.file, field=field_path)

    def table(self, d, path, required, optional):
        where = path or "scenario"
        if not isinstance(d, dict):
            self.fail(path, f"{where} must be a JSON object, got {type(d).__name__}")
        unknown = [k for k in d if k not in required and k not in optional]
        if unknown:
            known = ", ".join([*required, *optional])
            self.fail(_join(path, unknown[0]), f"unknown key (allowed here: {known})")
        for k in required:
            if k not in d:
                self.fail(_join(path, k), "missing required key")

    def number(self, x, path, *, positive=False, nonnegative=False) -> float:
        # bool is an int in Python; true/false are not numbers in a scenario.
        if isinstance(x, bool) or not isinstance(x, (int, float)):
            self.fail(path, f"must be a number, got {x!r}")
        x = float(x)
        if not math.isfinite(x):
            self.fail(path, f"must be finite, got {x}")
        if abs(x) > NUMBER_MAX:  # metres, seconds, m/s: the simulator computes in float32
            self.fail(path, f"must be at most {NUMBER_MAX:g} in magnitude, got {x:g}")
        if positive and x <= 0:
            self.fail(path, f"must be > 0, got {x:g}")
        if nonnegative and x < 0:
            self.fail(path, f"must be >= 0, got {x:g}")
        return x

    def vec2(self, x, path) -> tuple[float, float]:
        if not isinstance(x, (list, tuple)) or len(x) != 2:
            self.fail(path, f"must be a list of two numbers [x, y], got {x!r}")
        return (self.number(x[0], f"{path}[0]"), self.number(x[1], f"{path}[1]"))


def _join(path, key):
    return key if not path else f"{path}.{key}"


def _robot(v: _Validator, r) -> dict:
    v.table(r, "robot", (), ROBOT_KEYS)
    out = {}
    for k, x in r.items():
        if k == "v_min":
            out[k] = v.number(x, f"robot.{k}")
        else:
            out[k] = v.number(x, f"robot.{k}", positive=True)
    v_max = out.get("v_max", 1.0)
    if "v_min" in out and out["v_min"] > v_max:
        v.fail("robot.v_min", f"must not exceed v_max ({v_max:g}), got {out['v_min']:g}")
    return out


def _map(v: _Validator, m, base_dir: Path) -> Grid:
    if not isinstance(m, dict):
        v.fail("map", f"must be a JSON object with 'rows' or 'file', got {type(m).__name__}")
    if "rows" in m and "file" in m:
        v.fail("map", "give either 'rows' or 'file', not both")
    if "rows" in m:
        v.table(m, "map", ("rows", "resolution"), ())
        res = v.number(m["resolution"], "map.resolution", positive=True)
        rows = m["rows"]
        if isinstance(rows, list) and all(isinstance(r, str) for r in rows):
            rows = [r.translate(_ROW_ALIASES) for r in rows]
        try:
            return Grid.from_rows(rows, res, field_name="map.rows")
        except JaxnavError as e:
            v.fail("map.rows", e.problem)
    if "file" in m:
        v.table(m, "map", ("file",), ("resolution",))
        res = None
        if "resolution" in m:
            res = v.number(m["resolution"], "map.resolution", positive=True)
        name = m["file"]
        if not isinstance(name, str) or not name:
            v.fail("map.file", f"must be a path string, got {name!r}")
        path = Path(name)
        if not path.is_absolute():
            path = base_dir / path
        if not path.is_file():
            v.fail("map.file", f"{path} is a folder, expected a map file" if path.is_dir()
                   else f"map file not found: {path}")
        from jaxnav.maps import load_map  # maps sits above grid; import on use
        try:
            grid = load_map(path, resolution=res)
        except JaxnavError as e:
            inner = f"{e.file}: " if e.file else ""
            v.fail("map.file", f"{inner}{e.field + ': ' if e.field else ''}{e.problem}")
        return grid
    v.fail("map", "needs 'rows' (with 'resolution') or 'file'")


def _obstacle(v: _Validator, o, path, grid: Grid) -> ObstacleSpec:
    if not isinstance(o, dict):
        v.fail(path, f"must be a JSON object, got {type(o).__name__}")
    if "kind" not in o:
        v.fail(f"{path}.kind", f"missing required key (one of {', '.join(OBSTACLE_KINDS)})")
    kind = o["kind"]
    if kind not in _OBSTACLE_KEYS:
        v.fail(f"{path}.kind", f"unknown obstacle kind {kind!r} (known: "
               f"{', '.join(OBSTACLE_KINDS)})")
    required, optional = _OBSTACLE_KEYS[kind]
    v.table(o, path, required, optional)
    radius = v.number(o["radius"], f"{path}.radius", positive=True)
    appear_at = v.number(o.get("appear_at", 0.0), f"{path}.appear_at", nonnegative=True)
    if kind == "route":
        return _route(v, o, path, grid, radius, appear_at)
    position = v.vec2(o["position"], f"{path}.position")
    velocity = (0.0, 0.0)
    amplitude, period = 0.0, 1.0
    if kind in ("linear", "sinusoidal"):
        velocity = v.vec2(o["velocity"], f"{path}.velocity")
    if kind == "sinusoidal":
        amplitude = v.number(o["amplitude"], f"{path}.amplitude")
        period = v.number(o["period"], f"{path}.period", positive=True)
        if math.hypot(*velocity) == 0:
            v.fail(f"{path}.velocity", "a sinusoidal obstacle needs a non-zero velocity (it "
                   "fixes the weaving direction n = (-v_y, v_x)/|v|)")
    return ObstacleSpec(kind=kind, position=position, velocity=velocity, radius=radius,
                        amplitude=amplitude, period=period, appear_at=appear_at)


def _route(v: _Validator, o, path, grid: Grid, radius: float, appear_at: float) -> ObstacleSpec:
    wps = o["waypoints"]
    if not isinstance(wps, list) or not wps:
        v.fail(f"{path}.waypoints", f"must be a non-empty list of [x, y], got {wps!r}")
    waypoints = tuple(v.vec2(p, f"{path}.waypoints[{i}]") for i, p in enumerate(wps))
    speed = v.number(o["speed"], f"{path}.speed", nonnegative=True)
    at_end = o.get("at_end", "stay")
    if at_end not in AT_END:
        v.fail(f"{path}.at_end", f"must be one of {', '.join(AT_END)}, got {at_end!r}")
    reactive = o.get("reactive", False)
    if not isinstance(reactive, bool):
        v.fail(f"{path}.reactive", f"must be true or false, got {reactive!r}")
    yield_gap = v.number(o.get("yield_gap", DEFAULT_YIELD_GAP), f"{path}.yield_gap",
                         nonnegative=True)
    check_route_clear(v, grid, waypoints, radius, path)
    return ObstacleSpec(kind="route", position=waypoints[0], radius=radius, appear_at=appear_at,
                        waypoints=waypoints, speed=speed, at_end=at_end, reactive=reactive,
                        yield_gap=yield_gap)


def route_overlap(grid: Grid, waypoints, radius: float) -> tuple[int, float] | None:
    """The first segment (index, and the distance in m from it to the nearest blocked square or
    the outside of the map) along which a disc of ``radius`` (m) overlaps the static map, or
    None when the whole route is clear. A one-waypoint route is its point."""
    from jaxnav.geometry import segment_distance_to_squares
    wp = [tuple(map(float, p)) for p in waypoints]
    pairs = list(zip(wp[:-1], wp[1:])) if len(wp) > 1 else [(wp[0], wp[0])]
    for j, (a, b) in enumerate(pairs):
        d = segment_distance_to_squares(grid, a, b, radius)
        if d < radius:
            return j, float(d)
    return None


def check_route_clear(v: _Validator, grid: Grid, waypoints, radius: float, path: str):
    hit = route_overlap(grid, waypoints, radius)
    if hit is not None:
        j, d = hit
        a = waypoints[j]
        b = waypoints[min(j + 1, len(waypoints) - 1)]
        v.fail(f"{path}.waypoints", f"segment {j} ({a[0]:g}, {a[1]:g}) -> ({b[0]:g}, {b[1]:g}): "
               f"the disc (radius {radius:g} m) overlaps a blocked cell or the map's edge "
               f"(the nearest is {d:.3f} m from the segment)")


def static_clearance(grid: Grid, xy) -> float:
    """Exact distance (m) from a point to the nearest blocked cell square or the outside of the
    map; 0 when the point is in a blocked cell or outside. Host side, float64."""
    from jaxnav.sim.clearance import static_distance_numpy
    return static_distance_numpy(grid.occupancy, grid.resolution, xy)


def _check_start(v: _Validator, grid: Grid, start, radius):
    x, y, _ = start
    w, h = grid.size_m
    if not (0 <= x < w and 0 <= y < h):
        v.fail("start", f"({x:g}, {y:g}) lies outside the {w:g} x {h:g} m map")
    c = static_clearance(grid, (x, y))
    if c < radius:
        cell = tuple(int(i) for i in grid.world_to_cell((x, y)))
        where = (f"cell {cell} is blocked" if c == 0 else
                 f"the nearest blocked square is {c:.3f} m away")
        v.fail("start", f"the robot disc (radius {radius:g} m) at ({x:g}, {y:g}) overlaps a "
               f"wall: {where}")


def _check_goal(v: _Validator, grid: Grid, goal):
    x, y = goal
    w, h = grid.size_m
    if not (0 <= x < w and 0 <= y < h):
        v.fail("goal", f"({x:g}, {y:g}) lies outside the {w:g} x {h:g} m map")
    cell = grid.world_to_cell((x, y))
    if not bool(grid.is_free(cell)):
        v.fail("goal", f"({x:g}, {y:g}) lies in blocked cell {tuple(int(i) for i in cell)}")


# ------------------------------------------------------------------------------------ saving
def scenario_to_dict(scn: Scenario, *, map_file: str | None = None) -> dict:
    """The ``jaxnav-scenario/1`` object for a scenario.

    Args:
        map_file: if given, the map is referenced as ``{"file": map_file, "resolution": r}``
            (the caller writes that file); otherwise it is inlined as rows.
    """
    if map_file is None:
        m = {"rows": scn.grid.to_rows(), "resolution": scn.grid.resolution}
    else:
        m = {"file": os.fspath(map_file), "resolution": scn.grid.resolution}
    d = {
        "format": FORMAT,
        "map": m,
        "start": {"x": scn.start[0], "y": scn.start[1], "theta": scn.start[2]},
        "goal": {"x": scn.goal[0], "y": scn.goal[1]},
        "obstacles": [_obstacle_to_dict(o) for o in scn.obstacles],
        "time_limit": scn.time_limit,
    }
    if scn.robot:
        d["robot"] = dict(scn.robot)
    if scn.goal_tolerance is not None:
        d["goal_tolerance"] = scn.goal_tolerance
    if scn.name is not None:
        d["name"] = scn.name
    return d


def _obstacle_to_dict(o: ObstacleSpec) -> dict:
    if o.kind == "route":
        d = {"kind": "route", "waypoints": [list(p) for p in o.waypoints], "speed": o.speed,
             "radius": o.radius, "appear_at": o.appear_at, "at_end": o.at_end,
             "reactive": o.reactive}
        if o.reactive:
            d["yield_gap"] = o.yield_gap
        return d
    d = {"kind": o.kind, "position": list(o.position)}
    if o.kind in ("linear", "sinusoidal"):
        d["velocity"] = list(o.velocity)
    if o.kind == "sinusoidal":
        d["amplitude"] = o.amplitude
        d["period"] = o.period
    d["radius"] = o.radius
    if o.appear_at:
        d["appear_at"] = o.appear_at
    return d


def save_scenario(scn: Scenario, path: str | os.PathLike, *, map_as: str = "rows") -> Path:
    """Write a scenario as ``jaxnav-scenario/1`` JSON.

    Args:
        map_as: ``"rows"`` inlines the map; ``"file"`` writes ``<stem>.map`` (MovingAI) beside
            the JSON and references it by its relative name (the map's resolution goes in the
            JSON, since ``.map`` files have none).
    Returns:
        the JSON path.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if map_as == "rows":
        d = scenario_to_dict(scn)
    elif map_as == "file":
        from jaxnav.maps import save_map
        map_path = path.with_suffix(".map")
        save_map(scn.grid, map_path)
        d = scenario_to_dict(scn, map_file=map_path.name)
    else:
        raise ValueError(f"map_as must be 'rows' or 'file', got {map_as!r}")
    path.write_text(json.dumps(d, indent=1) + "\n")
    return path


def scenarios_from(items: Sequence[Scenario | str | os.PathLike]) -> list[Scenario]:
    """Scenario objects from a mix of Scenario objects and paths (loaded and validated)."""
    out = []
    for s in items:
        out.append(s if isinstance(s, Scenario) else load_scenario(s))
    return out
