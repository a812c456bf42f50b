"""``jaxnav bench sweep``: end-to-end sweep throughput and peak memory.

Runs :func:`jaxnav.sweep.run_sweep` on standard 24 x 24 m warehouse scenarios with the paper's
default parameters, into a temporary folder: the ``warehouse`` family (the generator's defaults:
0.25 m cells, 1-4 moving obstacles; the workload compared across versions) and the ``traffic``
family (1-8 route agents, line-of-sight sensing). For each it reports:

- ``episodes_per_s``: episodes / (wall time - scenario generation), i.e. global A* planning
  (``plan_many``), batching, JIT compilation, simulation and writing the store included;
- ``episodes_per_s_total``: the same with scenario generation included;
- ``peak_rss_mb``: the peak resident memory of this process (and of its finished children,
  e.g. planning workers), from ``getrusage``;
- ``load_average``: the machine's load at the end (other work running beside the bench);
- ``compilation_cache``: JAX's persistent compilation cache folder (the ``jaxnav`` command
  turns it on; ``JAXNAV_CACHE_DIR=off`` for a cold run) and its entries at the start: with
  entries there the episode step is loaded, not compiled (about 5 s less);
- ``profile_s``: wall seconds by part of the simulation (:data:`jaxnav.sweep.evaluate.TIMED_PARTS`:
  global planning, the first block of lane steps with its compilation, the later blocks, the
  episode outputs, and the rows built in a background thread alongside).

``JAXNAV_HOST_DEVICES=2`` (or ``--devices 2`` here) splits the CPU into two JAX devices: XLA
runs one CPU device's episode step on one core, so this is how the lanes use two cores.

Quote these with the machine named (``machine`` in the result).
"""

from __future__ import annotations

import json
import os
import platform
import resource
import sys
import tempfile
import time

BENCH_EPISODES = 1000
QUICK_EPISODES = 200


class _Timed:
    """Wraps an evaluator to time ``prepare`` (scenario generation)."""

    def __init__(self, inner):
        self.inner = inner
        self.prepare_s = 0.0

    def __getattr__(self, name):
        return getattr(self.inner, name)

    def prepare(self, cfg):
        t0 = time.perf_counter()
        try:
            return self.inner.prepare(cfg)
        finally:
            self.prepare_s += time.perf_counter() - t0


def _peak_rss_mb() -> float:
    self_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    child_kb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    scale = 1 / 1024 if sys.platform != "darwin" else 1 / 2**20  # Linux: KiB, macOS: bytes
    return max(self_kb, child_kb) * scale


#: The scenario families benchmarked, in order (generator kinds).
FAMILIES = ("warehouse", "traffic")


def bench_config(count: int, seed: int = 7, chunk_episodes: int | None = None,
                 family: str = "warehouse"):
    from jaxnav.sweep.config import parse_sweep_config
    cfg = {
        "name": "bench",
        "scenarios": {"generator": family, "count": count, "seed": seed},
        "planner": {"name": "improved"},
        "search": {"method": "grid", "space": {"alpha": [0.05]}},
        "objective": {"success": 1.0, "travel_time": -0.01, "collision": -1.0},
    }
    if chunk_episodes:
        cfg["run"] = {"chunk_episodes": chunk_episodes}
    return parse_sweep_config(cfg)


def run_sweep_bench(quick: bool = False, *, episodes: int | None = None,
                    chunk_episodes: int | None = None, out_dir=None,
                    devices: int | None = None, lanes: int | None = None,
                    family: str = "warehouse") -> dict:
    """Measure one sweep; returns ``{"episodes", "episodes_per_s", "peak_rss_mb", ...}``.

    ``devices``: host CPU devices to split the lanes over
    (:func:`jaxnav.sweep.runner.use_host_devices`; default ``JAXNAV_HOST_DEVICES`` or 1, what
    ``jaxnav sweep`` uses); only before JAX has started. ``lanes``: lanes per device (default
    :data:`jaxnav.sim.driver.DEFAULT_LANES`).
    """
    from jaxnav.sweep.runner import use_host_devices
    if devices is None:
        devices = int(os.environ.get("JAXNAV_HOST_DEVICES", "1") or 1)
    use_host_devices(devices)
    import jax

    from jaxnav.cache import cache_entries
    from jaxnav.sim.driver import DEFAULT_LANES
    from jaxnav.sweep import run_sweep
    from jaxnav.sweep.evaluate import SimEvaluator

    cache_dir = jax.config.jax_compilation_cache_dir
    cache = {"dir": cache_dir, "entries_at_start": cache_entries(cache_dir)}
    n = episodes or (QUICK_EPISODES if quick else BENCH_EPISODES)
    cfg = bench_config(n, chunk_episodes=chunk_episodes, family=family)
    ev = _Timed(SimEvaluator(lanes=lanes or DEFAULT_LANES))
    with tempfile.TemporaryDirectory(prefix="jaxnav-bench-sweep-") as tmp:
        out = out_dir or os.path.join(tmp, "out")
        t0 = time.perf_counter()
        res = run_sweep(cfg, out, quiet=True, plots=False, evaluator=ev)
        wall = time.perf_counter() - t0
        df = res.results()
        with open(os.path.join(out, "manifest.json")) as f:
            chunk = json.load(f)["chunk_plan"]["chunk_episodes"]
    run_s = wall - ev.prepare_s
    return {
        "family": family,
        "episodes": int(res.episodes),
        "episodes_per_s": res.episodes / run_s if run_s > 0 else float("nan"),
        "episodes_per_s_total": res.episodes / wall,
        "peak_rss_mb": round(_peak_rss_mb(), 1),
        "wall_s": round(wall, 2),
        "generate_s": round(ev.prepare_s, 2),
        "chunk_episodes": int(chunk),
        "success_rate": float(df["success"].mean()),
        "collision_rate": float(df["collision"].mean()),
        "collision_at_fault_rate": float(df["collision_at_fault"].mean()),
        "no_path_rate": float(df["no_path"].mean()),
        "mean_steps": float(df["steps"].mean()),
        "devices": [str(d) for d in jax.devices()],
        "lanes_per_device": int(ev.inner.lanes),
        # wall seconds by part (rows: in a background thread, overlapping the others)
        "profile_s": {k: round(v, 2) for k, v in getattr(ev.inner, "timings", {}).items()},
        "load_average": [round(x, 2) for x in os.getloadavg()],
        "machine": f"{platform.machine()} {platform.processor() or ''}".strip()
                   + f", {os.cpu_count()} CPUs",
        "quick": bool(quick),
        # JAX's persistent compilation cache (`jaxnav` turns it on): entries_at_start > 0 means
        # the programs may have been loaded rather than compiled (a warm start)
        "compilation_cache": cache,
    }


def _cache_line(cache: dict) -> str:
    if not cache.get("dir"):
        return "off (every program compiled)"
    n = cache.get("entries_at_start", 0)
    return f"{cache['dir']} ({'warm: ' + str(n) + ' entries at start' if n else 'cold'})"


def format_sweep_table(result: dict) -> str:
    """A small human-readable table of :func:`run_sweep_bench`'s result."""
    rows = [
        ("episodes", f"{result['episodes']}"),
        ("episodes/s (A* + sim)", f"{result['episodes_per_s']:.1f}"),
        ("episodes/s (incl. generation)", f"{result['episodes_per_s_total']:.1f}"),
        ("peak RSS", f"{result['peak_rss_mb']:.0f} MB"),
        ("wall", f"{result['wall_s']:.1f} s (generation {result['generate_s']:.1f} s)"),
        ("success / collision / at fault / no path",
         (f"{result['success_rate']:.3f} / {result['collision_rate']:.3f} / "
          f"{result.get('collision_at_fault_rate', float('nan')):.3f} / "
          f"{result['no_path_rate']:.3f}")),
        ("mean control steps", f"{result['mean_steps']:.0f}"),
        ("devices", ", ".join(result["devices"])),
        ("compilation cache", _cache_line(result.get("compilation_cache") or {})),
        ("machine", result["machine"]),
    ]
    w = max(len(k) for k, _ in rows)
    lines = [f"sweep benchmark ({result.get('family', 'warehouse')} family, 24 x 24 m, paper "
             "default parameters)"]
    lines += [f"  {k:<{w}}  {v}" for k, v in rows]
    return "\n".join(lines)
