"""Whether what the camera sees identifies where it is: unique views for localization without a prior.

A *view* is the set of beacons completely in the image at a pose. It is
*unique* when no other place in the map shows the same codes at the same
relative positions, i.e. no pose farther than 5 cm or 2 degrees from the true
one puts beacons of the same codes within the localizer's threshold of every
beacon seen (:func:`omniloc.localize.association.count_rivals`). Worlds whose
codes repeat can still have unique views: a code repeats, its neighbourhood
does not.

The *margin* is the smallest number k of beacons such that every k beacons
seen together anywhere on the pose grid identify the pose: with margin k, a
frame in which any k of the visible beacons are detected gives a fix without
a prior.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from numba import prange

from .._jit import njit
from ..errors import InputError
from ..geometry.camera import Camera
from ._grid_kernels import radius_into
from .coverage import _EDGE_SAMPLES, _disk_in_view, _view_at, beacon_grid, pose_axes
from .model import World

__all__ = ["Uniqueness", "view_uniqueness", "make_views_unique"]


@dataclass(frozen=True)
class Uniqueness:
    """Result of :func:`view_uniqueness`.

    Attributes
    ----------
    poses : int
        Poses of the grid.
    views : int
        Distinct views (sets of two or more beacons in full view) on the grid.
    ambiguous_views : int
        Views that another place of the map also shows.
    ambiguous_poses : int
        Grid poses whose view is ambiguous.
    margin : int or None
        Smallest k in 2 .. ``max_k`` such that every k beacons seen together are
        unique; None when no such k (see ``ambiguous_views`` for whole views).
    examples : tuple of tuple
        Up to five ambiguous poses (x, y, theta) [m, m, rad].
    """

    poses: int
    views: int
    ambiguous_views: int
    ambiguous_poses: int
    margin: int | None
    examples: tuple = ()

    @property
    def unique(self) -> bool:
        """True when every view on the grid identifies its pose."""
        return self.ambiguous_views == 0

    def summary(self) -> dict:
        """JSON-ready summary."""
        return {
            "views": self.views,
            "unique": self.unique,
            "ambiguous_views": self.ambiguous_views,
            "ambiguous_poses": self.ambiguous_poses,
            "margin_beacons": self.margin,
        }


@njit(parallel=True)
def _view_rows_kernel(positions, thetas, grid, outer, view, edge_cos, edge_sin, rows, counts):
    """At position q and heading ``thetas[k]``: the beacons in full view, ascending, in
    ``rows[q * K + k, :counts]`` (-1 after them; only the first ``rows.shape[1]`` are written) and
    their number in ``counts[q * K + k]``."""
    r_max = outer.max() if outer.shape[0] else 0.0
    n_head = thetas.shape[0]
    width = rows.shape[1]
    for q in prange(positions.shape[0]):
        x, y = positions[q, 0], positions[q, 1]
        buf = np.empty(grid.points.shape[0], dtype=np.int64)
        m = radius_into(grid, x, y, view.reach + r_max, buf)
        buf[:m].sort()
        for k in range(n_head):
            c, s = math.cos(thetas[k]), math.sin(thetas[k])
            r = q * n_head + k
            n = 0
            for i in range(m):
                b = buf[i]
                if _disk_in_view(view, edge_cos, edge_sin, grid.points[b, 0], grid.points[b, 1], outer[b], x, y, c, s):
                    if n < width:
                        rows[r, n] = b
                    n += 1
            for i in range(n, width):
                rows[r, i] = -1
            counts[r] = n


@njit(inner=True)
def _next_subset(idx, L, k):
    """Step ``idx`` (k ascending indices below L) to the next k-subset in lexicographic order;
    False when ``idx`` was the last one."""
    i = k - 1
    while i >= 0 and idx[i] == L - k + i:
        i -= 1
    if i < 0:
        return False
    idx[i] += 1
    for j in range(i + 1, k):
        idx[j] = idx[j - 1] + 1
    return True


@njit
def _subsets_kernel(rows, lens, k, n_beacons, out):
    """Every k-subset of every row (``rows[v, :lens[v]]``, ascending) encoded as one integer
    (base ``n_beacons``) in ``out``; returns how many were written."""
    n = 0
    idx = np.empty(k, dtype=np.int64)
    for v in range(rows.shape[0]):
        L = lens[v]
        if L < k:
            continue
        for i in range(k):
            idx[i] = i
        while True:
            code = 0
            for i in range(k):
                code = code * n_beacons + rows[v, idx[i]]
            out[n] = code
            n += 1
            if not _next_subset(idx, L, k):
                break
    return n


@njit
def _all_subsets_flagged(rows, lens, k, n_beacons, keys, flagged, out):
    """``out[v]``: row v has k or more members and every k-subset of it is flagged (``keys`` sorted,
    ``flagged`` aligned with them)."""
    idx = np.empty(k, dtype=np.int64)
    for v in range(rows.shape[0]):
        L = lens[v]
        out[v] = L >= k
        if L < k:
            continue
        for i in range(k):
            idx[i] = i
        while out[v]:
            code = 0
            for i in range(k):
                code = code * n_beacons + rows[v, idx[i]]
            at = np.searchsorted(keys, code)
            if at >= keys.shape[0] or keys[at] != code or not flagged[at]:
                out[v] = False
                break
            if not _next_subset(idx, L, k):
                break


@dataclass(frozen=True, eq=False)
class _ViewSet:
    """The distinct views of a pose grid: ``rows[v, :lens[v]]`` the beacons (ascending) of view v,
    seen at ``n_poses[v]`` grid poses, the first of them ``first[v]`` (flat index into the grid)."""

    axes: tuple  # (xs, ys, thetas) of the grid [m, m, rad]
    rows: np.ndarray  # (V, W) int64, -1 after the members
    lens: np.ndarray  # (V,) int64
    n_poses: np.ndarray  # (V,) int64
    first: np.ndarray  # (V,) int64

    @property
    def poses(self) -> int:
        return len(self.axes[0]) * len(self.axes[1]) * len(self.axes[2])

    def pose(self, flat: int) -> tuple:
        """(x, y, theta) [m, m, rad] of a flat grid index."""
        xs, ys, th = self.axes
        ix, rest = divmod(int(flat), len(ys) * len(th))
        iy, k = divmod(rest, len(th))
        return float(xs[ix]), float(ys[iy]), float(th[k])

    def members(self, v: int) -> tuple:
        return tuple(int(b) for b in self.rows[v, : self.lens[v]])


#: Poses listed per call of the view kernel (8 bytes per pose and beacon in view at once).
_POSES_PER_CHUNK = 100_000


def _views(world: World, step: float, headings: int, margin: float) -> _ViewSet:
    """Distinct views (two or more beacons in full view) of the pose grid, streamed by position chunks."""
    xs, ys, thetas = pose_axes(world, step, headings, margin)
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    positions = np.column_stack([X.ravel(), Y.ravel()])
    K = len(thetas)
    width = 16
    found = []  # (rows, run lengths, first flat pose) of each chunk: consecutive equal views are one run
    if world.beacons:
        camera = Camera.from_params(world.camera)
        grid, outer = beacon_grid(world)
        view = _view_at(float(world.room.height), camera, 1.0)
        phi = np.linspace(0, 2 * np.pi, _EDGE_SAMPLES, endpoint=False)
        edge_cos, edge_sin = np.cos(phi), np.sin(phi)
        per_call = max(1, _POSES_PER_CHUNK // K)
        for a in range(0, len(positions), per_call):
            chunk = np.ascontiguousarray(positions[a : a + per_call])
            counts = np.empty(len(chunk) * K, dtype=np.int64)
            while True:
                rows = np.empty((len(chunk) * K, width), dtype=np.int64)
                _view_rows_kernel(chunk, thetas, grid, outer, view, edge_cos, edge_sin, rows, counts)
                if counts.max() <= width:
                    break
                width = int(counts.max())
                found = [(np.pad(r, ((0, 0), (0, width - r.shape[1])), constant_values=-1), n, f) for r, n, f in found]
            new = np.ones(len(rows), dtype=bool)
            new[1:] = (rows[1:] != rows[:-1]).any(axis=1)
            new[::K] = True  # a run never crosses positions
            start = np.flatnonzero(new)
            run = np.diff(np.append(start, len(rows)))
            keep = start[counts[start] >= 2]
            if len(keep):  # the chunk's distinct views: memory follows the views, not the poses
                uniq, index, inverse = _unique_rows(rows[keep])
                poses_of = np.bincount(inverse, weights=run[counts[start] >= 2], minlength=len(uniq))
                found.append((uniq, poses_of.astype(np.int64), a * K + keep[index]))
    if not found or not sum(len(f[0]) for f in found):
        empty = np.zeros(0, dtype=np.int64)
        return _ViewSet((xs, ys, thetas), np.zeros((0, width), dtype=np.int64), empty, empty, empty)
    rows = np.concatenate([f[0] for f in found])
    run = np.concatenate([f[1] for f in found])
    first = np.concatenate([f[2] for f in found])
    uniq, index, inverse = _unique_rows(rows)  # the first of equal rows comes from the earliest chunk
    n_poses = np.bincount(inverse, weights=run, minlength=len(uniq)).astype(np.int64)
    return _ViewSet((xs, ys, thetas), uniq, (uniq >= 0).sum(axis=1), n_poses, first[index])


def _unique_rows(rows: np.ndarray):
    """Distinct rows, the first index of each and the distinct row of every row (as
    ``np.unique(rows, axis=0, return_index=True, return_inverse=True)``, in the order of a 64-bit hash
    of the rows: an integer sort instead of a sort of rows), checked exactly; a hash collision falls back."""
    mult = np.random.default_rng(0).integers(1, 2 ** 63, rows.shape[1], dtype=np.uint64) | np.uint64(1)
    with np.errstate(over="ignore"):
        h = (rows.astype(np.uint64) * mult).sum(axis=1, dtype=np.uint64)
    _, index, inverse = np.unique(h, return_index=True, return_inverse=True)
    inverse = inverse.reshape(-1)
    if not (rows[index][inverse] == rows).all():  # two different rows with one hash
        uniq, index, inverse = np.unique(rows, axis=0, return_index=True, return_inverse=True)
        return uniq, index, inverse.reshape(-1)
    return rows[index], index, inverse


def _rival_flags(world: World, members: np.ndarray, thr: float) -> np.ndarray:
    """(S,) True where the k beacons of a row of ``members`` (S, k) are also shown by another place."""
    from ..localize.association import count_rivals

    if not len(members):
        return np.zeros(0, dtype=bool)
    xy = np.array([[b.x, b.y] for b in world.beacons])
    return count_rivals(members, world.codes, xy, thr) > 0


#: Most k-subsets listed at once before deduplication (8 bytes each): bounds the memory of the check.
_SUBSETS_PER_CHUNK = 4_000_000


def _subsets(vs: _ViewSet, k: int, n_beacons: int) -> np.ndarray:
    """Sorted distinct k-subsets of the views, each encoded as one integer (base ``n_beacons``),
    listed by chunks of views and deduplicated as they come."""
    per_view = np.array([math.comb(int(L), k) for L in vs.lens], dtype=np.int64)
    ends = np.cumsum(per_view)
    found, held, a, done = [np.zeros(0, dtype=np.int64)], 0, 0, 0
    while a < len(per_view):
        b = max(a + 1, int(np.searchsorted(ends, done + _SUBSETS_PER_CHUNK, side="right")))
        out = np.empty(int(ends[b - 1] - done), dtype=np.int64)
        n = _subsets_kernel(vs.rows[a:b], vs.lens[a:b], k, n_beacons, out)
        found.append(np.unique(out[:n]))
        held += len(found[-1])
        if held > 4 * _SUBSETS_PER_CHUNK:  # chunks share subsets: merge once they hold several chunks' worth
            found = [np.unique(np.concatenate(found))]
            held = len(found[0])
        a, done = b, int(ends[b - 1])
    return np.unique(np.concatenate(found))


def _decode(keys: np.ndarray, k: int, n_beacons: int) -> np.ndarray:
    """(S, k) beacon indices of encoded subsets."""
    out = np.empty((len(keys), k), dtype=np.int64)
    rest = keys.copy()
    for i in range(k - 1, -1, -1):
        out[:, i] = rest % n_beacons
        rest //= n_beacons
    return out


def _subset_flags(world: World, vs: _ViewSet, k: int, thr: float):
    """The distinct k-subsets of the views (encoded, sorted) and which of them another place also shows."""
    B = len(world.beacons)
    keys = _subsets(vs, k, B)
    return keys, _rival_flags(world, _decode(keys, k, B), thr)


def _bad_views(world: World, vs: _ViewSet, k: int, keys: np.ndarray, bad_keys: np.ndarray, thr: float) -> np.ndarray:
    """Indices of the ambiguous views. A place that shows a whole view shows each of its k-subsets
    too, so only the views shorter than k and those whose k-subsets are all ambiguous are checked whole."""
    maybe = np.empty(len(vs.lens), dtype=np.bool_)
    if len(vs.lens):
        _all_subsets_flagged(vs.rows, vs.lens, k, len(world.beacons), keys, bad_keys, maybe)
    maybe |= vs.lens < k
    cand = np.flatnonzero(maybe)
    bad = [np.zeros(0, dtype=np.int64)]
    for L in np.unique(vs.lens[cand]):
        rows = cand[vs.lens[cand] == L]
        bad.append(rows[_rival_flags(world, np.ascontiguousarray(vs.rows[rows, :L]), thr)])
    return np.sort(np.concatenate(bad))


def _check_max_k(world: World, max_k) -> None:
    if isinstance(max_k, bool) or not isinstance(max_k, (int, np.integer)) or max_k < 2:
        raise InputError(f"max_k: expected an integer >= 2, got {max_k!r}")
    if max(len(world.beacons), 2) ** int(max_k) >= 2 ** 62:
        raise InputError(f"max_k: {max_k} beacons per subset is too many to index for {len(world.beacons)} beacons; "
                         f"use at most {int(62 * math.log(2) / math.log(max(len(world.beacons), 2)))}")


def _uniqueness(world: World, vs: _ViewSet, max_k: int, thr: float) -> Uniqueness:
    """:func:`view_uniqueness` on a view set."""
    found = None
    for k in range(2, max_k + 1):
        keys, bad_keys = _subset_flags(world, vs, k, thr)
        if len(keys) and not bad_keys.any():
            found = k
            break
    bad = _bad_views(world, vs, k, keys, bad_keys, thr)
    firsts = np.sort(vs.first[bad])
    examples = tuple(vs.pose(p) for p in firsts[:: max(1, len(firsts) // 5)][:5])
    return Uniqueness(vs.poses, len(vs.lens), len(bad), int(vs.n_poses[bad].sum()), found, examples)


def view_uniqueness(world: World, step: float = 0.5, headings: int = 8, margin: float = 0.25, max_k: int = 3,
                    thr: float = 0.01) -> Uniqueness:
    """Check over a grid of poses that every view identifies its pose, and find the margin.

    Parameters
    ----------
    world : World
    step, headings, margin : float, int, float
        The pose grid: spacing [m], headings per position, distance from the walls [m].
    max_k : int
        Largest subset size tried for the margin (2 or more).
    thr : float
        How close [m] a beacon must be to explain a seen one (the localizer's outlier threshold).

    Returns
    -------
    Uniqueness
    """
    _check_max_k(world, max_k)
    return _uniqueness(world, _views(world, step, headings, margin), int(max_k), thr)


def make_views_unique(world: World, step: float = 0.5, headings: int = 8, margin: float = 0.25, seed: int = 0,
                      rounds: int = 20, thr: float = 0.01, k: int = 3,
                      deadline: float | None = None) -> tuple[World, Uniqueness]:
    """Change codes of beacons in ambiguous views until every view on the grid is unique, and
    every ``k`` beacons seen together too (margin ``k``) when the rounds allow.

    Each round gives one beacon of every ambiguous view or k-subset (seeded choice) another
    code that no beacon within the reuse distance has
    (:func:`omniloc.world.code_reuse_spacing` plus the outer radius), so the
    world stays valid; positions never change.

    Parameters
    ----------
    world : World
    step, headings, margin : float, int, float
        The pose grid of the check [m], [-], [m].
    seed : int
        Seed of the choices.
    rounds : int
        Most repair rounds.
    thr : float
        Localizer threshold [m] of the check.
    k : int
        Margin aimed at (>= 2): k-subsets of views are repaired too.
    deadline : float, optional
        ``time.monotonic()`` [s] after which no further round starts (the views
        are still checked once).

    Returns
    -------
    (World, Uniqueness)
        The world with the fewest ambiguous views (then k-subsets) of the rounds
        (the same object when nothing changed) and its check;
        ``Uniqueness.unique`` is False when ``rounds`` were not enough.
    """
    from .grid import close_pairs
    from .model import Beacon, code_reuse_spacing, valid_codes

    _check_max_k(world, k)
    rng = np.random.default_rng(seed)
    vs = _views(world, step, headings, margin)  # positions never change, so neither do the views
    nbrs: dict[int, set] = {}  # the beacons within the reuse distance of each
    if world.beacons:
        xy = np.array([[b.x, b.y] for b in world.beacons])
        reuse = code_reuse_spacing(world.room, world.camera) + max(b.outer_radius for b in world.beacons)
        for i, j in close_pairs(xy, reuse):
            nbrs.setdefault(int(i), set()).add(int(j))
            nbrs.setdefault(int(j), set()).add(int(i))
    best = None  # (ambiguous views, ambiguous k-subsets, world): a later round may undo an earlier one's work
    for r in range(rounds + 1):
        keys, bad_keys = _subset_flags(world, vs, k, thr)
        bad_views = _bad_views(world, vs, k, keys, bad_keys, thr)
        score = (len(bad_views), int(bad_keys.sum()))
        if best is None or score < best[:2]:
            best = (*score, world)
        if score == (0, 0) or r == rounds or (deadline is not None and time.monotonic() > deadline):
            break
        if len(bad_views):  # whole views first, then the k-subsets
            groups = [vs.members(v) for v in bad_views]
        else:
            groups = [tuple(int(b) for b in row) for row in _decode(keys[bad_keys], k, len(world.beacons))]
        beacons = list(world.beacons)
        for view in groups:
            i = int(rng.choice(view))
            b = beacons[i]
            taken = {beacons[j].code for j in nbrs.get(i, ())}
            free = [c for c in valid_codes(len(b.code)) if c not in taken and c != b.code]
            if free:
                beacons[i] = Beacon(str(rng.choice(free)), b.x, b.y, b.radii)
        world = World(room=world.room, beacons=tuple(beacons), camera=world.camera, robot=world.robot)
    world = best[2]
    return world, _uniqueness(world, vs, k, thr)
