"""Map and scenario files: the benchmark data, round trips, ROS semantics, every bad input."""

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from jaxnav.errors import MapFormatError
from jaxnav.grid import Grid
from jaxnav.maps import ScenTask, load_map, load_scen, save_map

# Shape (H, W) and blocked-cell count per MovingAI map (counted from the files with coreutils).
MOVINGAI = {
    "den312d": ((81, 65), 2820),
    "maze-32-32-4": ((32, 32), 234),
    "random-32-32-10": ((32, 32), 102),
    "room-32-32-4": ((32, 32), 342),
    "warehouse-10-20-10-2-1": ((63, 161), 4444),
    "warehouse-10-20-10-2-2": ((84, 170), 4504),
    "warehouse-20-40-10-2-1": ((123, 321), 16884),
    "warehouse-20-40-10-2-2": ((164, 340), 17004),
}
SCEN_ROWS = {"den312d": 290, "maze-32-32-4": 200, "random-32-32-10": 90, "room-32-32-4": 130,
             "warehouse-10-20-10-2-1": 450, "warehouse-10-20-10-2-2": 490,
             "warehouse-20-40-10-2-1": 920, "warehouse-20-40-10-2-2": 1000}


# ------------------------------------------------------------------------------ benchmark data
@pytest.mark.parametrize("name", sorted(MOVINGAI))
def test_movingai_map_loads(bench, name):
    path = bench / "movingai" / "maps" / f"{name}.map"
    grid = load_map(path)
    shape, blocked = MOVINGAI[name]
    assert grid.shape == shape
    assert int(grid.occupancy.sum()) == blocked
    assert grid.resolution == 1.0 and grid.meta["source"] == str(path)
    # Spot check against the raw text: the middle row's characters, cell by cell.
    lines = path.read_text().splitlines()
    y = shape[0] // 2
    expected = [c in "@OTW" for c in lines[4 + y]]
    assert grid.occupancy[y].tolist() == expected


@pytest.mark.parametrize("name", sorted(SCEN_ROWS))
def test_movingai_scen_loads(bench, name):
    tasks = load_scen(bench / "movingai" / "scen" / f"{name}-even-1.scen")
    assert len(tasks) == SCEN_ROWS[name]
    assert all(isinstance(t, ScenTask) and t.map_name == f"{name}.map" for t in tasks)
    # Cross-check two files: every start and goal of the scen lies on a free cell of its map.
    grid = load_map(bench / "movingai" / "maps" / f"{name}.map")
    assert (tasks[0].width, tasks[0].height) == (grid.width, grid.height)
    cells = np.array([t.start for t in tasks] + [t.goal for t in tasks])
    assert grid.is_free(cells).all()


def test_scen_first_row_values(bench):
    t = load_scen(bench / "movingai" / "scen" / "den312d-even-1.scen")[0]
    assert t == ScenTask(11, "den312d.map", 65, 81, (29, 54), (28, 8), 47.24264069)


def test_resolution_override(bench):
    grid = load_map(bench / "movingai" / "maps" / "maze-32-32-4.map", resolution=0.5)
    assert grid.resolution == 0.5


# ------------------------------------------------------------------------------ round trips
@pytest.fixture
def grid():
    rng = np.random.default_rng(7)
    occ = rng.random((9, 13)) < 0.3
    occ[0, :] = True  # asymmetric: row 0 is a wall, so a flipped image would show
    occ[:, -1] = False
    return Grid(occ, 0.05, meta={"origin": [-1.5, 2.25, 0.1]})


@pytest.mark.parametrize("suffix", [".map", ".npy", ".yaml", ".yml"])
def test_round_trip(tmp_path, grid, suffix):
    path = save_map(grid, tmp_path / f"m{suffix}")
    back = load_map(path)
    np.testing.assert_array_equal(back.occupancy, grid.occupancy)
    assert back.meta["source"] == str(path)
    if suffix in (".yaml", ".yml"):
        assert back.resolution == grid.resolution
        assert back.meta["origin"] == [-1.5, 2.25, 0.1]
        assert back.meta["unknown_cells"] == 0
        assert (tmp_path / "m.pgm").read_bytes().startswith(b"P5")
    else:
        assert back.resolution == 1.0


def test_yaml_default_origin(tmp_path):
    path = save_map(Grid(np.eye(3, dtype=bool), 0.1), tmp_path / "m.yaml")
    assert load_map(path).meta["origin"] == [0.0, 0.0, 0.0]


def test_npy_integer_array_nonzero_blocked(tmp_path):
    np.save(tmp_path / "a.npy", np.array([[0, 2, 0], [-1, 0, 0]], dtype=np.int16))
    assert load_map(tmp_path / "a.npy").occupancy.tolist() == [[False, True, False],
                                                                [True, False, False]]


# ------------------------------------------------------------------------------ ROS semantics
YAML = ("image: {image}\nresolution: 0.1\norigin: [1.0, 2.0, 0.0]\nnegate: {negate}\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196\n{extra}")
PIXELS = np.array([[0, 100, 254, 255]], dtype=np.uint8)  # p = 1, 0.61, 0.004, 0


def _ros(tmp_path, pixels=PIXELS, negate=0, image="m.pgm", extra="", pgm=None):
    if pgm is not None:
        (tmp_path / image).write_bytes(pgm)
    elif image.endswith(".png"):
        Image.fromarray(pixels).save(tmp_path / image)
    else:  # a plain (P2) PGM with a comment, written by hand
        body = "\n".join(" ".join(str(v) for v in row) for row in pixels)
        (tmp_path / image).write_text(f"P2\n# made by hand\n{pixels.shape[1]} {pixels.shape[0]}"
                                      f"\n255\n{body}\n")
    path = tmp_path / "m.yaml"
    path.write_text(YAML.format(image=image, negate=negate, extra=extra))
    return path


@pytest.mark.parametrize("image", ["m.pgm", "m.png"])
def test_ros_thresholds_and_unknown(tmp_path, image):
    grid = load_map(_ros(tmp_path, image=image))
    # 0 occupied, 100 unknown (treated as blocked), 254 and 255 free
    assert grid.occupancy.tolist() == [[True, True, False, False]]
    assert grid.meta["unknown_cells"] == 1
    assert grid.meta["origin"] == [1.0, 2.0, 0.0] and grid.resolution == 0.1


def test_ros_negate(tmp_path):
    grid = load_map(_ros(tmp_path, negate=1))
    # p = pixel/255: 0 free, 100 unknown, 254 and 255 occupied
    assert grid.occupancy.tolist() == [[False, True, True, True]]
    assert grid.meta["unknown_cells"] == 1


def test_ros_raw_mode(tmp_path):
    pixels = np.array([[0, 50, 100, 255]], dtype=np.uint8)  # percent; 255 unknown
    grid = load_map(_ros(tmp_path, pixels=pixels, extra="mode: raw\n"))
    assert grid.occupancy.tolist() == [[False, True, True, True]]
    assert grid.meta["unknown_cells"] == 2


def test_ros_image_row_zero_is_y_zero(tmp_path):
    pixels = np.array([[0, 0, 0], [254, 254, 254]], dtype=np.uint8)
    p5 = b"P5\n3 2\n255\n" + pixels.tobytes()
    grid = load_map(_ros(tmp_path, pgm=p5))
    assert grid.occupancy[0].all() and not grid.occupancy[1].any()


def test_ros_quoted_image_and_comments(tmp_path):
    _ros(tmp_path)
    path = tmp_path / "q.yaml"
    path.write_text("# a ROS map\nimage: \"m.pgm\"  # quoted\nresolution: 0.1\n"
                    "origin: [0, 0, 0]\nnegate: false\noccupied_thresh: 0.65\n"
                    "free_thresh: 0.196\n")
    assert load_map(path).shape == (1, 4)


# ------------------------------------------------------------------------------ bad input
def _write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text) if isinstance(text, str) else p.write_bytes(text)
    return p


def _raises(path, field, *args, loader=load_map, **kwargs):
    with pytest.raises(MapFormatError) as info:
        loader(path, *args, **kwargs)
    msg = str(info.value)
    assert Path(path).name in msg and field in msg, msg
    return msg


MAP_OK = "type octile\nheight 2\nwidth 3\nmap\n...\n.@.\n"


@pytest.mark.parametrize("text, field", [
    ("type octile\nheight 2\n", "header"),
    ("typo octile\nheight 2\nwidth 3\nmap\n...\n...\n", "line 1"),
    ("type octile\nheight two\nwidth 3\nmap\n...\n...\n", "height"),
    ("type octile\nheight 0\nwidth 3\nmap\n", "height"),
    ("type octile\nwidth 3\nheight 2\nmap\n...\n...\n", "line 2"),
    ("type octile\nheight 2\nwidth 3\nmop\n...\n...\n", "line 4"),
    ("type octile\nheight 3\nwidth 3\nmap\n...\n...\n", "height"),
    ("type octile\nheight 2\nwidth 4\nmap\n...\n...\n", "width"),
    ("type octile\nheight 2\nwidth 3\nmap\n...\n....\n", "line 6"),
    ("type octile\nheight 2\nwidth 3\nmap\n...\n.X.\n", "line 6"),
])
def test_bad_map(tmp_path, text, field):
    _raises(_write(tmp_path, "bad.map", text), field)


def test_unknown_character_is_named_with_its_cell(tmp_path):
    msg = _raises(_write(tmp_path, "bad.map", MAP_OK.replace(".@.", ".@X")), "line 6")
    assert "'X'" in msg and "x=2, y=1" in msg


def test_missing_file_and_unknown_suffix(tmp_path):
    assert "file not found" in _raises(tmp_path / "nope.map", "nope.map")
    _raises(_write(tmp_path, "m.txt", MAP_OK), "suffix")
    _raises(tmp_path / "nope.scen", "nope.scen", loader=load_scen)


@pytest.mark.parametrize("resolution", [0, -1.0, float("nan"), float("inf"), "abc"])
def test_bad_resolution_argument(tmp_path, resolution):
    _raises(_write(tmp_path, "ok.map", MAP_OK), "resolution", resolution=resolution)


@pytest.mark.parametrize("old, new, field", [
    ("free_thresh: 0.196\n", "", "free_thresh"),
    ("image: m.pgm\n", "", "image"),
    ("resolution: 0.1", "resolution: abc", "resolution"),
    ("resolution: 0.1", "resolution: 0", "resolution"),
    ("resolution: 0.1", "resolution: -0.1", "resolution"),
    ("resolution: 0.1", "resolution: .nan", "resolution"),
    ("image: m.pgm", "image: other.pgm", "image"),
    ("occupied_thresh: 0.65", "occupied_thresh: 1.5", "occupied_thresh"),
    ("free_thresh: 0.196", "free_thresh: -0.1", "free_thresh"),
    ("free_thresh: 0.196", "free_thresh: 0.7", "free_thresh"),
    ("origin: [1.0, 2.0, 0.0]", "origin: [1.0, 2.0]", "origin"),
    ("origin: [1.0, 2.0, 0.0]", "origin: 1.0", "origin"),
    ("negate: 0", "negate: maybe", "negate"),
    ("negate: 0\n", "negate: 0\n  nested: 1\n", "line 5"),
    ("negate: 0\n", "negate: 0\njust words\n", "line 5"),
    ("negate: 0\n", "negate: 0\nmode: fancy\n", "mode"),
])
def test_bad_yaml(tmp_path, old, new, field):
    path = _ros(tmp_path)
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new))
    _raises(path, field)


@pytest.mark.parametrize("pgm, field", [
    (b"P6\n1 1\n255\n\x00", "magic"),
    (b"P5\nab 1\n255\n\x00", "size"),
    (b"P5\n0 1\n255\n", "size"),
    (b"P5\n4 1\n65535\n" + b"\x00" * 8, "maxval"),
    (b"P5\n4 2\n255\n\x00\x00\x00", "data"),
    (b"P2\n4 1\n255\n0 0 0\n", "data"),
    (b"P2\n2 1\n100\n0 200\n", "data"),
])
def test_bad_pgm(tmp_path, pgm, field):
    _ros(tmp_path, pgm=pgm)
    with pytest.raises(MapFormatError) as info:
        load_map(tmp_path / "m.yaml")
    assert "m.pgm" in str(info.value) and field in str(info.value), str(info.value)


def test_bad_npy(tmp_path):
    np.save(tmp_path / "a3.npy", np.zeros((2, 2, 2), dtype=bool))
    _raises(tmp_path / "a3.npy", "shape")
    np.save(tmp_path / "f.npy", np.zeros((2, 2), dtype=np.float32))
    _raises(tmp_path / "f.npy", "dtype")
    _raises(_write(tmp_path, "junk.npy", b"not numpy"), "data")


SCEN_OK = "version 1\n0\tm.map\t4\t3\t0\t0\t3\t2\t3.5\n"


@pytest.mark.parametrize("text, field", [
    ("0\tm.map\t4\t3\t0\t0\t3\t2\t3.5\n", "line 1"),
    ("version 2\n", "line 1"),
    (SCEN_OK + "0\tm.map\t4\t3\t0\t0\t3\t2\n", "line 3"),
    (SCEN_OK + "0\tm.map\t4\t3\tx\t0\t3\t2\t3.5\n", "line 3"),
    (SCEN_OK + "0\tm.map\t4\t3\t0\t0\t3\t2\tfar\n", "line 3"),
    (SCEN_OK + "0\tm.map\t4\t3\t4\t0\t3\t2\t3.5\n", "line 3"),
    (SCEN_OK + "0\tm.map\t4\t3\t0\t0\t3\t3\t3.5\n", "line 3"),
    (SCEN_OK + "0\tm.map\t4\t3\t0\t-1\t3\t2\t3.5\n", "line 3"),
])
def test_bad_scen(tmp_path, text, field):
    _raises(_write(tmp_path, "bad.scen", text), field, loader=load_scen)


def test_good_scen(tmp_path):
    tasks = load_scen(_write(tmp_path, "ok.scen", SCEN_OK + "\n"))
    assert tasks == [ScenTask(0, "m.map", 4, 3, (0, 0), (3, 2), 3.5)]
