"""The ``jaxnav`` command line: thin over the library.

Exit status: 0 success, 2 bad input (one line on stderr naming the file, field and problem; no
traceback), 1 internal error. Set ``JAXNAV_DEBUG=1`` to see tracebacks of internal errors.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from jaxnav.errors import ConfigError, JaxnavError
from jaxnav.outputs import GIF_SUFFIXES, check_output_file, jsonable


class UsageError(JaxnavError):
    """Bad command-line usage (argparse's own complaints included)."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2, no usage dump
        where = self.prog.removeprefix("jaxnav").strip()  # the sub-command (main adds "jaxnav")
        raise UsageError(f"{where + ': ' if where else ''}{message} (see --help)")


def _cell(text: str, field: str) -> tuple[int, int]:
    try:
        x, y = (int(p) for p in text.split(","))
    except ValueError:
        raise UsageError(f"expected two integers X,Y, got {text!r}", field=field) from None
    return x, y


def _print_json(obj) -> None:
    print(json.dumps(jsonable(obj), separators=(",", ":")))


# ---------------------------------------------------------------------------------- plan
def _astar_config(name: str, safety_distance: float | None):
    from jaxnav.astar import AStarConfig
    if name == "traditional":
        return AStarConfig.traditional()
    if name == "optimal":
        return AStarConfig.optimal()
    if safety_distance is None:
        return AStarConfig.improved()
    return AStarConfig.improved(safety_distance=safety_distance)


def plan_summary(res) -> dict:
    """The JSON view of a PlanResult (its public fields)."""
    return {
        "found": bool(res.found),
        "length": res.length, "raw_length": res.raw_length, "expanded": res.expanded,
        "expanded_cells": res.expanded_cells,  # the paper's search space (expanded: states)
        "turns": res.turns, "turn_angle_deg": res.turn_angle_deg,
        "min_clearance": res.min_clearance, "plan_time_s": res.plan_time_s,
        "cells": res.cells, "key_nodes": res.key_nodes,
    }


def cmd_plan(args) -> int:
    check_output_file(args.plot, "--plot")
    from jaxnav.astar import plan
    from jaxnav.maps import load_map
    grid = load_map(args.map, resolution=args.resolution)
    start, goal = _cell(args.start, "--start"), _cell(args.goal, "--goal")
    if args.compare and args.planner is not None:
        raise UsageError("--compare runs traditional and improved; leave --planner out",
                         field="--planner")
    planners = ["traditional", "improved"] if args.compare else [args.planner or "improved"]
    try:
        results = {name: plan(grid, start, goal, _astar_config(name, args.safety_distance),
                              record_expanded=args.plot is not None)
                   for name in planners}
    except JaxnavError as e:  # a start or goal the map does not allow: name the option and map
        if e.file is not None or e.field not in ("start", "goal"):
            raise
        raise JaxnavError(e.problem, file=args.map, field=f"--{e.field}") from None
    for name, res in results.items():
        if args.json:
            _print_json({"planner": name, "map": str(args.map), "start": start, "goal": goal,
                         **plan_summary(res)})
        elif res.found:
            print(f"{name:12s} length {res.length:8.3f} m  turns {res.turns:3d}  "
                  f"turn angle {res.turn_angle_deg:7.1f} deg  expanded {res.expanded:7d}  "
                  f"clearance {res.min_clearance:6.3f} m  time {1e3 * res.plan_time_s:7.2f} ms  "
                  f"key nodes {len(res.key_nodes)}")
        else:
            print(f"{name:12s} no path from {start} to {goal} (expanded {res.expanded})")
    if args.plot:
        from jaxnav.viz.paths import plot_plans
        plot_plans(grid, results, args.plot, start=start, goal=goal)
        print(f"plot written to {args.plot}", file=sys.stderr)
    return 0


# ---------------------------------------------------------------------------------- scen
def cmd_scen(args) -> int:
    import numpy as np

    from jaxnav.astar import plan_many
    from jaxnav.maps import load_map, load_scen
    if args.limit is not None and args.limit < 1:
        raise ConfigError(f"must be >= 1, got {args.limit}", field="--limit")
    if not (np.isfinite(args.tolerance) and args.tolerance >= 0):
        raise ConfigError(f"must be a finite number >= 0, got {args.tolerance}",
                          field="--tolerance")
    if args.workers is not None and args.workers < 1:
        raise ConfigError(f"must be >= 1, got {args.workers}", field="--workers")
    grid = load_map(args.map)
    tasks = load_scen(args.scen)
    if args.limit is not None:
        tasks = tasks[: args.limit]
    for t in tasks:
        if (t.width, t.height) != (grid.width, grid.height):
            raise JaxnavError(f"scenario is for a {t.width}x{t.height} map, {args.map} is "
                              f"{grid.width}x{grid.height}", file=args.scen, field="width/height")
    config = _astar_config(args.planner, None)
    try:
        results = plan_many(grid, [t.start for t in tasks], [t.goal for t in tasks], config,
                            workers=args.workers)
    except JaxnavError as e:  # a query the map does not allow: name the .scen file and map
        if e.file is not None:
            raise
        raise JaxnavError(f"{e.problem} on {args.map} (queries count from 0, one per line "
                          "after the version line)", file=args.scen, field=e.field) from None
    errors = []
    for t, r in zip(tasks, results):
        # MovingAI lengths are in cells; ours are metres at the map's resolution.
        ours = r.length / grid.resolution if r.found else float("inf")
        err = abs(ours - t.optimal_length)
        errors.append(err)
        if args.json:
            _print_json({"bucket": t.bucket, "start": t.start, "goal": t.goal,
                         "optimal_length": t.optimal_length, "length": ours,
                         "abs_error": err, "expanded": r.expanded})
    errors = np.asarray(errors, dtype=float)
    matched = int(np.sum(errors <= args.tolerance))
    summary = {"matched": matched, "total": len(tasks),
               "max_abs_error": float(errors.max()) if len(errors) else 0.0}
    if args.json:
        _print_json(summary)
    else:
        print(f"{matched}/{len(tasks)} lengths match optimal_length within {args.tolerance:g} "
              f"(max abs error {summary['max_abs_error']:.3g}) with planner {args.planner}")
    return 0


# ---------------------------------------------------------------------------------- generate
def _refuse_overwrite(out: Path, names: list[str], force: bool) -> None:
    """Refuse to overwrite files an earlier run wrote (a folder of mixed runs), unless
    ``--force``."""
    there = [n for n in names if (out / n).exists()]
    if there and not force:
        more = f" and {len(there) - 1} more" if len(there) > 1 else ""
        raise ConfigError(f"already holds {there[0]}{more}: choose another --out, remove them, "
                          "or pass --force to overwrite", file=str(out))


def cmd_generate(args) -> int:
    from jaxnav.maps import generate, save_map
    if args.count < 1:
        raise UsageError(f"must be >= 1, got {args.count}", field="--count")
    only = {"--size": ("uniform",), "--density": ("uniform",),
            "--size-m": ("warehouse", "traffic"), "--resolution": ("warehouse", "uniform",
                                                                   "traffic"),
            "--scenarios": ("warehouse", "uniform", "traffic")}
    given = {"--size": args.size, "--density": args.density, "--size-m": args.size_m,
             "--resolution": args.resolution, "--scenarios": args.scenarios or None}
    for option, kinds in only.items():
        if given[option] is not None and args.kind not in kinds:
            raise UsageError(f"only for --kind {' or '.join(kinds)}, not {args.kind}",
                             field=option)
    if args.kind == "traffic":  # traffic is a scenario family: it writes scenario files
        args.scenarios = True
    if args.scenarios and args.format is not None:
        raise UsageError("scenario files are JSON (jaxnav-scenario/1); --format is for maps",
                         field="--format")
    args.format = args.format or "map"
    params = {}  # what the flags give; --option may not give it again
    if args.kind != "barn":
        if args.resolution is not None:
            params["resolution"] = args.resolution
        if args.kind == "uniform":
            if args.size is not None:
                params.update(width=args.size[0], height=args.size[1])
            if args.density is not None:
                params["density"] = args.density
        elif args.size_m is not None:
            params["size_m"] = tuple(args.size_m)
    params.update(_parse_generator_options(args.option, args.kind, args.scenarios, params))
    if args.kind == "uniform":  # the command's defaults (not the generator's)
        params = {"width": 50, "height": 50, "density": 0.25, **params}
    out = Path(args.out)
    # Generated in memory first: a refused option leaves no folder behind.
    if args.scenarios and args.kind in ("warehouse", "uniform", "traffic"):
        from jaxnav.sim.generator import (
            generate_scenarios,
            scenario_file_names,
            write_scenarios,
        )
        scenarios = generate_scenarios(args.kind, args.count, args.seed, **params)
        _refuse_overwrite(out, scenario_file_names(scenarios), args.force)
        paths = write_scenarios(scenarios, out)
        print(f"wrote {len(paths)} scenarios to {out}/", file=sys.stderr)
        return 0
    grids = generate(args.kind, args.count, args.seed, **params)
    names = [f"{args.kind}_{args.seed}_{i:05d}.{args.format}" for i in range(len(grids))]
    _refuse_overwrite(out, names + [n.rsplit(".", 1)[0] + ".pgm" for n in names
                                    if args.format == "yaml"], args.force)
    out.mkdir(parents=True, exist_ok=True)
    for g, name in zip(grids, names):
        save_map(g, out / name)
    print(f"wrote {len(grids)} {args.kind} maps to {out}/", file=sys.stderr)
    cell = {g.resolution for g in grids}
    if args.format in ("map", "npy") and cell != {1.0}:
        # .map and .npy store no cell size: loaded as they are, the cells are 1 m
        res = ", ".join(f"{r:g}" for r in sorted(cell))
        print(f"note: .{args.format} files store no cell size; these cells are {res} m: load "
              f"them with resolution={res} (jaxnav.load_map), or write --format yaml, which "
              "keeps it", file=sys.stderr)
    return 0


# ---------------------------------------------------------------------------------- bench
def cmd_bench(args) -> int:
    if args.what == "astar":
        from jaxnav.bench.astar import format_astar_table, run_astar_bench
        result, table = run_astar_bench(quick=args.quick), format_astar_table
    elif args.what == "dwa":
        from jaxnav.bench.dwa import format_dwa_table, run_dwa_bench
        result, table = run_dwa_bench(quick=args.quick), format_dwa_table
    elif args.what == "step":
        from jaxnav.bench.step import format_step_table, run_step_bench
        result, table = run_step_bench(quick=args.quick), format_step_table
    else:
        from jaxnav.bench.sweep import FAMILIES, format_sweep_table, run_sweep_bench
        for name, v in (("--episodes", args.episodes), ("--chunk", args.chunk),
                        ("--devices", args.devices), ("--lanes", args.lanes)):
            if v is not None and v < 1:
                raise ConfigError(f"must be a positive integer, got {v}", field=name)
        families = FAMILIES if args.family is None else (args.family,)
        for family in families:  # one JSON object (or table) per scenario family
            result = run_sweep_bench(quick=args.quick, family=family, episodes=args.episodes,
                                     chunk_episodes=args.chunk, devices=args.devices,
                                     lanes=args.lanes)
            if args.json:
                _print_json(result)
            else:
                print(format_sweep_table(result))
        return 0
    if args.json:
        _print_json(result)
    else:
        print(table(result))
    return 0


# ---------------------------------------------------------------------------------- simulate
def _numbered(path: Path, i: int, n: int) -> Path:
    return path if n == 1 else path.with_name(f"{path.stem}_{i:03d}{path.suffix}")


def cmd_simulate(args) -> int:
    from jaxnav.sim import get_pipeline, load_scenario, simulate
    get_pipeline(args.planner)  # fail on an unknown planner before reading any file
    params = None
    if args.params is not None:
        from jaxnav.params import load_params_file
        params = load_params_file(args.params)
    config = _dwa_options(args.planner, args.dwa)
    check_output_file(args.plot, "--plot")
    check_output_file(args.gif, "--gif", GIF_SUFFIXES)
    scenarios = [load_scenario(p) for p in args.scenarios]  # validate all before any work
    keep = args.json or args.plot is not None or args.gif is not None
    results = simulate(scenarios, planner=args.planner, params=params, keep_trajectory=keep,
                       config=config)
    for r in results:
        if args.json:
            _print_json(r)
        else:
            clearance = r["min_clearance"]
            print(f"{r['scenario']}: {r['reason']:8s} travel {r['travel_time']:6.1f} s  "
                  f"path {r['path_length']:6.1f} m  min clearance "
                  f"{'n/a' if clearance is None else f'{clearance:.3f} m'}  steps {r['steps']}")
    n = len(results)
    if args.plot is not None or args.gif is not None:
        from jaxnav.viz.episode import animate_episode, plot_episode
        for i, (r, s) in enumerate(zip(results, scenarios)):
            if args.plot is not None:
                plot_episode(r, s, _numbered(args.plot, i, n))
            if args.gif is not None:
                animate_episode(r, s, _numbered(args.gif, i, n))
        kinds = [p for p in (args.plot, args.gif) if p is not None]
        if n == 1:
            shown = ", ".join(map(str, kinds))
        else:
            shown = ", ".join(f"{_numbered(p, 0, n)} ... {_numbered(p, n - 1, n)}"
                              for p in kinds) + f" ({n} per kind)"
        print(f"figures written: {shown}", file=sys.stderr)
    return 0


#: The flag of ``jaxnav generate`` that sets each generator keyword.
_GENERATE_FLAGS = {"size_m": "--size-m", "resolution": "--resolution", "width": "--size",
                   "height": "--size", "density": "--density"}


def _parse_generator_options(items, kind: str, scenarios: bool, given: dict) -> dict:
    """``--option KEY=VALUE`` items (VALUE a TOML value: ``2.5``, ``[0.2, 0.6]``, ``true``,
    ``"vertical"``) as keyword arguments of the ``kind`` generator, checked as a sweep's
    ``[scenarios.options]``; scenario options only with ``scenarios``, none that a flag
    already ``given``."""
    import tomllib

    from jaxnav.sweep.config import GENERATE_OPTIONS, check_generator_options
    out = {}
    for item in items:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise UsageError(f"expected KEY=VALUE, got {item!r}", field="--option")
        if kind == "barn":
            raise UsageError("the barn worlds take no generator options", field="--option")
        try:
            out[key] = tomllib.loads(f"value = {text}")["value"]
        except tomllib.TOMLDecodeError:
            raise UsageError(f"{text!r} is not a TOML value (a number, [low, high], true, "
                             "\"text\")", field=f"--option {key}") from None
        if key in given:
            raise UsageError(f"given twice: use {_GENERATE_FLAGS[key]} or --option, not both",
                             field=f"--option {key}")
        if key in GENERATE_OPTIONS and not scenarios:
            raise UsageError("a scenario option: only with --scenarios",
                             field=f"--option {key}")
    check_generator_options(kind, out, field="--option")
    return out


def _dwa_options(planner: str, items) -> object:
    """``--dwa KEY=VALUE`` options as the pipeline's DWAConfig with them applied (None: none)."""
    if not items:
        return None
    from jaxnav.errors import ConfigError
    from jaxnav.sim.api import dwa_config_for
    overrides = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key:
            raise ConfigError(f"expected KEY=VALUE, got {item!r}", field="--dwa")
        low = text.strip().lower()
        if low in ("true", "false"):
            value = low == "true"
        else:
            try:
                value = int(text)
            except ValueError:
                try:
                    value = float(text)
                except ValueError:
                    value = text.strip()
        overrides[key.strip()] = value
    try:
        return dwa_config_for(planner, overrides)
    except ConfigError as e:
        raise ConfigError(e.problem, field=f"--dwa {e.field}" if e.field else "--dwa") from None


# ---------------------------------------------------------------------------------- sweep
def cmd_sweep(args) -> int:
    from jaxnav.sweep import run_sweep
    res = run_sweep(args.config, args.out, resume=args.resume, backend=args.backend,
                    quiet=args.quiet)
    b = res.best
    print(f"jaxnav sweep: {res.episodes} episodes in {res.out_dir}; best point {b['point_id']} "
          f"objective {b['objective']:.4g} -> {res.out_dir}/best.json", file=sys.stderr)
    return 0


def cmd_compare(args) -> int:
    from jaxnav.sweep.compare import run_comparison
    res = run_comparison(args.config, args.out, resume=args.resume, quiet=args.quiet,
                         methods=args.only)
    print(res.markdown)
    print(f"jaxnav compare: table at {res.out_dir / 'comparison.md'} ({res.wall_s:.0f} s)",
          file=sys.stderr)
    return 0


# ----------------------------------------------------------------------------- solvability
def cmd_solvability(args) -> int:
    from jaxnav.reproduce.solvability import solvability_report
    print(solvability_report(args.scenarios, results=args.results, cell=args.cell, csv=args.csv,
                             witness=args.witness))
    return 0


# ---------------------------------------------------------------------------------- verify
def cmd_verify(args) -> int:
    from jaxnav.verify import verify_results
    try:
        report = verify_results(args.results, args.scenarios, substeps=args.substeps)
    except JaxnavError as e:
        if e.field == "substeps":
            raise ConfigError(e.problem, field="--substeps") from None
        raise
    s = report.summary()
    if s["episodes"] == 0:
        raise ConfigError("no episode results in the file (expected JSON lines from "
                          "`jaxnav simulate --json`)", file=args.results)
    if args.json:
        _print_json(s)
    else:
        for p in s["problems"]:
            print(p)
        print(f"{s['ok']} of {s['episodes']} results hold up; {s['successes_verified']} of "
              f"{s['successes']} successes verified")
    return 0 if report.ok else 1


# ---------------------------------------------------------------------------------- reproduce
def cmd_reproduce(args) -> int:
    out = Path(args.out)
    if not args.navigation:
        for option, value in (("--count", args.count), ("--nav-seed", args.nav_seed),
                              ("--option", args.option or None)):
            if value is not None:
                raise UsageError("only with --navigation", field=option)
    for option, value, least in (("--seed", args.seed, 0), ("--nav-seed", args.nav_seed, 0),
                                 ("--count", args.count, 1)):
        if value is not None and value < least:
            raise ConfigError(f"must be >= {least}, got {value}", field=option)
    if args.navigation:
        from jaxnav.reproduce.navigation import run_navigation
        given = {"count": args.count, "seed": args.nav_seed}  # None: run_navigation's default
        options = _parse_generator_options(args.option, "traffic", True, {})
        if "with_labels" in options:
            raise UsageError("the navigation run sets with_labels itself",
                             field="--option with_labels")
        res = run_navigation(out, options=options,
                             **{k: v for k, v in given.items() if v is not None})
        print(res["markdown"])
        print(f"jaxnav reproduce --navigation: table at {out / 'navigation.md'}",
              file=sys.stderr)
        return 0
    from jaxnav.reproduce import run_reproduce
    run_reproduce(out, quick=args.quick, seed=args.seed)
    print(f"jaxnav reproduce: report at {out / 'report.md'}", file=sys.stderr)
    return 0


# ---------------------------------------------------------------------------------- demo
def cmd_demo(args) -> int:
    from jaxnav.demo import run_demo
    run_demo(Path(args.out))
    return 0


# ---------------------------------------------------------------------------------- main
def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="jaxnav", description="Batch AGV navigation planning: improved A* + DWA, "
                "vectorised with JAX for parameter sweeps. Run `jaxnav COMMAND --help`.",
                epilog="Compiled programs are kept in JAX's persistent compilation cache "
                       "(~/.cache/jaxnav/xla, or $JAXNAV_CACHE_DIR; JAXNAV_CACHE_DIR=off turns "
                       "it off), so later runs of the same shapes start faster. "
                       "JAXNAV_DEBUG=1 shows tracebacks of internal errors.")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True

    s = sub.add_parser("plan", help="plan one global path on a map",
                       description="Plan a global path with A* (cells are X,Y = column,row, "
                       "0-based). An unreachable goal is reported as no path (found: false), not an error.")
    s.add_argument("map", type=Path, help="map file: .map (MovingAI), .yaml (ROS) or .npy")
    s.add_argument("--start", required=True, help="start cell X,Y")
    s.add_argument("--goal", required=True, help="goal cell X,Y")
    s.add_argument("--planner", choices=["traditional", "improved", "optimal"],
                   default=None, help="A* variant (default: improved; not with --compare)")
    s.add_argument("--compare", action="store_true",
                   help="run traditional and improved side by side (like the paper's Fig. 5)")
    s.add_argument("--safety-distance", type=float, default=None,
                   help="improved A*: smoothing safety distance D in metres (> resolution/2)")
    s.add_argument("--resolution", type=float, default=None,
                   help="override the map's cell size in metres")
    s.add_argument("--json", action="store_true", help="one JSON object per planner")
    s.add_argument("--plot", type=Path, default=None, help="write a PNG of map and paths")
    s.set_defaults(func=cmd_plan)

    s = sub.add_parser("scen", help="check planned lengths against a MovingAI .scen file",
                       description="Plan every query of a MovingAI .scen file and compare the "
                       "lengths with its optimal_length column.")
    s.add_argument("map", type=Path)
    s.add_argument("scen", type=Path)
    s.add_argument("--planner", choices=["traditional", "improved", "optimal"],
                   default="optimal", help="A* variant (default: optimal, the MovingAI rule)")
    s.add_argument("--limit", type=int, default=None, help="only the first N queries")
    s.add_argument("--workers", type=int, default=None, help="CPU workers (default: all)")
    s.add_argument("--tolerance", type=float, default=1e-6, help="match tolerance (cells)")
    s.add_argument("--json", action="store_true",
                   help="a JSON line per query, then {matched, total, max_abs_error}")
    s.set_defaults(func=cmd_scen)

    s = sub.add_parser("generate", help="generate seeded random maps (and scenarios)",
                       description="Generate reproducible maps: uniform random obstacles (the "
                       "paper's setting), textile-warehouse layouts, or the BARN worlds; or "
                       "scenarios: with --scenarios, moving obstacles on warehouse or uniform "
                       "maps; --kind traffic, people and vehicles walking a warehouse's aisles "
                       "(jaxnav.sim.traffic).")
    s.add_argument("--kind", choices=["warehouse", "uniform", "traffic", "barn"], required=True,
                   help="map kind; traffic: scenario files of warehouse traffic")
    s.add_argument("--count", type=int, required=True)
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--out", type=Path, required=True, help="output folder")
    s.add_argument("--force", action="store_true",
                   help="overwrite files of the same names already in --out (default: refuse)")
    s.add_argument("--format", choices=["map", "npy", "yaml"], default=None,
                   help="map file format (default: MovingAI .map; maps only)")
    s.add_argument("--resolution", type=float, default=None, help="cell size in metres")
    s.add_argument("--size", type=int, nargs=2, default=None, metavar=("W", "H"),
                   help="uniform: map size in cells (default 50 50)")
    s.add_argument("--size-m", type=float, nargs=2, default=None, metavar=("W", "H"),
                   help="warehouse, traffic: map size in metres (default 24 24)")
    s.add_argument("--density", type=float, default=None,
                   help="uniform: obstacle density (default 0.25)")
    s.add_argument("--scenarios", action="store_true",
                   help="write jaxnav-scenario/1 JSON files with moving obstacles")
    s.add_argument("--option", action="append", default=[], metavar="KEY=VALUE",
                   help="a generator option (repeatable; VALUE in TOML), as a sweep's "
                   "[scenarios.options]: e.g. --option appear_clearance=5.0 --option "
                   "'speed=[0.2, 0.6]' --option aisle_width_m=3.0 (jaxnav.sim.generator."
                   "generate_scenarios, jaxnav.sim.traffic.traffic_scenarios, e.g. "
                   "'n_agents=[2, 8]', jaxnav.maps.warehouse / uniform)")
    s.set_defaults(func=cmd_generate)

    s = sub.add_parser("simulate", help="simulate scenario files (global plan + DWA), batched",
                       description="Plan and simulate jaxnav-scenario/1 files, all in one "
                       "batched JAX call. --json prints one episode result per line.")
    s.add_argument("scenarios", type=Path, nargs="+", metavar="SCENARIO",
                   help="jaxnav-scenario/1 JSON files")
    s.add_argument("--planner", default="improved",
                   help="improved (default) | traditional | astar-apf | rrt-dwa")
    s.add_argument("--params", type=Path, default=None,
                   help="DWA parameters: a sweep's best.json or a flat TOML/JSON")
    s.add_argument("--dwa", action="append", default=[], metavar="KEY=VALUE",
                   help="static DWA option over the planner's (repeatable), e.g. "
                   "--dwa rollout=ramp_omega --dwa horizon=40; fields of jaxnav.dwa.DWAConfig")
    s.add_argument("--json", action="store_true", help="one JSON episode result per scenario")
    s.add_argument("--plot", type=Path, default=None,
                   help="PNG of the run (numbered _000, _001... for several scenarios)")
    s.add_argument("--gif", type=Path, default=None, help="animated GIF of the run")
    s.set_defaults(func=cmd_simulate)

    s = sub.add_parser("reproduce", help="the paper's tables and figures, ours beside theirs",
                       description="Run the paper's experiments (Tables 1, 2, 1-2, Figs. 9-10, "
                       "robustness, ablation) on seeded random maps and write report.md, CSVs "
                       "and figures.")
    s.add_argument("--out", type=Path, default=Path("out/reproduce"),
                   help="output folder (default out/reproduce)")
    s.add_argument("--quick", action="store_true", help="few maps per table (minutes)")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--navigation", action="store_true",
                   help="only the four planners on generated traffic scenarios (and the ghost "
                   "stress family), verified")
    s.add_argument("--count", type=int, default=None,
                   help="--navigation: scenarios (default 200)")
    s.add_argument("--nav-seed", type=int, default=None,
                   help="--navigation: generator seed (default 7)")
    s.add_argument("--option", action="append", default=[], metavar="KEY=VALUE",
                   help="--navigation: a traffic generator option, as for jaxnav generate "
                   "--kind traffic (e.g. --option 'n_agents=[4, 8]')")
    s.set_defaults(func=cmd_reproduce)

    s = sub.add_parser("sweep", help="tune DWA weights over many scenarios (TOML config)",
                       description="Run a parameter sweep defined in a TOML file (see sweeps/). "
                       "Results: chunks/*.parquet, summary.csv, best.json, manifest.json, plots/.")
    s.add_argument("config", type=Path, help="sweep TOML, e.g. sweeps/smoke.toml")
    s.add_argument("--out", type=Path, default=None,
                   help="results folder (default out/sweeps/<config stem>)")
    s.add_argument("--resume", action="store_true",
                   help="continue the sweep in --out, keeping finished chunks")
    s.add_argument("--backend", choices=["local", "ray"], default="local",
                   help="local JAX devices, or Ray tasks (RAY_ADDRESS picks the cluster)")
    s.add_argument("--quiet", action="store_true", help="no progress on stderr")
    s.set_defaults(func=cmd_sweep)

    s = sub.add_parser("compare", help="defaults vs grid vs random vs gradient, held out",
                       description="Tune with each method on training scenarios, then evaluate "
                       "every method's best with the hard planner on held-out test scenarios "
                       "(see sweeps/compare_methods.toml). Writes comparison.md/.csv/.json.")
    s.add_argument("config", type=Path, help="comparison TOML, e.g. sweeps/compare_methods.toml")
    s.add_argument("--out", type=Path, default=None,
                   help="results folder (default out/compare/<config stem>)")
    s.add_argument("--resume", action="store_true",
                   help="continue interrupted tuning sweeps (complete ones with the same "
                   "config are reused either way: a rerun only redoes what changed)")
    s.add_argument("--only", nargs="+", default=None, metavar="ROW",
                   help="run only these rows (and the reference)")
    s.add_argument("--quiet", action="store_true", help="no progress on stderr")
    s.set_defaults(func=cmd_compare)

    s = sub.add_parser("verify", help="recompute what episode results claim, independently",
                       description="Check `jaxnav simulate --json` results against their "
                       "scenario files with an independent NumPy recomputation: start pose, "
                       "kinematic limits, unicycle integration, clearance at and between the "
                       "rows, goal distance, time limit. Exit 1 when a claim does not hold.")
    s.add_argument("results", type=Path, help="JSON lines from `jaxnav simulate --json`")
    s.add_argument("scenarios", nargs="*", type=Path,
                   help="the scenario files (matched by name, else by order)")
    s.add_argument("--substeps", type=int, default=4,
                   help="points checked between two trajectory rows, 0 to 1000 (0: the rows "
                        "only; default 4)")
    s.add_argument("--json", action="store_true", help="the summary as one JSON object")
    s.set_defaults(func=cmd_verify)

    s = sub.add_parser("solvability", help="which scenarios any planner could solve",
                       description="Space-time reachability of an omniscient holonomic disc "
                       "robot: an optimistic bound and a lattice witness per scenario, and, "
                       "with --witness, a verified trajectory of the scenario's own unicycle "
                       "robot that knows the obstacles' future.")
    s.add_argument("scenarios", nargs="+", help="scenario files or globs")
    s.add_argument("--results", type=Path, help="a planner's results (jaxnav simulate --json "
                   "lines) to split its failures by the bounds")
    s.add_argument("--cell", type=float, default=0.05, help="grid cell side, m (default 0.05)")
    s.add_argument("--csv", type=Path, help="write one row per scenario here")
    s.add_argument("--witness", type=Path, metavar="JSONL",
                   help="also search, for each scenario (with --results: each the planner "
                        "failed), a successful trajectory of the scenario's unicycle robot that "
                        "knows the obstacles' future, and write those found here (check them "
                        "with jaxnav verify)")
    s.set_defaults(func=cmd_solvability)

    s = sub.add_parser("bench", help="measure speed (the one place that measures)")
    s.add_argument("what", choices=["astar", "dwa", "step", "sweep"])
    s.add_argument("--quick", action="store_true", help="fewer repetitions")
    s.add_argument("--json", action="store_true")
    g = s.add_argument_group("sweep only")
    g.add_argument("--family", choices=["warehouse", "traffic"],  # jaxnav.bench.sweep.FAMILIES
                   help="one scenario family (default: each in turn)")
    g.add_argument("--episodes", type=int, help="scenarios in the sweep (default 1000)")
    g.add_argument("--chunk", type=int, help="episodes per chunk file")
    g.add_argument("--devices", type=int, help="host CPU devices (default 1)")
    g.add_argument("--lanes", type=int, help="lanes per device")
    s.set_defaults(func=cmd_bench)

    s = sub.add_parser("demo", help="the main job of `make demo`")
    s.add_argument("--out", type=Path, default=Path("out"))
    s.set_defaults(func=cmd_demo)
    return p


def _uses_compilation_cache(args) -> bool:
    """Every command but ``bench astar`` / ``bench dwa``, which report compile times (a cache hit
    would make them meaningless); ``bench sweep`` uses it as a sweep does and says whether it
    started warm."""
    return not (args.command == "bench" and args.what != "sweep")


def _os_error(e: OSError) -> str:
    """One line for an OSError on a user's path: the path(s) and the system's reason."""
    where = " -> ".join(str(f) for f in (e.filename, e.filename2) if f is not None)
    why = e.strerror or type(e).__name__
    if isinstance(e, FileExistsError):
        why = "exists and is not a folder" if where and not Path(e.filename).is_dir() else why
    return f"{where}: {why}" if where else f"{type(e).__name__}: {e}"


def _interrupted(args) -> str:
    resumable = getattr(args, "command", None) in ("sweep", "compare")
    return "jaxnav: interrupted" + (" (continue it with --resume)" if resumable else "")


def _on_ctrl_c(message: str) -> None:
    """Ctrl-C prints ``message`` and leaves at once with exit status 130. Every file jaxnav
    writes is written and then renamed, so an interrupted run leaves no half-written file
    (as after ``kill -9``). A KeyboardInterrupt instead can be swallowed by a callback inside
    JAX, or end in a crash (exit 139) while XLA's threads are still busy."""
    import signal

    def handler(signum, frame):
        try:
            sys.stdout.flush()
        except (OSError, ValueError):
            pass
        os.write(2, (message + "\n").encode())
        os._exit(130)

    signal.signal(signal.SIGINT, handler)


def main(argv=None) -> int:
    parser = build_parser()
    args = None
    try:
        args = parser.parse_args(argv)
        if argv is None:  # the `jaxnav` command (not an in-process call): Ctrl-C ends it
            _on_ctrl_c(_interrupted(args))
            # it writes figures, never shows them: no GUI backend (the library leaves the
            # backend alone, so that notebooks keep their inline figures)
            os.environ.setdefault("MPLBACKEND", "Agg")
        if _uses_compilation_cache(args):
            from jaxnav.cache import enable_compilation_cache
            enable_compilation_cache()  # JAXNAV_CACHE_DIR=off turns it off
        return int(args.func(args) or 0)
    except JaxnavError as e:
        print(f"jaxnav: error: {e}", file=sys.stderr)
        return 2
    except OSError as e:  # a path the user gave cannot be read or written
        print(f"jaxnav: error: {_os_error(e)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(_interrupted(args), file=sys.stderr)
        return 130
    except Exception as e:  # internal error: short message unless debugging
        if os.environ.get("JAXNAV_DEBUG"):
            raise
        print(f"jaxnav: internal error: {type(e).__name__}: {e} (set JAXNAV_DEBUG=1 for a "
              "traceback)", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
