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

from jaxnav.errors import ConfigError


class DWAParams(NamedTuple):
    """Traced DWA parameters. Every leaf is a float32 scalar (or a batch of them under vmap).

    Defaults are the paper's baseline weights (section IV.B: alpha 0.05, delta 0.2, gamma 0.1).
    """

    alpha: jax.Array  # shape=(), heading-term weight
    delta: jax.Array  # shape=(), clearance-term weight
    gamma: jax.Array  # shape=(), velocity-term weight
    safety_distance: jax.Array  # shape=(), m: clearance margin kept from obstacles
    density_factor: jax.Array  # shape=(), how strongly local obstacle density scales alpha
    goal_tolerance: jax.Array  # shape=(), m: episode succeeds within this of the goal
    key_node_switch: jax.Array  # shape=(), m: advance to the next key node within this

    @classmethod
    def default(cls, **overrides) -> DWAParams:
        values = dict(alpha=0.05, delta=0.2, gamma=0.1, safety_distance=0.3,
                      density_factor=1.0, goal_tolerance=0.3, key_node_switch=0.6)
        unknown = set(overrides) - set(values)
        if unknown:
            raise ConfigError(f"unknown parameter(s) {sorted(unknown)}; known: {sorted(values)}",
                              field=sorted(unknown)[0])
        values.update(overrides)
        return cls.from_dict(values)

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
            out[name] = x
        if out["alpha"] + out["delta"] + out["gamma"] <= 0:
            raise ConfigError("alpha, delta and gamma are all zero: nothing to score",
                              file=file, field="alpha")
        if out["goal_tolerance"] <= 0:
            raise ConfigError("must be > 0", file=file, field="goal_tolerance")
        return cls(**{k: jnp.float32(v) for k, v in out.items()})

    def to_dict(self) -> dict:
        return {k: float(v) for k, v in self._asdict().items()}


@dataclass(frozen=True)
class DWAConfig:
    """Static DWA configuration: shapes, limits and the variant's switches. Hashable.

    Limits default to the paper's (section IV.B): v_max 1.0 m/s, omega_max 20 deg/s,
    a_max 0.2 m/s^2, angular acceleration 50 deg/s^2. The standard step (DESIGN §7) is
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
    # Variant switches (traditional DWA = all False).
    heading_to_key_node: bool = True  # heading term aims at the next key node, not the goal
    density_scaled_alpha: bool = True  # alpha scaled by the local obstacle density
    predict_obstacles: bool = True  # moving obstacles extrapolated over the horizon

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool):
                continue
            if not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ConfigError(f"must be a finite number, got {v!r}", field=f.name)
        for name in ("n_v", "n_omega", "horizon", "max_obstacles"):
            v = getattr(self, name)
            if int(v) != v or v < 1:
                raise ConfigError(f"must be a positive integer, got {v}", field=name)
        for name in ("dt", "v_max", "omega_max", "a_max", "alpha_max", "robot_radius",
                     "sensor_range"):
            if getattr(self, name) <= 0:
                raise ConfigError(f"must be > 0, got {getattr(self, name)}", field=name)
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
                    predict_obstacles=False)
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
