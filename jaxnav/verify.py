"""An outside check of episode results: recompute what a result claims from its printed trajectory.

DESIGN §4 promises that "an outside checker recomputes clearance, goal distance and kinematics"
from an episode result. This module is that checker. It is deliberately independent of the
simulator: it reads the scenario file and the result JSON itself and uses only NumPy and the
formulas of DESIGN §2-4 (map characters, obstacle motion laws, the unicycle), never
``jaxnav.sim`` or ``jaxnav.dwa``, so that a bug there cannot hide here.

For every result it checks

- **start**: the trajectory starts at t = 0 at the scenario's start pose;
- **kinematics**: ``|v| <= v_max``, ``v >= v_min``, ``|omega| <= omega_max``, ``|dv| <= a_max dt``,
  ``|d omega| <= alpha_max dt`` between rows, and each pose is the exact unicycle arc from the
  previous one under the control printed on its row (row ``k+1`` holds the control applied over
  ``[t_k, t_{k+1}]``);
- **clearance**: the gap between the robot disc and the nearest blocked cell square (outside the
  map counts as blocked) or obstacle disc present at that time, at every row and at
  ``substeps`` points between rows along the arc (a collision the simulator missed between its
  samples shows here); the minimum at the rows must equal the reported ``min_clearance``;
- **outcome**: a ``success`` ends within ``goal_tolerance`` of the goal, within the time limit,
  with no overlap anywhere; a reported ``collision`` does show overlap; ``travel_time`` and
  ``path_length`` match the trajectory.

    from jaxnav.verify import verify_results
    report = verify_results("results.jsonl", glob.glob("scenarios/*.json"))
    assert report.ok, report.problems

    jaxnav verify results.jsonl scenarios/*.json  # exit 1 when a claim does not hold

Malformed input is a :class:`~jaxnav.errors.JaxnavError` naming the file, the line and the field
(the command line: exit 2), never a verdict: a results line that is not an object, lacks
``success``, ``collision`` or ``trajectory``, has a trajectory that is not a list of rows of 6
finite numbers (t, x, y, theta, v, omega), or a ``goal_tolerance``, ``travel_time``,
``path_length`` or ``min_clearance`` that is not a finite number (``min_clearance`` may be
``null``: not reported, not checked); a scenario the checker cannot read or whose numbers are not
finite; ``substeps`` outside ``0..MAX_SUBSTEPS``. Every check is written so that a NaN fails it.
"""

from __future__ import annotations

import json
import math
import numbers
import os
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from jaxnav.errors import JaxnavError

#: MovingAI map characters a robot may stand on (everything else is blocked), DESIGN §4.
PASSABLE = frozenset(".GS")
#: Robot defaults when the scenario has no ``robot`` block (DESIGN §3: the paper's limits).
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
    clearance: float = 2e-3  # m: reported minimum vs recomputed at the rows; overlap threshold
    goal: float = 1e-3  # m: final goal distance beyond the tolerance
    time: float = 1e-3  # s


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
                "problems": self.problems}


# ------------------------------------------------------------------------------ scenario
@dataclass(frozen=True)
class _World:
    blocked: np.ndarray  # shape=(H, W) bool, [y, x]
    res: float  # m per cell
    start: np.ndarray  # (3,) x m, y m, theta rad
    goal: np.ndarray  # (2,) m
    obstacles: list  # checked dicts (DESIGN §4, see _obstacle): numbers as floats/arrays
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


def _obstacle(o, field: str) -> dict:
    """A checked copy of an obstacle (DESIGN §4): a known kind, finite numbers."""
    if not isinstance(o, dict):
        raise _Bad(field, f"expected an object, got {_show(o)}")
    kind = o.get("kind")
    if kind not in ("linear", "sinusoidal", "static"):
        raise _Bad(f"{field}.kind", f"expected linear, sinusoidal or static, got {_show(kind)}")
    out = {"kind": kind, "position": _point(o.get("position"), f"{field}.position"),
           "radius": _number(o.get("radius"), f"{field}.radius", nonnegative=True),
           "appear_at": _number(o.get("appear_at", 0.0), f"{field}.appear_at")}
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
    """(len(t), 2) m: DESIGN §4's motion laws."""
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


def _gaps(world: _World, t: np.ndarray, xy: np.ndarray, time_tol: float = 1e-3) -> np.ndarray:
    """(N,) m: robot-disc gap to the nearest static square or present obstacle disc (present
    from ``appear_at`` on, ``time_tol`` early: the simulator's clock is float32)."""
    gap = _static_gap(world, xy)
    for o in world.obstacles:
        c = _obstacle_centres(o, t)
        d = np.hypot(*(xy - c).T) - o["radius"]
        present = t >= o["appear_at"] - time_tol
        gap = np.where(present, np.minimum(gap, d), gap)
    return gap - world.robot["radius"]


def _arc(pose: np.ndarray, v: np.ndarray, w: np.ndarray, dt: np.ndarray) -> np.ndarray:
    """Exact unicycle arc: poses (N, 3) after ``dt`` under constant (v, w); arrays (N,)."""
    phi = w * dt
    chord = v * dt * np.sinc(phi / (2 * np.pi))  # np.sinc(x) = sin(pi x) / (pi x)
    mid = pose[:, 2] + 0.5 * phi
    return np.stack([pose[:, 0] + chord * np.cos(mid), pose[:, 1] + chord * np.sin(mid),
                     pose[:, 2] + phi], axis=1)


def _wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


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
    return _Claim(success=flags[0], collision=flags[1], reason=reason,
                  trajectory=np.array(tr, float), **optional)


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

    # Clearance at the rows and between them (np.min, unlike min(), keeps a NaN).
    gap_rows = _gaps(world, t, pose[:, :2], tol.time)
    min_rows = float(np.min(gap_rows))
    mins = [min_rows]
    if substeps > 0 and len(tr) > 1:
        fr = np.arange(1, substeps + 1) / (substeps + 1)
        block = max(1, 65536 // substeps)  # rows per batch: at most 65536 points at a time
        for lo in range(0, len(tr) - 1, block):
            hi = min(lo + block, len(tr) - 1)
            h = (fr[None, :] * dt[lo:hi, None]).reshape(-1)
            tt = np.repeat(t[lo:hi], substeps) + h
            sub = _arc(np.repeat(pose[lo:hi], substeps, axis=0),
                       np.repeat(v[lo + 1:hi + 1], substeps), np.repeat(w[lo + 1:hi + 1], substeps),
                       h)
            mins.append(float(np.min(_gaps(world, tt, sub[:, :2], tol.time))))
    min_between = float(np.min(mins))
    reported = claim.min_clearance
    if reported is not None and not abs(reported - min_rows) <= tol.clearance:
        problems.append(f"min_clearance {reported:.4f} m but {min_rows:.4f} m "
                        f"recomputed from the trajectory")

    # Outcome.
    tolerance = (claim.goal_tolerance if claim.goal_tolerance is not None
                 else world.goal_tolerance or 0.0)
    final = float(np.hypot(*(pose[-1, :2] - world.goal)))
    if success:
        if not final <= tolerance + tol.goal:
            problems.append(f"success but the last pose is {final:.3f} m from the goal "
                            f"(tolerance {tolerance:.3f} m)")
        if not min_between >= -tol.clearance:
            where = "between rows" if min_rows >= -tol.clearance else "at a row"
            problems.append(f"success but the robot overlaps something {where} "
                            f"(clearance {min_between:.4f} m)")
        if not t[-1] <= world.time_limit + tol.time:
            problems.append(f"success after the time limit ({t[-1]:.1f} > {world.time_limit} s)")
    if collision and not min_rows <= tol.clearance:
        problems.append(f"collision claimed but the trajectory keeps {min_rows:.4f} m clear")
    if claim.travel_time is not None and not abs(claim.travel_time - t[-1]) <= tol.time:
        problems.append(f"travel_time {claim.travel_time} but the trajectory ends at "
                        f"{t[-1]:.3f} s")
    length = float(np.sum(np.hypot(*np.diff(pose[:, :2], axis=0).T)))
    if claim.path_length is not None \
            and not abs(claim.path_length - length) <= 1e-2 + 1e-3 * length:
        problems.append(f"path_length {claim.path_length:.3f} m but the trajectory is "
                        f"{length:.3f} m")
    return EpisodeCheck(scenario, success, collision, min_rows, min_between, final, problems)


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
