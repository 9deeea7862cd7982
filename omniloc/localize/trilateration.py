"""Position from distances to known anchors: the paper's closed form, N-anchor least squares, DOP.

All positions are metres in a common 2-D frame (for omniloc: the floor plane of
the world frame). Distances are horizontal unless a function says otherwise;
docs/paper.md explains why 3-D ranges to anchors that all hang at one height give
the same answer in :func:`trilaterate` (the common vertical term cancels).
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import njit
from ..errors import InputError
from ..validate import check_number

__all__ = [
    "DegenerateGeometryError",
    "MIN_FLATNESS",
    "flatness",
    "trilaterate",
    "multilaterate",
    "multilaterate_with_covariance",
    "multilateration_covariance",
    "trilateration_covariance",
    "dop",
]

#: Smallest accepted flatness of an anchor set (see :func:`flatness`). Below it
#: the anchors are treated as collinear: a relative range error of 1e-10 would
#: already move the answer by about 1e-4 of the scene, so it means nothing.
MIN_FLATNESS = 1e-6


class DegenerateGeometryError(InputError):
    """The anchors are collinear (or so nearly that the position is meaningless)."""


# --------------------------------------------------------------------------- validation


def _anchors(anchors, name="anchors", dims=(2,)) -> np.ndarray:
    a = np.asarray(anchors, dtype=float)
    if a.ndim < 2 or a.shape[-1] not in dims:
        want = " or ".join(f"(N, {d})" for d in dims)
        raise InputError(f"{name}: expected an array of shape {want}, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InputError(f"{name}: every coordinate must be finite, got {a.tolist()}")
    return a


def _distances(distances, shape, name="distances") -> np.ndarray:
    d = np.asarray(distances, dtype=float)
    if d.shape != shape:
        raise InputError(f"{name}: expected shape {shape} (one per anchor), got shape {d.shape}")
    if not np.all(np.isfinite(d)):
        raise InputError(f"{name}: every distance must be finite, got {d.tolist()}")
    if np.any(d < 0):
        raise InputError(f"{name}: distances must be >= 0 [m], got {d.tolist()}")
    return d


def _weights(weights, n, name="weights") -> np.ndarray:
    if weights is None:
        return np.ones(n)
    w = np.asarray(weights, dtype=float)
    if w.shape != (n,):
        raise InputError(f"{name}: expected shape ({n},) (one per anchor), got shape {w.shape}")
    if not np.all(np.isfinite(w)) or np.any(w < 0):
        raise InputError(f"{name}: weights must be finite and >= 0, got {w.tolist()}")
    if np.count_nonzero(w) < 3:
        raise InputError(f"{name}: at least three anchors need a positive weight, got {w.tolist()}")
    return w


def _min_flatness(value) -> float:
    """``min_flatness`` as a float in (0, 1]; InputTypeError or InputError naming it otherwise."""
    if value is MIN_FLATNESS:  # the default: nothing to check
        return value
    v = check_number("min_flatness", value)
    if not 0.0 < v <= 1.0:
        raise InputError(
            f"min_flatness: must be in (0, 1] (a flatness, see flatness(); 0 would accept collinear anchors; "
            f"default {MIN_FLATNESS:g}), got {v!r}"
        )
    return v


def flatness(anchors, weights=None) -> float:
    """How far an anchor set is from collinear, in [0, 1] (dimensionless, scale-free).

    For three anchors it is ``2 * area / L**2``: the height of the triangle over
    its longest side ``L``, relative to ``L`` (an equilateral triangle gives
    0.87, collinear points 0). For N anchors it is the ratio of the smallest to
    the largest singular value of the (weighted) centred anchor coordinates.

    Parameters
    ----------
    anchors : array_like (N, 2)
        Anchor positions [m], N >= 3.
    weights : array_like (N,), optional
        Anchors with weight 0 are left out.
    """
    a = _anchors(anchors)
    if a.ndim != 2 or a.shape[0] < 3:
        raise InputError(f"anchors: need at least three anchors as (N, 2), got shape {a.shape}")
    w = _weights(weights, a.shape[0])
    return _flatness(a, w)


def _flatness(a: np.ndarray, w: np.ndarray) -> float:
    if a.shape[0] == 3 and np.all(w > 0):
        return float(triangle_flatness(a))
    sw = np.sqrt(w / w.sum())[:, None]
    c = (a * w[:, None]).sum(axis=0) / w.sum()
    s = np.linalg.svd((a - c) * sw, compute_uv=False)
    return float(s[-1] / s[0]) if s[0] > 0 else 0.0


_SAFE_SCALE = (1e-100, 1e100)  # coordinates [m] whose squares and products stay far inside float64


def _scale_each(a: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Per anchor set (anchors ``(..., N, 2)``, distances ``(..., N)``): True where its anchors or
    distances are too large (or its anchor spread too small) to square safely; shape ``(...)``."""
    lo, hi = _SAFE_SCALE
    big = np.maximum(np.abs(a).max(axis=(-2, -1), initial=0.0), np.abs(d).max(axis=-1, initial=0.0))
    spread = np.ptp(a, axis=-2).max(axis=-1, initial=0.0) if a.shape[-2] else np.zeros(a.shape[:-2])
    return (big > hi) | ((spread > 0) & (spread < lo))


def _out_of_scale(a: np.ndarray, d: np.ndarray) -> bool:
    """True when any anchor set is too large (or its anchor spread too small) to square safely."""
    return bool(_scale_each(a, d).any())


def _frame_of(a: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Centre (shape (..., 1, 2)) and scale [m] (shape (...)) of each anchor set that bring it to unit size."""
    c = (a / a.shape[-2]).sum(axis=-2, keepdims=True)  # the mean, without overflowing a sum of huge values
    k = np.maximum(np.abs(a - c).max(axis=(-2, -1)), np.abs(d).max(axis=-1, initial=0.0))
    return c, np.where(k > 0, k, 1.0)


def triangle_flatness(a: np.ndarray) -> np.ndarray:
    """2 * area / longest side**2 of triangles (..., 3, 2); 0 for a zero-size triangle."""
    e1 = a[..., 1, :] - a[..., 0, :]
    e2 = a[..., 2, :] - a[..., 1, :]
    e3 = a[..., 0, :] - a[..., 2, :]
    if _out_of_scale(a, a[..., 0]):  # scale-free: edges to unit size so their squares stay finite
        m = np.maximum(np.maximum(np.abs(e1).max(-1), np.abs(e2).max(-1)), np.abs(e3).max(-1))[..., None]
        m = np.where(m > 0, m, 1.0)
        e1, e2, e3 = e1 / m, e2 / m, e3 / m
    cross = np.abs(e1[..., 0] * e2[..., 1] - e1[..., 1] * e2[..., 0])
    longest = np.maximum(np.maximum((e1**2).sum(-1), (e2**2).sum(-1)), (e3**2).sum(-1))
    with np.errstate(invalid="ignore", divide="ignore"):
        f = cross / longest
    return np.where(longest > 0, f, 0.0)


# --------------------------------------------------------------------------- closed form


def trilaterate(anchors, distances, min_flatness: float = MIN_FLATNESS) -> np.ndarray:
    """Position from three distances: the paper's closed form (docs/paper.md, eqs. 6-13).

    Subtracting the circle equations pairwise gives two linear equations
    ``A x + B y = C`` and ``D x + E y = F`` solved by Cramer's rule. The anchors
    are first shifted to their centroid (and the answer shifted back), which is
    the same algebra but avoids cancellation when coordinates are large. A triple
    whose coordinates or distances are beyond 1e100 m, or whose anchors lie within
    1e-100 m, is solved at unit size (its own centre and scale) so that no square
    overflows or underflows; in a stack each triple is scaled alone, so its answer
    does not depend on the others.

    Parameters
    ----------
    anchors : array_like (..., 3, 2)
        Anchor positions (X_i, Y_i) [m]. Stacked input solves every triple at once.
    distances : array_like (..., 3)
        Distance from the unknown point to each anchor [m], >= 0. 3-D ranges to
        anchors that all lie at one height give the same horizontal answer.
    min_flatness : float
        Triangles with :func:`flatness` below this are degenerate: a number in (0, 1]
        (dimensionless; default 1e-6).

    Returns
    -------
    ndarray (..., 2)
        The position [m].

    Raises
    ------
    DegenerateGeometryError
        When a triple of anchors is collinear or nearly so (flatness < ``min_flatness``),
        or its distances are so large against its anchors' spread (beyond about 1e150
        times) that the position is not a finite number.
    ValueError
        For wrong shapes, non-finite values or negative distances, or ``min_flatness``
        outside (0, 1].
    TypeError
        For a ``min_flatness`` that is not a number (InputTypeError).

    Examples
    --------
    >>> trilaterate([[0, 0], [4, 0], [0, 3]], [5 ** 0.5, 13 ** 0.5, 2 ** 0.5])
    array([1., 2.])
    """
    a = _anchors(anchors)
    if a.shape[-2:] != (3, 2):
        raise InputError(f"anchors: expected shape (..., 3, 2), got shape {a.shape}")
    d = _distances(distances, a.shape[:-1])
    min_flatness = _min_flatness(min_flatness)
    each = _scale_each(a, d)
    if not each.any():
        return _closed_form(a, d, min_flatness, (a, d))
    # The solution moves and scales with its anchors: each triple whose squares would not be safe is
    # solved at unit size (its own centre and scale), the others as they are (bit for bit as alone).
    c, k = _frame_of(a, d)
    c = np.where(each[..., None, None], c, 0.0)
    k = np.where(each, k, 1.0)
    p = _closed_form((a - c) / k[..., None, None], d / k[..., None], min_flatness, (a, d))
    return p * k[..., None] + c[..., 0, :]


def _closed_form(a: np.ndarray, d: np.ndarray, min_flatness: float, given: tuple) -> np.ndarray:
    """:func:`trilaterate` on checked arrays whose squares are safe; ``given``: the anchors and
    distances as given (before any scaling), for the message of a degenerate triple."""
    f = triangle_flatness(a)
    bad = ~(f >= min_flatness)
    if np.any(bad):
        idx = np.argwhere(bad)
        where = "" if a.ndim == 2 else f" at index {tuple(int(i) for i in idx[0])} ({len(idx)} triple(s))"
        raise DegenerateGeometryError(
            f"anchors: collinear{where}, flatness {float(f[bad].min()):.3g} < {min_flatness:g}; "
            f"anchors {given[0][tuple(idx[0])].tolist()}"
        )
    c = a.mean(axis=-2)
    a0 = a - c[..., None, :]
    X1, X2, X3 = a0[..., 0, 0], a0[..., 1, 0], a0[..., 2, 0]
    Y1, Y2, Y3 = a0[..., 0, 1], a0[..., 1, 1], a0[..., 2, 1]
    d1, d2, d3 = d[..., 0] ** 2, d[..., 1] ** 2, d[..., 2] ** 2
    A = 2 * (X2 - X1)
    B = 2 * (Y2 - Y1)
    C = d1 - d2 - X1**2 + X2**2 - Y1**2 + Y2**2
    D = 2 * (X3 - X2)
    E = 2 * (Y3 - Y2)
    F = d2 - d3 - X2**2 + X3**2 - Y2**2 + Y3**2
    den = A * E - D * B
    x = (C * E - F * B) / den  # eq. 10
    y = (C * D - F * A) / (B * D - A * E)  # eq. 13
    p = np.stack([x, y], axis=-1) + c
    if not np.isfinite(p).all():  # distances beyond 1e150 anchor spreads: the point is at infinity
        i = tuple(int(j) for j in np.argwhere(~np.isfinite(p).all(axis=-1))[0])
        raise DegenerateGeometryError(
            f"anchors: no finite position{f' at index {i}' if i else ''}: the distances are too large "
            f"for the anchors' spread; anchors {given[0][i].tolist()}, distances {given[1][i].tolist()}"
        )
    return p


# --------------------------------------------------------------------------- least squares


def _check_set(anchors, distances, weights, min_flatness):
    a = _anchors(anchors)
    if a.ndim != 2 or a.shape[0] < 3:
        raise InputError(f"anchors: need at least three anchors as (N, 2), got shape {a.shape}")
    d = _distances(distances, (a.shape[0],))
    w = _weights(weights, a.shape[0])
    min_flatness = _min_flatness(min_flatness)
    f = _flatness(a, w)
    if not f >= min_flatness:
        raise DegenerateGeometryError(
            f"anchors: collinear, flatness {f:.3g} < {min_flatness:g}; anchors {a.tolist()}"
        )
    return a, d, w


def _scatter_flatness(a: np.ndarray, w: np.ndarray) -> float:
    """sqrt(lambda_min / lambda_max) of the weighted 2 x 2 scatter (= singular value ratio), closed form."""
    sw = w.sum()
    c = (w @ a) / sw
    d = a - c
    d = d / max(float(np.abs(d).max()), 1e-300)  # the ratio is scale-free; unit size keeps squares finite
    sxx = float(w @ (d[:, 0] ** 2))
    syy = float(w @ (d[:, 1] ** 2))
    sxy = float(w @ (d[:, 0] * d[:, 1]))
    tr = sxx + syy
    disc = math.sqrt(max((sxx - syy) ** 2 / 4 + sxy * sxy, 0.0))
    lmax = tr / 2 + disc
    lmin = max(tr / 2 - disc, 0.0)
    return math.sqrt(lmin / lmax) if lmax > 0 else 0.0


def multilaterate_unchecked(a, d, w, s, min_flatness=MIN_FLATNESS):
    """multilaterate_with_covariance for arrays already validated (N >= 3, finite, w > 0)."""
    f = triangle_flatness(a) if len(a) == 3 else _scatter_flatness(a, w)
    if not f >= min_flatness:
        raise DegenerateGeometryError(f"anchors: collinear, flatness {float(f):.3g} < {min_flatness:g}")
    c = (w @ a) / w.sum()
    a0 = np.ascontiguousarray(a - c)
    scale = max(float(np.abs(a0).max()), float(d.max()), 1e-300)
    p = _linear_start(a0, d, w)
    _lm_kernel(a0, d, w, p, scale, 50)
    p = p + c
    out = np.empty((2, 2))
    if not _sandwich_kernel(np.ascontiguousarray(a), p, s, w, out):
        out[:] = np.inf
    return p, out


def _linear_start(a0: np.ndarray, d: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Weighted linear least squares on the circle equations minus their weighted mean.

    With ``a0`` centred on the weighted centroid, ``|p|^2 - 2 a_i.p + |a_i|^2 = d_i^2``
    minus its weighted mean is ``-2 a_i.p = d_i^2 - |a_i|^2 - mean(d^2 - |a|^2)``: exact
    for exact distances.
    """
    rhs = d**2 - (a0**2).sum(axis=1)
    rhs = rhs - (w * rhs).sum() / w.sum()
    M = -2 * a0
    MtW = M.T * w
    return np.linalg.solve(MtW @ M, MtW @ rhs)


@njit(inline="always")  # typed into each caller: no compile of its own
def _range_gradient(px, py, ax, ay):
    """Range |p - a| [m] and its gradient with respect to p (a unit vector; zero at p = a)."""
    dx = px - ax
    dy = py - ay
    rho = math.sqrt(dx * dx + dy * dy)
    if rho > 0:
        return rho, dx / rho, dy / rho
    return rho, 0.0, 0.0


@njit
def _lm_kernel(a0, d, w, p, scale, max_iter):
    """Levenberg-Marquardt on r_i = |p - a_i| - d_i, in place in ``p``; returns the iterations.

    Plain Gauss-Newton steps while they lower the cost; Marquardt damping
    (``H + lam diag(H)``) only when a step would raise it.
    """
    n = a0.shape[0]
    lam = 0.0
    tol = 1e-13 * scale

    def cost_at(px, py):
        c = 0.0
        for i in range(n):
            r = math.sqrt((px - a0[i, 0]) ** 2 + (py - a0[i, 1]) ** 2) - d[i]
            c += w[i] * r * r
        return c

    cost = cost_at(p[0], p[1])
    it = 0
    for it in range(1, max_iter + 1):
        h00 = h01 = h11 = g0 = g1 = 0.0
        for i in range(n):
            rho, jx, jy = _range_gradient(p[0], p[1], a0[i, 0], a0[i, 1])
            r = rho - d[i]
            h00 += w[i] * jx * jx
            h01 += w[i] * jx * jy
            h11 += w[i] * jy * jy
            g0 += w[i] * jx * r
            g1 += w[i] * jy * r
        accepted = False
        while True:
            a = h00 * (1.0 + lam)
            c = h11 * (1.0 + lam)
            det = a * c - h01 * h01
            if not abs(det) > 0:
                return it
            s0 = -(c * g0 - h01 * g1) / det
            s1 = -(a * g1 - h01 * g0) / det
            step = math.sqrt(s0 * s0 + s1 * s1)
            new = cost_at(p[0] + s0, p[1] + s1)
            if new <= cost or step <= tol:
                accepted = True
                break
            lam = max(1e-6, lam * 10.0)
            if lam > 1e12:
                break
        if not accepted:
            return it
        lam *= 0.1
        p[0] += s0
        p[1] += s1
        cost = new
        if step <= tol:
            break
    return it


@njit
def _sandwich_kernel(a, p, s, w, out):
    """(J'WJ)^-1 J'W S W J (J'WJ)^-1 for 2-D ranges into ``out``; False when singular."""
    n = a.shape[0]
    h00 = h01 = h11 = m00 = m01 = m11 = 0.0
    for i in range(n):
        _, jx, jy = _range_gradient(p[0], p[1], a[i, 0], a[i, 1])
        h00 += w[i] * jx * jx
        h01 += w[i] * jx * jy
        h11 += w[i] * jy * jy
        v = w[i] * w[i] * s[i] * s[i]
        m00 += v * jx * jx
        m01 += v * jx * jy
        m11 += v * jy * jy
    det = h00 * h11 - h01 * h01
    if not abs(det) > 1e-14 * (h00 * h11 + h01 * h01 + 1e-300):
        return False
    i00 = h11 / det
    i01 = -h01 / det
    i11 = h00 / det
    # Hi M Hi
    t00 = i00 * m00 + i01 * m01
    t01 = i00 * m01 + i01 * m11
    t10 = i01 * m00 + i11 * m01
    t11 = i01 * m01 + i11 * m11
    out[0, 0] = t00 * i00 + t01 * i01
    out[0, 1] = t00 * i01 + t01 * i11
    out[1, 0] = t10 * i00 + t11 * i01
    out[1, 1] = t10 * i01 + t11 * i11
    return True


def multilaterate(anchors, distances, weights=None, min_flatness: float = MIN_FLATNESS) -> np.ndarray:
    """Least-squares position from N >= 3 distances.

    Minimises ``sum_i w_i * (|p - a_i| - d_i)**2``: a weighted linear
    least-squares start (exact for exact distances), then Levenberg-Marquardt
    (Gauss-Newton with damping only when a step would increase the cost) to
    convergence (steps below 1e-13 of the scene size).

    Parameters
    ----------
    anchors : array_like (N, 2)
        Anchor positions [m], N >= 3, not collinear.
    distances : array_like (N,)
        Measured distances [m], >= 0.
    weights : array_like (N,), optional
        Non-negative weights w_i [1/m^2], e.g. ``1 / sigma_i**2``; at least three positive.
        Default: all 1.
    min_flatness : float
        Anchor sets with :func:`flatness` below this are degenerate: a number in (0, 1]
        (dimensionless; default 1e-6).

    Returns
    -------
    ndarray (2,)
        The position [m].

    Raises
    ------
    DegenerateGeometryError
        Collinear anchors, or distances so large against the anchors' spread (beyond
        about 1e150 times) that the position is not a finite number.
    ValueError
        Wrong shapes, fewer than three anchors, non-finite values, negative distances or weights,
        ``min_flatness`` outside (0, 1].
    TypeError
        For a ``min_flatness`` that is not a number (InputTypeError).

    See Also
    --------
    multilaterate_with_covariance : the same, with the 2 x 2 covariance.
    """
    a, d, w = _check_set(anchors, distances, weights, min_flatness)
    if _out_of_scale(a, d):  # as trilaterate: solved once, in coordinates where squares are safe
        c, k = _frame_of(a, d)
        return _multilaterate_solve((a - c) / k, d / k, w, (a, d)) * k + c[0]
    return _multilaterate_solve(a, d, w, (a, d))


def _multilaterate_solve(a, d, w, given) -> np.ndarray:
    """:func:`multilaterate` on checked arrays whose squares are safe; ``given``: the anchors and
    distances as given, for the message when there is no finite position."""
    c = (a * w[:, None]).sum(axis=0) / w.sum()
    a0 = a - c
    scale = max(float(np.abs(a0).max()), float(d.max()), 1e-300)
    try:
        p = _linear_start(a0, d, w)
    except np.linalg.LinAlgError:
        p = np.full(2, np.nan)
    if np.isfinite(p).all():
        _lm_kernel(np.ascontiguousarray(a0), d, w, p, scale, 50)
    if not np.isfinite(p).all():  # distances beyond 1e150 anchor spreads: the point is at infinity
        raise DegenerateGeometryError(f"anchors: no finite position: the distances are too large for the anchors' "
                                      f"spread; anchors {given[0].tolist()}, distances {given[1].tolist()}")
    return p + c


def multilateration_covariance(anchors, position, range_std, weights=None) -> np.ndarray:
    """First-order 2 x 2 covariance [m^2] of the least-squares position for given range noise.

    With ``J`` the Jacobian of the distances at ``position`` (rows: unit vectors
    from each anchor), ``W = diag(weights)`` and ``S = diag(range_std**2)``, the
    covariance is the sandwich ``(J'WJ)^-1 J'W S W J (J'WJ)^-1``; it reduces to
    ``(J' S^-1 J)^-1`` when the weights are ``1 / range_std**2``.

    Parameters
    ----------
    anchors : array_like (N, 2)
        Anchor positions [m].
    position : array_like (2,)
        Where to evaluate it (the estimate) [m].
    range_std : float or array_like (N,)
        Standard deviation of each distance [m], >= 0.
    weights : array_like (N,), optional
        The weights the estimate was computed with (default all 1).

    Returns
    -------
    ndarray (2, 2)
        Covariance [m^2]; ``inf`` entries when the geometry gives no fix.
    """
    a = _anchors(anchors)
    if a.ndim != 2 or a.shape[0] < 3:
        raise InputError(f"anchors: need at least three anchors as (N, 2), got shape {a.shape}")
    n = a.shape[0]
    p = np.asarray(position, dtype=float)
    if p.shape != (2,) or not np.all(np.isfinite(p)):
        raise InputError(f"position: expected 2 finite numbers [m], got {p.tolist()}")
    s = np.broadcast_to(np.asarray(range_std, dtype=float), (n,)) if np.ndim(range_std) == 0 else np.asarray(range_std, dtype=float)
    if s.shape != (n,) or not np.all(np.isfinite(s)) or np.any(s < 0):
        raise InputError(f"range_std: expected a number or {n} numbers >= 0 [m], got {np.asarray(range_std).tolist()}")
    w = _weights(weights, n)
    out = np.empty((2, 2))
    if not _sandwich_kernel(np.ascontiguousarray(a), p, np.ascontiguousarray(s, dtype=float), w, out):
        return np.full((2, 2), np.inf)
    return out


def multilaterate_with_covariance(anchors, distances, range_std, weights=None, min_flatness: float = MIN_FLATNESS):
    """:func:`multilaterate` and the first-order covariance of its answer.

    Parameters
    ----------
    anchors, distances, weights, min_flatness
        As for :func:`multilaterate`.
    range_std : float or array_like (N,)
        Standard deviation of each distance [m].

    Returns
    -------
    position : ndarray (2,)
        [m]
    covariance : ndarray (2, 2)
        [m^2], from :func:`multilateration_covariance` at ``position``.
    """
    p = multilaterate(anchors, distances, weights, min_flatness)
    return p, multilateration_covariance(anchors, p, range_std, weights)


# --------------------------------------------------------------------------- DOP


def dop(anchors, position):
    """Dilution of precision of range measurements to ``anchors`` at ``position`` (dimensionless).

    ``sqrt(trace((J'J)^-1))`` where the rows of ``J`` are the derivatives of each
    range with respect to the horizontal position: with 2-D anchors the unit
    vectors from each anchor (horizontal ranges); with 3-D anchors the
    horizontal part of the 3-D unit vector (3-D ranges, height known), so an
    anchor straight overhead contributes nothing. Position error RMS is about
    ``dop * range_std``.

    Parameters
    ----------
    anchors : array_like (..., N, 2) or (..., N, 3)
        Anchor positions [m], N >= 3; leading dimensions broadcast with ``position``.
    position : array_like (..., 2) or (..., 3)
        Where to evaluate [m], same last dimension as ``anchors``.

    Returns
    -------
    float or ndarray (...)
        The DOP; ``inf`` where the geometry is singular (collinear with the position).
    """
    a = _anchors(anchors, dims=(2, 3))
    p = np.asarray(position, dtype=float)
    if p.ndim < 1 or p.shape[-1] != a.shape[-1]:
        raise InputError(
            f"position: expected (..., {a.shape[-1]}) to match anchors of shape {a.shape}, got shape {p.shape}"
        )
    if not np.all(np.isfinite(p)):
        raise InputError(f"position: must be finite, got {p.tolist()}")
    if a.shape[-2] < 3:
        raise InputError(f"anchors: need at least three anchors, got shape {a.shape}")
    diff = p[..., None, :] - a
    rho = np.sqrt((diff**2).sum(axis=-1, keepdims=True))
    with np.errstate(invalid="ignore", divide="ignore"):
        u = np.where(rho > 0, diff / rho, 0.0)[..., :2]
    g00 = (u[..., 0] ** 2).sum(-1)
    g11 = (u[..., 1] ** 2).sum(-1)
    g01 = (u[..., 0] * u[..., 1]).sum(-1)
    det = g00 * g11 - g01**2
    with np.errstate(invalid="ignore", divide="ignore"):
        out = np.where(det > 1e-12 * (g00 + g11) ** 2, np.sqrt((g00 + g11) / det), np.inf)
    return float(out) if out.ndim == 0 else out


def trilateration_covariance(anchors, distances, range_std) -> np.ndarray:
    """First-order 2 x 2 covariance [m^2] of :func:`trilaterate`'s answer for given distance noise.

    The closed form solves ``M p = b(d)`` with ``b`` quadratic in the distances,
    so ``dp/dd = M^-1 db/dd`` and the covariance is ``G diag(range_std**2) G'``.

    Parameters
    ----------
    anchors : array_like (3, 2)
        Anchor positions [m].
    distances : array_like (3,)
        The distances used [m] (3-D ranges give the same result, see :func:`trilaterate`).
    range_std : float or array_like (3,)
        Standard deviation of each distance [m].
    """
    a = _anchors(anchors)
    if a.shape != (3, 2):
        raise InputError(f"anchors: expected shape (3, 2), got shape {a.shape}")
    d = _distances(distances, (3,))
    s = np.broadcast_to(np.asarray(range_std, dtype=float), (3,))
    if not np.all(np.isfinite(s)) or np.any(s < 0):
        raise InputError(f"range_std: expected numbers >= 0 [m], got {np.asarray(range_std).tolist()}")
    M = 2 * np.array([a[1] - a[0], a[2] - a[1]])
    db = 2 * np.array([[d[0], -d[1], 0.0], [0.0, d[1], -d[2]]])
    try:
        G = np.linalg.solve(M, db)
    except np.linalg.LinAlgError:
        return np.full((2, 2), np.inf)
    return (G * s**2) @ G.T
