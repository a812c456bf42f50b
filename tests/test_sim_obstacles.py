"""Obstacle motion against hand-computed positions, analytic velocities, sensing masks."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxnav.errors import ScenarioError
from jaxnav.sim.obstacles import (
    LINEAR,
    SINUSOIDAL,
    STATIC,
    obstacle_positions,
    obstacle_velocities,
    obstacles_present,
    sense,
    tracks_from_specs,
)
from jaxnav.sim.scenario import ObstacleSpec

SPECS = [
    ObstacleSpec("linear", (5.0, 2.0), (0.0, 0.3), 0.3),
    ObstacleSpec("sinusoidal", (3.0, 9.0), (0.5, 0.0), 0.3, amplitude=0.8, period=4.0),
    ObstacleSpec("static", (7.5, 4.5), radius=0.4, appear_at=6.0),
    ObstacleSpec("sinusoidal", (0.0, 0.0), (0.3, 0.4), 0.25, amplitude=1.0, period=2.0,
                 appear_at=1.0),
]


@pytest.fixture
def tracks():
    return tracks_from_specs(SPECS, 6)


def test_padding_and_codes(tracks):
    assert tracks.kind.shape == (6,) and tracks.p0.shape == (6, 2)
    assert list(tracks.valid) == [True] * 4 + [False] * 2
    assert list(tracks.kind[:4]) == [LINEAR, SINUSOIDAL, STATIC, SINUSOIDAL]
    with pytest.raises(ScenarioError):
        tracks_from_specs(SPECS, 3)


@pytest.mark.parametrize("t,expected", [
    # Hand-computed:
    # linear: (5, 2) + (0, 0.3) t
    # sinusoidal 1: (3, 9) + (0.5, 0) t + 0.8 sin(pi t / 2) (0, 1)   [n = (-0, 0.5)/0.5 = (0, 1)]
    # static: (7.5, 4.5)
    # sinusoidal 2: (0.3, 0.4) t + sin(pi t) (-0.8, 0.6)             [n = (-0.4, 0.3)/0.5]
    (0.0, [[5.0, 2.0], [3.0, 9.0], [7.5, 4.5], [0.0, 0.0]]),
    (1.0, [[5.0, 2.3], [3.5, 9.8], [7.5, 4.5], [0.3, 0.4]]),
    (2.0, [[5.0, 2.6], [4.0, 9.0], [7.5, 4.5], [0.6, 0.8]]),
    (2.5, [[5.0, 2.75], [4.25, 9.0 - 0.8 * math.sqrt(0.5)], [7.5, 4.5],
           [0.75 - 0.8, 1.0 + 0.6]]),
    (3.0, [[5.0, 2.9], [4.5, 8.2], [7.5, 4.5], [0.9, 1.2]]),
])
def test_positions_hand_computed(tracks, t, expected):
    got = np.asarray(obstacle_positions(tracks, t))[:4]
    assert np.allclose(got, expected, atol=1e-5), got


def test_velocities_are_the_derivative(tracks):
    f = jax.jit(obstacle_positions)
    for t in (0.0, 0.7, 1.3, 2.5, 4.0):
        h = 1e-2
        fd = (np.asarray(f(tracks, t + h), np.float64) - np.asarray(f(tracks, t - h))) / (2 * h)
        vel = np.asarray(obstacle_velocities(tracks, t))
        assert np.allclose(vel[:4], fd[:4], atol=2e-3), (t, vel, fd)
    # by hand at t = 0: sinusoid 1 is v + A (2 pi / T) n = (0.5, 0.8 * pi / 2)
    v0 = np.asarray(obstacle_velocities(tracks, 0.0))
    assert np.allclose(v0[1], [0.5, 0.4 * math.pi], atol=1e-6)
    assert np.allclose(v0[2], [0.0, 0.0])
    # jax.jacfwd agrees with the analytic form
    jac = jax.jacfwd(lambda t: obstacle_positions(tracks, t))(jnp.float32(1.1))
    assert np.allclose(jac[:4], np.asarray(obstacle_velocities(tracks, 1.1))[:4], atol=1e-4)


def test_presence(tracks):
    assert list(np.asarray(obstacles_present(tracks, 0.0))) == [True, True, False, False, False,
                                                                False]
    assert list(np.asarray(obstacles_present(tracks, 1.0))[:4]) == [True, True, False, True]
    assert list(np.asarray(obstacles_present(tracks, 6.0))[:4]) == [True, True, True, True]


def test_sense_mask_range(tracks):
    # At t = 6 every real obstacle is present. Robot at (5, 5): distances to centres:
    # linear (5, 3.8) -> 1.2; sin1 (6, 9 + 0.8 sin(3 pi)) = (6, 9) -> 4.12; static (7.5, 4.5)
    # -> 2.55; sin2 (1.8, 2.4) + sin(6 pi) n = (1.8, 2.4) -> 4.12.
    robot = jnp.array([5.0, 5.0])
    obs = sense(tracks, 6.0, robot, 3.0)
    # within range = centre distance - radius <= 3.0
    assert list(np.asarray(obs.mask)) == [True, False, True, False, False, False]
    obs = sense(tracks, 6.0, robot, 3.9)  # sin1: 4.123 - 0.3 = 3.82 <= 3.9; sin2: 4.12 - 0.25
    assert list(np.asarray(obs.mask)) == [True, True, True, True, False, False]
    obs = sense(tracks, 0.5, robot, 100.0)  # appear_at gates even within range
    assert list(np.asarray(obs.mask)) == [True, True, False, False, False, False]
    assert np.allclose(np.asarray(obs.velocity), np.asarray(obstacle_velocities(tracks, 0.5)))
    assert np.allclose(np.asarray(obs.radius)[:4], [0.3, 0.3, 0.4, 0.25])


def test_vmap_over_time(tracks):
    ts = jnp.linspace(0.0, 5.0, 11)
    batched = jax.vmap(lambda t: obstacle_positions(tracks, t))(ts)
    for i, t in enumerate(np.asarray(ts)):
        assert np.allclose(batched[i], obstacle_positions(tracks, t), atol=1e-6)
