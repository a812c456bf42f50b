"""Unicycle rollout (closed-form arcs) and the dynamic window."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxnav.dwa import DWAConfig, dynamic_window, integrate, rollout, window_bounds, wrap_angle

jax.config.update("jax_numpy_rank_promotion", "raise")

ROLLOUT = jax.jit(rollout, static_argnames="steps")


def euler(pose, v, w, dt, steps, sub=4000):
    """Fine forward-Euler integration in float64: ``sub`` sub-steps per sample."""
    x, y, th = (float(a) for a in pose)
    h = dt / sub
    out = []
    for _ in range(steps):
        for _ in range(sub):
            x += v * math.cos(th) * h
            y += v * math.sin(th) * h
            th += w * h
        out.append((x, y, th))
    return np.array(out)


@pytest.mark.parametrize("v,w", [(1.0, 0.0), (0.7, 0.35), (-0.3, -0.2), (0.5, 1e-7),
                                 (0.0, 0.3), (1.0, -2.5)])
def test_rollout_matches_fine_euler(v, w):
    pose = np.array([3.0, -1.0, 2.9])
    got = np.asarray(ROLLOUT(jnp.asarray(pose, jnp.float32), v, w, 0.1, 12))
    ref = euler(pose, v, w, 0.1, 12)
    np.testing.assert_allclose(got[:, :2], ref[:, :2], atol=2e-4)  # Euler error ~ v*w*dt^2/sub
    np.testing.assert_allclose(np.cos(got[:, 2] - ref[:, 2]), 1.0, atol=1e-10)  # same angle
    assert np.all(got[:, 2] > -math.pi) and np.all(got[:, 2] <= math.pi)


def test_closed_form_exact_for_straight_and_tiny_omega():
    pose = jnp.array([1.0, 2.0, 0.3])
    t = 0.1 * np.arange(1, 31)
    straight = np.asarray(ROLLOUT(pose, 0.8, 0.0, 0.1, 30))
    np.testing.assert_allclose(straight[:, 0], 1.0 + 0.8 * t * math.cos(0.3), atol=1e-6)
    np.testing.assert_allclose(straight[:, 1], 2.0 + 0.8 * t * math.sin(0.3), atol=1e-6)
    np.testing.assert_allclose(straight[:, 2], 0.3, atol=1e-7)
    # Tiny omega: the v/omega formula cancels catastrophically in float32; ours must not.
    for w in (1e-9, -1e-6, 1e-4, 2e-2):
        got = np.asarray(ROLLOUT(pose, 0.8, w, 0.1, 30)).astype(np.float64)
        th = 0.3 + w * t  # float64 textbook formula as the reference
        x = 1.0 + 0.8 / w * (np.sin(th) - np.sin(0.3))
        y = 2.0 - 0.8 / w * (np.cos(th) - np.cos(0.3))
        np.testing.assert_allclose(got[:, 0], x, atol=2e-6)
        np.testing.assert_allclose(got[:, 1], y, atol=2e-6)


def test_integrate_is_one_rollout_step_and_wraps_theta():
    pose = jnp.array([0.0, 0.0, 3.1])
    nxt = integrate(pose, 0.5, 1.0, 0.1)
    np.testing.assert_allclose(np.asarray(nxt), np.asarray(rollout(pose, 0.5, 1.0, 0.1, 1)[0]))
    assert -math.pi < float(nxt[2]) <= math.pi
    np.testing.assert_allclose(float(nxt[2]), 3.2 - 2 * math.pi, atol=1e-6)
    a = jnp.array([math.pi, -math.pi, 3 * math.pi, -3 * math.pi + 1e-3, 0.0, 7.0])
    wrapped = np.asarray(wrap_angle(a))
    assert np.all(wrapped > -math.pi) and np.all(wrapped <= math.pi)
    np.testing.assert_allclose(np.cos(wrapped), np.cos(np.asarray(a)), atol=1e-6)


def test_rollout_gradients_are_finite_at_zero_omega():
    def end_x(v, w):
        return jnp.sum(rollout(jnp.array([0.0, 0.0, 0.2]), v, w, 0.1, 30)[:, :2])

    for w in (0.0, 1e-8, -1e-3, 0.5):
        g = jax.grad(end_x, argnums=(0, 1))(0.6, w)
        assert all(np.isfinite(float(x)) for x in g)
    # d/d omega at 0 is the limit of the finite difference.
    g0 = float(jax.grad(end_x, argnums=1)(0.6, 0.0))
    fd = (float(end_x(0.6, 1e-3)) - float(end_x(0.6, -1e-3))) / 2e-3
    np.testing.assert_allclose(g0, fd, rtol=2e-3)


def test_dynamic_window_bounds_and_samples():
    cfg = DWAConfig(n_v=11, n_omega=21)
    vel = jnp.array([0.5, 0.1])
    b = window_bounds(vel, cfg)
    np.testing.assert_allclose(float(b.v_lo), 0.5 - 0.02, atol=1e-7)
    np.testing.assert_allclose(float(b.v_hi), 0.5 + 0.02, atol=1e-7)
    dw = cfg.alpha_max * cfg.dt
    np.testing.assert_allclose(float(b.omega_lo), 0.1 - dw, atol=1e-7)
    np.testing.assert_allclose(float(b.omega_hi), 0.1 + dw, atol=1e-7)
    c = np.asarray(dynamic_window(vel, cfg))
    assert c.shape == (231, 2)
    vs = c.reshape(11, 21, 2)[:, 0, 0]
    ws = c.reshape(11, 21, 2)[0, :, 1]
    np.testing.assert_allclose(vs, np.linspace(0.48, 0.52, 11), atol=1e-7)
    np.testing.assert_allclose(ws, np.linspace(0.1 - dw, 0.1 + dw, 21), atol=1e-7)
    # Odd counts, unclipped window: the current velocity is the centre candidate.
    np.testing.assert_allclose(c[115], [0.5, 0.1], atol=1e-7)


def test_dynamic_window_clipped_by_limits_and_single_sample():
    cfg = DWAConfig(n_v=5, n_omega=3)
    c = np.asarray(dynamic_window(jnp.array([0.0, cfg.omega_max]), cfg))
    assert c[:, 0].min() == 0.0 and abs(c[:, 0].max() - 0.02) < 1e-7  # v_min = 0 clips
    np.testing.assert_allclose(c[:, 1].max(), cfg.omega_max, atol=1e-7)  # omega_max clips
    one = DWAConfig(n_v=1, n_omega=1)
    c1 = np.asarray(dynamic_window(jnp.array([1.0, 0.0]), one))
    np.testing.assert_allclose(c1, [[(0.98 + 1.0) / 2, 0.0]], atol=1e-7)  # centre of window
    # A state far outside the limits collapses the window onto the nearest limit.
    b = window_bounds(jnp.array([5.0, -3.0]), cfg)
    assert float(b.v_lo) == float(b.v_hi) == cfg.v_max
    assert float(b.omega_lo) == float(b.omega_hi) == np.float32(-cfg.omega_max)


def test_small_angle_polynomials_match_float64_trigonometry():
    from jaxnav.dwa.dynamics import SMALL_ANGLE, small_angle_sin_cos
    u = np.linspace(-SMALL_ANGLE, SMALL_ANGLE, 20001)
    k, s, c = (np.asarray(a, np.float64) for a in small_angle_sin_cos(jnp.asarray(u, jnp.float32)))
    u32 = u.astype(np.float32).astype(np.float64)  # the argument the polynomials saw
    safe = np.where(u32 == 0, 1.0, u32)
    np.testing.assert_allclose(k, np.where(u32 == 0, 1.0, np.sin(u32) / safe), rtol=0, atol=2e-7)
    np.testing.assert_allclose(s, np.sin(u32), rtol=0, atol=2e-7)
    np.testing.assert_allclose(c, np.cos(u32), rtol=0, atol=2e-7)
    g = jax.grad(lambda x: sum(small_angle_sin_cos(x)))(jnp.float32(0.0))
    assert float(g) == pytest.approx(1.0)  # d/du (sinc + sin + cos) at 0 = 0 + 1 - 0


@pytest.mark.parametrize("theta", [0.0, 2.9, -1.7])
def test_chord_and_arc_end_with_the_small_angle_bound_equal_the_trigonometric_ones(theta):
    from jaxnav.dwa.dynamics import arc_end, chord_xy
    cfg = DWAConfig()
    w = jnp.asarray(np.linspace(-cfg.omega_max, cfg.omega_max, 21), jnp.float32)
    t = jnp.asarray(0.1 * np.arange(1, 31), jnp.float32)
    bound = 0.5 * cfg.omega_max * 3.0
    fast = chord_xy(jnp.float32(theta), w, t, bound)
    exact = chord_xy(jnp.float32(theta), w, t)
    for a, b in zip(fast, exact):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=0, atol=1e-6)
    # float64 reference: t sinc(w t / 2) (cos, sin)(theta + w t / 2)
    wd, td = np.asarray(w, np.float64)[:, None], np.asarray(t, np.float64)[None, :]
    h = wd * td / 2
    k = td * np.where(h == 0, 1.0, np.sin(h) / np.where(h == 0, 1.0, h))
    np.testing.assert_allclose(np.asarray(fast[0]), k * np.cos(theta + h), atol=1e-6)
    np.testing.assert_allclose(np.asarray(fast[1]), k * np.sin(theta + h), atol=1e-6)
    for b in (bound, None):
        cx, cy, ce, se = (np.asarray(a) for a in arc_end(jnp.float32(theta), w, 3.0, b))
        np.testing.assert_allclose(cx, np.asarray(fast[0])[:, -1], atol=1e-6)
        np.testing.assert_allclose(cy, np.asarray(fast[1])[:, -1], atol=1e-6)
        np.testing.assert_allclose(ce, np.cos(theta + 3.0 * wd[:, 0]), atol=1e-6)
        np.testing.assert_allclose(se, np.sin(theta + 3.0 * wd[:, 0]), atol=1e-6)
