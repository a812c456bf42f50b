"""The paper's comparison methods (Table 1-2): A*-APF and RRT-DWA.

Importing this package registers their pipelines with :func:`jaxnav.sim.register_pipeline`;
``jaxnav.sim.get_pipeline`` imports it on first use of one of their names.

- ``"astar-apf"``: improved A* (the ``"improved"`` pipeline's global plan, key nodes included)
  + the artificial potential field controller of :mod:`jaxnav.baselines.apf` (default
  :class:`APFParams`), under the improved DWA configuration's limits (``DWAConfig.improved()``).
- ``"rrt-dwa"``: the RRT of :mod:`jaxnav.baselines.rrt` (default :class:`RRTConfig`, greedy
  shortcut smoothing) + the improved DWA (``DWAConfig.improved()``: heads for the next key node).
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
from jaxnav.baselines.pipelines import plan_astar_apf, plan_rrt, register_baselines
from jaxnav.baselines.rrt import RRTConfig, RRTResult, rrt_plan, rrt_plan_many, segment_free

register_baselines()

__all__ = [
    "APFController", "APFForces", "APFParams", "RRTConfig", "RRTResult", "apf_control",
    "apf_controller", "apf_forces", "apf_step", "interpolated_distance", "plan_astar_apf",
    "plan_rrt", "register_baselines", "rrt_plan", "rrt_plan_many", "segment_free",
]
