"""Test configuration shared by every test module."""

import os

# Tests run on the CPU, single-threaded XLA per worker: the CI machine has 2 cores.
os.environ.setdefault("JAX_PLATFORMS", "cpu")
os.environ.setdefault("MPLBACKEND", "Agg")
# In-process CLI calls leave JAX's persistent compilation cache off (tests stay hermetic);
# tests/test_cache.py turns it on in subprocesses.
os.environ.setdefault("JAXNAV_CACHE_DIR", "off")

import jax  # noqa: E402
import pytest  # noqa: E402

jax.config.update("jax_numpy_rank_promotion", "raise")

from jaxnav.maps.bench_data import bench_dir  # noqa: E402


@pytest.fixture(scope="session")
def bench():
    """The shared benchmark data folder; tests that need it skip when it is absent."""
    d = bench_dir()
    if d is None:
        pytest.skip("shared/bench benchmark data not found (set JAXNAV_BENCH_DIR)")
    return d
