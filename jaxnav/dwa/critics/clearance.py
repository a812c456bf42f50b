"""The clearance critic: the rollout's least clearance beyond the soft margin D, capped, falling
twice as fast inside it; weighted by delta, normalised as ``DWAConfig.normalisation`` says."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxnav.dwa.critics.base import Critic


def dist_term(clearance: jax.Array, safety_distance: jax.Array, cap, robot_radius,
              obstacle_margin=0.0) -> jax.Array:
    """The clearance term (m, >= 0): ``e = clearance - D`` capped at ``cap``, falling at twice
    the rate below 0 (inside the soft margin), floored at ``clearance = -(2 r +
    obstacle_margin)`` (the robot's centre inside an obstacle of its own size), shifted to start
    at 0. Its largest value is :func:`dist_max`."""
    e = clearance - safety_distance
    low = dist_low(safety_distance, robot_radius, obstacle_margin)
    return jnp.clip(jnp.minimum(e, cap) + jnp.minimum(e, 0.0), low, cap) - low


def dist_low(safety_distance, robot_radius, obstacle_margin):
    """The floor of the unshifted term (m): its value at ``clearance = -(2 r + margin)``."""
    return -2.0 * (2.0 * robot_radius + obstacle_margin + safety_distance)


def dist_max(safety_distance, cap, robot_radius, obstacle_margin=0.0):
    """The largest value of :func:`dist_term` (m): ``cap + 2 (2 r + obstacle_margin + D)``."""
    return cap - dist_low(safety_distance, robot_radius, obstacle_margin)


def _term(params, config, g):
    cap = jnp.asarray(params.clearance_cap, jnp.float32)
    return dist_term(g.clearance, params.safety_distance, cap, config.robot_radius,
                     config.obstacle_margin)


CLEARANCE = Critic("clearance", _term, lambda params, config, g: params.delta,
                   lambda config: config.normalisation)

__all__ = ["CLEARANCE", "dist_low", "dist_max", "dist_term"]
