"""The velocity critic: the rollout's speed, folded at the speed limit when there is one;
weighted by gamma."""

from __future__ import annotations

from jaxnav.dwa.critics.base import Critic

VELOCITY = Critic("velocity", lambda params, config, g: g.velocity,
                  lambda params, config, g: params.gamma, lambda config: "sum")

__all__ = ["VELOCITY"]
