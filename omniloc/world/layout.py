"""Propose a ceiling layout: as few beacons as possible, three or more usable ones in view everywhere.

A pose is *covered* when at least three beacons are completely in the image
and their centres are spread at least ``min_spread`` metres (RMS) from their
best-fit line, so trilateration is well conditioned (:mod:`omniloc.coverage`).
:func:`propose_layout` covers every pose ``margin`` metres from the walls at
every heading:

1. the sparsest staggered (triangular) lattice, stretched to fill the room,
   that covers a coarse grid of poses; its pitch starts from the reach within
   which a beacon is in full view at every heading (:func:`inner_reach`), where
   three beacons are always in view;
2. a repair that adds a beacon at each cluster of poses of a finer check grid
   that are still short (the compiled, grid-indexed
   :func:`omniloc.world.coverage.view_counts` finds them);
3. a removal pass that drops beacons one at a time (seeded order) while every
   check pose within the camera's reach of the removed beacon stays covered;
4. codes assigned so that two beacons with one code are more than
   :func:`omniloc.world.code_reuse_spacing` plus the outer radius apart
   (never in view together; :func:`assign_codes`), then changed where views
   repeat (:func:`omniloc.world.uniqueness.make_views_unique`).

No two beacons are closer than 2.5 outer radii (the disks never touch). The
result is checked once more with :func:`omniloc.world.coverage.coverage`.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass

import numpy as np

from .coverage import Coverage, coverage, footprint_reach, pose_axes, view_counts
from .grid import build_grid, close_pairs, query_radius
from ..geometry.camera import Camera
from .uniqueness import Uniqueness, make_views_unique
from ..errors import InputError
from .layout_config import LayoutConfig, LayoutTimeLimit, TooFewCodes
from .model import RING_COUNTS, Beacon, CameraParams, Room, World, code_reuse_spacing, default_radii, valid_codes

__all__ = ["LayoutConfig", "Layout", "propose_layout", "TooFewCodes", "LayoutTimeLimit", "default_radii", "inner_reach",
           "assign_codes", "tiled_world"]


@dataclass(frozen=True, eq=False)
class Layout:
    """A proposed layout and how well it covers the room.

    Attributes
    ----------
    world : World
        Room, beacons (codes assigned) and camera; ``world_to_toml`` writes it.
    coverage : Coverage
        Beacons in view on the check grid, from :func:`omniloc.coverage.visible_mask`.
    lattice_beacons : int
        Beacons of the regular lattice, before the repair added or the removal pass dropped any.
    uniqueness : Uniqueness, optional
        Whether every view of the check grid identifies its pose, and the margin
        (:func:`omniloc.world.uniqueness.view_uniqueness`).
    """

    world: World
    coverage: Coverage
    lattice_beacons: int
    uniqueness: "Uniqueness | None" = None

    @property
    def complete(self) -> bool:
        """True when every pose of the check grid is covered."""
        return bool(self.coverage.good.all())

    def summary(self) -> dict:
        """JSON-ready summary: beacon count, codes, reuse, coverage of the check grid."""
        codes = [b.code for b in self.world.beacons]
        return {
            "beacons": len(codes),
            "rings": sorted({len(c) for c in codes}),
            "distinct_codes": len(set(codes)),
            "codes_reused": len(codes) > len(set(codes)),
            "lattice_beacons": self.lattice_beacons,
            "complete": self.complete,
            **self.coverage.summary(),
            **({"views": self.uniqueness.summary()} if self.uniqueness is not None else {}),
        }


# --------------------------------------------------------------------------- geometry of the view


def inner_reach(camera: Camera, ceiling: float, radius: float, border_px: float = 1.0, directions: int = 360) -> float:
    """Largest distance [m] from the robot centre within which a beacon is completely in view at every heading.

    A beacon whose centre is at most this far from the robot centre (on the
    ceiling, horizontally) has its whole outer disk inside the image, with
    ``border_px`` to spare, whatever the robot's heading. The image footprint on
    the ceiling is convex, so along each direction the disks in view form one
    segment from the robot outwards; the reach is the shortest such segment.

    Parameters
    ----------
    camera : Camera
        Intrinsics and mount.
    ceiling : float
        Ceiling height above the floor [m].
    radius : float
        Outer disk radius [m].
    border_px : float
        Margin kept from the image edge [pixels].
    directions : int
        Directions sampled around the robot.

    Returns
    -------
    float
        The reach [m]; 0 when a beacon straight above the robot is not in full view.
    """
    phi = np.linspace(0, 2 * np.pi, directions, endpoint=False)
    unit = np.column_stack([np.cos(phi), np.sin(phi)])
    if not _disks_in_view(camera, ceiling, radius, border_px, np.zeros((1, 2)))[0]:
        return 0.0
    lo = np.zeros(directions)
    hi = np.full(directions, min(footprint_reach(camera, ceiling), 1e4))
    for _ in range(40):
        mid = (lo + hi) / 2
        ok = _disks_in_view(camera, ceiling, radius, border_px, unit * mid[:, None])
        lo, hi = np.where(ok, mid, lo), np.where(ok, hi, mid)
    return float(lo.min())


def _disks_in_view(camera: Camera, ceiling: float, radius: float, border_px: float, xy: np.ndarray) -> np.ndarray:
    """(N,) True where a disk centred at robot-frame ``xy`` [m] on the ceiling is in full view: the test of
    :func:`~omniloc.world.coverage.view_counts`, for one disk at the origin seen from the robot at ``-xy``, heading 0."""
    counts, _ = view_counts(np.zeros((1, 2)), [float(radius)], -np.asarray(xy, dtype=np.float64), [0.0], camera,
                            ceiling, border_px)
    return counts[:, 0] == 1


# --------------------------------------------------------------------------- lattice, repair, removal


@dataclass(frozen=True, eq=False)
class _Problem:
    """What every stage of the search needs: the camera, the room, the pose grids and the limits."""

    camera: Camera
    ceiling: float  # [m]
    radius: float  # outer disk radius [m]
    lim: np.ndarray  # |x|, |y| limits of a beacon centre [m]
    min_gap: float  # two beacon centres at least this apart (disks never touch) [m]
    min_spread: float  # [m]
    reach: float  # a beacon farther than this from the robot is never in view [m]
    inner: float  # a beacon at most this far from the robot is in full view at every heading [m]
    design: np.ndarray  # (Q, 2) positions of the coarse grid [m]
    design_thetas: np.ndarray  # [rad]
    check: np.ndarray  # (Q, 2) positions of the check grid [m]
    check_thetas: np.ndarray  # [rad]
    max_beacons: int
    deadline: float  # time.monotonic() at which the search stops [s]


def _min_gap(radii) -> float:
    """Smallest distance [m] between two beacon centres: the disks keep a gap of half a radius."""
    return 2.5 * radii[0]


def _failing(p: _Problem, xy: np.ndarray, positions: np.ndarray, thetas: np.ndarray, fewest=None) -> np.ndarray:
    """(Q,) True at the positions where some heading sees fewer than three usable beacons.

    ``fewest``: an optional (Q,) int array that receives the fewest beacons in view over the headings.
    """
    out = np.zeros(len(positions), dtype=bool)
    per_call = max(1, 200_000 // len(thetas))
    outer = np.full(len(xy), p.radius)
    for a in range(0, len(positions), per_call):
        counts, spread = view_counts(xy, outer, positions[a : a + per_call], thetas, p.camera, p.ceiling)
        out[a : a + per_call] = ((counts < 3) | (spread < p.min_spread)).any(axis=1)
        if fewest is not None:
            fewest[a : a + per_call] = counts.min(axis=1)
    return out


def _too_close(xy: np.ndarray, gap: float) -> bool:
    return len(xy) > 1 and len(close_pairs(xy, gap - 1e-9)) > 0


def _lattice(lim: np.ndarray, pitch: float, min_gap: float) -> np.ndarray:
    """A staggered (triangular) lattice of about ``pitch`` [m] stretched to fill [-lim, lim] exactly, mm-rounded.

    Rows are at most ``pitch * sqrt(3) / 2`` apart and points within a row at
    most ``pitch``; the shifted rows also get points at both ends when they
    stay ``min_gap`` from their neighbours, so the walls are covered alike.
    """
    ny = int(math.ceil(2 * lim[1] / (pitch * math.sqrt(3) / 2) - 1e-9)) + 1 if lim[1] > 0 else 1
    nx = int(math.ceil(2 * lim[0] / pitch - 1e-9)) + 1 if lim[0] > 0 else 1
    ys = np.linspace(-lim[1], lim[1], ny) if ny > 1 else np.zeros(1)
    xs = np.linspace(-lim[0], lim[0], nx) if nx > 1 else np.zeros(1)
    shifted = (xs[:-1] + xs[1:]) / 2
    if nx > 1 and (xs[1] - xs[0]) / 2 >= min_gap:
        shifted = np.concatenate([[xs[0]], shifted, [xs[-1]]])
    pts = [(x, y) for j, y in enumerate(ys) for x in (shifted if j % 2 and ny > 1 and nx > 1 else xs)]
    return np.round(np.array(pts, dtype=float).reshape(-1, 2), 3)


def _first_lattice(p: _Problem, pitch0: float, say) -> tuple[np.ndarray, float]:
    """The sparsest lattice (pitch from 1.3 x ``pitch0`` down by 4 % steps) that covers the design grid, and its pitch [m]."""
    pitch = 1.3 * pitch0
    while pitch >= p.min_gap:
        if time.monotonic() > p.deadline:
            raise LayoutTimeLimit("the time limit passed while searching the regular lattice; no layout yet")
        xy = _lattice(p.lim, pitch, p.min_gap)
        if len(xy) > p.max_beacons:
            break
        if len(xy) >= 3 and not _too_close(xy, p.min_gap):
            say(f"lattice of pitch {pitch:.2f} m: {len(xy)} beacons")
            if not _failing(p, xy, p.design, p.design_thetas).any():
                return xy, pitch
        pitch *= 0.96
    raise InputError(
        f"no lattice of up to {p.max_beacons} beacons gives three usable beacons at every pose of the "
        f"{2 * (p.lim[0] + p.radius):g} x {2 * (p.lim[1] + p.radius):g} m room; the camera sees too little of "
        f"the ceiling ({p.ceiling - p.camera.T_robot_camera[2, 3]:g} m away) - widen hfov or raise the ceiling"
    )


def _denser_lattices(p: _Problem, pitch: float, count: int) -> list[np.ndarray]:
    """The next ``count`` lattices denser than the one of ``pitch`` [m] (4 % pitch steps), one per beacon count."""
    out, last = [], len(_lattice(p.lim, pitch, p.min_gap))
    while len(out) < count:
        pitch *= 0.96
        if pitch < p.min_gap:
            break
        xy = _lattice(p.lim, pitch, p.min_gap)
        if len(xy) > p.max_beacons:
            break
        if len(xy) > last and not _too_close(xy, p.min_gap):
            out.append(xy)
            last = len(xy)
    return out


def _add_near(p: _Problem, xy: np.ndarray, spot: np.ndarray) -> np.ndarray | None:
    """``xy`` with one beacon at ``spot`` (clipped), pushed away from a neighbour closer than the gap; None if no room."""
    new = np.clip(spot, -p.lim, p.lim)
    for _ in range(4):
        d = np.hypot(*(xy - new).T)
        k = int(np.argmin(d))
        if d[k] >= p.min_gap:
            return np.vstack([xy, np.round(new, 3)])
        away = (new - xy[k]) / d[k] if d[k] > 1e-9 else np.array([1.0, 0.0])
        new = np.clip(xy[k] + away * (p.min_gap + 1e-3), -p.lim, p.lim)
    return None


def _repair(p: _Problem, xy: np.ndarray, rounds: int, say):
    """Add beacons where the check grid fails until it passes: (centres, fewest beacons in view at each
    check position, seconds of the last pass over the check grid), or None after ``rounds`` rounds or
    the beacon limit."""
    fewest = np.zeros(len(p.check), dtype=np.int64)
    for r in range(rounds + 1):
        t0 = time.monotonic()
        bad = p.check[_failing(p, xy, p.check, p.check_thetas, fewest)]
        if not len(bad):
            return xy, fewest, time.monotonic() - t0
        if r == rounds or time.monotonic() > p.deadline:
            return None
        say(f"{len(xy)} beacons: {len(bad)} check positions short, adding beacons there")
        placed = np.empty((0, 2))
        for spot in bad:  # one new beacon per cluster of failing positions
            if len(placed) and np.hypot(*(placed - spot).T).min() < p.min_gap:
                continue
            grown = _add_near(p, xy, spot)
            if grown is not None:
                xy, placed = grown, np.vstack([placed, spot])
        if len(xy) > p.max_beacons:
            return None
    return None


def _remove(p: _Problem, xy: np.ndarray, fewest: np.ndarray, trials: int, seed: int, say) -> np.ndarray:
    """Remove beacons one at a time (seeded order) while the check grid stays covered.

    Only the check positions within the camera's reach of a removed beacon
    can change, so each trial re-checks those alone. A beacon is kept without
    a trial when some position within :func:`inner_reach` of it (where it is in
    view at every heading) has a heading with three beacons or fewer
    (``fewest``, counted before any removal: counts only fall as beacons go).
    """
    near = build_grid(p.check, 1.0)
    order = list(np.random.default_rng(seed).permutation(len(xy)))
    keep = np.ones(len(xy), dtype=bool)
    for n, i in enumerate(order[:trials]):
        if time.monotonic() > p.deadline:
            break
        if n % 25 == 0:
            say(f"removing beacons: {n} of {min(trials, len(order))} tried, {int(keep.sum())} left")
        if (fewest[query_radius(near, xy[i, 0], xy[i, 1], p.inner)] <= 3).any():
            continue
        keep[i] = False
        idx = query_radius(near, xy[i, 0], xy[i, 1], p.reach + p.radius)
        if keep.sum() < 3 or _failing(p, xy[keep], p.check[idx], p.check_thetas).any():
            keep[i] = True
    return xy[keep]


def _codes(xy: np.ndarray, rings: int, reuse: float, room: Room) -> np.ndarray:
    """Code ids (:func:`assign_codes` in map order); :class:`TooFewCodes` with the ring count that would do."""
    n_codes = len(valid_codes(rings))
    if len(xy) <= n_codes:
        return np.arange(len(xy))
    try:
        return assign_codes(xy, n_codes, reuse)
    except InputError:
        pass
    needed = next((n for n in range(rings + 1, 16) if _colourable(xy, 3 * 2 ** (n - 1), reuse)), 16)
    raise TooFewCodes(
        f"the {room.length:g} x {room.width:g} m room needs about {len(xy)} beacons, and a code may repeat only "
        f"{reuse:.2f} m apart (camera footprint diagonal on the ceiling plus the disk radius): {n_codes} codes of "
        f"{rings} rings are too few; use --rings {needed}", needed
    )


def _colourable(xy, n_codes: int, reuse: float) -> bool:
    try:
        assign_codes(xy, n_codes, reuse)
    except InputError:
        return False
    return True


def propose_layout(room: Room, camera: CameraParams | None = None, rings: int | None = 3,
                   radii: tuple[float, ...] | None = None, config: LayoutConfig | None = None,
                   time_limit: float | None = None, progress=None) -> Layout:
    """Propose beacon positions and codes for ``room``.

    ``rings=None`` picks the fewest disks per beacon (from ``RING_COUNTS``) whose
    codes can repeat far enough apart. ``time_limit`` [s]: finish within about that
    long: every stage stops early enough for the final coverage pass (the removal
    leaves about four passes over the check grid for the view check, its repair
    rounds and that pass), returning the best layout found so far that meets the
    coverage guarantees (raise :class:`LayoutTimeLimit` when none does yet). ``progress``: a callable that
    receives a short line of text at every stage of the search.

    Parameters
    ----------
    room : Room
        The room [m].
    camera : CameraParams, optional
        The robot's camera (size, hfov, mount height); default ``CameraParams()``.
    rings : int
        Disks per beacon; there are ``3 * 2**(rings - 1)`` codes.
    radii : tuple of float, optional
        Disk radii [m], outer first; default :func:`default_radii`.
    config : LayoutConfig, optional
        Grids, spread threshold, search budget and seed.

    Returns
    -------
    Layout
        The world with its beacons, and its coverage of the check grid.

    Raises
    ------
    ValueError
        When no layout of up to ``config.max_beacons`` beacons covers the room
        (camera footprint too small for the beacons, or too few codes).
    """
    deadline = time.monotonic() + time_limit if time_limit is not None else math.inf
    if time_limit is not None and not (isinstance(time_limit, (int, float)) and time_limit > 0):
        raise InputError(f"time_limit: expected a number of seconds > 0, got {time_limit!r}")
    cache: dict = {}  # beacon positions per outer radius: the ring counts tried share them
    if rings is None and radii is not None:
        rings = len(tuple(radii))
    if rings is None:  # the fewest rings whose codes repeat far enough apart and make every view unique
        r, first = RING_COUNTS[0], None
        while True:
            try:
                layout = _propose(room, camera, r, None, config, deadline, progress, cache)
            except TooFewCodes as exc:
                if first is not None:
                    return first
                if exc.rings_needed > RING_COUNTS[-1] or r == RING_COUNTS[-1]:
                    raise
                r = max(r + 1, exc.rings_needed)
                continue
            first = first or layout
            if layout.uniqueness.unique or r == RING_COUNTS[-1] or time.monotonic() > deadline:
                return layout if layout.uniqueness.unique else first
            r += 1
    return _propose(room, camera, rings, radii, config, deadline, progress, cache)


#: Passes over the check grid that the stages after the removal take, about (views, rounds, coverage).
_FINAL_PASSES = 4
#: Rooms whose first lattice has at most this many beacons also try ``LayoutConfig.lattices - 1`` denser ones.
_SMALL_LATTICE = 60


def _positions(room, cam, camera, radius, config, deadline, say) -> tuple[np.ndarray, int, float]:
    """Beacon centres [m] that cover every pose of the check grid, the lattice's beacon count and the
    seconds of one pass over the check grid."""
    base = World(room=room, beacons=(), camera=camera)
    design = pose_axes(base, config.step, config.headings, config.margin)
    check = pose_axes(base, config.check_step, config.check_headings, config.margin)

    def positions(axes):
        X, Y = np.meshgrid(axes[0], axes[1], indexing="ij")
        return np.column_stack([X.ravel(), Y.ravel()])

    pitch0 = inner_reach(cam, room.height, radius, config.border_px)
    p = _Problem(cam, room.height, radius, np.array([room.length / 2 - radius, room.width / 2 - radius]),
                 _min_gap((radius,)), config.min_spread, footprint_reach(cam, room.height), pitch0,
                 positions(design), design[2], positions(check), check[2], config.max_beacons, deadline)
    if not pitch0 > 0:
        raise InputError(
            f"a beacon straight above the robot is not completely in view: the camera sees too little of the "
            f"ceiling ({room.height - camera.mount_height:g} m away) - widen hfov or raise the ceiling")
    lattice, pitch = _first_lattice(p, pitch0, say)
    # greedy removal cannot move beacons: in small rooms a denser lattice, thinned, may end with fewer
    tries = [lattice] + (_denser_lattices(p, pitch, config.lattices - 1) if len(lattice) <= _SMALL_LATTICE else [])
    best = None
    for k, xy in enumerate(tries):
        if k and time.monotonic() > p.deadline:
            break
        repaired = _repair(p, xy, config.attempts, say)
        if repaired is None:
            if k:
                continue
            if time.monotonic() > deadline:
                raise LayoutTimeLimit("the time limit passed before a layout covered every pose of the check grid")
            raise InputError(
                f"could not cover the check grid of the {room.length:g} x {room.width:g} m room with up to "
                f"{config.max_beacons} beacons in {config.attempts} repair rounds; raise max_beacons or attempts")
        xy, fewest, pass_s = repaired
        # the removal stops early enough for the stages after it: the views of the check grid, their
        # repair rounds and the final coverage, each about one pass over the check grid
        q = dataclasses.replace(p, deadline=deadline - _FINAL_PASSES * pass_s)
        xy = _remove(q, xy, fewest, config.iterations, config.seed, say)
        if len(tries) > 1:
            say(f"lattice {k + 1} of {len(tries)} ({len(tries[k])} beacons) thinned to {len(xy)}")
        if best is None or len(xy) < len(best[0]):
            best = (xy, len(tries[k]), pass_s)
    xy, n_lattice, pass_s = best
    order = np.lexsort((xy[:, 1], xy[:, 0]))
    return xy[order], n_lattice, pass_s


def _propose(room, camera, rings, radii, config, deadline, progress, cache) -> Layout:
    """:func:`propose_layout` for one ring count, until ``deadline`` (``time.monotonic()`` [s])."""
    camera = camera or CameraParams()
    config = config or LayoutConfig()
    default = default_radii(rings)  # validates rings
    radii = tuple(radii) if radii is not None else default
    if len(radii) != rings:
        raise InputError(f"radii: {rings} rings need {rings} radii, got {list(radii)}")
    codes_all = valid_codes(rings)
    Beacon(codes_all[0], 0.0, 0.0, radii)  # validates the radii

    def say(text):
        if progress is not None:
            progress(f"{rings} rings: {text}")

    if radii[0] not in cache:
        cache[radii[0]] = _positions(room, Camera.from_params(camera), camera, radii[0], config, deadline, say)
    xy, lattice_beacons, pass_s = cache[radii[0]]
    say(f"{len(xy)} beacons cover every pose; assigning codes")
    codes = _codes(xy, rings, code_reuse_spacing(room, camera) + radii[0], room)
    beacons = tuple(Beacon(codes_all[c], float(x) + 0.0, float(y) + 0.0, radii) for c, (x, y) in zip(codes, xy))
    world = World(room=room, beacons=beacons, camera=camera)
    say(f"{len(xy)} beacons; checking that every view is unique")
    # codes only move to codes no neighbour within the reuse distance has: coverage is unchanged
    # on the check grid itself; no new round once only the final coverage pass fits in the time left
    world, views = make_views_unique(world, step=config.check_step, headings=config.check_headings,
                                     margin=config.margin, seed=config.seed, deadline=deadline - pass_s)
    key = ("coverage", radii[0])  # the positions alone decide it: the ring counts tried share it
    if key not in cache:
        say(f"{len(xy)} beacons; final coverage check")
        cache[key] = coverage(world, config.check_step, config.check_headings, config.margin,
                              min_spread=config.min_spread)
    cov = cache[key]
    return Layout(world=world, coverage=cov, lattice_beacons=lattice_beacons, uniqueness=views)


# --------------------------------------------------------------------------- tiled worlds


def assign_codes(xy, n_codes: int, reuse: float) -> np.ndarray:
    """Greedy code ids for beacons at ``xy`` so that equal codes are more than ``reuse`` [m] apart.

    Beacons are coloured in map order with the least used code that no
    neighbour within ``reuse`` has (neighbours from :func:`omniloc.world.grid.close_pairs`,
    so the cost is linear in the beacons for a bounded density).

    Parameters
    ----------
    xy : array_like (B, 2)
        Beacon centres [m].
    n_codes : int
        Codes available.
    reuse : float
        Same-code beacons must be more than this apart [m].

    Returns
    -------
    ndarray (B,) of int
        Code ids in ``range(n_codes)``.

    Raises
    ------
    InputError
        When some beacon has ``n_codes`` or more neighbours with every code taken.
    """
    from ..errors import InputError
    from .grid import close_pairs

    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    pairs = close_pairs(xy, reuse)
    nbrs: list[list[int]] = [[] for _ in range(len(xy))]
    for i, j in pairs:
        nbrs[i].append(int(j))
        nbrs[j].append(int(i))
    codes = np.full(len(xy), -1, dtype=np.int64)
    used = np.zeros(n_codes, dtype=np.int64)
    for i in range(len(xy)):
        taken = {int(codes[j]) for j in nbrs[i] if codes[j] >= 0}
        free = [c for c in range(n_codes) if c not in taken]
        if not free:
            raise InputError(
                f"codes: beacon {i} at ({xy[i, 0]:.2f}, {xy[i, 1]:.2f}) m has {len(nbrs[i])} beacons within the "
                f"reuse distance {reuse:.2f} m, and {n_codes} codes are too few; use more rings or fewer beacons"
            )
        codes[i] = min(free, key=lambda c: (used[c], c))
        used[codes[i]] += 1
    return codes


def tiled_world(room: Room, pitch: float, rings: int = 3, camera: CameraParams | None = None,
                radii: tuple[float, ...] | None = None, seed: int | None = None) -> World:
    """A world with beacons on a staggered (triangular) lattice of spacing ``pitch`` [m] and codes from
    :func:`assign_codes`: quick large maps for tests and benchmarks (no coverage guarantee; see
    :func:`propose_layout` for that).

    Parameters
    ----------
    room : Room
    pitch : float
        Distance between neighbouring beacons [m], at least 2.5 outer radii.
    rings : int
        Disks per beacon.
    camera : CameraParams, optional
    radii : tuple of float, optional
        Default :func:`default_radii`.
    seed : int, optional
        None: codes are assigned in lattice order, so the arrangement of codes
        repeats across the map (views are ambiguous without a prior). An
        integer: in a seeded random order, so repeated arrangements are unlikely.

    Raises
    ------
    InputError
        When the pitch is too small for the disks or the codes are too few.
    """
    from ..errors import InputError

    camera = camera or CameraParams()
    radii = tuple(radii) if radii is not None else default_radii(rings)
    if not (isinstance(pitch, (int, float)) and math.isfinite(pitch) and pitch >= _min_gap(radii)):
        raise InputError(f"pitch: must be a number >= {_min_gap(radii):g} m (2.5 outer radii), got {pitch!r}")
    codes_all = valid_codes(rings)
    half_x, half_y = room.length / 2 - radii[0] - 0.05, room.width / 2 - radii[0] - 0.05
    row = pitch * math.sqrt(3) / 2
    ny = max(1, int(2 * half_y // row) + 1)
    ys = (np.arange(ny) - (ny - 1) / 2) * row
    pts = []
    for k, y in enumerate(ys):
        shift = pitch / 2 if k % 2 else 0.0
        nx = max(1, int((2 * half_x - shift) // pitch) + 1)
        xs = (np.arange(nx) - (nx - 1) / 2) * pitch + shift / 2
        pts += [(x, y) for x in xs if abs(x) <= half_x]
    xy = np.round(np.array(pts), 4)
    if seed is not None:
        xy = xy[np.random.default_rng(seed).permutation(len(xy))]
    codes = assign_codes(xy, len(codes_all), code_reuse_spacing(room, camera) + radii[0])
    beacons = tuple(Beacon(codes_all[c], float(x), float(y), radii) for c, (x, y) in zip(codes, xy))
    return World(room=room, beacons=beacons, camera=camera)
