"""Search spaces -> parameter points, and the deterministic chunk plan over (point, scenario).

Points are a table: one float64 array of shape ``(P,)`` per DWAParams field (fields not swept
hold their base value). ``point_id`` is the row index. Both methods are deterministic:

- grid: the Cartesian product of the dimensions in the order the TOML lists them (the last one
  varies fastest); a range ``{lo, hi, num}`` gives ``num`` linear (or, with ``log``, geometric)
  points including both ends.
- random: ``samples`` points from ``numpy.random.Generator(PCG64(seed))``, drawn point by point
  and dimension by dimension, so raising ``samples`` keeps the earlier points. A range is uniform
  on ``[lo, hi)`` (log-uniform with ``log``); a list is a uniform choice among its values.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from jaxnav.errors import ConfigError
from jaxnav.sweep.config import PARAM_NAMES, Dimension, SweepConfig


def dimension_values(d: Dimension) -> np.ndarray:
    """Grid values of one dimension, float64 ``(n,)``."""
    if d.values is not None:
        return np.asarray(d.values, dtype=np.float64)
    if d.num == 1 or d.lo == d.hi:
        return np.array([d.lo], dtype=np.float64)
    if d.log:
        return np.geomspace(d.lo, d.hi, d.num)
    return np.linspace(d.lo, d.hi, d.num)


def _sample(d: Dimension, rng: np.random.Generator) -> float:
    if d.values is not None:
        return float(d.values[rng.integers(len(d.values))])
    if d.log:
        return float(np.exp(rng.uniform(np.log(d.lo), np.log(d.hi))))
    return float(rng.uniform(d.lo, d.hi))


def parameter_points(cfg: SweepConfig) -> dict[str, np.ndarray]:
    """Every point of the sweep: ``{field: float64 (P,)}`` for all DWAParams fields."""
    base = cfg.base
    if cfg.method == "grid":
        axes = [dimension_values(d) for d in cfg.space]
        combos = np.array(list(itertools.product(*axes)), dtype=np.float64)
        combos = combos.reshape(-1, len(cfg.space))
    elif cfg.method == "random":
        rng = np.random.Generator(np.random.PCG64(cfg.search_seed))
        combos = np.array([[_sample(d, rng) for d in cfg.space] for _ in range(cfg.samples)],
                          dtype=np.float64)
    else:  # pragma: no cover - rejected by the config parser
        raise ConfigError(f"method {cfg.method!r} has no point list", field="search.method")
    n = combos.shape[0]
    points = {k: np.full(n, base[k], dtype=np.float64) for k in PARAM_NAMES}
    for j, d in enumerate(cfg.space):
        points[d.name] = combos[:, j].copy()
    weights = points["alpha"] + points["delta"] + points["gamma"]
    if np.any(weights <= 0):
        i = int(np.argmax(weights <= 0))
        raise ConfigError(f"point {i} has alpha = delta = gamma = 0: nothing to score",
                          field="search.space")
    return points


@dataclass(frozen=True)
class ChunkPlan:
    """Episodes are (point, scenario) pairs in point-major order: flat index
    ``i = point_id * n_scenarios + scenario_id``. Chunk ``k`` holds flat indices
    ``[k * chunk_episodes, min((k + 1) * chunk_episodes, total))``.

    The plan depends on the config alone (never on the machine, the backend or which chunks
    already exist), and it is stored in the manifest, so every chunk's rows are reproducible.
    """

    n_points: int
    n_scenarios: int
    chunk_episodes: int

    @property
    def total(self) -> int:
        return self.n_points * self.n_scenarios

    @property
    def n_chunks(self) -> int:
        return -(-self.total // self.chunk_episodes)

    def chunk(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """``(point_id, scenario_id)`` of chunk ``k``, int64 ``(n_k,)`` each."""
        if not 0 <= k < self.n_chunks:
            raise IndexError(f"chunk {k} outside 0..{self.n_chunks - 1}")
        flat = np.arange(k * self.chunk_episodes,
                         min((k + 1) * self.chunk_episodes, self.total), dtype=np.int64)
        return flat // self.n_scenarios, flat % self.n_scenarios

    def to_dict(self) -> dict:
        return {"n_points": self.n_points, "n_scenarios": self.n_scenarios,
                "chunk_episodes": self.chunk_episodes, "n_chunks": self.n_chunks,
                "total_episodes": self.total, "order": "point-major"}

    @classmethod
    def from_dict(cls, d: dict) -> ChunkPlan:
        return cls(int(d["n_points"]), int(d["n_scenarios"]), int(d["chunk_episodes"]))


def make_chunk_plan(cfg: SweepConfig, n_points: int, bytes_per_episode: int) -> ChunkPlan:
    """Chunk size: ``run.chunk_episodes`` or as many episodes as fit ``run.memory_mb``.

    The automatic size is a multiple of 64 in ``[64, 4096]`` (never above the total), so it
    depends on the config only.
    """
    total = n_points * cfg.scenarios.n_scenarios
    if cfg.chunk_episodes is not None:
        c = cfg.chunk_episodes
    else:
        fit = int(cfg.memory_mb * 2**20 // max(int(bytes_per_episode), 1))
        c = int(np.clip(fit // 64 * 64, 64, 4096))
    return ChunkPlan(n_points, cfg.scenarios.n_scenarios, max(1, min(c, total)))
