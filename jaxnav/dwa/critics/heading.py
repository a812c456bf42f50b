"""The heading critic: how well a rollout's end faces the target (the next key node, or the
goal), weighted by alpha, scaled by the local obstacle density in the improved DWA."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxnav.dwa.critics.base import Critic
from jaxnav.dwa.types import DWAConfig, DWAParams


def scaled_alpha(params: DWAParams, config: DWAConfig, density: jax.Array) -> jax.Array:
    """``alpha * exp(density_factor * (density_reference - rho))`` when density scaling is on."""
    if not config.density_scaled_alpha:
        return jnp.asarray(params.alpha, jnp.float32)
    return params.alpha * jnp.exp(params.density_factor * (config.density_reference - density))


HEADING = Critic("heading", lambda params, config, g: g.heading,
                 lambda params, config, g: scaled_alpha(params, config, g.density),
                 lambda config: "sum")

__all__ = ["HEADING", "scaled_alpha"]
