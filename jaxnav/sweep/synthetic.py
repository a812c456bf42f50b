"""A stand-in evaluator with closed-form episode outcomes, for tests of the driver and store.

It has the same interface as :class:`jaxnav.sweep.evaluate.SimEvaluator` and returns every
column of :data:`jaxnav.sweep.config.EPISODE_METRICS` plus ``reason``, but computes them from the
parameters and a per-scenario difficulty in plain NumPy, in microseconds. Outcomes depend on the
(point, scenario) pair only, never on the chunk an episode falls in, exactly the property the
real evaluator must have. ``delay_s`` sleeps per chunk so a test can kill a run mid-way.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from jaxnav.sweep.evaluate import Prepared


@dataclass(frozen=True)
class SyntheticEvaluator:
    delay_s: float = 0.0
    name: str = "synthetic"

    def describe(self) -> dict:
        return {"evaluator": self.name}

    def bytes_per_episode(self, cfg) -> int:
        return 1024

    def prepare(self, cfg) -> Prepared:
        n = cfg.scenarios.n_scenarios
        seed = cfg.scenarios.seed
        names = [f"synthetic-{seed}-{i:05d}" for i in range(n)]
        seeds = np.array([seed * 1_000_003 + i for i in range(n)], dtype=np.int64)
        return Prepared(names=names, seeds=seeds, data=None)

    def evaluate(self, prepared, cfg, params: dict, scenario_id: np.ndarray) -> dict:
        if self.delay_s:
            time.sleep(self.delay_s)
        seeds = prepared.seeds[scenario_id]
        # per-scenario difficulty in [0, 1): a hash of the seed (splitmix64 finaliser)
        z = (seeds.astype(np.uint64) + np.uint64(0x9E3779B97F4A7C15))
        z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
        z = z ^ (z >> np.uint64(31))
        u = (z >> np.uint64(11)).astype(np.float64) / float(2**53)
        a, d, g = params["alpha"], params["delta"], params["gamma"]
        sd = params["safety_distance"]
        skill = 0.6 + 2.0 * a - 3.0 * (a - 0.08) ** 2 + 0.5 * d - 0.5 * abs(g - 0.15)
        success = u < np.clip(skill, 0.0, 1.0)
        collision = (~success) & (u > 0.9 + 0.2 * sd)
        timeout = (~success) & (~collision)
        travel_time = np.where(success, 20.0 + 30.0 * u - 40.0 * g + 10.0 * sd, 120.0)
        reason = np.where(success, "goal", np.where(collision, "collision", "timeout"))
        steps = np.round(travel_time / 0.1).astype(np.int64)
        out = {
            "success": success, "collision": collision, "timeout": timeout,
            "collision_at_fault": collision & (u > 0.95),
            "stuck": timeout & (u > 0.8), "no_path": np.zeros_like(success),
            "truncated": np.zeros_like(success),
            "reason": reason.astype(object),
            "travel_time": travel_time, "path_length": travel_time * 0.7,
            "min_clearance": 0.1 + 0.3 * d - 0.2 * u + sd * 0.1,
            "min_static_clearance": 0.2 + 0.3 * d - 0.2 * u,
            "min_obstacle_clearance": 0.1 + 0.3 * d - 0.1 * u,
            "steps": steps, "recovering_steps": (steps // 50).astype(np.int64),
            "max_stall_s": 3.0 * u, "turn_angle_deg": 90.0 + 100.0 * u,
            "final_goal_distance": np.where(success, 0.1, 5.0 * u),
            "plan_length": 20.0 + 10.0 * u, "plan_expanded": (500 + 1000 * u).astype(np.int64),
            "key_nodes": np.full(len(u), 5, dtype=np.int64),
        }
        return out
