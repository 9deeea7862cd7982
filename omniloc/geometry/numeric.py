"""Order statistics for compiled kernels: the k-th smallest value and the median of a short array.

One home for the selection every package's kernels use (the vision's robust
plane scale, the localizer's median ceiling distance), so they share one rule:
the median of an even count is the mean of the two middle values, that of no
values NaN.
"""

from __future__ import annotations

import numpy as np

from .._jit import njit

__all__ = ["select", "median_inplace", "median"]


@njit
def select(e, n, kth):
    """The ``kth`` smallest of ``e[:n]`` (Hoare quickselect, middle pivot), partitioning ``e[:n]`` around it.

    Parameters
    ----------
    e : ndarray (>= n,) float
        Values; ``e[:n]`` is reordered in place.
    n : int
        How many values count.
    kth : int
        0-based rank, in [0, n).

    Returns
    -------
    float
        The value of rank ``kth``; afterwards ``e[:kth]`` holds no larger and
        ``e[kth + 1:n]`` no smaller values.
    """
    lo = 0
    hi = n - 1
    while lo < hi:
        pivot = e[(lo + hi) // 2]
        i = lo
        j = hi
        while i <= j:
            while e[i] < pivot:
                i += 1
            while e[j] > pivot:
                j -= 1
            if i <= j:
                e[i], e[j] = e[j], e[i]
                i += 1
                j -= 1
        if kth <= j:
            hi = j
        elif kth >= i:
            lo = i
        else:
            break
    return e[kth]


@njit
def median_inplace(e, n):
    """Median of ``e[:n]`` [units of e] by :func:`select`, reordering ``e[:n]``; NaN when n is 0."""
    if n == 0:
        return np.nan
    lo_k = (n - 1) // 2
    hi_k = n // 2
    lo_v = select(e, n, lo_k)
    if hi_k == lo_k:
        return lo_v
    # after selecting lo_k, the smallest of e[lo_k + 1:n] is the next order statistic
    m = e[lo_k + 1]
    for i in range(lo_k + 2, n):
        if e[i] < m:
            m = e[i]
    return 0.5 * (lo_v + m)


@njit
def median(a, n):
    """Median of ``a[:n]`` [units of a], leaving ``a`` as it is (:func:`median_inplace` on a copy)."""
    return median_inplace(a[:n].copy(), n)
