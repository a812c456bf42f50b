"""Which machine a measurement ran on (CPU model, cores, load), for reports and benchmarks."""

from __future__ import annotations

import os
import platform


def cpu_model() -> str:
    """The CPU model name (``/proc/cpuinfo``), or what ``platform`` knows."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return cpu


def machine() -> str:
    """One line: CPU model, cores, OS and the numba version (the A* kernels' compiler)."""
    import numba
    return (f"{cpu_model()}, {os.cpu_count()} cores, {platform.system()} "
            f"(numba {numba.__version__})")


def load_average() -> list[float] | None:
    """1, 5 and 15 minute load averages (the machine may be shared), or None."""
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:
        return None
