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

import itertools
import math
from dataclasses import dataclass

import numpy as np

from .coverage import pose_grid, visible_mask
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


def _views(world: World, step: float, headings: int, margin: float):
    """Distinct views (sorted index tuples, two or more beacons) and the grid poses of each."""
    poses = pose_grid(world, step, headings, margin)[3].reshape(-1, 3)
    views: dict[tuple, list[int]] = {}
    chunk = max(1, 2_000_000 // max(1, len(world.beacons)))
    for a in range(0, len(poses), chunk):
        mask = visible_mask(world, poses[a : a + chunk])
        for p, row in enumerate(mask):
            idx = tuple(np.flatnonzero(row).tolist())
            if len(idx) >= 2:
                views.setdefault(idx, []).append(a + p)
    return poses, views


def _rivals(world: World, groups, thr: float) -> dict:
    """Rival places of each index tuple, computed per tuple length in one compiled call."""
    from ..localize.association import count_rivals

    codes = world.codes
    xy = np.array([[b.x, b.y] for b in world.beacons])
    out = {}
    by_len: dict[int, list[tuple]] = {}
    for g in groups:
        by_len.setdefault(len(g), []).append(g)
    for _, gs in sorted(by_len.items()):
        for g, n in zip(gs, count_rivals(np.array(gs), codes, xy, thr)):
            out[g] = int(n)
    return out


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
    if isinstance(max_k, bool) or not isinstance(max_k, int) or max_k < 2:
        from ..errors import InputError

        raise InputError(f"max_k: expected an integer >= 2, got {max_k!r}")
    poses, views = _views(world, step, headings, margin)
    rivals = _rivals(world, views, thr)
    bad = [v for v, n in rivals.items() if n]
    bad_poses = sorted(p for v in bad for p in views[v])
    examples = tuple(tuple(float(c) for c in poses[p]) for p in bad_poses[:: max(1, len(bad_poses) // 5)][:5])
    found = None
    for k in range(2, max_k + 1):
        subsets = {s for v in views for s in itertools.combinations(v, k)}
        if subsets and not any(_rivals(world, subsets, thr).values()):
            found = k
            break
    return Uniqueness(len(poses), len(views), len(bad), len(bad_poses), found, examples)


def make_views_unique(world: World, step: float = 0.5, headings: int = 8, margin: float = 0.25, seed: int = 0,
                      rounds: int = 20, thr: float = 0.01, k: int = 3) -> tuple[World, Uniqueness]:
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

    Returns
    -------
    (World, Uniqueness)
        The world with the fewest ambiguous views (then k-subsets) of the rounds
        (the same object when nothing changed) and its check;
        ``Uniqueness.unique`` is False when ``rounds`` were not enough.
    """
    from .grid import close_pairs
    from .model import Beacon, code_reuse_spacing, valid_codes

    rng = np.random.default_rng(seed)
    _, views = _views(world, step, headings, margin)  # positions never change, so neither do the views
    subsets = None
    nbrs: dict[int, set] = {}  # the beacons within the reuse distance of each
    if world.beacons:
        xy = np.array([[b.x, b.y] for b in world.beacons])
        reuse = code_reuse_spacing(world.room, world.camera) + max(b.outer_radius for b in world.beacons)
        for i, j in close_pairs(xy, reuse):
            nbrs.setdefault(int(i), set()).add(int(j))
            nbrs.setdefault(int(j), set()).add(int(i))
    best = None  # (ambiguous views, ambiguous k-subsets, world): a later round may undo an earlier one's work
    for r in range(rounds + 1):
        bad = [v for v, n in _rivals(world, views, thr).items() if n]
        score = (len(bad), math.inf)
        if not bad:
            if subsets is None:
                subsets = {s for v in views for s in itertools.combinations(v, k)}
            bad = [v for v, n in _rivals(world, subsets, thr).items() if n]
            score = (0, len(bad))
        if best is None or score < best[:2]:
            best = (*score, world)
        if not bad or r == rounds:
            break
        beacons = list(world.beacons)
        for view in bad:
            i = int(rng.choice(view))
            b = beacons[i]
            taken = {beacons[j].code for j in nbrs.get(i, ())}
            free = [c for c in valid_codes(len(b.code)) if c not in taken and c != b.code]
            if free:
                beacons[i] = Beacon(str(rng.choice(free)), b.x, b.y, b.radii)
        world = World(room=world.room, beacons=tuple(beacons), camera=world.camera, robot=world.robot)
    world = best[2]
    return world, view_uniqueness(world, step, headings, margin, max_k=k, thr=thr)
