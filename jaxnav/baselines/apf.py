"""Artificial potential field (APF) local controller for one robot, pure JAX (the caller jits).

The paper's A*-APF comparison (Table 1-2) is improved A* for the global path plus an APF local
planner that follows the path's key nodes. This module is that local planner, with the DWA's
signature and unicycle limits so that the two are interchangeable in the episode simulator.

**Forces** (all in the world frame, robot position ``p``, summed into ``F``):

- attractive, towards the *local goal* (the next key node; the final goal once it is the next
  node), the usual conic/quadratic combination: ``F_att = k_att * min(d, d_star) * u`` with
  ``d = |g - p|``, ``u = (g - p) / d``. Quadratic potential (force ~ distance) within
  ``attract_radius`` (``d_star``), conic (constant force ``k_att d_star``) beyond it, so a far
  node does not swamp the repulsion.
- repulsive from the static map, Khatib's FIRAS form on the robot disc's clearance
  ``rho = dist(p) - robot_radius``: ``F_rep = k_rep (1/rho - 1/rho0) / rho^2 * grad(dist)`` for
  ``rho < rho0`` (``influence``), zero beyond. ``dist`` is the bilinear interpolation of the
  world's distance field (exact at cell centres, metres to the nearest blocked square; cells off
  the map count as distance 0), so ``F_rep = -grad U_rep`` of ``U_rep = k_rep/2 (1/rho -
  1/rho0)^2`` *exactly* for the interpolated distance, and the force is continuous across cells.
  The distance field gives the *nearest* obstacle only (one wall at a time), as in grid-based APF
  implementations; in a corridor the two walls' pulls meet on the centre line.
- repulsive from every sensed dynamic obstacle ``k`` (discs): the same form with gain ``k_obs``
  and influence ``obs_influence`` on the gap at their *closest approach* within
  ``obs_lookahead`` seconds, both moving on at their current velocities: with ``dp = p - c_k``,
  ``dv = v_robot - u_k``, ``t* = clip(-dp.dv / |dv|^2, 0, obs_lookahead)``, ``q = dp + dv t*``,
  ``rho_k = |q| - r_k - robot_radius`` along ``q / |q|``. ``obs_lookahead = 0`` is the classic
  APF (repelled from where the obstacle is now); a reactive field that only sees the present
  meets the generator's head-on and crossing obstacles too late at 0.2 m/s^2.

``rho`` is floored at ``min_rho`` so that the force stays finite in (near) contact.

**From force to (v, omega)** (the unicycle constraints are the DWA's, ``DWAConfig`` limits):

- desired heading ``atan2(F_y, F_x)``, error ``e`` to the current heading;
- ``omega_des = sign(e) min(k_heading |e|, sqrt(2 alpha_max |e|), omega_max)``: proportional
  steering that can still stop turning on the bearing (the same braking law as the DWA's
  recovery);
- ``v_des = v_max * clip(F . h / (k_att d_star), 0, 1)``, ``h`` the heading unit vector: the
  force component along the heading sets the speed (full speed under the full attraction with
  nothing in the way, slower as repulsion opposes the motion or as the heading error grows; zero
  when the force points sideways or back: turn in place);
- an arrival cap, the quadratic well made consistent with the deceleration limit:
  ``v_des <= sqrt(node_speed^2 + 2 a_max max(d - key_node_switch, 0))``, so the robot reaches
  the distance at which the simulator hands over to the next key node (``DWAParams.
  key_node_switch``) at ``node_speed`` at most and can turn onto the next leg (at 0.2 m/s and
  20 deg/s the turning radius is 0.57 m; at full speed it would be 2.9 m, wider than an aisle).
  Not for the final goal: the episode ends on entering its tolerance, with no leg after it;
- a braking cap (not in Khatib's point-mass form, but needed by any reactive controller with the
  paper's 0.2 m/s^2 deceleration): ``v_des <= sqrt(2 a_max d_free)``, ``d_free`` the free
  distance along the arc about to be driven (curvature ``omega_des / v``, ``v`` the current
  speed, at least 0.05 m/s) before the disc's clearance falls below ``stop_margin`` (while
  getting closer than it already is; ``ray_samples`` points up to the braking distance at
  ``v_max``, static map and sensed obstacles where they are now). Along the heading alone, a
  robot turning at the rate limit grazed rack corners beside it;
- finally ``(v_des, omega_des)`` is clipped into the dynamic window
  (:func:`jaxnav.dwa.window_bounds`: velocity and acceleration limits over one period).

No escape from local minima, no oscillation damping beyond the steering law: those are the known
APF failure modes the comparison is about, and they show up as ``stuck`` / timed-out episodes and
as the ``cumulative_abs_domega`` metric.

Parameters (:class:`APFParams`) are a traced NamedTuple apart from :class:`DWAParams`: vmap
``apf_step`` over them to sweep. The simulator's controller signature is fixed (that of
``dwa_step``), so a pipeline uses an :class:`APFController`, a hashable callable holding plain
float parameters (equal parameters share one compilation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxnav.dwa.dynamics import chord_xy, rollout, wrap_angle
from jaxnav.dwa.scoring import clearance_at, sample_times
from jaxnav.dwa.types import DWAConfig, DWAOutput, DWAParams, Obstacles, RobotState, StaticWorld
from jaxnav.dwa.window import clip_to_window, window_bounds
from jaxnav.errors import ConfigError

#: Squared distances below this (m^2) count as zero for directions.
_TINY2 = 1.0e-12
#: Masked obstacle slots are parked this far away (m).
_FAR = 1.0e6
#: m/s: below this speed the braking-cap arc is that of this speed (a turn in place would make
#: its curvature infinite).
_ARC_MIN_SPEED = 0.05


class APFParams(NamedTuple):
    """Traced APF parameters; every leaf a float32 scalar (or a batch of them under vmap).

    Defaults (:meth:`default`, :data:`DEFAULTS`), tuned by hand on generated warehouses
    (``generate_scenarios("warehouse", 16, seed)`` for seeds 0-2: 24 x 24 m, 2 m aisles, 0.3 m
    robot, the paper's limits) and checked on open rooms. Forces are in units of the full
    attraction ``k_att * attract_radius`` = 1:

    - ``k_att`` 1.0: sets the force scale only (speed is normalised by ``k_att * d_star``);
    - ``attract_radius`` 1.0 m: quadratic within a metre of the node, conic beyond;
    - ``k_rep`` 0.02, ``influence`` 0.8 m: a 2 m aisle's centre line (0.7 m clearance) feels 0.007
      from each wall, 0.3 m clearance 0.46, 0.15 m 4.8: the wall wins only near contact, so the
      robot is not pushed off a key-node segment that A* already kept clear (stronger or wider,
      e.g. 0.05 / 1.0 m, cost a third of the successes: the robot hovers at key nodes near racks);
    - ``k_obs`` 0.1, ``obs_influence`` 1.5 m, ``obs_lookahead`` 3 s: moving discs are avoided
      earlier and harder than walls (0.53 at a 0.5 m gap, 5.3 at 0.25 m); the lookahead is
      what avoids most collisions with crossing obstacles (0 s, the classic field, collided
      in 11 of 16 episodes where 3 s collided in 6 on seed 0);
    - ``k_heading`` 1.5 rad/s per rad: saturates at 20 deg/s beyond 13 deg of error;
    - ``node_speed`` 0.2 m/s: 0.3 m/s overshot corners into racks more often;
    - ``stop_margin`` 0.05 m: the braking cap keeps this much clearance;
    - ``min_rho`` 0.02 m: the force's floor distance.
    """

    k_att: jax.Array  # shape=(), attractive gain (force units per m)
    attract_radius: jax.Array  # shape=(), m: quadratic within, conic beyond (d_star)
    k_rep: jax.Array  # shape=(), static repulsive gain (force units m^3)
    influence: jax.Array  # shape=(), m: static repulsion acts within this clearance (rho0)
    k_obs: jax.Array  # shape=(), dynamic-obstacle repulsive gain (force units m^3)
    obs_influence: jax.Array  # shape=(), m: obstacle repulsion acts within this gap
    obs_lookahead: jax.Array  # shape=(), s: obstacles repel from their closest approach within
    #                          this time (0 = from where they are now, the classic APF)
    k_heading: jax.Array  # shape=(), 1/s: turn rate per rad of heading error
    node_speed: jax.Array  # shape=(), m/s: speed cap on arriving at the local goal
    stop_margin: jax.Array  # shape=(), m: clearance the braking cap keeps
    min_rho: jax.Array  # shape=(), m: clearance floor in the repulsive formula

    @classmethod
    def default(cls, **overrides) -> APFParams:
        values = dict(DEFAULTS)
        unknown = set(overrides) - set(values)
        if unknown:
            raise ConfigError(f"unknown APF parameter(s) {sorted(unknown)}; known: "
                              f"{sorted(values)}", field=min(unknown))
        values.update(overrides)
        return cls.from_dict(values)

    @classmethod
    def from_dict(cls, values: dict) -> APFParams:
        """Validated float32 parameters from plain numbers (all finite; gains >= 0; lengths > 0)."""
        out = {}
        for name in cls._fields:
            if name not in values:
                raise ConfigError("missing APF parameter", field=name)
            try:
                x = float(values[name])
            except (TypeError, ValueError):
                raise ConfigError(f"must be a number, got {values[name]!r}", field=name) from None
            if not math.isfinite(x) or x < 0:
                raise ConfigError(f"must be a finite number >= 0, got {x}", field=name)
            if name in ("attract_radius", "influence", "obs_influence", "min_rho") and x <= 0:
                raise ConfigError(f"must be > 0, got {x}", field=name)
            out[name] = x
        return cls(**{k: jnp.float32(v) for k, v in out.items()})

    def to_dict(self) -> dict:
        return {k: float(v) for k, v in self._asdict().items()}


#: Default APF parameters as plain floats (see :class:`APFParams` for why these values).
DEFAULTS = {"k_att": 1.0, "attract_radius": 1.0, "k_rep": 0.02, "influence": 0.8, "k_obs": 0.1,
            "obs_influence": 1.5, "obs_lookahead": 3.0, "k_heading": 1.5, "node_speed": 0.2,
            "stop_margin": 0.05, "min_rho": 0.02}


class APFForces(NamedTuple):
    """The force terms at one position, shape=(2,) each, float32 (world frame, force units)."""

    attractive: jax.Array
    static: jax.Array  # repulsion from the static map
    dynamic: jax.Array  # repulsion from the sensed obstacles (summed)
    total: jax.Array


# ------------------------------------------------------------------------------ distance
def interpolated_distance(xy: jax.Array, world: StaticWorld) -> tuple[jax.Array, jax.Array]:
    """Bilinear interpolation of the distance field at ``xy`` and its gradient.

    Args:
        xy: shape=(..., 2), m.
        world: the static map; cells off the array count as distance 0 (blocked).

    Returns:
        ``(dist, grad)``: shape=(...) m and shape=(..., 2) (dimensionless, |grad| <= ~1).
    """
    df = world.distance_field
    h, w = df.shape
    res = world.resolution
    gx = xy[..., 0] / res - 0.5  # cell units, centres at integers
    gy = xy[..., 1] / res - 0.5
    x0 = jnp.floor(gx)
    y0 = jnp.floor(gy)
    fx = gx - x0
    fy = gy - y0
    x0i = x0.astype(jnp.int32)
    y0i = y0.astype(jnp.int32)

    def at(ix, iy):
        inside = (ix >= 0) & (ix < w) & (iy >= 0) & (iy < h)
        val = df[jnp.clip(iy, 0, h - 1), jnp.clip(ix, 0, w - 1)]
        return jnp.where(inside, val, 0.0)

    d00 = at(x0i, y0i)
    d10 = at(x0i + 1, y0i)
    d01 = at(x0i, y0i + 1)
    d11 = at(x0i + 1, y0i + 1)
    dist = ((1 - fx) * (1 - fy) * d00 + fx * (1 - fy) * d10 + (1 - fx) * fy * d01
            + fx * fy * d11)
    ddx = ((1 - fy) * (d10 - d00) + fy * (d11 - d01)) / res
    ddy = ((1 - fx) * (d01 - d00) + fx * (d11 - d10)) / res
    return dist, jnp.stack([ddx, ddy], axis=-1)


def _khatib(rho, k, rho0, min_rho):
    """Magnitude ``k (1/rho - 1/rho0) / rho^2`` for ``rho < rho0``, else 0 (rho floored)."""
    r = jnp.maximum(rho, min_rho)
    return jnp.where(rho < rho0, k * (1.0 / r - 1.0 / rho0) / (r * r), 0.0)


def _unit(d):
    """``d / |d|`` (shape=(..., 2)) and ``|d|``; zero direction at zero."""
    n2 = jnp.sum(d * d, axis=-1)
    ok = n2 > _TINY2
    n = jnp.sqrt(jnp.where(ok, n2, 1.0))
    return jnp.where(ok[..., None], d / n[..., None], 0.0), jnp.where(ok, n, 0.0)


# ------------------------------------------------------------------------------ forces
def apf_forces(apf: APFParams, config: DWAConfig, xy: jax.Array, local_goal: jax.Array,
               world: StaticWorld, obstacles: Obstacles,
               robot_velocity: jax.Array | None = None) -> APFForces:
    """Attractive and repulsive forces at position ``xy`` (shape=(2,), m); see the module
    docstring for the formulas. ``config`` gives the robot radius; ``robot_velocity``
    (shape=(2,), m/s, world frame; None = standing) the robot's motion for the obstacles'
    closest approach."""
    xy = jnp.asarray(xy, jnp.float32)
    if robot_velocity is None:
        robot_velocity = jnp.zeros(2, jnp.float32)
    to_goal, d_goal = _unit(jnp.asarray(local_goal, jnp.float32) - xy)
    f_att = apf.k_att * jnp.minimum(d_goal, apf.attract_radius) * to_goal

    dist, grad = interpolated_distance(xy, world)
    rho = dist - config.robot_radius
    f_static = _khatib(rho, apf.k_rep, apf.influence, apf.min_rho) * grad

    m = obstacles.mask
    pos = jnp.where(m[:, None], jnp.asarray(obstacles.position, jnp.float32), _FAR)
    vel = jnp.where(m[:, None], jnp.asarray(obstacles.velocity, jnp.float32), 0.0)
    # Closest approach within the lookahead, both moving at their current velocities.
    dp = xy[None, :] - pos  # shape=(K, 2), m
    dv = jnp.asarray(robot_velocity, jnp.float32)[None, :] - vel  # shape=(K, 2), m/s
    t_star = jnp.clip(-jnp.sum(dp * dv, axis=-1) / (jnp.sum(dv * dv, axis=-1) + 1e-9),
                      0.0, apf.obs_lookahead)
    away, gap_c = _unit(dp + dv * t_star[:, None])  # (K, 2), (K,)
    rho_k = gap_c - jnp.asarray(obstacles.radius, jnp.float32) - config.robot_radius
    mag = jnp.where(m, _khatib(rho_k, apf.k_obs, apf.obs_influence, apf.min_rho), 0.0)
    f_dyn = jnp.sum(mag[:, None] * away, axis=0)
    return APFForces(f_att, f_static, f_dyn, f_att + f_static + f_dyn)


def _free_distance(apf: APFParams, config: DWAConfig, pose, curvature, world, obstacles,
                   n: int):
    """Free distance (m) along the arc of ``curvature`` (1/m) from ``pose`` before the disc's
    clearance drops below ``stop_margin`` while decreasing; ``inf`` when the arc (as long as the
    braking distance at v_max) is clear."""
    reach = config.v_max ** 2 / (2.0 * config.a_max) + config.v_max * config.dt
    s = jnp.linspace(0.0, reach, n + 1, dtype=jnp.float32)  # shape=(n+1,), m
    cx, cy = chord_xy(pose[2], curvature, s)  # arc length plays the time at unit speed
    px = pose[0] + cx
    py = pose[1] + cy
    dist, _ = interpolated_distance(jnp.stack([px, py], axis=-1), world)
    pos = jnp.where(obstacles.mask[:, None], jnp.asarray(obstacles.position, jnp.float32), _FAR)
    rad = jnp.where(obstacles.mask, jnp.asarray(obstacles.radius, jnp.float32), 0.0)
    gaps = jnp.sqrt((px[:, None] - pos[None, :, 0]) ** 2 + (py[:, None] - pos[None, :, 1]) ** 2
                    + _TINY2) - rad[None, :]  # shape=(n+1, K)
    c = jnp.minimum(dist, jnp.min(gaps, axis=1)) - config.robot_radius
    # A sample blocks when it is inside the margin and closer than the robot is now (driving
    # along a wall inside the margin is allowed; driving into it is not).
    blocked = (c[1:] < apf.stop_margin) & (c[1:] < c[0] - 1e-3)
    first = jnp.argmax(blocked)
    return jnp.where(jnp.any(blocked), s[first], jnp.inf)  # the last clear sample


def apf_control(apf: APFParams, config: DWAConfig, state: RobotState, local_goal: jax.Array,
                world: StaticWorld, obstacles: Obstacles, switch_distance: jax.Array = 0.0,
                final: jax.Array = False, ray_samples: int = 16):
    """The APF's control and the forces it came from.

    Args:
        apf, config, state, local_goal, world, obstacles: as :func:`apf_step`.
        switch_distance: m, where the arrival cap reaches ``node_speed`` (the simulator's
            ``key_node_switch``; 0 = at the node).
        final: shape=(), bool: ``local_goal`` is the final goal (no arrival cap: the episode
            ends on entering the goal tolerance, there is no next leg to turn onto).
        ray_samples: static number of samples of the braking-cap ray.

    Returns:
        ``(control, forces)``: shape=(2,) ``(v m/s, omega rad/s)`` inside the dynamic window, and
        the :class:`APFForces` at the robot's position.
    """
    pose = jnp.asarray(state.pose, jnp.float32)
    h = jnp.stack([jnp.cos(pose[2]), jnp.sin(pose[2])])
    v_now = jnp.asarray(state.velocity, jnp.float32)[0]
    forces = apf_forces(apf, config, pose[:2], local_goal, world, obstacles, v_now * h)
    f = forces.total
    fnorm2 = jnp.sum(f * f)
    has = fnorm2 > _TINY2
    bearing = jnp.arctan2(jnp.where(has, f[1], 0.0), jnp.where(has, f[0], 1.0))
    err = jnp.where(has, wrap_angle(bearing - pose[2]), 0.0)
    mag = jnp.abs(err)
    rate = jnp.minimum(jnp.minimum(apf.k_heading * mag, config.omega_max),
                       jnp.sqrt(2.0 * config.alpha_max * mag + 1e-12))
    omega = jnp.sign(err) * rate
    along = f[0] * h[0] + f[1] * h[1]  # (a dot product would depend on the batch place)
    v = config.v_max * jnp.clip(along / (apf.k_att * apf.attract_radius + 1e-12), 0.0, 1.0)
    # Arrive at the node no faster than node_speed, decelerating at a_max from switch_distance
    # out (where the simulator hands over to the next node).
    d_goal = jnp.sqrt(jnp.sum((jnp.asarray(local_goal, jnp.float32) - pose[:2]) ** 2))
    v_arrive = jnp.sqrt(apf.node_speed ** 2 + 2.0 * config.a_max
                        * jnp.maximum(d_goal - switch_distance, 0.0))
    v = jnp.where(final, v, jnp.minimum(v, v_arrive))
    # The arc the robot is about to drive: its speed now, the turn rate it asks for.
    curvature = omega / jnp.maximum(v_now, _ARC_MIN_SPEED)
    d_free = _free_distance(apf, config, pose, curvature, world, obstacles, ray_samples)
    v = jnp.minimum(v, jnp.sqrt(2.0 * config.a_max * jnp.minimum(d_free, 1e6)))
    control = clip_to_window(jnp.stack([v, omega]), window_bounds(state.velocity, config))
    return control, forces


def apf_step(apf: APFParams, params: DWAParams, config: DWAConfig, state: RobotState,
             local_goal: jax.Array, goal: jax.Array, world: StaticWorld,
             obstacles: Obstacles) -> DWAOutput:
    """One APF control step; the arguments after ``apf`` are :func:`jaxnav.dwa.dwa_step`'s.

    Of ``params`` only ``key_node_switch`` is used (the arrival cap); the field attracts to
    ``local_goal`` (the next key node, which is the goal at the end of the route), and ``goal``
    only tells whether that node is the last one (no arrival cap there). ``config`` (static) supplies the robot radius, limits, ``dt`` and ``horizon``.
    ``apf`` is traced: ``jax.vmap(apf_step, in_axes=(0, None, ...))`` sweeps it.

    Returns :class:`DWAOutput` with ``index`` 0, ``n_admissible`` 1, ``recovering`` False and
    ``predicted_clearance`` the minimum clearance (m) of holding the control over the horizon.
    """
    final = jnp.all(jnp.asarray(local_goal, jnp.float32) == jnp.asarray(goal, jnp.float32))
    control, _ = apf_control(apf, config, state, local_goal, world, obstacles,
                             params.key_node_switch, final)
    path = rollout(jnp.asarray(state.pose, jnp.float32), control[0], control[1], config.dt,
                   config.horizon)
    times = sample_times(config.dt, config.horizon)
    predicted = jnp.min(clearance_at(path[:, 0], path[:, 1], times, config, world, obstacles))
    return DWAOutput(control=control.astype(jnp.float32), index=jnp.int32(0),
                     n_admissible=jnp.int32(1), recovering=jnp.bool_(False),
                     predicted_clearance=predicted.astype(jnp.float32))


@dataclass(frozen=True)
class APFController:
    """:func:`apf_step` with fixed parameters, callable with ``dwa_step``'s signature.

    Hashable and compared by value (a static part of ``SimOptions``): controllers with equal
    parameters share compilations. Build with :func:`apf_controller`.
    """

    values: tuple[tuple[str, float], ...] = tuple((k, DEFAULTS[k]) for k in APFParams._fields)

    @property
    def params(self) -> APFParams:
        return APFParams.from_dict(dict(self.values))

    def __call__(self, params: DWAParams, config: DWAConfig, state: RobotState,
                 local_goal: jax.Array, goal: jax.Array, world: StaticWorld,
                 obstacles: Obstacles) -> DWAOutput:
        return apf_step(self.params, params, config, state, local_goal, goal, world, obstacles)


def apf_controller(**overrides) -> APFController:
    """An :class:`APFController` with the defaults and ``overrides`` (validated)."""
    APFParams.default(**overrides)  # validates
    values = {**DEFAULTS, **{k: float(v) for k, v in overrides.items()}}
    return APFController(tuple((k, values[k]) for k in APFParams._fields))
