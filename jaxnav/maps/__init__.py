"""Maps: generators (uniform random, textile warehouse, BARN), file I/O and connectivity."""

from jaxnav.maps.bench_data import barn_dir, bench_dir, movingai_dir
from jaxnav.maps.connectivity import connected, label_free, random_free_cell, random_start_goal
from jaxnav.maps.generators import (
    barn,
    barn_start_goal,
    generate,
    uniform,
    uniform_many,
    warehouse,
    warehouse_many,
)
from jaxnav.maps.io import ScenTask, load_map, load_scen, save_map

__all__ = [
    "ScenTask", "barn", "barn_dir", "barn_start_goal", "bench_dir", "connected", "generate",
    "label_free", "load_map", "load_scen", "movingai_dir", "random_free_cell",
    "random_start_goal", "save_map", "uniform", "uniform_many", "warehouse", "warehouse_many",
]
