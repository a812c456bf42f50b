"""``jaxnav reproduce``: the paper's tables and figures (section IV), ours beside theirs.

:func:`run_reproduce` writes ``report.md``, the CSV tables and the figures into a folder. The
pieces are importable on their own: :mod:`jaxnav.reproduce.paper` (the paper's numbers),
:mod:`jaxnav.reproduce.astar50` (the 50x50 Table 1 maps and paired runs, shared with
``jaxnav bench astar``), :mod:`jaxnav.reproduce.experiments` (one function per table),
:mod:`jaxnav.reproduce.report` (CSV and Markdown).

Importing this package is cheap (no JAX); the experiments load on first use.
"""

from __future__ import annotations

__all__ = ["TIMING_COLUMN_MARKERS", "ReproduceSizes", "run_reproduce"]


def __getattr__(name):
    if name in __all__:
        from jaxnav.reproduce import run
        return getattr(run, name)
    raise AttributeError(f"module 'jaxnav.reproduce' has no attribute {name!r}")


def run_reproduce(out_dir, quick: bool = False, seed: int = 0, progress: bool = True,
                  **sizes) -> dict:
    """Run every experiment and write the report into ``out_dir``; see
    :func:`jaxnav.reproduce.run.run_reproduce`."""
    from jaxnav.reproduce.run import run_reproduce as _run
    return _run(out_dir, quick=quick, seed=seed, progress=progress, **sizes)
