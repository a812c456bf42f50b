"""An outside check of episode results: recompute what a result claims from its printed trajectory.

The result format promises that an outside checker can recompute clearance, goal distance,
kinematics and the reactive agents' motion from an episode result. This module is that checker.
It is
deliberately independent of the simulator: it reads the scenario file and the result JSON itself
and uses only NumPy and the formulas of the formats (map characters, obstacle motion laws, the
route agents' yield rule, the unicycle), never ``jaxnav.sim`` or ``jaxnav.dwa``, so that a bug
there cannot hide here.

For every result it checks

- **start**: the trajectory starts at t = 0 at the scenario's start pose;
- **kinematics**: ``|v| <= v_max``, ``v >= v_min``, ``|omega| <= omega_max``, ``|dv| <= a_max dt``,
  ``|d omega| <= alpha_max dt`` between rows, and each pose is the exact unicycle arc from the
  previous one under the control printed on its row (row ``k+1`` holds the control applied over
  ``[t_k, t_{k+1}]``);
- **obstacles**: linear, sinusoidal and static ones follow their motion laws; route agents are
  replayed from the printed robot centres by the format's rule (arc length ``speed (t -
  appear_at - held)``, a reactive one holding while the robot is close ahead of it). The result's
  ``obstacles`` (per row, per obstacle ``[x, y]`` or null while absent) must match within
  ``Tolerances.obstacle``; a borderline decision (within the margins of :class:`Tolerances`)
  may go either way, and the replay follows the printed rows from there
  (:func:`_replay_route`);
- **clearance**: the gap between the robot disc and the nearest blocked cell square (outside the
  map counts as blocked) at every row and at ``substeps`` points between rows along the arc, and
  to every obstacle disc present at the rows and over every step exactly (the robot's arc and the
  obstacles' motion cut into chord pieces, with a bound on how far the curves stray from them
  that is never optimistic: :func:`_swept_gaps`). The reported ``min_clearance`` must lie between
  that least clearance (less what a one-chord-per-step bound may lose and
  ``Tolerances.clearance``) and the minimum at the rows (plus ``Tolerances.clearance``);
- **outcome**: a ``success`` ends within ``goal_tolerance`` of the goal, within the time limit,
  with no overlap (the map: beyond ``Tolerances.clearance``; an obstacle, between rows too:
  beyond ``Tolerances.overlap``); a reported ``collision`` does show overlap;
  ``collision_at_fault`` is false without one, and with one true for a wall contact or when the
  robot moved faster than :data:`AT_FAULT_SPEED` at the start of the last step;
  ``travel_time`` and ``path_length`` match the trajectory.

A result without ``obstacles`` or ``collision_at_fault`` (an older one) is checked without them:
:attr:`EpisodeCheck.not_checked` names them (``summary()["not_checked"]`` counts them).

    from jaxnav.verify import verify_results
    report = verify_results("results.jsonl", glob.glob("scenarios/*.json"))
    assert report.ok, report.problems

    jaxnav verify results.jsonl scenarios/*.json  # exit 1 when a claim does not hold

Malformed input is a :class:`~jaxnav.errors.JaxnavError` naming the file, the line and the field
(the command line: exit 2), never a verdict: a results line that is not an object, lacks
``success``, ``collision`` or ``trajectory``, has a trajectory that is not a list of rows of 6
finite numbers (t, x, y, theta, v, omega), or a ``goal_tolerance``, ``travel_time``,
``path_length`` or ``min_clearance`` that is not a finite number (``min_clearance`` may be
``null``: not reported, not checked), a ``collision_at_fault`` that is not true or false, an
``obstacles`` that is not a list of lists of finite ``[x, y]`` or null; a scenario the checker
cannot read or whose numbers are not finite; ``substeps`` outside ``0..MAX_SUBSTEPS``. Every
check is written so that a NaN fails it.
"""

from __future__ import annotations

import bisect
import json
import math
import numbers
import os
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from jaxnav.errors import JaxnavError

#: MovingAI map characters a robot may stand on (everything else is blocked).
PASSABLE = frozenset(".GS")
#: Robot defaults when the scenario has no ``robot`` block (the paper's limits).
ROBOT_DEFAULTS = dict(radius=0.3, v_max=1.0, v_min=0.0, omega_max=math.radians(20.0), a_max=0.2,
                      alpha_max=math.radians(50.0))
#: The most points ``substeps`` may check between two trajectory rows (0: the rows only).
MAX_SUBSTEPS = 1000
#: Columns of a trajectory row as ``jaxnav simulate --json`` prints it.
TRAJECTORY_COLUMNS = ("t", "x", "y", "theta", "v", "omega")


@dataclass(frozen=True)
class Tolerances:
    """How far a recomputed value may differ from the claim (float32 simulation)."""

    kinematics: float = 1e-4  # m/s, rad/s: limits and per-step changes
    pose: float = 1e-3  # m, rad: one step's arc against the next printed pose
    clearance: float = 2e-3  # m: reported minimum vs recomputed; map overlap; a contact
    goal: float = 1e-3  # m: final goal distance beyond the tolerance
    time: float = 1e-3  # s: also the margin of an obstacle's appearance (t vs appear_at)
    obstacle: float = 1e-3  # m: a printed obstacle centre; the margin of a route agent's
    #                         decisions (distance vs reach, ahead vs 0, arc length vs its end)
    overlap: float = 1e-4  # m: the overlap with an obstacle (between rows too) a success may show


@dataclass
class EpisodeCheck:
    """The verdict on one episode result."""

    scenario: str
    success: bool  # what the result claims
    collision: bool
    min_clearance_rows: float  # m, recomputed at the printed rows
    min_clearance_between: float  # m, recomputed including the points between rows
    final_goal_distance: float  # m
    problems: list[str] = field(default_factory=list)
    not_checked: list[str] = field(default_factory=list)  # result fields absent (older results)

    @property
    def ok(self) -> bool:
        return not self.problems


@dataclass
class VerifyReport:
    """All verdicts of a results file."""

    episodes: list[EpisodeCheck]

    @property
    def ok(self) -> bool:
        return all(e.ok for e in self.episodes)

    @property
    def problems(self) -> list[str]:
        return [f"{e.scenario}: {p}" for e in self.episodes for p in e.problems]

    def summary(self) -> dict:
        n = len(self.episodes)
        return {"episodes": n, "ok": sum(e.ok for e in self.episodes),
                "successes": sum(e.success for e in self.episodes),
                "successes_verified": sum(e.success and e.ok for e in self.episodes),
                "not_checked": dict(Counter(f for e in self.episodes for f in e.not_checked)),
                "problems": self.problems}


# ------------------------------------------------------------------------------ scenario
@dataclass(frozen=True)
class _World:
    blocked: np.ndarray  # shape=(H, W) bool, [y, x]
    res: float  # m per cell
    start: np.ndarray  # (3,) x m, y m, theta rad
    goal: np.ndarray  # (2,) m
    obstacles: list  # checked dicts (see _obstacle): numbers as floats/arrays
    time_limit: float  # s
    robot: dict  # ROBOT_DEFAULTS with the scenario's overrides
    goal_tolerance: float | None


def _read_map_rows(path: Path) -> list[str]:
    try:
        lines = path.read_text().splitlines()
    except (OSError, UnicodeDecodeError) as e:
        raise JaxnavError(f"cannot read the map: {getattr(e, 'strerror', None) or e}",
                          file=str(path)) from None
    try:
        i = next(k for k, line in enumerate(lines) if line.strip() == "map")
    except StopIteration:
        raise JaxnavError("no 'map' line (not a MovingAI .map file)", file=str(path),
                          field="map") from None
    return [line for line in lines[i + 1:] if line.strip()]


class _Bad(ValueError):
    """A malformed value: ``field`` (a path into the JSON) and ``problem``; turned into a
    :class:`JaxnavError` with the file (and line) by the caller."""

    def __init__(self, field: str, problem: str):
        self.field, self.problem = field, problem
        super().__init__(f"{field}: {problem}")


def _number(x, field: str, *, positive: bool = False, nonnegative: bool = False) -> float:
    """``x`` as a finite float, else :class:`_Bad` (a JSON number only: not a bool, a string or
    null)."""
    if isinstance(x, bool) or not isinstance(x, numbers.Real):
        raise _Bad(field, f"expected a number, got {_show(x)}")
    try:
        f = float(x)
    except (OverflowError, ValueError):
        raise _Bad(field, "not a finite number") from None
    if not math.isfinite(f):
        raise _Bad(field, "not a finite number")
    if positive and not f > 0:
        raise _Bad(field, f"must be > 0, got {f}")
    if nonnegative and not f >= 0:
        raise _Bad(field, f"must be >= 0, got {f}")
    return f


def _show(x) -> str:
    """A short description of a JSON value for an error message."""
    if isinstance(x, (str, bool, type(None))):
        text = json.dumps(x)
        return text if len(text) <= 40 else text[:37] + "..."
    return {dict: "an object", list: "a list"}.get(type(x), type(x).__name__)


def _point(x, field: str) -> np.ndarray:
    if not isinstance(x, (list, tuple)) or len(x) != 2:
        raise _Bad(field, f"expected [x, y], got {_show(x)}")
    return np.array([_number(c, f"{field}[{i}]") for i, c in enumerate(x)])


#: Obstacle kinds of the scenario format and what a route agent does at its last waypoint.
OBSTACLE_KINDS = ("linear", "sinusoidal", "static", "route")
AT_END = ("stay", "vanish")
#: m: a reactive route agent's ``yield_gap`` when the scenario gives none.
DEFAULT_YIELD_GAP = 1.0


class _Route:
    """A route polyline (float64): arc length at each waypoint, the point at an arc length and
    the unit direction of the segment there (scalar methods for the row-by-row replay, an array
    one for the points between rows)."""

    def __init__(self, waypoints: np.ndarray):
        self.waypoints = waypoints  # (W >= 1, 2) m
        seg = np.diff(waypoints, axis=0)
        self.seg_len = np.hypot(seg[:, 0], seg[:, 1])  # (W-1,)
        self.cum = np.concatenate([[0.0], np.cumsum(self.seg_len)])  # (W,)
        self.length = float(self.cum[-1])
        self.n_seg = len(seg)
        # A zero-length segment has no direction of its own: it takes the next segment that has
        # a length (at the route's end, the last one before it; none at all: zero).
        good = np.flatnonzero(self.seg_len > 0)
        self.dirs = np.zeros((self.n_seg, 2))
        for j in range(self.n_seg):
            later, earlier = good[good >= j], good[good < j]
            g = later[0] if len(later) else (earlier[-1] if len(earlier) else None)
            if g is not None:
                self.dirs[j] = seg[g] / self.seg_len[g]
        # Plain floats for the row-by-row replay (NumPy scalars are slow one at a time).
        self._cum, self._len = self.cum.tolist(), self.seg_len.tolist()
        self._pts, self._dirs = waypoints.tolist(), self.dirs.tolist()

    def segment(self, s: float) -> int:
        """The largest ``i`` with ``cum[i] <= s`` (at a waypoint: the next segment), capped at
        the last segment; ``s`` is clipped to the route."""
        s = min(max(s, 0.0), self.length)
        return min(max(bisect.bisect_right(self._cum, s) - 1, 0), max(self.n_seg - 1, 0))

    def point(self, s: float) -> tuple[float, float]:
        if self.n_seg == 0:
            return self._pts[0][0], self._pts[0][1]
        s = min(max(s, 0.0), self.length)
        j = self.segment(s)
        n = self._len[j]
        f = (s - self._cum[j]) / n if n > 0 else 0.0
        (ax, ay), (bx, by) = self._pts[j], self._pts[j + 1]
        return ax + f * (bx - ax), ay + f * (by - ay)

    def direction(self, s: float) -> tuple[float, float]:
        if self.n_seg == 0:
            return 0.0, 0.0
        ux, uy = self._dirs[self.segment(s)]
        return ux, uy

    def points(self, s: np.ndarray) -> np.ndarray:
        """(len(s), 2) m: the points at arc lengths ``s`` (clipped to the route)."""
        if self.n_seg == 0:
            return np.broadcast_to(self.waypoints[0], (len(s), 2)).copy()
        s = np.clip(s, 0.0, self.length)
        j = np.clip(np.searchsorted(self.cum, s, side="right") - 1, 0, self.n_seg - 1)
        n = self.seg_len[j]
        f = np.where(n > 0, (s - self.cum[j]) / np.where(n > 0, n, 1.0), 0.0)
        a, b = self.waypoints[j], self.waypoints[j + 1]
        return a + f[:, None] * (b - a)


def _obstacle(o, field: str) -> dict:
    """A checked copy of an obstacle: a known kind, finite numbers."""
    if not isinstance(o, dict):
        raise _Bad(field, f"expected an object, got {_show(o)}")
    kind = o.get("kind")
    if kind not in OBSTACLE_KINDS:
        raise _Bad(f"{field}.kind", f"expected {', '.join(OBSTACLE_KINDS[:-1])} or "
                   f"{OBSTACLE_KINDS[-1]}, got {_show(kind)}")
    out = {"kind": kind, "radius": _number(o.get("radius"), f"{field}.radius", nonnegative=True),
           "appear_at": _number(o.get("appear_at", 0.0), f"{field}.appear_at")}
    if kind == "route":
        wps = o.get("waypoints")
        if not isinstance(wps, (list, tuple)) or not wps:
            raise _Bad(f"{field}.waypoints", f"expected a non-empty list of [x, y], got "
                       f"{_show(wps)}")
        route = _Route(np.array([_point(p, f"{field}.waypoints[{i}]")
                                 for i, p in enumerate(wps)]))
        at_end = o.get("at_end", "stay")
        if at_end not in AT_END:
            raise _Bad(f"{field}.at_end", f"expected stay or vanish, got {_show(at_end)}")
        reactive = o.get("reactive", False)
        if not isinstance(reactive, bool):
            raise _Bad(f"{field}.reactive", f"expected true or false, got {_show(reactive)}")
        out.update(route=route, position=route.waypoints[0], velocity=np.zeros(2),
                   speed=_number(o.get("speed"), f"{field}.speed", nonnegative=True),
                   vanish=at_end == "vanish", reactive=reactive,
                   yield_gap=_number(o.get("yield_gap", DEFAULT_YIELD_GAP), f"{field}.yield_gap",
                                     nonnegative=True))
        return out
    out["position"] = _point(o.get("position"), f"{field}.position")
    out["velocity"] = (np.zeros(2) if kind == "static"
                       else _point(o.get("velocity"), f"{field}.velocity"))
    if kind == "sinusoidal":
        out["amplitude"] = _number(o.get("amplitude"), f"{field}.amplitude")
        out["period"] = _number(o.get("period"), f"{field}.period", positive=True)
        if not np.hypot(*out["velocity"]) > 0:
            raise _Bad(f"{field}.velocity", "a sinusoidal obstacle needs a non-zero velocity")
    return out


def _load_world(path: Path, doc: dict | None = None) -> _World:
    """The scenario file at ``path`` as the checker needs it (``doc``: its JSON, already read)."""
    if doc is None:
        try:
            doc = json.loads(path.read_text())
        except (OSError, ValueError) as e:
            raise JaxnavError(f"cannot read the scenario: {e}", file=str(path)) from None
    d = doc
    try:
        m = d["map"]
        if "rows" in m:
            rows = list(m["rows"])
        else:
            mp = Path(m["file"])
            rows = _read_map_rows(mp if mp.is_absolute() else path.parent / mp)
        blocked = np.array([[c not in PASSABLE for c in row] for row in rows], bool)
        if blocked.ndim != 2 or blocked.size == 0:
            raise _Bad("map.rows", "expected non-empty rows of equal length")
        robot = {**ROBOT_DEFAULTS, **d.get("robot", {})}
        robot = {k: _number(robot[k], f"robot.{k}") for k in ROBOT_DEFAULTS}
        s, g = d["start"], d["goal"]
        tolerance = d.get("goal_tolerance")
        return _World(blocked=blocked,
                      res=_number(m["resolution"], "map.resolution", positive=True),
                      start=np.array([_number(s["x"], "start.x"), _number(s["y"], "start.y"),
                                      _number(s.get("theta", 0.0), "start.theta")]),
                      goal=np.array([_number(g["x"], "goal.x"), _number(g["y"], "goal.y")]),
                      obstacles=[_obstacle(o, f"obstacles[{i}]")
                                 for i, o in enumerate(d["obstacles"])],
                      time_limit=_number(d["time_limit"], "time_limit"), robot=robot,
                      goal_tolerance=None if tolerance is None
                      else _number(tolerance, "goal_tolerance", positive=True))
    except _Bad as e:
        raise JaxnavError(e.problem, file=str(path), field=e.field) from None
    except (KeyError, TypeError, ValueError, OSError) as e:
        raise JaxnavError(f"not a jaxnav-scenario/1 file the checker can read ({e!r})",
                          file=str(path)) from None


def _obstacle_centres(o: dict, t: np.ndarray) -> np.ndarray:
    """(len(t), 2) m: the format's motion laws (linear, sinusoidal, static; route agents are
    replayed by :func:`_replay_route`)."""
    p0, v, kind = o["position"], o["velocity"], o["kind"]
    if kind == "static":
        return np.broadcast_to(p0, (len(t), 2)).copy()
    p = p0[None, :] + v[None, :] * t[:, None]
    if kind == "sinusoidal":
        n = np.array([-v[1], v[0]]) / np.hypot(*v)
        p = p + (o["amplitude"] * np.sin(2 * np.pi * t / o["period"]))[:, None] * n[None, :]
    return p


def _static_gap(world: _World, xy: np.ndarray, window_m: float = 2.5) -> np.ndarray:
    """(N,) m: distance from each point to the nearest blocked square or the map's outside,
    exact: brute force over the squares of a ``window_m`` window around each point (when none
    is blocked there, ``window_m`` is reported: a lower bound far beyond any threshold used)."""
    h, w = world.blocked.shape
    res = world.res
    x, y = xy[:, 0], xy[:, 1]
    edge = np.minimum(np.minimum(x, y), np.minimum(w * res - x, h * res - y))
    k = int(math.ceil(window_m / res)) + 1
    off = np.arange(-k, k + 1)
    out = np.minimum(edge, window_m)
    for lo in range(0, len(xy), 512):  # (512, (2k+1)^2) per chunk
        sl = slice(lo, lo + 512)
        cx = np.floor(x[sl] / res).astype(np.int64)[:, None, None] + off[None, None, :]
        cy = np.floor(y[sl] / res).astype(np.int64)[:, None, None] + off[None, :, None]
        inside = (cx >= 0) & (cx < w) & (cy >= 0) & (cy < h)
        blk = inside & world.blocked[np.clip(cy, 0, h - 1), np.clip(cx, 0, w - 1)]
        px = x[sl][:, None, None]
        py = y[sl][:, None, None]
        dx = np.maximum(np.maximum(cx * res - px, px - (cx + 1) * res), 0.0)
        dy = np.maximum(np.maximum(cy * res - py, py - (cy + 1) * res), 0.0)
        d = np.where(blk, np.hypot(dx, dy), np.inf).reshape(len(cx), -1).min(axis=1)
        out[sl] = np.minimum(out[sl], d)
    return out


def _arc(pose: np.ndarray, v: np.ndarray, w: np.ndarray, dt: np.ndarray) -> np.ndarray:
    """Exact unicycle arc: poses (N, 3) after ``dt`` under constant (v, w); arrays (N,)."""
    phi = w * dt
    chord = v * dt * np.sinc(phi / (2 * np.pi))  # np.sinc(x) = sin(pi x) / (pi x)
    mid = pose[:, 2] + 0.5 * phi
    return np.stack([pose[:, 0] + chord * np.cos(mid), pose[:, 1] + chord * np.sin(mid),
                     pose[:, 2] + phi], axis=1)


def _wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


# ------------------------------------------------------------------------------ obstacles
@dataclass
class _Placed:
    """One obstacle as the checker places it at the trajectory rows."""

    pos: np.ndarray  # (N, 2) m, centre (where it would be while absent too)
    present: np.ndarray  # (N,) bool
    off: list  # (row, what): rows where the printed centre or presence disagrees
    arc: np.ndarray | None = None  # (N,) m, route agents: speed (t - appear_at - held), unclipped
    hold: np.ndarray | None = None  # (N,) bool, route agents: holds over the step from the row


def _at(x, y) -> str:
    return f"({x:.3f}, {y:.3f})"


def _place_by_law(o: dict, t: np.ndarray, printed: np.ndarray | None, tol) -> _Placed:
    """A linear, sinusoidal or static obstacle at the rows, and the rows where ``printed``
    ((N, 2), NaN while absent) disagrees with its motion law."""
    pos = _obstacle_centres(o, t)
    a = o["appear_at"]
    may, must = t >= a - tol.time, t >= a + tol.time  # present: either, within the time margin
    if printed is None:
        return _Placed(pos, may, [])
    shown = ~np.isnan(printed[:, 0])
    fine = np.where(shown, may, ~must)
    present = np.where(fine, shown, may)
    off = [(k, f"null at row {k} (t = {t[k]:.3f} s) but present from appear_at {a:g} s on, at "
               f"{_at(*pos[k])}" if not shown[k] else
            f"printed at {_at(*printed[k])} at row {k} (t = {t[k]:.3f} s), before its appear_at "
            f"{a:g} s") for k in np.flatnonzero(~fine)]
    d = np.hypot(*(printed - pos).T)
    off += [(k, f"printed at {_at(*printed[k])} at row {k} (t = {t[k]:.3f} s) but its motion law "
                f"puts it at {_at(*pos[k])} (off by {d[k]:.4f} m)")
            for k in np.flatnonzero(shown & present & ~(d <= tol.obstacle))]
    return _Placed(pos, present, sorted(off))


def _replay_route(o: dict, t: np.ndarray, xy: np.ndarray, robot_radius: float, step: float,
                  printed: np.ndarray | None, tol) -> _Placed:
    """A route agent at the rows, replayed by the format's rule from the printed robot centres
    ``xy`` (N, 2), ``step`` s per row; with ``printed`` ((N, 2), NaN while absent) the rows
    where it disagrees.

    At row k the agent is ``s_k = speed (t_k - appear_at - held_k)`` along its polyline
    (``held_k``: ``step`` times the earlier rows at which it was present and held); present iff
    ``t_k >= appear_at`` and not (``vanish`` and ``s_k >= L``). A reactive one holds over the step
    from a row where it is present iff the robot is within ``radius + robot radius +
    yield_gap`` and ahead of it along its segment. A decision within the margins of
    :class:`Tolerances` (``time`` for t_k vs appear_at, ``obstacle`` for s_k vs L, the distance
    vs the reach, the robot's offset along the segment vs 0, and a waypoint within that margin
    making either segment's direction count) may go either way in float32: the replay then
    takes the one the printed rows show (the presence printed at that row; for a hold, the one
    that puts the agent nearer its printed centre at the next row) and goes on from there, so
    one borderline decision does not make every later row disagree. Without ``printed`` it
    takes the float64 decision."""
    route, a, speed, length = o["route"], o["appear_at"], o["speed"], o["route"].length
    vanish, eps = o["vanish"], tol.obstacle
    reach = o["radius"] + robot_radius + o["yield_gap"]
    n = len(t)
    # Plain floats and lists: the replay goes row by row (NumPy scalars are slow one at a time).
    times, robot = t.tolist(), xy.tolist()
    shown_at = None if printed is None else [None if math.isnan(px) else (px, py)
                                             for px, py in printed.tolist()]
    arc, pos, present, hold = [], [], [], []
    off = []
    held = 0  # rows held so far

    def arc_at(k: int, held_rows: int) -> float:
        return speed * (times[k] - a - held_rows * step)

    def presence(k: int, s: float) -> tuple[bool, bool, bool]:
        """(may be present, must be present, present by the exact rule) at row k, arc s."""
        tk = times[k]
        return (tk >= a - tol.time and not (vanish and s >= length + eps),
                tk >= a + tol.time and not (vanish and s >= length - eps),
                tk >= a and not (vanish and s >= length))

    def misfit(k: int, s: float) -> float:
        """m between row k's printed centre and the agent at arc length s (0: printed null
        where it may be absent; inf: printed where it cannot be, or null where it must be)."""
        may, must, _ = presence(k, s)
        if shown_at[k] is None:
            return math.inf if must else 0.0
        if not may:
            return math.inf
        x, y = route.point(s)
        return math.hypot(shown_at[k][0] - x, shown_at[k][1] - y)

    for k in range(n):
        s = arc_at(k, held)
        x, y = route.point(s)
        arc.append(s)
        pos.append((x, y))
        may, must, here = presence(k, s)
        if shown_at is not None:
            shown = shown_at[k]
            if shown is not None and may or shown is None and not must:
                here = shown is not None
            elif shown is not None:
                why = "before its appear_at" if times[k] < a else "after it left at its end"
                off.append((k, f"printed at {_at(*shown)} at row {k} (t = {times[k]:.3f} s), "
                               f"{why} (s = {s:.3f} of {length:.3f} m)"))
            else:
                off.append((k, f"null at row {k} (t = {times[k]:.3f} s) but present, at "
                               f"{_at(x, y)}"))
            if shown is not None and here:
                d = math.hypot(shown[0] - x, shown[1] - y)
                if not d <= eps:
                    before = ""
                    if k > 0 and present[k - 1]:
                        before = (f"; over the step from row {k - 1} it "
                                  f"{'holds' if hold[k - 1] else 'advances'}")
                    off.append((k, f"printed at {_at(*shown)} at row {k} (t = {times[k]:.3f} "
                                   f"s) but the replay has it at {_at(x, y)} (off by {d:.4f} "
                                   f"m{before})"))
        present.append(here)
        hold.append(False)
        if k == n - 1 or not here or not o["reactive"]:
            continue
        rx, ry = robot[k][0] - x, robot[k][1] - y
        dist = math.hypot(rx, ry)
        if not dist < reach + eps:  # too far to hold whichever segment it is on
            continue
        ux, uy = route.direction(s)
        h = dist < reach and rx * ux + ry * uy > 0
        dots = [rx * ux + ry * uy for ux, uy in {route.direction(s + e) for e in (-eps, 0.0, eps)}]
        sure = dist < reach - eps and min(dots) > eps
        maybe = max(dots) > -eps
        if sure != maybe and shown_at is not None:  # borderline: follow the printed next row
            hold_fit = misfit(k + 1, arc_at(k + 1, held + 1))
            go_fit = misfit(k + 1, arc_at(k + 1, held))
            if hold_fit != go_fit:
                h = hold_fit < go_fit
        hold[k] = h
        held += h
    return _Placed(np.array(pos).reshape(n, 2), np.array(present, bool), off, np.array(arc),
                   np.array(hold, bool))


def _place_obstacles(world: _World, tr: np.ndarray, printed: np.ndarray | None,
                     tol) -> list[_Placed]:
    """Every obstacle at the rows of trajectory ``tr`` (``printed``: (N, K, 2) or None)."""
    t, xy = tr[:, 0], tr[:, 1:3]
    step = float((t[-1] - t[0]) / (len(t) - 1)) if len(t) > 1 else 0.0  # t_k = k dt
    out = []
    for i, o in enumerate(world.obstacles):
        mine = None if printed is None else printed[:, i]
        if o["kind"] == "route":
            out.append(_replay_route(o, t, xy, world.robot["radius"], step, mine, tol))
        else:
            out.append(_place_by_law(o, t, mine, tol))
    return out


def _swept_gaps(world: _World, t: np.ndarray, pose: np.ndarray, v: np.ndarray, w: np.ndarray,
                dt: np.ndarray, placed: list[_Placed], tol) -> tuple[np.ndarray, np.ndarray]:
    """The least gap (m) between the robot disc and each obstacle disc over each step
    ``[t_k, t_{k+1}]``, ``(N-1, K)`` (inf where absent all step), and how much lower a
    simulator's one-chord-per-step bound of it may be, ``(N-1, K)``.

    The robot moves along the unicycle arc under the control of row k+1 (with the drift to the
    printed row k+1 spread linearly over the step, so the pieces end at the rows); obstacles
    along their motion law; a route agent at its speed along the polyline from its arc length
    at row k (standing still when held), present from ``appear_at`` on and, with ``vanish``,
    until it reaches its end. Each step is cut at the times a route agent passes a waypoint
    or an obstacle appears, and into ``m`` equal pieces more; on each piece both move on a
    chord, whose closest approach is exact, and the curves stray from their chords by at most
    ``(|v omega| + |A| (2 pi / T)^2) h^2 / 8`` over a piece of ``h`` s (the bounds of their
    accelerations), which is subtracted: never optimistic, and ``m`` (at most 64) is chosen to
    keep it under a tenth of ``Tolerances.overlap``. One chord per step bounds the same minimum with
    twice the whole step's deviation lower at most (the second array)."""
    n, k_obs = len(t), len(world.obstacles)
    tight = np.full((n - 1, k_obs), np.inf)
    slack = np.zeros((n - 1, k_obs))
    if n < 2 or not k_obs:
        return tight, slack
    rr = world.robot["radius"]
    curve = np.abs(v[1:] * w[1:])  # (S,) m/s^2: the robot's acceleration along its arc
    drift = pose[1:, :2] - _arc(pose[:-1], v[1:], w[1:], dt)[:, :2]
    h_max = float(np.max(dt))
    for i, (o, at) in enumerate(zip(world.obstacles, placed)):
        wave = (abs(o["amplitude"]) * (2 * np.pi / o["period"]) ** 2
                if o["kind"] == "sinusoidal" else 0.0)
        dev = float(np.max(curve) + wave) * h_max ** 2 / 8
        m = int(np.clip(np.ceil(np.sqrt(dev / (0.1 * tol.overlap))), 1, 64)) \
            if math.isfinite(dev) else 64
        cuts = [np.linspace(0.0, 1.0, m + 1)[None, :] * dt[:, None],
                np.clip(o["appear_at"] - t[:-1], 0.0, dt)[:, None]]
        route = o["kind"] == "route"
        if route:
            speed = np.where(at.hold[:-1], 0.0, o["speed"])  # (S,) m/s over each step
            if o["speed"] > 0:
                cuts.append(np.clip((o["route"].cum[None, :] - at.arc[:-1, None]) / o["speed"],
                                    0.0, dt[:, None]))
        tau = np.sort(np.concatenate(cuts, axis=1), axis=1)  # (S, P) s into each step
        s_count, p_count = tau.shape
        robot = _arc(np.repeat(pose[:-1], p_count, axis=0), np.repeat(v[1:], p_count),
                     np.repeat(w[1:], p_count), tau.reshape(-1))[:, :2].reshape(s_count, p_count, 2)
        robot = robot + (tau / dt[:, None])[..., None] * drift[:, None, :]
        mid = 0.5 * (tau[:, 1:] + tau[:, :-1])
        there = t[:-1, None] + mid >= o["appear_at"] - tol.time
        if route:
            centre = o["route"].points((at.arc[:-1, None] + speed[:, None] * tau).reshape(-1))
            if o["vanish"]:
                there &= ~(at.arc[:-1, None] + speed[:, None] * mid >= o["route"].length)
            there = np.where(at.hold[:-1, None], at.present[:-1, None], there)
        else:
            centre = _obstacle_centres(o, (t[:-1, None] + tau).reshape(-1))
        rel = robot - centre.reshape(s_count, p_count, 2)
        d0, dd = rel[:, :-1], np.diff(rel, axis=1)
        dd2 = np.sum(dd * dd, axis=-1)
        f = np.where(dd2 > 0, np.clip(-np.sum(d0 * dd, axis=-1) / np.where(dd2 > 0, dd2, 1.0),
                                      0.0, 1.0), 0.0)
        near = d0 + f[..., None] * dd
        closest = np.hypot(near[..., 0], near[..., 1])
        stray = (curve[:, None] + wave) * np.diff(tau, axis=1) ** 2 / 8
        tight[:, i] = np.min(np.where(there, closest - stray, np.inf), axis=1) - o["radius"] - rr
        slack[:, i] = 2 * (curve + wave) * dt ** 2 / 8
    return tight, slack


# ------------------------------------------------------------------------------ checking
@dataclass(frozen=True)
class _Claim:
    """One result as the checker reads it: the fields it uses, checked, numbers finite."""

    success: bool
    collision: bool
    reason: str | None
    trajectory: np.ndarray  # (N >= 1, 6): t s, x m, y m, theta rad, v m/s, omega rad/s
    min_clearance: float | None  # m; None: not reported (null), not checked
    goal_tolerance: float | None  # m; None: not in the result (the scenario's is used)
    travel_time: float | None  # s; None: not in the result
    path_length: float | None  # m; None: not in the result
    #: per row, per obstacle: (x, y) array or None while absent; None: not in the result
    obstacles: tuple | None = None
    collision_at_fault: bool | None = None  # None: not in the result


def _read_claim(result) -> _Claim:
    """The fields of ``result`` the checker uses, else :class:`_Bad` naming the first bad one."""
    if not isinstance(result, dict):
        raise _Bad("", f"expected a JSON object (one episode result), got {_show(result)}")
    flags = []
    for name in ("success", "collision"):
        if name not in result:
            raise _Bad(name, "missing")
        if not isinstance(result[name], (bool, np.bool_)):
            raise _Bad(name, f"expected true or false, got {_show(result[name])}")
        flags.append(bool(result[name]))
    reason = result.get("reason")
    if "reason" in result and not isinstance(reason, str):
        raise _Bad("reason", f"expected a string, got {_show(reason)}")
    tr = result.get("trajectory")
    if tr is None:
        raise _Bad("trajectory", "missing (the checker recomputes everything from it; `jaxnav "
                   "simulate --json` prints it)")
    if isinstance(tr, np.ndarray):
        tr = tr.tolist()
    if not isinstance(tr, (list, tuple)):
        raise _Bad("trajectory", f"expected a list of rows [{', '.join(TRAJECTORY_COLUMNS)}], "
                   f"got {_show(tr)}")
    if not tr:
        raise _Bad("trajectory", "empty: no rows to check")
    for i, row in enumerate(tr):
        if not isinstance(row, (list, tuple)) or len(row) != len(TRAJECTORY_COLUMNS):
            got = f"{len(row)} values" if isinstance(row, (list, tuple)) else _show(row)
            raise _Bad(f"trajectory[{i}]", f"expected a row of {len(TRAJECTORY_COLUMNS)} numbers "
                       f"[{', '.join(TRAJECTORY_COLUMNS)}], got {got}")
        for j, x in enumerate(row):
            _number(x, f"trajectory[{i}][{j}]")
    optional = {}
    for name in ("goal_tolerance", "travel_time", "path_length", "min_clearance"):
        if name not in result or (name == "min_clearance" and result[name] is None):
            optional[name] = None
        else:
            optional[name] = _number(result[name], name, positive=name == "goal_tolerance")
    fault = result.get("collision_at_fault")
    if "collision_at_fault" in result and not isinstance(fault, (bool, np.bool_)):
        raise _Bad("collision_at_fault", f"expected true or false, got {_show(fault)}")
    return _Claim(success=flags[0], collision=flags[1], reason=reason,
                  trajectory=np.array(tr, float), **optional,
                  obstacles=_read_obstacle_rows(result.get("obstacles")),
                  collision_at_fault=None if fault is None else bool(fault))


def _read_obstacle_rows(rows) -> tuple | None:
    """A result's ``obstacles`` (per row, per obstacle ``[x, y]`` or null) as tuples of arrays
    and None; None when it has none (null: printed without a trajectory)."""
    if rows is None:
        return None
    if isinstance(rows, np.ndarray):
        rows = rows.tolist()
    if not isinstance(rows, (list, tuple)):
        raise _Bad("obstacles", f"expected a list (one per trajectory row) of lists of [x, y] "
                   f"or null, got {_show(rows)}")
    out = []
    for i, row in enumerate(rows):
        if not isinstance(row, (list, tuple)):
            raise _Bad(f"obstacles[{i}]", f"expected a list of [x, y] or null (one per "
                       f"obstacle), got {_show(row)}")
        out.append(tuple(None if p is None else _point(p, f"obstacles[{i}][{j}]")
                         for j, p in enumerate(row)))
    return tuple(out)


def _check_substeps(substeps) -> int:
    if isinstance(substeps, bool) or not isinstance(substeps, numbers.Integral) \
            or not 0 <= substeps <= MAX_SUBSTEPS:
        raise JaxnavError(f"expected an integer from 0 (the rows only) to {MAX_SUBSTEPS}, got "
                          f"{substeps!r}", field="substeps")
    return int(substeps)


def _bad_input(e: _Bad, file, where: str | None) -> JaxnavError:
    return JaxnavError(e.problem, file=file, field=": ".join(p for p in (where, e.field) if p))


def verify_episode(scenario: str | os.PathLike, result: dict, *, substeps: int = 4,
                   tol: Tolerances = Tolerances()) -> EpisodeCheck:
    """Check one episode ``result`` (a dict as ``jaxnav simulate --json`` prints) against its
    ``scenario`` file. ``substeps``: points checked between two rows, 0 to
    :data:`MAX_SUBSTEPS` (0: rows only). A malformed ``result`` or scenario, or a bad
    ``substeps``, raises :class:`JaxnavError`."""
    substeps = _check_substeps(substeps)
    try:
        claim = _read_claim(result)
    except _Bad as e:
        raise _bad_input(e, None, None) from None
    return _check(str(scenario), _load_world(Path(scenario)), claim, substeps, tol)


def _check(scenario: str, world: _World, claim: _Claim, substeps: int,
           tol: Tolerances) -> EpisodeCheck:
    """The verdict on one checked claim. Every comparison is written as "the claim holds when
    ..." and negated, so that a NaN anywhere (an overflow of absurd but finite numbers) fails it
    rather than passing silently; NumPy's floating-point warnings say nothing more, so are off."""
    with np.errstate(all="ignore"):
        return _check_claim(scenario, world, claim, substeps, tol)


def _check_claim(scenario: str, world: _World, claim: _Claim, substeps: int,
                 tol: Tolerances) -> EpisodeCheck:
    rb = world.robot
    problems = []
    tr = claim.trajectory
    success, collision = claim.success, claim.collision
    if claim.reason == "no_path":
        if success:
            problems.append("success claimed for a no_path result (nothing was simulated)")
        return EpisodeCheck(scenario, success, collision, math.nan, math.nan, math.nan,
                            problems)
    t, pose, v, w = tr[:, 0], tr[:, 1:4], tr[:, 4], tr[:, 5]

    # Start.
    if not (abs(t[0]) <= tol.time and np.all(np.abs(pose[0, :2] - world.start[:2]) <= tol.pose)
            and abs(_wrap(pose[0, 2] - world.start[2])) <= tol.pose):
        problems.append(f"trajectory does not start at the scenario's start pose: {tr[0, :4]}")
    dt = np.diff(t)
    if not np.all(dt > 0):
        problems.append("trajectory times do not increase")
        dt = np.maximum(dt, 1e-9)

    # Kinematics.
    k = tol.kinematics
    for name, good in (("v > v_max", v <= rb["v_max"] + k), ("v < v_min", v >= rb["v_min"] - k),
                       ("|omega| > omega_max", np.abs(w) <= rb["omega_max"] + k),
                       ("|dv| > a_max dt", np.abs(np.diff(v)) <= rb["a_max"] * dt + k),
                       ("|d omega| > alpha_max dt",
                        np.abs(np.diff(w)) <= rb["alpha_max"] * dt + k)):
        if not np.all(good):
            i = int(np.argmin(good))
            problems.append(f"{name} at row {i}")
    if len(tr) > 1:
        pred = _arc(pose[:-1], v[1:], w[1:], dt)
        err = np.abs(pred - pose[1:])
        err[:, 2] = np.abs(_wrap(pred[:, 2] - pose[1:, 2]))
        if not np.all(err <= tol.pose):
            i = int(np.argmax(np.where(np.isnan(err), np.inf, err).max(axis=1)))  # the worst
            problems.append(f"pose at row {i + 1} is not the unicycle arc under its control "
                            f"(off by {np.max(err[i]):.4g})")

    # Obstacles at the rows (route agents replayed) against what the result prints.
    not_checked = []
    printed = _printed_obstacles(claim, len(tr), len(world.obstacles), problems, not_checked)
    placed = _place_obstacles(world, tr, printed, tol)
    for i, (o, at) in enumerate(zip(world.obstacles, placed)):
        if at.off:
            more = f" ({len(at.off) - 1} more rows off)" if len(at.off) > 1 else ""
            problems.append(f"obstacles[{i}] ({o['kind']}): {at.off[0][1]}{more}")

    # Clearance at the rows and between them (np.min, unlike min(), keeps a NaN): the static
    # map at the rows and at ``substeps`` points between them, the obstacles at the rows and
    # over every step exactly (the simulator reports that swept minimum for them).
    static_rows = _static_gap(world, pose[:, :2]) - rb["radius"]
    obst_rows = np.full(len(tr), np.inf)
    for o, at in zip(world.obstacles, placed):
        d = np.hypot(*(pose[:, :2] - at.pos).T) - o["radius"] - rb["radius"]
        obst_rows = np.where(at.present, np.minimum(obst_rows, d), obst_rows)
    gap_rows = np.minimum(static_rows, obst_rows)
    min_rows = float(np.min(gap_rows))
    static_between = math.inf
    if substeps > 0 and len(tr) > 1:
        fr = np.arange(1, substeps + 1) / (substeps + 1)
        block = max(1, 65536 // substeps)  # rows per batch: at most 65536 points at a time
        for lo in range(0, len(tr) - 1, block):
            hi = min(lo + block, len(tr) - 1)
            h = (fr[None, :] * dt[lo:hi, None]).reshape(-1)
            sub = _arc(np.repeat(pose[lo:hi], substeps, axis=0),
                       np.repeat(v[lo + 1:hi + 1], substeps), np.repeat(w[lo + 1:hi + 1], substeps),
                       h)
            static_between = np.minimum(static_between,
                                        np.min(_static_gap(world, sub[:, :2]) - rb["radius"]))
    swept, slack = _swept_gaps(world, t, pose, v, w, dt, placed, tol)
    swept_step = np.min(swept, axis=1, initial=np.inf)  # (N-1,) over the obstacles
    loose_step = np.min(swept - slack, axis=1, initial=np.inf)
    obst_min = float(np.min(np.append(obst_rows, swept_step)))
    min_between = float(np.min([min_rows, static_between, obst_min]))
    # What a simulator's own (never optimistic, one chord per step) bound may come to.
    low = float(np.min([np.min(static_rows), obst_min, np.min(loose_step, initial=np.inf)]))
    reported = claim.min_clearance
    if reported is not None:
        if not reported <= min_rows + tol.clearance:
            i = int(np.argmin(np.where(np.isnan(gap_rows), -np.inf, gap_rows)))
            problems.append(f"min_clearance {reported:.4f} m but the trajectory comes to "
                            f"{min_rows:.4f} m at row {i}")
        if not reported >= low - tol.clearance:
            lowest = float(np.min([np.min(static_rows), obst_min]))
            problems.append(f"min_clearance {reported:.4f} m but the least clearance is "
                            f"{lowest:.4f} m (the map at the rows, the obstacles over every "
                            "step)")

    # Outcome.
    tolerance = (claim.goal_tolerance if claim.goal_tolerance is not None
                 else world.goal_tolerance or 0.0)
    final = float(np.hypot(*(pose[-1, :2] - world.goal)))
    if success:
        if not final <= tolerance + tol.goal:
            problems.append(f"success but the last pose is {final:.3f} m from the goal "
                            f"(tolerance {tolerance:.3f} m)")
        static_min = float(np.min([np.min(static_rows), static_between]))
        if not (static_min >= -tol.clearance and obst_min >= -tol.overlap):
            at_row = not (np.min(static_rows) >= -tol.clearance
                          and np.min(obst_rows) >= -tol.overlap)
            problems.append(f"success but the robot overlaps something "
                            f"{'at a row' if at_row else 'between rows'} (clearance "
                            f"{min_between:.4f} m)")
        if not t[-1] <= world.time_limit + tol.time:
            problems.append(f"success after the time limit ({t[-1]:.1f} > {world.time_limit} s)")
    if collision and not np.min([min_rows, static_between, low]) <= tol.clearance:
        problems.append(f"collision claimed but the trajectory keeps {min_between:.4f} m clear")
    if claim.collision_at_fault is None:
        not_checked.append("collision_at_fault")
    else:
        problems += _at_fault_problems(claim, v, static_rows, obst_rows, loose_step, tol)
    if claim.travel_time is not None and not abs(claim.travel_time - t[-1]) <= tol.time:
        problems.append(f"travel_time {claim.travel_time} but the trajectory ends at "
                        f"{t[-1]:.3f} s")
    length = float(np.sum(np.hypot(*np.diff(pose[:, :2], axis=0).T)))
    if claim.path_length is not None \
            and not abs(claim.path_length - length) <= 1e-2 + 1e-3 * length:
        problems.append(f"path_length {claim.path_length:.3f} m but the trajectory is "
                        f"{length:.3f} m")
    return EpisodeCheck(scenario, success, collision, min_rows, min_between, final, problems,
                        not_checked)


def _printed_obstacles(claim: _Claim, n_rows: int, n_obstacles: int, problems: list,
                       not_checked: list) -> np.ndarray | None:
    """The result's ``obstacles`` as (N, K, 2) m, NaN while absent; None (and why, in
    ``problems`` or ``not_checked``) when it has none or they do not fit."""
    rows = claim.obstacles
    if rows is None:
        not_checked.append("obstacles")
        return None
    if len(rows) != n_rows:
        problems.append(f"obstacles has {len(rows)} rows but the trajectory {n_rows}")
        return None
    for i, row in enumerate(rows):
        if len(row) != n_obstacles:
            problems.append(f"obstacles[{i}] has {len(row)} entries but the scenario "
                            f"{n_obstacles} obstacles")
            return None
    out = np.full((n_rows, n_obstacles, 2), np.nan)
    for i, row in enumerate(rows):
        for j, p in enumerate(row):
            if p is not None:
                out[i, j] = p
    return out


#: m/s: a collision counts as the robot's fault when it was moving faster than this at the
#: start of the step of first contact.
AT_FAULT_SPEED = 0.05


def _at_fault_problems(claim: _Claim, v: np.ndarray, static_rows: np.ndarray,
                       obst_rows: np.ndarray, loose_step: np.ndarray, tol) -> list[str]:
    """``collision_at_fault`` against the last step: false without a collision; with one, true
    for a contact with the static map (at the last row), else whether the robot moved faster
    than :data:`AT_FAULT_SPEED` at the start of the step (row N-2). Which contact it was comes
    from the checker's geometry; where both are within ``Tolerances.clearance`` of touching,
    either answer holds (and either for a speed within ``Tolerances.kinematics`` of the
    threshold)."""
    fault = claim.collision_at_fault
    if not claim.collision:
        return ["collision_at_fault is true without a collision"] if fault else []
    row = max(len(v) - 2, 0)
    speed = abs(float(v[row]))
    moving = {speed > AT_FAULT_SPEED + tol.kinematics, not speed < AT_FAULT_SPEED - tol.kinematics}
    static = float(static_rows[-1])
    obstacle = float(np.min([obst_rows[-1], loose_step[-1] if len(loose_step) else np.inf]))
    allowed = set()
    if static <= tol.clearance:
        allowed.add(True)
    if obstacle <= tol.clearance and not static < -tol.clearance:
        allowed |= moving
    if not allowed or fault in allowed:  # no contact at all: "collision claimed" says so
        return []
    what = ("the static map" if static <= tol.clearance else
            f"an obstacle, the robot at {speed:.3f} m/s at row {row}")
    return [f"collision_at_fault is {str(fault).lower()} but the contact is with {what}"]


def verify_results(results: str | os.PathLike | list, scenarios=None, *, substeps: int = 4,
                   tol: Tolerances = Tolerances()) -> VerifyReport:
    """Check every result of a JSON-lines file (or a list of dicts) against its scenario file:
    the result's ``scenario`` field when it names a file, else the file in ``scenarios`` with
    that name (stem), else the one at the same position. Every line is read and checked for
    form before any is verified: a malformed one raises :class:`JaxnavError` naming the file,
    the line (``result N`` for a list) and the field."""
    substeps = _check_substeps(substeps)
    file = None
    if isinstance(results, (str, os.PathLike)):
        path = Path(results)
        file = str(path)
        try:
            lines = path.read_text().splitlines()
        except (OSError, UnicodeDecodeError) as e:
            raise JaxnavError(f"cannot read: {getattr(e, 'strerror', None) or e}",
                              file=file) from None
        rows, where = [], []
        for i, line in enumerate(lines):
            if line.strip():
                try:
                    rows.append(json.loads(line))
                except ValueError as e:
                    raise JaxnavError(f"not JSON ({getattr(e, 'msg', e)})", file=file,
                                      field=f"line {i + 1}") from None
                except RecursionError:
                    raise JaxnavError("not JSON the checker can read (nested too deeply)",
                                      file=file, field=f"line {i + 1}") from None
                where.append(f"line {i + 1}")
    else:
        rows = list(results)
        where = [f"result {i + 1}" for i in range(len(rows))]
    for r, at in zip(rows, where):
        if not isinstance(r, dict):
            raise JaxnavError(f"expected a JSON object (one episode result), got {_show(r)}",
                              file=file, field=at)
    files, docs = _match_scenarios(rows, scenarios, where, file)
    claims = []
    for r, at in zip(rows, where):
        try:
            claims.append(_read_claim(r))
        except _Bad as e:
            raise _bad_input(e, file, at) from None
    worlds = {}
    for f in files:
        if f not in worlds:
            worlds[f] = _load_world(f, docs.get(f))
    return VerifyReport([_check(str(f), worlds[f], c, substeps, tol)
                         for c, f in zip(claims, files)])


def _read_json_or_none(path: Path):
    """A given scenario file's JSON, read once for matching and checking (None when it cannot
    be read: :func:`_load_world` then reads it again and says why)."""
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError, RecursionError):
        return None


def _scenario_name(doc) -> str | None:
    """The scenario's ``name`` field (None when it has none or ``doc`` is not a JSON object)."""
    name = doc.get("name") if isinstance(doc, dict) else None
    return name if isinstance(name, str) and name else None


def _match_scenarios(rows: list[dict], scenarios, where: list[str] | None = None,
                     file: str | None = None) -> tuple[list[Path], dict]:
    """The scenario file of each result: its ``scenario`` field when that is a file, else the
    given file whose name (stem) or scenario ``name`` it is, else the given file at the same
    position -- unless that file's scenario has another name (the wrong files). Also returns
    the given files' JSON (``{path: dict}``, those that could be read), read once here."""
    given = [Path(s) for s in (scenarios or [])]
    for g in given:
        if not g.is_file():
            raise JaxnavError("scenario file not found", file=str(g))
    docs = {g: d for g in given if isinstance(d := _read_json_or_none(g), dict)}
    named_in = {g: _scenario_name(docs.get(g)) for g in given}
    by_stem = {g.stem: g for g in given}
    uses = Counter(n for n in named_in.values() if n)
    # a name two given files share identifies neither: those results go by position
    by_name = {n: g for g, n in named_in.items() if n and uses[n] == 1}
    out = []
    for i, r in enumerate(rows):
        label = str(r.get("scenario", ""))
        try:
            named = bool(label) and Path(label).is_file()
        except (OSError, ValueError):  # a name the file system cannot hold (a NUL byte)
            named = False
        if named:
            out.append(Path(label))
        elif label in by_name:
            out.append(by_name[label])
        elif label in by_stem:
            out.append(by_stem[label])
        elif Path(label).stem in by_stem:
            out.append(by_stem[Path(label).stem])
        elif len(given) == len(rows):
            other = named_in[given[i]]
            if other and label and other != label and not label.startswith("scenario["):
                at = where[i] if where else f"result {i + 1}"
                raise JaxnavError(f"the result is for {label!r}, but the scenario file at its "
                                  f"position ({given[i].name}) is {other!r} and no file given "
                                  "is: pass the scenario files of these results",
                                  file=file, field=f"{at}: scenario")
            out.append(given[i])
        else:
            at = where[i] if where else f"result {i + 1}"
            raise JaxnavError(f"no scenario file for {label!r}: pass the scenario files",
                              file=file, field=f"{at}: scenario")
    return out, docs
