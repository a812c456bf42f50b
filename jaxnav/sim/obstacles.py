"""Dynamic obstacles as padded device arrays, and their motion (DESIGN §4).

Motion is a function of time only, fixed by the scenario whatever the robot does:

- linear (code 0): ``p(t) = p0 + v t``
- sinusoidal (code 1): ``p(t) = p0 + v t + A sin(2 pi t / T) n``, ``n = (-v_y, v_x) / |v|``
- static (code 2): ``p(t) = p0`` (``v`` is zero)

Every kind is absent before ``appear_at`` and present from then on. The motion clock is the
episode's: an obstacle that appears at 6 s is at ``p(6)`` when it appears. One formula covers the
three kinds (linear has ``A = 0``, static has ``v = 0``), so the code is branch-free under vmap.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav.dwa.types import Obstacles
from jaxnav.errors import ScenarioError
from jaxnav.sim.scenario import OBSTACLE_KINDS, ObstacleSpec

LINEAR, SINUSOIDAL, STATIC = 0, 1, 2


class ObstacleTracks(NamedTuple):
    """Motion laws of up to K obstacles of one episode, padded (``valid`` False on padding)."""

    kind: jax.Array  # shape=(K,), int32: 0 linear, 1 sinusoidal, 2 static
    p0: jax.Array  # shape=(K, 2), float32, m
    v: jax.Array  # shape=(K, 2), float32, m/s (zero for static)
    amplitude: jax.Array  # shape=(K,), float32, m (zero unless sinusoidal)
    period: jax.Array  # shape=(K,), float32, s (> 0; 1 where unused)
    radius: jax.Array  # shape=(K,), float32, m
    appear_at: jax.Array  # shape=(K,), float32, s
    valid: jax.Array  # shape=(K,), bool: a real obstacle, not padding


def tracks_from_specs(specs: Sequence[ObstacleSpec], max_obstacles: int) -> ObstacleTracks:
    """Host-side (NumPy float32) tracks for one episode, padded to ``max_obstacles`` slots."""
    if len(specs) > max_obstacles:
        raise ScenarioError(f"{len(specs)} obstacles exceed the {max_obstacles} padded slots "
                            "(raise DWAConfig.max_obstacles)", field="obstacles")
    k = max_obstacles
    kind = np.zeros(k, np.int32)
    p0 = np.zeros((k, 2), np.float32)
    v = np.zeros((k, 2), np.float32)
    amp = np.zeros(k, np.float32)
    period = np.ones(k, np.float32)
    radius = np.zeros(k, np.float32)
    appear = np.zeros(k, np.float32)
    valid = np.zeros(k, bool)
    for i, o in enumerate(specs):
        kind[i] = OBSTACLE_KINDS.index(o.kind)
        p0[i] = o.position
        if o.kind != "static":
            v[i] = o.velocity
        if o.kind == "sinusoidal":
            amp[i] = o.amplitude
            period[i] = o.period
        radius[i] = o.radius
        appear[i] = o.appear_at
        valid[i] = True
    # Padding sits far away with zero radius, so a consumer that forgets the mask still sees
    # nothing near the map.
    p0[~valid] = 1.0e6
    return ObstacleTracks(kind, p0, v, amp, period, radius, appear, valid)


def _normal(v):
    """Unit ``(-v_y, v_x)/|v|`` per obstacle, ``(K, 2)``; zero where ``v`` is zero."""
    speed2 = jnp.sum(v * v, axis=-1, keepdims=True)
    safe = jnp.where(speed2 > 0, speed2, 1.0)
    n = jnp.stack([-v[..., 1], v[..., 0]], axis=-1) * jax.lax.rsqrt(safe)
    return jnp.where(speed2 > 0, n, 0.0)


def obstacle_positions(tracks: ObstacleTracks, t) -> jax.Array:
    """Centres at time ``t`` (s, scalar), ``(K, 2)`` float32 metres (presence not applied)."""
    t = jnp.asarray(t, jnp.float32)
    phase = 2.0 * jnp.pi * t / tracks.period
    wave = (tracks.amplitude * jnp.sin(phase))[..., None]
    return tracks.p0 + tracks.v * t + wave * _normal(tracks.v)


def obstacle_velocities(tracks: ObstacleTracks, t) -> jax.Array:
    """Analytic time derivative of :func:`obstacle_positions`, ``(K, 2)`` float32 m/s."""
    t = jnp.asarray(t, jnp.float32)
    omega = 2.0 * jnp.pi / tracks.period
    wave = (tracks.amplitude * omega * jnp.cos(omega * t))[..., None]
    return tracks.v + wave * _normal(tracks.v)


def obstacles_present(tracks: ObstacleTracks, t) -> jax.Array:
    """``(K,)`` bool: real obstacles that have appeared by time ``t`` (s)."""
    return tracks.valid & (jnp.asarray(t, jnp.float32) >= tracks.appear_at)


def sense(tracks: ObstacleTracks, t, robot_xy, sensor_range) -> Obstacles:
    """What the robot senses at time ``t``: every present obstacle whose disc comes within
    ``sensor_range`` (m) of the robot centre ``robot_xy`` ``(2,)``.

    Returns :class:`jaxnav.dwa.Obstacles` with the current positions and velocities (K slots,
    ``mask`` = valid & appeared & within range).
    """
    pos = obstacle_positions(tracks, t)
    vel = obstacle_velocities(tracks, t)
    gap = jnp.sqrt(jnp.sum((pos - jnp.asarray(robot_xy)[None, :]) ** 2, axis=-1)) - tracks.radius
    mask = obstacles_present(tracks, t) & (gap <= sensor_range)
    return Obstacles(position=pos, velocity=vel, radius=tracks.radius, mask=mask)
