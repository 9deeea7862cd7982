"""The 3 x 3 symmetric inverse against numpy, and its one singularity test."""

import numpy as np
import pytest

from omniloc.geometry.linalg import inv_sym3


@pytest.mark.parametrize("seed", range(5))
def test_inverse_matches_numpy_at_any_scale(seed):
    rng = np.random.default_rng(seed)
    M = rng.normal(size=(3, 3))
    for unit in (1e-9, 1.0, 1e6):
        A = (M @ M.T + 0.1 * np.eye(3)) * unit
        out = np.empty((3, 3))
        det = inv_sym3(A, out)
        assert det == pytest.approx(np.linalg.det(A), rel=1e-9)
        np.testing.assert_allclose(out, np.linalg.inv(A), rtol=1e-8, atol=0)


def test_singular_matrices_give_zero_and_leave_the_output():
    out = np.full((3, 3), 7.0)
    v = np.array([1.0, 2.0, 3.0])
    assert inv_sym3(np.outer(v, v), out) == 0.0  # rank one
    assert inv_sym3(np.zeros((3, 3)), out) == 0.0
    assert inv_sym3(np.diag([1e8, 1.0, 1e-9]) @ np.diag([1.0, 1.0, 0.0]), out) == 0.0
    assert (out == 7.0).all()
