"""The one array type of each kernel input (private).

numba compiles a kernel apart for every combination of argument types it is
called with, and a read-only array is another type than a writable one. The
images and the depth-derived arrays the public functions hand to the kernels
are therefore always C-contiguous and read-only (as rendered frames and PNG
readers give them; a writable one is passed as a read-only view, no copy), the
depth image float32: one signature per kernel, compiled once.

The same holds inside the kernels, where each distinct signature is one more
compile of a callee or of one of numba's own functions:

- an integer that a kernel passes on to another starts as ``np.int64(0)``, not
  ``0``: numba types a call while it still sees the literal 0 and compiles the
  callee for ``Literal[int](0)`` as well as for ``int64``;
- arrays are made with ``np.empty(shape)`` (float64) or ``np.empty(shape, dtype)``
  and filled in loops, not with ``np.zeros``, ``np.ones``, ``np.full`` or
  ``np.arange`` (each a compile of its own per shape type and dtype);
- one array is copied into another element by element, never as ``a[:] = b``:
  numba compiles the slice assignment's shape check with its error message
  formatting, more than a whole small kernel;
- a kernel called from one place only is inlined there (``inline="always"``) where that
  compiles faster: each compiled kernel costs a fixed share and is optimised again inside
  every kernel that calls it, while an inlined one is copied and typed again at each call
  (with every helper inlined into it). One called from several places stays its own;
- a kernel that only other kernels call is built with ``njit(inner=True)``
  (:mod:`omniloc._jit`): no wrapper for calls from Python is compiled for it.
"""

from __future__ import annotations

import numpy as np


def read_only(a: np.ndarray) -> np.ndarray:
    """``a`` itself when it is read-only, else a read-only view of it (the data is not copied)."""
    if a.flags.writeable:
        a = a.view()
        a.flags.writeable = False
    return a


def depth_input(depth) -> np.ndarray:
    """A depth image (H, W) [m] as the kernels take it: float32, C order, read-only."""
    return read_only(np.ascontiguousarray(depth, dtype=np.float32))


#: How far ahead [rows] the passes over an image ask for it (see ``omniloc._jit.prefetch``).
PREFETCH_ROWS = 4
