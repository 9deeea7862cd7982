"""The one array type of each kernel input (private).

numba compiles a kernel apart for every combination of argument types it is
called with, and a read-only array is another type than a writable one. The
images and the depth-derived arrays the public functions hand to the kernels
are therefore always C-contiguous and read-only (as rendered frames and PNG
readers give them; a writable one is passed as a read-only view, no copy), the
depth image float32: one signature per kernel, compiled once.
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
