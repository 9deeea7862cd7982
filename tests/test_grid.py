"""The uniform-grid spatial index against brute force."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from omniloc._jit import njit
from omniloc.errors import InputError, InputTypeError
from omniloc.world.grid import MAX_CELLS_PER_POINT, build_grid, close_pairs, query_radius, query_rect, radius_into

coord = st.floats(-50, 50, allow_nan=False, width=64)


def brute_radius(points, x, y, r):
    d2 = (points[:, 0] - x) ** 2 + (points[:, 1] - y) ** 2
    return np.flatnonzero(d2 <= r * r)


def brute_rect(points, x0, y0, x1, y1):
    inside = (points[:, 0] >= x0) & (points[:, 0] <= x1) & (points[:, 1] >= y0) & (points[:, 1] <= y1)
    return np.flatnonzero(inside)


@settings(max_examples=40)
@given(
    seed=st.integers(0, 2**31 - 1),
    n=st.integers(0, 300),
    cell=st.floats(0.05, 20),
    spread=st.floats(0.0, 40),
    x=coord,
    y=coord,
    r=st.floats(0, 30),
)
def test_radius_matches_brute_force(seed, n, cell, spread, x, y, r):
    rng = np.random.default_rng(seed)
    pts = rng.uniform(-spread, spread, (n, 2))
    if n > 3:  # duplicates and points on cell edges
        pts[1] = pts[0]
        pts[2] = np.round(pts[2] / cell) * cell
    grid = build_grid(pts, cell)
    np.testing.assert_array_equal(query_radius(grid, x, y, r), brute_radius(pts, x, y, r))
    # a query centred on a point finds it at radius 0
    if n:
        assert 0 in query_radius(grid, pts[0, 0], pts[0, 1], 0.0)


@settings(max_examples=40)
@given(
    seed=st.integers(0, 2**31 - 1),
    n=st.integers(0, 300),
    cell=st.floats(0.05, 20),
    corners=st.tuples(coord, coord, coord, coord),
)
def test_rect_matches_brute_force(seed, n, cell, corners):
    rng = np.random.default_rng(seed)
    pts = rng.uniform(-30, 30, (n, 2))
    x0, x1 = sorted(corners[:2])
    y0, y1 = sorted(corners[2:])
    grid = build_grid(pts, cell)
    np.testing.assert_array_equal(query_rect(grid, x0, y0, x1, y1), brute_rect(pts, x0, y0, x1, y1))


def test_rect_edges_are_inclusive():
    pts = np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 0.5]])
    grid = build_grid(pts, 1.0)
    np.testing.assert_array_equal(query_rect(grid, 0.0, 0.0, 1.0, 1.0), [0, 1])
    np.testing.assert_array_equal(query_rect(grid, 2.0, 0.5, 2.0, 0.5), [2])
    np.testing.assert_array_equal(query_rect(grid, 5.0, 5.0, 6.0, 6.0), [])


def test_cells_hold_each_point_once_in_ascending_order():
    rng = np.random.default_rng(3)
    pts = rng.uniform(0, 10, (500, 2))
    grid = build_grid(pts, 0.7)
    assert grid.cell_start[0] == 0 and grid.cell_start[-1] == len(pts)
    assert np.all(np.diff(grid.cell_start) >= 0)
    np.testing.assert_array_equal(np.sort(grid.cell_items), np.arange(len(pts)))
    for c in range(grid.nx * grid.ny):
        items = grid.cell_items[grid.cell_start[c] : grid.cell_start[c + 1]]
        assert np.all(np.diff(items) > 0)
        ix, iy = divmod(c, grid.ny)
        for i in items:  # the point lies in its cell (the last row/column also holds the far edge)
            assert grid.origin_x + ix * grid.cell <= pts[i, 0] <= grid.origin_x + (ix + 1) * grid.cell
            assert grid.origin_y + iy * grid.cell <= pts[i, 1] <= grid.origin_y + (iy + 1) * grid.cell


def test_memory_stays_linear_for_a_tiny_cell():
    pts = np.array([[-1000.0, -1000.0], [1000.0, 1000.0], [0.0, 0.0]])
    grid = build_grid(pts, 1e-6)
    assert grid.nx * grid.ny <= MAX_CELLS_PER_POINT * len(pts) + 64
    np.testing.assert_array_equal(query_radius(grid, 0.0, 0.0, 1e-9), [2])
    np.testing.assert_array_equal(query_radius(grid, 0.0, 0.0, 3000.0), [0, 1, 2])


@njit
def _count_near_each(grid, radius):
    out = np.empty(len(grid.points), dtype=np.int64)
    counts = np.empty(len(grid.points), dtype=np.int64)
    for i in range(len(grid.points)):
        counts[i] = radius_into(grid, grid.points[i, 0], grid.points[i, 1], radius, out)
    return counts


def test_kernel_form_is_callable_from_numba():
    rng = np.random.default_rng(5)
    pts = rng.uniform(-5, 5, (200, 2))
    grid = build_grid(pts, 1.0)
    counts = _count_near_each(grid, 1.3)
    expect = [len(brute_radius(pts, px, py, 1.3)) for px, py in pts]
    np.testing.assert_array_equal(counts, expect)


@pytest.mark.parametrize(
    "points, cell, error",
    [
        (np.zeros((3, 3)), 1.0, InputError),
        ([[0.0, np.nan]], 1.0, InputError),
        ([["a", "b"]], 1.0, InputTypeError),
        ([[0.0, 0.0]], 0.0, InputError),
        ([[0.0, 0.0]], float("inf"), InputError),
        ([[0.0, 0.0]], "1", InputTypeError),
    ],
)
def test_bad_build_input_is_an_input_error(points, cell, error):
    with pytest.raises(error):
        build_grid(points, cell)


def test_bad_query_input_is_an_input_error():
    grid = build_grid([[0.0, 0.0]], 1.0)
    with pytest.raises(InputError, match="radius"):
        query_radius(grid, 0.0, 0.0, -1.0)
    with pytest.raises(InputError, match="x"):
        query_radius(grid, float("nan"), 0.0, 1.0)
    with pytest.raises(InputError, match="rectangle"):
        query_rect(grid, 1.0, 0.0, 0.0, 1.0)
    with pytest.raises(InputTypeError, match="grid"):
        query_radius("grid", 0.0, 0.0, 1.0)


def brute_pairs(points, radius, labels):
    n = len(points)
    out = []
    for i in range(n):
        for j in range(i + 1, n):
            if labels[i] == labels[j] and np.sum((points[i] - points[j]) ** 2) <= radius * radius:
                out.append((i, j))
    return np.array(out, dtype=np.int64).reshape(-1, 2)


@settings(max_examples=30)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(0, 120), radius=st.floats(0, 5), n_labels=st.integers(1, 5))
def test_close_pairs_match_brute_force(seed, n, radius, n_labels):
    rng = np.random.default_rng(seed)
    pts = rng.uniform(-6, 6, (n, 2))
    if n > 2:
        pts[1] = pts[0]  # a coincident pair
    labels = rng.integers(0, n_labels, n)
    np.testing.assert_array_equal(close_pairs(pts, radius, labels), brute_pairs(pts, radius, labels))
    np.testing.assert_array_equal(close_pairs(pts, radius), brute_pairs(pts, radius, np.zeros(n)))


def test_close_pairs_in_chunks(monkeypatch):
    import omniloc.world.grid as grid_module

    rng = np.random.default_rng(1)
    pts = rng.uniform(0, 1, (150, 2))  # crowded: every point near every other
    expect = close_pairs(pts, 0.3)
    monkeypatch.setattr(grid_module, "_PAIR_CHUNK", 7)
    np.testing.assert_array_equal(close_pairs(pts, 0.3), expect)
    np.testing.assert_array_equal(expect, brute_pairs(pts, 0.3, np.zeros(150)))


def test_close_pairs_rejects_bad_labels():
    with pytest.raises(InputError, match="labels"):
        close_pairs([[0.0, 0.0], [1.0, 1.0]], 1.0, labels=[0])
    with pytest.raises(InputError, match="radius"):
        close_pairs([[0.0, 0.0]], -1.0)
