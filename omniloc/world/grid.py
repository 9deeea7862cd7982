"""A uniform-grid spatial index over 2-D points (beacon centres on the ceiling).

The points are bucketed into square cells of one size; a query visits only the
cells that overlap its disk or rectangle, so its cost depends on how many
points lie near the query, not on how many points the index holds. The index
is a :class:`PointGrid` named tuple of plain arrays in compressed sparse row
(CSR) form:

- ``cell_start[c] : cell_start[c + 1]`` is the slice of ``cell_items`` that
  holds the indices of the points in cell ``c``, in ascending order;
- cell ``c = ix * ny + iy`` covers ``origin + (ix, iy) * cell`` to
  ``origin + (ix + 1, iy + 1) * cell`` [m].

numba kernels take a ``PointGrid`` as one argument and call
:func:`radius_into` / :func:`rect_into` (compiled functions that do not
validate); Python code calls :func:`build_grid`, :func:`query_radius` and
:func:`query_rect`, which check their inputs.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .._jit import njit
from ..errors import InputError, InputTypeError

__all__ = ["PointGrid", "build_grid", "query_radius", "query_rect", "radius_into", "rect_into", "MAX_CELLS_PER_POINT"]

#: The grid never has more than this many cells per point (plus 64): a cell size
#: smaller than that allows is enlarged, so memory stays linear in the points.
MAX_CELLS_PER_POINT = 4


class PointGrid(NamedTuple):
    """A uniform grid over 2-D points, as arrays that numba kernels accept.

    Attributes
    ----------
    points : ndarray, shape (n, 2), float64
        The indexed points (x, y) [m], in the order given to :func:`build_grid`.
    origin_x, origin_y : float
        Lower-left corner of cell (0, 0) [m].
    cell : float
        Side of a cell [m].
    nx, ny : int
        Number of cells along x and y (at least 1 each).
    cell_start : ndarray, shape (nx * ny + 1,), int64
        Start of each cell's slice of ``cell_items``.
    cell_items : ndarray, shape (n,), int64
        Point indices, grouped by cell, ascending within a cell.
    """

    points: np.ndarray
    origin_x: float
    origin_y: float
    cell: float
    nx: int
    ny: int
    cell_start: np.ndarray
    cell_items: np.ndarray


def _as_points(points) -> np.ndarray:
    try:
        pts = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputTypeError(f"points: expected an (n, 2) array of numbers [m], got {type(points).__name__}") from None
    if pts.size == 0:
        return np.zeros((0, 2))
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise InputError(f"points: expected an (n, 2) array of x, y [m], got shape {pts.shape}")
    if not np.isfinite(pts).all():
        raise InputError("points: every x, y must be finite, got a NaN or infinity")
    return np.ascontiguousarray(pts)


def _positive(name: str, value) -> float:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InputTypeError(f"{name}: expected a number, got {type(value).__name__} {value!r}")
    value = float(value)
    if not (math.isfinite(value) and value > 0):
        raise InputError(f"{name}: must be a finite number > 0, got {value!r}")
    return value


def _finite(name: str, value) -> float:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InputTypeError(f"{name}: expected a number, got {type(value).__name__} {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise InputError(f"{name}: must be finite, got {value!r}")
    return value


def build_grid(points, cell: float) -> PointGrid:
    """Index 2-D points in a uniform grid of square cells.

    Parameters
    ----------
    points : array_like, shape (n, 2)
        Point coordinates x, y [m]; n may be 0.
    cell : float
        Wanted cell side [m], > 0. A good choice is the typical query radius.
        When the points' bounding box would need more than
        ``MAX_CELLS_PER_POINT * n + 64`` cells, the side is enlarged until it
        does not (so memory stays linear in n); queries stay exact.

    Returns
    -------
    PointGrid

    Raises
    ------
    InputError, InputTypeError
        For points that are not an (n, 2) array of finite numbers, or a cell
        size that is not a finite number > 0.
    """
    pts = _as_points(points)
    cell = _positive("cell", cell)
    n = len(pts)
    lo = pts.min(axis=0) if n else np.zeros(2)
    extent = (pts.max(axis=0) - lo) if n else np.zeros(2)
    budget = MAX_CELLS_PER_POINT * n + 64
    while (math.floor(extent[0] / cell) + 1) * (math.floor(extent[1] / cell) + 1) > budget:
        cell *= 1.5
    nx, ny = int(math.floor(extent[0] / cell)) + 1, int(math.floor(extent[1] / cell)) + 1
    ix = np.minimum(((pts[:, 0] - lo[0]) / cell).astype(np.int64), nx - 1)
    iy = np.minimum(((pts[:, 1] - lo[1]) / cell).astype(np.int64), ny - 1)
    cell_of = ix * ny + iy
    order = np.argsort(cell_of, kind="stable").astype(np.int64)
    counts = np.bincount(cell_of, minlength=nx * ny)
    cell_start = np.zeros(nx * ny + 1, dtype=np.int64)
    np.cumsum(counts, out=cell_start[1:])
    return PointGrid(pts, float(lo[0]), float(lo[1]), float(cell), nx, ny, cell_start, order)


@njit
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


def _check_grid(grid) -> None:
    if not isinstance(grid, PointGrid):
        raise InputTypeError(f"grid: expected a PointGrid from build_grid, got {type(grid).__name__}")


def query_radius(grid: PointGrid, x: float, y: float, radius: float) -> np.ndarray:
    """Indices of the grid's points within ``radius`` [m] of (x, y) [m], ascending.

    Parameters
    ----------
    grid : PointGrid
        From :func:`build_grid`.
    x, y : float
        Query centre [m].
    radius : float
        Query radius [m], >= 0; a point exactly ``radius`` away is included.

    Returns
    -------
    ndarray of int64
    """
    _check_grid(grid)
    x, y = _finite("x", x), _finite("y", y)
    radius = _finite("radius", radius)
    if radius < 0:
        raise InputError(f"radius: must be >= 0, got {radius!r}")
    out = np.empty(len(grid.points), dtype=np.int64)
    count = radius_into(grid, x, y, radius, out)
    return np.sort(out[:count])


def query_rect(grid: PointGrid, x_min: float, y_min: float, x_max: float, y_max: float) -> np.ndarray:
    """Indices of the grid's points in the axis-aligned rectangle [x_min, x_max] x [y_min, y_max] [m], ascending.

    Parameters
    ----------
    grid : PointGrid
        From :func:`build_grid`.
    x_min, y_min, x_max, y_max : float
        Rectangle corners [m], edges included; ``x_min <= x_max`` and ``y_min <= y_max``.

    Returns
    -------
    ndarray of int64
    """
    _check_grid(grid)
    x_min, y_min = _finite("x_min", x_min), _finite("y_min", y_min)
    x_max, y_max = _finite("x_max", x_max), _finite("y_max", y_max)
    if x_min > x_max or y_min > y_max:
        raise InputError(
            f"rectangle: expected x_min <= x_max and y_min <= y_max, got x {x_min!r}..{x_max!r}, y {y_min!r}..{y_max!r}"
        )
    out = np.empty(len(grid.points), dtype=np.int64)
    count = rect_into(grid, x_min, y_min, x_max, y_max, out)
    return np.sort(out[:count])
