"""Small dense linear algebra for compiled kernels: the 3 x 3 symmetric inverse with one singularity test.

The localizer's Gauss-Newton normal matrix and the EKF's innovation covariance
are symmetric 3 x 3, and so are the normal matrices of the vision's plane fits
(inverse depth over a ceiling, chroma over a ring); all are inverted or solved
here, by cofactors (:func:`sym3_cofactors`), so they share one rule for
"singular": the determinant is at most 1e-14 of the sum of the magnitudes of
its cofactor terms (a relative test: it does not depend on the units of the
matrix).
"""

from __future__ import annotations

import numpy as np

from .._jit import njit

__all__ = ["inv_sym3", "sym3_cofactors", "SINGULAR_RTOL"]

#: A 3 x 3 matrix is singular when |det| <= SINGULAR_RTOL times the size of the determinant's terms.
SINGULAR_RTOL = 1e-14


@njit(inline="always")
def sym3_cofactors(a, b, c, d, e, f):
    """Determinant and cofactors of the symmetric 3 x 3 matrix [[a, b, c], [b, d, e], [c, e, f]].

    Returns (det, c00, c01, c02, c11, c12, c22): its inverse is ``c_ij / det``
    (``c_ji = c_ij``). ``det`` is 0.0 when the matrix is singular by the relative
    test of this module. Compiled and inlined into the kernels that call it, so
    a solve from sums held in scalars needs no arrays.
    """
    c00 = d * f - e * e
    c01 = c * e - b * f
    c02 = b * e - c * d
    det = a * c00 + b * c01 + c * c02
    scale = abs(a * d * f) + abs(b * b * f) + abs(c * c * d) + abs(a * e * e) + 1e-300
    if not abs(det) > SINGULAR_RTOL * scale:
        det = 0.0
    return det, c00, c01, c02, a * f - c * c, b * c - a * e, a * d - b * b


@njit
def inv_sym3(A: np.ndarray, out: np.ndarray) -> float:
    """Inverse of the symmetric 3 x 3 matrix ``A`` (upper triangle read) into ``out``; returns the determinant.

    Returns 0.0 (and leaves ``out`` untouched) when ``A`` is singular by the
    relative test of this module. Compiled: call it from kernels or Python with
    float64 arrays.
    """
    det, c00, c01, c02, c11, c12, c22 = sym3_cofactors(A[0, 0], A[0, 1], A[0, 2], A[1, 1], A[1, 2], A[2, 2])
    if det == 0.0:
        return 0.0
    out[0, 0] = c00 / det
    out[0, 1] = out[1, 0] = c01 / det
    out[0, 2] = out[2, 0] = c02 / det
    out[1, 1] = c11 / det
    out[1, 2] = out[2, 1] = c12 / det
    out[2, 2] = c22 / det
    return det
