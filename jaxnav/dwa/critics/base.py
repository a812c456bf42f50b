"""A DWA scoring term as a named critic: its raw per-candidate term, its weight and how it is
normalised over the admissible candidates; :func:`combine` weights the critics that
``DWAConfig.critics`` names into the candidates' scores (``docs/architecture.md``)."""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxnav.dwa.types import DWAConfig, DWAParams
from jaxnav.errors import ConfigError

#: How a critic's raw term is normalised over the admissible candidates: ``"sum"``, the paper's
#: sigma (``term / sum``); ``"range"``, ``(term - min) / (max(max - min, clearance_range) * n)``.
NORMALISERS = ("sum", "range")


class Critic(NamedTuple):
    """One scoring term. ``term(params, config, geometry) -> (N,)`` raw values (>= 0, larger is
    better) from the candidates' :class:`~jaxnav.dwa.scoring.CandidateGeometry`;
    ``weight(params, config, geometry) -> ()``; ``normaliser(config)`` one of
    :data:`NORMALISERS`."""

    name: str
    term: Callable
    weight: Callable
    normaliser: Callable[[DWAConfig], str]


_CRITICS: dict[str, Critic] = {}


def register_critic(critic: Critic, *, replace: bool = False) -> None:
    """Make ``critic`` available to ``DWAConfig(critics=(..., critic.name))``."""
    if critic.name in _CRITICS and not replace:
        raise ConfigError(f"critic {critic.name!r} is already registered", field="critics")
    _CRITICS[critic.name] = critic


def critics() -> list[str]:
    """Registered critic names."""
    return sorted(_CRITICS)


def get_critic(name: str) -> Critic:
    """The registered critic called ``name``."""
    if name not in _CRITICS:
        raise ConfigError(f"unknown critic {name!r}; available: {', '.join(critics())}",
                          field="critics")
    return _CRITICS[name]


class Combined(NamedTuple):
    """The weighted critics of one DWA step, in ``DWAConfig.critics`` order (C critics)."""

    raw: jax.Array  # shape=(C, N), float32: raw terms
    terms: jax.Array  # shape=(C, N), float32: normalised over the admissible candidates
    weights: jax.Array  # shape=(C,), float32
    score: jax.Array  # shape=(N,), float32: sum of weight * normalised term
    n_admissible: jax.Array  # shape=(), int32


def combine(params: DWAParams, config: DWAConfig, geometry) -> Combined:
    """Weight and normalise the critics of ``config.critics`` over ``geometry``'s admissible
    candidates: one reduction gives every critic's sum and the admissible count."""
    chosen = [get_critic(name) for name in config.critics]
    if not chosen:
        raise ConfigError("needs at least one critic", field="critics")
    adm = geometry.admissible
    raw = [jnp.asarray(c.term(params, config, geometry), jnp.float32) for c in chosen]
    stacked = jnp.stack(raw + [jnp.ones_like(raw[0])])
    totals = jnp.sum(jnp.where(adm[None, :], stacked, 0.0), axis=-1, keepdims=True)  # (C+1, 1)
    count = totals[-1:]  # shape=(1, 1): admissible candidates
    ok = totals > 0
    normed = jnp.where(ok, stacked / jnp.where(ok, totals, 1.0), 0.0)[:-1]
    n_admissible = totals[-1, 0].astype(jnp.int32)
    terms = []
    for c, x, s in zip(chosen, raw, normed):
        how = c.normaliser(config)
        if how == "range":
            big = jnp.float32(1e30)
            lo = jnp.min(jnp.where(adm, x, big))
            hi = jnp.max(jnp.where(adm, x, -big))
            span = jnp.maximum(hi - lo, params.clearance_range)
            n_adm = jnp.maximum(count[0, 0], 1.0)
            s = jnp.where(count[0, 0] > 0, (x - lo) / (span * n_adm), 0.0)
        elif how != "sum":
            raise ConfigError(f"critic {c.name!r}: normaliser must be one of "
                              f"{', '.join(NORMALISERS)}, got {how!r}", field="critics")
        terms.append(s)
    weights = [jnp.asarray(c.weight(params, config, geometry), jnp.float32) for c in chosen]
    score = weights[0] * terms[0]
    for w, s in zip(weights[1:], terms[1:]):
        score = score + w * s
    return Combined(raw=jnp.stack(raw), terms=jnp.stack(terms), weights=jnp.stack(weights),
                    score=score, n_admissible=n_admissible)


__all__ = ["NORMALISERS", "Combined", "Critic", "combine", "critics", "get_critic",
           "register_critic"]
