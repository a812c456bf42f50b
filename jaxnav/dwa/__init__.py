"""DWA local planner for one robot, pure JAX (vmap at the call site, jit by the caller).

See :mod:`jaxnav.dwa.scoring` for the conventions (clearance, admissibility, terms,
normalisation, density-scaled alpha) and :mod:`jaxnav.dwa.step` for recovery.
"""

from jaxnav.dwa.dynamics import integrate, rollout, wrap_angle
from jaxnav.dwa.scoring import (
                                CandidateGeometry,
                                CandidateScores,
                                candidate_geometry,
                                clearance_at,
                                combine_scores,
                                local_density,
                                score_candidates,
                                static_clearance,
)
from jaxnav.dwa.step import Recovery, dwa_step, recovery, recovery_control, select_candidate
from jaxnav.dwa.types import (
    RECOVERY_MODES,
    DWAConfig,
    DWAOutput,
    DWAParams,
    Obstacles,
    RobotState,
    StaticWorld,
)
from jaxnav.dwa.window import WindowBounds, dynamic_window, window_axes, window_bounds
from jaxnav.dwa.world import stack_static_worlds, static_world_from_grid, static_world_shape

__all__ = [
    "RECOVERY_MODES", "CandidateGeometry", "CandidateScores", "DWAConfig", "DWAOutput", "DWAParams", "Obstacles",
    "RobotState", "StaticWorld", "WindowBounds", "candidate_geometry", "clearance_at",
    "combine_scores", "dwa_step", "dynamic_window", "integrate", "local_density", "Recovery", "recovery", "recovery_control",
    "rollout", "score_candidates", "select_candidate", "stack_static_worlds",
    "static_clearance", "static_world_from_grid", "static_world_shape", "window_axes",
    "window_bounds", "wrap_angle",
]
