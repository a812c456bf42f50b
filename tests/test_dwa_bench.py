"""The DWA benchmark: result structure and that its NumPy baseline is the same step."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav.bench.dwa import (
    format_dwa_table,
    numpy_dwa_step,
    rack_map,
    random_states,
    run_dwa_bench,
)
from jaxnav.dwa import DWAConfig, DWAParams, Obstacles, RobotState, dwa_step, static_world_from_grid

jax.config.update("jax_numpy_rank_promotion", "raise")


def test_numpy_baseline_chooses_what_the_jax_step_chooses():
    cfg = DWAConfig.improved()
    params = DWAParams.default()
    grid = rack_map(seed=3)
    world = static_world_from_grid(grid)
    st = random_states(grid, 12, cfg, seed=4)
    step = jax.jit(dwa_step, static_argnames="config")
    df, occ, ii = (np.asarray(a) for a in (grid.distance_field, grid.occupancy,
                                          grid.integral_image))
    agree = 0
    for i in range(12):
        out = step(params, cfg, RobotState(jnp.asarray(st[0][i]), jnp.asarray(st[1][i])),
                   jnp.asarray(st[2][i]), jnp.asarray(st[3][i]), world,
                   Obstacles(*(jnp.asarray(a[i]) for a in st[4:])))
        ref = numpy_dwa_step(params.to_dict(), cfg, st[0][i].astype(np.float64), st[1][i],
                             st[2][i], st[3][i], df, occ, ii, grid.resolution, st[4][i],
                             st[5][i], st[6][i], st[7][i])
        agree += bool(np.allclose(np.asarray(out.control), ref, atol=1e-5))
    assert agree >= 11  # float32 near-ties aside, the baseline is the same algorithm


def test_bench_result_and_table():
    r = run_dwa_bench(batches=(1, 3), quick=True)
    assert [row["batch"] for row in r["rows"]] == [1, 3]
    assert r["candidates"] == 231 and r["horizon"] == 30
    for row in r["rows"]:
        assert set(row) == {"batch", "compile_s", "step_ms", "episode_steps_per_s",
                            "points_per_s"}
        assert row["step_ms"] > 0
        np.testing.assert_allclose(row["points_per_s"],
                                   231 * 30 * row["episode_steps_per_s"], rtol=1e-9)
    assert r["numpy_points_per_s"] > 0 and isinstance(r["device"], str)
    table = format_dwa_table(r)
    assert "| batch |" in table and "NumPy baseline" in table
