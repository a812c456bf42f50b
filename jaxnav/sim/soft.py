"""A differentiable relaxation of the episode, for gradient tuning of the DWA parameters.

The hard episode (:mod:`jaxnav.sim.driver`) picks the admissible argmax at every step and ends
at the first contact or at the goal: piecewise constant in the parameters, so its gradient is
zero almost everywhere. This module keeps the simulator's step and replaces the three
non-smooth parts (all choices below are static :class:`SoftOptions` or traced arguments):

**Soft selection** (:func:`soft_dwa_step`). The DWA's scores come from the same public pieces
as the hard planner (``candidate_geometry`` + ``combine_scores``); instead of the argmax the
controller applies the expected control ``u = sum_i p_i u_i`` with

    p = softmax((score - max score) / (temperature * spread))     over admissible candidates,

``spread`` the standard deviation of the admissible scores. Measuring the temperature in units of
the spread makes the relaxation, like the argmax, invariant to scaling alpha, delta and gamma
together (an absolute temperature would let the optimiser sharpen the softmax by inflating the
weights), and gives one temperature scale for every map: ``temperature -> 0`` is the hard
planner, ``1`` averages over the better half of the window. Inadmissible candidates get
probability 0 (the hard constraint stays hard); with none admissible the DWA's own recovery
control is used, as in :func:`jaxnav.dwa.dwa_step`.

**No hard ending.** The episode runs the simulator's :func:`jaxnav.sim.sim_step` with the soft
controller for the full ``max_steps`` and without its done-masking (the robot keeps driving after
a contact or past the goal; the DWA brakes and recovers in front of walls). Ending is smooth
instead, from the running minima the simulator keeps:

- ``C_k = sigmoid(-m_k / contact_softness_m)``, ``m_k`` the minimum disc clearance (exact, the
  simulator's) up to step ``k``: the probability that a contact has happened by step ``k``;
- ``R_k = sigmoid((tol - g_k) / goal_softness_m)``, ``g_k`` the closest approach to the goal so
  far, ``tol`` the goal tolerance: the probability that the goal has been reached by step ``k``.

Both are monotone; beyond the episode's own step limit they are frozen (timeout). With
``alive_k = (1 - R_k) (1 - C_k)`` and a step that does both counting as a collision, as in the
hard simulator:

    success   = R_0 (1 - C_0) + sum_k (R_k - R_{k-1}) (1 - C_k)
    collision = C_0           + sum_k (C_k - C_{k-1}) (1 - R_{k-1})
    timeout   = alive_T          (the three sum to 1)
    travel_time = dt * sum_{k >= 1} alive_{k-1}     (over the episode's step limit)

and every "value at the end of the episode" metric (minimum clearance, goal distance, remaining
route) is its expectation over the ending step, ``sum_k (alive_{k-1} - alive_k) x_k + alive_T
x_T``. ``path_length`` and ``turn_angle_deg`` accumulate ``alive_{k-1}`` times the step's value.

**Shaping terms** (optional, for the loss): ``remaining_route`` (m, expected at the end; route =
distance to the current key node plus the rest of the key-node polyline, as the simulator's stuck
detector measures progress) gives a gradient towards the goal long before the goal sigmoid is
reached; ``clearance_penalty`` = ``sum_k alive_{k-1} softplus((margin - c_k) / s) s / K`` (m, a
time average over the step limit K of the current clearance ``c_k`` falling below
``clearance_margin_m``).

**What stays discrete**: the key-node index (switching is a step change of the heading target),
the admissible set, a reactive route agent's hold decision (the simulator's yield rule, taken on
the soft robot's pose: the agents move as they would for that robot, with no gradient through
the decision), the distance-field lookups of the DWA's clearance bound and the local-density
square. The soft episode is therefore smooth only between such events; gradients are finite
everywhere (checked against central differences in a smooth regime in
``tests/test_gradient_soft.py``). ``key_node_switch`` and ``goal_tolerance`` receive gradients
only through the soft goal; the tuner keeps them fixed.

**Gradient through the candidate geometry** (``SoftOptions.geometry_gradient``): ``"full"`` is
the exact derivative of the soft episode (the next candidates depend on where the last control
took the robot); ``"no_clearance"`` drops the part through the DWA's clearance lower bound
(a nearest-cell-centre lookup whose derivative points to cell centres, not away from walls);
``"none"`` freezes the candidates (the open-loop derivative). The two approximations are biased
but cheaper and less noisy; "full" is the default and what the finite-difference test checks.

Memory: every control step is wrapped in :func:`jax.checkpoint` (``remat``), so reverse mode keeps
one small carry per step and recomputes the step's candidate rollouts on the way back (about one
extra forward pass) instead of storing ``n_candidates x horizon`` arrays per step.

Written for one episode (``vmap`` outside); the library never jits. Temperature is traced (annealing
does not recompile); :class:`SoftOptions`, ``config`` and ``max_steps`` are static.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxnav.dwa.types import DWAConfig, DWAOutput, DWAParams, Obstacles, RobotState, StaticWorld
from jaxnav.errors import ConfigError
from jaxnav.sim.route_following import safe_norm
from jaxnav.sim.step import init_carry, sim_step
from jaxnav.sim.types import EpisodeBatch, SimOptions

GEOMETRY_GRADIENTS = ("full", "no_clearance", "none")

#: Objective metrics (jaxnav.sweep.config.EPISODE_METRICS) that the soft episode relaxes. The
#: others (stuck, no_path, truncated, recovering_steps, max_stall_s, plan_*, key_nodes) are
#: constant in the relaxation: they weigh in the hard evaluation but give no gradient.
SOFT_METRICS = ("success", "collision", "timeout", "travel_time", "steps", "path_length",
                "min_clearance", "min_static_clearance", "min_obstacle_clearance",
                "final_goal_distance", "turn_angle_deg")


@dataclass(frozen=True)
class SoftOptions:
    """Static options of the relaxation (hashable)."""

    contact_softness_m: float = 0.05  # m: width of the contact sigmoid C = sigmoid(-m / s)
    goal_softness_m: float = 0.1  # m: width of the goal sigmoid R = sigmoid((tol - g) / s)
    clearance_margin_m: float = 0.1  # m: clearance below which clearance_penalty grows
    clearance_penalty: bool = True  # compute clearance_penalty (one extra clearance per step)
    geometry_gradient: str = "full"  # "full" | "no_clearance" | "none" (module docstring)
    remat: bool = True  # jax.checkpoint every control step
    key_node_advances: int = 2  # as SimOptions.key_node_advances
    # The state freezes once the probability that the episode is still running drops below this
    # (0 = never): the rest of the run has no weight (module docstring).
    freeze_below: float = 1e-3
    # Backward-only damping of the closed loop: each control step multiplies the derivative
    # carried by the robot state (pose, velocity) by this factor; 1 = the exact derivative. The
    # forward run is unchanged. Closed-loop derivatives grow roughly geometrically with the
    # number of steps (about 4 % per step on warehouse episodes); a decay below 1 keeps the
    # local, per-decision part and forgets influence older than ~1 / (1 - decay) steps.
    gradient_decay: float = 1.0
    # Backward-only guard: the derivative carried by the robot state from one step to the one
    # before is clipped to this norm (0 = never), and non-finite entries are zeroed. At an exact
    # tie of two mirror candidates (a robot at rest facing away from its target) the softmax
    # averages them into an unstable equilibrium whose derivative is ~1 / temperature per step;
    # compounded over steps it overflows. Below the bound the derivative is exact.
    cotangent_clip: float = 100.0

    def __post_init__(self):
        for name in ("contact_softness_m", "goal_softness_m"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise ConfigError(f"must be a finite number > 0, got {v!r}", field=name)
        v = self.gradient_decay
        if not isinstance(v, (int, float)) or not 0.0 <= v <= 1.0:
            raise ConfigError(f"must lie in [0, 1], got {v!r}", field="gradient_decay")
        v = self.cotangent_clip
        if not isinstance(v, (int, float)) or not v >= 0:
            raise ConfigError(f"must be a number >= 0, got {v!r}", field="cotangent_clip")
        v = self.freeze_below
        if not isinstance(v, (int, float)) or not 0.0 <= v < 1.0:
            raise ConfigError(f"must lie in [0, 1), got {v!r}", field="freeze_below")
        v = self.clearance_margin_m
        if not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ConfigError(f"must be a finite number, got {v!r}", field="clearance_margin_m")
        if self.geometry_gradient not in GEOMETRY_GRADIENTS:
            raise ConfigError(f"must be one of {', '.join(GEOMETRY_GRADIENTS)}, got "
                              f"{self.geometry_gradient!r}", field="geometry_gradient")
        if not isinstance(self.key_node_advances, int) or self.key_node_advances < 1:
            raise ConfigError(f"must be a positive integer, got {self.key_node_advances!r}",
                              field="key_node_advances")


class SoftEpisodeOutput(NamedTuple):
    """Relaxed per-episode metrics (module docstring), each shape=() float32 (batched: leading
    axes as the inputs'). Probabilities sum to 1: ``success + collision + timeout``."""

    success: jax.Array  # probability of reaching the goal without contact
    collision: jax.Array  # probability of a contact first
    timeout: jax.Array  # probability of neither by the step limit
    travel_time: jax.Array  # s, expected time until the episode ends
    path_length: jax.Array  # m, expected distance driven until the end
    min_clearance: jax.Array  # m, expected minimum disc clearance at the end
    min_static_clearance: jax.Array  # m
    min_obstacle_clearance: jax.Array  # m; NaN when no obstacle was ever present
    final_goal_distance: jax.Array  # m, expected distance to the goal at the end
    turn_angle_deg: jax.Array  # deg, expected cumulative |omega| dt until the end
    remaining_route: jax.Array  # m, expected remaining route at the end (shaping)
    route_length: jax.Array  # m, remaining route at t = 0 (constant: normalises the above)
    remaining_fraction: jax.Array  # remaining_route / route_length (0 for a zero-length route)
    clearance_penalty: jax.Array  # m, time-averaged softplus of margin - clearance (shaping)
    steps: jax.Array  # expected control steps until the end (travel_time / dt)
    trajectory: jax.Array | None  # shape=(max_steps+1, 6): t, x, y, theta, v, omega (soft run)
    end_weight: jax.Array | None  # shape=(max_steps+1,): probability the episode ends at row k


# ------------------------------------------------------------------------------ soft selection
def soft_probabilities(score: jax.Array, admissible: jax.Array,
                       temperature: jax.Array) -> jax.Array:
    """Selection probabilities over N candidates, shape=(N,), float32; zero where inadmissible.

    ``softmax((score - max) / (temperature * spread))`` over the admissible candidates, ``spread``
    = the standard deviation of their scores (1 when it is below 1e-12 or fewer than two are
    admissible, where the choice is forced anyway). With none admissible the result is uniform
    (callers use recovery then).
    """
    score = jnp.asarray(score, jnp.float32)
    adm = jnp.asarray(admissible, bool)
    n = jnp.maximum(jnp.sum(adm.astype(jnp.float32)), 1.0)
    mean = jnp.sum(jnp.where(adm, score, 0.0)) / n
    var = jnp.sum(jnp.where(adm, (score - mean) ** 2, 0.0)) / n
    ok = var > 1e-24
    spread = jnp.where(ok, jnp.sqrt(jnp.where(ok, var, 1.0)), 1.0)
    # Softmax is shift-invariant, so the shift carries no gradient.
    top = jax.lax.stop_gradient(jnp.max(jnp.where(adm, score, -jnp.inf)))
    top = jnp.where(jnp.isfinite(top), top, 0.0)
    logits = jnp.where(adm, (score - top) / (temperature * spread), -1e30)
    return jax.nn.softmax(logits)


def _geometry_for_gradients(config: DWAConfig, state: RobotState, target: jax.Array,
                            world: StaticWorld, obstacles: Obstacles, with_clearance: bool,
                            speed_limit=None):
    """The smooth fields of :func:`jaxnav.dwa.candidate_geometry` (controls, heading, velocity
    and, with ``with_clearance``, the horizon-minimum clearance), recomputed from the same public
    pieces with plain reductions so that reverse mode can go through them (the DWA's fused
    variadic reduce has no derivative rule). Same formulas, so the values agree; only their
    derivatives are used (see :func:`soft_dwa_step`)."""
    from jaxnav.dwa.scoring import (
        candidate_paths,
        clearance_at,
        heading_direction_term,
        sample_times,
        velocity_term,
    )
    nv, nw, steps, dt = config.n_v, config.n_omega, config.horizon, config.dt
    times = sample_times(dt, steps)  # shape=(T,), s
    paths = candidate_paths(config, state)
    vs, ws, px, py = paths.vs, paths.ws, paths.px, paths.py  # px, py: shape=(nv, nw, T), m
    n = nv * nw
    controls = jnp.stack([jnp.broadcast_to(vs[:, None], (nv, nw)),
                          jnp.broadcast_to(ws[None, :], (nv, nw))], axis=-1).reshape(n, 2)
    end_theta = paths.theta[None, :, -1]  # shape=(1, nw): one cosine and sine per turn rate
    heading = heading_direction_term(px[:, :, -1], py[:, :, -1], jnp.cos(end_theta),
                                     jnp.sin(end_theta), target).reshape(n)
    v_end = jnp.repeat(paths.v_end, nw)
    if speed_limit is None:
        velocity = velocity_term(v_end, config)
    else:
        velocity = velocity_term(v_end, config, speed_limit)
    clearance = None
    if with_clearance:
        c = clearance_at(px, py, times, config, world, obstacles)  # shape=(nv, nw, T), m
        clearance = jnp.min(c, axis=-1).reshape(n)
    return controls, heading, velocity, clearance


def soft_dwa_step(params: DWAParams, config: DWAConfig, state: RobotState, local_goal: jax.Array,
                  goal: jax.Array, world: StaticWorld, obstacles: Obstacles,
                  temperature: jax.Array, geometry_gradient: str = "full",
                  speed_limit: jax.Array | None = None) -> DWAOutput:
    """:func:`jaxnav.dwa.dwa_step` with the argmax replaced by the expected control under
    :func:`soft_probabilities` (same arguments, plus the traced ``temperature`` > 0;
    ``speed_limit`` as ``dwa_step``'s, passed on to the candidate geometry when given).

    Values are exactly the DWA's: the candidate geometry is :func:`jaxnav.dwa.candidate_geometry`
    evaluated on the (gradient-stopped) state. Derivatives with respect to the state come from
    a recomputation of its smooth fields (``x + (x' - stop_gradient(x'))``), as
    ``geometry_gradient`` selects (module docstring).

    Returns a :class:`jaxnav.dwa.DWAOutput` whose ``control`` is the expected ``(v, omega)``,
    ``index`` the most probable candidate (-1 in recovery) and ``predicted_clearance`` the
    expected minimum clearance of the rollouts (m).
    """
    from jaxnav import dwa
    from jaxnav.dwa import candidate_geometry, combine_scores
    from jaxnav.dwa.scoring import heading_target
    from jaxnav.dwa.window import clip_to_window, window_bounds

    target = heading_target(config, local_goal, goal)
    sg = jax.lax.stop_gradient
    # The reference speed is taken as given, like the key node (no derivative through it: the
    # simulator derives it from the route's corners, with divisions that are infinite on straight
    # legs and whose derivatives would be NaN).
    speed_limit = None if speed_limit is None else sg(speed_limit)
    extra = () if speed_limit is None else (speed_limit,)
    geometry = candidate_geometry(config, sg(state), sg(target), world, sg(obstacles), *extra)
    if geometry_gradient != "none":
        full = geometry_gradient == "full"
        controls, heading, velocity, clearance = _geometry_for_gradients(
            config, state, target, world, obstacles, with_clearance=full,
            speed_limit=speed_limit)

        def through(value, twin):
            return value + (twin - sg(twin))

        geometry = geometry._replace(controls=through(geometry.controls, controls),
                                     heading=through(geometry.heading, heading),
                                     velocity=through(geometry.velocity, velocity))
        if full:
            geometry = geometry._replace(clearance=through(geometry.clearance, clearance))
    scores = combine_scores(params, config, geometry)
    p = soft_probabilities(scores.score, geometry.admissible, temperature)
    expected = jnp.sum(p[:, None] * geometry.controls, axis=0)  # shape=(2,)
    recovering = scores.n_admissible == 0
    mode = None
    if hasattr(dwa, "recovery"):  # the DWA's recovery behaviour, given this step's candidates
        r = dwa.recovery(config, state, target, world, obstacles, geometry)
        rec, rec_clearance, mode = r.control, r.clearance, r.mode
    else:
        rec, rec_clearance = dwa.recovery_control(config, state, target, world, obstacles)
    control = jnp.where(recovering, rec, expected)
    control = clip_to_window(control, window_bounds(state.velocity, config))
    clearance = jnp.sum(p * jnp.where(geometry.admissible, geometry.clearance, 0.0))
    idx = jnp.argmax(p).astype(jnp.int32)
    out = DWAOutput(control=control, index=jnp.where(recovering, -1, idx).astype(jnp.int32),
                    n_admissible=scores.n_admissible, recovering=recovering,
                    predicted_clearance=jnp.where(recovering, rec_clearance, clearance))
    if mode is not None and "recovery_mode" in DWAOutput._fields:
        out = out._replace(recovery_mode=jnp.where(recovering, mode, 0).astype(jnp.int32))
    return out


# ------------------------------------------------------------------------------ the episode
@functools.partial(jax.custom_vjp, nondiff_argnums=(1,))
def _clip_cotangent(tree, max_norm: float):
    """Identity; on the way back the cotangent of ``tree`` is clipped to norm ``max_norm`` and
    its non-finite entries are zeroed (:attr:`SoftOptions.cotangent_clip`)."""
    return tree


def _clip_fwd(tree, max_norm):
    return tree, None


def _clip_bwd(max_norm, _, g):
    g = jax.tree.map(lambda x: jnp.where(jnp.isfinite(x), x, 0.0), g)
    norm = jnp.sqrt(sum(jnp.sum(x * x) for x in jax.tree.leaves(g)))
    scale = jnp.where(norm > max_norm, max_norm / jnp.maximum(norm, 1e-30), 1.0)
    return (jax.tree.map(lambda x: x * scale, g),)


_clip_cotangent.defvjp(_clip_fwd, _clip_bwd)


def _remaining_route(xy, key_index, nodes, n):
    """Distance (m) to key node ``key_index`` plus the polyline from it to node ``n - 1``."""
    m = nodes.shape[0]
    seg = safe_norm(nodes[1:] - nodes[:-1])  # shape=(M-1,)
    j = jnp.arange(m - 1)
    rest = jnp.sum(jnp.where((j >= key_index) & (j < n - 1), seg, 0.0))
    return safe_norm(xy - nodes[key_index]) + rest


def _current_clearance(xy, t, episode: EpisodeBatch, agents, dt):
    """Exact disc clearance (m) at ``xy`` and time ``t``: static squares and present discs (the
    hard episode's own measurement)."""
    from jaxnav.sim.step import clearances_at
    static, obstacles = clearances_at(xy, t, episode, agents, dt)
    return jnp.minimum(static, obstacles)


def soft_episode(params: DWAParams, config: DWAConfig, episode: EpisodeBatch, max_steps: int,
                 temperature, options: SoftOptions = SoftOptions(),
                 keep_trajectory: bool = False) -> SoftEpisodeOutput:
    """The relaxed episode (module docstring) for one episode of an :class:`EpisodeBatch`.

    Args:
        params: traced DWA parameters (differentiate with respect to them).
        config: static DWA configuration (the batch's).
        episode: one episode (no leading axis).
        max_steps: static scan length (>= the episode's step limit; :func:`steps_for`).
        temperature: traced scalar > 0, in units of the admissible scores' spread.
        options: static :class:`SoftOptions`.
        keep_trajectory: static; also return the soft trajectory and the ending weights.
    """
    episode = jax.tree.map(jnp.asarray, episode)
    temperature = jnp.asarray(temperature, jnp.float32)
    ggrad = options.geometry_gradient

    # dwa_step's signature, speed_limit included: the simulator passes what it passes the DWA.
    def controller(p, cfg, state, local_goal, goal, world, obstacles, speed_limit=None):
        return soft_dwa_step(p, cfg, state, local_goal, goal, world, obstacles, temperature,
                             ggrad, speed_limit)

    sim_opts = SimOptions(key_node_advances=options.key_node_advances, early_exit=False,
                          controller=controller)
    dt = config.dt
    goal = episode.goal
    nodes, n = episode.key_nodes, episode.n_key_nodes
    tol = jnp.where(episode.goal_tolerance > 0, episode.goal_tolerance, params.goal_tolerance)
    carry0 = init_carry(params, config, episode)
    xy0 = carry0.robot.pose[:2]
    gd0 = safe_norm(xy0 - goal)

    sc, sg_ = options.contact_softness_m, options.goal_softness_m

    def step(state, _):
        carry, gmin = state
        # The relaxation ends episodes smoothly (the step limit is applied below); the simulator
        # only freezes the state once the episode has (softly) ended for good: what happens
        # after that carries no weight, and its long closed loop (circling the goal) would only
        # blow up the derivatives.
        m_prev = jnp.minimum(carry.min_static, carry.min_obstacle)
        alive_prev = ((1.0 - jax.nn.sigmoid((tol - gmin) / sg_))
                      * (1.0 - jax.nn.sigmoid(-m_prev / sc)))
        ended = jax.lax.stop_gradient(alive_prev) < options.freeze_below
        carry = carry._replace(done=ended, reason=jnp.int32(0))
        if options.gradient_decay < 1.0:
            lam = options.gradient_decay
            damp = lambda x: jax.lax.stop_gradient(x) + lam * (x - jax.lax.stop_gradient(x))
            carry = carry._replace(robot=jax.tree.map(damp, carry.robot))
        if options.cotangent_clip > 0:
            carry = carry._replace(robot=_clip_cotangent(carry.robot,
                                                         float(options.cotangent_clip)))
        new, _ = sim_step(params, config, episode, carry, max_steps, sim_opts)
        xy = new.robot.pose[:2]
        gd = safe_norm(xy - goal)
        gmin = jnp.minimum(gmin, gd)
        # The route lives in the carry where the simulator can replan it.
        rem = _remaining_route(xy, new.key_index, getattr(new, "key_nodes", nodes),
                               getattr(new, "n_key_nodes", n))
        if options.clearance_penalty:
            clr = _current_clearance(xy, new.k.astype(jnp.float32) * dt, episode, new.agents, dt)
        else:
            clr = jnp.float32(0.0)
        ys = (new.robot.pose, new.robot.velocity, new.min_static, new.min_obstacle, gmin, gd,
              rem, clr)
        return (new, gmin), ys

    if options.remat:
        step = jax.checkpoint(step)
    (_, _), ys = jax.lax.scan(step, (carry0, gd0), None, length=max_steps)
    pose, vel, mstat, mobst, gmin, gd, rem, clr = ys

    def with0(x0, xs):
        return jnp.concatenate([jnp.reshape(x0, (1,) + jnp.shape(x0)), xs])

    rem0 = _remaining_route(xy0, jnp.int32(0), nodes, n)
    pose = with0(carry0.robot.pose, pose)  # shape=(T+1, 3)
    vel = with0(carry0.robot.velocity, vel)  # shape=(T+1, 2)
    mstat = with0(carry0.min_static, mstat)  # shape=(T+1,)
    mobst = with0(carry0.min_obstacle, mobst)
    gmin = with0(gd0, gmin)
    gd = with0(gd0, gd)
    rem = with0(rem0, rem)
    k = jnp.arange(max_steps + 1)
    valid = k <= episode.step_limit  # rows inside the episode's time limit (row 0 always)

    m = jnp.minimum(mstat, mobst)
    c_raw = jax.nn.sigmoid(-m / options.contact_softness_m)
    r_raw = jax.nn.sigmoid((tol - gmin) / options.goal_softness_m)

    def frozen(x):
        """``x`` held at its value at the step limit beyond it (increments masked)."""
        inc = jnp.where(valid[1:], x[1:] - x[:-1], 0.0)
        return jnp.concatenate([x[:1], x[0] + jnp.cumsum(inc)])

    cc, rr = frozen(c_raw), frozen(r_raw)
    alive = (1.0 - rr) * (1.0 - cc)  # shape=(T+1,)
    d_r, d_c = rr[1:] - rr[:-1], cc[1:] - cc[:-1]
    success = rr[0] * (1.0 - cc[0]) + jnp.sum(d_r * (1.0 - cc[1:]))
    collision = cc[0] + jnp.sum(d_c * (1.0 - rr[:-1]))
    timeout = alive[-1]
    # Probability that the episode ends at row k (row T: still running at the end).
    end = jnp.concatenate([1.0 - alive[:1], alive[:-1] - alive[1:]])
    end = end.at[-1].add(alive[-1])

    def at_end(x):
        return jnp.sum(end * x)

    w = jnp.where(valid[1:], alive[:-1], 0.0)  # weight of step k = 1..T
    travel_time = dt * jnp.sum(w)
    path_length = jnp.sum(w * safe_norm(pose[1:, :2] - pose[:-1, :2]))
    turn = jnp.degrees(jnp.sum(w * safe_norm(vel[1:, 1:2]) * dt))
    seen = jnp.isfinite(mobst[-1])
    mobst_safe = jnp.where(jnp.isfinite(mobst), mobst, 0.0)
    if options.clearance_penalty:
        s = options.contact_softness_m
        pen = jax.nn.softplus((options.clearance_margin_m - clr) / s) * s
        limit = jnp.maximum(episode.step_limit.astype(jnp.float32), 1.0)
        penalty = jnp.sum(w * pen) / limit
    else:
        penalty = jnp.float32(0.0)
    has_route = rem0 > 1e-6
    fraction = jnp.where(has_route, at_end(rem) / jnp.where(has_route, rem0, 1.0), 0.0)
    if keep_trajectory:
        t = k.astype(jnp.float32) * dt
        traj, end_w = jnp.concatenate([t[:, None], pose, vel], axis=1), end
    else:
        traj, end_w = None, None
    return SoftEpisodeOutput(
        success=success, collision=collision, timeout=timeout, travel_time=travel_time,
        path_length=path_length, min_clearance=at_end(m), min_static_clearance=at_end(mstat),
        min_obstacle_clearance=jnp.where(seen, at_end(mobst_safe), jnp.nan),
        final_goal_distance=at_end(gd), turn_angle_deg=turn, remaining_route=at_end(rem),
        route_length=rem0, remaining_fraction=fraction, clearance_penalty=penalty, steps=travel_time / dt,
        trajectory=traj, end_weight=end_w)


def soft_batch(params: DWAParams, config: DWAConfig, batch: EpisodeBatch, max_steps: int,
               temperature, options: SoftOptions = SoftOptions(),
               keep_trajectory: bool = False) -> SoftEpisodeOutput:
    """:func:`soft_episode` vmapped over the E episodes of ``batch``; one parameter set."""
    return jax.vmap(lambda ep: soft_episode(params, config, ep, max_steps, temperature, options,
                                            keep_trajectory))(batch)


_STATIC = ("config", "max_steps", "options", "keep_trajectory")
#: Jitted boundary (config, max_steps, options, keep_trajectory static; temperature traced).
soft_batch_jit = jax.jit(soft_batch, static_argnames=_STATIC)


# ------------------------------------------------------------------------------ objective
def soft_metrics(out: SoftEpisodeOutput) -> dict:
    """The relaxed objective metrics, ``{name: array}`` for every name in :data:`SOFT_METRICS`."""
    return {name: getattr(out, name) for name in SOFT_METRICS}


def soft_objective(out: SoftEpisodeOutput, objective) -> jax.Array:
    """The relaxation of :func:`jaxnav.sweep.summary.episode_objective`: ``sum_m w_m metric_m``
    over ``objective`` (pairs ``(metric, weight)``), per episode (shape of ``out.success``).

    Metrics outside :data:`SOFT_METRICS` contribute nothing (they are constant here); a NaN metric
    (``min_obstacle_clearance`` without obstacles) contributes 0, as in the hard objective.
    """
    metrics = soft_metrics(out)
    total = jnp.zeros_like(out.success)
    for name, weight in objective:
        if name not in metrics:
            continue
        x = metrics[name]
        ok = jnp.isfinite(x)
        total = total + weight * jnp.where(ok, jnp.where(ok, x, 0.0), 0.0)
    return total


def soft_options_from(**kwargs) -> SoftOptions:
    """:class:`SoftOptions` from keyword arguments (unknown names are ConfigErrors)."""
    known = {f.name for f in dataclasses.fields(SoftOptions)}
    bad = sorted(set(kwargs) - known)
    if bad:
        raise ConfigError(f"unknown soft option (known: {', '.join(sorted(known))})",
                          field=bad[0])
    return SoftOptions(**kwargs)


__all__ = ["GEOMETRY_GRADIENTS", "SOFT_METRICS", "SoftEpisodeOutput", "SoftOptions",
           "soft_batch", "soft_batch_jit", "soft_dwa_step", "soft_episode", "soft_metrics",
           "soft_objective", "soft_options_from", "soft_probabilities"]
