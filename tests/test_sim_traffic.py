"""Traffic scenarios: route agents on warehouse maps, timed, out of sight, solvable."""

import collections
import inspect
import json
import math

import numpy as np
import pytest

from jaxnav.dwa.types import DWAConfig, DWAParams
from jaxnav.errors import ConfigError
from jaxnav.grid import Grid
from jaxnav.sim import load_scenario, scenario_to_dict
from jaxnav.sim.generator import generate_scenarios, write_scenarios
from jaxnav.sim.scenario import ObstacleSpec, Scenario, route_overlap
from jaxnav.sim.traffic import (
    A_MAX,
    DT,
    ENCOUNTERS,
    GOAL_TOLERANCE,
    OMEGA_MAX,
    V_MAX,
    route_witness,
    solvable,
    traffic_scenarios,
)

N = 30
SEED = 5


@pytest.fixture(scope="module")
def generated():
    return traffic_scenarios(N, SEED, with_labels=True)


def _agents(generated):
    scenarios, labels = generated
    for s, lab in zip(scenarios, labels):
        for o, (kind, encounter) in zip(s.obstacles, lab.agents, strict=True):
            yield s, lab, o, kind, encounter


# --------------------------------------------------------------- a reference the test owns
def _progress(t, u, a=0.2):
    """Arc length (m) the nominal robot covers by time t: from rest at a, then u."""
    ramp = u / a
    return 0.5 * a * t * t if t <= ramp else 0.5 * u * ramp + u * (t - ramp)


def _along(route, s):
    seg = np.hypot(*np.diff(route, axis=0).T)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    return np.array([np.interp(s, cum, route[:, 0]), np.interp(s, cum, route[:, 1])])


def _in_sight(grid, a, b, step=0.01):
    """Sampled line of sight: no sample of the segment in a blocked cell or off the map."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    n = int(math.hypot(*(b - a)) / step) + 2
    pts = a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)
    cells = np.floor(pts / grid.resolution).astype(int)
    h, w = grid.shape
    inside = (cells >= 0).all(axis=1) & (cells[:, 0] < w) & (cells[:, 1] < h)
    return bool(inside.all() and (~grid.occupancy[cells[:, 1], cells[:, 0]]).all())


def _polyline_distance(p, pts):
    pts = np.asarray(pts, float)
    a, b = pts[:-1], pts[1:]
    ab = b - a
    t = np.clip(np.sum((p - a) * ab, axis=1) / np.maximum(np.sum(ab * ab, axis=1), 1e-12),
                0, 1)
    return float(np.hypot(*(a + t[:, None] * ab - p).T).min())


# --------------------------------------------------------------------------- generated files
def test_files_load_and_pass_the_route_check(generated, tmp_path):
    scenarios, _ = generated
    paths = write_scenarios(scenarios, tmp_path)
    assert [p.name for p in paths] == [f"traffic-s{SEED}-{i:05d}.json" for i in range(N)]
    for s, p in zip(scenarios, paths):
        loaded = load_scenario(p)  # runs every file check, the route-overlap one included
        assert scenario_to_dict(loaded) == scenario_to_dict(s)
        assert json.loads(p.read_text())["name"] == s.name
        for o in loaded.obstacles:
            assert o.kind == "route" and route_overlap(s.grid, o.waypoints, o.radius) is None
            gaps = np.hypot(*np.diff(np.asarray(o.waypoints), axis=0).T)
            assert len(o.waypoints) >= 2 and gaps.min() >= 0.5 - 1e-9, o.waypoints


def test_reproducible_and_independent_of_count(generated):
    scenarios, _ = generated
    again = traffic_scenarios(3, SEED)
    assert [scenario_to_dict(s) for s in again] == [scenario_to_dict(s) for s in scenarios[:3]]
    assert [scenario_to_dict(s) for s in generate_scenarios("traffic", 2, SEED)] == [
        scenario_to_dict(s) for s in scenarios[:2]]
    other = traffic_scenarios(1, SEED + 1)
    assert scenario_to_dict(other[0]) != scenario_to_dict(scenarios[0])


def test_same_task_as_the_warehouse_family(generated):
    scenarios, labels = generated
    ware = generate_scenarios("warehouse", 2, SEED, n_obstacles=(0, 0))
    for t, w, lab in zip(scenarios, ware, labels):
        assert np.array_equal(t.grid.occupancy, w.grid.occupancy)
        assert t.start == w.start and t.goal == w.goal
        route = lab.route
        length = float(np.hypot(*np.diff(route, axis=0).T).sum())
        assert t.time_limit == math.ceil(20.0 + 2.5 * length / 0.6)
        assert lab.arrival <= t.time_limit


def test_counts_speeds_radii_within_the_ranges(generated):
    scenarios, _ = generated
    assert all(1 <= len(s.obstacles) <= 8 for s in scenarios)
    ranges = {"person": ((0.25, 0.3), (0.3, 1.2)), "vehicle": ((0.5, 0.7), (0.5, 1.5))}
    for _, _, o, kind, encounter in _agents(generated):
        (r_lo, r_hi), (v_lo, v_hi) = ranges[kind]
        assert r_lo - 1e-3 <= o.radius <= r_hi + 1e-3
        assert v_lo - 1e-3 <= o.speed <= v_hi + 1e-3
        assert encounter in ENCOUNTERS
        if o.reactive:
            assert 0.5 - 1e-3 <= o.yield_gap <= 1.5 + 1e-3
    kinds = collections.Counter(k for *_, k, _ in _agents(generated))
    assert kinds["person"] > kinds["vehicle"] > 0


def test_options_change_the_draws():
    scenarios, labels = traffic_scenarios(
        4, 2, n_agents=(2, 3), person_share=1.0, person_speed=(0.5, 0.6), person_reactive=0.0,
        encounters=["crossing", "passing"], size_m=(16.0, 16.0), goal_tolerance=0.4,
        with_labels=True)
    for s, lab in zip(scenarios, labels):
        assert s.grid.size_m == (16.0, 16.0) and s.goal_tolerance == 0.4
        assert 2 <= len(s.obstacles) <= 3
        assert {e for _, e in lab.agents} <= {"crossing", "passing"}
        for o, (kind, _) in zip(s.obstacles, lab.agents):
            assert kind == "person" and not o.reactive and 0.5 <= o.speed <= 0.6


def test_agent_gap_keeps_agents_apart():
    scenarios = traffic_scenarios(3, 4, agent_gap=0.1, n_agents=(3, 4))
    for s in scenarios:
        times = np.arange(0.0, s.time_limit, 0.1)
        tracks = []
        for o in s.obstacles:
            wp = np.asarray(o.waypoints)
            cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(wp, axis=0).T))])
            arc = o.speed * (times - o.appear_at)
            on = (times >= o.appear_at) & ((o.at_end == "stay") | (arc < cum[-1]))
            xy = np.stack([np.interp(arc, cum, wp[:, 0]), np.interp(arc, cum, wp[:, 1])], 1)
            tracks.append((xy, on, o.radius))
        for i, (a, a_on, ra) in enumerate(tracks):
            for b, b_on, rb in tracks[:i]:
                both = a_on & b_on
                if both.any():
                    assert np.hypot(*(a[both] - b[both]).T).min() >= ra + rb + 0.1 - 1e-6


def test_appearances_are_out_of_sight(generated):
    late = 0
    for s, lab, o, _, _ in _agents(generated):
        first = np.asarray(o.waypoints[0])
        if o.appear_at > 0:
            late += 1
            robot = _along(lab.route, _progress(o.appear_at, lab.nominal_speed))
            assert not _in_sight(s.grid, robot, first), (s.name, o)
        else:  # on the floor from the start: out of sight of it, or far, and never on it
            d = math.dist(first, s.start[:2])
            assert d >= o.radius + 0.3 + 0.3 - 1e-9, (s.name, o)
            assert d >= 6.0 or not _in_sight(s.grid, s.start[:2], first), (s.name, o)
    assert late > 0


def test_every_encounter_occurs_and_meets_the_route(generated):
    seen = collections.Counter()
    for s, lab, o, _, encounter in _agents(generated):
        seen[encounter] += 1
        closest = min(_polyline_distance(p, lab.route) for p in _samples(o.waypoints))
        reach = o.radius + 0.3
        if encounter == "crossing":
            assert closest < 0.05, (s.name, o)  # its path crosses the robot's
        elif encounter in ("head_on", "overtaking"):  # beside the robot's corridor, close
            assert reach + 0.03 <= closest <= reach + 1.0, (s.name, o, closest)
        else:  # near it, never in it
            assert reach + 0.18 <= closest <= reach + 1.5, (s.name, o, closest)
        if o.at_end == "stay":
            assert _polyline_distance(np.asarray(o.waypoints[-1]), lab.route) >= reach + 0.5
    assert set(seen) == set(ENCOUNTERS), seen


def test_agents_are_at_the_meeting_when_the_robot_is(generated):
    scenarios, labels = generated
    for s, lab in zip(scenarios, labels):
        for o, (_, encounter), (t, x, y) in zip(s.obstacles, lab.agents, lab.meetings):
            meet = np.array([x, y])
            # the nominal robot is there then...
            robot = _along(lab.route, _progress(t, lab.nominal_speed))
            assert math.dist(robot, meet) < 0.15, (s.name, robot, meet)
            # ...and so is the agent (as if it never held): on it, or beside it
            beside = 0.0 if encounter == "crossing" else o.radius + 0.3 + 1.5
            lag = 0.5 * o.speed + 0.06  # an agent on the floor from t = 0 may be 0.5 s late
            assert math.dist(o.position_at(t), meet) <= beside + lag, (s.name, o, t, meet)


def _samples(wps, step=0.05):
    wps = np.asarray(wps, float)
    out = [wps[:1]]
    for a, b in zip(wps[:-1], wps[1:]):
        n = max(2, int(math.hypot(*(b - a)) / step) + 1)
        out.append(a + np.linspace(0.0, 1.0, n)[:, None] * (b - a))
    return np.vstack(out)


def test_generated_scenarios_pass_the_solvability_check(generated):
    scenarios, labels = generated
    for s, lab in list(zip(scenarios, labels))[:6]:
        assert solvable(s, lab.route)
        assert solvable(s)  # the route planned again is the same
        for o in s.obstacles:  # non-reactive agents never sweep the start disc
            if not o.reactive:
                assert _polyline_distance(np.asarray(s.start[:2]), o.waypoints) >= (
                    o.radius + 0.3 + 0.3)


# ---------------------------------------------------------------------- the solvability check
def _corridor(width=24, height=7):
    rows = ["@" * width] + ["@" + "." * (width - 2) + "@"] * (height - 2) + ["@" * width]
    return Grid.from_rows(rows, 1.0)


def _scenario(*obstacles, start=(2.5, 3.5), goal=(21.5, 3.5), limit=80.0):
    return Scenario(grid=_corridor(), start=(*start, 0.0), goal=goal, obstacles=obstacles,
                    time_limit=limit)


def _agent(waypoints, speed, radius=0.5, **kw):
    return ObstacleSpec(kind="route", position=waypoints[0], waypoints=tuple(waypoints),
                        speed=speed, radius=radius, **kw)


ROUTE = np.array([[2.5, 3.5], [21.5, 3.5]])


def test_check_rejects_a_forklift_sweeping_the_start_disc():
    forklift = _agent([(3.0, 5.4), (3.0, 1.6)], 0.5, appear_at=5.0, at_end="vanish")
    scn = _scenario(forklift)
    assert route_witness(scn, ROUTE) is not None  # the robot is long gone by then...
    assert not solvable(scn, ROUTE)  # ...but the start disc is swept: rejected
    assert solvable(_scenario(), ROUTE)


def test_check_rejects_a_blocked_route_and_waits_for_a_crossing():
    free = route_witness(_scenario(), ROUTE)
    assert free is not None and free < 80
    blocker = _agent([(20.0, 3.5), (10.0, 3.5)], 1.0)  # stays on the route for good
    assert route_witness(_scenario(blocker), ROUTE) is None
    assert not solvable(_scenario(blocker), ROUTE)
    # A slow forklift crossing where the robot would be at full speed: the robot waits.
    t_cross = 14.0
    crossing = _agent([(12.0, 5.4), (12.0, 1.6)], 0.3, appear_at=t_cross - 1.9 / 0.3,
                      at_end="vanish")
    got = route_witness(_scenario(crossing), ROUTE)
    assert got is not None and got > free
    assert solvable(_scenario(crossing), ROUTE)


def test_check_replays_the_yield_rule():
    # A fast agent from behind on the robot's line: it runs the robot down unless it yields.
    behind = dict(waypoints=[(2.2, 3.5), (22.2, 3.5)], speed=1.5, radius=0.3,
                  at_end="vanish")
    start = (4.0, 3.5)
    route = np.array([start, [21.5, 3.5]])
    rude = _scenario(_agent(**behind), start=start)
    polite = _scenario(_agent(**behind, reactive=True, yield_gap=1.0), start=start)
    assert route_witness(rude, route) is None
    assert route_witness(polite, route) is not None


def test_constants_follow_the_simulator_defaults():
    c = DWAConfig()
    assert (DT, V_MAX, A_MAX, OMEGA_MAX) == (c.dt, c.v_max, c.a_max, c.omega_max)
    assert GOAL_TOLERANCE == pytest.approx(float(DWAParams.default().goal_tolerance))


# ------------------------------------------------------------------------------- bad options
@pytest.mark.parametrize("option,value", [
    ("n_agents", (3, 1)), ("n_agents", "many"), ("person_share", 1.5),
    ("person_speed", (0.8, 0.2)), ("vehicle_radius", (0.0, 0.5)), ("yield_gap", (-1.0, 1.0)),
    ("encounters", ["sideways"]), ("encounters", []), ("nominal_speed", (0.4, 1.2)),
    ("lead_s", (5.0, 1.0)), ("stay_share", -0.1), ("redraws", 0), ("solve_margin", -1.0),
    ("omega_max", 0.0), ("bogus", 1), ("aisle_width_m", -2.0),
])
def test_bad_options_name_the_option(option, value):
    with pytest.raises(ConfigError) as e:
        traffic_scenarios(1, 0, **{option: value})
    assert e.value.field == option, str(e.value)


# --------------------------------------------------------------------- command line, sweeps
def test_cli_generates_traffic(tmp_path, capsys):
    from jaxnav.cli import main
    out = tmp_path / "t"
    assert main(["generate", "--kind", "traffic", "--count", "3", "--seed", "1", "--out",
                 str(out)]) == 0
    files = sorted(out.glob("*.json"))
    assert [f.name for f in files] == [f"traffic-s1-{i:05d}.json" for i in range(3)]
    for f in files:
        assert load_scenario(f).obstacles
    capsys.readouterr()
    assert main(["generate", "--kind", "traffic", "--count", "3", "--seed", "1", "--out",
                 str(tmp_path / "bad"), "--option", "n_agents=foo"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "n_agents" in err and "Traceback" not in err
    assert not (tmp_path / "bad").exists()
    assert main(["generate", "--kind", "traffic", "--count", "1", "--out", str(tmp_path / "x"),
                 "--option", "encounters=[\"sideways\"]"]) == 2
    assert "--option encounters[0]" in capsys.readouterr().err


def test_sweep_config_takes_traffic_options():
    from jaxnav import maps
    from jaxnav.sweep.config import generator_options, parse_sweep_config
    cfg = {"scenarios": {"generator": "traffic", "count": 4, "seed": 0, "options": {
               "n_agents": [2, 4], "person_share": 0.5, "yield_gap": [0.0, 1.0],
               "encounters": ["crossing", "head_on"], "size_m": [16, 16]}},
           "planner": {"name": "improved"},
           "search": {"method": "grid", "space": {"alpha": [0.05]}},
           "objective": {"success": 1.0}}
    spec = parse_sweep_config(cfg).scenarios
    assert spec.generator == "traffic" and dict(spec.options)["n_agents"] == [2, 4]
    for name, value, field in (("n_agents", [3, 1], "n_agents"),
                               ("encounters", ["x"], "encounters[0]"),
                               ("yield_gap", [-1, 1], "yield_gap[0]"),
                               ("speed", [0.2, 0.4], "speed")):  # the moving-obstacle kind's
        bad = {**cfg, "scenarios": {**cfg["scenarios"], "options": {name: value}}}
        with pytest.raises(ConfigError) as e:
            parse_sweep_config(bad)
        assert e.value.field == f"scenarios.options.{field}", str(e.value)
    own = set(inspect.signature(traffic_scenarios).parameters)
    names = (own | set(inspect.signature(maps.warehouse).parameters)) - {
        "count", "seed", "map_params"}
    assert set(generator_options("traffic")) == names
    assert generator_options("traffic")["encounters"][1] == ENCOUNTERS


def test_the_line_of_sight_row_window_gives_the_full_scans_episodes(generated):
    """The step scans a window of map rows sized to the sensor range (``sight_rows``); episodes
    on traffic maps (96 rows) are the same as with every row scanned."""
    import jax

    from jaxnav.sim.api import global_plans
    from jaxnav.sim.batching import batch_scenarios, sight_rows
    from jaxnav.sim.driver import simulate_batch_jit

    scenarios = generated[0][:6]
    config = DWAConfig.improved(max_obstacles=8)
    kns = [pl.key_nodes for pl in global_plans(scenarios, "improved")]
    batch = batch_scenarios(scenarios, kns, config)
    h = batch.blocked_right.shape[1]
    rows = sight_rows(scenarios, config, h)
    assert batch.sight_rows.shape == (6, rows) and rows < h
    full = batch._replace(sight_rows=np.tile(np.arange(h, dtype=np.int32), (6, 1)))
    p = DWAParams.default()
    a = simulate_batch_jit(p, config, jax.tree.map(np.asarray, batch), 400)
    b = simulate_batch_jit(p, config, full, 400)
    for name, x, y in zip(a._fields, a, b):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y), err_msg=name)
