"""Candidate rollouts, clearance, admissibility and the three scoring terms of the DWA.

Written for one robot; ``vmap`` at the call site. Conventions (one for the whole package):

**Clearance** of a rollout point (m) is the gap between the robot disc and the nearest thing:

- static map: a lower bound on the distance from the point to the nearest blocked cell square,
  ``df[cell(p)] - |p - centre(cell(p))|`` (the distance field is exact at cell centres and
  1-Lipschitz, so this never overestimates; cells outside the map give ``0 - |p - centre| <= 0``,
  blocked cells hold ``df = 0``). It underestimates by at most ``2 |p - centre| <= sqrt(2) res``
  (typically much less); for coarse maps build the world with ``static_world_from_grid(grid,
  subdivide=k)`` (same blocked set, finer field, error ``<= sqrt(2) res / k``). Bilinear
  interpolation was rejected because it can *overestimate* clearance by up to ``res / 4`` next to
  walls, which would void the admissibility guarantee below. ``cell(p)`` is the nearest cell
  centre (round-to-nearest-even of ``p / res - 1/2``): the cell containing ``p`` except exactly on
  a boundary, where either neighbour gives a valid bound;
- dynamic obstacles: ``|p - c_k(t)| - r_k`` for each masked disc, its centre ``c_k(t) = c_k +
  u_k t`` predicted at the point's time from its current velocity when
  ``config.predict_obstacles``, else ``c_k`` (seen where it is now);

minus ``config.robot_radius``; negative means contact. A candidate's clearance is the minimum over
its horizon.

**Admissibility** (Fox, Burgard & Thrun 1997): the robot must be able to brake before the first
contact on the trajectory. With ``d_c`` the arc length to the last sample before the first sample
of negative clearance (infinite when the whole horizon is clear), a candidate is admissible iff
``v^2 <= 2 a_max d_c`` and its first sample (t = dt) has clearance >= 0. The robot is a disc, so
turning never causes contact and no angular analogue is needed. Contact beyond the horizon is not
seen (``d_c`` infinite).

**Terms** (all maximised, each >= 0):

- ``heading = 1 - |wrap(bearing(end -> target) - theta_end)| / pi`` in [0, 1], target = the next
  key node (``local_goal``) when ``config.heading_to_key_node`` else the final ``goal``;
- ``dist = clip(clearance - safety_distance, 0, sensor_range)`` m: only clearance beyond the safety
  margin earns score; a candidate inside the margin scores 0 (but stays admissible if it can brake);
- ``velocity = (v - v_min) / (v_max - v_min)`` in [0, 1] (``= v / v_max`` for the paper's
  ``v_min = 0``; reversing ranks below standing still).

**Normalisation** (the paper's sigma): each term is divided by its sum over the admissible
candidates (zero when that sum is zero), so each normalised term sums to 1 over the admissible set.

**Density-scaled alpha** (improved DWA, ``config.density_scaled_alpha``): ``rho`` = blocked-cell
fraction of the ``(2r+1)^2``-cell square centred on the robot's cell, ``r = floor(sensor_range /
res)``, from the integral image in O(1). Cells beyond the array count as blocked (the map border is a
wall and padding is blocked), so padding a map to a batch shape does not change ``rho``. Then
``alpha_eff = alpha * exp(density_factor * (density_reference - rho))``: smaller heading weight in
clutter, larger in open space, unchanged at ``rho = density_reference``; smooth in both
parameters.

**Score** ``= alpha_eff * heading_n + delta * dist_n + gamma * velocity_n``; the DWA picks the
admissible argmax (:func:`jaxnav.dwa.step.select_candidate`); a differentiable relaxation can
replace that by a softmax over ``score`` restricted to ``admissible``.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav.dwa.dynamics import chord_xy, wrap_angle
from jaxnav.dwa.types import DWAConfig, DWAParams, Obstacles, RobotState, StaticWorld
from jaxnav.dwa.window import window_axes

#: Where masked-out obstacle slots are parked (m): far beyond any clearance that matters.
_FAR = 1.0e6
#: Squared distances below this (m^2) are treated as zero when taking norms and bearings.
_TINY2 = 1.0e-12
#: 1.5 * 2^23: adding it to a float32 of magnitude < 2^22 rounds it to an integer in the mantissa.
_MAGIC = 12582912.0
_MAGIC_BITS = 0x4B400000  # its float32 bit pattern


def sample_times(dt: float, steps: int) -> jax.Array:
    """``dt, 2 dt, ..., steps * dt`` (s), shape=(steps,), float32, as a literal array (an iota
    would be re-derived, with an int->float conversion, at every point of a fused loop)."""
    return jnp.asarray(np.float32(dt) * np.arange(1, steps + 1, dtype=np.float32))


def _select_min(a, b):
    """``min`` without NaN propagation (a compare and a blend; XLA's min costs three ops)."""
    return jnp.where(a < b, a, b)


def _select_max(a, b):
    return jnp.where(a > b, a, b)


class CandidateGeometry(NamedTuple):
    """Everything about the candidates that does not depend on :class:`DWAParams`. N candidates."""

    controls: jax.Array  # shape=(N, 2), float32: v m/s, omega rad/s (v-major window grid)
    rollouts: jax.Array  # shape=(N, T, 3), float32: x m, y m, theta rad at t = dt..T*dt
    clearance: jax.Array  # shape=(N,), float32, m: min clearance over the horizon
    contact_distance: jax.Array  # shape=(N,), float32, m: d_c (inf when the horizon is clear)
    admissible: jax.Array  # shape=(N,), bool: can brake before first contact, first step clear
    heading: jax.Array  # shape=(N,), float32 in [0, 1]: raw heading term
    velocity: jax.Array  # shape=(N,), float32 in [0, 1]: raw velocity term
    density: jax.Array  # shape=(), float32 in [0, 1]: local blocked-cell fraction rho


class CandidateScores(NamedTuple):
    """Per-candidate scores of one DWA step (see the module docstring for conventions)."""

    geometry: CandidateGeometry
    dist: jax.Array  # shape=(N,), float32, m: raw clearance term (margin excess, capped)
    heading_n: jax.Array  # shape=(N,), float32: heading normalised over admissible candidates
    dist_n: jax.Array  # shape=(N,), float32
    velocity_n: jax.Array  # shape=(N,), float32
    alpha_eff: jax.Array  # shape=(), float32: heading weight after density scaling
    score: jax.Array  # shape=(N,), float32: weighted sum; only meaningful where admissible
    n_admissible: jax.Array  # shape=(), int32: admissible candidates

    # Shortcuts so that callers need not reach into ``geometry``.
    @property
    def controls(self) -> jax.Array:
        return self.geometry.controls

    @property
    def admissible(self) -> jax.Array:
        return self.geometry.admissible

    @property
    def clearance(self) -> jax.Array:
        return self.geometry.clearance

    @property
    def rollouts(self) -> jax.Array:
        return self.geometry.rollouts


# ---------------------------------------------------------------------------------- clearance
def static_clearance(px: jax.Array, py: jax.Array, world: StaticWorld) -> jax.Array:
    """Lower bound on the distance (m) from points to the nearest blocked cell square.

    ``px``, ``py``: same shape, m. One gather of the distance field per point.
    """
    df = world.distance_field
    h, w = df.shape
    res = world.resolution
    inv = 1.0 / res
    # Nearest cell centre: round-to-nearest-even of p / res - 1/2 (vectorises, unlike floor +
    # a saturating float->int convert, which XLA's CPU backend emits as scalar code). Any centre
    # gives a valid bound (the field is 1-Lipschitz); this one is the cell containing p except
    # exactly on a boundary, where either neighbour is as good. Offsets are taken from the
    # unclipped centre, so a point off the map (or in padding) gets ``0 - |offset| <= 0`` whatever
    # the padding.
    gx = px * inv - 0.5  # cell units, centres at integers
    gy = py * inv - 0.5
    rx = jnp.round(gx)
    ry = jnp.round(gy)
    inside = (rx >= 0) & (rx <= w - 1) & (ry >= 0) & (ry <= h - 1)
    flat = _select_min(_select_max(ry, 0.0), h - 1.0) * w + _select_min(_select_max(rx, 0.0),
                                                                      w - 1.0)
    if h * w < 2 ** 22:
        # The flat index is an exact integer below 2^22: its bits show through the mantissa of
        # flat + 1.5 * 2^23 (no saturating convert). The selects above keep XLA from folding the
        # constant into the rounding.
        flat = jax.lax.bitcast_convert_type(flat + _MAGIC, jnp.int32) - _MAGIC_BITS
    else:
        flat = flat.astype(jnp.int32)
    d_centre = df.reshape(-1).at[flat].get(mode="promise_in_bounds")
    ox = gx - rx
    oy = gy - ry
    off = jnp.sqrt(ox * ox + oy * oy + _TINY2) * res
    return jnp.where(inside, d_centre, 0.0) - off


def _parked(obstacles: Obstacles, predict: bool):
    """Obstacle centres/velocities/radii with masked slots parked far away (no per-point mask)."""
    m = obstacles.mask
    pos = jnp.where(m[:, None], jnp.asarray(obstacles.position, jnp.float32), _FAR)
    vel = jnp.where(m[:, None], jnp.asarray(obstacles.velocity, jnp.float32), 0.0)
    if not predict:
        vel = jnp.zeros_like(vel)
    rad = jnp.where(m, jnp.asarray(obstacles.radius, jnp.float32), 0.0)
    return pos, vel, rad


def obstacle_clearance(px: jax.Array, py: jax.Array, times: jax.Array, obstacles: Obstacles,
                       predict: bool) -> jax.Array:
    """Distance (m) from points to the nearest masked obstacle disc (``_FAR``-ish when none).

    ``px``, ``py``: same shape ``S``, m; ``times``: s, the time of each point's sample, of a shape
    that trails ``S`` and broadcasts against it (e.g. ``(T,)`` for ``S = (N, T)``; obstacles are
    predicted there when ``predict``).
    """
    pos, vel, rad = _parked(obstacles, predict)
    times = jnp.asarray(times, jnp.float32)
    tshape = times.shape
    tt = times.reshape(-1)
    # Centres at each sample time, shape=(K,) + times.shape. Written as a (K, 2) x (2, T) product
    # on purpose: XLA never fuses a dot into its consumers, so the centres are materialised once
    # instead of being re-derived (mask selects, multiply-adds) inside the per-point loop.
    basis = jnp.stack([jnp.ones_like(tt), tt])  # shape=(2, T')
    coef = jnp.concatenate([jnp.stack([pos[:, 0], vel[:, 0]], axis=1),
                            jnp.stack([pos[:, 1], vel[:, 1]], axis=1)])  # shape=(2K, 2)
    centres = jnp.dot(coef, basis, precision=jax.lax.Precision.HIGHEST)  # shape=(2K, T')
    k_obs = pos.shape[0]
    cx = centres[:k_obs].reshape((-1,) + tshape)
    cy = centres[k_obs:].reshape((-1,) + tshape)
    lead = (1,) * (jnp.ndim(px) - len(tshape))  # explicit ranks (no implicit promotion)
    cx = cx.reshape((-1,) + lead + tshape)
    cy = cy.reshape((-1,) + lead + tshape)
    out = None
    for k in range(pos.shape[0]):  # K is static and small: unrolled so that XLA fuses it all
        ex = px - cx[k]
        ey = py - cy[k]
        d = jnp.sqrt(ex * ex + ey * ey + _TINY2) - rad[k]
        out = d if out is None else _select_min(out, d)
    return out


def clearance_at(px: jax.Array, py: jax.Array, times: jax.Array, config: DWAConfig,
                 world: StaticWorld, obstacles: Obstacles) -> jax.Array:
    """Clearance (m) of the robot disc at points ``px, py`` at ``times`` (s, broadcastable)."""
    d = static_clearance(px, py, world)
    d = _select_min(d, obstacle_clearance(px, py, times, obstacles, config.predict_obstacles))
    return d - config.robot_radius


# ---------------------------------------------------------------------------------- density
def local_density(xy: jax.Array, world: StaticWorld, sensor_range: float) -> jax.Array:
    """Blocked-cell fraction rho in the ``(2r+1)^2`` square around the cell of ``xy`` (shape=(2,)).

    ``r = floor(sensor_range / res)`` cells. Cells beyond the array count as blocked. O(1): four
    reads of the integral image. Returns shape=(), float32 in [0, 1].
    """
    s = world.integral_image
    h, w = world.occupancy.shape
    res = world.resolution
    r = jnp.floor(sensor_range / res)
    cx = jnp.floor(xy[0] / res)
    cy = jnp.floor(xy[1] / res)
    x0 = jnp.clip(cx - r, 0, w).astype(jnp.int32)
    x1 = jnp.clip(cx + r + 1, 0, w).astype(jnp.int32)
    y0 = jnp.clip(cy - r, 0, h).astype(jnp.int32)
    y1 = jnp.clip(cy + r + 1, 0, h).astype(jnp.int32)
    inside_blocked = s[y1, x1] - s[y0, x1] - s[y1, x0] + s[y0, x0]
    inside_area = ((x1 - x0) * (y1 - y0)).astype(jnp.float32)
    full = (2.0 * r + 1.0) ** 2
    return jnp.clip((inside_blocked + (full - inside_area)) / full, 0.0, 1.0)


def scaled_alpha(params: DWAParams, config: DWAConfig, density: jax.Array) -> jax.Array:
    """``alpha * exp(density_factor * (density_reference - rho))`` when density scaling is on."""
    if not config.density_scaled_alpha:
        return jnp.asarray(params.alpha, jnp.float32)
    return params.alpha * jnp.exp(params.density_factor * (config.density_reference - density))


# ---------------------------------------------------------------------------------- terms
def heading_term(end_xy: jax.Array, end_theta: jax.Array, target: jax.Array) -> jax.Array:
    """``1 - |angle from end heading to the bearing of target| / pi`` in [0, 1].

    ``end_xy``: shape ``S + (2,)`` m; ``end_theta``: shape ``S`` rad; ``target``: shape=(2,) m. A
    rollout ending on the target scores 1 (and its gradient stays finite).
    """
    dx = target[0] - end_xy[..., 0]
    dy = target[1] - end_xy[..., 1]
    near = dx * dx + dy * dy < _TINY2
    # Double where: atan2 never sees (0, 0), whose gradient is NaN.
    bearing = jnp.arctan2(jnp.where(near, 0.0, dy), jnp.where(near, 1.0, dx))
    diff = jnp.where(near, 0.0, wrap_angle(bearing - end_theta))
    return 1.0 - jnp.abs(diff) / jnp.pi


def velocity_term(v: jax.Array, config: DWAConfig) -> jax.Array:
    """``(v - v_min) / (v_max - v_min)`` clipped to [0, 1] (1 everywhere if the range is empty)."""
    span = config.v_max - config.v_min
    if span <= 0:
        return jnp.ones_like(v)
    return jnp.clip((v - config.v_min) / span, 0.0, 1.0)


def dist_term(clearance: jax.Array, safety_distance: jax.Array, cap: float) -> jax.Array:
    """Clearance beyond the safety margin, m, clipped to ``[0, cap]``."""
    return jnp.clip(clearance - safety_distance, 0.0, cap)


def normalise(term: jax.Array, admissible: jax.Array) -> jax.Array:
    """The paper's sigma: ``term / sum(term over admissible)``; zero when that sum is zero.

    ``term``: shape ``(..., N)``, normalised along the last axis; ``admissible`` broadcasts to it.
    """
    total = jnp.sum(jnp.where(admissible, term, 0.0), axis=-1, keepdims=True)
    ok = total > 0
    return jnp.where(ok, term / jnp.where(ok, total, 1.0), 0.0)


# ---------------------------------------------------------------------------------- candidates
def heading_target(config: DWAConfig, local_goal: jax.Array, goal: jax.Array) -> jax.Array:
    """What the heading term aims at: the next key node (improved) or the final goal."""
    target = local_goal if config.heading_to_key_node else goal
    return jnp.asarray(target, jnp.float32)


def candidate_geometry(config: DWAConfig, state: RobotState, target: jax.Array,
                       world: StaticWorld, obstacles: Obstacles) -> CandidateGeometry:
    """Roll out every window candidate and evaluate clearance, admissibility, heading, velocity.

    The rollout is closed-form and separable: positions are ``xy + v_i * chord(omega_j, t)``, so the
    trigonometry costs ``n_omega * T`` evaluations and each of the ``n_v * n_omega * T`` points
    costs one multiply-add per axis, one distance-field gather and ``K`` disc distances.
    """
    pose = jnp.asarray(state.pose, jnp.float32)
    nv, nw, steps, dt = config.n_v, config.n_omega, config.horizon, config.dt
    vs, ws = window_axes(state.velocity, config)  # shape=(nv,), (nw,)
    times = sample_times(dt, steps)  # shape=(T,), s
    # The barrier keeps XLA from re-deriving the trigonometry inside the per-point loop.
    chord = jax.lax.optimization_barrier(jnp.stack(chord_xy(pose[2], ws, times)))  # (2, nw, T)
    chx, chy = chord[0], chord[1]  # shape=(nw, T) each, m per m/s, contiguous in T
    v3 = vs[:, None, None]
    px = pose[0] + v3 * chx[None]  # shape=(nv, nw, T), m
    py = pose[1] + v3 * chy[None]
    c = clearance_at(px, py, times, config, world, obstacles)  # shape=(nv, nw, T), m

    n = nv * nw
    controls = jnp.stack([jnp.broadcast_to(vs[:, None], (nv, nw)),
                          jnp.broadcast_to(ws[None, :], (nv, nw))], axis=-1).reshape(n, 2)
    v = controls[:, 0]
    # One pass over the horizon gives both the minimum clearance and the number of samples before
    # the first contact (T when none): a single variadic reduce is the only consumer of the
    # per-point pipeline, so XLA fuses that pipeline into it instead of materialising pieces.
    step_idx = jnp.asarray(np.arange(steps, dtype=np.float32)).reshape(1, 1, steps)
    key = jnp.where(c < 0, step_idx, float(steps))
    clearance, clear_steps = jax.lax.reduce(
        (c, key), (jnp.float32(jnp.inf), jnp.float32(steps)),
        lambda a, b: (jnp.minimum(a[0], b[0]), jnp.minimum(a[1], b[1])), (2,))
    clearance = clearance.reshape(n)
    clear_steps = clear_steps.reshape(n)
    hit = clear_steps < steps
    contact_distance = jnp.where(hit, jnp.abs(v) * clear_steps * dt, jnp.inf)
    can_brake = jnp.where(hit, v * v <= 2.0 * config.a_max * jnp.abs(v) * clear_steps * dt, True)
    first_clear = clear_steps > 0  # the first sample (t = dt) has clearance >= 0
    admissible = can_brake & first_clear

    theta = pose[2] + ws[:, None] * times[None, :]  # shape=(nw, T), rad (unwrapped)
    end_xy = jnp.stack([px[:, :, -1], py[:, :, -1]], axis=-1)  # shape=(nv, nw, 2)
    end_theta = jnp.broadcast_to(theta[None, :, -1], (nv, nw))
    heading = heading_term(end_xy, end_theta, target).reshape(n)

    rollouts = jnp.stack([px, py, jnp.broadcast_to(wrap_angle(theta)[None], (nv, nw, steps))],
                         axis=-1).reshape(n, steps, 3)
    density = local_density(pose[:2], world, config.sensor_range)
    return CandidateGeometry(controls=controls, rollouts=rollouts, clearance=clearance,
                             contact_distance=contact_distance,
                             admissible=admissible, heading=heading,
                             velocity=velocity_term(v, config), density=density)


def combine_scores(params: DWAParams, config: DWAConfig,
                   geometry: CandidateGeometry) -> CandidateScores:
    """Weight and normalise the terms: the only part of the DWA that depends on ``params``.

    Smooth in every parameter (the admissible set is fixed by the geometry), so a differentiable
    relaxation can reuse it and replace the argmax by a softmax over ``score``.
    """
    adm = geometry.admissible
    dist = dist_term(geometry.clearance, params.safety_distance, config.sensor_range)
    # One reduction for the three sums and the admissible count (fewer kernels per step).
    terms = jnp.stack([geometry.heading, dist, geometry.velocity, jnp.ones_like(dist)])
    totals = jnp.sum(jnp.where(adm[None, :], terms, 0.0), axis=-1, keepdims=True)  # shape=(4, 1)
    ok = totals > 0
    heading_n, dist_n, velocity_n, _ = jnp.where(ok, terms / jnp.where(ok, totals, 1.0), 0.0)
    n_admissible = totals[3, 0].astype(jnp.int32)
    alpha_eff = scaled_alpha(params, config, geometry.density)
    score = alpha_eff * heading_n + params.delta * dist_n + params.gamma * velocity_n
    return CandidateScores(geometry=geometry, dist=dist, heading_n=heading_n, dist_n=dist_n,
                           velocity_n=velocity_n, alpha_eff=alpha_eff, score=score,
                           n_admissible=n_admissible)


def score_candidates(params: DWAParams, config: DWAConfig, state: RobotState,
                     local_goal: jax.Array, goal: jax.Array, world: StaticWorld,
                     obstacles: Obstacles) -> CandidateScores:
    """Per-candidate rollouts, admissibility and scores of one DWA step (same arguments as
    :func:`jaxnav.dwa.step.dwa_step`). Unused fields (e.g. ``rollouts``) cost nothing under jit."""
    target = heading_target(config, local_goal, goal)
    geometry = candidate_geometry(config, state, target, world, obstacles)
    return combine_scores(params, config, geometry)
