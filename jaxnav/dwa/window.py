"""The dynamic window: the velocities reachable within one control period, and its samples.

For the current velocity ``(v, omega)`` the window is

    [v - a_max dt, v + a_max dt] ∩ [v_min, v_max]  ×  [omega - alpha_max dt, omega + alpha_max dt]
    ∩ [-omega_max, omega_max].

If the current velocity lies so far outside the limits that the intersection is empty (only
possible for a state that was set by hand), each interval collapses to the nearest limit: the
bounds are the reachable interval's ends clipped into the limits, so ``lo <= hi`` always holds.

Candidates are the ``n_v x n_omega`` grid spanning the window, evenly spaced and including both
ends; with an odd count and an unclipped window the centre sample is the current velocity. With
``n = 1`` the single sample is the window's centre. The flattened order is v-major: candidate
``i * n_omega + j`` is ``(v_i, omega_j)``.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav.dwa.types import DWAConfig


class WindowBounds(NamedTuple):
    """The dynamic window of one robot, all shape=(), float32."""

    v_lo: jax.Array  # m/s
    v_hi: jax.Array  # m/s
    omega_lo: jax.Array  # rad/s
    omega_hi: jax.Array  # rad/s


def window_bounds(velocity: jax.Array, config: DWAConfig) -> WindowBounds:
    """The window for the current ``velocity`` (shape=(2,): v m/s, omega rad/s)."""
    velocity = jnp.asarray(velocity, jnp.float32)
    v, w = velocity[0], velocity[1]
    dv = config.a_max * config.dt
    dw = config.alpha_max * config.dt
    v_lo = jnp.clip(v - dv, config.v_min, config.v_max)
    v_hi = jnp.clip(v + dv, config.v_min, config.v_max)
    w_lo = jnp.clip(w - dw, -config.omega_max, config.omega_max)
    w_hi = jnp.clip(w + dw, -config.omega_max, config.omega_max)
    return WindowBounds(v_lo, v_hi, w_lo, w_hi)


def _weights(n: int) -> np.ndarray:
    """Rows ``(1 - f, f)`` for ``n`` evenly spaced ``f`` in [0, 1] (``f = 1/2`` when ``n = 1``):
    sample ``i`` is ``(1 - f_i) lo + f_i hi``, exact at both ends."""
    f = np.full(1, 0.5) if n == 1 else np.arange(n) / (n - 1)
    return np.stack([1.0 - f, f]).astype(np.float32)


def clip_to_window(control: jax.Array, bounds: WindowBounds) -> jax.Array:
    """``control`` (shape=(..., 2)) clipped into the window (removes float rounding only)."""
    v = jnp.clip(control[..., 0], bounds.v_lo, bounds.v_hi)
    w = jnp.clip(control[..., 1], bounds.omega_lo, bounds.omega_hi)
    return jnp.stack([v, w], axis=-1)


def window_axes(velocity: jax.Array, config: DWAConfig) -> tuple[jax.Array, jax.Array]:
    """The sampled speeds, shape=(n_v,) m/s, and turn rates, shape=(n_omega,) rad/s.

    Interior samples may lie one float ulp outside the window (see :func:`clip_to_window`).
    """
    b = window_bounds(velocity, config)
    wv, ww = _weights(config.n_v), _weights(config.n_omega)
    # Elementwise, not as a matrix product: XLA's CPU dot runs the rows of a batch through
    # different kernels, with and without fused multiply-adds, so a robot's samples, and then
    # its whole episode, would depend on its place in the batch
    # (tests/test_dwa_step.py::test_a_robots_step_does_not_depend_on_its_place_in_the_batch).
    # Both axes go through one barrier as one array (a barrier on separate arrays does not stop
    # XLA from re-deriving them): materialised once, not inside every per-point loop.
    s = jax.lax.optimization_barrier(jnp.concatenate([
        jnp.asarray(wv[0]) * b.v_lo + jnp.asarray(wv[1]) * b.v_hi,
        jnp.asarray(ww[0]) * b.omega_lo + jnp.asarray(ww[1]) * b.omega_hi]))
    return s[:config.n_v], s[config.n_v:]


def dynamic_window(velocity: jax.Array, config: DWAConfig) -> jax.Array:
    """Candidate controls, shape=(n_v * n_omega, 2), float32: ``(v m/s, omega rad/s)``, v-major."""
    b = window_bounds(velocity, config)
    vs, ws = window_axes(velocity, config)
    vs = jnp.clip(vs, b.v_lo, b.v_hi)
    ws = jnp.clip(ws, b.omega_lo, b.omega_hi)
    grid_v = jnp.broadcast_to(vs[:, None], (config.n_v, config.n_omega))
    grid_w = jnp.broadcast_to(ws[None, :], (config.n_v, config.n_omega))
    return jnp.stack([grid_v, grid_w], axis=-1).reshape(config.n_candidates, 2)
