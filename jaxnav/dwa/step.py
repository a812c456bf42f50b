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

**Recovery** (nav2-style, when no candidate is admissible; defined everywhere, never NaN): brake
at maximum deceleration and turn in place toward the heading target, ``omega`` approaching the
bearing at the fastest rate from which it can still stop (``sign(e) * min(omega_max,
sqrt(2 alpha_max |e|))``); when reversing is allowed (``config.v_min < 0``) back off at maximum
deceleration instead of stopping, provided one step of that motion increases clearance over
standing still. Both are clipped into the dynamic window, so recovery respects the acceleration
limits like any candidate; once braking or backing makes a candidate admissible again, normal
scoring resumes.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxnav.dwa.dynamics import rollout, wrap_angle
from jaxnav.dwa.scoring import (
    CandidateScores,
    clearance_at,
    heading_target,
    sample_times,
    score_candidates,
)
from jaxnav.dwa.types import DWAConfig, DWAOutput, DWAParams, Obstacles, RobotState, StaticWorld
from jaxnav.dwa.window import clip_to_window, window_bounds


def select_candidate(scores: CandidateScores) -> jax.Array:
    """Index of the best admissible candidate, shape=(), int32 (0 when none is admissible).

    Ties go to the lowest index (v-major order, so the slower, then the more clockwise, control).
    """
    masked = jnp.where(scores.admissible, scores.score, -jnp.inf)
    return jnp.argmax(masked).astype(jnp.int32)


def recovery_control(config: DWAConfig, state: RobotState, target: jax.Array,
                     world: StaticWorld, obstacles: Obstacles) -> tuple[jax.Array, jax.Array]:
    """The recovery control and its rollout's minimum clearance.

    Returns ``(control, clearance)``: shape=(2,) ``(v m/s, omega rad/s)`` inside the dynamic
    window, and shape=() m over the horizon under that control.
    """
    pose = jnp.asarray(state.pose, jnp.float32)
    b = window_bounds(state.velocity, config)
    dx = target[0] - pose[0]
    dy = target[1] - pose[1]
    near = dx * dx + dy * dy < 1e-12
    bearing = jnp.arctan2(jnp.where(near, 0.0, dy), jnp.where(near, 1.0, dx))
    err = jnp.where(near, 0.0, wrap_angle(bearing - pose[2]))
    rate = jnp.minimum(config.omega_max,
                       jnp.sqrt(jnp.maximum(2.0 * config.alpha_max * jnp.abs(err), 1e-12)))
    omega = jnp.clip(jnp.sign(err) * rate, b.omega_lo, b.omega_hi)
    v_brake = jnp.clip(0.0, b.v_lo, b.v_hi)
    steps, dt = config.horizon, config.dt
    times = sample_times(dt, steps)
    if config.v_min >= 0:
        v = v_brake
        path = rollout(pose, v, omega, dt, steps)
        return jnp.stack([v, omega]), jnp.min(
            clearance_at(path[:, 0], path[:, 1], times, config, world, obstacles))
    # Back off only if it moves away from what is close: compare one step of backing with
    # staying, and roll out both candidate controls in the same (single) clearance evaluation.
    back = rollout(pose, b.v_lo, omega, dt, steps)
    brake = rollout(pose, v_brake, omega, dt, steps)
    px = jnp.concatenate([back[:, 0], brake[:, 0], pose[0:1]])
    py = jnp.concatenate([back[:, 1], brake[:, 1], pose[1:2]])
    c = clearance_at(px, py, jnp.concatenate([times, times, times[:1]]), config, world,
                     obstacles)
    c_back, c_brake = c[:steps], c[steps:2 * steps]
    backs = c_back[0] > c[-1]  # one period of backing vs. staying put, both at t = dt
    v = jnp.where(backs, b.v_lo, v_brake)
    return jnp.stack([v, omega]), jnp.where(backs, jnp.min(c_back), jnp.min(c_brake))


def dwa_step(params: DWAParams, config: DWAConfig, state: RobotState, local_goal: jax.Array,
             goal: jax.Array, world: StaticWorld, obstacles: Obstacles) -> DWAOutput:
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

    Returns:
        :class:`DWAOutput`: the control, the chosen candidate index (-1 in recovery), the number
        of admissible candidates, whether recovery was used and the chosen rollout's minimum
        predicted clearance (m).
    """
    scores = score_candidates(params, config, state, local_goal, goal, world, obstacles)
    idx = select_candidate(scores)
    n_admissible = scores.n_admissible
    recovering = n_admissible == 0

    target = heading_target(config, local_goal, goal)
    rec, rec_clearance = recovery_control(config, state, target, world, obstacles)

    control = jnp.where(recovering, rec, scores.controls[idx])
    control = clip_to_window(control, window_bounds(state.velocity, config))
    return DWAOutput(control=control,
                     index=jnp.where(recovering, -1, idx).astype(jnp.int32),
                     n_admissible=n_admissible,
                     recovering=recovering,
                     predicted_clearance=jnp.where(recovering, rec_clearance,
                                                   scores.clearance[idx]))
