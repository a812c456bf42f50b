"""Parameter files for ``jaxnav simulate --params FILE``.

Accepted: a sweep's ``best.json`` (``{"params": {...}, "objective": ..., ...}``), or a flat JSON or
TOML table of DWA parameters (``alpha = 0.1``). Fields not given keep their defaults
(:meth:`jaxnav.dwa.types.DWAParams.default`); unknown fields are errors.
"""

from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path

from jaxnav.dwa.types import DWAParams
from jaxnav.errors import ConfigError

#: Keys a best.json may carry beside ``params``.
_BEST_JSON_EXTRAS = {"objective", "episodes_evaluated", "point_id", "objective_ci",
                     "method", "config_hash", "held_out"}


def params_from_mapping(values: dict, *, file=None, prefix: str = "") -> DWAParams:
    """DWAParams from a mapping of field -> number, defaults for the rest; errors name the field."""
    if not isinstance(values, dict):
        raise ConfigError("must be a table of parameter values", file=file,
                          field=prefix.rstrip(".") or None)
    defaults = DWAParams.default().to_dict()
    unknown = sorted(set(values) - set(defaults))
    if unknown:
        raise ConfigError(f"unknown parameter (known: {', '.join(sorted(defaults))})",
                          file=file, field=prefix + unknown[0])
    merged = dict(defaults)
    for k, v in values.items():
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ConfigError(f"must be a number, got {v!r}", file=file, field=prefix + k)
        if not math.isfinite(v):
            raise ConfigError(f"must be finite, got {v}", file=file, field=prefix + k)
        merged[k] = float(v)
    try:
        return DWAParams.from_dict(merged, file=file)
    except ConfigError as e:
        raise ConfigError(e.problem, file=file, field=prefix + (e.field or "")) from None


def load_params_file(path) -> DWAParams:
    """Read ``best.json`` or a flat ``.json``/``.toml`` parameter file."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError("is a folder, expected a parameter file" if path.is_dir()
                          else "file not found", file=path)
    text = path.read_text()
    try:
        if path.suffix.lower() == ".toml":
            data = tomllib.loads(text)
        else:
            data = json.loads(text)
    except (json.JSONDecodeError, tomllib.TOMLDecodeError) as e:
        raise ConfigError(f"cannot parse: {e}", file=path) from None
    if not isinstance(data, dict):
        raise ConfigError("must hold an object/table of parameters", file=path)
    if "params" in data:  # a sweep's best.json
        extra = sorted(set(data) - {"params"} - _BEST_JSON_EXTRAS)
        if extra:
            raise ConfigError("unknown key", file=path, field=extra[0])
        return params_from_mapping(data["params"], file=path, prefix="params.")
    return params_from_mapping(data, file=path)
