"""jaxnav: JAX-vectorised batch planning for AGV navigation parameter sweeps.

Data flow: maps -> Grid -> global planner (CPU A*) -> key nodes -> episode simulator (JAX DWA)
-> sweep driver -> results store. See README.md and docs/architecture.md.
"""

from jaxnav.astar import AStarConfig, PlanResult, plan, plan_many
from jaxnav.errors import ConfigError, JaxnavError, MapFormatError, PlanningError, ScenarioError
from jaxnav.grid import Grid
from jaxnav.maps import (
    generate,
    load_map,
    load_scen,
    random_start_goal,
    save_map,
    uniform,
    warehouse,
)

__version__ = "0.1.0"

# The simulator (JAX) and the sweep driver (pandas, pyarrow) load on first use, so that
# `import jaxnav` and the map/A* tools stay quick.
_LAZY = {
    "simulate": "jaxnav.sim", "load_scenario": "jaxnav.sim", "Scenario": "jaxnav.sim",
    "save_scenario": "jaxnav.sim", "generate_scenarios": "jaxnav.sim",
    "write_scenarios": "jaxnav.sim", "ObstacleSpec": "jaxnav.sim",
    "scenario_from_dict": "jaxnav.sim", "scenario_to_dict": "jaxnav.sim",
    "plot_episode": "jaxnav.viz.episode", "animate_episode": "jaxnav.viz.episode",
    "plot_plans": "jaxnav.viz.paths",
    "DWAParams": "jaxnav.dwa", "DWAConfig": "jaxnav.dwa",
    "run_sweep": "jaxnav.sweep", "load_results": "jaxnav.sweep",
    "load_sweep_config": "jaxnav.sweep", "load_params_file": "jaxnav.params",
}


def __getattr__(name):
    if name in _LAZY:
        import importlib
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'jaxnav' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_LAZY))

__all__ = [
    "AStarConfig", "ConfigError", "Grid", "PlanResult", "plan", "plan_many", "JaxnavError", "MapFormatError", "PlanningError", "ScenarioError",
    "__version__", "generate", "load_map", "load_scen", "random_start_goal", "save_map",
    "uniform", "warehouse", *_LAZY,
]
