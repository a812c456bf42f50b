"""Test configuration shared by every test module."""

import os

# Tests run on the CPU, single-threaded XLA per worker: the CI machine has 2 cores.
os.environ.setdefault("JAX_PLATFORMS", "cpu")
os.environ.setdefault("MPLBACKEND", "Agg")
# One persistent compilation cache per test run, in a fresh temporary folder that the pytest
# process which made it removes at exit: the workers, the CLI calls, the subprocesses and the
# notebook kernels share the programs they compile, and nothing outlives the run (tests stay
# hermetic; tests/test_cache.py checks the cache itself in folders of its own).
if "JAXNAV_TEST_XLA_DIR" not in os.environ:
    import atexit
    import shutil
    import tempfile

    os.environ["JAXNAV_TEST_XLA_DIR"] = tempfile.mkdtemp(prefix="jaxnav-test-xla-")
    atexit.register(shutil.rmtree, os.environ["JAXNAV_TEST_XLA_DIR"], ignore_errors=True)
os.environ.setdefault("JAXNAV_CACHE_DIR", os.environ["JAXNAV_TEST_XLA_DIR"])

import jax  # noqa: E402
import pytest  # noqa: E402

from jaxnav.cache import enable_compilation_cache  # noqa: E402

jax.config.update("jax_numpy_rank_promotion", "raise")
enable_compilation_cache()  # the folder JAXNAV_CACHE_DIR names (off: none)

from jaxnav.maps.bench_data import bench_dir  # noqa: E402


@pytest.fixture(scope="session")
def bench():
    """The shared benchmark data folder; tests that need it skip when it is absent."""
    d = bench_dir()
    if d is None:
        pytest.skip("shared/bench benchmark data not found (set JAXNAV_BENCH_DIR)")
    return d
