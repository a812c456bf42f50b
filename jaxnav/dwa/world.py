"""Building the traced :class:`StaticWorld` from a :class:`~jaxnav.grid.Grid` (NumPy, not traced)."""

from __future__ import annotations

from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from jaxnav.dwa.types import StaticWorld
from jaxnav.errors import ConfigError
from jaxnav.grid import Grid


def _subdivided(grid: Grid, subdivide: int) -> Grid:
    if int(subdivide) != subdivide or subdivide < 1:
        raise ConfigError(f"must be a positive integer, got {subdivide!r}", field="subdivide")
    s = int(subdivide)
    if s == 1:
        return grid
    occ = np.repeat(np.repeat(grid.occupancy, s, axis=0), s, axis=1)
    return Grid(occ, grid.resolution / s, meta=grid.meta)


def static_world_shape(grid: Grid, subdivide: int = 1) -> tuple[int, int]:
    """``(H, W)`` of the world :func:`static_world_from_grid` builds without padding."""
    g = _subdivided(grid, subdivide)
    return g.shape


def static_world_from_grid(grid: Grid, pad_to: tuple[int, int] | None = None, *,
                           subdivide: int = 1) -> StaticWorld:
    """The DWA's view of a static map.

    Args:
        grid: the map.
        pad_to: ``(H, W)`` cells (after subdivision) to pad to, so that maps of different sizes
            stack into one batch. Padding is added below and to the right (world coordinates are
            unchanged) and is blocked, like the outside of the map, so it changes neither the
            distance field near the real map nor the local density.
        subdivide: split each cell into ``subdivide x subdivide`` cells of side ``res/subdivide``.
            The blocked set is the same, so distances stay exact at the finer centres, and the
            worst-case error of the DWA's clearance lower bound shrinks from ``sqrt(2) res`` to
            ``sqrt(2) res / subdivide``. Use it for coarse maps (e.g. 4 for the paper's 1 m cells
            with a 0.3 m robot: otherwise a 2-cell corridor already looks like contact).

    Returns:
        :class:`StaticWorld` of jax arrays: distance_field (H, W) float32 m (recomputed on the
        padded map, so distances to padded cells count), occupancy (H, W) bool, integral_image
        (H+1, W+1) float32, resolution () float32 m.
    """
    return jax.tree.map(jnp.asarray, static_world_arrays(grid, pad_to, subdivide=subdivide))


def _world_grid(grid: Grid, pad_to, subdivide: int) -> Grid:
    """The padded, subdivided grid the world is built from (see static_world_from_grid)."""
    g = _subdivided(grid, subdivide)
    if pad_to is not None:
        try:
            ph, pw = (int(pad_to[0]), int(pad_to[1]))
        except (TypeError, ValueError, IndexError):
            raise ConfigError(f"must be (H, W), got {pad_to!r}", field="pad_to") from None
        if len(pad_to) != 2 or ph < g.height or pw < g.width:
            raise ConfigError(f"{tuple(pad_to)} is smaller than the map's {g.shape}",
                              field="pad_to")
        occ = np.ones((ph, pw), dtype=bool)
        occ[:g.height, :g.width] = g.occupancy
        g = Grid(occ, g.resolution, meta=g.meta)
    return g


def static_world_arrays(grid: Grid, pad_to: tuple[int, int] | None = None, *,
                        subdivide: int = 1) -> StaticWorld:
    """:func:`static_world_from_grid` as NumPy arrays (the same values and dtypes), for code
    that builds many worlds on the host and stacks them (``jaxnav.sim.batching``)."""
    g = _world_grid(grid, pad_to, subdivide)
    s = int(subdivide)
    if s > 1 and g.height % s == 0 and g.width % s == 0:
        # The padding is whole coarse cells: the same field from the coarse cells, bit for bit.
        coarse = np.ones((g.height // s, g.width // s), dtype=bool)
        coarse[:grid.height, :grid.width] = grid.occupancy
        field = Grid(coarse, grid.resolution).subdivided_distance_field(s, np.float32)
    else:
        field = g.distance_field.astype(np.float32)
    return StaticWorld(distance_field=field,
                       occupancy=np.asarray(g.occupancy),
                       integral_image=g.integral_image_as(np.float32),
                       resolution=np.float32(g.resolution))


def stack_static_worlds(grids: Sequence[Grid], *, subdivide: int = 1) -> StaticWorld:
    """Several maps as one batched :class:`StaticWorld` (leading axis B), padded to a common shape."""
    if len(grids) == 0:
        raise ConfigError("need at least one grid", field="grids")
    shapes = [static_world_shape(g, subdivide) for g in grids]
    pad = (max(s[0] for s in shapes), max(s[1] for s in shapes))
    worlds = [static_world_from_grid(g, pad, subdivide=subdivide) for g in grids]
    return jax.tree.map(lambda *xs: jnp.stack(xs), *worlds)
