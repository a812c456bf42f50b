"""Pipelines: a global planner paired with a local-planner configuration, by name.

:func:`jaxnav.simulate` runs ``planner=`` one of :func:`pipelines` (or a :class:`Pipeline`
object). Registered here: ``"improved"`` and ``"traditional"`` (:mod:`.planning`), and the
paper's comparison methods ``"astar-apf"`` and ``"rrt-dwa"`` (:mod:`.baselines`); add your own
with :func:`register_pipeline`.
"""

from jaxnav.pipelines.baselines import ASTAR_APF, RRT_DWA
from jaxnav.pipelines.planning import (
    IMPROVED,
    TRADITIONAL,
    plan_margins,
    plan_routes,
    planning_grid,
    with_discs,
)
from jaxnav.pipelines.registry import (
    GlobalPlan,
    Pipeline,
    ReplanRequest,
    get_pipeline,
    pipelines,
    register_pipeline,
)

for _p in (IMPROVED, TRADITIONAL, ASTAR_APF, RRT_DWA):
    register_pipeline(_p)

__all__ = ["ASTAR_APF", "IMPROVED", "RRT_DWA", "TRADITIONAL", "GlobalPlan", "Pipeline",
           "ReplanRequest", "get_pipeline", "pipelines", "plan_margins", "plan_routes",
           "planning_grid", "register_pipeline", "with_discs"]
