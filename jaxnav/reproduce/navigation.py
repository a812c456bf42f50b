"""Navigation on generated warehouses: the four planners on the same randomised scenarios, every
result checked by the independent verifier.

    from jaxnav.reproduce.navigation import run_navigation
    res = run_navigation("out/navigation", count=200, seed=7)
    print(res["markdown"])

    jaxnav reproduce --navigation --count 200 --nav-seed 7 --out out/navigation

Two scenario families, each ``jaxnav generate --kind KIND --count N --seed S``:

- **traffic** (the target): warehouse floors whose people, forklifts and AGVs walk the aisles on
  routes that cross, meet, overtake or pass the robot's, many of them giving way
  (:mod:`jaxnav.sim.traffic`; each scenario solvable by construction). ``OUT/scenarios/``,
  ``OUT/results/<planner>.jsonl``, ``navigation.csv`` (success, collision, at-fault collision,
  timeout and no-path rates with Wilson 95 % intervals, verified successes, travel time,
  compute time).
- **ghost** (a stress test, no target): obstacles on linear and sinusoidal tracks that ignore
  the racks (:mod:`jaxnav.sim.generator`), in ``OUT/stress/``, with the failure analysis of
  :mod:`jaxnav.reproduce.solvability` (``stress/results/witness.jsonl``, ``sightings.jsonl``).

``navigation.md`` and ``navigation.json`` hold both.
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

import numpy as np

#: The planners compared, in table order.
PLANNERS = ("improved", "traditional", "astar-apf", "rrt-dwa")
#: Outcome columns (``reason`` values).
REASONS = ("goal", "collision", "timeout", "no_path")
#: Scenario families: the generator kind of each.
FAMILIES = {"traffic": "traffic", "ghost": "warehouse"}


def _log(enabled):
    t0 = time.perf_counter()

    def log(msg):
        if enabled:
            print(f"[navigation {time.perf_counter() - t0:6.1f} s] {msg}", file=sys.stderr,
                  flush=True)
    return log


def run_navigation(out_dir, count: int = 200, seed: int = 7, planners=PLANNERS,
                   progress: bool = True, options: dict | None = None,
                   stress: bool = True) -> dict:
    """Generate ``count`` traffic scenarios of ``seed`` (``options``: keyword arguments of the
    traffic generator, :func:`jaxnav.sim.traffic.traffic_scenarios`), simulate each planner on
    all of them, verify every result (:func:`jaxnav.verify.verify_results`) and write the table;
    with ``stress``, the same for ``count`` ghost scenarios in ``OUT/stress``.

    Returns ``{"rows": [...], "stress_rows": [...], "markdown": str, "by_kind": {...},
    "files": [...]}``.
    """
    log = _log(progress)
    out = Path(out_dir)
    options = dict(options or {})
    main = _run_family(out, "traffic", count, seed, planners, options, log)
    ghost = (_run_family(out / "stress", "ghost", count, seed, planners, {}, log)
             if stress else None)
    md = _markdown(main["rows"], main["by_kind"], main["present"], count, seed, None, options,
                   family="traffic")
    if ghost is not None:
        md += "\n" + _markdown(ghost["rows"], ghost["by_kind"], ghost["present"], count, seed,
                               ghost["solvability"], {}, family="ghost")
    _write_csv(main["rows"], out / "navigation.csv")
    files = ["navigation.csv", "navigation.md", "navigation.json"]
    if ghost is not None:
        _write_csv(ghost["rows"], out / "stress" / "navigation.csv")
        files.append("stress/navigation.csv")
    (out / "navigation.md").write_text(md)
    (out / "navigation.json").write_text(json.dumps(
        {"count": count, "seed": seed, "options": options, "rows": main["rows"],
         "failures_by_kind": main["by_kind"], "scenarios_with_kind": main["present"],
         "stress": None if ghost is None else {
             "rows": ghost["rows"], "failures_by_kind": ghost["by_kind"],
             "scenarios_with_kind": ghost["present"], "solvability": ghost["solvability"]}},
        indent=1, default=float) + "\n")
    return {"rows": main["rows"], "stress_rows": None if ghost is None else ghost["rows"],
            "markdown": md, "by_kind": main["by_kind"], "files": files}


def _kinds(family: str, label) -> set:
    """What a scenario's label says its obstacles do: encounter kinds (traffic) or motions."""
    if family == "traffic":
        return {f"{typ} {enc}" for typ, enc in label.agents}
    return set(label)


def _run_family(out: Path, family: str, count: int, seed: int, planners, options: dict,
                log) -> dict:
    from jaxnav.sim import simulate
    from jaxnav.sim.generator import generate_scenarios, write_scenarios
    from jaxnav.sweep.compare import mean_ci, wilson
    from jaxnav.verify import verify_results

    (out / "results").mkdir(parents=True, exist_ok=True)
    kind = FAMILIES[family]
    scenarios, labels = generate_scenarios(kind, count, seed, with_labels=True, **options)
    files = write_scenarios(scenarios, out / "scenarios")
    log(f"{count} {family} scenarios of seed {seed} in {out / 'scenarios'}")
    rows, by_kind = [], {}
    for planner in planners:
        t0 = time.perf_counter()
        results = simulate([str(f) for f in files], planner=planner, keep_trajectory=True)
        if planner == planners[0]:
            first_results = results
        wall = time.perf_counter() - t0
        path = out / "results" / f"{planner}.jsonl"
        with open(path, "w") as fh:
            fh.writelines(json.dumps(r, default=float) + "\n" for r in results)
        check = verify_results(results, files)
        n = len(results)
        counts = {k: sum(r["reason"] == k for r in results) for k in REASONS}
        at_fault = sum(bool(r.get("collision_at_fault")) for r in results)
        ok_success = sum(c.success and c.ok for c in check.episodes)
        row = {"planner": planner, "episodes": n}
        for k in REASONS:
            lo, hi = wilson(counts[k], n)
            name = "success" if k == "goal" else k
            row[f"{name}_rate"] = counts[k] / n if n else math.nan
            row[f"{name}_ci_low"], row[f"{name}_ci_high"] = lo, hi
        lo, hi = wilson(at_fault, n)
        row["collision_at_fault_rate"] = at_fault / n if n else math.nan
        row["collision_at_fault_ci_low"], row["collision_at_fault_ci_high"] = lo, hi
        row["successes_verified"] = ok_success
        row["verify_problems"] = len(check.problems)
        tt = [r["travel_time"] for r in results if r["success"]]
        row["travel_time_mean_s"], row["travel_time_ci_low"], row["travel_time_ci_high"] = \
            mean_ci(tt)
        row["compute_time_s"] = wall
        rows.append(row)
        fails = {}
        for r, lab in zip(results, labels):
            if not r["success"]:
                for m in _kinds(family, lab):
                    fails[m] = fails.get(m, 0) + 1
        by_kind[planner] = fails
        log(f"{family} {planner}: {counts['goal']}/{n} reached the goal, {counts['collision']} "
            f"collisions ({at_fault} at fault), {counts['timeout']} timeouts ({wall:.1f} s); "
            f"verifier: {ok_success}/{counts['goal']} successes confirmed, "
            f"{len(check.problems)} problems")
        for p in check.problems[:5]:
            log(f"  verify: {p}")
    # Traffic scenarios are solvable by construction (the generator's witness); the ghost
    # family's failures get the witness and sighting analysis.
    solv = (_witnesses(out, files, planners[0], first_results, log)
            if family == "ghost" else None)
    present = {}
    for lab in labels:
        for m in _kinds(family, lab):
            present[m] = present.get(m, 0) + 1
    return {"rows": rows, "by_kind": by_kind, "present": present, "solvability": solv}


def _witnesses(out: Path, files, planner: str, results, log) -> dict | None:
    """For every scenario ``planner`` failed (its ``results``, in the order of ``files``), a
    verified trajectory of the same unicycle robot that knows the obstacles' future
    (:func:`jaxnav.reproduce.solvability.unicycle_witness`), written to
    ``results/witness.jsonl``: which failures the scenarios themselves forced."""
    from jaxnav.reproduce.solvability import search_world, sighting_escape, unicycle_witness
    from jaxnav.verify import verify_episode

    failed = [(f, r) for f, r in zip(files, results) if not r["success"]]
    t_witness = t_sighting = 0.0
    found, missing, rejected, sightings = [], [], [], []
    for f, r in failed:
        world = search_world(f)  # one per failure, for both searches
        t0 = time.perf_counter()
        w = unicycle_witness(f, world=world)
        if w is None:
            missing.append(r["scenario"])
        elif verify_episode(f, w).ok:  # only what the outside checker confirms counts
            found.append(w)
        else:
            rejected.append(r["scenario"])
        t1 = time.perf_counter()
        t_witness += t1 - t0
        # A collision from the moment the robot first sensed what hit it: did it still have
        # an escape then (knowing the future)? None found = decided by the appearance.
        if r.get("collision") and r.get("trajectory"):
            sightings.append(sighting_escape(f, r, world=world))
            t_sighting += time.perf_counter() - t1
    with open(out / "results" / "witness.jsonl", "w") as fh:
        fh.writelines(json.dumps(w) + "\n" for w in found)
    log(f"witnesses: {len(found)} of the {len(failed)} {planner} failures solved by the same "
        f"robot knowing the obstacles' future, verified ({t_witness:.1f} s)"
        + (f"; {len(rejected)} found but rejected by the verifier" if rejected else ""))
    with open(out / "results" / "sightings.jsonl", "w") as fh:
        fh.writelines(json.dumps(x) + "\n" for x in sightings)
    decided = [x["scenario"] for x in sightings if x["escape"] is False]
    log(f"sightings: {len(decided)} of the {len(sightings)} {planner} collisions had no escape "
        f"found from the first sighting of the obstacle ({t_sighting:.1f} s)")
    return {"planner": planner, "failures": len(failed), "witnessed": len(found),
            "not_found": missing, "rejected": rejected,
            "by_reason": {k: sum(r["reason"] == k for _, r in failed) for k in REASONS},
            "collisions": len(sightings),
            "escape_at_sighting": sum(x["escape"] is True for x in sightings),
            "no_escape_at_sighting": decided,
            "map_or_unsighted": [x["scenario"] for x in sightings if x["escape"] is None]}


def _write_csv(rows, path):
    import csv
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def _pct(rate, lo, hi):
    return "–" if not np.isfinite(rate) else f"{100 * rate:.1f} % [{100 * lo:.1f}, {100 * hi:.1f}]"


def _markdown(rows, by_kind, present, count, seed, solv=None, options=None,
              family: str = "ghost") -> str:
    flags = "".join(f" --option '{k}={json.dumps(v, separators=(',', ':'))}'"
                    for k, v in sorted((options or {}).items()))
    if family == "traffic":
        title = (f"**Traffic** ({count} scenarios, `jaxnav generate --kind traffic --count "
                 f"{count} --seed {seed}{flags}`): people, forklifts and AGVs walking the aisles "
                 "on routes that cross, meet, overtake or pass the robot's, most of them giving "
                 "way; sensed in line of sight; every scenario solvable by construction.")
        kinds_what = "the agents in them (type and encounter)"
    else:
        what = ("1-4 moving obstacles at 0.2-0.8 m/s crossing, head-on or weaving across the "
                "planned path, ignoring the racks" if not options else "moving obstacles "
                "crossing, head-on or weaving across the planned path, with the generator "
                "options given")
        title = (f"**Ghost stress test** ({count} scenarios, `jaxnav generate --kind warehouse "
                 f"--count {count} --seed {seed} --scenarios{flags}`; {what}).")
        kinds_what = "the motions present in them"
    lines = [title + " Rates with Wilson 95 % intervals; every success re-checked by "
             "`jaxnav verify`.", "",
             "| planner | success | collision | at fault | timeout | no path | successes "
             "verified | travel time of successes (s) |",
             "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        tt = r["travel_time_mean_s"]
        af = (_pct(r["collision_at_fault_rate"], r["collision_at_fault_ci_low"],
                   r["collision_at_fault_ci_high"]) if "collision_at_fault_rate" in r else "–")
        lines.append(
            f"| {r['planner']} | {_pct(r['success_rate'], r['success_ci_low'], r['success_ci_high'])} "
            f"| {_pct(r['collision_rate'], r['collision_ci_low'], r['collision_ci_high'])} "
            f"| {af} "
            f"| {_pct(r['timeout_rate'], r['timeout_ci_low'], r['timeout_ci_high'])} "
            f"| {_pct(r['no_path_rate'], r['no_path_ci_low'], r['no_path_ci_high'])} "
            f"| {r['successes_verified']} of {round(r['success_rate'] * r['episodes'])} "
            f"| {'–' if not np.isfinite(tt) else f'{tt:.1f}'} |")
    kinds = sorted(present)
    if kinds:
        lines += ["", f"Failed episodes by {kinds_what} (a scenario counts under each of its "
                  "kinds):", "",
                  "| planner | " + " | ".join(f"{k} ({present[k]})" for k in kinds) + " |",
                  "| --- " * (len(kinds) + 1) + "|"]
        for r in rows:
            f = by_kind[r["planner"]]
            lines.append(f"| {r['planner']} | " + " | ".join(str(f.get(k, 0)) for k in kinds)
                         + " |")
    if solv and solv["failures"]:
        lines += ["", f"Were the failures forced? For each of the {solv['failures']} scenarios "
                  f"{solv['planner']} failed, a beam search for the same unicycle robot (its "
                  "speed, turn-rate and acceleration limits) that knows every obstacle's future "
                  f"found a successful trajectory, confirmed by `jaxnav verify`, in "
                  f"{solv['witnessed']} (`results/witness.jsonl`): the scenarios themselves did "
                  "not force those failures."
                  + (f" None found for: {', '.join(solv['not_found'])} (which proves nothing)."
                     if solv["not_found"] else "")
                  + (f" Found but rejected by the verifier: {', '.join(solv['rejected'])}."
                     if solv["rejected"] else "")]
    if solv and solv.get("collisions"):
        lines += ["", f"When was each collision decided? From the robot's state at the first "
                  f"control time it sensed the obstacle that hit it (within the sensor range), "
                  f"the same search, knowing the future, kept clear for 10 s or reached the goal "
                  f"in {solv['escape_at_sighting']} of {solv['planner']}'s {solv['collisions']} "
                  "collisions (`results/sightings.jsonl`): those the planner could still have "
                  "avoided once it saw the obstacle, with a good enough prediction."
                  + (f" No escape found for: {', '.join(solv['no_escape_at_sighting'])} "
                     "(evidence, not proof, that the collision was decided by the time the "
                     "robot could sense the obstacle)." if solv["no_escape_at_sighting"]
                     else "")
                  + (f" The map was hit, or the obstacle never sensed, in: "
                     f"{', '.join(solv['map_or_unsighted'])}."
                     if solv["map_or_unsighted"] else "")]
    return "\n".join(lines) + "\n"
