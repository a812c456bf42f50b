"""`AStarConfig`: which of the paper's improvements (section II) the global planner applies.

Each improvement is a switch of its own so that ablations can be run:

===================  ==========================================================================
improvement          field(s)
===================  ==========================================================================
adaptive weight      ``adaptive_weight`` ("off" | "query" | "node"), eq. 2 + eq. 5
child-node screening ``corner_cutting=False`` (Fig. 1 rules I-III = the MovingAI rule)
kinematic constraint ``kinematic`` / ``min_turn_radius_m``
smoothing            ``smoothing`` with ``safety_distance`` (section II.D, eq. 9)
===================  ==========================================================================

Lengths are metres at the grid's resolution; the search itself works in cells (straight step 1,
diagonal step sqrt 2) and scales by the resolution at the end.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace

import numpy as np

from jaxnav.errors import ConfigError

ADAPTIVE_MODES = ("off", "query", "node")

#: Default safety distance of :meth:`AStarConfig.improved`, in cells: above the cell's true
#: circumradius sqrt(2)/2 = 0.707 (so a smoothed segment never touches a blocked square: its
#: clearance is at least 0.8 - 0.707 = 0.093 cells) and below 1 (so every step of a path without
#: corner cutting, which passes blocked centres at >= 1 cell, is itself safe).
DEFAULT_SAFETY_CELLS = 0.8

#: Default minimum turning radius when the kinematic constraint is on, in cells. With the
#: tangent-arc rule of :func:`jaxnav.astar.kernel.turn_radius_table`, half a cell allows 45 deg
#: turns (radius 1.207) and 90 deg corners (0.5 orthogonal, 0.707 diagonal) and forbids 135 deg
#: hairpins (0.207) and reversing (0). In the bench ablation (50x50 maps, 25 % obstacles) 0.75
#: cells, which also forbids the orthogonal 90 deg corner, made improved paths ~16 % longer and
#: lost the node savings (more states expanded than traditional A*). Give ``min_turn_radius_m``
#: for a real vehicle.
DEFAULT_TURN_RADIUS_CELLS = 0.5


def _number(name: str, value, *, allow_none: bool = False) -> float | None:
    if value is None and allow_none:
        return None
    if isinstance(value, bool):
        raise ConfigError(f"must be a number, got {value!r}", field=name)
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"must be a number, got {value!r}", field=name) from None
    if not math.isfinite(x):
        raise ConfigError(f"must be finite, got {x}", field=name)
    return x


@dataclass(frozen=True)
class AStarConfig:
    """Global-planner switches. Frozen, hashable and validated on construction.

    Attributes:
        heuristic_weight: w >= 0 multiplying the Euclidean heuristic h (cells). 1 is optimal
            (admissible and consistent); 0 is Dijkstra; > 1 is weighted A*.
        adaptive_weight: paper eq. 5, ``f = g + w * (1 - ln P) * h``.
            ``"off"``: ``f = g + w * h``. ``"query"``: P from eq. 2 on the rectangle spanned by
            start and goal, once per search (eq. 2 as printed). ``"node"``: P on the rectangle
            spanned by the node being pushed and the goal (what the text describes), O(1) per node
            from the grid's integral image. Rectangles are inclusive of both corner cells. Since
            ``ln 0`` is undefined, P is floored at one cell of its rectangle,
            ``P >= 1 / area``, so the factor ``1 - ln P`` lies in ``[1, 1 + ln(area)]``.
        corner_cutting: True = any free 8-neighbour is a child, even a diagonal one squeezed
            between two blocked cells (traditional A*, as pyastar2d). False = child-node screening
            (Fig. 1, rules I-III): a diagonal step is excluded when either orthogonal cell beside
            it is blocked (the MovingAI rule).
        kinematic: minimum-turning-radius constraint on (section II.B, last paragraph): a step
            whose heading change needs a radius below R_min costs infinity; the search state
            becomes (cell, incoming direction of 8). It is also on whenever ``min_turn_radius_m``
            is given.
        min_turn_radius_m: R_min in metres; None = ``DEFAULT_TURN_RADIUS_CELLS`` (0.5) x the grid's
            resolution. The radius a pair of steps needs is that of the largest arc tangent to
            both steps that starts and ends within half a step of the shared cell centre,
            ``R = (min(l_in, l_out)/2) / tan(delta/2)`` (see
            :func:`jaxnav.astar.kernel.turn_radius_table`): per unit resolution a 45 deg turn needs
            1.207, a diagonal 90 deg turn 0.707, an orthogonal 90 deg corner 0.5, a 135 deg hairpin
            0.207, reversing 0. A transition is allowed iff its radius >= R_min (1e-9 relative
            tolerance). R_min above 1.207 x resolution forbids every turn and is rejected by
            ``plan``.
        smoothing: section II.D, bidirectional: drop intermediate nodes where the straight segment
            is shorter and keeps more than ``safety_distance`` from every blocked cell centre
            (true point-to-segment distance); a forward and a backward greedy pass, keeping the
            shorter result (see :mod:`jaxnav.astar.smoothing`).
        safety_distance: D in metres; None = ``DEFAULT_SAFETY_CELLS`` (0.8) x the grid's
            resolution. Must satisfy eq. 9, ``D > res/2``, checked by ``plan`` against the grid.
    """

    heuristic_weight: float = 1.0
    adaptive_weight: str = "off"
    corner_cutting: bool = False
    kinematic: bool = False
    min_turn_radius_m: float | None = None
    smoothing: bool = False
    safety_distance: float | None = None

    def __post_init__(self):
        w = _number("heuristic_weight", self.heuristic_weight)
        if w < 0:
            raise ConfigError(f"must be >= 0, got {w}", field="heuristic_weight")
        object.__setattr__(self, "heuristic_weight", w)
        if not isinstance(self.adaptive_weight, str) or self.adaptive_weight not in ADAPTIVE_MODES:
            raise ConfigError(f"must be one of {list(ADAPTIVE_MODES)}, got "
                              f"{self.adaptive_weight!r}", field="adaptive_weight")
        for name in ("corner_cutting", "kinematic", "smoothing"):
            v = getattr(self, name)
            if not isinstance(v, bool):
                # numpy bools are accepted, strings like "no" or the int 1 are not
                if isinstance(v, np.bool_):
                    object.__setattr__(self, name, bool(v))
                else:
                    raise ConfigError(f"must be True or False, got {v!r}", field=name)
        r = _number("min_turn_radius_m", self.min_turn_radius_m, allow_none=True)
        if r is not None and r < 0:
            raise ConfigError(f"must be >= 0 (metres), got {r}", field="min_turn_radius_m")
        object.__setattr__(self, "min_turn_radius_m", r)
        d = _number("safety_distance", self.safety_distance, allow_none=True)
        if d is not None and d <= 0:
            raise ConfigError(f"must be > 0 (metres), got {d}", field="safety_distance")
        object.__setattr__(self, "safety_distance", d)

    # ------------------------------------------------------------------ presets
    @classmethod
    def traditional(cls) -> AStarConfig:
        """Baseline: 8-connected, Euclidean heuristic, weight 1, corner cutting, nothing else."""
        return cls(heuristic_weight=1.0, adaptive_weight="off", corner_cutting=True,
                   kinematic=False, smoothing=False)

    @classmethod
    def optimal(cls) -> AStarConfig:
        """No corner cutting, weight 1, nothing else: lengths equal MovingAI ``optimal_length``."""
        return cls(heuristic_weight=1.0, adaptive_weight="off", corner_cutting=False,
                   kinematic=False, smoothing=False)

    @classmethod
    def improved(cls, **overrides) -> AStarConfig:
        """All four improvements on; any field can be overridden (``improved(smoothing=False)``).

        Defaults: adaptive weight per query (eq. 2 and 5 as printed, P floored at one cell) on
        ``heuristic_weight`` 1; child-node screening; kinematic constraint with R_min = 0.5 x
        resolution; bidirectional smoothing with D = 0.8 x resolution. Give ``min_turn_radius_m``
        / ``safety_distance`` in metres to fix them, e.g. ``improved(safety_distance=0.8)``.

        Why per query: on the paper-style benchmark (50x50 random maps, 20-30 % obstacles, the
        five Table 1 start/goal groups) it expanded fewer nodes than the per-node rectangle at the
        same path length; ``improved(adaptive_weight="node")`` gives the per-node form.
        """
        values = dict(heuristic_weight=1.0, adaptive_weight="query", corner_cutting=False,
                      kinematic=True, min_turn_radius_m=None, smoothing=True,
                      safety_distance=None)
        unknown = set(overrides) - set(values)
        if unknown:
            raise ConfigError(f"unknown field(s) {sorted(unknown)}; known: {sorted(values)}",
                              field=sorted(unknown)[0])
        values.update(overrides)
        return cls(**values)

    def replace(self, **changes) -> AStarConfig:
        """A copy with some fields changed (validated again)."""
        unknown = set(changes) - {f.name for f in fields(self)}
        if unknown:
            raise ConfigError(f"unknown field(s) {sorted(unknown)}", field=sorted(unknown)[0])
        return replace(self, **changes)

    # ------------------------------------------------------------------ resolved values
    @property
    def uses_kinematic(self) -> bool:
        """Whether the turning-radius constraint is on (``kinematic`` or a radius given)."""
        return self.kinematic or self.min_turn_radius_m is not None

    def turn_radius_for(self, resolution: float) -> float | None:
        """R_min in metres on a grid of this resolution, or None when the constraint is off."""
        if not self.uses_kinematic:
            return None
        if self.min_turn_radius_m is not None:
            return self.min_turn_radius_m
        return DEFAULT_TURN_RADIUS_CELLS * resolution

    def safety_distance_for(self, resolution: float) -> float:
        """D in metres on a grid of this resolution."""
        if self.safety_distance is not None:
            return self.safety_distance
        return DEFAULT_SAFETY_CELLS * resolution

    def to_dict(self) -> dict:
        """Plain JSON-able dict of the fields."""
        return asdict(self)
