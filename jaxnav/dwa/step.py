"""One DWA control step for one robot: score the window, pick the best admissible candidate, or
recover when there is none.

The library never jits; the caller does, once per shape (``config`` is static)::

    step = jax.jit(dwa_step, static_argnames="config")          # one robot
    many = jax.jit(jax.vmap(dwa_step, in_axes=(None, None, 0, 0, 0, None, 0)),
                   static_argnums=1)                             # a batch of robots, one map
    out = many(params, config, states, local_goals, goals, world, obstacles)

and ``in_axes=(0, None, ...)`` sweeps a batch of :class:`DWAParams`.

The predicted clearance reported is that of the chosen candidate's rollout, or in recovery that
of the recovery control held over the horizon.

**Recovery** (nav2-style, when no candidate is admissible; defined everywhere, never NaN), in
order of preference, reported as ``DWAOutput.recovery_mode`` (:data:`RECOVERY_MODES`):

1. ``back_off`` (only when reversing is allowed, ``config.v_min < 0``): reverse at maximum
   deceleration, turning toward the target, provided one period of that increases clearance over
   standing still;
2. ``turn``: when the robot can stop within one period (``|v| <= a_max dt``), the nearest threat
   over the horizon of a robot braking where it is is the static map (not a moving obstacle),
   and the bearing error to the heading target exceeds ``config.recovery_turn_error``: brake and
   turn in place toward the target, ``omega`` approaching the bearing at the fastest rate from
   which it can still stop (``sign(e) * min(omega_max, sqrt(2 alpha_max |e|))``);
3. ``wait``: otherwise (still rolling, an obstacle is passing, or the robot already faces the
   target): when a moving obstacle binds, or once stopped, take the candidate with the largest
   predicted clearance among those that are admissible with respect to the map alone (ties: the
   lowest index, i.e. the slowest) -- swerving out of an oncoming obstacle's way, never into a
   wall; standing where nothing better exists; stepping off a wall where it can; while still
   rolling with the map binding (or no candidate safe from the map), brake at maximum deceleration
   along the current curvature (``omega = (omega_now / v_now) v``, Fox's braking manoeuvre: the
   arc the last admissible choice was checked on). Without the candidates
   (:func:`recovery_control`) it brakes, along the current curvature while rolling, with
   ``omega`` braked toward 0 once stopped.

Every recovery control lies in the dynamic window, so recovery respects the acceleration limits
like any candidate; once a candidate is admissible again, normal scoring resumes.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxnav.dwa.dynamics import rollout, wrap_angle
from jaxnav.dwa.scoring import (
    CandidateGeometry,
    CandidateScores,
    heading_target,
    obstacle_clearance,
    sample_times,
    score_candidates,
    static_clearance,
)
from jaxnav.dwa.types import DWAConfig, DWAOutput, DWAParams, Obstacles, RobotState, StaticWorld
from jaxnav.dwa.window import clip_to_window, window_bounds


def select_candidate(scores: CandidateScores) -> jax.Array:
    """Index of the best admissible candidate, shape=(), int32 (0 when none is admissible).

    Ties go to the lowest index (v-major order, so the slower, then the more clockwise, control).
    """
    masked = jnp.where(scores.admissible, scores.score, -jnp.inf)
    return jnp.argmax(masked).astype(jnp.int32)


class Recovery(NamedTuple):
    """The recovery decision of one step."""

    control: jax.Array  # shape=(2,), float32: (v m/s, omega rad/s) inside the dynamic window
    clearance: jax.Array  # shape=(), float32, m: min predicted clearance under that control
    mode: jax.Array  # shape=(), int32: RECOVERY_MODES code (1 turn, 2 back off, 3 wait)


def recovery(config: DWAConfig, state: RobotState, target: jax.Array, world: StaticWorld,
             obstacles: Obstacles, geometry: CandidateGeometry | None = None) -> Recovery:
    """The recovery behaviour (module docstring). ``geometry``: this step's candidates, for the
    ``wait`` choice; None brakes instead."""
    pose = jnp.asarray(state.pose, jnp.float32)
    target = jnp.asarray(target, jnp.float32)
    b = window_bounds(state.velocity, config)
    dx = target[0] - pose[0]
    dy = target[1] - pose[1]
    near = dx * dx + dy * dy < 1e-12
    bearing = jnp.arctan2(jnp.where(near, 0.0, dy), jnp.where(near, 1.0, dx))
    err = jnp.where(near, 0.0, wrap_angle(bearing - pose[2]))
    rate = jnp.minimum(config.omega_max,
                       jnp.sqrt(jnp.maximum(2.0 * config.alpha_max * jnp.abs(err), 1e-12)))
    omega_turn = jnp.clip(jnp.sign(err) * rate, b.omega_lo, b.omega_hi)
    v_brake = jnp.clip(0.0, b.v_lo, b.v_hi)
    steps, dt = config.horizon, config.dt
    times = sample_times(dt, steps)
    reverse = config.v_min < 0
    v_now, w_now = state.velocity[0], state.velocity[1]
    stopped = jnp.abs(v_now) <= config.a_max * dt + 1e-6  # can stop within one period
    # Braking along the current curvature (Fox's braking manoeuvre: the arc the last admissible
    # choice was checked on).
    rolling = jnp.abs(v_now) > 1e-6
    kappa = jnp.where(rolling, w_now / jnp.where(rolling, v_now, 1.0), 0.0)
    w_curve = jnp.clip(kappa * v_brake, b.omega_lo, b.omega_hi)
    # Braking while turning toward the target, braking along the curvature and (reversing
    # allowed) backing off, in one clearance evaluation; the last point is the pose at t = dt.
    paths = [rollout(pose, v_brake, omega_turn, dt, steps), rollout(pose, v_brake, w_curve, dt,
                                                                    steps)]
    ts = [times, times]
    if reverse:
        paths += [rollout(pose, b.v_lo, omega_turn, dt, steps), pose[None, :]]
        ts += [times, times[:1]]
    px = jnp.concatenate([p[:, 0] for p in paths])
    py = jnp.concatenate([p[:, 1] for p in paths])
    pt = jnp.concatenate(ts)
    r = config.robot_radius
    c_static = static_clearance(px, py, world) - r
    c_obst = obstacle_clearance(px, py, pt, obstacles, config.predict_obstacles) \
        - (config.obstacle_margin + r)
    c = jnp.minimum(c_static, c_obst)
    brake_clear = jnp.min(c[:steps])
    curve_clear = jnp.min(c[steps:2 * steps])
    # A moving obstacle is what binds when, braking here, it comes closer than the map does.
    obstacle_binds = jnp.min(c_obst[:steps]) <= jnp.min(c_static[:steps])
    # Only a robot that can stop within one period turns in place (turning while still rolling
    # would steer it into whatever made every candidate inadmissible).
    turns = stopped & ~obstacle_binds & (jnp.abs(err) > config.recovery_turn_error)
    if geometry is None:
        # Without the candidates: brake along the curvature; once stopped, hold the heading.
        hold = jnp.stack([v_brake, jnp.clip(0.0, b.omega_lo, b.omega_hi)])
        wait_control = jnp.where(stopped, hold, jnp.stack([v_brake, w_curve]))
        wait_clear = jnp.where(stopped, brake_clear, curve_clear)
    else:
        # The clearest candidate that is safe from the map (predicted contact with an obstacle
        # may be avoided yet; contact with a wall would not be). While rolling with the map
        # binding (or nothing safe from it), brake along the curvature instead.
        masked = jnp.where(geometry.static_admissible, geometry.clearance, -jnp.inf)
        best = jnp.argmax(masked).astype(jnp.int32)
        brakes = ~stopped & (~obstacle_binds | ~jnp.any(geometry.static_admissible))
        wait_control = jnp.where(brakes, jnp.stack([v_brake, w_curve]), geometry.controls[best])
        wait_clear = jnp.where(brakes, curve_clear, geometry.clearance[best])
    control = jnp.where(turns, jnp.stack([v_brake, omega_turn]), wait_control)
    clear = jnp.where(turns, brake_clear, wait_clear)
    mode = jnp.where(turns, 1, 3)
    if reverse:
        backs = c[2 * steps] > c[3 * steps]  # one period of backing vs. standing still (t = dt)
        control = jnp.where(backs, jnp.stack([b.v_lo, omega_turn]), control)
        clear = jnp.where(backs, jnp.min(c[2 * steps:3 * steps]), clear)
        mode = jnp.where(backs, 2, mode)
    return Recovery(control=control, clearance=clear, mode=mode.astype(jnp.int32))


def recovery_control(config: DWAConfig, state: RobotState, target: jax.Array,
                     world: StaticWorld, obstacles: Obstacles) -> tuple[jax.Array, jax.Array]:
    """The recovery control and its rollout's minimum clearance, without the candidates (the
    ``wait`` behaviour brakes). Returns ``(control (2,), clearance ())``."""
    rec = recovery(config, state, target, world, obstacles)
    return rec.control, rec.clearance


def dwa_step(params: DWAParams, config: DWAConfig, state: RobotState, local_goal: jax.Array,
             goal: jax.Array, world: StaticWorld, obstacles: Obstacles,
             speed_limit: jax.Array | None = None) -> DWAOutput:
    """Choose the control for the next period.

    Args:
        params: traced weights and margins (vmap over them to sweep).
        config: static limits, sample counts and variant switches (``static_argnames``).
        state: the robot's pose (3,) and current velocity (2,).
        local_goal: shape=(2,), m: the next key node of the global path (heading target of the
            improved DWA).
        goal: shape=(2,), m: the final goal (heading target of the traditional DWA).
        world: the static map (distance field, occupancy, integral image, resolution).
        obstacles: dynamic obstacles as sensed now (K = ``config.max_obstacles`` slots, masked).
        speed_limit: optional shape=(), m/s: the velocity term's reference speed
            (:func:`jaxnav.sim.rules.approach_speed`); None = ``v_max`` (the paper's term).

    Returns:
        :class:`DWAOutput`: the control, the chosen candidate index (-1 in recovery), the number
        of admissible candidates, whether recovery was used and the chosen rollout's minimum
        predicted clearance (m).
    """
    scores = score_candidates(params, config, state, local_goal, goal, world, obstacles,
                              speed_limit)
    idx = select_candidate(scores)
    n_admissible = scores.n_admissible
    recovering = n_admissible == 0

    target = heading_target(config, local_goal, goal)
    rec = recovery(config, state, target, world, obstacles, scores.geometry)

    control = jnp.where(recovering, rec.control, scores.controls[idx])
    control = clip_to_window(control, window_bounds(state.velocity, config))
    return DWAOutput(control=control,
                     index=jnp.where(recovering, -1, idx).astype(jnp.int32),
                     n_admissible=n_admissible,
                     recovering=recovering,
                     predicted_clearance=jnp.where(recovering, rec.clearance,
                                                   scores.clearance[idx]),
                     recovery_mode=jnp.where(recovering, rec.mode, 0).astype(jnp.int32))
