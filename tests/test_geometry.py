"""SE(2) helpers: identities (Hypothesis) and exact arc integration."""

import math

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from omniloc.geometry.se2 import apply, compose, integrate_twist, inverse, matrix_to_xyt, wrap_angle, xyt_to_matrix

coord = st.floats(-10, 10, allow_nan=False)
angle = st.floats(-10, 10, allow_nan=False)
poses = st.tuples(coord, coord, angle).map(np.array)


def same_pose(a, b, tol=1e-9):
    return np.allclose(a[:2], b[:2], atol=tol) and abs(wrap_angle(a[2] - b[2])) < tol


def test_wrap_angle_kernel_is_wrap_angle():
    """Compiled kernels wrap with the formula of wrap_angle: the same bits, never -pi."""
    from omniloc.geometry.arc import wrap_angle_kernel

    edge = [math.pi, -math.pi, math.pi + 4.5e-16, -1e-20, 3 * math.pi, -3 * math.pi, 1e6, 0.0, -0.0]
    values = edge + list(np.random.default_rng(3).uniform(-20, 20, 200))
    for a in values:
        w = wrap_angle(float(a))
        assert -math.pi < w <= math.pi
        assert wrap_angle_kernel(float(a)) == w == float(wrap_angle(np.array([a]))[0])
    assert math.isnan(wrap_angle_kernel(math.nan)) and math.isnan(wrap_angle_kernel(math.inf))


def test_wrap_angle_range():
    a = np.linspace(-20, 20, 4001)
    w = wrap_angle(a)
    assert np.all(w > -math.pi) and np.all(w <= math.pi)
    assert np.allclose(np.cos(w), np.cos(a)) and np.allclose(np.sin(w), np.sin(a))
    assert wrap_angle(math.pi) == math.pi
    assert wrap_angle(-math.pi) == math.pi


@given(poses, poses, poses)
def test_compose_is_associative(a, b, c):
    assert same_pose(compose(compose(a, b), c), compose(a, compose(b, c)))


@given(poses)
def test_inverse_gives_identity(a):
    assert same_pose(compose(a, inverse(a)), np.zeros(3))
    assert same_pose(compose(inverse(a), a), np.zeros(3))


@given(poses, st.tuples(coord, coord).map(np.array))
def test_apply_matches_matrix_and_inverse(a, p):
    q = apply(a, p)
    assert np.allclose(q, (xyt_to_matrix(a) @ np.r_[p, 1])[:2])
    assert np.allclose(apply(inverse(a), q), p, atol=1e-9)
    assert same_pose(matrix_to_xyt(xyt_to_matrix(a)), a)


def test_compose_broadcasts():
    a = np.array([[1.0, 2.0, 0.5], [0.0, 0.0, 0.0]])
    b = np.array([0.5, -1.0, 1.0])
    out = compose(a, b)
    assert out.shape == (2, 3)
    assert same_pose(out[1], b)


@given(poses, st.floats(-2, 2), st.floats(-2, 2), st.floats(-5, 5), st.floats(0, 3))
def test_integrate_twist_matches_closed_form_arc(pose, vx, vy, w, dt):
    out = integrate_twist(pose, (vx, vy, w), dt)
    # closed form: rotate about the instantaneous centre of rotation
    x, y, th = pose
    if abs(w) < 1e-9:
        ex = np.array([x + (math.cos(th) * vx - math.sin(th) * vy) * dt,
                       y + (math.sin(th) * vx + math.cos(th) * vy) * dt, th])
    else:
        vwx, vwy = math.cos(th) * vx - math.sin(th) * vy, math.sin(th) * vx + math.cos(th) * vy
        cx, cy = x - vwy / w, y + vwx / w  # centre of the arc
        a = w * dt
        rx, ry = x - cx, y - cy
        ex = np.array([cx + math.cos(a) * rx - math.sin(a) * ry, cy + math.sin(a) * rx + math.cos(a) * ry, th + a])
    assert same_pose(out, ex, tol=1e-7)


@given(poses, st.floats(-2, 2), st.floats(-2, 2), st.floats(-5, 5), st.floats(0.01, 1))
def test_integrate_twist_splits(pose, vx, vy, w, dt):
    whole = integrate_twist(pose, (vx, vy, w), dt)
    half = integrate_twist(integrate_twist(pose, (vx, vy, w), dt / 2), (vx, vy, w), dt / 2)
    assert same_pose(whole, half, tol=1e-9)


def test_integrate_full_circle_returns_home():
    out = integrate_twist((1.0, 2.0, 0.3), (0.5, 0.0, 2 * math.pi), 1.0)
    assert same_pose(out, np.array([1.0, 2.0, 0.3]), tol=1e-12)
