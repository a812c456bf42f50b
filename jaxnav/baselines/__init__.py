"""The paper's comparison methods (Table 1-2): A*-APF and RRT-DWA.

The artificial potential field controller (:mod:`jaxnav.baselines.apf`) and the RRT planner
(:mod:`jaxnav.baselines.rrt`); their pipelines, ``"astar-apf"`` and ``"rrt-dwa"``, are
:mod:`jaxnav.pipelines.baselines`.
"""

from jaxnav.baselines.apf import (
    APFController,
    APFForces,
    APFParams,
    apf_control,
    apf_controller,
    apf_forces,
    apf_step,
    interpolated_distance,
)
from jaxnav.baselines.rrt import RRTConfig, RRTResult, rrt_plan, rrt_plan_many, segment_free

__all__ = [
    "APFController", "APFForces", "APFParams", "RRTConfig", "RRTResult", "apf_control",
    "apf_controller", "apf_forces", "apf_step", "interpolated_distance", "rrt_plan",
    "rrt_plan_many", "segment_free",
]
