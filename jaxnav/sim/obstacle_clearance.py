"""Clearance of the robot disc to the obstacle discs, as the simulator measures it.

At an instant (:func:`obstacle_gaps`) and over a control step (:func:`swept_obstacle_gaps`): the
closest approach *between* control steps, exact for the robot's chord against each piece of an
obstacle's motion that is linear over the step, less a bound on how far the arcs can stray from
the chords, so that it is never optimistic (``docs/architecture.md``).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxnav.sim.obstacles import ROUTE, obstacle_positions, route_arc

# Squared distances below this are floored before sqrt so the gradient stays finite at contact.
_TINY2 = 1e-12


def obstacle_gaps(xy: jax.Array, positions: jax.Array, radii: jax.Array,
                  present: jax.Array) -> jax.Array:
    """Distance (m) from the point ``xy`` ``(2,)`` to each obstacle disc's edge, ``(K,)``; ``inf``
    where the obstacle is not present. Negative inside a disc."""
    d2 = jnp.sum((positions - xy[None, :]) ** 2, axis=-1)
    d = jnp.sqrt(jnp.maximum(d2, _TINY2))
    return jnp.where(present, d - radii, jnp.inf)


def _segment_min_distance(c, d, lo, hi):
    """min over ``f`` in ``[lo, hi]`` of ``|c + f d|`` for ``c``, ``d`` (..., 2); ``inf`` where
    ``lo > hi`` (an empty piece). Written out elementwise (no dot products)."""
    dd = d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1]
    cd = c[..., 0] * d[..., 0] + c[..., 1] * d[..., 1]
    f = jnp.clip(-cd / jnp.where(dd > 0, dd, 1.0), lo, hi)
    ex = c[..., 0] + f * d[..., 0]
    ey = c[..., 1] + f * d[..., 1]
    dist = jnp.sqrt(jnp.maximum(ex * ex + ey * ey, _TINY2))
    return jnp.where(lo <= hi, dist, jnp.inf)


def swept_obstacle_gaps(xy0, xy1, v, omega, t0, dt, tracks, agents_before, hold) -> jax.Array:
    """Least distance (m) from the robot centre to each obstacle disc's edge over the step
    ``[t0, t0 + dt]``, ``(K,)``; ``inf`` for an obstacle absent over the whole step.

    Args:
        xy0, xy1: robot centre at the start and the end of the step, (2,) m.
        v, omega: the control applied over the step (m/s, rad/s): the arc strays from the chord
            by at most ``|v omega| dt^2 / 8``, which is subtracted.
        t0: s, the step's start; dt: s (static).
        tracks: the episode's :class:`jaxnav.sim.obstacles.ObstacleTracks`.
        agents_before: the route agents' :class:`jaxnav.sim.obstacles.AgentState` at ``t0``.
        hold: ``(K,)`` bool, the agents that hold over the step.

    Obstacles are present from ``appear_at`` on (within the step too). Linear and static ones
    move on their chord exactly; a sinusoidal one strays from its chord by at most
    ``|A| (2 pi / T)^2 dt^2 / 8`` (subtracted). A route agent moves at constant speed along its
    polyline, one linear piece per segment it crosses in the step (it may turn a corner), stands
    at its end (``stay``) or is gone from there (``vanish``), and stands still when held.
    """
    t0 = jnp.asarray(t0, jnp.float32)
    t1 = t0 + jnp.float32(dt)
    dr = xy1 - xy0
    robot_dev = jnp.abs(v * omega) * (dt * dt / 8.0)
    f_in = jnp.clip((tracks.appear_at - t0) / dt, 0.0, 1.0)  # (K,): present from here on
    appears = tracks.valid & (tracks.appear_at <= t1 + 1e-4)
    # Motion laws (linear, sinusoidal, static): the chord between the ends of the step.
    p0 = obstacle_positions(tracks, t0, agents_before, dt)
    p1 = obstacle_positions(tracks, t1, agents_before, dt)
    law = _segment_min_distance(xy0[None, :] - p0, dr[None, :] - (p1 - p0), f_in, 1.0)
    omega_s = 2.0 * jnp.pi / tracks.period
    law = law - jnp.abs(tracks.amplitude) * omega_s * omega_s * (dt * dt / 8.0)
    # Route agents: one piece per segment, s(f) = s0 + f ds.
    s0 = route_arc(tracks, t0, agents_before, dt)  # shape=(K,)
    ds = jnp.where(hold, 0.0, tracks.speed * dt)
    cum = tracks.route_cum  # shape=(K, W)
    length = cum[:, -1]
    wp = tracks.waypoints
    a, b = wp[:, :-1], wp[:, 1:]  # shape=(K, W-1, 2)
    seg = b - a
    seg_len = cum[:, 1:] - cum[:, :-1]
    u = jnp.where(seg_len[..., None] > 0, seg / jnp.where(seg_len > 0, seg_len, 1.0)[..., None],
                  0.0)
    moving = ds > 0
    safe_ds = jnp.where(moving, ds, 1.0)[:, None]
    lo = jnp.where(moving[:, None], (cum[:, :-1] - s0[:, None]) / safe_ds, 0.0)
    hi = jnp.where(moving[:, None], (cum[:, 1:] - s0[:, None]) / safe_ds, 1.0)
    lo = jnp.maximum(jnp.maximum(lo, 0.0), f_in[:, None])
    hi = jnp.minimum(hi, 1.0)
    # A standing agent (held, or no speed) is on one piece only: the one its position is on.
    s_here = jnp.clip(s0, 0.0, length)
    j = jnp.arange(cum.shape[1] - 1)
    on = (j[None, :] == jnp.minimum(jnp.sum(cum[:, 1:-1] <= s_here[:, None], axis=-1),
                                    jnp.maximum(tracks.n_segments - 1, 0))[:, None])
    standing_ok = (s0 >= -1e-6) & ~(tracks.vanish & (s0 >= length - 1e-4))
    real = jnp.where(moving[:, None], j[None, :] < jnp.maximum(tracks.n_segments, 1)[:, None],
                     on & standing_ok[:, None])
    lo = jnp.where(real, lo, 2.0)
    start = a + ((s0[:, None] - cum[:, :-1]))[..., None] * u  # position at f = 0 on each piece
    start = jnp.where(moving[:, None, None], start,
                      a + jnp.clip(s_here[:, None] - cum[:, :-1], 0.0, seg_len)[..., None] * u)
    vel = jnp.where(moving[:, None, None], ds[:, None, None] * u, 0.0)
    pieces = _segment_min_distance(xy0[None, None, :] - start, dr[None, None, :] - vel, lo, hi)
    route = jnp.min(pieces, axis=-1)
    # At its end: standing there (stay) from the time it arrives.
    f_end = jnp.where(moving, (length - s0) / jnp.where(moving, ds, 1.0), 0.0)
    f_end = jnp.maximum(jnp.maximum(f_end, 0.0), f_in)
    end_lo = jnp.where(~tracks.vanish & moving, f_end, 2.0)
    end = _segment_min_distance(xy0[None, :] - wp[:, -1], dr[None, :], end_lo, 1.0)
    route = jnp.minimum(route, end)
    centre = jnp.where(tracks.kind == ROUTE, route, law)
    return jnp.where(appears, centre - tracks.radius - robot_dev, jnp.inf)


__all__ = ["obstacle_gaps", "swept_obstacle_gaps"]
