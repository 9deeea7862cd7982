"""Numba kernels of the camera effects (private; see :mod:`omniloc.render.effects`)."""

from __future__ import annotations

import math

import numpy as np

from .._jit import njit
from ._kernels import _GOLDEN, _splitmix64

_TO_UNIT = 1.0 / 18446744073709551616.0  # 2**-64: a uint64 hash to [0, 1)


@njit
def holes(depth, discs, target):
    """Zero ``depth`` (H, W) inside discs (rows: centre v, centre u, radius [px]) until ``target`` pixels are lost."""
    H, W = depth.shape
    lost = 0
    for i in range(discs.shape[0]):
        if lost >= target:
            break
        cv = discs[i, 0]
        cu = discs[i, 1]
        r = discs[i, 2]
        for v in range(max(int(math.floor(cv - r)), 0), min(int(math.ceil(cv + r)) + 1, H)):
            for u in range(max(int(math.floor(cu - r)), 0), min(int(math.ceil(cu + r)) + 1, W)):
                if (v + 0.5 - cv) ** 2 + (u + 0.5 - cu) ** 2 <= r * r and depth[v, u] != 0.0:
                    depth[v, u] = 0.0
                    lost += 1


@njit(inner=True)
def _unit(key, index, stream):
    """A uniform number in [0, 1) from (key, pixel index, stream)."""
    h = _splitmix64(key + np.uint64(index) * _GOLDEN + np.uint64(stream))
    return np.float64(h) * _TO_UNIT


@njit
def flying(z, out, probability, edge_jump, key):
    """Flying pixels: ``out`` = ``z`` (H, W) with depth-edge pixels moved towards their neighbour (see effects)."""
    H, W = z.shape
    for v in range(H):
        for u in range(W):
            zc = z[v, u]
            if zc <= 0.0:
                continue
            best = 0.0
            for k in range(4):
                nv = v + (1 if k == 0 else (-1 if k == 1 else 0))
                nu = u + (1 if k == 2 else (-1 if k == 3 else 0))
                if 0 <= nv < H and 0 <= nu < W and z[nv, nu] > 0.0:
                    jump = z[nv, nu] - zc
                    if abs(jump) > abs(best):
                        best = jump
            if abs(best) > edge_jump * zc:
                i = v * W + u
                if _unit(key, i, 1) < probability:
                    out[v, u] = zc + np.float32(_unit(key, i, 2) * best)
