"""Every way of running episodes over :func:`~jaxnav.sim.step.sim_step`: one episode as a
``lax.scan`` (:func:`run_episode`, early exit in blocks inside a ``while_loop``), vmapped over a
batch or over parameter sets, the jitted outermost boundaries, host-driven blocks with a hook
between them (replanning, :func:`run_blocks`) and fixed-size chunks (:func:`run_chunked`).
The library never jits elsewhere."""

from __future__ import annotations

import functools
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav.dwa.types import DWAConfig, DWAParams
from jaxnav.sim.step import finish_episode, init_carry, obstacle_row, sim_step, trajectory_row
from jaxnav.sim.types import EpisodeBatch, EpisodeOutput, SimCarry, SimOptions


def run_episode(params: DWAParams, config: DWAConfig, episode: EpisodeBatch, max_steps: int,
                options: SimOptions = SimOptions(), keep_trajectory: bool = True
                ) -> EpisodeOutput:
    """Simulate one episode for up to ``max_steps`` control steps (static).

    Args:
        params: traced DWA parameters (scalars).
        config: static DWA configuration (its robot radius and limits are the robot's).
        episode: one episode of an :class:`EpisodeBatch` (no leading axis).
        max_steps: static scan length; an episode still running then is ``truncated`` (reason
            timeout). Use :func:`steps_for` to cover the time limits.
        options: static :class:`SimOptions`.
        keep_trajectory: static; False drops the ``(max_steps+1, 6)`` trajectory (None fields).
    """
    episode = jax.tree.map(jnp.asarray, episode)  # NumPy leaves work eagerly too
    carry0 = init_carry(params, config, episode)
    dt = config.dt

    def body(carry, _):
        carry, ys = sim_step(params, config, episode, carry, max_steps, options)
        return carry, (ys if keep_trajectory else None)

    if not options.early_exit:
        carry, ys = jax.lax.scan(body, carry0, None, length=max_steps)
        rows, valid, orows = ys if keep_trajectory else (None, None, None)
    else:
        s = options.block_steps
        n_blocks = -(-max_steps // s)
        k = episode.tracks.kind.shape[-1]
        buf = (jnp.zeros((n_blocks * s, 6), jnp.float32), jnp.zeros((n_blocks * s,), bool),
               jnp.zeros((n_blocks * s, k, 2), jnp.float32))

        def cond(state):
            b, carry, _ = state
            return (b < n_blocks) & ~carry.done

        def block(state):
            b, carry, buf = state
            carry, ys = jax.lax.scan(body, carry, None, length=s)
            if keep_trajectory:
                buf = tuple(jax.lax.dynamic_update_slice(x, y, (b * s,) + (0,) * (y.ndim - 1))
                            for x, y in zip(buf, ys))
            return b + 1, carry, buf

        _, carry, buf = jax.lax.while_loop(cond, block, (jnp.int32(0), carry0, buf))
        rows, valid, orows = ((buf[0][:max_steps], buf[1][:max_steps], buf[2][:max_steps])
                              if keep_trajectory else (None, None, None))
        if keep_trajectory:
            # Rows of blocks never run are zeros; fill them with the frozen final state.
            ran = jnp.arange(max_steps) < carry.k
            rows = jnp.where(ran[:, None], rows, trajectory_row(carry, dt)[None, :])
            orows = jnp.where(ran[:, None, None], orows, _final_obstacles(episode, carry, dt)[None])
    if keep_trajectory:
        rows = jnp.concatenate([trajectory_row(carry0, dt)[None], rows])
        valid = jnp.concatenate([jnp.ones((1,), bool), valid])
        orows = jnp.concatenate([_final_obstacles(episode, carry0, dt)[None], orows])
    return finish_episode(params, config, episode, carry, options, rows, valid, orows)


def _final_obstacles(episode, carry: SimCarry, dt):
    return obstacle_row(episode, carry.k.astype(jnp.float32) * dt, carry.agents, dt)


# ------------------------------------------------------------------------------- batches
def simulate_batch(params: DWAParams, config: DWAConfig, batch: EpisodeBatch, max_steps: int,
                   options: SimOptions = SimOptions(), keep_trajectory: bool = False
                   ) -> EpisodeOutput:
    """:func:`run_episode` vmapped over the E episodes of ``batch``; one parameter set."""
    return jax.vmap(lambda ep: run_episode(params, config, ep, max_steps, options,
                                           keep_trajectory))(batch)


def simulate_sweep(params: DWAParams, config: DWAConfig, batch: EpisodeBatch, max_steps: int,
                   options: SimOptions = SimOptions(), keep_trajectory: bool = False
                   ) -> EpisodeOutput:
    """P parameter sets (leaves with a leading axis P) x E episodes: outputs ``(P, E, ...)``."""
    return jax.vmap(lambda p: simulate_batch(p, config, batch, max_steps, options,
                                             keep_trajectory))(params)


_STATIC = ("config", "max_steps", "options", "keep_trajectory")
#: Jitted outermost boundaries (config, max_steps, options, keep_trajectory static).
run_episode_jit = jax.jit(run_episode, static_argnames=_STATIC)
simulate_batch_jit = jax.jit(simulate_batch, static_argnames=_STATIC)
simulate_sweep_jit = jax.jit(simulate_sweep, static_argnames=_STATIC)


@functools.lru_cache(maxsize=32)
def _block_fns(config: DWAConfig, max_steps: int, options: SimOptions, keep_trajectory: bool):
    """Jitted pieces of a host-driven run (:func:`run_blocks`); every leaf leads with E."""
    s = options.block_steps

    def init(params, batch):
        return jax.vmap(lambda e: init_carry(params, config, e))(batch)

    def block(params, batch, carry):
        def one(e, c):
            def body(c, _):
                c, ys = sim_step(params, config, e, c, max_steps, options)
                return c, (ys if keep_trajectory else None)
            return jax.lax.scan(body, c, None, length=s)
        return jax.vmap(one)(batch, carry)

    def finish(params, batch, carry):
        return jax.vmap(lambda e, c: finish_episode(params, config, e, c, options))(batch, carry)

    def frozen(batch, carry):  # the trajectory row and obstacle centres of each final state
        return jax.vmap(lambda e, c: (trajectory_row(c, config.dt),
                                      _final_obstacles(e, c, config.dt)))(batch, carry)

    return jax.jit(init), jax.jit(block), jax.jit(finish), jax.jit(frozen)


def run_blocks(params: DWAParams, config: DWAConfig, batch: EpisodeBatch, max_steps: int, *,
               options: SimOptions = SimOptions(), keep_trajectory: bool = False,
               between_blocks: Callable | None = None) -> EpisodeOutput:
    """E episodes run ``options.block_steps`` control steps at a time, the host in between;
    NumPy outputs, the same as :func:`simulate_batch` (with early exit) when nothing intervenes.

    ``between_blocks(carry, t)``, called after every block while an episode is running, gets the
    batched :class:`SimCarry` as NumPy arrays and the simulated time ``t`` (s) at the block's end,
    and returns a carry to continue from (or None: unchanged). Replanning rewrites the route
    (``key_nodes``, ``n_key_nodes``, ``route_origin``, ``key_index``) of some episodes there.
    Stops when every episode is done or ``max_steps`` have run.
    """
    init, block, finish, frozen = _block_fns(config, int(max_steps), options,
                                             bool(keep_trajectory))
    s = options.block_steps
    n_blocks = -(-int(max_steps) // s)
    carry = init(params, batch)
    carry0 = jax.tree.map(np.asarray, carry)
    parts = []
    for b in range(n_blocks):
        carry, ys = block(params, batch, carry)
        if keep_trajectory:
            parts.append(jax.tree.map(np.asarray, ys))
        done = np.asarray(carry.done) | (np.asarray(carry.k) >= max_steps)
        if done.all() or b == n_blocks - 1:
            break
        if between_blocks is not None:
            new = between_blocks(jax.tree.map(np.asarray, carry), float((b + 1) * s * config.dt))
            if new is not None:
                carry = new
    out = jax.tree.map(np.asarray, finish(params, batch, carry))
    if not keep_trajectory:
        return out
    e = int(np.shape(batch.start)[0])
    k = int(np.shape(batch.tracks.kind)[1])
    rows = np.zeros((e, n_blocks * s, 6), np.float32)
    valid = np.zeros((e, n_blocks * s), bool)
    orows = np.zeros((e, n_blocks * s, k, 2), np.float32)
    ran = sum(p[1].shape[1] for p in parts)
    rows[:, :ran] = np.concatenate([p[0] for p in parts], axis=1)
    valid[:, :ran] = np.concatenate([p[1] for p in parts], axis=1)
    orows[:, :ran] = np.concatenate([p[2] for p in parts], axis=1)
    rows, valid, orows = rows[:, :max_steps], valid[:, :max_steps], orows[:, :max_steps]
    final, final_obst = jax.tree.map(np.asarray, frozen(batch, carry))
    stepped = np.arange(max_steps)[None, :] < np.asarray(carry.k)[:, None]  # shape=(E, S)
    rows = np.where(stepped[..., None], rows, final[:, None, :])
    orows = np.where(stepped[..., None, None], orows, final_obst[:, None])
    first, first_obst = jax.tree.map(np.asarray, frozen(batch, carry0))
    rows = np.concatenate([first[:, None, :], rows], axis=1)
    orows = np.concatenate([first_obst[:, None], orows], axis=1)
    valid = np.concatenate([np.ones((e, 1), bool), valid], axis=1)
    return out._replace(trajectory=rows, trajectory_valid=valid, obstacle_rows=orows)


def pad_chunk(chunk: EpisodeBatch, size: int) -> EpisodeBatch:
    n = chunk.start.shape[0]
    if n == size:
        return chunk
    idx = np.concatenate([np.arange(n), np.full(size - n, n - 1)])
    return jax.tree.map(lambda x: np.asarray(x)[idx], chunk)


def run_chunked(params: DWAParams, config: DWAConfig, batch: EpisodeBatch, max_steps: int, *,
                chunk_size: int = 256, options: SimOptions = SimOptions(early_exit=True),
                keep_trajectory: bool = False, sweep: bool = False,
                pad_chunks: bool = False) -> EpisodeOutput:
    """Run a batch through the jitted simulator in fixed-size chunks; NumPy outputs.

    Every chunk has ``min(chunk_size, E)`` episodes (``chunk_size`` with ``pad_chunks``; the
    last is padded by repeating an episode), so one compilation serves them all and device memory
    is bounded by the chunk. With ``sweep``, ``params`` leaves carry a leading axis P and outputs
    are ``(P, E, ...)``.
    """
    e = int(np.shape(batch.start)[0])
    size = int(chunk_size) if pad_chunks else max(1, min(int(chunk_size), e))
    fn = simulate_sweep_jit if sweep else simulate_batch_jit
    axis = 1 if sweep else 0
    outs = []
    for lo in range(0, e, size):
        idx = np.arange(lo, min(lo + size, e))
        chunk = batch.take(idx)
        out = fn(params, config, pad_chunk(chunk, size), max_steps=max_steps, options=options,
                 keep_trajectory=keep_trajectory)
        keep = np.arange(len(idx))
        outs.append(jax.tree.map(lambda x, keep=keep: np.take(np.asarray(x), keep, axis=axis),
                                 out))
    return jax.tree.map(lambda *xs: np.concatenate(xs, axis=axis), *outs)
