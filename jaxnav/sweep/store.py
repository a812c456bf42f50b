"""The results store: a folder that survives ``kill -9`` at any moment.

Layout of ``OUT/``::

    manifest.json                  config (normalised), its sha256, versions, devices, times,
                                   the chunk plan, status ("running" | "complete")
    chunks/chunk-00000.parquet     one row per (parameter point, scenario) episode
    chunks/chunk-00001.parquet     ...
    summary.csv                    one row per parameter point (see jaxnav.sweep.summary)
    best.json                      {"params": {...}, "objective": ..., "episodes_evaluated": N}
    plots/*.png                    heatmaps, Pareto front, sensitivity curves

``method = "gradient"`` (:mod:`jaxnav.sweep.gradient`) keeps this layout -- its chunks are the
hard evaluations on the held-out scenarios, one chunk per evaluation (``point_id`` = the
evaluation's index; extra columns ``outer_id`` and ``step``), so ``summary.csv`` has one row per
evaluation and ``best.json`` is the best one, with ``episodes_evaluated`` counting every episode
simulated (soft and hard) and ``held_out`` the held-out figures -- and adds::

    gradient_log.parquet           one row per optimisation step (loss, gradient norm,
                                   temperature, parameters, held-out objective where evaluated)
    gradient_state.npz             optimiser checkpoint at the last evaluation (for --resume)

Every file is written to a temporary name in the same folder (``.NAME.tmp-PID``), flushed,
fsync'ed and moved over the final name with :func:`os.replace`, then the folder is fsync'ed: a
reader sees the old file or the new one, never half of one. A chunk file that exists is
therefore complete, which is all ``--resume`` needs to know.
"""

from __future__ import annotations

import io
import json
import os
import re
from pathlib import Path

CHUNK_DIR = "chunks"
MANIFEST = "manifest.json"
SUMMARY = "summary.csv"
BEST = "best.json"
PLOTS = "plots"
_CHUNK_RE = re.compile(r"^chunk-(\d{5,})\.parquet$")
_TMP_RE = re.compile(r"^\..+\.tmp-\d+$")


def chunk_path(out_dir, k: int) -> Path:
    return Path(out_dir) / CHUNK_DIR / f"chunk-{k:05d}.parquet"


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:  # pragma: no cover - platforms without directory fds
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover
        pass
    finally:
        os.close(fd)


def atomic_write_bytes(path, data: bytes) -> Path:
    """Write ``data`` to ``path`` so that ``path`` is never seen half-written."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.parent / f".{path.name}.tmp-{os.getpid()}"
    try:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            tmp.unlink()
        except FileNotFoundError:
            pass
        raise
    _fsync_dir(path.parent)
    return path


def atomic_write_text(path, text: str) -> Path:
    return atomic_write_bytes(path, text.encode())


def atomic_write_json(path, obj) -> Path:
    return atomic_write_text(path, json.dumps(obj, indent=2, sort_keys=False, allow_nan=False)
                             + "\n")


def remove_stale_temporaries(out_dir) -> list[Path]:
    """Delete temporaries a killed writer left behind (only our ``.NAME.tmp-PID`` pattern)."""
    removed = []
    for folder in (Path(out_dir), Path(out_dir) / CHUNK_DIR, Path(out_dir) / PLOTS):
        if not folder.is_dir():
            continue
        for p in folder.iterdir():
            if p.is_file() and _TMP_RE.match(p.name):
                p.unlink(missing_ok=True)
                removed.append(p)
    return removed


def finished_chunks(out_dir) -> set[int]:
    """Indices of the chunk files present (each is complete: they are written atomically)."""
    d = Path(out_dir) / CHUNK_DIR
    if not d.is_dir():
        return set()
    return {int(m.group(1)) for p in d.iterdir() if (m := _CHUNK_RE.match(p.name))}


def write_chunk(out_dir, k: int, columns: dict) -> Path:
    """Write one chunk's rows (``{column: array (n,)}``) as Parquet, atomically."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.table(columns)
    buf = io.BytesIO()
    pq.write_table(table, buf, compression="zstd")
    return atomic_write_bytes(chunk_path(out_dir, k), buf.getvalue())


def read_chunk(out_dir, k: int):
    """One chunk as a pandas DataFrame."""
    import pyarrow.parquet as pq
    return pq.read_table(chunk_path(out_dir, k)).to_pandas()


def read_manifest(out_dir) -> dict | None:
    p = Path(out_dir) / MANIFEST
    if not p.is_file():
        return None
    from jaxnav.errors import ConfigError
    try:
        return json.loads(p.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ConfigError(f"unreadable manifest: {e}", file=p) from None


def check_resume(out_dir, config_hash: str, resume: bool) -> dict | None:
    """Decide, before anything is written, whether a sweep may run in ``out_dir``: the old
    manifest (resuming the same config), None (a fresh folder), or a ``ConfigError`` naming the
    file (a sweep already there without ``resume``, a changed config, chunks without a
    manifest). A refusal leaves the folder exactly as it was."""
    from jaxnav.errors import ConfigError
    out = Path(out_dir)
    manifest_path = out / MANIFEST
    old = read_manifest(out)
    if old is not None:
        if not resume:
            raise ConfigError("already holds a sweep; pass --resume to continue it or choose "
                              "another --out", file=manifest_path)
        if old.get("config_hash") != config_hash:
            raise ConfigError(
                f"config changed since this sweep started (manifest "
                f"{str(old.get('config_hash'))[:12]}, now {config_hash[:12]}): restore the config "
                "or use another --out", file=manifest_path, field="config_hash")
    elif finished_chunks(out):
        raise ConfigError("holds chunk files but no manifest.json: not a sweep this driver can "
                          "resume; choose another --out", file=out)
    return old


def load_results(out_dir):
    """Every row of a sweep as one ``pandas.DataFrame``, sorted by ``(point_id, scenario_id)``.

    Works on a sweep still running or interrupted (the chunks written so far).
    """
    import pandas as pd
    import pyarrow.parquet as pq

    from jaxnav.errors import ConfigError

    out_dir = Path(out_dir)
    ks = sorted(finished_chunks(out_dir))
    if not ks:
        if not (out_dir / MANIFEST).is_file():
            raise ConfigError("not a sweep folder (no manifest.json, no chunks)", file=out_dir)
        manifest = read_manifest(out_dir) or {}
        cols = manifest.get("columns")
        return pd.DataFrame(columns=cols or ["point_id", "scenario_id"])
    tables = [pq.read_table(chunk_path(out_dir, k)) for k in ks]
    import pyarrow as pa
    df = pa.concat_tables(tables).to_pandas()
    return df.sort_values(["point_id", "scenario_id"], kind="stable").reset_index(drop=True)
