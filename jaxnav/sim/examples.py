"""Small hand-made scenarios: a straight corridor, and a seeded family on a small room map.

They need no planner (the route is given), which makes them the simulator's test fixtures and a
quick way to try the simulator by hand.
"""

from __future__ import annotations

import numpy as np

from jaxnav.grid import Grid
from jaxnav.sim.scenario import ObstacleSpec, Scenario


def corridor(length: int = 20, width: int = 4, resolution: float = 0.5, *,
             obstacles=(), time_limit: float = 30.0, goal_tolerance: float | None = None,
             name: str = "corridor") -> Scenario:
    """A straight corridor along x: ``width`` free rows between walls, ``length`` cells long
    (plus the end walls). Start at the left end facing +x, goal at the right end."""
    h, w = width + 2, length + 2
    occ = np.zeros((h, w), bool)
    occ[0, :] = occ[-1, :] = True
    occ[:, 0] = occ[:, -1] = True
    grid = Grid(occ, resolution)
    y = 0.5 * h * resolution
    start = (1.5 * resolution + 0.35, y, 0.0)
    goal = ((w - 1.5) * resolution - 0.35, y)
    return Scenario(grid=grid, start=start, goal=goal, obstacles=tuple(obstacles),
                    time_limit=time_limit, goal_tolerance=goal_tolerance, name=name)


def room_map(resolution: float = 0.5) -> Grid:
    """A 20 x 20-cell room with walls and four pillars (10 x 10 m at 0.5 m)."""
    occ = np.zeros((20, 20), bool)
    occ[0, :] = occ[-1, :] = True
    occ[:, 0] = occ[:, -1] = True
    for x, y in ((5, 5), (13, 5), (5, 13), (13, 13)):
        occ[y:y + 2, x:x + 2] = True
    return Grid(occ, resolution)


def room_scenarios(count: int, seed: int, *, n_obstacles: int = 2,
                   time_limit: float = 20.0) -> tuple[list[Scenario], list[np.ndarray]]:
    """``count`` different scenarios on :func:`room_map` with their routes (key nodes, metres).

    Start and goal are drawn on opposite sides of the room; the route goes through the room's
    centre; obstacles move linearly or sinusoidally across the middle. Deterministic in ``seed``.
    """
    rng = np.random.default_rng(seed)
    grid = room_map()
    out, routes = [], []
    for i in range(count):
        sx, gx = rng.uniform(1.3, 2.0), rng.uniform(7.8, 8.7)
        sy, gy = rng.uniform(1.3, 8.7), rng.uniform(1.3, 8.7)
        if rng.random() < 0.5:  # half go right to left
            sx, gx = 10.0 - sx, 10.0 - gx
        theta = float(rng.uniform(-np.pi, np.pi))
        obstacles = []
        for j in range(n_obstacles):
            p = rng.uniform(3.0, 7.0, size=2)
            v = rng.uniform(-0.6, 0.6, size=2)
            if rng.random() < 0.5:
                obstacles.append(ObstacleSpec("linear", tuple(p), tuple(v),
                                              float(rng.uniform(0.2, 0.4)),
                                              appear_at=float(rng.choice([0.0, 2.0]))))
            else:
                v = v + np.sign(v + 1e-9) * 0.1
                obstacles.append(ObstacleSpec("sinusoidal", tuple(p), tuple(v),
                                              float(rng.uniform(0.2, 0.4)),
                                              amplitude=float(rng.uniform(0.2, 0.8)),
                                              period=float(rng.uniform(2.0, 6.0))))
        out.append(Scenario(grid=grid, start=(sx, sy, theta), goal=(gx, gy),
                            obstacles=tuple(obstacles), time_limit=time_limit,
                            name=f"room-{seed}-{i}"))
        routes.append(np.array([[5.0, 5.0], [gx, gy]]))
    return out, routes
