"""The episode simulator: a ``lax.scan`` over control steps, for one episode; vmap outside.

One control step (period ``config.dt``), in order:

1. **key node**: advance the key-node index while (a) the robot is within
   ``params.key_node_switch`` of the current key node, or (b) past it (beyond the node along the
   route segment that leads to it), or (c) with ``SimOptions.line_of_sight``, the *next* node is
   in line of sight: the straight segment from the robot to it keeps ``robot_radius +
   params.safety_distance`` from the static map (a lower bound from the DWA's distance field,
   :func:`jaxnav.dwa.scoring.segment_clearance`), so heading straight for it is safe. Never beyond
   the last node, the goal; the index only grows, so the robot never turns back to a node it has
   passed. Up to ``SimOptions.key_node_advances`` nodes per step. The route (key nodes, their
   count and the point it starts from) lives in the carry, so that replanning between blocks
   (:func:`run_blocks`) can rewrite it.
2. **sense**: the obstacles present and within ``config.sensor_range`` (:func:`sense`).
3. **decide**: ``dwa_step(params, config, state, target, goal, world, obstacles,
   speed_limit=...)``, ``target`` the carrot ``params.lookahead + |v| * horizon`` m along the
   route towards the current key node (:func:`route_target`; the key node itself with
   ``lookahead = 0``): beyond where the rollouts end, since the heading term measures the
   bearing from a rollout's end and a carrot inside the rollouts' reach would read as behind.
   Once the robot has made no progress for ``SimOptions.stall_retarget_s`` seconds, the target
   is instead the farthest of a few shorter carrots that it sees in a straight line
   (:func:`visible_target`): a robot pushed off its route with its carrot behind a pallet goes
   round the pallet instead of standing before it. The improved DWA
   (``config.heading_to_key_node``) gets the approach speed
   to the current key node where the route turns there
   (:func:`jaxnav.dwa.scoring.approach_speed`); controllers without a ``speed_limit`` argument
   are called with the seven positional ones.
4. **move**: ``jaxnav.dwa.integrate`` (the exact unicycle arc) under the chosen ``(v, omega)``;
   the chosen control becomes the robot's velocity (the DWA picks it inside the dynamic window).
5. **check**, at the new time ``t + dt``: the exact clearance of the robot disc to the blocked
   cell squares (outside the map counts as blocked; :mod:`jaxnav.sim.clearance`) and to every
   obstacle disc present; contact (clearance < 0) ends the episode as ``collision``; being
   within the goal tolerance of the goal ends it as ``goal`` (a step that does both is a
   collision); reaching the time limit ends it as ``timeout``.

After the end the state is frozen (done-masking), so the trajectory and the metrics stop there.
Checks happen at the control instants (the trajectory samples), as an outside checker sees them.

**Stuck**: progress is the remaining route length (distance to the current key node plus the
rest of the key-node polyline); when it has not dropped by ``SimOptions.stuck_progress_m`` for
``SimOptions.stuck_window_s`` seconds at the time the episode times out, the episode is ``stuck``.
The reason stays ``timeout``; ``stuck`` is reported beside it, never as a collision.

**Trajectory** rows ``(t, x, y, theta, v, omega)``, row ``k`` at ``t = k dt``: the pose at that
instant and the velocity the robot has then, i.e. the control applied over ``[t - dt, t]`` (row 0
has velocity 0). So ``pose[k+1] = integrate(pose[k], v[k+1], omega[k+1], dt)``.

**Recovery** steps are counted per behaviour (``DWAOutput.recovery_mode``: turn, back off,
wait) beside the total ``recovering_steps``.

Shapes are fixed by the batch (``EpisodeBatch``), the static ``DWAConfig`` and ``max_steps``, so
each compiles once. The library never jits; :data:`simulate_batch_jit` and friends are the
jitted outermost boundaries; :func:`run_chunked` feeds them fixed-size chunks.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable, MutableMapping, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav.dwa.types import DWAConfig, DWAParams, RobotState, StaticWorld
from jaxnav.errors import ConfigError
from jaxnav.sim.clearance import exact_static_distance, row_blocked_neighbours
from jaxnav.sim.obstacle_clearance import obstacle_gaps, swept_obstacle_gaps
from jaxnav.sim.obstacles import (
    AgentState,
    ObstacleTracks,
    initial_agents,
    obstacle_positions,
    obstacles_present,
    route_points,
    sense,
    tracks_from_specs,
    yield_holds,
)
from jaxnav.sim.scenario import Scenario
from jaxnav.sim.sensing import sees

#: Reason codes, in order. ``no_path`` never comes out of the simulator (the planner decides it).
REASONS = ("running", "goal", "collision", "timeout", "no_path")
RUNNING, GOAL, COLLISION, TIMEOUT, NO_PATH = range(5)

#: Columns of a trajectory row.
TRAJECTORY_COLUMNS = ("t", "x", "y", "theta", "v", "omega")
#: How the robot senses dynamic obstacles (``SimOptions.sensing``): within range and in line of
#: sight of its centre, or within range only.
SENSING = ("line_of_sight", "range")
#: m/s: a collision counts as the robot's fault when it was moving faster than this at the start
#: of the step of first contact (a wall contact always does).
AT_FAULT_SPEED = 0.05


@dataclass(frozen=True)
class SimOptions:
    """Static simulator options (hashable; pass as a static argument)."""

    stuck_window_s: float = 10.0  # s without progress that makes a timed-out episode "stuck"
    stuck_progress_m: float = 0.1  # m of remaining-route decrease that counts as progress
    key_node_advances: int = 2  # key nodes the index may advance per control step
    early_exit: bool = False  # scan in blocks inside a while_loop; stop when done (not reverse-
    # differentiable: keep False for gradients through run_episode)
    block_steps: int = 50  # control steps per block when early_exit
    controller: Callable | None = None  # same signature as jaxnav.dwa.dwa_step; None = dwa_step
    line_of_sight: bool = True  # key-node rule (c): advance when the next node is in sight
    los_samples: int = 48  # points on the robot -> next-node segment for that test
    # s without progress after which the heading target is the farthest carrot in line of sight
    # (step 3 of the module docstring; None = never)
    stall_retarget_s: float | None = 2.0
    retarget_samples: int = 32  # points on each robot -> carrot segment for that test
    sensing: str = "line_of_sight"  # one of SENSING

    def __post_init__(self):
        if self.sensing not in SENSING:
            raise ConfigError(f"must be one of {', '.join(SENSING)}, got {self.sensing!r}",
                              field="sensing")
        for name in ("stuck_window_s", "stuck_progress_m"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise ConfigError(f"must be a finite number >= 0, got {v!r}", field=name)
        v = self.stall_retarget_s
        if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float))
                              or not math.isfinite(v) or v < 0):
            raise ConfigError(f"must be a finite number >= 0 or None, got {v!r}",
                              field="stall_retarget_s")
        for name in ("key_node_advances", "block_steps", "los_samples", "retarget_samples"):
            v = getattr(self, name)
            if not isinstance(v, int) or v < 1:
                raise ConfigError(f"must be a positive integer, got {v!r}", field=name)


class EpisodeBatch(NamedTuple):
    """Everything an episode needs, as padded arrays. Batched: a leading axis E on every leaf;
    :func:`run_episode` takes one episode (``batch.episode(i)``, no leading axis)."""

    world: StaticWorld  # the DWA's map view: distance_field (E, Hw, Ww), occupancy, integral...
    blocked_left: jax.Array  # shape=(E, H, W), int16: nearest blocked column <= x in row (-1 out)
    blocked_right: jax.Array  # shape=(E, H, W), int16: nearest blocked column >= x (W = out)
    resolution: jax.Array  # shape=(E,), float32, m per cell of blocked_left/right
    sight_rows: jax.Array  # shape=(E, R), int32: 0 .. R-1; R (static, the shape) is the map
    # rows a line-of-sight query scans, enough for the sensor range (:func:`sight_rows`)
    start: jax.Array  # shape=(E, 3), float32: x m, y m, theta rad
    goal: jax.Array  # shape=(E, 2), float32, m
    key_nodes: jax.Array  # shape=(E, M, 2), float32, m: route to follow, last real node = goal;
    # padded with the goal
    n_key_nodes: jax.Array  # shape=(E,), int32, >= 1
    key_mask: jax.Array  # shape=(E, M), bool: real route nodes
    tracks: ObstacleTracks  # (E, K) obstacle motion laws
    time_limit: jax.Array  # shape=(E,), float32, s
    step_limit: jax.Array  # shape=(E,), int32: control steps until the time limit
    robot_radius: jax.Array  # shape=(E,), float32, m
    goal_tolerance: jax.Array  # shape=(E,), float32, m; <= 0: use params.goal_tolerance

    @property
    def size(self) -> int:
        """Number of episodes E (batched) ."""
        return int(self.start.shape[0])

    def episode(self, i: int) -> EpisodeBatch:
        """Episode ``i`` without the leading axis."""
        return jax.tree.map(lambda x: x[i], self)

    def take(self, idx) -> EpisodeBatch:
        """The episodes at indices ``idx`` (host-side NumPy gather)."""
        idx = np.asarray(idx)
        return jax.tree.map(lambda x: np.asarray(x)[idx], self)


class SimCarry(NamedTuple):
    """Scan state of one episode."""

    k: jax.Array  # shape=(), int32: control steps taken
    robot: RobotState  # pose (3,), velocity (2,)
    key_index: jax.Array  # shape=(), int32: current key node
    done: jax.Array  # shape=(), bool
    reason: jax.Array  # shape=(), int32, REASONS code
    path_length: jax.Array  # shape=(), m: sum of chord lengths between samples
    min_static: jax.Array  # shape=(), m: min disc clearance to blocked squares / outside
    min_obstacle: jax.Array  # shape=(), m: min disc clearance to obstacle discs (inf if none)
    cum_domega: jax.Array  # shape=(), rad/s: sum |omega_k - omega_{k-1}|
    cum_dheading: jax.Array  # shape=(), rad: sum |omega_k| dt (heading change per step)
    recovering_steps: jax.Array  # shape=(), int32
    best_remaining: jax.Array  # shape=(), m: smallest remaining route length so far
    last_progress_t: jax.Array  # shape=(), s: when best_remaining last dropped by the threshold
    max_stall: jax.Array  # shape=(), s: longest stretch without progress
    key_nodes: jax.Array  # shape=(M, 2), float32, m: the route followed (replanning rewrites it)
    n_key_nodes: jax.Array  # shape=(), int32: real nodes of key_nodes (>= 1; the last = goal)
    route_origin: jax.Array  # shape=(2,), float32, m: where the route starts (start or replan)
    replans: jax.Array  # shape=(), int32: routes replaced by replanning
    recovery_modes: jax.Array  # shape=(4,), int32: steps per RECOVERY_MODES code ([0] unused)
    agents: AgentState  # route agents' held steps (K,) and whether they walked last step (K,)
    at_fault: jax.Array  # shape=(), bool: the contact that ended the episode is the robot's
    tracked_velocity: jax.Array  # shape=(K, 2), m/s: the robot's tracker, the last velocity it
    # sensed each obstacle move with (zero: never seen moving)


class EpisodeOutput(NamedTuple):
    """Per-episode results (batched: leading axes as the inputs')."""

    success: jax.Array  # shape=(), bool: reached the goal without contact
    collision: jax.Array  # shape=(), bool
    reason: jax.Array  # shape=(), int32, REASONS code (goal|collision|timeout)
    travel_time: jax.Array  # shape=(), s: steps * dt
    path_length: jax.Array  # shape=(), m travelled (chords between samples)
    min_clearance: jax.Array  # shape=(), m: min of min_static_clearance, min_obstacle_clearance
    min_static_clearance: jax.Array  # shape=(), m
    min_obstacle_clearance: jax.Array  # shape=(), m, inf when no obstacle was ever present
    steps: jax.Array  # shape=(), int32: control steps taken
    cumulative_abs_domega: jax.Array  # shape=(), rad/s
    cumulative_abs_dheading: jax.Array  # shape=(), rad
    stuck: jax.Array  # shape=(), bool: timed out with no progress over the stuck window
    max_stall_s: jax.Array  # shape=(), s
    recovering_steps: jax.Array  # shape=(), int32
    final_goal_distance: jax.Array  # shape=(), m
    truncated: jax.Array  # shape=(), bool: max_steps ran out before the time limit
    replans: jax.Array  # shape=(), int32: global replans (run_blocks with a replan hook)
    recovery_turn_steps: jax.Array  # shape=(), int32: recovery steps turning toward the target
    recovery_back_off_steps: jax.Array  # shape=(), int32: recovery steps backing off
    recovery_wait_steps: jax.Array  # shape=(), int32: recovery steps waiting / evading
    collision_at_fault: jax.Array  # shape=(), bool: a collision with the robot moving
    # (|v| > AT_FAULT_SPEED at the start of the step of first contact) or with the static map
    trajectory: jax.Array | None  # shape=(max_steps+1, 6), float32: t, x, y, theta, v, omega
    trajectory_valid: jax.Array | None  # shape=(max_steps+1,), bool: rows 0..steps
    obstacle_rows: jax.Array | None = None  # shape=(max_steps+1, K, 2), float32 m: obstacle
    # centres at each trajectory row, NaN while absent


# ------------------------------------------------------------------------------- batching
def robot_config(config: DWAConfig, robot: dict) -> DWAConfig:
    """``config`` with a scenario's ``robot`` overrides (radius -> robot_radius, limits)."""
    changes = {("robot_radius" if k == "radius" else k): float(v) for k, v in robot.items()}
    return dataclasses.replace(config, **changes) if changes else config


def auto_subdivide(resolution: float, target: float = 0.05, shape=None,
                   max_cells: int = 600) -> int:
    """Subdivision of the DWA's distance field: sub-cells of at most ``target`` m, an odd count
    (1, 3, 5...) so that every map cell's centre is a sub-cell centre, and (given the map's
    ``shape``) no more than ``max_cells`` sub-cells along a side (memory: a batch holds one field
    per episode).

    Why fine: the DWA's static clearance is a lower bound that errs low by up to ``sqrt(2)``
    sub-cells and jumps where a rollout crosses a sub-cell boundary. Those jumps are noise in the
    clearance term and in admissibility: with 0.25 m cells a rollout that moves 1 cm can look
    13 cm closer to a wall than standing still, enough for the DWA to prefer standing. At 5 cm the
    error is a few cm (mean 2 cm on the warehouse maps, against 10 cm at 0.25 m).

    Why odd: a robot following a route through cell centres of a coarse map (the paper's 1 m
    cells, a 0.3 m robot: 0.2 m of true clearance in a one-cell passage) must not see contact
    there; with an even split the centre is a sub-cell corner and the bound loses ``sub_res /
    sqrt(2)``.
    """
    k = max(1, math.ceil(resolution / target - 1e-9))
    k = k + 1 if k % 2 == 0 else k
    if shape is not None:
        cap = max(1, max_cells // max(int(shape[0]), int(shape[1]), 1))
        if k > cap:
            k = cap if cap % 2 == 1 else cap - 1
    return max(k, 1)


def route_nodes(key_nodes, grid, start, goal) -> np.ndarray:
    """The route the robot follows: the planner's key nodes (metres) without a first node in the
    start's cell, ending at the exact goal (replacing a last node in the goal's cell).

    Returns ``(M, 2)`` float64, ``M >= 1``.
    """
    nodes = np.asarray(key_nodes if key_nodes is not None else np.zeros((0, 2)),
                       dtype=np.float64).reshape(-1, 2)
    start_cell = grid.world_to_cell(np.asarray(start[:2]))
    goal_cell = grid.world_to_cell(np.asarray(goal))
    if len(nodes) and np.array_equal(grid.world_to_cell(nodes[0]), start_cell):
        nodes = nodes[1:]
    if len(nodes) and np.array_equal(grid.world_to_cell(nodes[-1]), goal_cell):
        nodes = nodes[:-1]
    return np.concatenate([nodes, np.asarray(goal, np.float64).reshape(1, 2)])


def batch_shapes(scenarios: Sequence[Scenario], key_nodes_list, *, subdivide=None,
                 multiple: int = 1) -> dict:
    """Common padded shapes for a set of scenarios: map ``(H, W)``, DWA world ``(Hw, Ww)``,
    key nodes ``M``; rounded up to ``multiple`` so that nearby sizes share one compilation."""
    def up(n):
        return int(-(-n // multiple) * multiple)
    hs = [s.grid.height for s in scenarios]
    ws = [s.grid.width for s in scenarios]
    subs = [subdivide or auto_subdivide(s.grid.resolution, shape=s.grid.shape)
            for s in scenarios]
    ms = [len(route_nodes(k, s.grid, s.start, s.goal)) for s, k in zip(scenarios, key_nodes_list)]
    return {"map": (up(max(hs)), up(max(ws))),
            "world": (up(max(h * k for h, k in zip(hs, subs))),
                      up(max(w * k for w, k in zip(ws, subs)))),
            "key_nodes": up(max(ms)),
            "waypoints": up(max(route_points(s.obstacles) for s in scenarios))}


def sight_rows(scenarios: Sequence[Scenario], config: DWAConfig, height: int) -> int:
    """Map rows a line-of-sight query scans (:func:`jaxnav.sim.sensing.line_of_sight`'s
    ``rows``): every segment the step tests fits. Sensed obstacles' centres lie within
    ``sensor_range`` plus their radius (taken as at least 1 m, so that chunks of one set agree),
    blind-corner probes within :data:`BLIND_AHEAD_M` plus :data:`BLIND_SIDE_M`; rounded up to 8
    rows (chunks share a compilation), at most ``height``."""
    radius = max([1.0] + [o.radius for s in scenarios for o in s.obstacles])
    reach = max(config.sensor_range + radius, max(BLIND_AHEAD_M) + max(BLIND_SIDE_M))
    res = min(s.grid.resolution for s in scenarios)
    rows = math.ceil(reach / res + 1e-6) + 2
    return int(min(height, -(-rows // 8) * 8))


def batch_scenarios(scenarios: Sequence[Scenario], key_nodes_list, config: DWAConfig, *,
                    shapes: dict | None = None, subdivide: int | None = None,
                    world_cache: MutableMapping | None = None) -> EpisodeBatch:
    """Pad scenarios to common shapes and stack them into an :class:`EpisodeBatch` (NumPy leaves).

    Args:
        scenarios: E scenarios; every one's robot overrides must already be in ``config``
            (:func:`robot_config`; :func:`jaxnav.sim.simulate` groups scenarios by it).
        key_nodes_list: E arrays ``(M_i, 2)`` metres, the planner's key nodes from start to goal
            (or None: head straight for the goal). See :func:`route_nodes`.
        config: the DWA configuration; ``max_obstacles`` slots, ``robot_radius``, ``dt``.
        shapes: from :func:`batch_shapes` (default: this batch's own), so that chunks of one
            run share shapes and compile once.
        subdivide: DWA distance-field subdivision per cell; None = :func:`auto_subdivide`.
        world_cache: a mapping that keeps each map's DWA world (the distance field at its
            subdivision and the row-blocked neighbours) across calls, for callers that batch
            the same scenarios again (a sweep's parameter points); keyed by the grid object's
            identity (an entry holds its grid, so a reused id is rebuilt, not mistaken; a grid
            edited in place is not noticed). Default: one per call.
    Maps are padded below and to the right with blocked cells, like the outside of the map.
    """
    from jaxnav.dwa.world import static_world_arrays
    if len(scenarios) == 0:
        raise ConfigError("need at least one scenario", field="scenarios")
    if len(key_nodes_list) != len(scenarios):
        raise ConfigError(f"{len(key_nodes_list)} key-node arrays for {len(scenarios)} scenarios",
                          field="key_nodes_list")
    shapes = shapes or batch_shapes(scenarios, key_nodes_list, subdivide=subdivide)
    (h, w), world_shape, m = shapes["map"], shapes["world"], shapes["key_nodes"]
    n_wp = shapes.get("waypoints") or max(route_points(s.obstacles) for s in scenarios)
    dt = config.dt
    window = np.arange(shapes.get("sight_rows") or sight_rows(scenarios, config, h),
                       dtype=np.int32)
    cache = {} if world_cache is None else world_cache  # by grid: many scenarios on one map
    cols = {name: [] for name in EpisodeBatch._fields}
    for s, kn in zip(scenarios, key_nodes_list):
        if robot_config(config, s.robot) != config:
            raise ConfigError(f"scenario {s.label!r} overrides the robot ({s.robot}); pass "
                              "robot_config(config, scenario.robot)", field="robot")
        g = s.grid
        sub = subdivide or auto_subdivide(g.resolution, shape=g.shape)
        key = (id(g), (h, w), tuple(world_shape), sub)
        hit = cache.get(key)
        if hit is None or hit[0] is not g:  # (an id may be reused once its grid is gone)
            if g.height > h or g.width > w:
                raise ConfigError(f"map {g.shape} exceeds the batch shape {(h, w)}", field="shapes")
            world = static_world_arrays(g, world_shape, subdivide=sub)
            occ = np.ones((h, w), bool)
            occ[:g.height, :g.width] = g.occupancy
            left, right = row_blocked_neighbours(occ)
            cache[key] = hit = (g, world, left, right)
        _, world, left, right = hit
        route = route_nodes(kn, s.grid, s.start, s.goal)
        if len(route) > m:
            raise ConfigError(f"{len(route)} route nodes exceed the batch's {m}", field="shapes")
        nodes = np.repeat(route[-1:], m, axis=0)
        nodes[:len(route)] = route
        cols["world"].append(world)
        cols["blocked_left"].append(left)
        cols["blocked_right"].append(right)
        cols["resolution"].append(np.float32(s.grid.resolution))
        cols["sight_rows"].append(window)
        cols["start"].append(np.asarray(s.start, np.float32))
        cols["goal"].append(np.asarray(s.goal, np.float32))
        cols["key_nodes"].append(nodes.astype(np.float32))
        cols["n_key_nodes"].append(np.int32(len(route)))
        cols["key_mask"].append(np.arange(m) < len(route))
        cols["tracks"].append(tracks_from_specs(s.obstacles, config.max_obstacles, n_wp))
        cols["time_limit"].append(np.float32(s.time_limit))
        cols["step_limit"].append(np.int32(math.ceil(s.time_limit / dt - 1e-6)))
        cols["robot_radius"].append(np.float32(config.robot_radius))
        cols["goal_tolerance"].append(np.float32(s.goal_tolerance or -1.0))
    return EpisodeBatch(**{k: jax.tree.map(lambda *xs: np.stack(xs), *v) for k, v in cols.items()})


def steps_for(scenarios: Sequence[Scenario], dt: float, multiple: int = 1) -> int:
    """``max_steps`` covering every scenario's time limit, rounded up to ``multiple``."""
    n = max(math.ceil(s.time_limit / dt - 1e-6) for s in scenarios)
    return int(-(-n // multiple) * multiple)


# ------------------------------------------------------------------------------- one episode
def _norm(d):
    """Euclidean norm of ``d`` (..., 2), exactly 0 at 0 with a finite gradient there."""
    d2 = jnp.sum(d * d, axis=-1)
    pos = d2 > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, d2, 1.0)), 0.0)


def route_suffix(nodes, n):
    """Remaining route length from each node to the last real one, ``(M,)`` m."""
    m = nodes.shape[0]
    seg = _norm(nodes[1:] - nodes[:-1])
    seg = jnp.where(jnp.arange(m - 1) < n - 1, seg, 0.0)
    return jnp.concatenate([jnp.cumsum(seg[::-1])[::-1], jnp.zeros((1,), seg.dtype)])


def _advance(key_index, xy, nodes, n, start_xy, switch, world=None, need=None, samples=48):
    """One key-node advance: within ``switch`` of the node, or past it, or (``world`` given) the
    next node in line of sight with ``need`` m of clearance; never beyond ``n - 1``.

    ``start_xy`` (2,) is where the route starts (the segment leading to node 0 starts there)."""
    node = nodes[key_index]
    prev = jnp.where(key_index > 0, nodes[jnp.maximum(key_index - 1, 0)], start_xy)
    close = jnp.sum((xy - node) ** 2) < switch * switch
    a, b = xy - node, node - prev
    past = a[0] * b[0] + a[1] * b[1] > 0.0  # (a dot product would depend on the batch place)
    go = close | past
    if world is not None:
        from jaxnav.dwa.scoring import segment_clearance
        nxt = nodes[jnp.minimum(key_index + 1, nodes.shape[0] - 1)]
        go = go | (segment_clearance(xy, nxt, world, samples) >= need)
    go = (key_index < n - 1) & go
    return jnp.where(go, key_index + 1, key_index)


def route_target(xy, nodes, n, index, origin, lookahead) -> jax.Array:
    """The heading target handed to the DWA (shape=(2,), m): the point ``lookahead`` m along
    the route beyond the robot's projection onto the leg that leads to key node ``index`` (a
    pure-pursuit carrot on the way to the next key node), never beyond the last node; with
    ``lookahead <= 0`` the key node itself (the paper).

    Heading for the node alone leaves a robot that was pushed aside (by a corner taken wide, by an
    obstacle it avoided) on a parallel line; the carrot pulls it back onto the planned path, which
    is also where the generator's obstacles leave room to pass.
    """
    m = nodes.shape[0]
    j = jnp.arange(m)
    prev = jnp.where(index > 0, nodes[jnp.maximum(index - 1, 0)], origin)
    node = nodes[index]
    leg = node - prev
    l2 = jnp.sum(leg * leg)
    rel = xy - prev
    u = jnp.clip((rel[0] * leg[0] + rel[1] * leg[1]) / jnp.maximum(l2, 1e-12), 0.0, 1.0)
    q = prev + u * leg
    # Arc length from q along the route to each node j >= index.
    seg = _norm(jnp.concatenate([jnp.zeros((1, 2), nodes.dtype), nodes[1:] - nodes[:-1]]))
    seg = jnp.where((j > index) & (j < n), seg, 0.0)
    to_node = jnp.where(j >= index, jnp.sqrt(l2) * (1.0 - u) + jnp.cumsum(seg), jnp.inf)
    to_node = jnp.where(j < n, to_node, jnp.inf)
    L = jnp.maximum(lookahead, 0.0)
    # The first node at or beyond the carrot: the carrot lies on the leg that ends there.
    beyond = (j >= index) & (j < n) & (to_node >= L)
    k = jnp.where(jnp.any(beyond), jnp.argmax(beyond), n - 1)
    start = jnp.where(k == index, q, nodes[jnp.maximum(k - 1, 0)])
    start_s = jnp.where(k == index, 0.0, to_node[jnp.maximum(k - 1, 0)])
    end = nodes[k]
    span = to_node[k] - start_s
    f = jnp.clip((L - start_s) / jnp.maximum(span, 1e-9), 0.0, 1.0)
    carrot = jnp.where(jnp.isfinite(to_node[k]), start + f * (end - start), nodes[n - 1])
    return jnp.where(lookahead > 0, carrot, node).astype(jnp.float32)


#: Fractions of the lookahead tried by :func:`visible_target`, farthest first; the last, 0, is
#: the robot's projection onto the route (a hair along it, so that it has a direction).
RETARGET_FRACTIONS = (1.0, 0.75, 0.5, 0.25, 0.0)
#: How much (m) a segment's clearance bound may fall short of the robot radius (or, by a wall, of
#: the robot's own bound) and still count as in sight: about the bound's error on 5 cm sub-cells.
#: A heading target needs a way the DWA can drive, not a proof of one.
RETARGET_TOLERANCE = 0.03


def visible_target(xy, nodes, n, index, origin, lookahead, world: StaticWorld, radius,
                   samples: int = 32) -> jax.Array:
    """The farthest of the carrots at :data:`RETARGET_FRACTIONS` of ``lookahead`` (m) along
    the route (:func:`route_target`) that the robot can drive to in a straight line: the robot
    disc of ``radius`` (m), placed at ``samples`` evenly spaced points of the segment from ``xy``
    to it, clears the static map by the distance-field bound of
    :func:`jaxnav.dwa.scoring.static_clearance`, to within :data:`RETARGET_TOLERANCE` of
    ``min(radius, the robot's own bound)``. None in sight: the full carrot. Shape=(2,), m.

    A robot pushed off its route (by an obstacle it let pass) can stall with its carrot behind
    a pallet: heading for it is blocked, turning away scores worse, and it stands or circles.
    Aiming for the farthest route point it can see leads it around the pallet and back onto the
    route.
    """
    from jaxnav.dwa.scoring import static_clearance
    fr = jnp.asarray(RETARGET_FRACTIONS, jnp.float32)
    lengths = jnp.maximum(lookahead * fr, 1e-3)
    carrots = jax.vmap(lambda L: route_target(xy, nodes, n, index, origin, L))(lengths)
    f = jnp.asarray((np.arange(samples, dtype=np.float32) + 1.0) / samples)  # shape=(S,)
    px = xy[0] + f[None, :] * (carrots[:, 0:1] - xy[0])  # shape=(C, S)
    py = xy[1] + f[None, :] * (carrots[:, 1:2] - xy[1])
    here = static_clearance(xy[0:1], xy[1:2], world)[0]
    need = jnp.minimum(radius, here) - RETARGET_TOLERANCE
    clear = jnp.min(static_clearance(px, py, world), axis=1) >= need  # shape=(C,)
    return jnp.where(jnp.any(clear), carrots[jnp.argmax(clear)], carrots[0])


def approach_speed(pose, nodes, n, index, params: DWAParams, config: DWAConfig,
                   origin=None, obstacles=None, velocity=None) -> jax.Array:
    """The improved DWA's reference speed (m/s, shape ()): how fast the robot at ``pose`` (3,)
    may go on the route ``nodes`` (M, 2; ``n`` real, following node ``index``) and still turn
    where the route turns. The least of:

    - **corners**: the route turns at every node ``j >= index`` before the goal by ``phi_j`` (the
      turns of all nodes within 1.5 m after it summed, so that a corner smoothed into several
      nodes counts once); the robot should reach it no faster than ``v_c = omega_max *
      corner_radius * sin(45 deg) / sin(phi_j / 2)`` (for a right angle, the speed at which the
      turn-rate limit draws an arc of ``corner_radius``), and at route distance ``s_j`` it may go
      as fast as it can brake to that at half the deceleration limit by the time it is within
      ``key_node_switch``: ``sqrt(v_c^2 + a_max * max(s_j - key_node_switch, 0))``;
    - **goal**: the same with a right-angle ``v_c`` at the last node (arrive slowly enough to stop
      on it rather than orbit it);
    - **heading**: turning onto the leg that leads to the current node (from the previous node,
      or the route's origin) from a heading ``e_leg`` off it, at the turn-rate limit, swings the
      robot out by about ``v / omega_max * (1 - cos e_leg)``: keep that within
      ``corner_radius``, ``omega_max * corner_radius / (1 - cos e_leg)``; with the node itself
      behind the robot (bearing error ``>= 90 deg``) 0, i.e. turn in place first;
    - **caution** (with ``obstacles``, the sensed :class:`jaxnav.dwa.Obstacles`, and the robot's
      ``velocity`` (2,)): a moving obstacle is a threat when, both going on as they are (the
      robot along its heading at its speed, at least ``caution_speed``), they would come within
      0.5 m beyond their radii in the next 6 s; the robot then slows to ``caution_speed`` by the
      time the gap between them is ``caution_gap`` (braking at half the limit, as at corners):
      ``sqrt(caution_speed^2 + a_max * max(gap - caution_gap, 0))``. A slow robot turns tighter
      and stops shorter: it can still step aside when a weaving obstacle swings across.

    Finite everywhere; at most ``v_max``.
    """
    from jaxnav.dwa.dynamics import wrap_angle

    def angle(d):  # heading of vectors (..., 2); 0 for a zero vector
        return jnp.arctan2(d[..., 1], d[..., 0] + jnp.where(_norm(d) > 0, 0.0, 1.0))

    xy = pose[:2]
    m = nodes.shape[0]
    j = jnp.arange(m)
    origin = xy if origin is None else origin
    route_in = nodes - jnp.concatenate([origin[None], nodes[:-1]])  # (M, 2): leg into node j
    # As driven: the robot's own leg to the current node replaces the route's.
    leg_in = jnp.where((j == index)[:, None], nodes - xy[None], route_in)
    leg_out = jnp.concatenate([nodes[1:] - nodes[:-1], jnp.zeros((1, 2), nodes.dtype)])
    ahead = (j >= index) & (j < n - 1)  # corners still to come (not the goal)
    real = ahead & (_norm(leg_out) > 0) & (_norm(leg_in) > 0)
    turn = jnp.where(real, wrap_angle(angle(leg_out) - angle(leg_in)), 0.0)  # signed, rad
    s = jnp.cumsum(jnp.where(j >= index, _norm(leg_in), 0.0))  # (M,), m: route distance to j
    near = (s[None, :] >= s[:, None]) & (s[None, :] < s[:, None] + 1.5)  # (j, k): k just after j
    phi = jnp.minimum(jnp.abs(jnp.sum(jnp.where(near, turn[None, :], 0.0), axis=1)), jnp.pi)
    phi = jnp.where(j == n - 1, 0.5 * jnp.pi, phi)  # the goal: arrive as at a right angle
    sin_half = jnp.sqrt(jnp.maximum(0.5 * (1.0 - jnp.cos(phi)), 1e-6))  # sin(phi / 2)
    v_c = config.omega_max * params.corner_radius * (math.sqrt(0.5) / sin_half)
    brake = config.a_max * jnp.maximum(s - params.key_node_switch, 0.0)  # v^2 at a_max / 2
    v_route = jnp.min(jnp.where((j >= index) & (j < n), jnp.sqrt(v_c * v_c + brake), jnp.inf))
    # Heading: turning onto the route leg that leads to the current node at the turn-rate limit
    # swings the robot out by about v / omega_max * (1 - cos e_leg): keep that within
    # corner_radius. With the node behind the robot, turn in place first.
    e_leg = wrap_angle(angle(route_in[index]) - pose[2])
    v_align = config.omega_max * params.corner_radius / jnp.maximum(1.0 - jnp.cos(e_leg), 1e-6)
    e_node = wrap_angle(angle(nodes[index] - xy) - pose[2])
    v_head = jnp.where(jnp.abs(e_node) < 0.5 * jnp.pi, v_align, 0.0)
    v = jnp.minimum(v_route, v_head)
    if obstacles is not None:
        v = jnp.minimum(v, caution_speed(pose, velocity, obstacles, params, config))
    return jnp.minimum(v, config.v_max).astype(jnp.float32)


#: s without progress before :func:`step_aside_target` takes over the heading target; m/s the
#: robot may go while it steps aside; m beyond both radii it stands off the agent's way.
STEP_ASIDE_AFTER_S = 4.0
STEP_ASIDE_SPEED = 0.4
STEP_ASIDE_GAP_M = 1.2
#: m beyond both radii within which a stopped agent may be waiting for the robot.
STEP_ASIDE_REACH_M = 2.0


def step_aside_target(xy, sensed, tracked_velocity, world: StaticWorld, config: DWAConfig):
    """Where to step out of the way of an agent that has stopped for the robot. Returns
    ``(found (), point (2,) m)``.

    The agent is the nearest sensed obstacle that stands still and has the robot within
    :data:`STEP_ASIDE_REACH_M` beyond both radii ahead of it along ``u``, the velocity the robot
    last saw it move with (``tracked_velocity``) or, never seen moving (it stopped out of sight),
    straight at the robot: an agent that holds for the robot would walk on through where the
    robot stands. The point lies beside the agent's way, ``radius + robot radius +``
    :data:`STEP_ASIDE_GAP_M` from the agent across ``u``, on the robot's side if the robot's disc
    fits there by the distance field, else on the other side; none fits: not found.
    """
    from jaxnav.dwa.scoring import static_clearance
    c, v, r = sensed.position, sensed.velocity, sensed.radius
    still = v[:, 0] ** 2 + v[:, 1] ** 2 <= 1e-6
    d = xy[None, :] - c  # (K, 2): from the agent to the robot
    dist = jnp.sqrt(d[:, 0] ** 2 + d[:, 1] ** 2)
    seen = (tracked_velocity[:, 0] ** 2 + tracked_velocity[:, 1] ** 2 > 1e-6)[:, None]
    u = jnp.where(seen, tracked_velocity, d)
    un = jnp.sqrt(u[:, 0] ** 2 + u[:, 1] ** 2)
    ahead = d[:, 0] * u[:, 0] + d[:, 1] * u[:, 1] > 0
    reach = r + config.robot_radius + STEP_ASIDE_REACH_M
    waiting = sensed.mask & still & (un > 1e-6) & ahead & (dist < reach)
    j = jnp.argmin(jnp.where(waiting, dist, jnp.inf))
    uj = u[j] / jnp.maximum(un[j], 1e-6)
    perp = jnp.stack([-uj[1], uj[0]])
    side = jnp.where(d[j, 0] * perp[0] + d[j, 1] * perp[1] >= 0, 1.0, -1.0)
    off = r[j] + config.robot_radius + STEP_ASIDE_GAP_M
    mine = c[j] + side * off * perp
    other = c[j] - side * off * perp
    fits = static_clearance(jnp.stack([mine[0], other[0]]), jnp.stack([mine[1], other[1]]),
                            world) >= config.robot_radius + config.hard_margin
    spot = jnp.where(fits[0], mine, other)
    return jnp.any(waiting) & jnp.any(fits), spot.astype(jnp.float32)


#: Route points (m ahead) that :func:`give_way_speed` tests against obstacles' paths.
GIVE_WAY_AHEAD_M = tuple(0.25 * k for k in range(1, 25))
#: m beyond both radii that an obstacle's way spans to either side of its path.
GIVE_WAY_CORRIDOR_M = 0.1
#: s an obstacle's path is followed ahead; m/s the robot is assumed to cross at, at least.
GIVE_WAY_HORIZON_S = 8.0
GIVE_WAY_CROSS_SPEED = 0.5


def give_way_speed(xy, velocity, nodes, n, index, origin, obstacles, params: DWAParams,
                   config: DWAConfig) -> jax.Array:
    """The fastest the robot may go (m/s, shape ()) to stop short of the first route point
    ahead (:data:`GIVE_WAY_AHEAD_M`) that lies in a moving obstacle's way while it passes.

    An obstacle at ``c`` moving at ``u`` sweeps the corridor within ``radius + robot radius +``
    :data:`GIVE_WAY_CORRIDOR_M` of its path ``c + u t``, ``0 <= t <=``
    :data:`GIVE_WAY_HORIZON_S`. A route point ``s`` m ahead inside it is a conflict when the
    obstacle gets there before the robot, at no less than :data:`GIVE_WAY_CROSS_SPEED`, would
    be through it; the robot then keeps ``caution_speed`` until ``buffer`` m before the point
    (``buffer`` = the corridor's half-width along the route) and stops there:
    ``sqrt(2 a_max max(s - buffer, 0))``, floored at 0.
    """
    ahead = jnp.asarray(GIVE_WAY_AHEAD_M, jnp.float32)
    pts = jax.vmap(lambda L: route_target(xy, nodes, n, index, origin, L))(ahead)  # (J, 2)
    s = jnp.sqrt(jnp.sum((pts - xy[None, :]) ** 2, axis=-1))  # (J,)
    c, u = obstacles.position, obstacles.velocity  # (K, 2)
    speed2 = u[:, 0] * u[:, 0] + u[:, 1] * u[:, 1]
    moving = obstacles.mask & (speed2 > 1e-4)
    rel_x = pts[None, :, 0] - c[:, None, 0]  # (K, J)
    rel_y = pts[None, :, 1] - c[:, None, 1]
    t_at = jnp.clip((rel_x * u[:, None, 0] + rel_y * u[:, None, 1])
                    / jnp.maximum(speed2, 1e-9)[:, None], 0.0, GIVE_WAY_HORIZON_S)
    ex = rel_x - t_at * u[:, None, 0]
    ey = rel_y - t_at * u[:, None, 1]
    half = (obstacles.radius + config.robot_radius + GIVE_WAY_CORRIDOR_M)[:, None]  # (K, 1)
    inside = ex * ex + ey * ey < half * half
    v_cross = jnp.maximum(jnp.abs(velocity[0]), GIVE_WAY_CROSS_SPEED)
    clear_t = (s[None, :] + 2.0 * half) / v_cross  # the robot through the corridor
    conflict = moving[:, None] & inside & (t_at < clear_t) & (t_at < GIVE_WAY_HORIZON_S)
    stop_at = jnp.maximum(s[None, :] - half, 0.0)
    v = jnp.sqrt(2.0 * config.a_max * stop_at)
    return jnp.min(jnp.where(conflict, v, config.v_max))


def caution_speed(pose, velocity, obstacles, params: DWAParams, config: DWAConfig,
                  lookahead_s: float = 6.0, corridor_m: float = 0.5) -> jax.Array:
    """The caution limit of :func:`approach_speed` (m/s, shape ())."""
    xy = pose[:2]
    speed = jnp.maximum(jnp.abs(velocity[0]), params.caution_speed)
    u_r = speed * jnp.stack([jnp.cos(pose[2]), jnp.sin(pose[2])])
    rel_p = obstacles.position - xy[None, :]  # shape=(K, 2)
    rel_v = obstacles.velocity - u_r[None, :]
    vv = jnp.sum(rel_v * rel_v, axis=-1)
    t_star = jnp.clip(-jnp.sum(rel_p * rel_v, axis=-1) / jnp.maximum(vv, 1e-9), 0.0, lookahead_s)
    miss = _norm(rel_p + t_star[:, None] * rel_v)  # shape=(K,), m: closest approach
    reach = obstacles.radius + config.robot_radius
    moving = jnp.sum(obstacles.velocity ** 2, axis=-1) > 1e-6
    threat = obstacles.mask & moving & (miss < reach + corridor_m)
    gap = _norm(rel_p) - reach
    v = jnp.sqrt(params.caution_speed ** 2
                 + config.a_max * jnp.maximum(gap - params.caution_gap, 0.0))
    return jnp.min(jnp.where(threat, v, jnp.inf), initial=jnp.inf)


#: Where :func:`blind_corner_speed` looks: route points this far ahead (m), and beside each,
#: this far to either side (m).
BLIND_AHEAD_M = (0.5, 1.0, 1.5, 2.0, 2.5, 3.0)
BLIND_SIDE_M = (1.5,)
#: m of free space at a side point that could hold a person (the smallest agent radius).
BLIND_FREE_M = 0.25
#: m before the point where a hidden side meets the route by which the robot must be able to
#: stop: its radius and the largest agent's.
BLIND_STOP_BUFFER_M = 1.0


def blind_corner_speed(xy, nodes, n, index, origin, world: StaticWorld, blocked_right,
                       resolution, params: DWAParams, config: DWAConfig,
                       rows: int | None = None) -> jax.Array:
    """The fastest the robot may go (m/s, shape ()) so that it can stop before every route
    point ahead (:data:`BLIND_AHEAD_M`) beside which lies free space it cannot see: a point
    :data:`BLIND_SIDE_M` to the side of the route there, free by the distance field
    (:data:`BLIND_FREE_M`) and out of the robot centre's line of sight, is a side aisle from
    which a person or forklift may step out. From the point ``s`` m ahead the robot must stop
    :data:`BLIND_STOP_BUFFER_M` short, braking at ``a_max``: ``sqrt(caution_speed^2 + 2 a_max
    max(s - buffer, 0))``; ``v_max`` where nothing is hidden. ``rows``: the line-of-sight
    window (:func:`sight_rows`; None scans every row)."""
    from jaxnav.dwa.scoring import static_clearance
    ahead = jnp.asarray(BLIND_AHEAD_M, jnp.float32)
    pts = jax.vmap(lambda L: route_target(xy, nodes, n, index, origin, L))(ahead)  # (J, 2)
    nxt = jax.vmap(lambda L: route_target(xy, nodes, n, index, origin, L))(ahead + 0.1)
    d = nxt - pts
    dn = jnp.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1])
    u = jnp.where(dn[:, None] > 1e-6, d / jnp.maximum(dn, 1e-6)[:, None], 0.0)
    normal = jnp.stack([-u[:, 1], u[:, 0]], axis=-1)  # (J, 2)
    side = jnp.asarray([s * m for s in BLIND_SIDE_M for m in (1.0, -1.0)], jnp.float32)
    probes = pts[:, None, :] + side[None, :, None] * normal[:, None, :]  # (J, S, 2)
    flat = probes.reshape(-1, 2)
    free = static_clearance(flat[:, 0], flat[:, 1], world) >= BLIND_FREE_M
    hidden = free & ~sees(xy, flat, blocked_right, resolution, rows)
    hidden = jnp.any(hidden.reshape(probes.shape[:2]), axis=1) & (dn > 1e-6)  # (J,)
    s = jnp.sqrt(jnp.sum((pts - xy[None, :]) ** 2, axis=-1))  # straight-line, <= route arc
    v = jnp.sqrt(params.caution_speed ** 2
                 + 2.0 * config.a_max * jnp.maximum(s - BLIND_STOP_BUFFER_M, 0.0))
    return jnp.min(jnp.where(hidden, v, config.v_max))


@functools.lru_cache(maxsize=64)
def _takes_speed_limit(controller) -> bool:
    """Whether a controller accepts ``speed_limit=`` (``dwa_step`` does)."""
    import inspect
    try:
        return "speed_limit" in inspect.signature(controller).parameters
    except (TypeError, ValueError):
        return False


def static_clearance_at(xy, episode: EpisodeBatch):
    """Exact disc clearance (m) of the robot at ``xy`` (2,) to the static map."""
    return exact_static_distance(xy, episode.blocked_left, episode.blocked_right,
                                 episode.resolution) - episode.robot_radius


def clearances_at(xy, t, episode: EpisodeBatch, agents: AgentState | None = None, dt=0.1):
    """Disc clearance (m) to the static map and to the obstacles present at time ``t``
    (route agents placed by ``agents``), at that instant."""
    tr = episode.tracks
    gaps = obstacle_gaps(xy, obstacle_positions(tr, t, agents, dt), tr.radius,
                         obstacles_present(tr, t, agents, dt))
    return static_clearance_at(xy, episode), jnp.min(gaps, initial=jnp.inf) - episode.robot_radius


def obstacle_row(episode: EpisodeBatch, t, agents: AgentState, dt) -> jax.Array:
    """Obstacle centres ``(K, 2)`` m at ``t``, NaN while absent (a row of ``obstacle_rows``)."""
    tr = episode.tracks
    pos = obstacle_positions(tr, t, agents, dt)
    return jnp.where(obstacles_present(tr, t, agents, dt)[:, None], pos, jnp.nan)


def _goal_tolerance(params: DWAParams, episode: EpisodeBatch):
    return jnp.where(episode.goal_tolerance > 0, episode.goal_tolerance, params.goal_tolerance)


def init_carry(params: DWAParams, config: DWAConfig, episode: EpisodeBatch) -> SimCarry:
    """The state at t = 0 (already done if the start touches an obstacle or is at the goal)."""
    episode = jax.tree.map(jnp.asarray, episode)
    start = jnp.asarray(episode.start, jnp.float32)
    xy = start[:2]
    agents = initial_agents(episode.tracks)
    static, obst = clearances_at(xy, jnp.float32(0.0), episode, agents, config.dt)
    at_goal = _norm(xy - episode.goal) <= _goal_tolerance(params, episode)
    reason = jnp.where(jnp.minimum(static, obst) < 0, COLLISION,
                       jnp.where(at_goal, GOAL, RUNNING)).astype(jnp.int32)
    nodes = jnp.asarray(episode.key_nodes, jnp.float32)
    n = jnp.asarray(episode.n_key_nodes, jnp.int32)
    suffix = route_suffix(nodes, n)
    remaining = _norm(xy - nodes[0]) + suffix[0]
    f0 = jnp.float32(0.0)
    return SimCarry(k=jnp.int32(0), robot=RobotState(start, jnp.zeros(2, jnp.float32)),
                    key_index=jnp.int32(0), done=reason != RUNNING, reason=reason,
                    path_length=f0, min_static=static, min_obstacle=obst, cum_domega=f0,
                    cum_dheading=f0, recovering_steps=jnp.int32(0), best_remaining=remaining,
                    last_progress_t=f0, max_stall=f0, key_nodes=nodes, n_key_nodes=n,
                    route_origin=xy, replans=jnp.int32(0),
                    recovery_modes=jnp.zeros(4, jnp.int32), agents=agents,
                    at_fault=static < 0,
                    tracked_velocity=jnp.zeros_like(episode.tracks.p0, jnp.float32))


def _row(carry: SimCarry, dt: float):
    t = carry.k.astype(jnp.float32) * dt
    return jnp.concatenate([t[None], carry.robot.pose, carry.robot.velocity])


def sim_step(params: DWAParams, config: DWAConfig, episode: EpisodeBatch, carry: SimCarry,
             max_steps: int, options: SimOptions = SimOptions()):
    """One control step of one episode. Returns ``(carry, (row (6,), row_valid (), obstacles
    (K, 2)))``: the new trajectory row and the obstacle centres then (NaN while absent); a done
    episode (or one at ``max_steps``) comes back unchanged with ``row_valid`` False."""
    from jaxnav.dwa import dwa_step, integrate
    controller = options.controller or dwa_step
    episode = jax.tree.map(jnp.asarray, episode)
    dt = config.dt
    active = ~carry.done & (carry.k < max_steps)
    pose = carry.robot.pose
    xy = pose[:2]
    nodes, n = carry.key_nodes, carry.n_key_nodes
    i = carry.key_index
    world = episode.world if options.line_of_sight else None
    need = config.robot_radius + params.safety_distance
    for _ in range(options.key_node_advances):
        i = _advance(i, xy, nodes, n, carry.route_origin, params.key_node_switch, world, need,
                     options.los_samples)
    t = carry.k.astype(jnp.float32) * dt
    agents = carry.agents
    los = options.sensing == "line_of_sight"
    rows = episode.sight_rows.shape[-1]
    sensed = sense(episode.tracks, t, xy, config.sensor_range, agents, dt,
                   episode.blocked_right if los else None, episode.resolution if los else None,
                   rows)
    vel2 = sensed.velocity[:, 0] ** 2 + sensed.velocity[:, 1] ** 2
    tracked = jnp.where((sensed.mask & (vel2 > 1e-6))[:, None], sensed.velocity,
                        carry.tracked_velocity)
    # The carrot stays beyond the rollouts' ends (the heading term looks back from there).
    ahead = params.lookahead + jnp.abs(carry.robot.velocity[0]) * (config.horizon * dt)
    lookahead = jnp.where(params.lookahead > 0, ahead, 0.0)
    target = route_target(xy, nodes, n, i, carry.route_origin, lookahead)
    if options.stall_retarget_s is not None:
        # Only with a carrot (lookahead > 0): the paper's rule (the key node itself) is kept.
        stalled = (t - carry.last_progress_t >= options.stall_retarget_s) & (lookahead > 0)
        seen = visible_target(xy, nodes, n, i, carry.route_origin, lookahead, episode.world,
                              config.robot_radius, options.retarget_samples)
        target = jnp.where(stalled, seen, target)
    aside = jnp.bool_(False)
    if config.step_aside:
        aside, spot = step_aside_target(xy, sensed, tracked, episode.world, config)
        aside = aside & (t - carry.last_progress_t >= STEP_ASIDE_AFTER_S)
        target = jnp.where(aside, spot, target)
    if config.heading_to_key_node and _takes_speed_limit(controller):
        limit = approach_speed(pose, nodes, n, i, params, config, carry.route_origin, sensed,
                               carry.robot.velocity)
        if config.give_way:
            limit = jnp.minimum(limit, give_way_speed(xy, carry.robot.velocity, nodes, n, i,
                                                      carry.route_origin, sensed, params, config))
        if config.blind_corner_caution:
            limit = jnp.minimum(limit, blind_corner_speed(
                xy, nodes, n, i, carry.route_origin, episode.world, episode.blocked_right,
                episode.resolution, params, config, rows))
        limit = jnp.where(aside, jnp.maximum(limit, STEP_ASIDE_SPEED), limit)
        out = controller(params, config, carry.robot, target, episode.goal, episode.world,
                         sensed, speed_limit=limit)
    else:
        out = controller(params, config, carry.robot, target, episode.goal, episode.world,
                         sensed)
    v, omega = out.control[0], out.control[1]
    new_pose = integrate(pose, v, omega, dt)
    k1 = carry.k + 1
    t1 = k1.astype(jnp.float32) * dt
    new_xy = new_pose[:2]
    # Agents decide with the robot where it was at the start of the step.
    hold = yield_holds(episode.tracks, t, agents, xy, episode.robot_radius, dt)
    agents1 = AgentState(agents.held_steps + hold.astype(jnp.int32), ~hold)
    static = static_clearance_at(new_xy, episode)
    swept = swept_obstacle_gaps(xy, new_xy, v, omega, t, dt, episode.tracks, agents, hold)
    obst = jnp.min(swept, initial=jnp.inf) - episode.robot_radius
    reached = _norm(new_xy - episode.goal) <= _goal_tolerance(params, episode)
    collided = jnp.minimum(static, obst) < 0
    at_fault = collided & ((static < 0) | (jnp.abs(carry.robot.velocity[0]) > AT_FAULT_SPEED))
    timeout = k1 >= episode.step_limit
    reason = jnp.where(collided, COLLISION,
                       jnp.where(reached, GOAL, jnp.where(timeout, TIMEOUT, RUNNING)))
    suffix = route_suffix(nodes, n)
    remaining = _norm(new_xy - nodes[i]) + suffix[i]
    progressed = remaining < carry.best_remaining - options.stuck_progress_m
    last_t = jnp.where(progressed, t1, carry.last_progress_t)
    mode = getattr(out, "recovery_mode", None)
    modes = carry.recovery_modes
    if mode is not None:
        modes = modes + (jnp.arange(4) == mode).astype(jnp.int32) * out.recovering.astype(
            jnp.int32)
    new = SimCarry(
        k=k1, robot=RobotState(new_pose, out.control.astype(jnp.float32)), key_index=i,
        done=reason != RUNNING, reason=reason.astype(jnp.int32),
        path_length=carry.path_length + _norm(new_xy - xy),
        min_static=jnp.minimum(carry.min_static, static),
        min_obstacle=jnp.minimum(carry.min_obstacle, obst),
        cum_domega=carry.cum_domega + jnp.abs(omega - carry.robot.velocity[1]),
        cum_dheading=carry.cum_dheading + jnp.abs(omega) * dt,
        recovering_steps=carry.recovering_steps + out.recovering.astype(jnp.int32),
        best_remaining=jnp.where(progressed, remaining, carry.best_remaining),
        last_progress_t=last_t, max_stall=jnp.maximum(carry.max_stall, t1 - last_t),
        key_nodes=nodes, n_key_nodes=n, route_origin=carry.route_origin, replans=carry.replans,
        recovery_modes=modes, agents=agents1, at_fault=at_fault, tracked_velocity=tracked)
    carry = jax.tree.map(lambda a, b: jnp.where(active, a, b), new, carry)
    return carry, (_row(carry, dt), active, obstacle_row(episode, carry.k.astype(jnp.float32) * dt,
                                                         carry.agents, dt))


def finish_episode(params, config, episode, carry: SimCarry, options: SimOptions, rows=None,
                   valid=None, obstacle_rows=None) -> EpisodeOutput:
    """The :class:`EpisodeOutput` of an episode whose last state is ``carry`` (with its
    trajectory ``rows``, ``valid`` and ``obstacle_rows`` when kept)."""
    dt = config.dt
    truncated = ~carry.done
    reason = jnp.where(truncated, TIMEOUT, carry.reason).astype(jnp.int32)
    t_end = carry.k.astype(jnp.float32) * dt
    stuck = (reason == TIMEOUT) & (t_end - carry.last_progress_t >= options.stuck_window_s)
    return EpisodeOutput(
        success=reason == GOAL, collision=reason == COLLISION, reason=reason,
        travel_time=t_end, path_length=carry.path_length,
        min_clearance=jnp.minimum(carry.min_static, carry.min_obstacle),
        min_static_clearance=carry.min_static, min_obstacle_clearance=carry.min_obstacle,
        steps=carry.k, cumulative_abs_domega=carry.cum_domega,
        cumulative_abs_dheading=carry.cum_dheading, stuck=stuck, max_stall_s=carry.max_stall,
        recovering_steps=carry.recovering_steps,
        final_goal_distance=_norm(carry.robot.pose[:2] - jnp.asarray(episode.goal)),
        truncated=truncated, replans=carry.replans,
        recovery_turn_steps=carry.recovery_modes[1],
        recovery_back_off_steps=carry.recovery_modes[2],
        recovery_wait_steps=carry.recovery_modes[3],
        collision_at_fault=(reason == COLLISION) & carry.at_fault, trajectory=rows,
        trajectory_valid=valid, obstacle_rows=obstacle_rows)


def run_episode(params: DWAParams, config: DWAConfig, episode: EpisodeBatch, max_steps: int,
                options: SimOptions = SimOptions(), keep_trajectory: bool = True
                ) -> EpisodeOutput:
    """Simulate one episode for up to ``max_steps`` control steps (static).

    Args:
        params: traced DWA parameters (scalars).
        config: static DWA configuration (its robot radius and limits are the robot's).
        episode: one episode of an :class:`EpisodeBatch` (no leading axis).
        max_steps: static scan length; an episode still running then is ``truncated`` (reason
            timeout). Use :func:`steps_for` to cover the time limits.
        options: static :class:`SimOptions`.
        keep_trajectory: static; False drops the ``(max_steps+1, 6)`` trajectory (None fields).
    """
    episode = jax.tree.map(jnp.asarray, episode)  # NumPy leaves work eagerly too
    carry0 = init_carry(params, config, episode)
    dt = config.dt

    def body(carry, _):
        carry, ys = sim_step(params, config, episode, carry, max_steps, options)
        return carry, (ys if keep_trajectory else None)

    if not options.early_exit:
        carry, ys = jax.lax.scan(body, carry0, None, length=max_steps)
        rows, valid, orows = ys if keep_trajectory else (None, None, None)
    else:
        s = options.block_steps
        n_blocks = -(-max_steps // s)
        k = episode.tracks.kind.shape[-1]
        buf = (jnp.zeros((n_blocks * s, 6), jnp.float32), jnp.zeros((n_blocks * s,), bool),
               jnp.zeros((n_blocks * s, k, 2), jnp.float32))

        def cond(state):
            b, carry, _ = state
            return (b < n_blocks) & ~carry.done

        def block(state):
            b, carry, buf = state
            carry, ys = jax.lax.scan(body, carry, None, length=s)
            if keep_trajectory:
                buf = tuple(jax.lax.dynamic_update_slice(x, y, (b * s,) + (0,) * (y.ndim - 1))
                            for x, y in zip(buf, ys))
            return b + 1, carry, buf

        _, carry, buf = jax.lax.while_loop(cond, block, (jnp.int32(0), carry0, buf))
        rows, valid, orows = ((buf[0][:max_steps], buf[1][:max_steps], buf[2][:max_steps])
                              if keep_trajectory else (None, None, None))
        if keep_trajectory:
            # Rows of blocks never run are zeros; fill them with the frozen final state.
            ran = jnp.arange(max_steps) < carry.k
            rows = jnp.where(ran[:, None], rows, _row(carry, dt)[None, :])
            orows = jnp.where(ran[:, None, None], orows, _final_obstacles(episode, carry, dt)[None])
    if keep_trajectory:
        rows = jnp.concatenate([_row(carry0, dt)[None], rows])
        valid = jnp.concatenate([jnp.ones((1,), bool), valid])
        orows = jnp.concatenate([_final_obstacles(episode, carry0, dt)[None], orows])
    return finish_episode(params, config, episode, carry, options, rows, valid, orows)


def _final_obstacles(episode, carry: SimCarry, dt):
    return obstacle_row(episode, carry.k.astype(jnp.float32) * dt, carry.agents, dt)


# ------------------------------------------------------------------------------- batches
def simulate_batch(params: DWAParams, config: DWAConfig, batch: EpisodeBatch, max_steps: int,
                   options: SimOptions = SimOptions(), keep_trajectory: bool = False
                   ) -> EpisodeOutput:
    """:func:`run_episode` vmapped over the E episodes of ``batch``; one parameter set."""
    return jax.vmap(lambda ep: run_episode(params, config, ep, max_steps, options,
                                           keep_trajectory))(batch)


def simulate_sweep(params: DWAParams, config: DWAConfig, batch: EpisodeBatch, max_steps: int,
                   options: SimOptions = SimOptions(), keep_trajectory: bool = False
                   ) -> EpisodeOutput:
    """P parameter sets (leaves with a leading axis P) x E episodes: outputs ``(P, E, ...)``."""
    return jax.vmap(lambda p: simulate_batch(p, config, batch, max_steps, options,
                                             keep_trajectory))(params)


_STATIC = ("config", "max_steps", "options", "keep_trajectory")
#: Jitted outermost boundaries (config, max_steps, options, keep_trajectory static).
run_episode_jit = jax.jit(run_episode, static_argnames=_STATIC)
simulate_batch_jit = jax.jit(simulate_batch, static_argnames=_STATIC)
simulate_sweep_jit = jax.jit(simulate_sweep, static_argnames=_STATIC)


@functools.lru_cache(maxsize=32)
def _block_fns(config: DWAConfig, max_steps: int, options: SimOptions, keep_trajectory: bool):
    """Jitted pieces of a host-driven run (:func:`run_blocks`); every leaf leads with E."""
    s = options.block_steps

    def init(params, batch):
        return jax.vmap(lambda e: init_carry(params, config, e))(batch)

    def block(params, batch, carry):
        def one(e, c):
            def body(c, _):
                c, ys = sim_step(params, config, e, c, max_steps, options)
                return c, (ys if keep_trajectory else None)
            return jax.lax.scan(body, c, None, length=s)
        return jax.vmap(one)(batch, carry)

    def finish(params, batch, carry):
        return jax.vmap(lambda e, c: finish_episode(params, config, e, c, options))(batch, carry)

    def frozen(batch, carry):  # the trajectory row and obstacle centres of each final state
        return jax.vmap(lambda e, c: (_row(c, config.dt),
                                      _final_obstacles(e, c, config.dt)))(batch, carry)

    return jax.jit(init), jax.jit(block), jax.jit(finish), jax.jit(frozen)


def run_blocks(params: DWAParams, config: DWAConfig, batch: EpisodeBatch, max_steps: int, *,
               options: SimOptions = SimOptions(), keep_trajectory: bool = False,
               between_blocks: Callable | None = None) -> EpisodeOutput:
    """E episodes run ``options.block_steps`` control steps at a time, the host in between;
    NumPy outputs, the same as :func:`simulate_batch` (with early exit) when nothing intervenes.

    ``between_blocks(carry, t)``, called after every block while an episode is running, gets the
    batched :class:`SimCarry` as NumPy arrays and the simulated time ``t`` (s) at the block's end,
    and returns a carry to continue from (or None: unchanged). Replanning rewrites the route
    (``key_nodes``, ``n_key_nodes``, ``route_origin``, ``key_index``) of some episodes there.
    Stops when every episode is done or ``max_steps`` have run.
    """
    init, block, finish, frozen = _block_fns(config, int(max_steps), options,
                                             bool(keep_trajectory))
    s = options.block_steps
    n_blocks = -(-int(max_steps) // s)
    carry = init(params, batch)
    carry0 = jax.tree.map(np.asarray, carry)
    parts = []
    for b in range(n_blocks):
        carry, ys = block(params, batch, carry)
        if keep_trajectory:
            parts.append(jax.tree.map(np.asarray, ys))
        done = np.asarray(carry.done) | (np.asarray(carry.k) >= max_steps)
        if done.all() or b == n_blocks - 1:
            break
        if between_blocks is not None:
            new = between_blocks(jax.tree.map(np.asarray, carry), float((b + 1) * s * config.dt))
            if new is not None:
                carry = new
    out = jax.tree.map(np.asarray, finish(params, batch, carry))
    if not keep_trajectory:
        return out
    e = int(np.shape(batch.start)[0])
    k = int(np.shape(batch.tracks.kind)[1])
    rows = np.zeros((e, n_blocks * s, 6), np.float32)
    valid = np.zeros((e, n_blocks * s), bool)
    orows = np.zeros((e, n_blocks * s, k, 2), np.float32)
    ran = sum(p[1].shape[1] for p in parts)
    rows[:, :ran] = np.concatenate([p[0] for p in parts], axis=1)
    valid[:, :ran] = np.concatenate([p[1] for p in parts], axis=1)
    orows[:, :ran] = np.concatenate([p[2] for p in parts], axis=1)
    rows, valid, orows = rows[:, :max_steps], valid[:, :max_steps], orows[:, :max_steps]
    final, final_obst = jax.tree.map(np.asarray, frozen(batch, carry))
    stepped = np.arange(max_steps)[None, :] < np.asarray(carry.k)[:, None]  # shape=(E, S)
    rows = np.where(stepped[..., None], rows, final[:, None, :])
    orows = np.where(stepped[..., None, None], orows, final_obst[:, None])
    first, first_obst = jax.tree.map(np.asarray, frozen(batch, carry0))
    rows = np.concatenate([first[:, None, :], rows], axis=1)
    orows = np.concatenate([first_obst[:, None], orows], axis=1)
    valid = np.concatenate([np.ones((e, 1), bool), valid], axis=1)
    return out._replace(trajectory=rows, trajectory_valid=valid, obstacle_rows=orows)


def pad_chunk(chunk: EpisodeBatch, size: int) -> EpisodeBatch:
    n = chunk.start.shape[0]
    if n == size:
        return chunk
    idx = np.concatenate([np.arange(n), np.full(size - n, n - 1)])
    return jax.tree.map(lambda x: np.asarray(x)[idx], chunk)


def run_chunked(params: DWAParams, config: DWAConfig, batch: EpisodeBatch, max_steps: int, *,
                chunk_size: int = 256, options: SimOptions = SimOptions(early_exit=True),
                keep_trajectory: bool = False, sweep: bool = False,
                pad_chunks: bool = False) -> EpisodeOutput:
    """Run a batch through the jitted simulator in fixed-size chunks; NumPy outputs.

    Every chunk has ``min(chunk_size, E)`` episodes (``chunk_size`` with ``pad_chunks``; the
    last is padded by repeating an episode), so one compilation serves them all and device memory
    is bounded by the chunk. With ``sweep``, ``params`` leaves carry a leading axis P and outputs
    are ``(P, E, ...)``.
    """
    e = int(np.shape(batch.start)[0])
    size = int(chunk_size) if pad_chunks else max(1, min(int(chunk_size), e))
    fn = simulate_sweep_jit if sweep else simulate_batch_jit
    axis = 1 if sweep else 0
    outs = []
    for lo in range(0, e, size):
        idx = np.arange(lo, min(lo + size, e))
        chunk = batch.take(idx)
        out = fn(params, config, pad_chunk(chunk, size), max_steps=max_steps, options=options,
                 keep_trajectory=keep_trajectory)
        keep = np.arange(len(idx))
        outs.append(jax.tree.map(lambda x, keep=keep: np.take(np.asarray(x), keep, axis=axis),
                                 out))
    return jax.tree.map(lambda *xs: np.concatenate(xs, axis=axis), *outs)
