"""The `jaxnav` command line: exit codes, one-line errors, JSON outputs."""

import json
import math
import subprocess
import sys

import pytest

from jaxnav.cli import main

MOVINGAI_MAP = "movingai/maps/random-32-32-10.map"
MOVINGAI_SCEN = "movingai/scen/random-32-32-10-even-1.scen"


def run_cli(*args, timeout=600):
    """Run the real console entry point in a subprocess (exit code, stdout, stderr)."""
    p = subprocess.run([sys.executable, "-m", "jaxnav.cli", *map(str, args)], capture_output=True,
                       text=True, timeout=timeout)
    return p.returncode, p.stdout, p.stderr


def test_plan_json_fields(tmp_path, capsys):
    (tmp_path / "m.map").write_text("type octile\nheight 3\nwidth 5\nmap\n.....\n.@@@.\n.....\n")
    assert main(["plan", str(tmp_path / "m.map"), "--start", "0,1", "--goal", "4,1", "--json",
                 "--compare", "--plot", str(tmp_path / "p.png")]) == 0
    lines = [json.loads(x) for x in capsys.readouterr().out.splitlines()]
    assert [d["planner"] for d in lines] == ["traditional", "improved"]
    for d in lines:
        assert d["found"] and d["cells"][0] == [0, 1] and d["cells"][-1] == [4, 1]
        assert 0 < d["expanded_cells"] <= d["expanded"]
        assert d["key_nodes"][0] == [0.5, 1.5] and d["key_nodes"][-1] == [4.5, 1.5]
    assert (tmp_path / "p.png").stat().st_size > 1000


def test_plan_no_path_is_reported_not_an_error(tmp_path, capsys):
    (tmp_path / "m.map").write_text("type octile\nheight 3\nwidth 3\nmap\n.@.\n.@.\n.@.\n")
    assert main(["plan", str(tmp_path / "m.map"), "--start", "0,0", "--goal", "2,2",
                 "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["found"] is False and d["cells"] == []


def test_scen_json_last_line_summary(bench):
    rc, out, err = run_cli("scen", bench / MOVINGAI_MAP, bench / MOVINGAI_SCEN, "--json")
    assert rc == 0, err
    lines = out.strip().splitlines()
    summary = json.loads(lines[-1])
    assert summary == {"matched": 90, "total": 90, "max_abs_error": summary["max_abs_error"]}
    assert summary["max_abs_error"] < 1e-6 and len(lines) == 91


@pytest.mark.parametrize("content, args, needle", [
    ("type octile\nheight 2\nwidth 3\nmap\n...\n..\n", ["--start", "0,0", "--goal", "1,0"],
     "m.map"),
    ("type octile\nheight 1\nwidth 3\nmap\n.x.\n", ["--start", "0,0", "--goal", "2,0"], "m.map"),
    ("type octile\nheight 1\nwidth 3\nmap\n...\n", ["--start", "a,0", "--goal", "2,0"],
     "--start"),
    ("type octile\nheight 1\nwidth 3\nmap\n.@.\n", ["--start", "0,0", "--goal", "1,0"],
     "m.map: --goal"),
    ("type octile\nheight 1\nwidth 3\nmap\n...\n", ["--start", "0,5", "--goal", "1,0"],
     "m.map: --start"),
    ("type octile\nheight 1\nwidth 3\nmap\n...\n",
     ["--start", "0,0", "--goal", "1,0", "--safety-distance", "0.3"], "safety_distance"),
])
def test_plan_bad_input_exits_2_with_one_line(tmp_path, content, args, needle):
    (tmp_path / "m.map").write_text(content)
    rc, out, err = run_cli("plan", tmp_path / "m.map", *args)
    assert rc == 2, (out, err)
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert needle in err


def test_usage_errors_exit_2_one_line():
    for argv in (["plan"], ["nonsense"], ["generate", "--kind", "moon", "--count", "1",
                                          "--out", "x"]):
        rc, _, err = run_cli(*argv)
        assert rc == 2 and len(err.strip().splitlines()) == 1, (argv, err)


def test_generate_maps_reproducible(tmp_path):
    for d in ("a", "b"):
        assert main(["generate", "--kind", "warehouse", "--count", "3", "--seed", "7",
                     "--out", str(tmp_path / d)]) == 0
    a = sorted((tmp_path / "a").iterdir())
    b = sorted((tmp_path / "b").iterdir())
    assert len(a) == 3 and [p.read_text() for p in a] == [p.read_text() for p in b]
    assert main(["generate", "--kind", "uniform", "--count", "0", "--out", str(tmp_path)]) == 2


def test_generate_refuses_to_overwrite_and_leaves_no_folder_when_refused(tmp_path, capsys):
    out = tmp_path / "m"
    assert main(["generate", "--kind", "warehouse", "--count", "2", "--seed", "5", "--out",
                 str(out)]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    capsys.readouterr()
    # another run into the same folder (other options) would mix two runs: refused, untouched
    assert main(["generate", "--kind", "warehouse", "--count", "3", "--seed", "5", "--out",
                 str(out), "--option", "aisle_width_m=3.0"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "already holds warehouse_5_00000.map and 1 more" in err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert main(["generate", "--kind", "warehouse", "--count", "2", "--seed", "5", "--out",
                 str(out), "--option", "aisle_width_m=3.0", "--force"]) == 0
    assert {p.name for p in out.iterdir()} == set(before)
    assert {p.name: p.read_bytes() for p in out.iterdir()} != before
    for kind, scen in (("warehouse", True), ("uniform", False)):
        new = tmp_path / f"refused-{kind}"
        args = ["generate", "--kind", kind, "--count", "1", "--out", str(new),
                "--resolution", "-1"] + (["--scenarios"] if scen else [])
        assert main(args) == 2
        assert not new.exists()  # a refused run creates no folder


def test_generate_says_when_a_map_format_drops_the_cell_size(tmp_path, capsys):
    from jaxnav.maps import load_map
    assert main(["generate", "--kind", "warehouse", "--count", "1", "--out",
                 str(tmp_path / "m")]) == 0
    err = capsys.readouterr().err
    assert "store no cell size; these cells are 0.25 m" in err and "--format yaml" in err
    (m,) = (tmp_path / "m").iterdir()
    assert load_map(m).resolution == 1.0 and load_map(m, resolution=0.25).resolution == 0.25
    assert main(["generate", "--kind", "warehouse", "--count", "1", "--format", "yaml",
                 "--out", str(tmp_path / "y")]) == 0
    assert "cell size" not in capsys.readouterr().err  # yaml keeps it
    (y,) = (tmp_path / "y").glob("*.yaml")
    assert load_map(y).resolution == 0.25
    assert main(["generate", "--kind", "uniform", "--count", "1", "--out",
                 str(tmp_path / "u")]) == 0
    assert "cell size" not in capsys.readouterr().err  # 1 m cells: nothing lost


def test_generate_options_reach_the_generator(tmp_path):
    from jaxnav.sim.generator import generate_scenarios
    from jaxnav.sim.scenario import load_scenario, scenario_to_dict
    assert main(["generate", "--kind", "warehouse", "--count", "2", "--seed", "5", "--scenarios",
                 "--size-m", "14", "14", "--out", str(tmp_path / "s"), "--option",
                 "speed=[0.25, 0.3]", "--option", "appear_clearance=4.0", "--option",
                 "n_obstacles=[2, 2]"]) == 0
    want = generate_scenarios("warehouse", 2, 5, size_m=(14.0, 14.0), speed=[0.25, 0.3],
                              appear_clearance=4.0, n_obstacles=[2, 2])
    got = [load_scenario(f) for f in sorted((tmp_path / "s").glob("*.json"))]
    assert [scenario_to_dict(g) for g in got] == [scenario_to_dict(w) for w in want]
    for g in got:
        assert len(g.obstacles) == 2
        assert all(0.25 - 1e-9 <= math.hypot(*o.velocity) <= 0.3 + 1e-9 for o in g.obstacles)
    # a map option for maps alone
    assert main(["generate", "--kind", "warehouse", "--count", "1", "--seed", "5", "--out",
                 str(tmp_path / "m"), "--option", "aisle_width_m=3.0"]) == 0
    # an option a flag could give, when the flag is not given (its default is no conflict)
    for d, how in (("u1", ["--option", "density=0.3"]), ("u2", ["--density", "0.3"])):
        assert main(["generate", "--kind", "uniform", "--count", "1", "--out",
                     str(tmp_path / d), *how]) == 0
    (a,), (b,) = ((tmp_path / d).iterdir() for d in ("u1", "u2"))
    assert a.read_text() == b.read_text()


@pytest.mark.parametrize("args,needle", [
    (["--scenarios", "--option", "speed=[0.6, 0.2]"], "--option speed: low (0.6) > high (0.2)"),
    (["--scenarios", "--option", "speed=0.3"], "--option speed: must be a pair"),
    (["--scenarios", "--option", "sped=[0.2, 0.3]"], "--option sped: unknown option"),
    (["--scenarios", "--option", "speed=[0.2"], "--option speed: '[0.2' is not a TOML value"),
    (["--option", "speed=[0.2, 0.3]"], "--option speed: a scenario option: only with"),
    (["--option", "speed"], "--option: expected KEY=VALUE"),
    (["--size-m", "10", "10", "--option", "size_m=[10, 10]"], "--option size_m: given twice"),
])
def test_generate_bad_option_exits_2_naming_it(tmp_path, capsys, args, needle):
    assert main(["generate", "--kind", "warehouse", "--count", "1", "--out",
                 str(tmp_path / "x"), *args]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert needle in err, err
    assert not (tmp_path / "x").exists()  # nothing written, not even the folder


def test_reproduce_navigation_takes_generator_options(tmp_path, capsys, monkeypatch):
    import jaxnav.reproduce.navigation as nav
    seen = {}

    def fake_run(out, **kw):
        seen.update(kw)
        return {"markdown": nav._markdown([], {}, {}, 3, 7, None, kw["options"],
                                          family="traffic")}
    monkeypatch.setattr(nav, "run_navigation", fake_run)
    assert main(["reproduce", "--navigation", "--count", "3", "--out", str(tmp_path / "n"),
                 "--option", "person_share=0.5", "--option", "n_agents=[2, 4]"]) == 0
    assert seen == {"count": 3, "options": {"person_share": 0.5, "n_agents": [2, 4]}}
    out = capsys.readouterr().out
    assert "--option 'n_agents=[2,4]' --option 'person_share=0.5'" in out
    for args, needle in ((["--option", "person_share=0.5"], "--option: only with"),
                         (["--navigation", "--option", "aisle=3"], "--option aisle: unknown"),
                         (["--navigation", "--option", "with_labels=true"],
                          "--option with_labels")):
        assert main(["reproduce", "--out", str(tmp_path / "x"), *args]) == 2
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1 and needle in err, err


def test_help_for_every_command():
    for cmd in ("plan", "scen", "simulate", "generate", "reproduce", "sweep", "bench", "demo"):
        rc, out, _ = run_cli(cmd, "--help")
        assert rc == 0 and "usage" in out.lower()


@pytest.mark.parametrize("option,needle", [
    ("rollout=bogus", "--dwa rollout: must be one of"),
    ("rolout=ramp", "--dwa rolout: unknown DWA option"),
    ("horizon", "--dwa: expected KEY=VALUE"),
    ("horizon=0", "--dwa horizon: must be a positive integer"),
])
def test_simulate_bad_dwa_option_exits_2_naming_it(tmp_path, capsys, option, needle):
    from jaxnav.sim.examples import room_scenarios
    from jaxnav.sim.scenario import save_scenario
    f = save_scenario(room_scenarios(1, 0, time_limit=2.0)[0][0], tmp_path / "s.json")
    assert main(["simulate", str(f), "--dwa", option]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert needle in err, err


def test_simulate_dwa_options_reach_the_simulator(tmp_path, capsys, monkeypatch):
    import jaxnav.sim
    from jaxnav.sim.examples import room_scenarios
    from jaxnav.sim.scenario import save_scenario
    f = save_scenario(room_scenarios(1, 0, time_limit=2.0)[0][0], tmp_path / "s.json")
    seen = {}

    def fake_simulate(scenarios, planner, params, keep_trajectory, config):
        seen["config"] = config
        return []
    monkeypatch.setattr(jaxnav.sim, "simulate", fake_simulate)
    assert main(["simulate", str(f), "--dwa", "rollout=ramp_omega", "--dwa", "horizon=25",
                 "--dwa", "predict_obstacles=false", "--dwa", "hard_margin=0.04"]) == 0
    c = seen["config"]
    assert (c.rollout, c.horizon, c.predict_obstacles, c.hard_margin) == ("ramp_omega", 25,
                                                                          False, 0.04)
    assert c.heading_to_key_node  # the rest is the improved planner's configuration
    assert main(["simulate", str(f)]) == 0 and seen["config"] is None


def _one_line_error(capsys, needle):
    captured = capsys.readouterr()
    err = captured.err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert needle in err, err
    return captured


@pytest.mark.parametrize("extra,needle", [
    (["--plot", "{tmp}/missing/a.png"], "--plot: folder"),
    (["--plot", "{tmp}/s.json/a.png"], "is not a folder"),
    (["--plot", "{tmp}/a.txt"], "--plot: {tmp}/a.txt: expected a file name ending in .png"),
    (["--plot", "{tmp}"], "expected a file name ending in"),
    (["--gif", "{tmp}/a.png"], "--gif: {tmp}/a.png: expected a file name ending in .gif"),
])
def test_simulate_bad_figure_paths_fail_before_any_work(tmp_path, capsys, extra, needle):
    from jaxnav.sim.examples import room_scenarios
    from jaxnav.sim.scenario import save_scenario
    f = save_scenario(room_scenarios(1, 0, time_limit=2.0)[0][0], tmp_path / "s.json")
    extra = [x.format(tmp=tmp_path) for x in extra]
    assert main(["simulate", str(f), "--json", *extra]) == 2
    out = _one_line_error(capsys, needle.format(tmp=tmp_path)).out
    assert out == ""  # refused before simulating: nothing printed, nothing lost


def test_bad_option_values_and_unwritable_folders_exit_2(tmp_path, capsys):
    (tmp_path / "m.map").write_text("type octile\nheight 1\nwidth 3\nmap\n...\n")
    (tmp_path / "q.scen").write_text("version 1\n0\tm.map\t3\t1\t0\t0\t2\t0\t2\n")
    (tmp_path / "blocked.scen").write_text("version 1\n0\tm.map\t3\t1\t1\t0\t2\t0\t1\n")
    (tmp_path / "b.map").write_text("type octile\nheight 1\nwidth 3\nmap\n.@.\n")
    a_file = tmp_path / "afile"
    a_file.write_text("x")
    cases = [
        (["scen", tmp_path / "m.map", tmp_path / "q.scen", "--limit", "0"], "--limit: must be"),
        (["scen", tmp_path / "m.map", tmp_path / "q.scen", "--tolerance", "nan"],
         "--tolerance: must be a finite number >= 0"),
        (["scen", tmp_path / "b.map", tmp_path / "blocked.scen"],
         f"{tmp_path / 'blocked.scen'}: start: "),
        (["reproduce", "--quick", "--seed", "-1", "--out", tmp_path / "rep"], "--seed: must be"),
        (["generate", "--kind", "warehouse", "--count", "1", "--out", a_file],
         f"{a_file}: exists and is not a folder"),
        (["generate", "--kind", "warehouse", "--count", "1", "--out", a_file / "sub"],
         f"{a_file / 'sub'}"),
        (["simulate", tmp_path / "s.json", "--planner", "nope"],
         "available: astar-apf, improved, rrt-dwa, traditional"),
        (["scen", tmp_path / "m.map", tmp_path / "q.scen", "--workers", "0"],
         "--workers: must be >= 1, got 0"),
        (["plan"], "jaxnav: error: plan: the following arguments are required: map"),
    ]
    for argv, needle in cases:
        assert main([str(x) for x in argv]) == 2, argv
        _one_line_error(capsys, needle)
    assert not (tmp_path / "rep").exists()  # a refused reproduce makes no folder


def test_scenario_and_params_numbers_beyond_float32_reach_are_refused(tmp_path, capsys):
    from jaxnav.sim.examples import room_scenarios
    from jaxnav.sim.scenario import save_scenario
    f = save_scenario(room_scenarios(1, 0, time_limit=2.0)[0][0], tmp_path / "s.json")
    d = json.loads(f.read_text())
    d["time_limit"] = 1e9
    (tmp_path / "long.json").write_text(json.dumps(d))
    assert main(["simulate", str(tmp_path / "long.json")]) == 2
    _one_line_error(capsys, "time_limit: must be at most 1e+06 in magnitude")
    (tmp_path / "p.toml").write_text("alpha = 1e300\n")
    assert main(["simulate", str(f), "--params", str(tmp_path / "p.toml")]) == 2
    _one_line_error(capsys, "alpha: must be at most 1e+06")


def test_ctrl_c_exits_130_with_one_line(tmp_path):
    import signal
    import time

    from jaxnav.sim.examples import room_scenarios
    from jaxnav.sim.scenario import save_scenario
    f = save_scenario(room_scenarios(1, 0, time_limit=30.0)[0][0], tmp_path / "s.json")
    p = subprocess.Popen([sys.executable, "-m", "jaxnav.cli", "simulate", str(f)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         env={**__import__("os").environ, "JAXNAV_CACHE_DIR": "off"})
    time.sleep(4.0)  # inside imports, planning or the compile
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130, err
    assert err.strip().splitlines()[-1] == "jaxnav: interrupted", err


@pytest.mark.parametrize("argv,needle", [
    (["generate", "--kind", "barn", "--scenarios", "--count", "1"], "--scenarios: only for"),
    (["generate", "--kind", "warehouse", "--scenarios", "--format", "npy", "--count", "1"],
     "--format: scenario files are JSON"),
    (["generate", "--kind", "warehouse", "--size", "10", "10", "--count", "1"],
     "--size: only for --kind uniform"),
    (["generate", "--kind", "warehouse", "--density", "0.1", "--count", "1"],
     "--density: only for --kind uniform"),
    (["generate", "--kind", "uniform", "--size-m", "10", "10", "--count", "1"],
     "--size-m: only for --kind warehouse"),
    (["reproduce", "--quick", "--count", "5"], "--count: only with --navigation"),
])
def test_options_that_would_be_ignored_are_refused(tmp_path, capsys, argv, needle):
    assert main([*argv, "--out", str(tmp_path / "o")]) == 2
    _one_line_error(capsys, needle)
    assert not (tmp_path / "o").exists()


def test_plan_compare_refuses_a_planner(tmp_path, capsys):
    (tmp_path / "m.map").write_text("type octile\nheight 1\nwidth 3\nmap\n...\n")
    assert main(["plan", str(tmp_path / "m.map"), "--start", "0,0", "--goal", "2,0",
                 "--compare", "--planner", "optimal"]) == 2
    _one_line_error(capsys, "--planner: --compare runs traditional and improved")
    assert main(["plan", str(tmp_path / "m.map"), "--start", "0,0", "--goal", "2,0"]) == 0
    assert capsys.readouterr().out.startswith("improved")


def test_folders_given_as_files_are_named_as_folders(tmp_path, capsys):
    from jaxnav.sim.examples import room_scenarios
    from jaxnav.sim.scenario import save_scenario
    f = save_scenario(room_scenarios(1, 0, time_limit=2.0)[0][0], tmp_path / "s.json")
    (tmp_path / "d").mkdir()
    assert main(["simulate", str(f), "--params", str(tmp_path / "d")]) == 2
    _one_line_error(capsys, "is a folder, expected a parameter file")
    assert main(["simulate", str(tmp_path / "d")]) == 2
    _one_line_error(capsys, "is a folder, expected a scenario file")
    d = json.loads(f.read_text())
    d["map"] = {"rows": ["", ""], "resolution": 0.25}
    (tmp_path / "e.json").write_text(json.dumps(d))
    assert main(["simulate", str(tmp_path / "e.json")]) == 2
    _one_line_error(capsys, "row 0 is empty")


def test_verify_an_empty_results_file_is_bad_input(tmp_path, capsys):
    from jaxnav.sim.examples import room_scenarios
    from jaxnav.sim.scenario import save_scenario
    f = save_scenario(room_scenarios(1, 0, time_limit=2.0)[0][0], tmp_path / "s.json")
    (tmp_path / "r.jsonl").write_text("")
    assert main(["verify", str(tmp_path / "r.jsonl"), str(f)]) == 2
    _one_line_error(capsys, "no episode results in the file")
