"""What commands write: checks on the files, made before any work starts (a bad name fails at
once with a :class:`jaxnav.errors.ConfigError` naming the option, not after the compute), and
results made JSON-able."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from jaxnav.errors import ConfigError

#: File types the figure options write (matplotlib's raster and vector formats; GIF frames).
FIGURE_SUFFIXES = (".png", ".pdf", ".svg", ".jpg", ".jpeg")
GIF_SUFFIXES = (".gif",)


def check_output_file(path, option: str, suffixes=FIGURE_SUFFIXES) -> None:
    """Fail before any work when a figure could not be written to ``path`` (an option's value;
    None: not asked for): a file name with one of ``suffixes`` in a writable folder."""
    if path is None:
        return
    p = Path(path)
    if p.suffix.lower() not in suffixes:
        raise ConfigError(f"{path}: expected a file name ending in {' / '.join(suffixes)}",
                          field=option)
    folder = p.parent if str(p.parent) else Path(".")
    if p.is_dir():
        raise ConfigError(f"{path} is a folder, expected a file name", field=option)
    if not folder.is_dir():
        why = "is not a folder" if folder.exists() else "does not exist"
        raise ConfigError(f"folder {folder} {why}", field=option)
    if not os.access(folder, os.W_OK):
        raise ConfigError(f"folder {folder} is not writable", field=option)


def jsonable(x):
    """``x`` with NumPy arrays and scalars as lists and Python numbers, non-finite floats as
    None (JSON has no NaN) and mapping keys as strings."""
    if isinstance(x, dict):
        return {k if isinstance(k, str) else str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, (np.floating, float)):
        x = float(x)
        return x if np.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


__all__ = ["FIGURE_SUFFIXES", "GIF_SUFFIXES", "check_output_file", "jsonable"]
