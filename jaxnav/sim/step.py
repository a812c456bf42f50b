"""One control step of one episode (:func:`sim_step`), its start (:func:`init_carry`) and its
end (:func:`finish_episode`): key node, sense, decide, move, check, at the control instants and
between them (``docs/architecture.md`` describes the step).

Trajectory rows ``(t, x, y, theta, v, omega)``: row ``k`` at ``t = k dt`` holds the pose then and
the control applied over ``[t - dt, t]`` (row 0 has velocity 0).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

from jaxnav.dwa.types import DWAConfig, DWAParams, RobotState
from jaxnav.sim.clearance import exact_static_distance
from jaxnav.sim.obstacle_clearance import obstacle_gaps, swept_obstacle_gaps
from jaxnav.sim.obstacles import (
    AgentState,
    initial_agents,
    obstacle_positions,
    obstacles_present,
    sense,
    yield_holds,
)
from jaxnav.sim.route_following import (
    advance_key_node,
    route_suffix,
    route_target,
    safe_norm,
    visible_target,
)
from jaxnav.sim.rules import (
    STEP_ASIDE_AFTER_S,
    STEP_ASIDE_SPEED,
    approach_speed,
    blind_corner_speed,
    give_way_speed,
    step_aside_target,
)
from jaxnav.sim.types import (
    AT_FAULT_SPEED,
    COLLISION,
    GOAL,
    RUNNING,
    TIMEOUT,
    EpisodeBatch,
    EpisodeOutput,
    SimCarry,
    SimOptions,
)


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
    at_goal = safe_norm(xy - episode.goal) <= _goal_tolerance(params, episode)
    reason = jnp.where(jnp.minimum(static, obst) < 0, COLLISION,
                       jnp.where(at_goal, GOAL, RUNNING)).astype(jnp.int32)
    nodes = jnp.asarray(episode.key_nodes, jnp.float32)
    n = jnp.asarray(episode.n_key_nodes, jnp.int32)
    suffix = route_suffix(nodes, n)
    remaining = safe_norm(xy - nodes[0]) + suffix[0]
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


def trajectory_row(carry: SimCarry, dt: float):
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
        i = advance_key_node(i, xy, nodes, n, carry.route_origin, params.key_node_switch, world,
                             need, options.los_samples)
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
    reached = safe_norm(new_xy - episode.goal) <= _goal_tolerance(params, episode)
    collided = jnp.minimum(static, obst) < 0
    at_fault = collided & ((static < 0) | (jnp.abs(carry.robot.velocity[0]) > AT_FAULT_SPEED))
    timeout = k1 >= episode.step_limit
    reason = jnp.where(collided, COLLISION,
                       jnp.where(reached, GOAL, jnp.where(timeout, TIMEOUT, RUNNING)))
    suffix = route_suffix(nodes, n)
    remaining = safe_norm(new_xy - nodes[i]) + suffix[i]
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
        path_length=carry.path_length + safe_norm(new_xy - xy),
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
    t_new = carry.k.astype(jnp.float32) * dt
    return carry, (trajectory_row(carry, dt), active,
                   obstacle_row(episode, t_new, carry.agents, dt))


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
        final_goal_distance=safe_norm(carry.robot.pose[:2] - jnp.asarray(episode.goal)),
        truncated=truncated, replans=carry.replans,
        recovery_turn_steps=carry.recovery_modes[1],
        recovery_back_off_steps=carry.recovery_modes[2],
        recovery_wait_steps=carry.recovery_modes[3],
        collision_at_fault=(reason == COLLISION) & carry.at_fault, trajectory=rows,
        trajectory_valid=valid, obstacle_rows=obstacle_rows)
