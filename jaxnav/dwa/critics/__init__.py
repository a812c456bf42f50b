"""The DWA's scoring terms as named critics (one module per term, each with its own weight),
in the way of nav2's critics. ``DWAConfig.critics`` names the ones a step combines; add one
with :func:`register_critic`. The per-point geometry they read stays fused in
:func:`jaxnav.dwa.scoring.candidate_geometry`; only the weighting side is pluggable."""

from jaxnav.dwa.critics.base import (
    NORMALISERS,
    Combined,
    Critic,
    combine,
    critics,
    get_critic,
    register_critic,
)
from jaxnav.dwa.critics.clearance import CLEARANCE, dist_max, dist_term
from jaxnav.dwa.critics.heading import HEADING, scaled_alpha
from jaxnav.dwa.critics.velocity import VELOCITY

for _c in (HEADING, CLEARANCE, VELOCITY):
    register_critic(_c)

__all__ = ["CLEARANCE", "HEADING", "NORMALISERS", "VELOCITY", "Combined", "Critic", "combine",
           "critics", "dist_max", "dist_term", "get_critic", "register_critic", "scaled_alpha"]
