"""The pipeline registry: what a global planner hands the simulator, and the named pairs of a
global planner with a local-planner configuration that ``simulate(planner=...)`` runs."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from jaxnav.dwa.types import DWAConfig, DWAParams
from jaxnav.errors import ConfigError

if TYPE_CHECKING:
    from jaxnav.sim.scenario import Scenario


@dataclass(frozen=True)
class GlobalPlan:
    """What a global planner hands the simulator, for one scenario."""

    found: bool
    path: np.ndarray  # shape=(N, 2), float64, m: the planned path (cell centres)
    key_nodes: np.ndarray  # shape=(M, 2), float64, m: the path skeleton the robot follows
    plan_time_s: float  # s, wall
    metrics: dict = field(default_factory=dict)  # plan_* extras for the result (JSON-able)


@dataclass(frozen=True)
class Pipeline:
    """A named global planner + local planner combination.

    Attributes:
        name: the ``planner=`` value.
        plan: ``plan(scenarios, params, configs) -> list[GlobalPlan]`` (CPU; ``configs`` are the
            per-scenario DWA configurations, robot overrides applied).
        dwa_config: factory of the base local-planner configuration.
        controller: local controller with ``dwa_step``'s signature, or None for ``dwa_step``.
        replan: ``replan(requests, params) -> list[key_nodes | None]`` or None (no replanning);
            each request is a :class:`ReplanRequest`; None in the answer keeps the old route.
        astar: for pipelines whose global planner is A* in configuration space
            (:func:`plan_routes`): factory of its ``AStarConfig``, so that
            :func:`global_plans` can plan with another one (a sweep's smoothing distance D);
            None for other planners.
    """

    name: str
    plan: Callable[[Sequence[Scenario], DWAParams, Sequence[DWAConfig]], list[GlobalPlan]]
    dwa_config: Callable[[], DWAConfig]
    controller: Callable | None = None
    replan: Callable | None = None
    astar: Callable | None = None


@dataclass(frozen=True)
class ReplanRequest:
    """One replanning query: plan from ``start_xy`` to the scenario's goal with ``blocked``
    discs marked on its map."""

    scenario: Scenario
    config: DWAConfig  # the episode's DWA configuration (robot radius)
    start_xy: np.ndarray  # shape=(2,), m: where the robot is
    blocked: tuple  # ((x m, y m, radius m), ...): obstacle discs to mark


_PIPELINES: dict[str, Pipeline] = {}


def register_pipeline(pipeline: Pipeline, *, replace: bool = False) -> None:
    """Make ``pipeline`` available as ``simulate(..., planner=pipeline.name)``."""
    if pipeline.name in _PIPELINES and not replace:
        raise ConfigError(f"planner {pipeline.name!r} is already registered", field="planner")
    _PIPELINES[pipeline.name] = pipeline


def pipelines() -> list[str]:
    """Registered planner names."""
    return sorted(_PIPELINES)


def get_pipeline(name: str | Pipeline) -> Pipeline:
    """The registered pipeline called ``name`` (a :class:`Pipeline` is returned as it is)."""
    if isinstance(name, Pipeline):
        return name
    if name in _PIPELINES:
        return _PIPELINES[name]
    raise ConfigError(f"unknown planner {name!r}; available: {', '.join(pipelines())}",
                      field="planner")


__all__ = ["GlobalPlan", "Pipeline", "ReplanRequest", "get_pipeline", "pipelines",
           "register_pipeline"]
