"""Map and scenario files: MovingAI ``.map``/``.scen``, ROS map_server YAML + PGM/PNG, ``.npy``.

Every malformed input raises :class:`jaxnav.errors.MapFormatError` naming the file and the field or
line at fault. Conventions (``docs/architecture.md``): image/array row 0 is map row ``y = 0``;
cells are ``(x, y)``.
"""

from __future__ import annotations

import math
import os
import re
from pathlib import Path
from typing import NamedTuple

import numpy as np

from jaxnav.errors import MapFormatError
from jaxnav.grid import BLOCKED_CHARS, FREE_CHARS, Grid

# --------------------------------------------------------------------------------- public API

#: ROS thresholds written by :func:`save_map` (the map_server defaults).
ROS_OCCUPIED_THRESH = 0.65
ROS_FREE_THRESH = 0.196
#: Pixel values written by :func:`save_map` (what ROS map_saver writes).
ROS_OCCUPIED_PIXEL = 0
ROS_FREE_PIXEL = 254

_ROS_REQUIRED = ("image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh")
_ROS_MODES = ("trinary", "scale", "raw")


class ScenTask(NamedTuple):
    """One row of a MovingAI ``.scen`` file. Cells are ``(x, y)``; lengths in cells."""

    bucket: int
    map_name: str
    width: int  # cells
    height: int  # cells
    start: tuple[int, int]  # (x, y) cell
    goal: tuple[int, int]  # (x, y) cell
    optimal_length: float  # cells: 8-connected, diagonal sqrt(2), no corner cutting


def load_map(path: str | os.PathLike, resolution: float | None = None) -> Grid:
    """Read a map file into a :class:`Grid`, dispatching on the suffix.

    - ``.map``: MovingAI (``.``, ``G``, ``S`` free; ``@``, ``O``, ``T``, ``W`` blocked); 1 m cells.
    - ``.yaml``/``.yml``: ROS map_server YAML with a PGM (P5/P2, maxval <= 255) or pillow-readable
      (PNG...) image. Cells between the thresholds ("unknown") are blocked; their count is
      ``meta["unknown_cells"]`` and the YAML origin ``[x, y, yaw]`` is ``meta["origin"]``.
    - ``.npy``: 2-D bool or integer array, non-zero = blocked; 1 m cells.

    Args:
        path: the file.
        resolution: cell side in metres; overrides the file's (or the 1 m default).

    Returns:
        a Grid with ``meta["source"] = str(path)`` and ``meta["format"]``.
    """
    path = Path(path)
    _require_file(path)
    if resolution is not None:
        resolution = _positive_float(resolution, path, "resolution")
    suffix = path.suffix.lower()
    if suffix == ".map":
        return _load_movingai(path, resolution)
    if suffix in (".yaml", ".yml"):
        return _load_ros(path, resolution)
    if suffix == ".npy":
        return _load_npy(path, resolution)
    raise MapFormatError(f"unknown map suffix {path.suffix!r}: expected .map, .yaml, .yml or .npy",
                         file=path, field="suffix")


def save_map(grid: Grid, path: str | os.PathLike) -> Path:
    """Write ``grid`` so that :func:`load_map` reads back the same occupancy.

    - ``.map``: MovingAI, ``@`` blocked, ``.`` free (resolution is not stored).
    - ``.yaml``/``.yml``: ROS YAML plus a P5 ``<stem>.pgm`` beside it (occupied 0, free 254,
      thresholds 0.65/0.196); origin from ``grid.meta["origin"]`` or ``[0, 0, 0]``; resolution
      written exactly.
    - ``.npy``: bool array ``(H, W)``.

    Returns the path written (the YAML for ROS maps).
    """
    path = Path(path)
    suffix = path.suffix.lower()
    occ = np.asarray(grid.occupancy, dtype=bool)
    if suffix == ".map":
        header = f"type octile\nheight {grid.height}\nwidth {grid.width}\nmap\n"
        path.write_text(header + "\n".join(grid.to_rows()) + "\n")
    elif suffix in (".yaml", ".yml"):
        _save_ros(occ, grid.resolution, grid.meta.get("origin"), path)
    elif suffix == ".npy":
        np.save(path, occ)
    else:
        raise MapFormatError(f"unknown map suffix {path.suffix!r}: expected .map, .yaml, .yml or "
                             ".npy", file=path, field="suffix")
    return path


def load_scen(path: str | os.PathLike) -> list[ScenTask]:
    """Read a MovingAI ``.scen`` file (``version 1`` header, then 9 TAB-separated fields a line).

    Coordinates are checked against the width/height declared on the same line.
    """
    path = Path(path)
    lines = _read_text(path).splitlines()
    if not lines or lines[0].split() not in (["version", "1"], ["version", "1.0"]):
        got = lines[0].strip() if lines else "an empty file"
        raise MapFormatError(f"expected the header 'version 1', got {got!r}", file=path,
                             field="line 1")
    tasks = []
    for n, line in enumerate(lines[1:], start=2):
        if line.strip():
            tasks.append(_parse_scen_line(line, path, n))
    return tasks


# --------------------------------------------------------------------------------- helpers
def _require_file(path: Path) -> None:
    if not path.exists():
        raise MapFormatError("file not found", file=path)
    if not path.is_file():
        raise MapFormatError("not a regular file", file=path)


def _read_text(path: Path) -> str:
    _require_file(path)
    # latin-1 never fails to decode, so stray bytes surface as "unknown character" errors.
    return path.read_bytes().decode("latin-1")


def _positive_float(value, file, field: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise MapFormatError(f"must be a number, got {value!r}", file=file, field=field) from None
    if not math.isfinite(v) or v <= 0:
        raise MapFormatError(f"must be a positive finite number, got {value!r}", file=file,
                             field=field)
    return v


# --------------------------------------------------------------------------------- MovingAI .map
_MAP_LUT = np.full(256, -1, dtype=np.int8)  # byte -> 0 free, 1 blocked, -1 unknown
_MAP_LUT[[ord(c) for c in FREE_CHARS]] = 0
_MAP_LUT[[ord(c) for c in BLOCKED_CHARS]] = 1


def _header_int(line: str, key: str, path: Path, n: int) -> int:
    parts = line.split()
    if len(parts) != 2 or parts[0] != key:
        raise MapFormatError(f"expected '{key} <N>', got {line.strip()!r}", file=path,
                             field=f"line {n}")
    try:
        v = int(parts[1])
    except ValueError:
        raise MapFormatError(f"{key} {parts[1]!r} is not an integer", file=path,
                             field=key) from None
    if v <= 0:
        raise MapFormatError(f"must be positive, got {v}", file=path, field=key)
    return v


def _load_movingai(path: Path, resolution: float | None) -> Grid:
    lines = _read_text(path).splitlines()
    if len(lines) < 4:
        raise MapFormatError(f"header needs 4 lines (type, height, width, map), file has "
                             f"{len(lines)}", file=path, field="header")
    if len(lines[0].split()) != 2 or lines[0].split()[0] != "type":
        raise MapFormatError(f"expected 'type octile', got {lines[0].strip()!r}", file=path,
                             field="line 1")
    height = _header_int(lines[1], "height", path, 2)
    width = _header_int(lines[2], "width", path, 3)
    if lines[3].strip() != "map":
        raise MapFormatError(f"expected 'map', got {lines[3].strip()!r}", file=path,
                             field="line 4")
    rows = lines[4:]
    while rows and not rows[-1].strip():
        rows.pop()  # trailing blank lines are harmless
    if len(rows) != height:
        raise MapFormatError(f"header says {height} rows, file has {len(rows)}", file=path,
                             field="height")
    lengths = {len(r) for r in rows}
    if lengths == {len(rows[0])} and len(rows[0]) != width:
        raise MapFormatError(f"header says {width} columns, rows have {len(rows[0])}", file=path,
                             field="width")
    for y, row in enumerate(rows):
        if len(row) != width:
            raise MapFormatError(f"row y={y} has {len(row)} characters, expected {width} "
                                 "(ragged rows)", file=path, field=f"line {y + 5}")
    codes = _MAP_LUT[np.frombuffer("".join(rows).encode("latin-1"), dtype=np.uint8)]
    codes = codes.reshape(height, width)
    bad = np.argwhere(codes < 0)
    if len(bad):
        y, x = (int(v) for v in bad[0])
        raise MapFormatError(f"unknown character {rows[y][x]!r} at column {x + 1} (cell x={x}, "
                             f"y={y}); {len(bad)} unknown in all", file=path,
                             field=f"line {y + 5}")
    meta = {"source": str(path), "format": "movingai", "type": lines[0].split()[1]}
    return Grid(codes == 1, 1.0 if resolution is None else resolution, meta=meta)


# --------------------------------------------------------------------------------- .npy
def _load_npy(path: Path, resolution: float | None) -> Grid:
    try:
        arr = np.load(path, allow_pickle=False)
    except (ValueError, OSError, EOFError) as e:
        raise MapFormatError(f"not a readable .npy array ({e})", file=path, field="data") from None
    if arr.ndim != 2 or 0 in arr.shape:
        raise MapFormatError(f"must be a non-empty 2-D array, got shape {arr.shape}", file=path,
                             field="shape")
    if not (arr.dtype == bool or np.issubdtype(arr.dtype, np.integer)):
        raise MapFormatError(f"dtype must be bool or integer, got {arr.dtype}", file=path,
                             field="dtype")
    return Grid(arr != 0, 1.0 if resolution is None else resolution,
                meta={"source": str(path), "format": "npy"})


# --------------------------------------------------------------------------------- ROS YAML
def _parse_flat_yaml(text: str, path: Path) -> dict[str, str]:
    """``key: value`` lines (comments, quotes, one document) -> {key: raw value string}."""
    out: dict[str, str] = {}
    for n, raw in enumerate(text.splitlines(), start=1):
        line = raw.rstrip()
        if not line.strip() or line.lstrip().startswith("#") or line.strip() in ("---", "..."):
            continue
        if line[0].isspace():
            raise MapFormatError("nested YAML is not supported in a ROS map file", file=path,
                                 field=f"line {n}")
        key, sep, value = line.partition(":")
        if not sep or not key.strip():
            raise MapFormatError(f"expected 'key: value', got {line.strip()!r}", file=path,
                                 field=f"line {n}")
        key, value = key.strip(), value.strip()
        if value[:1] in ("'", '"'):
            end = value.find(value[0], 1)
            if end < 0:
                raise MapFormatError("unterminated quoted string", file=path, field=f"line {n}")
            rest = value[end + 1:].strip()
            if rest and not rest.startswith("#"):
                raise MapFormatError(f"unexpected text after the quoted value: {rest!r}",
                                     file=path, field=f"line {n}")
            value = value[1:end]
        else:
            value = re.sub(r"(^|\s)#.*$", "", value).strip()
        if key in out:
            raise MapFormatError(f"duplicate key {key!r}", file=path, field=f"line {n}")
        out[key] = value
    return out


def _yaml_bool(value: str, path: Path, field: str) -> bool:
    v = value.strip().lower()
    if v in ("1", "true", "yes", "on"):
        return True
    if v in ("0", "false", "no", "off"):
        return False
    raise MapFormatError(f"must be 0/1 or true/false, got {value!r}", file=path, field=field)


def _yaml_unit_float(value: str, path: Path, field: str) -> float:
    try:
        v = float(value)
    except ValueError:
        raise MapFormatError(f"must be a number, got {value!r}", file=path, field=field) from None
    if not 0.0 <= v <= 1.0:  # also rejects NaN
        raise MapFormatError(f"must lie in [0, 1], got {value!r}", file=path, field=field)
    return v


def _yaml_origin(value: str, path: Path) -> list[float]:
    v = value.strip()
    if not (v.startswith("[") and v.endswith("]")):
        raise MapFormatError(f"expected an inline list [x, y, yaw], got {value!r}", file=path,
                             field="origin")
    try:
        nums = [float(p) for p in v[1:-1].split(",")]
    except ValueError:
        raise MapFormatError(f"expected three numbers [x, y, yaw], got {value!r}", file=path,
                             field="origin") from None
    if len(nums) != 3 or not all(math.isfinite(x) for x in nums):
        raise MapFormatError(f"expected three finite numbers [x, y, yaw], got {value!r}",
                             file=path, field="origin")
    return nums


def _load_ros(path: Path, resolution: float | None) -> Grid:
    doc = _parse_flat_yaml(_read_text(path), path)
    missing = [k for k in _ROS_REQUIRED if k not in doc]
    if missing:
        raise MapFormatError(f"missing required key(s) {', '.join(missing)}", file=path,
                             field=missing[0])
    file_res = _positive_float(doc["resolution"], path, "resolution")
    origin = _yaml_origin(doc["origin"], path)
    negate = _yaml_bool(doc["negate"], path, "negate")
    occ_t = _yaml_unit_float(doc["occupied_thresh"], path, "occupied_thresh")
    free_t = _yaml_unit_float(doc["free_thresh"], path, "free_thresh")
    if free_t >= occ_t:
        raise MapFormatError(f"free_thresh {free_t} must be below occupied_thresh {occ_t}",
                             file=path, field="free_thresh")
    mode = doc.get("mode", "trinary").strip().lower()
    if mode not in _ROS_MODES:
        raise MapFormatError(f"must be one of {', '.join(_ROS_MODES)}, got {doc['mode']!r}",
                             file=path, field="mode")
    if not doc["image"]:
        raise MapFormatError("is empty", file=path, field="image")
    image = Path(doc["image"])
    if not image.is_absolute():
        image = path.parent / image
    if not image.is_file():
        raise MapFormatError(f"image file not found: {image}", file=path, field="image")
    pixels, maxval = _read_image(image)
    p = _occupancy_probability(pixels, maxval, negate, mode)
    occupied = p > occ_t
    free = p < free_t
    unknown = ~occupied & ~free
    meta = {"source": str(path), "format": "ros", "image": str(image), "origin": origin,
            "negate": negate, "occupied_thresh": occ_t, "free_thresh": free_t, "mode": mode,
            "unknown_cells": int(unknown.sum())}
    # Unknown space is not known to be free: plan around it.
    return Grid(~free, file_res if resolution is None else resolution, meta=meta)


def _occupancy_probability(pixels: np.ndarray, maxval: int, negate: bool,
                           mode: str) -> np.ndarray:
    """Per-pixel occupancy in [0, 1] as ROS map_server computes it; NaN = unknown (raw mode)."""
    if mode == "raw":
        # Raw: the pixel value is the occupancy percentage; anything above 100 is unknown.
        value = pixels.astype(np.float64)
        return np.where(value <= 100, value / 100.0, np.nan)
    shade = pixels.astype(np.float64) / maxval
    return shade if negate else 1.0 - shade


def _save_ros(occ: np.ndarray, resolution: float, origin, path: Path) -> None:
    if origin is None:
        origin = [0.0, 0.0, 0.0]
    try:
        origin = [float(v) for v in origin]
    except (TypeError, ValueError):
        raise MapFormatError(f"grid.meta['origin'] must be numbers, got {origin!r}", file=path,
                             field="origin") from None
    if len(origin) == 2:
        origin.append(0.0)
    if len(origin) != 3 or not all(math.isfinite(v) for v in origin):
        raise MapFormatError(f"grid.meta['origin'] must be [x, y, yaw], got {origin!r}",
                             file=path, field="origin")
    image = path.with_suffix(".pgm")
    pixels = np.where(occ, ROS_OCCUPIED_PIXEL, ROS_FREE_PIXEL).astype(np.uint8)
    image.write_bytes(f"P5\n{occ.shape[1]} {occ.shape[0]}\n255\n".encode("ascii")
                      + pixels.tobytes())
    # repr() of a float parses back to the same float: the round trip is exact.
    path.write_text(
        f"image: {image.name}\n"
        f"resolution: {float(resolution)!r}\n"
        f"origin: [{', '.join(repr(v) for v in origin)}]\n"
        f"negate: 0\n"
        f"occupied_thresh: {ROS_OCCUPIED_THRESH}\n"
        f"free_thresh: {ROS_FREE_THRESH}\n"
        f"mode: trinary\n")


# --------------------------------------------------------------------------------- images
def _read_image(path: Path) -> tuple[np.ndarray, int]:
    """Grey levels ``(H, W)`` (row 0 = top) and their maximum value."""
    if path.suffix.lower() == ".pgm":
        return _read_pgm(path)
    return _read_pillow(path)


def _pgm_header(data: bytes, path: Path) -> tuple[list[int], int]:
    """Width, height, maxval and the offset just past the single whitespace after maxval."""
    values: list[int] = []
    i = 2
    while len(values) < 3:
        while i < len(data) and (data[i:i + 1].isspace() or data[i:i + 1] == b"#"):
            if data[i:i + 1] == b"#":  # comment to end of line
                while i < len(data) and data[i:i + 1] not in (b"\n", b"\r"):
                    i += 1
            else:
                i += 1
        start = i
        while i < len(data) and data[i:i + 1].isdigit():
            i += 1
        if start == i:
            what = ("width", "height", "maxval")[len(values)]
            raise MapFormatError(f"header is truncated or malformed at the {what}", file=path,
                                 field="size" if what != "maxval" else "maxval")
        values.append(int(data[start:i]))
    if i >= len(data) or not data[i:i + 1].isspace():
        raise MapFormatError("header must end with one whitespace after maxval", file=path,
                             field="maxval")
    return values, i + 1


def _read_pgm(path: Path) -> tuple[np.ndarray, int]:
    data = path.read_bytes()
    magic = data[:2]
    if magic not in (b"P5", b"P2"):
        raise MapFormatError(f"bad magic {magic!r}: expected b'P5' or b'P2' (8-bit PGM)",
                             file=path, field="magic")
    (width, height, maxval), offset = _pgm_header(data, path)
    if width <= 0 or height <= 0:
        raise MapFormatError(f"image size {width}x{height} must be positive", file=path,
                             field="size")
    if not 0 < maxval <= 255:
        raise MapFormatError(f"maxval {maxval} unsupported: only 8-bit PGM (1..255)", file=path,
                             field="maxval")
    n = width * height
    if magic == b"P5":
        if len(data) - offset < n:
            raise MapFormatError(f"truncated data: {len(data) - offset} bytes for {width}x{height}"
                                 " pixels", file=path, field="data")
        pixels = np.frombuffer(data, dtype=np.uint8, count=n, offset=offset)
    else:
        try:
            pixels = np.array(data[offset:].split(), dtype=np.int64)
        except ValueError:
            raise MapFormatError("non-numeric pixel value", file=path, field="data") from None
        if pixels.size < n:
            raise MapFormatError(f"truncated data: {pixels.size} values for {width}x{height} "
                                 "pixels", file=path, field="data")
        pixels = pixels[:n]
    if pixels.max(initial=0) > maxval or pixels.min(initial=0) < 0:
        raise MapFormatError(f"pixel values exceed maxval {maxval}", file=path, field="data")
    return pixels.reshape(height, width), maxval


def _read_pillow(path: Path) -> tuple[np.ndarray, int]:
    from PIL import Image, UnidentifiedImageError
    try:
        with Image.open(path) as im:
            im.load()
            if im.mode in ("I", "I;16", "I;16B", "F"):
                raise MapFormatError(f"image mode {im.mode} unsupported: only 8-bit images",
                                     file=path, field="mode")
            if im.mode in ("L", "LA", "1"):
                grey = np.asarray(im.convert("L"), dtype=np.float64)
            else:  # RGB(A), palette: average the colour channels as ROS does; ignore alpha
                grey = np.asarray(im.convert("RGB"), dtype=np.float64).mean(axis=2)
    except (UnidentifiedImageError, OSError) as e:
        raise MapFormatError(f"unreadable image ({e})", file=path, field="image") from None
    return np.rint(grey).astype(np.int64), 255


# --------------------------------------------------------------------------------- .scen
_SCEN_FIELDS = ("bucket", "map", "width", "height", "start_x", "start_y", "goal_x", "goal_y",
                "optimal_length")


def _parse_scen_line(line: str, path: Path, n: int) -> ScenTask:
    parts = line.rstrip("\r\n").split("\t")
    if len(parts) != len(_SCEN_FIELDS):
        parts = line.split()  # tolerate space-separated files when map names have no spaces
    if len(parts) != len(_SCEN_FIELDS):
        raise MapFormatError(f"expected {len(_SCEN_FIELDS)} TAB-separated fields "
                             f"({' '.join(_SCEN_FIELDS)}), got {len(parts)}", file=path,
                             field=f"line {n}")
    values = {}
    for name, text in zip(_SCEN_FIELDS, parts):
        text = text.strip()
        if name == "map":
            values[name] = text
            continue
        try:
            values[name] = float(text) if name == "optimal_length" else int(text)
        except ValueError:
            kind = "a number" if name == "optimal_length" else "an integer"
            raise MapFormatError(f"{name} {text!r} is not {kind}", file=path,
                                 field=f"line {n}") from None
    w, h, length = values["width"], values["height"], values["optimal_length"]
    if w <= 0 or h <= 0:
        raise MapFormatError(f"width/height must be positive, got {w}x{h}", file=path,
                             field=f"line {n}")
    for key in ("start", "goal"):
        x, y = values[f"{key}_x"], values[f"{key}_y"]
        if not (0 <= x < w and 0 <= y < h):
            raise MapFormatError(f"{key} ({x}, {y}) lies outside the declared {w}x{h} map",
                                 file=path, field=f"line {n}")
    if not (math.isfinite(length) and length >= 0):
        raise MapFormatError(f"optimal_length {parts[8]!r} must be finite and >= 0", file=path,
                             field=f"line {n}")
    return ScenTask(values["bucket"], values["map"], w, h, (values["start_x"], values["start_y"]),
                    (values["goal_x"], values["goal_y"]), length)
