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
``_grid_kernels.radius_into`` / ``rect_into`` (compiled functions that do not
validate); Python code calls :func:`build_grid`, :func:`query_radius`,
:func:`query_rect` and :func:`close_pairs`, which check their inputs.

Building the index and :func:`close_pairs` are plain numpy, so loading a world
file does not import numba; the two compiled queries live in
``omniloc.world._grid_kernels`` and are imported from here on first use.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ..errors import InputError, InputTypeError

__all__ = ["PointGrid", "build_grid", "query_radius", "query_rect", "close_pairs",
           "MAX_CELLS_PER_POINT"]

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
    from ._grid_kernels import radius_into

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
    from ._grid_kernels import rect_into

    out = np.empty(len(grid.points), dtype=np.int64)
    count = rect_into(grid, x_min, y_min, x_max, y_max, out)
    return np.sort(out[:count])


def __getattr__(name):
    # the compiled queries, imported (and numba with them) only when asked for
    if name in ("radius_into", "rect_into"):
        from . import _grid_kernels

        return getattr(_grid_kernels, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


_PAIR_CHUNK = 1 << 20  # candidate pairs examined at once: bounds the memory of close_pairs


def close_pairs(points, radius: float, labels=None) -> np.ndarray:
    """Every pair of points at most ``radius`` [m] apart (and with equal labels, when given).

    Linear in the number of points for points that are not crowded (each
    point visits the 3 x 3 cells of side >= ``radius`` around it); memory is
    bounded by examining candidate pairs in chunks.

    Parameters
    ----------
    points : array_like, shape (n, 2)
        Point coordinates x, y [m].
    radius : float
        Largest distance [m] of a pair, >= 0 and finite; distance <= radius counts.
    labels : array_like of int, shape (n,), optional
        Only points with equal labels pair up (e.g. beacons with one code).

    Returns
    -------
    ndarray of int64, shape (m, 2)
        Pairs (i, j) with i < j, sorted by i then j.
    """
    pts = _as_points(points)
    radius = _finite("radius", radius)
    if radius < 0:
        raise InputError(f"radius: must be >= 0, got {radius!r}")
    n = len(pts)
    if labels is None:
        lab = np.zeros(n, dtype=np.int64)
    else:
        lab = np.asarray(labels)
        if lab.shape != (n,) or not np.issubdtype(lab.dtype, np.integer):
            raise InputError(f"labels: expected {n} integers, one per point, got shape {lab.shape} of {lab.dtype}")
        lab = np.unique(lab, return_inverse=True)[1].astype(np.int64)
    if n < 2:
        return np.zeros((0, 2), dtype=np.int64)
    grid = build_grid(pts, max(radius, 1e-9))
    ix = np.minimum(((pts[:, 0] - grid.origin_x) / grid.cell).astype(np.int64), grid.nx - 1)
    iy = np.minimum(((pts[:, 1] - grid.origin_y) / grid.cell).astype(np.int64), grid.ny - 1)
    cells = grid.nx * grid.ny
    keys = lab * cells + ix * grid.ny + iy
    order = np.argsort(keys, kind="stable")
    sorted_keys = keys[order]
    r2 = radius * radius
    found = []
    for dx in (-1, 0, 1):
        for dy in (-1, 0, 1):
            jx, jy = ix + dx, iy + dy
            inside = (jx >= 0) & (jx < grid.nx) & (jy >= 0) & (jy < grid.ny)
            nb = lab * cells + jx * grid.ny + jy
            lo = np.where(inside, np.searchsorted(sorted_keys, nb, "left"), 0)
            hi = np.where(inside, np.searchsorted(sorted_keys, nb, "right"), 0)
            found += _pairs_in_ranges(pts, order, lo, hi, r2)
    if not found:
        return np.zeros((0, 2), dtype=np.int64)
    pairs = np.concatenate(found)
    return pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]


def _pairs_in_ranges(pts, order, lo, hi, r2) -> list:
    """Pairs (i, order[k]) for k in [lo[i], hi[i]) with i < order[k] and squared distance <= r2, in chunks."""
    counts = hi - lo
    ends = np.cumsum(counts)
    out = []
    start = 0
    while start < len(counts):
        base = ends[start - 1] if start else 0
        stop = max(int(np.searchsorted(ends, base + _PAIR_CHUNK, "right")), start + 1)
        c = counts[start:stop]
        i = np.repeat(np.arange(start, stop, dtype=np.int64), c)
        first = np.repeat(lo[start:stop] - (np.cumsum(c) - c), c)
        j = order[first + np.arange(len(i))]
        keep = i < j
        i, j = i[keep], j[keep]
        d = pts[i] - pts[j]
        close = (d * d).sum(axis=1) <= r2
        if close.any():
            out.append(np.column_stack([i[close], j[close]]))
        start = stop
    return out
