"""The paper's comparison pipelines (Table 1-2) for :func:`jaxnav.simulate`.

- ``"astar-apf"``: improved A* (the ``"improved"`` pipeline's global plan, key nodes included)
  + the artificial potential field controller of :mod:`jaxnav.baselines.apf` (default
  :class:`~jaxnav.baselines.APFParams`), under the improved DWA configuration's limits.
- ``"rrt-dwa"``: the RRT of :mod:`jaxnav.baselines.rrt` (default
  :class:`~jaxnav.baselines.RRTConfig`, greedy shortcut smoothing) + the improved DWA.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from jaxnav.baselines.apf import APFController
from jaxnav.baselines.rrt import RRTConfig, RRTResult, rrt_plan_many
from jaxnav.dwa.types import DWAConfig, DWAParams
from jaxnav.pipelines.planning import plan_improved
from jaxnav.pipelines.registry import GlobalPlan, Pipeline

if TYPE_CHECKING:
    from jaxnav.sim.scenario import Scenario

#: The APF controller of the ``"astar-apf"`` pipeline (default :class:`APFParams`).
APF_CONTROLLER = APFController()
#: The RRT configuration of the ``"rrt-dwa"`` pipeline.
RRT_CONFIG = RRTConfig()


def plan_astar_apf(scenarios: Sequence[Scenario], params: DWAParams,
                   configs: Sequence[DWAConfig]) -> list[GlobalPlan]:
    """Improved A*, exactly the ``"improved"`` pipeline's global plan."""
    return plan_improved(scenarios, params, configs)


def _rrt_plan(res: RRTResult, wall: float) -> GlobalPlan:
    metrics = {"plan_found": bool(res.found), "plan_expanded": int(res.expanded),
               "plan_iterations": int(res.iterations)}
    for name in ("length", "raw_length", "turns", "turn_angle_deg", "min_clearance"):
        v = float(getattr(res, name))
        metrics[f"plan_{name}"] = (None if not np.isfinite(v)
                                   else int(v) if name == "turns" else v)
    return GlobalPlan(bool(res.found), np.asarray(res.path, np.float64).reshape(-1, 2),
                      np.asarray(res.key_nodes, np.float64).reshape(-1, 2),
                      float(res.plan_time_s if res.plan_time_s else wall), metrics)


def plan_rrt(scenarios: Sequence[Scenario], params: DWAParams, configs: Sequence[DWAConfig],
             rrt_config: RRTConfig | None = None) -> list[GlobalPlan]:
    """RRT from each scenario's start to its goal for its robot disc (``configs[i].robot_radius``).

    ``plan_time_s`` is each query's own wall time (tree, smoothing, metrics).
    """
    t0 = time.perf_counter()
    got = rrt_plan_many([s.grid for s in scenarios], [s.start[:2] for s in scenarios],
                        [s.goal for s in scenarios], [c.robot_radius for c in configs],
                        rrt_config or RRT_CONFIG)
    wall = (time.perf_counter() - t0) / max(1, len(scenarios))
    return [_rrt_plan(r, wall) for r in got]


#: A* + artificial potential field.
ASTAR_APF = Pipeline("astar-apf", plan_astar_apf, DWAConfig.improved, APF_CONTROLLER)
#: RRT + DWA.
RRT_DWA = Pipeline("rrt-dwa", plan_rrt, DWAConfig.improved)

__all__ = ["APF_CONTROLLER", "ASTAR_APF", "RRT_CONFIG", "RRT_DWA", "plan_astar_apf", "plan_rrt"]
