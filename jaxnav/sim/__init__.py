"""Episode simulator: scenarios, dynamic obstacles, the episode scan and its metrics.

``simulate`` (CPU planning + one batched JAX call) is the entry point; the pieces below it are
public so that sweeps can batch once and vmap over parameter sets (``simulate_sweep``).
``simulate`` and the pipeline names load on first use, so that importing a piece (a scenario
file's reader, say) does not import the planners.
"""

from jaxnav.sim.batching import batch_scenarios, batch_shapes, robot_config, route_nodes, steps_for
from jaxnav.sim.clearance import exact_static_distance, row_blocked_neighbours
from jaxnav.sim.driver import (
    run_chunked,
    run_episode,
    run_episode_jit,
    simulate_batch,
    simulate_batch_jit,
    simulate_sweep,
    simulate_sweep_jit,
)
from jaxnav.sim.generator import generate_scenarios, write_scenarios
from jaxnav.sim.obstacle_clearance import swept_obstacle_gaps
from jaxnav.sim.obstacles import (
    AgentState,
    ObstacleTracks,
    obstacle_positions,
    obstacle_velocities,
    obstacles_present,
    sense,
    tracks_from_specs,
    yield_holds,
)
from jaxnav.sim.scenario import (
    FORMAT,
    OBSTACLE_KINDS,
    ObstacleSpec,
    Scenario,
    load_scenario,
    save_scenario,
    scenario_from_dict,
    scenario_to_dict,
)
from jaxnav.sim.sensing import line_of_sight
from jaxnav.sim.step import finish_episode, init_carry, sim_step
from jaxnav.sim.types import (
    REASONS,
    TRAJECTORY_COLUMNS,
    EpisodeBatch,
    EpisodeOutput,
    SimCarry,
    SimOptions,
)

__all__ = [
    "AgentState", "FORMAT", "OBSTACLE_KINDS", "REASONS", "TRAJECTORY_COLUMNS", "EpisodeBatch",
    "EpisodeOutput",
    "GlobalPlan", "ObstacleSpec", "ObstacleTracks", "Pipeline", "Scenario", "SimCarry",
    "SimOptions", "as_params", "batch_scenarios", "batch_shapes", "exact_static_distance",
    "finish_episode", "generate_scenarios", "get_pipeline", "init_carry", "line_of_sight",
    "load_scenario", "obstacle_positions",
    "obstacle_velocities", "obstacles_present", "pipelines", "register_pipeline", "robot_config",
    "route_nodes", "row_blocked_neighbours", "run_chunked", "run_episode", "run_episode_jit",
    "save_scenario", "scenario_from_dict", "scenario_to_dict", "sense", "sim_step", "simulate",
    "simulate_batch", "simulate_batch_jit", "simulate_sweep", "simulate_sweep_jit", "steps_for",
    "swept_obstacle_gaps", "tracks_from_specs", "write_scenarios", "yield_holds",
]

#: Names this package hands on from the modules above it, loaded on first use.
_LAZY = {"simulate": "jaxnav.sim.api", "as_params": "jaxnav.sim.api",
         "GlobalPlan": "jaxnav.pipelines", "Pipeline": "jaxnav.pipelines",
         "get_pipeline": "jaxnav.pipelines", "pipelines": "jaxnav.pipelines",
         "register_pipeline": "jaxnav.pipelines"}


def __getattr__(name):
    if name in _LAZY:
        import importlib
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
