"""Parameter files (`jaxnav simulate --params`): best.json and flat TOML/JSON."""

import json

import pytest

from jaxnav import ConfigError
from jaxnav.dwa.types import DWAParams
from jaxnav.params import load_params_file


def test_best_json_and_flat_files(tmp_path):
    (tmp_path / "best.json").write_text(json.dumps(
        {"params": {"alpha": 0.12, "delta": 0.3}, "objective": 0.9, "episodes_evaluated": 10}))
    p = load_params_file(tmp_path / "best.json")
    assert float(p.alpha) == pytest.approx(0.12) and float(p.delta) == pytest.approx(0.3)
    assert float(p.gamma) == pytest.approx(float(DWAParams.default().gamma))
    (tmp_path / "p.toml").write_text("gamma = 0.4\nsafety_distance = 0.5\n")
    p = load_params_file(tmp_path / "p.toml")
    assert float(p.gamma) == pytest.approx(0.4) and float(p.safety_distance) == 0.5


@pytest.mark.parametrize("name, text, field", [
    ("a.toml", "alpah = 1\n", "alpah"),
    ("b.json", '{"delta": -1}', "delta"),
    ("c.json", '{"gamma": "x"}', "gamma"),
    ("d.json", '{"params": {"alpha": NaN}}', "params.alpha"),
    ("e.json", '{"params": {}, "extra": 1}', "extra"),
    ("f.json", "{not json", "cannot parse"),
    ("g.toml", "alpha = [1", "cannot parse"),
])
def test_bad_params_files_name_file_and_field(tmp_path, name, text, field):
    (tmp_path / name).write_text(text)
    with pytest.raises(ConfigError) as e:
        load_params_file(tmp_path / name)
    assert name in str(e.value) and field in str(e.value)


def test_missing_file():
    with pytest.raises(ConfigError, match="not found"):
        load_params_file("/nonexistent/best.json")
