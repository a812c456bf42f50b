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
- dynamic obstacles: ``|p - c_k(t)| - r_k - obstacle_margin`` for each masked disc, its centre
  ``c_k(t) = c_k + u_k t`` predicted at the point's time from its current velocity when
  ``config.predict_obstacles``, else ``c_k`` (seen where it is now). ``config.obstacle_margin``
  (m) makes sensed obstacles count larger than they are: their motion is a prediction (a weaving
  obstacle's straight-line one errs by decimetres over the horizon), the map is not, so both
  margins below hold against obstacles with this much more room;

minus ``config.robot_radius``; negative means contact. A candidate's clearance is the minimum over
its horizon.

**Admissibility** (Fox, Burgard & Thrun 1997, with hard margins). Margins (:func:`relaxed_margin`):
``m = min(h, max(c_0 - s, min(c_0, h / 2)))`` with ``h = config.hard_margin``, ``s =``
:data:`MARGIN_SLACK` (2 cm) and ``c_0`` the clearance (bound) at the pose now (t = 0), computed
separately against the map (``m_s``) and against the obstacles (``m_o``). Normally ``m = h``; a
robot already within ``h + s`` (a start by a wall, an obstacle that came close) may lose ``s``
(the bound's own error, which would otherwise freeze it where it stands) but not go below
``h / 2``, and one already below ``h / 2`` may get no closer than it is. A candidate is
admissible iff

- **map**: the robot can brake before the first rollout sample whose static clearance is below
  ``m_s`` (Fox's rule: with ``d_c`` the arc length to the last sample before it, infinite when
  the whole horizon keeps the margin, ``v^2 <= 2 a_max d_c``), and its first sample (t = dt)
  keeps ``m_s``. The robot is a disc, so turning never causes contact and no angular analogue is
  needed; braking along the same arc reaches only points already checked. Contact beyond the
  horizon is not seen;
- **obstacles**: the whole rollout keeps ``m_o`` from every sensed obstacle, predicted along
  the rollout's own timing. Braking is no defence against something that moves into the robot
  (Fox's rule would accept a slow candidate that a head-on obstacle runs over two seconds
  later), so a candidate the prediction says will come too close at any time of the horizon is
  out; when that leaves nothing, recovery picks the least bad (:mod:`jaxnav.dwa.step`).

**Terms** (all maximised, each >= 0):

- ``heading = 1 - |wrap(bearing(end -> target) - theta_end)| / pi`` in [0, 1]: the heading error
  at the rollout's end with respect to the bearing from the rollout's end to the target; target =
  the next key node (``local_goal``) when ``config.heading_to_key_node`` else the final ``goal``;
- ``dist`` (m, :func:`jaxnav.dwa.critics.clearance.dist_term`): with ``e = clearance - safety_distance``, ``min(e, cap) +
  min(e, 0)``, floored at its value for ``clearance = -(2 robot_radius + obstacle_margin)`` (the
  robot's centre inside an obstacle disc of its own size) and shifted by it so that it is >= 0. Every trajectory farther than ``D + cap`` from everything scores the same (the
  classic DWA cap); below that the score falls with the clearance, twice as fast inside the soft
  margin D (such a trajectory stays admissible while it keeps the hard margin and can brake), and
  on into predicted overlap, so that among candidates that all come too close -- a head-on
  obstacle that every rollout is predicted to touch -- the least overlap still wins;
- ``velocity = (v - v_min) / (v_max - v_min)`` in [0, 1] (``= v / v_max`` for the paper's
  ``v_min = 0``; reversing ranks below standing still). With a speed limit ``v_ref`` (the
  simulator passes :func:`approach_speed` to the improved DWA: slow down before a key node where
  the route turns, since at 20 deg/s a robot at 1 m/s turns on a 2.9 m radius), the term is
  folded there: ``velocity = (v_ref - v_min - |v - v_ref|) / (v_max - v_min)``, the paper's values
  below ``v_ref`` and falling at the same slope above it. ``v`` is the speed of the rollout's
  last period: the candidate's own speed for ``config.rollout = "constant"`` (the paper), where a
  speed ramp ends for ``"ramp"`` / ``"ramp_v"`` (:func:`candidate_paths`).

**Normalisation**: heading and velocity by the paper's sigma (divided by their sums over the
admissible candidates), dist likewise or, with ``config.normalisation = "range"``, by its range
over the admissible candidates (at least ``clearance_range``) times their count; each zero when
its denominator is zero.

**Density-scaled alpha** (improved DWA, ``config.density_scaled_alpha``): ``rho`` = blocked-cell
fraction of the ``(2r+1)^2``-cell square centred on the robot's cell, ``r = floor(sensor_range /
res)``, from the integral image in O(1). Cells beyond the array count as blocked (the map border is a
wall and padding is blocked), so padding a map to a batch shape does not change ``rho``. Then
``alpha_eff = alpha * exp(density_factor * (density_reference - rho))``: smaller heading weight in
clutter, larger in open space, unchanged at ``rho = density_reference``; smooth in both
parameters.

**Score** ``= alpha_eff * heading_n + delta * dist_n + gamma * velocity_n``: each term is a
critic of :mod:`jaxnav.dwa.critics` (``config.critics`` names them), weighted in
:func:`combine_scores`; the DWA picks the
admissible argmax (:func:`jaxnav.dwa.step.select_candidate`); a differentiable relaxation can
replace that by a softmax over ``score`` restricted to ``admissible``.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav.dwa.critics import combine
from jaxnav.dwa.dynamics import arc_end, chord_xy, horner, ramp_chords, wrap_angle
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
    clearance: jax.Array  # shape=(N,), float32, m: min clearance over the horizon (both kinds)
    contact_distance: jax.Array  # shape=(N,), float32, m: d_c to the static margin (inf: never)
    admissible: jax.Array  # shape=(N,), bool: can brake before the hard margin, first step keeps it
    heading: jax.Array  # shape=(N,), float32 in [0, 1]: raw heading term
    velocity: jax.Array  # shape=(N,), float32 in [0, 1]: raw velocity term
    density: jax.Array  # shape=(), float32 in [0, 1]: local blocked-cell fraction rho
    current_clearance: jax.Array  # shape=(), float32, m: clearance bound at the pose now
    static_clearance: jax.Array  # shape=(N,), float32, m: min over the horizon, static map only
    obstacle_clearance: jax.Array  # shape=(N,), m: min over the horizon, obstacles (+ margin)
    static_admissible: jax.Array  # shape=(N,), bool: the map part of admissibility alone


class CandidateScores(NamedTuple):
    """Per-candidate scores of one DWA step (see the module docstring for conventions)."""

    geometry: CandidateGeometry
    dist: jax.Array  # shape=(N,), float32, m: raw clearance term (zeros without that critic)
    terms: jax.Array  # shape=(C, N), float32: each critic (config.critics order), normalised
    weights: jax.Array  # shape=(C,), float32: each critic's weight
    alpha_eff: jax.Array  # shape=(), float32: heading weight after density scaling (0 without)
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


def obstacle_square_distances(px: jax.Array, py: jax.Array, times: jax.Array,
                              obstacles: Obstacles, predict: bool
                              ) -> tuple[list[jax.Array], jax.Array]:
    """Squared distances (m^2, plus a tiny constant) from points to each obstacle's centre, and
    the radii: ``([d2_0, ..., d2_{K-1}], rad)``, each ``d2_k`` of the points' shape ``S``.

    Arguments as :func:`obstacle_clearance`, which is ``min_k sqrt(d2_k) - rad_k``. A minimum
    over samples may be taken on ``d2_k`` before the square root (sqrt and the subtraction are
    monotone under rounding, so the result is the same float): one root per obstacle and
    candidate instead of one per obstacle and point.
    """
    pos, vel, rad = _parked(obstacles, predict)
    times = jnp.asarray(times, jnp.float32)
    tshape = times.shape
    tt = times.reshape(-1)
    # Centres at each sample time, shape=(K,) + times.shape, materialised once (the barrier, on
    # one stacked array: on separate arrays it does not stop XLA from re-deriving them, mask
    # selects and multiply-adds, inside the per-point loop). Elementwise, not as a matrix
    # product: XLA's CPU dot runs the rows of a batch through different kernels, with and
    # without fused multiply-adds, so the centres, and then the episode, would depend on the
    # robot's place in the batch.
    cx, cy = jax.lax.optimization_barrier(jnp.stack([pos[:, 0:1] + vel[:, 0:1] * tt[None, :],
                                                     pos[:, 1:2] + vel[:, 1:2] * tt[None, :]]))
    k_obs = pos.shape[0]
    cx = cx.reshape((-1,) + tshape)
    cy = cy.reshape((-1,) + tshape)
    lead = (1,) * (jnp.ndim(px) - len(tshape))  # explicit ranks (no implicit promotion)
    cx = cx.reshape((-1,) + lead + tshape)
    cy = cy.reshape((-1,) + lead + tshape)
    d2 = []
    for k in range(k_obs):  # K is static and small: unrolled so that XLA fuses it all
        ex = px - cx[k]
        ey = py - cy[k]
        d2.append(ex * ex + ey * ey + _TINY2)
    return d2, rad


def obstacle_clearance(px: jax.Array, py: jax.Array, times: jax.Array, obstacles: Obstacles,
                       predict: bool) -> jax.Array:
    """Distance (m) from points to the nearest masked obstacle disc (``_FAR``-ish when none).

    ``px``, ``py``: same shape ``S``, m; ``times``: s, the time of each point's sample, of a shape
    that trails ``S`` and broadcasts against it (e.g. ``(T,)`` for ``S = (N, T)``; obstacles are
    predicted there when ``predict``).
    """
    d2, rad = obstacle_square_distances(px, py, times, obstacles, predict)
    return _clearance_from_square_distances(d2, rad)


def _clearance_from_square_distances(d2, rad):
    """``min_k sqrt(d2[k]) - rad[k]`` over the obstacles (m), elementwise."""
    out = None
    for k, d2_k in enumerate(d2):
        d = jnp.sqrt(d2_k) - rad[k]
        out = d if out is None else _select_min(out, d)
    return out


def dwell_clearance(px: jax.Array, py: jax.Array, t0: float, t1: float,
                    obstacles: Obstacles, predict: bool) -> jax.Array:
    """Distance (m) from points (``px``, ``py``, same shape) to the nearest masked obstacle disc
    over the time interval ``[t0, t1]`` (s): the point against the segment each centre sweeps,
    ``c_k + u_k t`` for t in it (only ``c_k`` without ``predict``). ``_FAR``-ish when none."""
    pos, vel, rad = _parked(obstacles, predict)
    out = None
    for k in range(pos.shape[0]):
        ax = pos[k, 0] + vel[k, 0] * t0
        ay = pos[k, 1] + vel[k, 1] * t0
        bx = vel[k, 0] * (t1 - t0)
        by = vel[k, 1] * (t1 - t0)
        ex = px - ax
        ey = py - ay
        bb = bx * bx + by * by
        u = jnp.clip((ex * bx + ey * by) / jnp.maximum(bb, _TINY2), 0.0, 1.0)
        dx = ex - u * bx
        dy = ey - u * by
        d = jnp.sqrt(dx * dx + dy * dy + _TINY2) - rad[k]
        out = d if out is None else _select_min(out, d)
    return out


def clearance_at(px: jax.Array, py: jax.Array, times: jax.Array, config: DWAConfig,
                 world: StaticWorld, obstacles: Obstacles) -> jax.Array:
    """Clearance (m) of the robot disc at points ``px, py`` at ``times`` (s, broadcastable);
    obstacle discs count ``config.obstacle_margin`` larger."""
    d = static_clearance(px, py, world)
    d = _select_min(d, obstacle_clearance(px, py, times, obstacles, config.predict_obstacles)
                    - config.obstacle_margin)
    return d - config.robot_radius


def segment_clearance(a: jax.Array, b: jax.Array, world: StaticWorld, samples: int) -> jax.Array:
    """Lower bound (m) on the distance from the segment ``[a, b]`` (shape=(2,) each, m) to the
    nearest blocked cell square (outside the map counts as blocked).

    ``samples`` (static) points at the centres of equal pieces, each bound by
    :func:`static_clearance` minus half a piece (the true distance is 1-Lipschitz along the
    segment). Shape=(), float32.
    """
    f = jnp.asarray((np.arange(samples, dtype=np.float32) + 0.5) / samples)  # shape=(S,)
    a = jnp.asarray(a, jnp.float32)
    b = jnp.asarray(b, jnp.float32)
    px = a[0] + f * (b[0] - a[0])
    py = a[1] + f * (b[1] - a[1])
    d = b - a
    half_piece = 0.5 * jnp.sqrt(jnp.sum(d * d) + _TINY2) / samples
    return jnp.min(static_clearance(px, py, world)) - half_piece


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


# ---------------------------------------------------------------------------------- terms
# atan(r) = r * P(r^2) on [0, 1]: a degree-17 odd polynomial fitted here (least squares with
# Lawson's minimax reweighting); it errs by < 1e-7 rad evaluated in float32, about one ulp of
# pi / 4.
_ATAN_COEF = (0.99999989, -0.33332597, 0.19985907, -0.14161229, 0.10498946, -0.07234858,
              0.03978123, -0.01440136, 0.00245673)


def abs_angle_between(ax, ay, bx, by) -> jax.Array:
    """``|angle|`` (rad, in [0, pi]) between the vectors ``(ax, ay)`` and ``(bx, by)`` (arrays
    that broadcast); 0 when either is zero.

    ``atan2(|a x b|, a . b)`` with the arctangent reduced to [0, 1] and taken from a polynomial
    (:data:`_ATAN_COEF`, < 1e-7 rad): XLA's CPU ``atan2`` is scalar code, about 18 ns per element
    against 1-2 ns for this, and the DWA needs one per candidate. Smooth except where the
    vectors are parallel or a vector is zero (as ``atan2`` itself).
    """
    cross = jnp.abs(ax * by - ay * bx)
    dot = ax * bx + ay * by
    adot = jnp.abs(dot)
    swap = cross > adot
    hi = jnp.where(swap, cross, adot)
    lo = jnp.where(swap, adot, cross)
    r = lo / jnp.where(hi > 0, hi, 1.0)  # in [0, 1]
    t = r * horner(r * r, _ATAN_COEF)  # atan(lo / hi) in [0, pi / 4]
    t = jnp.where(swap, 0.5 * jnp.pi - t, t)  # atan(cross / |dot|) in [0, pi / 2]
    return jnp.where(dot < 0, jnp.pi - t, t)


def heading_direction_term(end_x, end_y, cos_end, sin_end, target: jax.Array) -> jax.Array:
    """``1 - |angle from end heading to the bearing of target| / pi`` in [0, 1], from the end
    positions (m) and the cosine and sine of the end headings: arrays that broadcast together
    (same rank; e.g. ``(1, nw)`` headings for ``(nv, nw)`` positions, so that their cosine and
    sine are taken once per turn rate). ``target``: shape=(2,) m. A rollout ending on the target
    scores 1 (and its gradient stays finite)."""
    dx = target[0] - end_x
    dy = target[1] - end_y
    near = dx * dx + dy * dy < _TINY2
    angle = abs_angle_between(cos_end, sin_end, jnp.where(near, 1.0, dx), jnp.where(near, 0.0, dy))
    return 1.0 - jnp.where(near, 0.0, angle) / jnp.pi


def velocity_term(v: jax.Array, config: DWAConfig, v_ref=None) -> jax.Array:
    """The paper's ``(v - v_min) / (v_max - v_min)``, folded at the reference speed ``v_ref``
    (m/s, shape (); default ``v_max``, where the fold changes nothing): ``(v_ref - v_min - |v -
    v_ref|) / (v_max - v_min)``, clipped to [0, 1] (1 everywhere if the range is empty).

    Folding keeps the paper's values below ``v_ref`` -- small at rest, so that under the sigma
    normalisation the term's relative spread, and with it the urge to get going, is large -- and
    lets them fall off at the same slope above it.
    """
    span = config.v_max - config.v_min
    if span <= 0:
        return jnp.ones_like(v)
    if v_ref is None:
        return jnp.clip((v - config.v_min) / span, 0.0, 1.0)
    v_ref = jnp.clip(jnp.asarray(v_ref, jnp.float32), config.v_min, config.v_max)
    return jnp.clip((v_ref - config.v_min - jnp.abs(v - v_ref)) / span, 0.0, 1.0)


def normalise(term: jax.Array, admissible: jax.Array, floor=0.0, term_max=1.0) -> jax.Array:
    """The paper's sigma, floored: ``term / max(sum(term over admissible), floor * n * term_max)``
    with ``n`` the admissible count; zero when that denominator is zero.

    ``term``: shape ``(..., N)``, normalised along the last axis; ``admissible`` broadcasts to it.
    ``floor = 0`` is the paper's sigma (``term / sum``). (:func:`combine_scores` does the same for
    its three terms in one reduction; this is the readable form.)
    """
    adm = jnp.broadcast_to(admissible, term.shape)
    total = jnp.sum(jnp.where(adm, term, 0.0), axis=-1, keepdims=True)
    count = jnp.sum(adm.astype(term.dtype), axis=-1, keepdims=True)
    den = jnp.maximum(total, floor * count * term_max)
    ok = den > 0
    return jnp.where(ok, term / jnp.where(ok, den, 1.0), 0.0)


# ---------------------------------------------------------------------------------- candidates
def heading_target(config: DWAConfig, local_goal: jax.Array, goal: jax.Array) -> jax.Array:
    """What the heading term aims at: the next key node (improved) or the final goal."""
    target = local_goal if config.heading_to_key_node else goal
    return jnp.asarray(target, jnp.float32)


#: How much clearance (m) a rollout may lose against the pose's own when the robot is already
#: inside the hard margin: about the clearance bound's own error at 5 cm sub-cells.
MARGIN_SLACK = 0.02


def relaxed_margin(here: jax.Array, hard_margin: float) -> jax.Array:
    """The margin a rollout must keep (m) given the clearance ``here`` at the pose now:
    ``min(h, max(here - slack, min(here, h / 2)))`` (module docstring)."""
    h = hard_margin
    return jnp.minimum(h, jnp.maximum(here - MARGIN_SLACK, jnp.minimum(here, 0.5 * h)))


class CandidatePaths(NamedTuple):
    """The rollouts of one step's window candidates (:func:`candidate_paths`)."""

    vs: jax.Array  # shape=(nv,), m/s: the sampled first-period speeds
    ws: jax.Array  # shape=(nw,), rad/s: the sampled first-period turn rates
    px: jax.Array  # shape=(nv, nw, T), m: x at t = dt..T dt
    py: jax.Array  # shape=(nv, nw, T), m
    theta: jax.Array  # shape=(nw, T), rad (unwrapped): heading, the same for every speed
    v_end: jax.Array  # shape=(nv,), m/s: the speed of the rollout's last period
    # shape=(nv, T + 1), m: distance driven after k = 0..T periods (ramps only; None when held:
    # then it is |v| k dt)
    travelled: jax.Array | None = None
    # Held rollouts only (else None): shape=(4, nw), where each turn rate's arc ends per unit
    # speed (cx, cy) and the end heading's cosine and sine (:func:`jaxnav.dwa.dynamics.arc_end`):
    # the heading and dwell terms read these instead of the rollouts' strided last samples.
    end_arc: jax.Array | None = None


def candidate_paths(config: DWAConfig, state: RobotState) -> CandidatePaths:
    """Roll out the window candidates (``config.rollout``, see :class:`DWAConfig`).

    ``"constant"`` (the classic DWA): candidate ``(v_i, w_j)`` is held over the horizon, in
    closed form, ``xy + v_i * chord(w_j, t)``. ``"ramp"`` (as nav2's DWB generator accelerates
    towards its samples, here with the window's own accelerations): candidate ``(v_i, w_j)`` is
    the first period of a ramp that keeps changing the speed by ``v_i - v`` and the turn rate by
    ``w_j - w`` every period, clipped to the limits, so that a robot at rest sees where
    accelerating takes it and a fast one sees itself stop (or, with ``v_min < 0``, go on into
    reverse down to ``v_min``); ``"ramp_v"`` ramps the speed only
    (turn rate held), ``"ramp_omega"`` the turn rate only (speed held). Each period is an exact
    arc; a ramp's speeds are linear in the period index until they reach a limit, so positions
    stay separable (:func:`jaxnav.dwa.dynamics.ramp_chords`). The first period is the candidate
    itself in every mode, so the window, the controls and the choice keep their meaning. Fox's
    braking rule of admissibility is applied to the first period's speed ``v`` with the distance
    to the first sample inside the margin counted the stricter way, ``min(|v| k dt, distance the
    ramp drives in k periods)``: for a held speed both are the same; a decelerating ramp drives
    less than ``|v| k dt``, an accelerating one gets there sooner (smaller ``k``).
    """
    pose = jnp.asarray(state.pose, jnp.float32)
    nw, steps, dt = config.n_omega, config.horizon, config.dt
    vs, ws = window_axes(state.velocity, config)  # shape=(nv,), (nw,)
    if config.rollout == "constant":
        times = sample_times(dt, steps)
        # The barrier keeps XLA from re-deriving the trigonometry inside the per-point loop.
        # |omega| <= omega_max in the window: the half-turn over the horizon is bounded statically.
        max_half = 0.5 * config.omega_max * steps * dt
        # The arcs' ends go through the same barrier: the heading term's fusions then read four
        # (nw,) arrays instead of re-deriving them (with the pose's sine and cosine) each.
        chord, end_arc = jax.lax.optimization_barrier(
            (jnp.stack(chord_xy(pose[2], ws, times, max_half)),
             jnp.stack(arc_end(pose[2], ws, float(np.float32(dt) * np.float32(steps)),
                               max_half))))
        v3 = vs[:, None, None]
        px = pose[0] + v3 * chord[0][None]  # shape=(nv, nw, T), m
        py = pose[1] + v3 * chord[1][None]
        theta = pose[2] + ws[:, None] * times[None, :]
        return CandidatePaths(vs, ws, px, py, theta, vs, end_arc=end_arc)
    v0 = jnp.asarray(state.velocity[0], jnp.float32)
    w0 = jnp.asarray(state.velocity[1], jnp.float32)
    ramp_v = config.rollout in ("ramp", "ramp_v")
    ramp_w = config.rollout in ("ramp", "ramp_omega")
    sums, theta = ramp_chords(pose[2], ws, ws - w0 if ramp_w else jnp.zeros_like(ws),
                              config.omega_max, dt, steps)
    m = np.arange(1, steps + 1, dtype=np.float32)
    # The first period's speeds exactly inside the limits (samples of a window collapsed onto a
    # limit may lie an ulp outside), so that the periods below the limit are a prefix.
    vs_in = jnp.clip(vs, config.v_min, config.v_max)
    dv = vs_in - v0 if ramp_v else jnp.zeros_like(vs)  # shape=(nv,): speed change per period
    base = vs_in - dv  # speed of period m is base + m dv
    # ... written from the first period's speed, so that period 1 is vs_in exactly
    linear = vs_in[:, None] + dv[:, None] * jnp.asarray(m[None, :] - 1.0)  # shape=(nv, T)
    # The limit a ramp runs into (a held speed: itself, never reached beyond it).
    v_lim = jnp.where(dv > 0, config.v_max, jnp.where(dv < 0, config.v_min, vs_in))
    # Periods before the speed reaches its limit (a prefix: linear is monotone in m).
    free = (linear >= config.v_min) & (linear <= config.v_max)
    m_free = jnp.sum(jnp.cumprod(free.astype(jnp.int32), axis=-1), axis=-1)  # (nv,), 1..T
    # Speed v_m = base + m dv for m <= m_free, v_lim after: position = xy + v_lim S0_k +
    # ((base - v_lim) S0_k + dv S1_k if k <= m_free else the same at k = m_free).
    padded = jnp.concatenate([jnp.zeros((4, nw, 1), jnp.float32), sums], axis=-1)
    at_lim = jnp.take(padded, m_free, axis=-1)  # shape=(4, nw, nv): sums at k = m_free
    c0 = base - v_lim  # shape=(nv,)
    frozen_x = c0[:, None] * at_lim[0].T + dv[:, None] * at_lim[2].T  # shape=(nv, nw)
    frozen_y = c0[:, None] * at_lim[1].T + dv[:, None] * at_lim[3].T
    c0, d3, vl = c0[:, None, None], dv[:, None, None], v_lim[:, None, None]
    before = jnp.asarray(m[None, None, :]) <= m_free[:, None, None]  # shape=(nv, 1, T)
    px = pose[0] + vl * sums[0][None] + jnp.where(before, c0 * sums[0][None] + d3 * sums[2][None],
                                                  frozen_x[..., None])
    py = pose[1] + vl * sums[1][None] + jnp.where(before, c0 * sums[1][None] + d3 * sums[3][None],
                                                  frozen_y[..., None])
    speeds = jnp.where(before[:, 0, :], linear, v_lim[:, None])  # shape=(nv, T), m/s
    travelled = jnp.concatenate([jnp.zeros((vs.shape[0], 1), jnp.float32),
                                 jnp.cumsum(jnp.abs(speeds) * dt, axis=-1)], axis=-1)
    return CandidatePaths(vs, ws, px, py, theta, speeds[:, -1], travelled)


def candidate_geometry(config: DWAConfig, state: RobotState, target: jax.Array,
                       world: StaticWorld, obstacles: Obstacles,
                       speed_limit: jax.Array | None = None) -> CandidateGeometry:
    """Roll out every window candidate and evaluate clearance, admissibility, heading, velocity.

    ``speed_limit`` (m/s, shape (), optional): the velocity term's reference speed
    (:func:`velocity_term`; None = ``v_max``, the paper's term), e.g.
    :func:`jaxnav.sim.rules.approach_speed`.

    The rollouts (:func:`candidate_paths`) are separable in (speed, turn rate), so the
    trigonometry costs ``n_omega * T`` evaluations and each of the ``n_v * n_omega * T`` points
    costs one (``"constant"``) or three (ramps) multiply-adds per axis, one distance-field gather
    and ``K`` disc distances.
    """
    pose = jnp.asarray(state.pose, jnp.float32)
    nv, nw, steps, dt = config.n_v, config.n_omega, config.horizon, config.dt
    times = sample_times(dt, steps)  # shape=(T,), s
    paths = candidate_paths(config, state)
    vs, ws, px, py, theta = paths.vs, paths.ws, paths.px, paths.py, paths.theta
    r = config.robot_radius
    c_s = static_clearance(px, py, world) - r  # shape=(nv, nw, T), m
    # Per obstacle the squared distances only: their minimum over the horizon is taken before
    # the square root (the same float as the minimum of the roots).
    d2_o, rad_o = obstacle_square_distances(px, py, times, obstacles, config.predict_obstacles)

    n = nv * nw
    controls = jnp.stack([jnp.broadcast_to(vs[:, None], (nv, nw)),
                          jnp.broadcast_to(ws[None, :], (nv, nw))], axis=-1).reshape(n, 2)
    v = controls[:, 0]
    # The hard margins, shrinking to 0 as the clearance now falls from 2 to 1 margins and to the
    # clearance itself below 0 (module docstring): the bound's own error would otherwise freeze
    # a robot that starts by a wall.
    zero_t = jnp.zeros((1,), jnp.float32)
    here_s = static_clearance(pose[0:1], pose[1:2], world)[0] - r
    here_o = obstacle_clearance(pose[0:1], pose[1:2], zero_t, obstacles,
                                config.predict_obstacles)[0] - (config.obstacle_margin + r)
    m_s = relaxed_margin(here_s, config.hard_margin)
    m_o = relaxed_margin(here_o, config.hard_margin)
    # One pass over the horizon gives the minimum clearances and the number of samples before the
    # first static point inside the margin (T when none): a single variadic reduce is the only
    # consumer of the per-point pipeline, so XLA fuses that pipeline into it instead of
    # materialising pieces.
    step_idx = jnp.asarray(np.arange(steps, dtype=np.float32)).reshape(1, 1, steps)
    key = jnp.where(c_s < m_s, step_idx, float(steps))
    inf = jnp.float32(jnp.inf)
    min_s, clear_steps, *min_d2 = jax.lax.reduce(
        (c_s, key, *d2_o), (inf, jnp.float32(steps)) + (inf,) * len(d2_o),
        lambda a, b: tuple(jnp.minimum(x, y) for x, y in zip(a, b)), (2,))
    min_s = min_s.reshape(n)
    min_o = (_clearance_from_square_distances(min_d2, rad_o)
             - (config.obstacle_margin + r)).reshape(n)
    if paths.end_arc is not None:
        # From the arcs' ends (nw values): XLA would otherwise re-derive the rollouts' strided
        # last samples, and the end headings' trigonometry, in each fusion that reads them.
        cx, cy, end_c, end_s = (a[None, :] for a in paths.end_arc)
        end_x, end_y = pose[0] + vs[:, None] * cx, pose[1] + vs[:, None] * cy
    else:
        end_x, end_y = px[:, :, -1], py[:, :, -1]
        end_c, end_s = jnp.cos(theta[None, :, -1]), jnp.sin(theta[None, :, -1])
    if config.dwell_horizon > 0:
        # Where a rollout ends the robot may have to stand: it must not be in the way of what
        # an obstacle sweeps over the next dwell_horizon seconds (one capsule per obstacle).
        t_end = float(steps * dt)
        dwell = dwell_clearance(end_x, end_y, t_end, t_end + config.dwell_horizon,
                                obstacles, config.predict_obstacles).reshape(n) \
            - (config.obstacle_margin + r)
        min_o = _select_min(min_o, dwell)
    clearance = _select_min(min_s, min_o)
    clear_steps = clear_steps.reshape(n)
    hit = clear_steps < steps
    if paths.travelled is None:  # held: the distance to the last safe sample is |v| k dt
        contact_distance = jnp.where(hit, jnp.abs(v) * clear_steps * dt, jnp.inf)
        can_brake = jnp.where(hit, v * v <= 2.0 * config.a_max * jnp.abs(v) * clear_steps * dt,
                              True)
    else:  # a ramp: that or what the ramp drives there, whichever is less
        k = clear_steps.astype(jnp.int32).reshape(nv, nw)
        d_ramp = jnp.take_along_axis(paths.travelled, k, axis=1).reshape(n)
        d_c = _select_min(jnp.abs(v) * clear_steps * dt, d_ramp)
        contact_distance = jnp.where(hit, d_c, jnp.inf)
        can_brake = jnp.where(hit, v * v <= 2.0 * config.a_max * d_c, True)
    first_clear = clear_steps > 0  # the first sample (t = dt) keeps the static margin
    # The velocity term's speed: the rollout's last period's (the candidate's own when held).
    v_end = jnp.repeat(paths.v_end, nw)
    static_ok = can_brake & first_clear
    admissible = static_ok & (min_o >= m_o)

    heading = heading_direction_term(end_x, end_y, end_c, end_s, target).reshape(n)

    rollouts = jnp.stack([px, py, jnp.broadcast_to(wrap_angle(theta)[None], (nv, nw, steps))],
                         axis=-1).reshape(n, steps, 3)
    density = local_density(pose[:2], world, config.sensor_range)
    return CandidateGeometry(controls=controls, rollouts=rollouts, clearance=clearance,
                             contact_distance=contact_distance,
                             current_clearance=_select_min(here_s, here_o),
                             static_clearance=min_s, obstacle_clearance=min_o,
                             static_admissible=static_ok,
                             admissible=admissible, heading=heading,
                             velocity=velocity_term(v_end, config, speed_limit),
                             density=density)


def combine_scores(params: DWAParams, config: DWAConfig,
                   geometry: CandidateGeometry) -> CandidateScores:
    """Weight and normalise the critics (``config.critics``, :mod:`jaxnav.dwa.critics`): the only
    part of the DWA that depends on ``params``.

    Smooth in every parameter (the admissible set is fixed by the geometry), so a differentiable
    relaxation can reuse it and replace the argmax by a softmax over ``score``.
    """
    c = combine(params, config, geometry)
    names = config.critics
    dist = c.raw[names.index("clearance")] if "clearance" in names else jnp.zeros_like(c.score)
    alpha_eff = c.weights[names.index("heading")] if "heading" in names else jnp.float32(0.0)
    return CandidateScores(geometry=geometry, dist=dist, terms=c.terms, weights=c.weights,
                           alpha_eff=alpha_eff, score=c.score, n_admissible=c.n_admissible)


def score_candidates(params: DWAParams, config: DWAConfig, state: RobotState,
                     local_goal: jax.Array, goal: jax.Array, world: StaticWorld,
                     obstacles: Obstacles, speed_limit: jax.Array | None = None
                     ) -> CandidateScores:
    """Per-candidate rollouts, admissibility and scores of one DWA step (same arguments as
    :func:`jaxnav.dwa.step.dwa_step`). Unused fields (e.g. ``rollouts``) cost nothing under jit."""
    target = heading_target(config, local_goal, goal)
    geometry = candidate_geometry(config, state, target, world, obstacles, speed_limit)
    return combine_scores(params, config, geometry)
