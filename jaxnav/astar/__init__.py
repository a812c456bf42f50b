"""Global planner: A* traditional / improved (paper section II) as compiled CPU kernels.

``plan(grid, start, goal, config)`` for one query, ``plan_many`` for many over CPU cores. Every
improvement of the paper is a switch of :class:`AStarConfig`.
"""

from jaxnav.astar.config import AStarConfig
from jaxnav.astar.planner import PlanResult, plan, plan_many

__all__ = ["AStarConfig", "PlanResult", "plan", "plan_many"]
