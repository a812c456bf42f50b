"""The motion-law fit of the search-planner experiment (scripts/search_planner_check.py) against
the scenario's own motion law: what its findings in docs/measurements/navigation.md rest on."""

import sys
from pathlib import Path

import numpy as np
import pytest

from jaxnav.sim.scenario import ObstacleSpec

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
from search_planner_check import fit_motion  # noqa: E402


def _track(spec, t_now, span, noise=(0.0, 0.0), seed=0):
    """Rows (t, x, y, vx, vy) every 0.1 s over the last ``span`` seconds, as the script senses."""
    rng = np.random.default_rng(seed)
    eps = 1e-4
    rows = []
    for t in np.arange(t_now - span, t_now + 1e-9, 0.1):
        p = spec.position_at(t) + rng.normal(0.0, noise[0], 2)
        v = (spec.position_at(t + eps) - spec.position_at(t - eps)) / (2 * eps)
        rows.append((t, *p, *(v + rng.normal(0.0, noise[1], 2))))
    return np.array(rows)


WEAVE = ObstacleSpec(kind="sinusoidal", position=(2.0, 1.0), velocity=(0.5, -0.2), radius=0.3,
                     amplitude=0.6, period=5.5)
LINE = ObstacleSpec(kind="linear", position=(2.0, 1.0), velocity=(-0.4, 0.3), radius=0.3)


@pytest.mark.parametrize("span", [0.6, 1.5, 4.0])
def test_an_exact_track_identifies_the_weave(span):
    t_now = 7.3
    f = fit_motion(_track(WEAVE, t_now, span), t_now)
    tt = t_now + np.arange(1, 81) * 0.1
    truth = np.array([WEAVE.position_at(t) for t in tt])
    assert np.abs(f(tt) - truth).max() < 1e-3
    # the momentary velocity misses it by decimetres over the 8 s: the test can tell them apart
    h = _track(WEAVE, t_now, span)
    momentary = h[-1, 1:3] + np.outer(tt - t_now, h[-1, 3:5])
    assert np.hypot(*(momentary - truth).T).max() > 0.3


def test_a_straight_track_stays_straight_and_a_short_one_is_momentary():
    t_now = 4.0
    tt = t_now + np.arange(1, 51) * 0.1
    truth = np.array([LINE.position_at(t) for t in tt])
    for span in (0.2, 2.0):  # 0.2 s: shorter than min_span, the momentary velocity
        assert np.abs(fit_motion(_track(LINE, t_now, span), t_now)(tt) - truth).max() < 1e-6
    short = _track(WEAVE, t_now, 0.2)
    expect = short[-1, 1:3] + np.outer(tt - t_now, short[-1, 3:5])
    np.testing.assert_allclose(fit_motion(short, t_now)(tt), expect)


def test_with_noise_a_straight_track_is_not_given_a_sway():
    t_now = 6.0
    noise = (0.02, 0.05)
    h = _track(LINE, t_now, 3.0, noise, seed=3)
    tt = t_now + np.arange(1, 31) * 0.1
    expect = h[-1, 1:3] + np.outer(tt - t_now, h[-1, 3:5])  # the momentary (noisy) line
    np.testing.assert_allclose(fit_motion(h, t_now, noise=noise)(tt), expect)


def test_a_sway_wider_than_max_amp_is_not_trusted():
    # 1.9 m of sway at 45 degrees: 1.34 m along each axis, 1.9 m along the sway
    wide = ObstacleSpec(kind="sinusoidal", position=(2.0, 1.0), velocity=(0.5, 0.5),
                        radius=0.3, amplitude=1.9, period=12.0)
    t_now = 6.0
    h = _track(wide, t_now, 2.0)
    tt = t_now + np.arange(1, 31) * 0.1
    momentary = h[-1, 1:3] + np.outer(tt - t_now, h[-1, 3:5])
    np.testing.assert_allclose(fit_motion(h, t_now, max_amp=1.5)(tt), momentary)
    truth = np.array([wide.position_at(t) for t in tt])
    assert np.abs(fit_motion(h, t_now, max_amp=2.5)(tt) - truth).max() < 1e-3
