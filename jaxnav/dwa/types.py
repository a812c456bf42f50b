"""Types shared by the DWA local planner and the episode simulator.

Split as gymnax does: numeric knobs that a sweep varies or a gradient tunes are leaves of the
traced :class:`DWAParams` pytree (vmap over them with ``in_axes=(0, ...)``); everything that fixes
an array shape or a Python branch lives in the static, hashable :class:`DWAConfig`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav.errors import ConfigError

#: How the clearance term may be normalised (``DWAConfig.normalisation``).
NORMALISATIONS = ("range", "sum")
#: How candidates are rolled out over the horizon (``DWAConfig.rollout``).
ROLLOUTS = ("constant", "ramp", "ramp_v", "ramp_omega")

#: :meth:`DWAParams.default` values (plain floats).
_DEFAULTS = dict(alpha=0.05, delta=0.2, gamma=0.1, safety_distance=0.15, density_factor=1.0,
                 goal_tolerance=0.3, key_node_switch=0.6, clearance_cap=0.15, clearance_range=0.1,
                 corner_radius=0.7, caution_speed=0.2, caution_gap=1.0, lookahead=1.0)


#: Largest value any DWAParams field may take (the step computes in float32).
PARAM_MAX = 1.0e6


def decimal_float32(x) -> float:
    """The shortest decimal that rounds to ``float32(x)``, as a Python float."""
    return float(str(np.float32(x)))


class DWAParams(NamedTuple):
    """Traced DWA parameters. Every leaf is a float32 scalar (or a batch of them under vmap).

    The scoring weights default to the paper's baseline (section IV.B: alpha 0.05, delta 0.2,
    gamma 0.1): with the clearance cap and the floored normalisation of
    :mod:`jaxnav.dwa.scoring` they steer sensibly, so :meth:`default` and :meth:`paper` share
    them. What the paper does not give is ours, each a named leaf:

    - ``safety_distance`` D, the *soft* margin: only clearance beyond D earns clearance score
      (a trajectory inside it scores 0 there but stays admissible while it can brake before the
      *hard* margin, ``DWAConfig.hard_margin``).
    - ``clearance_cap``: clearance more than this beyond D earns no more (the classic DWA cap,
      2 obstacle radii in the reference MATLAB code the paper's weights come from). Without it a
      warehouse aisle, where walls are always within the sensor range, makes every step a
      clearance contest that slow, short rollouts win: the robot stops.
    - ``clearance_range`` (m): with ``DWAConfig.normalisation = "range"`` (our default) the
      clearance term is normalised by its spread over the admissible candidates, at least this
      much: the paper's sum makes its influence depend on an arbitrary offset (plain clearance
      near 0 turns millimetres into a full-weight preference and stops the robot; shifted to stay
      positive it can no longer steer it round an obstacle).
    - ``corner_radius``: the improved DWA's velocity term peaks at the speed from which the robot
      can still slow down to turn at the next key node on an arc of about this radius
      (:func:`jaxnav.sim.rules.approach_speed`); ``caution_speed`` / ``caution_gap``: and no
      faster than this near a moving obstacle on a collision course (same function).
    """

    alpha: jax.Array  # shape=(), heading-term weight
    delta: jax.Array  # shape=(), clearance-term weight
    gamma: jax.Array  # shape=(), velocity-term weight
    safety_distance: jax.Array  # shape=(), m: soft clearance margin D (scored, not a constraint)
    density_factor: jax.Array  # shape=(), how strongly local obstacle density scales alpha
    goal_tolerance: jax.Array  # shape=(), m: episode succeeds within this of the goal
    key_node_switch: jax.Array  # shape=(), m: advance to the next key node within this
    clearance_cap: jax.Array  # shape=(), m: clearance beyond D + cap scores as D + cap
    clearance_range: jax.Array  # shape=(), m: least range dist is normalised by (see above)
    corner_radius: jax.Array  # shape=(), m: turn radius the approach speed to a corner allows
    caution_speed: jax.Array  # shape=(), m/s: speed near a moving obstacle on a collision course
    caution_gap: jax.Array  # shape=(), m: gap to it by which the robot is down to caution_speed
    lookahead: jax.Array  # shape=(), m: heading target this far along the route (0: the node)

    @classmethod
    def default(cls, **overrides) -> DWAParams:
        """Our defaults: the paper's weights, margins and knobs chosen on warehouse scenarios
        (``docs/measurements/navigation.md``)."""
        values = dict(_DEFAULTS)
        unknown = set(overrides) - set(values)
        if unknown:
            raise ConfigError(f"unknown parameter(s) {sorted(unknown)}; known: {sorted(values)}",
                              field=sorted(unknown)[0])
        values.update(overrides)
        return cls.from_dict(values)

    @classmethod
    def paper(cls, **overrides) -> DWAParams:
        """The paper's section IV.B weights (alpha 0.05, delta 0.2, gamma 0.1); the rest as
        :meth:`default`. Our defaults keep the paper's weights, so this equals :meth:`default`
        unless those change; the paper's sigma for the clearance term is
        ``DWAConfig(normalisation="sum")``."""
        return cls.default(**{"alpha": 0.05, "delta": 0.2, "gamma": 0.1, **overrides})

    @classmethod
    def from_dict(cls, values: dict, *, file=None) -> DWAParams:
        """Validate plain numbers (NaN, negative and inconsistent values are errors)."""
        missing = set(cls._fields) - set(values)
        if missing:
            raise ConfigError(f"missing parameter(s) {sorted(missing)}", file=file,
                              field=sorted(missing)[0])
        out = {}
        for name in cls._fields:
            try:
                x = float(values[name])
            except (TypeError, ValueError):
                raise ConfigError(f"must be a number, got {values[name]!r}", file=file,
                                  field=name) from None
            if not math.isfinite(x):
                raise ConfigError(f"must be finite, got {x}", file=file, field=name)
            if x < 0:
                raise ConfigError(f"must be >= 0, got {x}", file=file, field=name)
            if x > PARAM_MAX:  # float32 arithmetic: weights and metres beyond this overflow
                raise ConfigError(f"must be at most {PARAM_MAX:g}, got {x:g}", file=file,
                                  field=name)
            out[name] = x
        if out["alpha"] + out["delta"] + out["gamma"] <= 0:
            raise ConfigError("alpha, delta and gamma are all zero: nothing to score",
                              file=file, field="alpha")
        if out["goal_tolerance"] <= 0:
            raise ConfigError("must be > 0", file=file, field="goal_tolerance")
        if out["clearance_range"] <= 0:
            raise ConfigError("must be > 0", file=file, field="clearance_range")
        return cls(**{k: jnp.float32(v) for k, v in out.items()})

    def to_dict(self) -> dict:
        """The float32 values exactly, as Python floats (0.3 comes back as 0.30000001192...)."""
        return {k: float(v) for k, v in self._asdict().items()}

    def to_decimal_dict(self) -> dict:
        """Each value as the shortest decimal that rounds to its float32 (0.3 stays 0.3): what
        results and files report, so that they show the parameters as they were written."""
        return {k: decimal_float32(v) for k, v in self._asdict().items()}


@dataclass(frozen=True)
class DWAConfig:
    """Static DWA configuration: shapes, limits and the variant's switches. Hashable.

    Limits default to the paper's (section IV.B): v_max 1.0 m/s, omega_max 20 deg/s,
    a_max 0.2 m/s^2, angular acceleration 50 deg/s^2. The standard step (``jaxnav bench dwa``) is
    11 v x 21 omega = 231 candidates over a 30-step horizon at dt 0.1 s.
    """

    n_v: int = 11  # linear-velocity samples across the dynamic window
    n_omega: int = 21  # angular-velocity samples across the dynamic window
    horizon: int = 30  # rollout steps
    dt: float = 0.1  # s, rollout step and control period
    v_max: float = 1.0  # m/s
    v_min: float = 0.0  # m/s; < 0 allows reversing (used by recovery)
    omega_max: float = math.radians(20.0)  # rad/s
    a_max: float = 0.2  # m/s^2
    alpha_max: float = math.radians(50.0)  # rad/s^2, angular acceleration
    robot_radius: float = 0.3  # m
    sensor_range: float = 5.0  # m: dynamic obstacles farther than this are not seen
    max_obstacles: int = 4  # padded obstacle slots
    # Local blocked-cell fraction at which density scaling leaves alpha unchanged (improved DWA:
    # alpha_eff = alpha * exp(density_factor * (density_reference - rho))); in [0, 1].
    density_reference: float = 0.2
    # Hard margin (m) of admissibility: a candidate is admissible iff the robot can still brake
    # before the first rollout sample whose clearance is below it (and the first sample is not).
    # A margin > 0 keeps float error, the simulator's exact-vs-bound gap and sinusoidal obstacles'
    # mispredicted turns from becoming contact. Static: it fixes the admissible set, which the
    # differentiable relaxation treats as given.
    hard_margin: float = 0.05
    # Sensed obstacle discs count this much larger (m) in the DWA's clearance (predictions err;
    # the static map does not): both the hard and the soft margin hold against them with this
    # much more room. The simulator's contact check uses the true radii.
    obstacle_margin: float = 0.15
    # Obstacles are also checked against each rollout's end point over this many seconds after
    # the horizon (s; 0 = off): a robot that stops there must not stand in an obstacle's way.
    dwell_horizon: float = 3.0
    # How the clearance term is normalised over the admissible candidates: "range" (by its
    # spread, at least DWAParams.clearance_range; our default) or "sum" (by its sum, the paper's
    # sigma as for the other two terms). See jaxnav.dwa.scoring.
    normalisation: str = "range"
    # How each window candidate is rolled out over the horizon: "constant" (held, the classic
    # DWA), "ramp" (its change of speed and turn rate repeated every period, clipped to the
    # limits), "ramp_v" / "ramp_omega" (only the speed's / only the turn rate's); see
    # jaxnav.dwa.scoring.candidate_paths. The velocity term scores the speed of the rollout's
    # last period (= the candidate's own speed without a speed ramp).
    rollout: str = "constant"
    # Recovery (no admissible candidate): turn in place toward the target when the bearing error
    # exceeds this (rad), otherwise wait / evade (see jaxnav.dwa.step).
    recovery_turn_error: float = math.radians(10.0)
    # Variant switches (traditional DWA = all False).
    heading_to_key_node: bool = True  # heading term aims at the next key node, not the goal
    density_scaled_alpha: bool = True  # alpha scaled by the local obstacle density
    predict_obstacles: bool = True  # moving obstacles extrapolated over the horizon
    # Approach blind corners no faster than the robot can stop before the point where a hidden
    # side aisle meets its route (jaxnav.sim.rules.blind_corner_speed).
    blind_corner_caution: bool = True
    # Stop short of where a moving obstacle's path crosses the route ahead, outside its way,
    # until it has passed (jaxnav.sim.rules.give_way_speed): agents that give way do not then
    # freeze in front of a robot standing in their path.
    give_way: bool = True
    # A robot that has stalled in front of an agent that stopped for it steps out of that
    # agent's way, to the side of the way it last saw the agent walk
    # (jaxnav.sim.rules.step_aside_target): the agent can then go on, and so can the robot.
    step_aside: bool = True
    # The scoring terms a step weights (jaxnav.dwa.critics, registered by name), in this order.
    critics: tuple[str, ...] = ("heading", "clearance", "velocity")

    def __post_init__(self):
        if isinstance(self.critics, list):  # from a TOML or JSON table
            object.__setattr__(self, "critics", tuple(self.critics))
        if (not isinstance(self.critics, tuple) or not self.critics
                or not all(isinstance(c, str) for c in self.critics)):
            raise ConfigError(f"must be a non-empty list of critic names, got {self.critics!r}",
                              field="critics")
        if self.normalisation not in NORMALISATIONS:
            raise ConfigError(f"must be one of {list(NORMALISATIONS)}, got "
                              f"{self.normalisation!r}", field="normalisation")
        if self.rollout not in ROLLOUTS:
            raise ConfigError(f"must be one of {list(ROLLOUTS)}, got {self.rollout!r}",
                              field="rollout")
        for f in fields(self):
            v = getattr(self, f.name)
            kind = type(f.default)  # each field's type is its default's
            if kind in (str, tuple):
                continue  # checked above
            if kind is bool:
                if not isinstance(v, bool):
                    raise ConfigError(f"must be true or false, got {v!r}", field=f.name)
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ConfigError(f"must be a finite number, got {v!r}", field=f.name)
            if kind is int and not isinstance(v, int):
                raise ConfigError(f"must be a positive integer, got {v!r}", field=f.name)
            if kind is float and not isinstance(v, float):
                object.__setattr__(self, f.name, float(v))  # 25 and 25.0: one configuration
        for name in ("n_v", "n_omega", "horizon", "max_obstacles"):
            v = getattr(self, name)
            if int(v) != v or v < 1:
                raise ConfigError(f"must be a positive integer, got {v}", field=name)
        for name in ("dt", "v_max", "omega_max", "a_max", "alpha_max", "robot_radius",
                     "sensor_range"):
            if getattr(self, name) <= 0:
                raise ConfigError(f"must be > 0, got {getattr(self, name)}", field=name)
        for name in ("hard_margin", "obstacle_margin", "dwell_horizon", "recovery_turn_error"):
            if getattr(self, name) < 0:
                raise ConfigError(f"must be >= 0, got {getattr(self, name)}", field=name)
        if not 0.0 <= self.density_reference <= 1.0:
            raise ConfigError(f"must lie in [0, 1], got {self.density_reference}",
                              field="density_reference")
        if self.v_min > self.v_max:
            raise ConfigError(f"v_min {self.v_min} exceeds v_max {self.v_max}", field="v_min")

    @classmethod
    def traditional(cls, **overrides) -> DWAConfig:
        """The paper's baseline DWA: heading to the final goal, fixed alpha, obstacles seen where
        they are now."""
        base = dict(heading_to_key_node=False, density_scaled_alpha=False,
                    predict_obstacles=False, blind_corner_caution=False,
                    give_way=False, step_aside=False)
        base.update(overrides)
        return cls(**base)

    @classmethod
    def improved(cls, **overrides) -> DWAConfig:
        """The paper's improved DWA (section III) with every improvement on."""
        return cls(**overrides)

    @property
    def n_candidates(self) -> int:
        return self.n_v * self.n_omega


class RobotState(NamedTuple):
    """Unicycle state of one robot."""

    pose: jax.Array  # shape=(3,), float32: x m, y m, theta rad (atan2(dy, dx), y down the rows)
    velocity: jax.Array  # shape=(2,), float32: v m/s, omega rad/s


class StaticWorld(NamedTuple):
    """The known static map, as traced arrays (padded to a batch's common shape).

    Cells outside the real map (padding) are blocked, as is everything outside the map.
    """

    distance_field: jax.Array  # shape=(H, W), float32, m from cell centre to nearest blocked square
    occupancy: jax.Array  # shape=(H, W), bool, True = blocked
    integral_image: jax.Array  # shape=(H+1, W+1), float32, summed blocked cells
    resolution: jax.Array  # shape=(), float32, m per cell


class Obstacles(NamedTuple):
    """Dynamic obstacles (discs) as the robot senses them at one instant; padded with a mask."""

    position: jax.Array  # shape=(K, 2), float32, m
    velocity: jax.Array  # shape=(K, 2), float32, m/s (current, for prediction)
    radius: jax.Array  # shape=(K,), float32, m
    mask: jax.Array  # shape=(K,), bool: present, appeared and within sensor range


class DWAOutput(NamedTuple):
    """What one DWA step decides."""

    control: jax.Array  # shape=(2,), float32: chosen (v m/s, omega rad/s)
    index: jax.Array  # shape=(), int32: chosen candidate, -1 when recovering
    n_admissible: jax.Array  # shape=(), int32: admissible candidates this step
    recovering: jax.Array  # shape=(), bool: no admissible candidate, recovery behaviour used
    predicted_clearance: jax.Array  # shape=(), float32, m: min clearance of the chosen rollout
    # shape=(), int32: RECOVERY_MODES code (0 none, 1 turn, 2 back off, 3 wait). Optional so that
    # other controllers returning a DWAOutput need not set it (None = not reported).
    recovery_mode: jax.Array | None = None


#: Recovery behaviours, in the order of ``DWAOutput.recovery_mode`` codes.
RECOVERY_MODES = ("none", "turn", "back_off", "wait")
