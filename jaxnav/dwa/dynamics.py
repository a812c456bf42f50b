"""Unicycle motion under a constant control, integrated exactly (closed-form arcs).

A robot at pose ``(x, y, theta)`` driving at constant ``(v, omega)`` for a time ``t`` turns by
``phi = omega * t`` and moves along the chord of its arc:

    x(t) = x + v * t * sinc(phi / 2) * cos(theta + phi / 2)
    y(t) = y + v * t * sinc(phi / 2) * sin(theta + phi / 2)
    theta(t) = theta + phi

with ``sinc(u) = sin(u) / u``. This is algebraically the textbook ``x + v/omega * (sin(theta +
phi) - sin(theta))`` but has no division by ``omega``: ``sinc`` is evaluated by its Taylor series
near ``u = 0`` and guarded with the "double where" so that values *and* gradients are finite for
``omega = 0`` and for tiny ``omega`` (the gradient-tuning code differentiates through it).

Headings follow the conventions of ``docs/architecture.md`` (radians from +x towards +y, y down the
map rows) and are wrapped to ``(-pi, pi]``. Everything is float32 and written for one robot;
``vmap`` at the call site.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

#: Below this |u| (rad) sinc uses its series 1 - u^2/6 + u^4/120: float32 sin(u)/u loses no
#: accuracy above it, and the series' truncation error (u^6/5040) is far below float32 eps below it.
_SINC_SERIES_BELOW = 1e-2


def wrap_angle(a: jax.Array) -> jax.Array:
    """Angles (any shape, rad) wrapped to ``(-pi, pi]``.

    Subtracts the nearest multiple of 2 pi (a round, not XLA's slow float remainder), then moves
    the two float-rounding edge cases back inside the half-open interval. Gradient 1 everywhere.
    """
    two_pi = 2.0 * math.pi
    r = a - two_pi * jnp.round(a * (1.0 / two_pi))
    r = jnp.where(r <= -math.pi, r + two_pi, r)
    return jnp.where(r > math.pi, r - two_pi, r)


def sinc_with_sin(u: jax.Array, sin_u: jax.Array) -> jax.Array:
    """``sin(u) / u`` given ``sin(u)`` (already computed), finite with finite gradients at 0."""
    small = jnp.abs(u) < _SINC_SERIES_BELOW
    u_safe = jnp.where(small, 1.0, u)  # the unused branch never sees u = 0 (double-where)
    u2 = u * u
    series = 1.0 - u2 * (1.0 / 6.0) + (u2 * u2) * (1.0 / 120.0)
    return jnp.where(small, series, sin_u / u_safe)


def sinc(u: jax.Array) -> jax.Array:
    """``sin(u) / u`` (unnormalised sinc), finite with finite gradients everywhere."""
    small = jnp.abs(u) < _SINC_SERIES_BELOW
    u_safe = jnp.where(small, 1.0, u)
    return sinc_with_sin(u, jnp.where(small, 0.0, jnp.sin(u_safe)))


#: Largest |u| (rad) for which :func:`small_angle_sin_cos` is used: its Taylor polynomials err
#: by less than 1e-8 there (the first dropped terms are u^12/13! and u^12/12!).
SMALL_ANGLE = 1.0
# Taylor coefficients in z = u^2: sin(u)/u = sum (-z)^k / (2k+1)!, cos(u) = sum (-z)^k / (2k)!.
_SINC_COEF = tuple((-1.0) ** k / math.factorial(2 * k + 1) for k in range(6))
_COS_COEF = tuple((-1.0) ** k / math.factorial(2 * k) for k in range(6))


def horner(z, coef):
    """``sum(coef[k] * z**k)`` by Horner's rule (``coef`` lowest order first, Python floats)."""
    out = coef[-1]
    for c in coef[-2::-1]:
        out = out * z + c
    return out


def small_angle_sin_cos(u: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    """``(sin(u) / u, sin(u), cos(u))`` for ``|u| <=`` :data:`SMALL_ANGLE`, by their Taylor
    polynomials: multiply-adds only, no division and no branch, smooth (finite gradients at 0).

    XLA's CPU ``sin``/``cos`` take about 3.5 ns per element pair against about 1 ns for these
    (``jaxnav bench dwa``'s rollouts need one pair per (turn rate, sample)); outside the range
    use :func:`sinc` and ``jnp.sin``/``jnp.cos``.
    """
    z = u * u
    k = horner(z, _SINC_COEF)
    return k, u * k, horner(z, _COS_COEF)


def _polynomial(max_half_angle: float | None) -> bool:
    """Whether a static half-turn bound allows :func:`small_angle_sin_cos`."""
    return max_half_angle is not None and max_half_angle <= SMALL_ANGLE


def _half_turn(half: jax.Array, max_half_angle: float | None):
    """``(sin(u) / u, sin(u), cos(u))`` of half-turn angles ``u``: the polynomials when the
    static bound allows (:func:`small_angle_sin_cos`), else ``jnp.sin``/``jnp.cos``."""
    if _polynomial(max_half_angle):
        return small_angle_sin_cos(half)
    s = jnp.sin(half)
    return sinc_with_sin(half, s), s, jnp.cos(half)


def chord_xy(theta: jax.Array, omega: jax.Array, times: jax.Array,
             max_half_angle: float | None = None) -> tuple[jax.Array, jax.Array]:
    """Displacement per unit linear speed, as separate x and y arrays.

    ``t * sinc(omega t / 2) * (cos, sin)(theta + omega t / 2)`` for ``theta`` shape=() rad,
    ``omega`` any shape ``S`` rad/s and ``times`` shape=(T,) s; each output has shape ``S + (T,)``,
    m per (m/s): the position after time ``t`` at speed ``v`` is ``xy + v * chord``. Factoring ``v``
    out lets the DWA evaluate the trigonometry once per ``(omega, t)`` and reuse it for every
    sampled ``v``; keeping x and y apart keeps the per-point loads contiguous.

    ``max_half_angle`` (static, rad): a bound on ``|omega t| / 2`` known to the caller (the DWA's
    ``omega_max * horizon * dt / 2``); at most :data:`SMALL_ANGLE`, the half-angle's sine and
    cosine come from :func:`small_angle_sin_cos` instead of ``jnp.sin``/``jnp.cos``.
    """
    omega = jnp.asarray(omega, jnp.float32)
    times = jnp.asarray(times, jnp.float32).reshape((1,) * omega.ndim + (-1,))
    half = 0.5 * omega[..., None] * times  # shape=S+(T,), rad
    sinc_half, s, c = _half_turn(half, max_half_angle)
    k = times * sinc_half  # shape=S+(T,), s
    ct, st = jnp.cos(theta), jnp.sin(theta)
    # cos/sin(theta + half) by the addition formulas: two transcendentals per (omega, t), not four.
    return k * (ct * c - st * s), k * (st * c + ct * s)


def arc_end(theta: jax.Array, omega: jax.Array, t: float, max_half_angle: float | None = None
            ) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
    """Where constant-``omega`` arcs end after time ``t`` (s, static): the chord per unit speed
    ``(cx, cy)`` (m per m/s; the same values as :func:`chord_xy` at ``t``) and the cosine and sine
    of the end heading ``theta + omega t``. ``omega``: any shape, rad/s; ``max_half_angle`` as in
    :func:`chord_xy` (within :data:`SMALL_ANGLE`, multiply-adds only: the double-angle formulas
    on the half-angle polynomials). Returns four arrays of ``omega``'s shape."""
    omega = jnp.asarray(omega, jnp.float32)
    tt = jnp.float32(t)
    half = 0.5 * omega * tt  # as chord_xy computes it, so that the chord is the same bits
    sinc_half, s, c = _half_turn(half, max_half_angle)
    k = tt * sinc_half
    ct, st = jnp.cos(theta), jnp.sin(theta)
    cx, cy = k * (ct * c - st * s), k * (st * c + ct * s)
    if _polynomial(max_half_angle):
        # double-angle formulas on the half-turn: multiply-adds only
        cos_turn, sin_turn = c * c - s * s, 2.0 * s * c
        return cx, cy, ct * cos_turn - st * sin_turn, st * cos_turn + ct * sin_turn
    end = theta + omega * tt
    return cx, cy, jnp.cos(end), jnp.sin(end)


def chord_factors(theta: jax.Array, omega: jax.Array, times: jax.Array) -> jax.Array:
    """:func:`chord_xy` stacked: shape ``S + (T, 2)``."""
    return jnp.stack(chord_xy(theta, omega, times), axis=-1)


def rollout(pose: jax.Array, v: jax.Array, omega: jax.Array, dt: float | jax.Array,
            steps: int) -> jax.Array:
    """Poses reached under constant ``(v, omega)`` at ``t = dt, 2 dt, ..., steps * dt``.

    Args:
        pose: shape=(3,), float32: x m, y m, theta rad.
        v: shape=(), m/s (negative drives backwards).
        omega: shape=(), rad/s.
        dt: s, sample spacing.
        steps: static number of samples.

    Returns:
        shape=(steps, 3), float32: x m, y m, theta rad wrapped to ``(-pi, pi]``. Exact (no
        integration error), computed in closed form per sample: no scan.
    """
    pose = jnp.asarray(pose, jnp.float32)
    v = jnp.asarray(v, jnp.float32)
    omega = jnp.asarray(omega, jnp.float32)
    times = jnp.asarray(dt, jnp.float32) * jnp.arange(1, steps + 1, dtype=jnp.float32)
    xy = pose[None, :2] + v * chord_factors(pose[2], omega, times)  # shape=(steps, 2)
    theta = wrap_angle(pose[2] + omega * times)  # shape=(steps,)
    return jnp.concatenate([xy, theta[:, None]], axis=-1)


def integrate(pose: jax.Array, v: jax.Array, omega: jax.Array,
              dt: float | jax.Array) -> jax.Array:
    """The pose after one control period ``dt`` at constant ``(v, omega)``, shape=(3,), float32.

    The simulator moves the robot with this, so the executed trajectory is the exact unicycle
    integration of the chosen controls (the same arcs the DWA scored).
    """
    return rollout(pose, v, omega, dt, 1)[0]


def ramp_chords(theta: jax.Array, first_rate: jax.Array, d_rate: jax.Array, omega_max: float,
                dt: float, steps: int) -> tuple[jax.Array, jax.Array]:
    """Unit-speed displacements of turn-rate *ramps*, summed two ways, and their headings.

    Ramp ``j`` turns at ``first_rate[j]`` (rad/s, shape=(J,)) in the first period and changes
    that by ``d_rate[j]`` (rad/s, shape=(J,)) every period after, clipped to ``[-omega_max,
    omega_max]``: during period ``m = 1..steps`` it turns at ``w_jm = clip(first_rate_j + (m -
    1) d_rate_j)``, exactly (an arc per period, as :func:`integrate` moves the robot). With
    ``u_jm`` the unit-speed displacement of period ``m`` (m per m/s), the position after ``k``
    periods at per-period speeds ``v_m`` is ``xy + sum_{m <= k} v_m u_jm``; for speeds linear in
    ``m`` (``v_m = a + b m``) that is ``a S0 + b S1`` with the prefix sums

        S0_jk = sum_{m <= k} u_jm,     S1_jk = sum_{m <= k} m u_jm,

    which is what lets the DWA keep its rollouts separable in (speed, turn rate).

    Returns ``(sums, theta)``: ``sums`` shape=(4, J, steps), ``(S0x, S0y, S1x, S1y)``; ``theta``
    shape=(J, steps), rad (unwrapped): the heading at the end of each period.
    """
    first_rate = jnp.asarray(first_rate, jnp.float32)
    d_rate = jnp.asarray(d_rate, jnp.float32)
    m = jnp.asarray(np.arange(1, steps + 1, dtype=np.float32))[None, :]  # shape=(1, T)
    rate = jnp.clip(first_rate[:, None] + d_rate[:, None] * (m - 1.0), -omega_max,
                    omega_max)  # shape=(J, T)
    turn = rate * dt  # rad turned in each period
    theta_end = theta + jnp.cumsum(turn, axis=-1)  # shape=(J, T)
    half = 0.5 * turn
    mid = theta_end - half  # heading at the middle of each period
    k = dt * sinc(half)  # chord length per unit speed
    ux, uy = k * jnp.cos(mid), k * jnp.sin(mid)  # shape=(J, T)
    # Prefix sums. Not as a product with a constant triangle: XLA's CPU dot runs the rows of a
    # batch through different kernels, with and without fused multiply-adds, so a robot's
    # rollouts would depend on its place in the batch.
    u = jnp.stack([ux, uy, ux * m, uy * m])  # shape=(4, J, T)
    sums = jnp.cumsum(u, axis=-1)
    return sums, theta_end
