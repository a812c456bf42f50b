"""Dynamic obstacles as padded device arrays, and their motion (file format: ``docs/formats.md``).

- linear (code 0): ``p(t) = p0 + v t``; sinusoidal (code 1): ``p(t) = p0 + v t + A sin(2 pi t /
  T) n``, ``n = (-v_y, v_x) / |v|``; static (code 2): ``p(t) = p0``. Fixed by the file, absent
  before ``appear_at``; one branch-free formula covers the three.
- route (code 3): a warehouse agent at arc length ``s = speed (t - appear_at - held)`` along its
  padded polyline, ``held`` the time it has held still so far (episode state,
  :class:`AgentState`); at the end it stays, or vanishes (absent once ``s >= L``). A reactive
  one holds for a control step iff the robot, at the start of the step, is within ``radius +
  robot radius + yield_gap`` of it and ahead of it along its segment (:func:`yield_holds`).

:func:`sense` is what the robot perceives: present agents within range and, by default, in line
of sight (:mod:`jaxnav.sim.sensing`).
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
from jaxnav.sim.sensing import sees

LINEAR, SINUSOIDAL, STATIC, ROUTE = 0, 1, 2, 3
#: s: a route agent counts as present this much before ``appear_at`` (float32 clocks), and as
#: at its end this much arc length (m) before it.
PRESENCE_TOL_S = 1e-4
END_TOL_M = 1e-4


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
    waypoints: jax.Array  # shape=(K, W, 2), float32, m: route polyline, padded with its end
    route_cum: jax.Array  # shape=(K, W), float32, m: arc length at each waypoint (padded: L)
    n_segments: jax.Array  # shape=(K,), int32: real segments (waypoints - 1; 0 off routes)
    speed: jax.Array  # shape=(K,), float32, m/s along the route (0 off routes)
    vanish: jax.Array  # shape=(K,), bool: leaves the floor at the route's end
    reactive: jax.Array  # shape=(K,), bool: holds for the robot (yield rule)
    yield_gap: jax.Array  # shape=(K,), float32, m


class AgentState(NamedTuple):
    """What route agents carry from step to step (one episode)."""

    held_steps: jax.Array  # shape=(K,), int32: control steps held so far
    moving: jax.Array  # shape=(K,), bool: advanced over the last step (its sensed velocity)


def initial_agents(tracks: ObstacleTracks) -> AgentState:
    """No step held yet; every agent walking."""
    k = tracks.speed.shape[-1]
    return AgentState(jnp.zeros(k, jnp.int32), jnp.ones(k, bool))


def route_points(specs: Sequence[ObstacleSpec]) -> int:
    """Waypoint slots the specs need (at least 2)."""
    return max([2] + [len(o.waypoints) for o in specs if o.kind == "route"])


def tracks_from_specs(specs: Sequence[ObstacleSpec], max_obstacles: int,
                      max_waypoints: int | None = None) -> ObstacleTracks:
    """Host-side (NumPy float32) tracks for one episode, padded to ``max_obstacles`` slots and
    ``max_waypoints`` route points (default: what the specs need)."""
    if len(specs) > max_obstacles:
        raise ScenarioError(f"{len(specs)} obstacles exceed the {max_obstacles} padded slots "
                            "(raise DWAConfig.max_obstacles)", field="obstacles")
    w = route_points(specs) if max_waypoints is None else int(max_waypoints)
    if w < route_points(specs):
        raise ScenarioError(f"a route of {route_points(specs)} waypoints exceeds the "
                            f"{w} padded slots", field="obstacles")
    k = max_obstacles
    kind = np.zeros(k, np.int32)
    p0 = np.zeros((k, 2), np.float32)
    v = np.zeros((k, 2), np.float32)
    amp = np.zeros(k, np.float32)
    period = np.ones(k, np.float32)
    radius = np.zeros(k, np.float32)
    appear = np.zeros(k, np.float32)
    valid = np.zeros(k, bool)
    wps = np.zeros((k, w, 2), np.float32)
    cum = np.zeros((k, w), np.float32)
    n_seg = np.zeros(k, np.int32)
    speed = np.zeros(k, np.float32)
    vanish = np.zeros(k, bool)
    reactive = np.zeros(k, bool)
    gap = np.zeros(k, np.float32)
    for i, o in enumerate(specs):
        kind[i] = OBSTACLE_KINDS.index(o.kind)
        p0[i] = o.position
        pts = np.asarray(o.waypoints if o.kind == "route" else [o.position], np.float64)
        wps[i] = np.concatenate([pts, np.repeat(pts[-1:], w - len(pts), axis=0)])
        c = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
        cum[i] = np.concatenate([c, np.full(w - len(c), c[-1])])
        if o.kind == "route":
            n_seg[i] = len(pts) - 1
            speed[i] = o.speed
            vanish[i] = o.at_end == "vanish"
            reactive[i] = o.reactive
            gap[i] = o.yield_gap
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
    wps[~valid] = 1.0e6
    return ObstacleTracks(kind, p0, v, amp, period, radius, appear, valid, wps, cum, n_seg,
                          speed, vanish, reactive, gap)


def _normal(v):
    """Unit ``(-v_y, v_x)/|v|`` per obstacle, ``(K, 2)``; zero where ``v`` is zero."""
    speed2 = jnp.sum(v * v, axis=-1, keepdims=True)
    safe = jnp.where(speed2 > 0, speed2, 1.0)
    n = jnp.stack([-v[..., 1], v[..., 0]], axis=-1) * jax.lax.rsqrt(safe)
    return jnp.where(speed2 > 0, n, 0.0)


def _held_s(tracks: ObstacleTracks, agents: AgentState | None, dt):
    if agents is None:
        return jnp.zeros_like(tracks.speed)
    return agents.held_steps.astype(jnp.float32) * jnp.float32(dt)


def route_arc(tracks: ObstacleTracks, t, agents: AgentState | None = None, dt=0.1) -> jax.Array:
    """``(K,)`` m: each route agent's arc length ``speed (t - appear_at - held)``, unclipped
    (negative before it appears, beyond ``L`` after its end)."""
    t = jnp.asarray(t, jnp.float32)
    return tracks.speed * (t - tracks.appear_at - _held_s(tracks, agents, dt))


def _segment(tracks: ObstacleTracks, s):
    """Segment index ``(K,)`` the arc length ``s`` (K,) lies on (at a waypoint: the next one,
    capped at the last real one), its start point, start arc length and unit direction."""
    w = tracks.route_cum.shape[-1]
    inner = tracks.route_cum[:, 1:w - 1]  # shape=(K, W-2): interior waypoints
    j = jnp.sum(inner <= s[:, None], axis=-1).astype(jnp.int32)
    j = jnp.minimum(j, jnp.maximum(tracks.n_segments - 1, 0))
    a = jnp.take_along_axis(tracks.waypoints, j[:, None, None], axis=1)[:, 0]
    b = jnp.take_along_axis(tracks.waypoints, (j + 1)[:, None, None], axis=1)[:, 0]
    s0 = jnp.take_along_axis(tracks.route_cum, j[:, None], axis=1)[:, 0]
    d = b - a
    n2 = d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]
    u = jnp.where(n2[:, None] > 0, d * jax.lax.rsqrt(jnp.where(n2 > 0, n2, 1.0))[:, None], 0.0)
    return j, a, s0, u


def route_position(tracks: ObstacleTracks, s) -> tuple[jax.Array, jax.Array]:
    """Point ``(K, 2)`` m at arc length ``s`` (clipped to ``[0, L]``) and the unit direction
    ``(K, 2)`` of the segment it lies on."""
    length = tracks.route_cum[:, -1]
    s = jnp.clip(s, 0.0, length)
    _, a, s0, u = _segment(tracks, s)
    return a + (s - s0)[:, None] * u, u


def _is_route(tracks):
    return tracks.kind == ROUTE


def obstacle_positions(tracks: ObstacleTracks, t, agents: AgentState | None = None,
                       dt=0.1) -> jax.Array:
    """Centres at time ``t`` (s, scalar), ``(K, 2)`` float32 metres (presence not applied).
    Route agents are placed by ``agents`` (None: as if they never held)."""
    t = jnp.asarray(t, jnp.float32)
    phase = 2.0 * jnp.pi * t / tracks.period
    wave = (tracks.amplitude * jnp.sin(phase))[..., None]
    law = tracks.p0 + tracks.v * t + wave * _normal(tracks.v)
    on_route, _ = route_position(tracks, route_arc(tracks, t, agents, dt))
    return jnp.where(_is_route(tracks)[:, None], on_route, law)


def obstacle_velocities(tracks: ObstacleTracks, t, agents: AgentState | None = None,
                        dt=0.1) -> jax.Array:
    """Velocities ``(K, 2)`` float32 m/s at ``t``: the analytic derivative of the motion law;
    for a route agent ``speed`` along its segment while it walks (zero once held over the last
    step, before it appears and at its end)."""
    t = jnp.asarray(t, jnp.float32)
    omega = 2.0 * jnp.pi / tracks.period
    wave = (tracks.amplitude * omega * jnp.cos(omega * t))[..., None]
    law = tracks.v + wave * _normal(tracks.v)
    s = route_arc(tracks, t, agents, dt)
    _, u = route_position(tracks, s)
    walking = (s >= 0) & (s < tracks.route_cum[:, -1])
    if agents is not None:
        walking = walking & agents.moving
    on_route = jnp.where(walking[:, None], tracks.speed[:, None] * u, 0.0)
    return jnp.where(_is_route(tracks)[:, None], on_route, law)


def obstacles_present(tracks: ObstacleTracks, t, agents: AgentState | None = None,
                      dt=0.1) -> jax.Array:
    """``(K,)`` bool: real obstacles that have appeared by time ``t`` (s), less route agents
    that have vanished at their end."""
    t = jnp.asarray(t, jnp.float32)
    route = _is_route(tracks)
    appeared = t >= tracks.appear_at - jnp.where(route, PRESENCE_TOL_S, 0.0)
    gone = route & tracks.vanish & (route_arc(tracks, t, agents, dt)
                                    >= tracks.route_cum[:, -1] - END_TOL_M)
    return tracks.valid & appeared & ~gone


def yield_holds(tracks: ObstacleTracks, t, agents: AgentState, robot_xy, robot_radius,
                dt=0.1) -> jax.Array:
    """``(K,)`` bool: the reactive agents that hold still over the step starting at ``t``: the
    robot centre ``robot_xy`` (2,) (at the start of the step) lies within ``radius +
    robot_radius + yield_gap`` of the agent and ahead of it along its route segment."""
    s = route_arc(tracks, t, agents, dt)
    p, u = route_position(tracks, s)
    rel = jnp.asarray(robot_xy, jnp.float32)[None, :] - p
    d2 = rel[:, 0] * rel[:, 0] + rel[:, 1] * rel[:, 1]
    reach = tracks.radius + robot_radius + tracks.yield_gap
    ahead = rel[:, 0] * u[:, 0] + rel[:, 1] * u[:, 1] > 0
    present = obstacles_present(tracks, t, agents, dt)
    return _is_route(tracks) & tracks.reactive & present & (d2 < reach * reach) & ahead


def advance_agents(tracks: ObstacleTracks, t, agents: AgentState, robot_xy, robot_radius,
                   dt=0.1) -> AgentState:
    """The agents' state after the step that starts at ``t`` (:func:`yield_holds`)."""
    hold = yield_holds(tracks, t, agents, robot_xy, robot_radius, dt)
    return AgentState(agents.held_steps + hold.astype(jnp.int32), ~hold)


def sense(tracks: ObstacleTracks, t, robot_xy, sensor_range, agents: AgentState | None = None,
          dt=0.1, blocked_right=None, resolution=None, rows: int | None = None) -> Obstacles:
    """What the robot senses at time ``t``: every present obstacle whose disc comes within
    ``sensor_range`` (m) of the robot centre ``robot_xy`` ``(2,)`` and, with ``blocked_right``
    (the episode's ``(H, W)`` row neighbours) and ``resolution`` given, whose centre the robot's
    centre sees (the segment between them crosses no blocked cell; ``rows``: the static row
    window of :func:`jaxnav.sim.sensing.line_of_sight`, which must hold ``sensor_range`` plus
    the largest radius).

    Returns :class:`jaxnav.dwa.Obstacles` with the current positions and velocities (K slots,
    ``mask`` = present & within range [& in sight]).
    """
    pos = obstacle_positions(tracks, t, agents, dt)
    vel = obstacle_velocities(tracks, t, agents, dt)
    xy = jnp.asarray(robot_xy)
    rel = pos - xy[None, :]
    gap = jnp.sqrt(rel[:, 0] * rel[:, 0] + rel[:, 1] * rel[:, 1]) - tracks.radius
    mask = obstacles_present(tracks, t, agents, dt) & (gap <= sensor_range)
    if blocked_right is not None:
        mask = mask & sees(xy, pos, blocked_right, resolution, rows)
    return Obstacles(position=pos, velocity=vel, radius=tracks.radius, mask=mask)
