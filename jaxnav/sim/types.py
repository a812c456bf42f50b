"""What the episode simulator passes around: its static options, the padded batch of episodes,
the scan carry of one episode and what an episode returns (``docs/architecture.md``)."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import jax
import numpy as np

from jaxnav.dwa.types import RobotState, StaticWorld
from jaxnav.errors import ConfigError
from jaxnav.sim.obstacles import (
    AgentState,
    ObstacleTracks,
)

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
    # (docs/architecture.md, the step; None = never)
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
