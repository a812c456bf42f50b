"""AStarConfig.optimal() reproduces optimal_length on every line of the MovingAI *-even-1.scen."""

import numpy as np
import pytest

from jaxnav.astar import AStarConfig, plan_many
from jaxnav.maps import load_map, load_scen

SCENS = ["den312d", "maze-32-32-4", "random-32-32-10", "room-32-32-4",
         "warehouse-10-20-10-2-1", "warehouse-10-20-10-2-2", "warehouse-20-40-10-2-1",
         "warehouse-20-40-10-2-2"]


@pytest.mark.parametrize("name", SCENS)
def test_optimal_matches_every_scen_line(bench, name):
    scen = bench / "movingai" / "scen" / f"{name}-even-1.scen"
    mapfile = bench / "movingai" / "maps" / f"{name}.map"
    if not scen.is_file() or not mapfile.is_file():
        pytest.skip(f"{scen.name} or {mapfile.name} missing from the benchmark data")
    grid = load_map(mapfile)
    tasks = load_scen(scen)
    assert len(tasks) > 50
    results = plan_many(grid, [t.start for t in tasks], [t.goal for t in tasks],
                        AStarConfig.optimal(), workers=2)
    ours = np.array([r.length if r.found else np.inf for r in results]) / grid.resolution
    ref = np.array([t.optimal_length for t in tasks])
    bad = np.flatnonzero(~(np.abs(ours - ref) <= 1e-6))
    assert bad.size == 0, (f"{bad.size} of {len(tasks)} lines differ, first: line {bad[0] + 2} "
                           f"ours {ours[bad[0]]} vs {ref[bad[0]]}")
    # the final path of optimal() is the raw path's polyline
    assert all(r.length == pytest.approx(r.raw_length, abs=1e-9) for r in results)
