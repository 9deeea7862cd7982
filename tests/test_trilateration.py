"""Trilateration, multilateration, covariance and DOP: properties (Hypothesis) and statistics."""

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from omniloc.localize.trilateration import (
    DegenerateGeometryError,
    dop,
    flatness,
    multilaterate,
    multilaterate_with_covariance,
    multilateration_covariance,
    trilaterate,
    trilateration_covariance,
)

coord = st.floats(-20.0, 20.0, allow_nan=False, allow_infinity=False)
point = st.tuples(coord, coord)


def _scene(anchors, p):
    a = np.asarray(anchors, dtype=float)
    p = np.asarray(p, dtype=float)
    return a, p, max(float(np.abs(np.vstack([a, p[None]])).max()), 1.0)


def _well_conditioned(a, scale, min_flat=0.05):
    """Non-collinear and no two anchors nearly on top of each other."""
    if flatness(a) < min_flat:
        return False
    d = np.sqrt(((a[:, None] - a[None]) ** 2).sum(-1))
    return d[np.triu_indices(len(a), 1)].min() > 0.05 * scale


def _rot(th):
    c, s = math.cos(th), math.sin(th)
    return np.array([[c, -s], [s, c]])


# --------------------------------------------------------------------------- exactness


@given(st.lists(point, min_size=3, max_size=3), point)
def test_trilaterate_exact_ranges_give_the_position(anchors, p):
    a, p, scale = _scene(anchors, p)
    assume(_well_conditioned(a, scale))
    d = np.linalg.norm(a - p, axis=1)
    assert np.allclose(trilaterate(a, d), p, rtol=0, atol=1e-9 * scale)


@given(st.lists(point, min_size=3, max_size=8), point)
def test_multilaterate_exact_ranges_give_the_position(anchors, p):
    a, p, scale = _scene(anchors, p)
    assume(_well_conditioned(a, scale))
    d = np.linalg.norm(a - p, axis=1)
    assert np.allclose(multilaterate(a, d), p, rtol=0, atol=1e-9 * scale)


@given(st.lists(point, min_size=3, max_size=3), point)
def test_multilaterate_with_three_anchors_equals_trilaterate(anchors, p):
    a, p, scale = _scene(anchors, p)
    assume(_well_conditioned(a, scale))
    d = np.linalg.norm(a - p, axis=1)
    assert np.allclose(multilaterate(a, d), trilaterate(a, d), rtol=0, atol=1e-9 * scale)


@given(st.lists(point, min_size=3, max_size=3), point, st.floats(0.1, 50.0))
def test_3d_ranges_at_one_height_give_the_horizontal_answer(anchors, p, height):
    """docs/paper.md: the common vertical term cancels in the closed form."""
    a, p, scale = _scene(anchors, p)
    assume(_well_conditioned(a, scale))
    d = np.linalg.norm(a - p, axis=1)
    d3 = np.sqrt(d**2 + height**2)
    s = max(scale, height)
    assert np.allclose(trilaterate(a, d3), trilaterate(a, d), rtol=0, atol=1e-9 * s)
    assert np.allclose(trilaterate(a, d3), p, rtol=0, atol=1e-9 * s)


# --------------------------------------------------------------------------- invariance


@given(
    st.lists(point, min_size=3, max_size=6),
    point,
    st.floats(-math.pi, math.pi),
    point,
    st.integers(0, 2**32 - 1),
)
def test_moving_the_scene_moves_the_answer(anchors, p, th, shift, seed):
    a, p, scale = _scene(anchors, p)
    assume(_well_conditioned(a, scale))
    # away from the anchors: the cost has a kink at each anchor, where minima need not be unique
    assume(np.linalg.norm(a - p, axis=1).min() > 0.1 * scale)
    rng = np.random.default_rng(seed)
    d = np.linalg.norm(a - p, axis=1) + rng.normal(0, 0.01 * scale, len(a))
    d = np.abs(d)
    R, t = _rot(th), np.asarray(shift)
    a2 = a @ R.T + t
    tol = 1e-7 * (scale + np.abs(t).max())
    p_ml = multilaterate(a, d)
    assert np.allclose(multilaterate(a2, d), R @ p_ml + t, rtol=0, atol=tol)
    if len(a) == 3:
        assert np.allclose(trilaterate(a2, d), R @ trilaterate(a, d) + t, rtol=0, atol=tol)
    # DOP is a property of the geometry only
    assert dop(a2, R @ p + t) == pytest.approx(dop(a, p), rel=1e-9)


def test_stacked_input_solves_every_triple():
    rng = np.random.default_rng(3)
    a = rng.uniform(-5, 5, (4, 6, 3, 2))
    p = rng.uniform(-5, 5, (4, 6, 2))
    d = np.linalg.norm(a - p[..., None, :], axis=-1)
    out = trilaterate(a, d)
    assert out.shape == (4, 6, 2)
    for i in range(4):
        for j in range(6):
            assert np.allclose(out[i, j], trilaterate(a[i, j], d[i, j]), atol=1e-12)
    assert np.allclose(out, p, atol=1e-6)


@pytest.mark.parametrize("scale", [1e-160, 1e-120, 1e120, 1e200])
def test_stacked_triples_of_very_different_scale_are_each_scaled_alone(scale):
    """One triple far outside the safe range for squares must not set the scale of the others:
    each answer in a stack is its answer alone (bit for bit), and exact."""
    a = np.array([[0.0, 0.0], [4.0, 0.0], [0.0, 3.0]])
    p = np.array([1.0, 2.0])
    d = np.linalg.norm(a - p, axis=1)
    a2 = np.array([[-2.0, 1.0], [3.0, 5.0], [1.0, -4.0]])  # another metre-size triple
    d2 = np.linalg.norm(a2 - p, axis=1)
    stack_a, stack_d = np.stack([a, a * scale, a2]), np.stack([d, d * scale, d2])
    out = trilaterate(stack_a, stack_d)
    for i in range(3):
        np.testing.assert_array_equal(out[i], trilaterate(stack_a[i], stack_d[i]))
    np.testing.assert_allclose(out / np.array([[1.0], [scale], [1.0]]), [p, p, p], rtol=1e-9)
    # and deeper stacks: the tiny or huge triple anywhere in a (2, 2) stack
    out4 = trilaterate(np.stack([stack_a[:2], stack_a[1:]]), np.stack([stack_d[:2], stack_d[1:]]))
    np.testing.assert_array_equal(out4, np.stack([out[:2], out[1:]]))


def test_distances_beyond_any_finite_position_raise_not_nan():
    """Anchors 1e-170 m apart and distances of 1 m: no finite position, a DegenerateGeometryError (no
    endless rescaling, no NaN)."""
    a = np.array([[0.0, 0.0], [4.0, 0.0], [0.0, 3.0]])
    with np.errstate(all="ignore"):
        with pytest.raises(DegenerateGeometryError, match="no finite position"):
            trilaterate(a * 1e-170, [1.0, 1.0, 1.0000001])
        with pytest.raises(DegenerateGeometryError, match=r"no finite position at index \(1,\)"):
            trilaterate(np.stack([a, a * 1e-170]), [[1.0, 1.0, 1.0], [1.0, 1.0, 1.0000001]])
    np.testing.assert_allclose(trilaterate(a * 1e-101, [1.0, 1.0, 1.0]), [2e-101, 1.5e-101])  # was a RecursionError
    assert np.isfinite(multilaterate(a * 1e-101, [1.0, 1.0, 1.0])).all()  # was a RecursionError too
    with np.errstate(all="ignore"), pytest.raises(DegenerateGeometryError, match="no finite position"):
        multilaterate(a * 1e-170, [1.0, 1.0, 1.0])


def test_least_squares_minimises_the_weighted_cost():
    """The answer is a minimum: every small step makes the cost larger."""
    rng = np.random.default_rng(4)
    a = rng.uniform(-4, 4, (6, 2))
    p = np.array([0.7, -0.3])
    d = np.linalg.norm(a - p, axis=1) + rng.normal(0, 0.05, 6)
    w = rng.uniform(0.2, 3.0, 6)
    est = multilaterate(a, d, w)

    def cost(q):
        return float((w * (np.linalg.norm(a - q, axis=1) - d) ** 2).sum())

    c0 = cost(est)
    for ang in np.linspace(0, 2 * np.pi, 16, endpoint=False):
        step = 1e-4 * np.array([math.cos(ang), math.sin(ang)])
        assert cost(est + step) > c0
    # and it is not the unweighted answer
    assert not np.allclose(est, multilaterate(a, d), atol=1e-6)


# --------------------------------------------------------------------------- degeneracy


@given(point, point, st.lists(st.floats(-3, 3), min_size=3, max_size=6), st.floats(-1e-9, 1e-9))
def test_collinear_anchors_raise(p0, direction, ts, wobble):
    p0, dvec = np.asarray(p0), np.asarray(direction)
    assume(np.linalg.norm(dvec) > 0.1)
    ts = np.asarray(ts)
    assume(np.ptp(ts) > 0.1)
    normal = np.array([-dvec[1], dvec[0]]) / np.linalg.norm(dvec)
    a = p0 + ts[:, None] * dvec + wobble * normal * np.arange(len(ts))[:, None]
    d = np.linalg.norm(a - (p0 + normal), axis=1)
    with pytest.raises(DegenerateGeometryError, match="collinear"):
        multilaterate(a, d)
    if len(a) == 3:
        with pytest.raises(DegenerateGeometryError, match="collinear"):
            trilaterate(a, d)


def test_degenerate_error_is_a_value_error_and_threshold_is_relative():
    assert issubclass(DegenerateGeometryError, ValueError)
    tri = np.array([[0.0, 0.0], [1.0, 0.0], [0.5, 1e-7]])  # flatness 2e-7
    for s in (1e-3, 1.0, 1e4):
        with pytest.raises(DegenerateGeometryError):
            trilaterate(tri * s, [1.0, 1.0, 1.0])
        ok = np.array([[0.0, 0.0], [1.0, 0.0], [0.5, 1e-5]]) * s  # flatness 2e-5
        trilaterate(ok, [s, s, s])
    stacked = np.stack([np.array([[0, 0], [4, 0], [0, 3]]), np.array([[0, 0], [1, 1], [2, 2]])])
    with pytest.raises(DegenerateGeometryError, match=r"index \(1,\)"):
        trilaterate(stacked, np.ones((2, 3)))


# --------------------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    "anchors, distances, match",
    [
        ([[0, 0], [1, 0]], [1, 1], "anchors"),
        ([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [1, 1, 1], "anchors"),
        ([[0, 0], [1, 0], [0, np.nan]], [1, 1, 1], "anchors"),
        ([[0, 0], [1, 0], [0, 1]], [1, 1], "distances"),
        ([[0, 0], [1, 0], [0, 1]], [1, -1, 1], "distances"),
        ([[0, 0], [1, 0], [0, 1]], [1, np.inf, 1], "distances"),
    ],
)
def test_bad_input_raises_value_error_naming_the_argument(anchors, distances, match):
    with pytest.raises(ValueError, match=match):
        trilaterate(anchors, distances)
    with pytest.raises(ValueError, match=match):
        multilaterate(anchors, distances)


@pytest.mark.parametrize("value, error, match", [
    (0, "InputError", r"min_flatness: must be in \(0, 1\].*got 0"),
    (-1, "InputError", r"min_flatness: must be in \(0, 1\].*got -1"),
    (1.5, "InputError", r"min_flatness: must be in \(0, 1\].*got 1.5"),
    (float("nan"), "InputError", "min_flatness: expected a finite number"),
    (float("inf"), "InputError", "min_flatness: expected a finite number"),
    ("x", "InputTypeError", "min_flatness: expected a number, got str"),
    (None, "InputTypeError", "min_flatness: expected a number, got NoneType"),
])
def test_min_flatness_is_checked(value, error, match):
    """0 or less used to accept collinear anchors (NaN, -inf), NaN gave an odd message, a str a numpy error."""
    import omniloc.errors

    exc = getattr(omniloc.errors, error)
    for anchors in ([[0, 0], [1, 0], [2, 0]], [[0, 0], [4, 0], [0, 3]]):
        with pytest.raises(exc, match=match):
            trilaterate(anchors, [1, 1, 1], min_flatness=value)
        with pytest.raises(exc, match=match):
            multilaterate(anchors, [1, 1, 1], min_flatness=value)
    assert np.isfinite(trilaterate([[0, 0], [4, 0], [0, 3]], [1, 1, 1], min_flatness=np.float32(0.3))).all()
    with pytest.raises(DegenerateGeometryError, match="flatness 0.48 < 1"):  # 1 is allowed: no triangle reaches it
        trilaterate([[0, 0], [4, 0], [0, 3]], [1, 1, 1], min_flatness=1)


def test_bad_weights_and_dop_input():
    a = [[0, 0], [4, 0], [0, 3], [4, 3]]
    with pytest.raises(ValueError, match="weights"):
        multilaterate(a, [1, 1, 1, 1], weights=[1, 1, -1, 1])
    with pytest.raises(ValueError, match="weights"):
        multilaterate(a, [1, 1, 1, 1], weights=[1, 0, 0, 1])
    with pytest.raises(ValueError, match="position"):
        dop(a, [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="anchors"):
        dop([[0, 0], [1, 0]], [0.5, 0.5])
    with pytest.raises(ValueError, match="range_std"):
        multilateration_covariance(a, [1, 1], [0.1, 0.1])


# --------------------------------------------------------------------------- DOP


def test_dop_known_values():
    square = np.array([[1, 0], [0, 1], [-1, 0], [0, -1]], dtype=float)
    assert dop(square, [0.0, 0.0]) == pytest.approx(1.0)  # J'J = 2 I
    tri = np.array([[math.cos(t), math.sin(t)] for t in np.radians([90, 210, 330])])
    assert dop(tri, [0.0, 0.0]) == pytest.approx(math.sqrt(4 / 3))  # J'J = 1.5 I
    line = np.array([[0, 0], [1, 0], [2, 0]], dtype=float)
    assert dop(line, [5.0, 0.0]) == math.inf
    # 3-D ranges from below: an anchor overhead adds nothing, so the DOP grows
    a3 = np.c_[square, np.full(4, 4.0)]
    assert dop(a3, [0.0, 0.0, 0.0]) == pytest.approx(math.sqrt(17))
    grid = dop(square[None], np.array([[0.0, 0.0], [0.3, 0.1]]))
    assert grid.shape == (2,) and grid[0] == pytest.approx(1.0)


# --------------------------------------------------------------------------- covariance (statistics)


@pytest.mark.parametrize("weighted", [True, False])
@pytest.mark.parametrize("geometry", ["square", "wide", "skewed"])
def test_reported_covariance_matches_the_spread_of_estimates(geometry, weighted):
    anchors = {
        "square": [[0, 0], [5, 0], [5, 5], [0, 5]],
        "wide": [[-3, 0], [3, 0.5], [0, 4], [1, -2], [-2, 3]],
        "skewed": [[0, 0], [6, 0], [3, 1.2]],
    }[geometry]
    a = np.asarray(anchors, dtype=float)
    p = np.array([2.2, 1.4]) if geometry != "wide" else np.array([0.4, 1.0])
    sigma = np.linspace(0.005, 0.015, len(a))
    w = 1 / sigma**2 if weighted else None  # unweighted: the sandwich formula
    rng = np.random.default_rng(20240611)
    d0 = np.linalg.norm(a - p, axis=1)
    n = 2000
    est = np.array([multilaterate(a, d0 + rng.normal(0, sigma), w) for _ in range(n)])
    S = np.cov(est.T)
    P = multilateration_covariance(a, p, sigma, w)
    # whiten: eigenvalues of P^-1/2 S P^-1/2 must be close to 1
    L = np.linalg.cholesky(P)
    Li = np.linalg.inv(L)
    ev = np.linalg.eigvalsh(Li @ S @ Li.T)
    assert np.all(ev > 0.82) and np.all(ev < 1.18), ev
    assert np.allclose(est.mean(axis=0), p, atol=4 * math.sqrt(np.trace(P) / n) + 1e-4)
    # the variant returns the same thing at its own estimate
    p1, P1 = multilaterate_with_covariance(a, d0, sigma, w)
    assert np.allclose(p1, p, atol=1e-9) and np.allclose(P1, P)


def test_closed_form_covariance_matches_the_spread_of_estimates():
    a = np.array([[0, 0], [6, 0], [3, 1.2]], dtype=float)
    p = np.array([2.5, 3.0])
    sigma = np.array([0.004, 0.01, 0.007])
    rng = np.random.default_rng(7)
    d0 = np.linalg.norm(a - p, axis=1)
    est = np.array([trilaterate(a, d0 + rng.normal(0, sigma)) for _ in range(3000)])
    S = np.cov(est.T)
    P = trilateration_covariance(a, d0, sigma)
    Li = np.linalg.inv(np.linalg.cholesky(P))
    ev = np.linalg.eigvalsh(Li @ S @ Li.T)
    assert np.all(ev > 0.85) and np.all(ev < 1.15), ev


@settings(max_examples=25)
@given(st.lists(point, min_size=3, max_size=6), point)
def test_covariance_scales_with_the_noise_and_matches_dop(anchors, p):
    a, p, scale = _scene(anchors, p)
    assume(_well_conditioned(a, scale, 0.1))
    assume(np.linalg.norm(a - p, axis=1).min() > 0.05 * scale)
    P1 = multilateration_covariance(a, p, 0.01)
    P2 = multilateration_covariance(a, p, 0.02)
    assert np.allclose(P2, 4 * P1, rtol=1e-9)
    assert math.sqrt(np.trace(P1)) / 0.01 == pytest.approx(dop(a, p), rel=1e-6)
