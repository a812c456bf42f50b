"""JAX's persistent compilation cache for jaxnav's commands.

A sweep, ``jaxnav simulate`` or ``jaxnav reproduce`` compiles the same few programs (the episode
step for a shape, the lane recycling pieces) every time it starts: about 5-7 s of XLA work per
program on a 2-core CPU. With the cache on, a later run with the same shapes and the same JAX
loads them from disk instead. XLA's own key (the program, the compile options, the JAX and
jaxlib versions, the device kind) decides a hit, so a hit runs the same executable as a fresh
compile: the results are the same either way.

The ``jaxnav`` command line turns it on (:func:`enable_compilation_cache`); library users and
notebooks call it themselves if they want it (importing jaxnav changes no JAX setting). Where:
``JAXNAV_CACHE_DIR`` if set (``off`` turns the cache off), else ``$XDG_CACHE_HOME/jaxnav/xla``,
else ``~/.cache/jaxnav/xla``.
"""

from __future__ import annotations

import os
from pathlib import Path

#: Environment variable naming the cache folder; one of :data:`OFF_VALUES` turns it off.
CACHE_ENV = "JAXNAV_CACHE_DIR"
OFF_VALUES = frozenset({"off", "0", "none", "false", "no"})
#: Programs that compile faster than this are not written (JAX's default is 1 s).
MIN_COMPILE_TIME_S = 0.5
#: The cache evicts least recently used entries above this size.
MAX_SIZE_MB = 2048


def default_cache_dir() -> Path | None:
    """The folder :func:`enable_compilation_cache` uses when given none (None: turned off)."""
    env = os.environ.get(CACHE_ENV)
    if env is not None:
        env = env.strip()
        if env.lower() in OFF_VALUES or env == "":
            return None
        return Path(env).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "jaxnav" / "xla"


def enable_compilation_cache(path: str | os.PathLike | None = None) -> Path | None:
    """Turn on JAX's persistent compilation cache in ``path`` (default
    :func:`default_cache_dir`); returns the folder, or None when turned off. A folder that
    cannot be created or written leaves the cache off (a cache is never a reason to fail or
    slow a run: JAX would wait out its file-lock timeout on every read and write)."""
    import tempfile

    import jax
    where = Path(path).expanduser() if path is not None else default_cache_dir()
    if where is None:
        return None
    try:
        where.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=where, prefix=".jaxnav-probe-"):
            pass
    except OSError:
        return None
    jax.config.update("jax_compilation_cache_dir", str(where))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", MIN_COMPILE_TIME_S)
    jax.config.update("jax_compilation_cache_max_size", MAX_SIZE_MB * 2**20)
    return where


def cache_entries(path: str | os.PathLike | None) -> int:
    """Compiled programs in the cache folder (0 if absent): what a run found there when it
    started. JAX writes one ``NAME-KEY-cache`` file per program (beside its ``-atime`` file and
    a lock file)."""
    if path is None:
        return 0
    try:
        return sum(1 for p in Path(path).iterdir() if p.name.endswith("-cache") and p.is_file())
    except OSError:
        return 0
