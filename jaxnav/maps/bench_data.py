"""Where the public benchmark data (MovingAI, BARN) lives. The data stays outside the repo.

Looked up in this order: the ``JAXNAV_BENCH_DIR`` environment variable; ``shared/bench`` beside
the working directory or any of its parents; the same beside the installed package's checkout.
"""

from __future__ import annotations

import os
from pathlib import Path

ENV_VAR = "JAXNAV_BENCH_DIR"


def _candidates():
    env = os.environ.get(ENV_VAR)
    if env:
        yield Path(env)
    for start in (Path.cwd(), Path(__file__).resolve().parent):
        for parent in (start, *start.parents):
            yield parent / "shared" / "bench"
            yield parent.parent / "shared" / "bench"


def bench_dir(required: bool = False) -> Path | None:
    """The benchmark data folder, or None (or FileNotFoundError when ``required``)."""
    for c in _candidates():
        if (c / "movingai").is_dir() or (c / "barn").is_dir():
            return c
    if required:
        raise FileNotFoundError(
            f"benchmark data not found: set {ENV_VAR} to the folder holding movingai/ and barn/")
    return None


def movingai_dir(required: bool = False) -> Path | None:
    d = bench_dir(required)
    return None if d is None else d / "movingai"


def barn_dir(required: bool = False) -> Path | None:
    d = bench_dir(required)
    return None if d is None else d / "barn"
