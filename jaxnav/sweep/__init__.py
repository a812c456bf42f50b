"""Parameter sweeps: search spaces, runners (local devices, Ray), the results store, objective.

    from jaxnav.sweep import run_sweep, load_results
    res = run_sweep("sweeps/smoke.toml", "out/smoke")     # -> SweepResult
    df = load_results("out/smoke")                         # one row per (point, scenario)

The simulator is reached only through :mod:`jaxnav.sweep.evaluate`.
"""

from jaxnav.sweep.config import (
                                 EPISODE_METRICS,
                                 PARAM_NAMES,
                                 Dimension,
                                 ScenarioSpec,
                                 SweepConfig,
                                 load_sweep_config,
                                 parse_sweep_config,
)
from jaxnav.sweep.manifest import SweepResult
from jaxnav.sweep.runner import run_sweep
from jaxnav.sweep.space import ChunkPlan, parameter_points
from jaxnav.sweep.store import load_results

__all__ = [
    "EPISODE_METRICS", "PARAM_NAMES", "ChunkPlan", "Dimension", "ScenarioSpec", "SweepConfig",
    "SweepResult", "load_results", "load_sweep_config", "parameter_points", "parse_sweep_config",
    "run_sweep",
]
