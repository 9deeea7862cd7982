"""The compiled queries of :mod:`omniloc.world.grid` (imported from there): kernels call these
with a :class:`~omniloc.world.grid.PointGrid` and a preallocated output array."""

import math

import numpy as np

from .._jit import njit
from .grid import PointGrid

__all__ = ["radius_into", "rect_into"]


@njit(inner=True)
def _cell_range(lo: float, hi: float, origin: float, cell: float, n: int):
    """First and last cell index (inclusive) along one axis overlapping [lo, hi]; first > last when none."""
    a = (lo - origin) / cell
    b = (hi - origin) / cell
    if b < 0.0 or a >= n:
        return 1, 0
    first = 0 if a < 0.0 else int(math.floor(a))
    last = n - 1 if b >= n else int(math.floor(b))
    return first, last


@njit
def rect_into(grid: PointGrid, x_min: float, y_min: float, x_max: float, y_max: float, out: np.ndarray) -> int:
    """Compiled query: write the indices of the points with x_min <= x <= x_max and
    y_min <= y <= y_max [m] into ``out[:count]`` and return ``count``.

    No validation: ``out`` must be an int64 array with room for every point of
    the grid. Indices come grouped by cell, not sorted.
    """
    ax, bx = _cell_range(x_min, x_max, grid.origin_x, grid.cell, grid.nx)
    ay, by = _cell_range(y_min, y_max, grid.origin_y, grid.cell, grid.ny)
    count = 0
    pts = grid.points
    for ix in range(ax, bx + 1):
        for iy in range(ay, by + 1):
            c = ix * grid.ny + iy
            for k in range(grid.cell_start[c], grid.cell_start[c + 1]):
                i = grid.cell_items[k]
                if x_min <= pts[i, 0] <= x_max and y_min <= pts[i, 1] <= y_max:
                    out[count] = i
                    count += 1
    return count


@njit
def radius_into(grid: PointGrid, x: float, y: float, radius: float, out: np.ndarray) -> int:
    """Compiled query: write the indices of the points within ``radius`` [m] of (x, y)
    (distance <= radius) into ``out[:count]`` and return ``count``.

    No validation: ``out`` must be an int64 array with room for every point of
    the grid. Indices come grouped by cell, not sorted.
    """
    ax, bx = _cell_range(x - radius, x + radius, grid.origin_x, grid.cell, grid.nx)
    ay, by = _cell_range(y - radius, y + radius, grid.origin_y, grid.cell, grid.ny)
    r2 = radius * radius
    count = 0
    pts = grid.points
    for ix in range(ax, bx + 1):
        for iy in range(ay, by + 1):
            c = ix * grid.ny + iy
            for k in range(grid.cell_start[c], grid.cell_start[c + 1]):
                i = grid.cell_items[k]
                dx = pts[i, 0] - x
                dy = pts[i, 1] - y
                if dx * dx + dy * dy <= r2:
                    out[count] = i
                    count += 1
    return count
