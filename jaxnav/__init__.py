"""jaxnav: JAX-vectorised batch planning for AGV navigation parameter sweeps.

Data flow: maps -> Grid -> global planner (CPU A*) -> key nodes -> episode simulator (JAX DWA)
-> sweep driver -> results store. See README.md and DESIGN.md.
"""

from jaxnav.errors import (ConfigError, JaxnavError, MapFormatError, PlanningError,
                           ScenarioError)
from jaxnav.astar import AStarConfig, PlanResult, plan, plan_many
from jaxnav.grid import Grid
from jaxnav.maps import generate, load_map, load_scen, random_start_goal, save_map, uniform, warehouse

__version__ = "0.1.0"

__all__ = [
    "AStarConfig", "ConfigError", "Grid", "PlanResult", "plan", "plan_many", "JaxnavError", "MapFormatError", "PlanningError", "ScenarioError",
    "__version__", "generate", "load_map", "load_scen", "random_start_goal", "save_map",
    "uniform", "warehouse",
]
