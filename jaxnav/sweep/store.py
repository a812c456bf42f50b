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
therefore complete, which is all ``--resume`` needs to know -- unless something other than the
sweep damaged it: ``--resume`` reads every chunk file first and computes again (and replaces,
atomically) any that cannot be read or holds other rows than the chunk plan's, saying so on
stderr (:func:`damaged_chunks`). A manifest that is not a JSON object, or lacks what resuming
reads (``config_hash``, ``chunk_plan``), is a ``ConfigError`` naming it; nothing is written then.
"""

from __future__ import annotations

import io
import json
import os
import re
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # pragma: no cover
    from jaxnav.sweep.space import ChunkPlan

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
    return read_chunk_table(out_dir, k).to_pandas()


def read_chunk_table(out_dir, k: int):
    """Chunk ``k`` as a ``pyarrow.Table``; a damaged file (not Parquet, truncated, unreadable) is
    a ``ConfigError`` naming it."""
    from jaxnav.errors import ConfigError
    p = chunk_path(out_dir, k)
    try:
        return _read_table(p)
    except _ChunkDamaged as e:
        raise ConfigError(f"damaged chunk file ({e})", file=p) from None


class _ChunkDamaged(Exception):
    pass


def _read_table(p: Path, columns=None):
    import pyarrow as pa
    import pyarrow.parquet as pq
    try:
        return pq.read_table(p, columns=columns)
    except (OSError, pa.ArrowException) as e:  # ArrowInvalid: bad magic bytes, truncated ...
        # "Could not open Parquet input source '<path>': Parquet magic bytes not found in
        # footer. Either the file is corrupted or ..." -> "Parquet magic bytes not found in footer"
        text = str(e).strip().splitlines()[0] if str(e).strip() else ""
        text = re.sub(r"^Could not open Parquet input source '.*?':\s*", "", text)
        text = text.split(". ")[0].rstrip(".").replace(os.fspath(p), "")
        why = f"{type(e).__name__}: {text}" if text else type(e).__name__
        raise _ChunkDamaged(why if len(why) <= 120 else why[:117] + "...") from None


def damaged_chunks(out_dir, plan, ks) -> dict[int, str]:
    """Which of the chunk files ``ks`` are not what chunk ``k`` of ``plan`` wrote: ``{k: why}``
    for files that cannot be read as Parquet, or whose ``(point_id, scenario_id)`` rows are not
    the plan's (:meth:`jaxnav.sweep.space.ChunkPlan.chunk`). Reads each file; writes nothing.

    Chunks are written atomically, so a sweep never leaves such a file itself; a disk fault, a
    copy gone wrong or a hand edit can. ``--resume`` computes them again.
    """
    import numpy as np
    bad = {}
    for k in sorted(ks):
        try:
            # the two id columns only: the footer and those column chunks must read
            t = _read_table(chunk_path(out_dir, k), columns=["point_id", "scenario_id"])
        except _ChunkDamaged as e:
            bad[k] = str(e)
            continue
        pid, sid = plan.chunk(k)
        if t.num_rows != len(pid):
            bad[k] = f"{t.num_rows} rows, the chunk plan has {len(pid)}"
        elif not (np.array_equal(t.column("point_id").to_numpy(), pid)
                  and np.array_equal(t.column("scenario_id").to_numpy(), sid)):
            bad[k] = "its rows are not the chunk plan's"
    return bad


def read_manifest(out_dir) -> dict | None:
    """``manifest.json`` of ``out_dir`` (None if there is none); one that is not valid JSON or
    not a JSON object is a ``ConfigError`` naming it."""
    p = Path(out_dir) / MANIFEST
    if not p.is_file():
        return None
    from jaxnav.errors import ConfigError
    try:
        data = json.loads(p.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ConfigError(f"unreadable manifest: {e}", file=p) from None
    except OSError as e:
        raise ConfigError(f"cannot read the manifest: {e.strerror or e}", file=p) from None
    if not isinstance(data, dict):
        raise ConfigError(f"not a sweep manifest: the JSON is a {type(data).__name__}, not an "
                          "object", file=p)
    return data


def _check_manifest_fields(old: dict, path: Path) -> None:
    """What every resume reads from an old manifest, checked before anything is written."""
    from jaxnav.errors import ConfigError
    h = old.get("config_hash")
    if not isinstance(h, str) or not h:
        raise ConfigError("missing or not a string: not a manifest this driver wrote (choose "
                          "another --out)", file=path, field="config_hash")
    r = old.get("resumed_at", [])
    if not isinstance(r, list):
        raise ConfigError(f"must be a list of times, got {type(r).__name__}", file=path,
                          field="resumed_at")
    st = old.get("status")
    if st is not None and not isinstance(st, str):
        raise ConfigError(f"must be a string, got {st!r}", file=path, field="status")


def plan_from_manifest(old: dict, path) -> ChunkPlan:
    """The chunk plan an old manifest stores; missing or malformed: a ``ConfigError`` naming the
    manifest and ``chunk_plan``."""
    from jaxnav.errors import ConfigError
    from jaxnav.sweep.space import ChunkPlan
    d = old.get("chunk_plan")
    if not isinstance(d, dict):
        raise ConfigError("missing or not a table: this manifest cannot be resumed (choose "
                          "another --out)", file=path, field="chunk_plan")
    vals = {}
    for k in ("n_points", "n_scenarios", "chunk_episodes"):
        x = d.get(k)
        if isinstance(x, bool) or not isinstance(x, int) or x < 1:
            raise ConfigError(f"must be an integer >= 1, got {x!r}", file=path,
                              field=f"chunk_plan.{k}")
        vals[k] = x
    return ChunkPlan(**vals)


def require_folder_or_absent(path) -> None:
    """A ``ConfigError`` naming ``path``, or the nearest of its parents that exists, when that
    is something other than a folder (the folder could not be made there)."""
    from jaxnav.errors import ConfigError
    p = Path(path)
    while not p.exists() and p.parent != p:
        p = p.parent
    if p.exists() and not p.is_dir():
        raise ConfigError("exists and is not a folder", file=p)


def check_resume(out_dir, config_hash: str, resume: bool) -> dict | None:
    """Decide, before anything is written, whether a sweep may run in ``out_dir``: the old
    manifest (resuming the same config), None (a fresh folder), or a ``ConfigError`` naming the
    file (a sweep already there without ``resume``, a changed config, chunks without a
    manifest). A refusal leaves the folder exactly as it was."""
    from jaxnav.errors import ConfigError
    out = Path(out_dir)
    require_folder_or_absent(out)
    manifest_path = out / MANIFEST
    old = read_manifest(out)
    if old is not None:
        _check_manifest_fields(old, manifest_path)
        same = old["config_hash"] == config_hash
        if not resume and not same:
            raise ConfigError(
                f"already holds a sweep of another config (manifest {old['config_hash'][:12]}, "
                f"now {config_hash[:12]}): choose another --out (or restore that config and "
                "pass --resume)", file=manifest_path, field="config_hash")
        if not resume:
            raise ConfigError("already holds a sweep; pass --resume to continue it or choose "
                              "another --out", file=manifest_path)
        if not same:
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

    from jaxnav.errors import ConfigError

    out_dir = Path(out_dir)
    ks = sorted(finished_chunks(out_dir))
    if not ks:
        if not (out_dir / MANIFEST).is_file():
            raise ConfigError("not a sweep folder (no manifest.json, no chunks)", file=out_dir)
        manifest = read_manifest(out_dir) or {}
        cols = manifest.get("columns")
        if not (isinstance(cols, list) and cols and all(isinstance(c, str) for c in cols)):
            cols = ["point_id", "scenario_id"]
        return pd.DataFrame(columns=cols)
    tables = [read_chunk_table(out_dir, k) for k in ks]
    import pyarrow as pa
    df = pa.concat_tables(tables).to_pandas()
    return df.sort_values(["point_id", "scenario_id"], kind="stable").reset_index(drop=True)
