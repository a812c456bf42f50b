"""The paper's Table 1 setting: seeded 50x50 uniform random maps (1 m cells) and the five
start/goal groups, every planner configuration run on every (map, group) query.

Shared by ``jaxnav reproduce`` (Table 1, ablation, the Table 1-2 maps) and ``jaxnav bench astar``
(its ``paper50`` section). Map ``i`` of ``seed`` is ``uniform(50, 50, density, seed * 1000 + i)``
with the group cells (and, with ``keep_radius=r``, every cell within Chebyshev distance ``r`` of
them) forced free; the same map serves all five groups, as the paper's Fig. 5 draws one map.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

from jaxnav.astar import AStarConfig, PlanResult, plan
from jaxnav.reproduce.paper import groups_0based

MAP_SIZE = 50


def keep_cells(keep_radius: int = 0, size: int = MAP_SIZE) -> list[tuple[int, int]]:
    """Cells forced free: the group starts and goals and their ``keep_radius`` neighbourhoods."""
    out = []
    for pair in groups_0based():
        for cx, cy in pair:
            for dy in range(-keep_radius, keep_radius + 1):
                for dx in range(-keep_radius, keep_radius + 1):
                    x, y = cx + dx, cy + dy
                    if 0 <= x < size and 0 <= y < size and (x, y) not in out:
                        out.append((x, y))
    return out


def paper_map(index: int, density: float, seed: int, keep_radius: int = 0):
    """Map ``index`` of ``seed``: a 50x50 :func:`jaxnav.maps.uniform` grid, 1 m cells."""
    from jaxnav.maps import uniform
    return uniform(MAP_SIZE, MAP_SIZE, density, seed * 1000 + index,
                   keep_free=keep_cells(keep_radius))


@dataclass(frozen=True)
class Query:
    """One (map, group) query and every configuration's result on it."""

    map_index: int
    group: int  # 1-based, as the paper numbers them
    start: tuple[int, int]  # cell (x, y), 0-based
    goal: tuple[int, int]  # cell (x, y), 0-based
    results: Mapping[str, PlanResult]  # config name -> result (fastest of ``reps`` runs)

    def all_found(self, names=None) -> bool:
        names = self.results if names is None else names
        return all(self.results[n].found for n in names)


def paired_runs(configs: Mapping[str, AStarConfig], n_maps: int, density: float, seed: int,
                reps: int = 3, keep_radius: int = 0,
                progress: Callable[[int, int], None] | None = None) -> list[Query]:
    """Run every configuration on the five groups of ``n_maps`` seeded maps.

    Planning is deterministic; only its wall time varies, so each query is planned ``reps``
    times and the fastest run kept (the machine may be shared). Every kernel signature is
    compiled on map 0 before anything is timed.

    Returns:
        ``5 * n_maps`` queries, map-major, groups in the paper's order.
    """
    groups = groups_0based()
    warm = paper_map(0, density, seed, keep_radius)
    for c in configs.values():  # compile outside the timing
        plan(warm, groups[0][0], groups[0][1], c)
    out = []
    for i in range(n_maps):
        grid = paper_map(i, density, seed, keep_radius)
        for k, (s, g) in enumerate(groups):
            res = {n: min((plan(grid, s, g, c) for _ in range(reps)),
                          key=lambda r: r.plan_time_s) for n, c in configs.items()}
            out.append(Query(i, k + 1, s, g, res))
        if progress is not None:
            progress(i + 1, n_maps)
    return out
