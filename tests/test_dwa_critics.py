"""The DWA's scoring terms as named critics: the default set, reordered, reduced, extended by a
registered critic, and refused by name; the per-term values the scores carry."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxnav.dwa import (
    DWAConfig,
    DWAParams,
    Obstacles,
    RobotState,
    score_candidates,
    static_world_from_grid,
)
from jaxnav.dwa.critics import Critic, critics, get_critic, register_critic
from jaxnav.errors import ConfigError
from jaxnav.grid import Grid

P = DWAParams.default()


def _case():
    occ = np.zeros((24, 24), bool)
    occ[14:16, 8:20] = True  # a rack row above the robot
    state = RobotState(jnp.asarray([2.0, 2.0, 0.3], jnp.float32),
                       jnp.asarray([0.5, 0.0], jnp.float32))
    obstacles = Obstacles(jnp.asarray([[5.5, 0.6]], jnp.float32),
                          jnp.asarray([[0.0, -0.1]], jnp.float32),
                          jnp.asarray([0.3], jnp.float32), jnp.asarray([True]))
    goal = jnp.asarray([5.0, 1.5], jnp.float32)
    return state, goal, goal, static_world_from_grid(Grid(occ, 0.25)), obstacles


def _scores(config, params=P):
    state, local_goal, goal, world, obstacles = _case()
    return jax.jit(score_candidates, static_argnames="config")(
        params, config, state, local_goal, goal, world, obstacles)


def test_the_default_critics_and_their_terms():
    assert DWAConfig.improved().critics == ("heading", "clearance", "velocity")
    assert {"heading", "clearance", "velocity"} <= set(critics())
    sc = _scores(DWAConfig.improved(normalisation="sum"))
    adm = np.asarray(sc.admissible)
    assert adm.sum() > 10
    terms, w = np.asarray(sc.terms), np.asarray(sc.weights)
    assert terms.shape == (3, adm.size) and w.shape == (3,)
    np.testing.assert_allclose(terms[:, adm].sum(axis=1), 1.0, rtol=1e-5)  # the paper's sigma
    np.testing.assert_allclose(w[1:], [P.delta, P.gamma], rtol=1e-6)
    assert float(sc.alpha_eff) == pytest.approx(float(w[0]))
    np.testing.assert_allclose(np.asarray(sc.score), (w[:, None] * terms).sum(axis=0),
                               rtol=1e-5, atol=1e-7)


def test_order_does_not_change_the_scores():
    base = _scores(DWAConfig.improved())
    turned = _scores(DWAConfig.improved(critics=("velocity", "heading", "clearance")))
    np.testing.assert_allclose(np.asarray(turned.score), np.asarray(base.score), rtol=1e-6,
                               atol=1e-7)
    np.testing.assert_array_equal(np.asarray(turned.terms)[[1, 2, 0]], np.asarray(base.terms))


def test_a_critic_left_out_is_not_scored():
    base = _scores(DWAConfig.improved())
    two = _scores(DWAConfig.improved(critics=("heading", "clearance")))
    w, t = np.asarray(base.weights), np.asarray(base.terms)
    np.testing.assert_allclose(np.asarray(two.score), w[0] * t[0] + w[1] * t[1], rtol=1e-6,
                               atol=1e-7)
    assert np.asarray(two.terms).shape[0] == 2


def test_a_registered_critic_joins_by_name():
    # Prefers slow rollouts, heavily: among the admissible candidates the slowest wins.
    name = "test_slow"
    if name not in critics():
        register_critic(Critic(name, lambda p, c, g: 1.0 - g.velocity, lambda p, c, g: 100.0,
                               lambda c: "sum"))
    sc = _scores(DWAConfig.improved(critics=("heading", "clearance", "velocity", name)))
    adm = np.asarray(sc.admissible)
    v = np.asarray(sc.controls)[:, 0]
    best = int(np.argmax(np.where(adm, np.asarray(sc.score), -np.inf)))
    assert v[best] == pytest.approx(v[adm].min())
    with pytest.raises(ConfigError, match="already registered"):
        register_critic(get_critic(name))


def test_unknown_and_empty_critics_are_refused():
    with pytest.raises(ConfigError, match="unknown critic 'nope'") as e:
        _scores(DWAConfig.improved(critics=("heading", "nope")))
    assert e.value.field == "critics"
    with pytest.raises(ConfigError, match="critic"):
        DWAConfig.improved(critics=())
    assert DWAConfig.improved(critics=["heading"]).critics == ("heading",)  # from a TOML list
