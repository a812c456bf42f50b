"""Every way of running episodes over :func:`~jaxnav.sim.step.sim_step`: one episode as a
``lax.scan`` (:func:`run_episode`, early exit in blocks inside a ``while_loop``), vmapped over a
batch or over parameter sets, the jitted outermost boundaries, host-driven blocks with a hook
between them (replanning, :func:`run_blocks`), fixed-size chunks (:func:`run_chunked`), and
a group of episodes with their own parameters, all in one call (:func:`run_fixed`) or through
recycled lanes over the local devices (:func:`run_recycled`). The library never jits
elsewhere."""

from __future__ import annotations

import dataclasses
import functools
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav.dwa.types import DWAConfig, DWAParams
from jaxnav.sim.batching import batch_scenarios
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


# ------------------------------------------------------- recycled lanes, over devices
@functools.lru_cache(maxsize=16)
def episode_runner(config, max_steps: int, options):
    """Jitted: E episodes, each with its own parameters (leaves (E,)) and scenario."""

    def run(params, batch):
        return jax.vmap(lambda p, ep: run_episode(p, config, ep, max_steps, options,
                                                  keep_trajectory=False))(params, batch)
    return jax.jit(run)


@functools.lru_cache(maxsize=16)
def lane_fns(config, max_steps: int, options, n_dev: int = 1):
    """Jitted pieces of lane recycling, every leaf leading with the lane axis L:

    - ``advance(params, batch, carry, fresh)``: lanes where ``fresh`` (bool ``(L,)``) start
      their episode (``init_carry``, t = 0), then every lane runs one block of
      ``options.block_steps`` control steps;
    - ``finish(params, batch, carry)``: the episode outputs;
    - ``admit(params, batch, lane, valid, new_params, new_rows)``: rows ``new_rows`` (leaves
      ``(S, ...)``) into lanes ``lane`` (int32 ``(S,)``) where ``valid`` (bool ``(S,)``); the
      other slots change nothing.

    With ``n_dev`` > 1 local devices each function is a ``shard_map`` over them: every device
    steps its own L / n_dev lanes with the program a single device runs for that many, and
    ``lane`` indexes the device's own lanes (``S / n_dev`` slots per device). The lane state is
    donated: it is updated in place, so that a block moves only the admitted rows from the
    host, never the whole lane batch.
    """


    def advance(params, batch, carry, fresh):
        def one(p, e, c, new):
            c = jax.tree.map(lambda a, b: jnp.where(new, a, b),
                             init_carry(p, config, e), c)

            def body(c, _):
                c, _ = sim_step(p, config, e, c, max_steps, options)
                return c, None
            return jax.lax.scan(body, c, None, length=options.block_steps)[0]
        return jax.vmap(one)(params, batch, carry, fresh)

    def finish(params, batch, carry):
        return jax.vmap(lambda p, e, c: finish_episode(p, config, e, c, options, None, None))(
            params, batch, carry)

    def admit(params, batch, lane, valid, new_params, new_rows):
        # slots not `valid` point past the lanes and are dropped: no read of the lanes they
        # would have kept (a gather + select + scatter moved half as much again)
        at = jnp.where(valid, lane, jax.tree.leaves(params)[0].shape[0])

        def put(a, b):
            return a.at[at].set(b.astype(a.dtype), mode="drop")
        return jax.tree.map(put, params, new_params), jax.tree.map(put, batch, new_rows)

    if n_dev > 1:
        from jax.sharding import Mesh, PartitionSpec
        mesh = Mesh(np.array(jax.local_devices()[:n_dev]), ("lanes",))
        spec = PartitionSpec("lanes")

        def per_device(f):
            return jax.shard_map(f, mesh=mesh, in_specs=spec, out_specs=spec)
        advance, finish, admit = (per_device(f) for f in (advance, finish, admit))
    return (jax.jit(advance, donate_argnums=2), jax.jit(finish),
            jax.jit(admit, donate_argnums=(0, 1)))


def empty_lane_carry(config, lane_params, lane_batch):
    """Carries of the right shapes with every lane done (on the host; nothing compiles)."""

    shapes = jax.eval_shape(jax.vmap(lambda p, e: init_carry(p, config, e)),
                            lane_params, lane_batch)
    carry = jax.tree.map(lambda s: np.zeros(s.shape, s.dtype), shapes)
    return carry._replace(done=np.ones(carry.done.shape, bool))


#: Maps whose DWA world (about 2 MB for a 24 x 24 m map) the lane runner's row builder keeps.
WORLD_CACHE_MAPS = 32


class RecentWorlds(dict):
    """A dict that keeps its ``size`` most recently added entries (first in, first out)."""

    def __init__(self, size: int):
        super().__init__()
        self.size = int(size)

    def __setitem__(self, key, value):
        super().__setitem__(key, value)
        while len(self) > self.size:
            del self[next(iter(self))]


class RowBuilder:
    """Episode rows (:func:`jaxnav.sim.batching.batch_scenarios`, one per episode) built ahead in a
    background thread, ``block`` episodes at a time, at most ``ahead`` episodes ahead of use:
    building a row (the DWA's distance field at its subdivision) costs about as much as a few
    control steps of every lane, and overlaps with the simulation this way. Host memory holds
    the rows in flight only, never the whole group's."""

    def __init__(self, scns, kns, config, shapes, block: int, ahead: int):
        self.args = (scns, kns, config, shapes)
        self.block = max(1, int(block))
        self.g = len(scns)
        self.pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="jaxnav-rows")
        self.futures: dict = {}
        self.ahead = max(self.block, int(ahead))
        self.submitted = 0  # blocks submitted
        self.cur, self.cur_b = None, -1
        self.build_s = 0.0  # s spent building rows (in the thread)
        # the last maps' DWA worlds: a sweep's points run each scenario again, and the lanes
        # admit a scenario's episodes one after the other (sorted by time limit); `scns` keeps
        # the grids alive, which the cache's identity keys need
        self.worlds = RecentWorlds(WORLD_CACHE_MAPS)

    def _build(self, b):
        scns, kns, config, shapes = self.args
        lo, hi = b * self.block, min((b + 1) * self.block, self.g)
        t0 = time.perf_counter()
        try:
            return batch_scenarios(scns[lo:hi], kns[lo:hi], config, shapes=shapes,
                                   world_cache=self.worlds)
        finally:
            self.build_s += time.perf_counter() - t0

    def take(self, lo: int, k: int):
        """Rows of episodes ``lo .. lo + k - 1`` (NumPy leaves ``(k, ...)``); ask in order."""
        parts = []
        while k > 0:
            b, off = divmod(lo, self.block)
            if b != self.cur_b:
                last = min(-(-self.g // self.block), (lo + self.ahead) // self.block + 1)
                while self.submitted < last:
                    self.futures[self.submitted] = self.pool.submit(self._build, self.submitted)
                    self.submitted += 1
                self.cur, self.cur_b = self.futures.pop(b).result(), b
            n = min(k, self.cur.start.shape[0] - off)
            parts.append(jax.tree.map(lambda x, off=off, n=n: np.asarray(x)[off:off + n],
                                      self.cur))
            lo, k = lo + n, k - n
        return parts[0] if len(parts) == 1 else jax.tree.map(
            lambda *xs: np.concatenate(xs), *parts)

    def close(self):
        for f in self.futures.values():
            f.cancel()
        self.pool.shutdown(wait=True)


class CompileAhead:
    """``fn.lower(*args).compile()`` of a jitted ``fn``: lowered here, in the caller's thread
    (so that the caller's JAX settings and contexts apply, and no argument is read from another
    thread), then compiled, or loaded from the persistent cache, in a background thread while
    the caller does other work. ``result()`` waits and returns the compiled program, which
    takes arguments of ``args``' shapes and shardings and donates what ``fn`` donates."""

    def __init__(self, fn, *args):
        lowered = fn.lower(*args)
        self.pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="jaxnav-compile")
        self.future = self.pool.submit(lowered.compile)

    def result(self):
        return self.future.result()

    def close(self):
        self.pool.shutdown(wait=True)


def shard_lanes(tree):
    """Place a pytree whose leaves all lead with the episode axis over the local devices."""
    devs = jax.local_devices()
    if len(devs) == 1:
        return jax.device_put(tree)
    from jax.sharding import Mesh, NamedSharding, PartitionSpec
    mesh = Mesh(np.array(devs), ("lanes",))
    return jax.device_put(tree, NamedSharding(mesh, PartitionSpec("lanes")))


def pad_index(n: int, multiple: int) -> np.ndarray:
    size = -(-n // multiple) * multiple
    return np.concatenate([np.arange(n), np.full(size - n, n - 1)]).astype(np.int64)


#: Lanes of the recycling runner (episodes stepped together) and control steps per block.
DEFAULT_LANES = 64
DEFAULT_LANE_BLOCK_STEPS = 50

def run_fixed(config, max_steps, options, scns, kns, shapes, p_all, n, n_dev):
    """All ``scns`` (with key nodes ``kns``, parameters ``p_all``: ``{field: (G,)}``) in one
    vmapped call padded to ``n`` episodes on ``n_dev`` devices (lanes run until the longest
    ends); NumPy outputs in the given order."""
    g = len(scns)
    # pad to the whole call's size (a multiple of the device count): every full chunk
    # shares one compilation whatever its no-path count
    pad = np.concatenate([np.arange(g), np.full(pad_index(n, n_dev).size - g, g - 1)])
    batch = batch_scenarios([scns[j] for j in pad], [kns[j] for j in pad], config,
                            shapes=shapes)
    run = episode_runner(config, max_steps, options)
    res = run(*shard_lanes((params_tree(p_all, pad), batch)))
    return jax.tree.map(lambda x: np.asarray(x)[:g], res)


def run_recycled(config, max_steps, options, scns, kns, shapes, p_all, n, n_dev, *,
                 lanes: int = DEFAULT_LANES, block_steps: int | None = None,
                 timings: dict | None = None):
    """Lane recycling: L lanes step in blocks of ``options.block_steps``; after each block
    the lanes whose episode ended take the next episodes of the group. Each lane's episode
    is computed as if alone (vmap), so the outputs equal :func:`run_fixed`'s, at the cost
    of about the mean episode length instead of the longest per batch. ``lanes``: at most this
    many per device; ``block_steps``: control steps per block (None: ``options.block_steps``);
    ``timings``: seconds added to its ``first_block``, ``blocks``, ``finish`` and ``rows``.

    The lane state (rows, parameters, carries) stays on the device(s); per block only the
    admitted episodes' rows go there (``admit`` slots at a time, built ahead in a thread by
    :class:`RowBuilder`) and the done flags come back."""
    timings = {} if timings is None else timings
    for part in ("first_block", "blocks", "finish", "rows"):
        timings.setdefault(part, 0.0)
    g = len(scns)
    # Longest first (by time limit, which grows with the route): the lanes then run out of
    # work together instead of waiting for one long episode admitted last. Each episode's
    # outcome does not depend on its lane or turn; results go back in the given order.
    order = np.argsort([-float(s.time_limit) for s in scns], kind="stable")
    scns = [scns[i] for i in order]
    kns = [kns[i] for i in order]
    # float32 on the host once: an admission then gathers its rows' parameters in NumPy
    p_all = {k: np.asarray(v)[order].astype(np.float32) for k, v in p_all.items()}
    # lanes per device depend on the call's size only (one compilation per chunk size);
    # each device runs the program one device runs for that many lanes
    per_dev = int(min(lanes, -(-n // n_dev)))
    n_lanes = per_dev * n_dev
    slots = max(1, per_dev // 8)  # admissions per device and call
    block = block_steps or options.block_steps
    opts = dataclasses.replace(options, block_steps=int(block))
    advance, finish, admit = lane_fns(config, max_steps, opts, n_dev)
    # lane state: shapes from one row, values from admissions (all lanes start done)
    row0 = batch_scenarios(scns[:1], kns[:1], config, shapes=shapes)
    lane_batch = shard_lanes(jax.tree.map(  # NumPy broadcast: no XLA program per leaf
        lambda x: np.ascontiguousarray(np.broadcast_to(x, (n_lanes,) + x.shape[1:])), row0))
    lane_p = shard_lanes(params_tree({k: np.repeat(v[:1], n_lanes) for k, v in p_all.items()}))
    carry = shard_lanes(empty_lane_carry(config, lane_p, lane_batch))
    del row0
    lane_ep = np.full(n_lanes, -1, np.int64)
    rows = RowBuilder(scns, kns, config, shapes, slots * n_dev, ahead=2 * slots * n_dev)
    # the block program compiles (or loads from the persistent cache) in a thread while
    # the first admissions fill the lanes: their rows and `admit` do not need it
    compiling = CompileAhead(advance, lane_p, lane_batch, carry, np.zeros(n_lanes, bool))
    ended_ids, ended_outs = [], []  # per finished block: its episodes and their outputs
    nxt = 0  # next episode to admit
    first = True
    try:
        while True:
            fresh = np.zeros(n_lanes, bool)
            while nxt < g:
                # up to `slots` free lanes per device, episodes in order
                lane_to, valid = np.zeros((n_dev, slots), np.int64), np.zeros(
                    (n_dev, slots), bool)
                chosen = []
                for d in range(n_dev):
                    own = np.flatnonzero(lane_ep[d * per_dev:(d + 1) * per_dev] < 0)
                    k = int(min(len(own), slots, g - nxt - len(chosen)))
                    busy = np.setdiff1d(np.arange(per_dev), own[:k])
                    # unused slots point at a lane admitted nothing now (written back as is)
                    lane_to[d] = np.concatenate([own[:k], np.full(slots - k, busy[0] if len(
                        busy) else 0)])
                    valid[d, :k] = True
                    chosen += [d * per_dev + j for j in own[:k]]
                if not chosen:
                    break
                got = rows.take(nxt, len(chosen))
                src = np.zeros((n_dev, slots), np.int64)
                src[valid] = np.arange(len(chosen))
                src = src.reshape(-1)
                new_rows = jax.tree.map(lambda x, src=src: np.asarray(x)[src], got)
                new_p = params_tree(p_all, nxt + src)
                lane_p, lane_batch = admit(lane_p, lane_batch,
                                           lane_to.reshape(-1).astype(np.int32),
                                           valid.reshape(-1), new_p, new_rows)
                chosen = np.asarray(chosen)
                lane_ep[chosen] = np.arange(nxt, nxt + len(chosen))
                fresh[chosen] = True
                nxt += len(chosen)
            if (lane_ep < 0).all():
                break
            t_block = time.perf_counter()
            if first:
                advance = compiling.result()  # the same program, called as jit calls it
            carry = advance(lane_p, lane_batch, carry, fresh)
            done = np.asarray(carry.done) | (np.asarray(carry.k) >= max_steps)
            timings["first_block" if first else "blocks"] += (time.perf_counter()
                                                                   - t_block)
            first = False
            ended = done & (lane_ep >= 0)
            if ended.any():
                t_fin = time.perf_counter()
                lanes_ended = np.flatnonzero(ended)
                outs = finish(lane_p, lane_batch, carry)
                ended_outs.append(jax.tree.map(lambda x: np.asarray(x)[lanes_ended], outs))
                ended_ids.append(lane_ep[lanes_ended].copy())
                timings["finish"] += time.perf_counter() - t_fin
                lane_ep[ended] = -1
    finally:
        try:
            compiling.close()
        finally:
            rows.close()
            timings["rows"] += rows.build_s
    # row r of the concatenation is episode ids[r] of the sorted order; back to the given one
    ids = np.concatenate(ended_ids)
    at = np.empty(g, np.int64)
    at[ids] = np.arange(g)
    take = at[np.argsort(order, kind="stable")]  # sorted position of each given episode
    return jax.tree.map(lambda *xs: np.concatenate(xs)[take], *ended_outs)



def params_tree(p: dict, idx=None):
    """DWAParams of rows ``idx`` of ``p`` (all rows: None) as NumPy float32 leaves: the caller
    places them (:func:`shard_lanes`) or a jitted function takes them as they are, with no device
    transfer per field."""
    return DWAParams(**{k: np.asarray(p[k] if idx is None else p[k][idx], np.float32)
                        for k in DWAParams._fields})
