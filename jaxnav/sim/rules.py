"""The integrated planner's rules beside the DWA: the speed limits it hands the DWA (the key
node's approach, caution near moving obstacles, giving way to a crossing path, blind corners)
and stepping out of the way of an agent that waits for the robot. Each is a ``DWAConfig``
switch (``docs/architecture.md``)."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

from jaxnav.dwa.types import DWAConfig, DWAParams, StaticWorld
from jaxnav.sim.route_following import route_target, safe_norm
from jaxnav.sim.sensing import sees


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
        return jnp.arctan2(d[..., 1], d[..., 0] + jnp.where(safe_norm(d) > 0, 0.0, 1.0))

    xy = pose[:2]
    m = nodes.shape[0]
    j = jnp.arange(m)
    origin = xy if origin is None else origin
    route_in = nodes - jnp.concatenate([origin[None], nodes[:-1]])  # (M, 2): leg into node j
    # As driven: the robot's own leg to the current node replaces the route's.
    leg_in = jnp.where((j == index)[:, None], nodes - xy[None], route_in)
    leg_out = jnp.concatenate([nodes[1:] - nodes[:-1], jnp.zeros((1, 2), nodes.dtype)])
    ahead = (j >= index) & (j < n - 1)  # corners still to come (not the goal)
    real = ahead & (safe_norm(leg_out) > 0) & (safe_norm(leg_in) > 0)
    turn = jnp.where(real, wrap_angle(angle(leg_out) - angle(leg_in)), 0.0)  # signed, rad
    s = jnp.cumsum(jnp.where(j >= index, safe_norm(leg_in), 0.0))  # (M,), m: route distance to j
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
    miss = safe_norm(rel_p + t_star[:, None] * rel_v)  # shape=(K,), m: closest approach
    reach = obstacles.radius + config.robot_radius
    moving = jnp.sum(obstacles.velocity ** 2, axis=-1) > 1e-6
    threat = obstacles.mask & moving & (miss < reach + corridor_m)
    gap = safe_norm(rel_p) - reach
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
