"""Navigation on generated warehouses: the four planners on the same randomised scenarios, every
result checked by the independent verifier.

    from jaxnav.reproduce.navigation import run_navigation
    res = run_navigation("out/navigation", count=200, seed=7)
    print(res["markdown"])

    jaxnav reproduce --navigation --count 200 --nav-seed 7 --out out/navigation

The scenarios are ``jaxnav generate --kind warehouse --count N --seed S --scenarios``: 24 x 24 m
textile-warehouse floors, 1-4 moving obstacles at 0.2-0.8 m/s crossing, meeting head-on or weaving
across the planned path (:mod:`jaxnav.sim.generator`). They are written to ``OUT/scenarios/`` and
every planner's results to ``OUT/results/<planner>.jsonl`` (``jaxnav simulate --json`` lines), so
that any number can be rechecked with ``jaxnav verify``. Written: ``navigation.csv`` (one row
per planner: success, collision, timeout and no-path rates with Wilson 95 % intervals, successes
that the verifier confirms, mean travel time of the successes, compute time), ``navigation.md``
and ``navigation.json`` (also the failures per obstacle motion kind, and whether the scenarios
forced the first planner's failures: ``OUT/results/witness.jsonl`` holds, for each, a verified
trajectory of the same robot that knows the obstacles' future when the search finds one;
:mod:`jaxnav.reproduce.solvability`).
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


def _log(enabled):
    t0 = time.perf_counter()

    def log(msg):
        if enabled:
            print(f"[navigation {time.perf_counter() - t0:6.1f} s] {msg}", file=sys.stderr,
                  flush=True)
    return log


def run_navigation(out_dir, count: int = 200, seed: int = 7, planners=PLANNERS,
                   progress: bool = True, options: dict | None = None) -> dict:
    """Generate ``count`` warehouse scenarios of ``seed`` (``options``: keyword arguments of
    :func:`jaxnav.sim.generator.generate_scenarios`, default none), simulate each planner on
    all of them, verify every result (:func:`jaxnav.verify.verify_results`) and write the table.

    Returns ``{"rows": [...], "markdown": str, "by_motion": {...}, "files": [...]}``.
    """
    from jaxnav.sim import simulate
    from jaxnav.sim.generator import generate_scenarios, write_scenarios
    from jaxnav.sweep.compare import mean_ci, wilson
    from jaxnav.verify import verify_results

    log = _log(progress)
    out = Path(out_dir)
    (out / "results").mkdir(parents=True, exist_ok=True)
    options = dict(options or {})
    scenarios, labels = generate_scenarios("warehouse", count, seed, with_labels=True,
                                           **options)
    files = write_scenarios(scenarios, out / "scenarios")
    log(f"{count} warehouse scenarios of seed {seed} in {out / 'scenarios'}")
    rows, by_motion = [], {}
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
        ok_success = sum(c.success and c.ok for c in check.episodes)
        row = {"planner": planner, "episodes": n}
        for k in REASONS:
            lo, hi = wilson(counts[k], n)
            name = "success" if k == "goal" else k
            row[f"{name}_rate"] = counts[k] / n if n else math.nan
            row[f"{name}_ci_low"], row[f"{name}_ci_high"] = lo, hi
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
                for m in set(lab):
                    fails[m] = fails.get(m, 0) + 1
        by_motion[planner] = fails
        log(f"{planner}: {counts['goal']}/{n} reached the goal, {counts['collision']} "
            f"collisions, {counts['timeout']} timeouts ({wall:.1f} s); verifier: "
            f"{ok_success}/{counts['goal']} successes confirmed, {len(check.problems)} problems")
        for p in check.problems[:5]:
            log(f"  verify: {p}")
    solv = _witnesses(out, files, planners[0], first_results, log)
    present = {}
    for lab in labels:
        for m in set(lab):
            present[m] = present.get(m, 0) + 1
    md = _markdown(rows, by_motion, present, count, seed, solv, options)
    _write_csv(rows, out / "navigation.csv")
    (out / "navigation.md").write_text(md)
    (out / "navigation.json").write_text(json.dumps(
        {"count": count, "seed": seed, "options": options, "rows": rows,
         "failures_by_motion": by_motion,
         "scenarios_with_motion": present, "solvability": solv}, indent=1,
        default=float) + "\n")
    return {"rows": rows, "markdown": md, "by_motion": by_motion,
            "files": ["navigation.csv", "navigation.md", "navigation.json"]}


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


def _markdown(rows, by_motion, present, count, seed, solv=None, options=None) -> str:
    flags = "".join(f" --option '{k}={json.dumps(v, separators=(',', ':'))}'"
                    for k, v in sorted((options or {}).items()))
    what = ("1-4 moving obstacles at 0.2-0.8 m/s crossing, head-on or weaving across the planned "
            "path" if not options else "moving obstacles crossing, head-on or weaving across the "
            "planned path, with the generator options given")
    lines = [f"Navigation on {count} generated warehouse scenarios (`jaxnav generate --kind "
             f"warehouse --count {count} --seed {seed} --scenarios{flags}`; {what}). Rates with "
             "Wilson 95 % intervals; every success re-checked by `jaxnav verify`.", "",
             "| planner | success | collision | timeout | no path | successes verified | "
             "travel time of successes (s) |", "| --- | --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        tt = r["travel_time_mean_s"]
        lines.append(
            f"| {r['planner']} | {_pct(r['success_rate'], r['success_ci_low'], r['success_ci_high'])} "
            f"| {_pct(r['collision_rate'], r['collision_ci_low'], r['collision_ci_high'])} "
            f"| {_pct(r['timeout_rate'], r['timeout_ci_low'], r['timeout_ci_high'])} "
            f"| {_pct(r['no_path_rate'], r['no_path_ci_low'], r['no_path_ci_high'])} "
            f"| {r['successes_verified']} of {round(r['success_rate'] * r['episodes'])} "
            f"| {'–' if not np.isfinite(tt) else f'{tt:.1f}'} |")
    kinds = sorted(present)
    lines += ["", "Failed episodes by the motions present in them (a scenario with several "
              "obstacles counts under each of its kinds):", "",
              "| planner | " + " | ".join(f"{k} ({present[k]})" for k in kinds) + " |",
              "| --- " * (len(kinds) + 1) + "|"]
    for r in rows:
        f = by_motion[r["planner"]]
        lines.append(f"| {r['planner']} | " + " | ".join(str(f.get(k, 0)) for k in kinds) + " |")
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
