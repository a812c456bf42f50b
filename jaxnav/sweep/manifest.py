"""What a search leaves beside its rows: the manifest's format and provenance, and the
:class:`SweepResult` every search method returns."""

from __future__ import annotations

import datetime as _dt
import platform
from dataclasses import dataclass, field
from pathlib import Path

from jaxnav.sweep import store
from jaxnav.sweep.config import SweepConfig

MANIFEST_FORMAT = "jaxnav-sweep-manifest/1"


def utc_now() -> str:
    """The time now, UTC, ISO 8601 to the second (the manifest's timestamps)."""
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")


def run_versions() -> dict:
    """The versions and devices a run used, for its manifest."""
    import jax

    import jaxnav
    try:
        devices = [str(d) for d in jax.devices()]
    except RuntimeError:  # pragma: no cover
        devices = []
    return {"jaxnav_version": jaxnav.__version__, "jax_version": jax.__version__,
            "python": platform.python_version(), "host": platform.node(), "devices": devices}


@dataclass
class SweepResult:
    """What :func:`run_sweep` returns.

    Attributes:
        out_dir: the results folder.
        config: the validated config.
        summary: per-point table (``summary.csv``), a ``pandas.DataFrame``.
        best: ``best.json`` content.
        episodes: rows in the store (all chunks).
        episodes_run: episodes simulated by this call (0 when everything was already done).
        chunks_run / chunks_skipped: chunks written by this call / found finished.
        wall_s: seconds this call took; episodes_per_s: episodes_run / wall_s.
        plots: the PNG files written.
    """

    out_dir: Path
    config: SweepConfig
    summary: object
    best: dict
    episodes: int
    episodes_run: int
    chunks_run: int
    chunks_skipped: int
    wall_s: float
    plots: list = field(default_factory=list)

    @property
    def episodes_per_s(self) -> float:
        return self.episodes_run / self.wall_s if self.wall_s > 0 else 0.0

    def results(self):
        """All rows (``pandas.DataFrame``)."""
        return store.load_results(self.out_dir)
