"""The one adapter between the sweep driver and the simulator (the only module that touches
``jaxnav.sim``, ``jaxnav.astar`` and ``jaxnav.maps`` internals).

An evaluator has four methods; the driver (:mod:`jaxnav.sweep.runner`) needs nothing else, so a
stand-in (:class:`jaxnav.sweep.synthetic.SyntheticEvaluator`) can replace the simulator in tests:

- ``describe() -> dict``: what goes into the manifest.
- ``bytes_per_episode(cfg) -> int``: memory one episode of a chunk needs (sizes chunks).
- ``prepare(cfg) -> Prepared``: load or generate the scenarios (picklable; shipped to Ray).
- ``evaluate(prepared, cfg, params, scenario_id) -> {metric: array (E,)}``: run ``E`` episodes,
  episode ``e`` on scenario ``scenario_id[e]`` with the parameters ``params[field][e]`` (float64
  ``(E,)`` per DWAParams field). Each episode's outcome must depend on its own (parameters,
  scenario) only, never on the other episodes of the call: that is what makes chunks
  reproducible and resume exact.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass
class Prepared:
    """Scenarios ready to evaluate.

    Attributes:
        names: scenario names, ``S`` strings (``scenario`` column).
        seeds: int64 ``(S,)``, the seed each scenario was generated from (``seed`` column).
        data: evaluator-specific (for the simulator: the scenario list and the path cache).
    """

    names: list[str]
    seeds: np.ndarray  # shape=(S,), int64
    data: Any = None
    cache: dict = field(default_factory=dict)  # in-process cache (global paths per D)
    cache_dir: str | None = None  # on-disk cache beside the results (set by the driver)

    @property
    def n_scenarios(self) -> int:
        return len(self.names)


def default_evaluator():
    """The simulator-backed evaluator."""
    return SimEvaluator()


class SimEvaluator:
    """Episodes through ``jaxnav.sim`` (wired once the simulator lands)."""

    name = "jaxnav.sim"

    def describe(self) -> dict:
        return {"evaluator": self.name}

    def bytes_per_episode(self, cfg) -> int:
        return 64 * 1024

    def prepare(self, cfg) -> Prepared:  # pragma: no cover - replaced when jaxnav.sim lands
        raise NotImplementedError("jaxnav.sim is not available yet")

    def evaluate(self, prepared, cfg, params, scenario_id):  # pragma: no cover
        raise NotImplementedError("jaxnav.sim is not available yet")
