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
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from jaxnav.errors import JaxnavError

#: MovingAI map characters a robot may stand on (everything else is blocked), DESIGN §4.
PASSABLE = frozenset(".GS")
#: Robot defaults when the scenario has no ``robot`` block (DESIGN §3: the paper's limits).
ROBOT_DEFAULTS = dict(radius=0.3, v_max=1.0, v_min=0.0, omega_max=math.radians(20.0), a_max=0.2,
                      alpha_max=math.radians(50.0))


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
    obstacles: list  # raw dicts (DESIGN §4)
    time_limit: float  # s
    robot: dict  # ROBOT_DEFAULTS with the scenario's overrides
    goal_tolerance: float | None


def _read_map_rows(path: Path) -> list[str]:
    lines = path.read_text().splitlines()
    try:
        i = next(k for k, line in enumerate(lines) if line.strip() == "map")
    except StopIteration:
        raise JaxnavError("no 'map' line (not a MovingAI .map file)", file=str(path),
                          field="map") from None
    return [line for line in lines[i + 1:] if line.strip()]


def _load_world(path: Path) -> _World:
    try:
        d = json.loads(path.read_text())
    except (OSError, ValueError) as e:
        raise JaxnavError(f"cannot read the scenario: {e}", file=str(path)) from None
    try:
        m = d["map"]
        if "rows" in m:
            rows = list(m["rows"])
        else:
            mp = Path(m["file"])
            rows = _read_map_rows(mp if mp.is_absolute() else path.parent / mp)
        blocked = np.array([[c not in PASSABLE for c in row] for row in rows], bool)
        robot = {**ROBOT_DEFAULTS, **d.get("robot", {})}
        s, g = d["start"], d["goal"]
        return _World(blocked=blocked, res=float(m["resolution"]),
                      start=np.array([s["x"], s["y"], s.get("theta", 0.0)], float),
                      goal=np.array([g["x"], g["y"]], float), obstacles=list(d["obstacles"]),
                      time_limit=float(d["time_limit"]), robot=robot,
                      goal_tolerance=d.get("goal_tolerance"))
    except (KeyError, TypeError, ValueError) as e:
        raise JaxnavError(f"not a jaxnav-scenario/1 file the checker can read ({e!r})",
                          file=str(path)) from None


def _obstacle_centres(o: dict, t: np.ndarray) -> np.ndarray:
    """(len(t), 2) m: DESIGN §4's motion laws."""
    p0 = np.asarray(o["position"], float)
    v = np.asarray(o.get("velocity", (0.0, 0.0)), float)
    kind = o["kind"]
    if kind == "static":
        return np.broadcast_to(p0, (len(t), 2)).copy()
    p = p0[None, :] + v[None, :] * t[:, None]
    if kind == "sinusoidal":
        n = np.array([-v[1], v[0]]) / np.hypot(*v)
        p = p + (float(o["amplitude"]) * np.sin(2 * np.pi * t / float(o["period"])))[:, None] \
            * n[None, :]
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
        d = np.hypot(*(xy - c).T) - float(o["radius"])
        present = t >= float(o.get("appear_at", 0.0)) - time_tol
        gap = np.where(present, np.minimum(gap, d), gap)
    return gap - float(world.robot["radius"])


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
def verify_episode(scenario: str | os.PathLike, result: dict, *, substeps: int = 4,
                   tol: Tolerances = Tolerances()) -> EpisodeCheck:
    """Check one episode ``result`` (a dict as ``jaxnav simulate --json`` prints) against its
    ``scenario`` file. ``substeps``: points checked between two rows (0: rows only)."""
    world = _load_world(Path(scenario))
    rb = world.robot
    problems = []
    tr = np.asarray(result.get("trajectory") or [], float).reshape(-1, 6)
    success, collision = bool(result["success"]), bool(result["collision"])
    if result.get("reason") == "no_path" or len(tr) == 0:
        if success:
            problems.append("success claimed without a trajectory")
        return EpisodeCheck(str(scenario), success, collision, math.nan, math.nan, math.nan,
                            problems)
    t, pose, v, w = tr[:, 0], tr[:, 1:4], tr[:, 4], tr[:, 5]

    # Start.
    if abs(t[0]) > tol.time or np.any(np.abs(pose[0, :2] - world.start[:2]) > tol.pose) \
            or abs(_wrap(pose[0, 2] - world.start[2])) > tol.pose:
        problems.append(f"trajectory does not start at the scenario's start pose: {tr[0, :4]}")
    dt = np.diff(t)
    if np.any(dt <= 0):
        problems.append("trajectory times do not increase")
        dt = np.maximum(dt, 1e-9)

    # Kinematics.
    k = tol.kinematics
    for name, bad in (("v > v_max", v > rb["v_max"] + k), ("v < v_min", v < rb["v_min"] - k),
                      ("|omega| > omega_max", np.abs(w) > rb["omega_max"] + k),
                      ("|dv| > a_max dt", np.abs(np.diff(v)) > rb["a_max"] * dt + k),
                      ("|d omega| > alpha_max dt",
                       np.abs(np.diff(w)) > rb["alpha_max"] * dt + k)):
        if np.any(bad):
            i = int(np.argmax(bad))
            problems.append(f"{name} at row {i}")
    if len(tr) > 1:
        pred = _arc(pose[:-1], v[1:], w[1:], dt)
        err = np.abs(pred - pose[1:])
        err[:, 2] = np.abs(_wrap(pred[:, 2] - pose[1:, 2]))
        if np.any(err > tol.pose):
            i = int(np.argmax(err.max(axis=1)))
            problems.append(f"pose at row {i + 1} is not the unicycle arc under its control "
                            f"(off by {err[i].max():.4g})")

    # Clearance at the rows and between them.
    gap_rows = _gaps(world, t, pose[:, :2], tol.time)
    min_rows = float(gap_rows.min())
    min_between = min_rows
    if substeps > 0 and len(tr) > 1:
        fr = np.arange(1, substeps + 1) / (substeps + 1)
        tt = (t[:-1, None] + fr[None, :] * dt[:, None]).reshape(-1)
        base = np.repeat(pose[:-1], substeps, axis=0)
        sub = _arc(base, np.repeat(v[1:], substeps), np.repeat(w[1:], substeps),
                   (fr[None, :] * dt[:, None]).reshape(-1))
        min_between = min(min_rows, float(_gaps(world, tt, sub[:, :2], tol.time).min()))
    reported = result.get("min_clearance")
    if reported is not None and abs(float(reported) - min_rows) > tol.clearance:
        problems.append(f"min_clearance {float(reported):.4f} m but {min_rows:.4f} m "
                        f"recomputed from the trajectory")

    # Outcome.
    tolerance = float(result.get("goal_tolerance") or world.goal_tolerance or 0.0)
    final = float(np.hypot(*(pose[-1, :2] - world.goal)))
    if success:
        if final > tolerance + tol.goal:
            problems.append(f"success but the last pose is {final:.3f} m from the goal "
                            f"(tolerance {tolerance:.3f} m)")
        if min_between < -tol.clearance:
            where = "between rows" if min_rows >= -tol.clearance else "at a row"
            problems.append(f"success but the robot overlaps something {where} "
                            f"(clearance {min_between:.4f} m)")
        if t[-1] > world.time_limit + tol.time:
            problems.append(f"success after the time limit ({t[-1]:.1f} > {world.time_limit} s)")
    if collision and min_rows > tol.clearance:
        problems.append(f"collision claimed but the trajectory keeps {min_rows:.4f} m clear")
    if "travel_time" in result and abs(float(result["travel_time"]) - t[-1]) > tol.time:
        problems.append(f"travel_time {result['travel_time']} but the trajectory ends at "
                        f"{t[-1]:.3f} s")
    length = float(np.sum(np.hypot(*np.diff(pose[:, :2], axis=0).T)))
    if "path_length" in result and abs(float(result["path_length"]) - length) > 1e-2 + 1e-3 * length:
        problems.append(f"path_length {result['path_length']:.3f} m but the trajectory is "
                        f"{length:.3f} m")
    return EpisodeCheck(str(scenario), success, collision, min_rows, min_between, final,
                        problems)


def verify_results(results: str | os.PathLike | list, scenarios=None, *, substeps: int = 4,
                   tol: Tolerances = Tolerances()) -> VerifyReport:
    """Check every result of a JSON-lines file (or a list of dicts) against its scenario file:
    the result's ``scenario`` field when it names a file, else the file in ``scenarios`` with
    that name (stem), else the one at the same position."""
    if isinstance(results, (str, os.PathLike)):
        path = Path(results)
        rows = []
        try:
            lines = path.read_text().splitlines()
        except OSError as e:
            raise JaxnavError(f"cannot read: {e.strerror}", file=str(path)) from None
        for i, line in enumerate(lines):
            if line.strip():
                try:
                    rows.append(json.loads(line))
                except ValueError:
                    raise JaxnavError(f"line {i + 1} is not JSON", file=str(path)) from None
    else:
        rows = list(results)
    files = _match_scenarios(rows, scenarios)
    return VerifyReport([verify_episode(f, r, substeps=substeps, tol=tol)
                         for r, f in zip(rows, files)])


def _match_scenarios(rows: list[dict], scenarios) -> list[Path]:
    """The scenario file of each result: its ``scenario`` field when that is a file, else the
    given file whose name (stem) it is, else the given file at the same position."""
    given = [Path(s) for s in (scenarios or [])]
    for g in given:
        if not g.is_file():
            raise JaxnavError("scenario file not found", file=str(g))
    by_stem = {g.stem: g for g in given}
    out = []
    for i, r in enumerate(rows):
        label = str(r.get("scenario", ""))
        if label and Path(label).is_file():
            out.append(Path(label))
        elif Path(label).stem in by_stem:
            out.append(by_stem[Path(label).stem])
        elif len(given) == len(rows):
            out.append(given[i])
        else:
            raise JaxnavError(f"no scenario file for result {i + 1} ({label!r}): pass the "
                              f"scenario files", field="scenario")
    return out
