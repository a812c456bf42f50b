"""Following the global route: the key-node index, the carrot on the route, and a target in
line of sight for a robot pushed off its route (``docs/architecture.md``)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav.dwa.types import StaticWorld


def safe_norm(d):
    """Euclidean norm of ``d`` (..., 2), exactly 0 at 0 with a finite gradient there."""
    d2 = jnp.sum(d * d, axis=-1)
    pos = d2 > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, d2, 1.0)), 0.0)


def route_suffix(nodes, n):
    """Remaining route length from each node to the last real one, ``(M,)`` m."""
    m = nodes.shape[0]
    seg = safe_norm(nodes[1:] - nodes[:-1])
    seg = jnp.where(jnp.arange(m - 1) < n - 1, seg, 0.0)
    return jnp.concatenate([jnp.cumsum(seg[::-1])[::-1], jnp.zeros((1,), seg.dtype)])


def advance_key_node(key_index, xy, nodes, n, start_xy, switch, world=None, need=None, samples=48):
    """One key-node advance: within ``switch`` of the node, or past it, or (``world`` given) the
    next node in line of sight with ``need`` m of clearance; never beyond ``n - 1``.

    ``start_xy`` (2,) is where the route starts (the segment leading to node 0 starts there)."""
    node = nodes[key_index]
    prev = jnp.where(key_index > 0, nodes[jnp.maximum(key_index - 1, 0)], start_xy)
    close = jnp.sum((xy - node) ** 2) < switch * switch
    a, b = xy - node, node - prev
    past = a[0] * b[0] + a[1] * b[1] > 0.0  # (a dot product would depend on the batch place)
    go = close | past
    if world is not None:
        from jaxnav.dwa.scoring import segment_clearance
        nxt = nodes[jnp.minimum(key_index + 1, nodes.shape[0] - 1)]
        go = go | (segment_clearance(xy, nxt, world, samples) >= need)
    go = (key_index < n - 1) & go
    return jnp.where(go, key_index + 1, key_index)


def route_target(xy, nodes, n, index, origin, lookahead) -> jax.Array:
    """The heading target handed to the DWA (shape=(2,), m): the point ``lookahead`` m along
    the route beyond the robot's projection onto the leg that leads to key node ``index`` (a
    pure-pursuit carrot on the way to the next key node), never beyond the last node; with
    ``lookahead <= 0`` the key node itself (the paper).

    Heading for the node alone leaves a robot that was pushed aside (by a corner taken wide, by an
    obstacle it avoided) on a parallel line; the carrot pulls it back onto the planned path, which
    is also where the generator's obstacles leave room to pass.
    """
    m = nodes.shape[0]
    j = jnp.arange(m)
    prev = jnp.where(index > 0, nodes[jnp.maximum(index - 1, 0)], origin)
    node = nodes[index]
    leg = node - prev
    l2 = jnp.sum(leg * leg)
    rel = xy - prev
    u = jnp.clip((rel[0] * leg[0] + rel[1] * leg[1]) / jnp.maximum(l2, 1e-12), 0.0, 1.0)
    q = prev + u * leg
    # Arc length from q along the route to each node j >= index.
    seg = safe_norm(jnp.concatenate([jnp.zeros((1, 2), nodes.dtype), nodes[1:] - nodes[:-1]]))
    seg = jnp.where((j > index) & (j < n), seg, 0.0)
    to_node = jnp.where(j >= index, jnp.sqrt(l2) * (1.0 - u) + jnp.cumsum(seg), jnp.inf)
    to_node = jnp.where(j < n, to_node, jnp.inf)
    L = jnp.maximum(lookahead, 0.0)
    # The first node at or beyond the carrot: the carrot lies on the leg that ends there.
    beyond = (j >= index) & (j < n) & (to_node >= L)
    k = jnp.where(jnp.any(beyond), jnp.argmax(beyond), n - 1)
    start = jnp.where(k == index, q, nodes[jnp.maximum(k - 1, 0)])
    start_s = jnp.where(k == index, 0.0, to_node[jnp.maximum(k - 1, 0)])
    end = nodes[k]
    span = to_node[k] - start_s
    f = jnp.clip((L - start_s) / jnp.maximum(span, 1e-9), 0.0, 1.0)
    carrot = jnp.where(jnp.isfinite(to_node[k]), start + f * (end - start), nodes[n - 1])
    return jnp.where(lookahead > 0, carrot, node).astype(jnp.float32)


#: Fractions of the lookahead tried by :func:`visible_target`, farthest first; the last, 0, is
#: the robot's projection onto the route (a hair along it, so that it has a direction).
RETARGET_FRACTIONS = (1.0, 0.75, 0.5, 0.25, 0.0)
#: How much (m) a segment's clearance bound may fall short of the robot radius (or, by a wall, of
#: the robot's own bound) and still count as in sight: about the bound's error on 5 cm sub-cells.
#: A heading target needs a way the DWA can drive, not a proof of one.
RETARGET_TOLERANCE = 0.03


def visible_target(xy, nodes, n, index, origin, lookahead, world: StaticWorld, radius,
                   samples: int = 32) -> jax.Array:
    """The farthest of the carrots at :data:`RETARGET_FRACTIONS` of ``lookahead`` (m) along
    the route (:func:`route_target`) that the robot can drive to in a straight line: the robot
    disc of ``radius`` (m), placed at ``samples`` evenly spaced points of the segment from ``xy``
    to it, clears the static map by the distance-field bound of
    :func:`jaxnav.dwa.scoring.static_clearance`, to within :data:`RETARGET_TOLERANCE` of
    ``min(radius, the robot's own bound)``. None in sight: the full carrot. Shape=(2,), m.

    A robot pushed off its route (by an obstacle it let pass) can stall with its carrot behind
    a pallet: heading for it is blocked, turning away scores worse, and it stands or circles.
    Aiming for the farthest route point it can see leads it around the pallet and back onto the
    route.
    """
    from jaxnav.dwa.scoring import static_clearance
    fr = jnp.asarray(RETARGET_FRACTIONS, jnp.float32)
    lengths = jnp.maximum(lookahead * fr, 1e-3)
    carrots = jax.vmap(lambda L: route_target(xy, nodes, n, index, origin, L))(lengths)
    f = jnp.asarray((np.arange(samples, dtype=np.float32) + 1.0) / samples)  # shape=(S,)
    px = xy[0] + f[None, :] * (carrots[:, 0:1] - xy[0])  # shape=(C, S)
    py = xy[1] + f[None, :] * (carrots[:, 1:2] - xy[1])
    here = static_clearance(xy[0:1], xy[1:2], world)[0]
    need = jnp.minimum(radius, here) - RETARGET_TOLERANCE
    clear = jnp.min(static_clearance(px, py, world), axis=1) >= need  # shape=(C,)
    return jnp.where(jnp.any(clear), carrots[jnp.argmax(clear)], carrots[0])
