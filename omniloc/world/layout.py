"""Propose a ceiling layout: as few beacons as possible, three or more usable ones in view everywhere.

A pose is *covered* when at least three beacons are completely in the image
and their centres are spread at least ``min_spread`` metres (RMS) from their
best-fit line, so trilateration is well conditioned (:mod:`omniloc.coverage`).
:func:`propose_layout` covers every pose ``margin`` metres from the walls at
every heading:

1. the smallest regular (optionally staggered) lattice that covers a coarse
   grid of poses;
2. codes assigned so that two beacons with one code are more than
   :func:`omniloc.world.code_reuse_spacing` plus the outer radius apart
   (never in view together), and no two beacons closer than 2.5 outer radii
   (the disks never touch);
3. a seeded local search that moves beacons and changes codes to repair any
   pose of a finer check grid that the coarse grid missed (adding those poses
   to the design set), then removes one beacon at a time for as long as the
   rest can be moved to cover everything again.

The result is checked once more with :func:`omniloc.coverage.visible_mask`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace

import numpy as np

from .._jit import njit
from .coverage import Coverage, coverage, pose_grid
from ..geometry.camera import Camera
from .uniqueness import Uniqueness, make_views_unique
from ..errors import InputError
from .model import RING_COUNTS, DEFAULT_RADII, Beacon, CameraParams, Room, World, code_reuse_spacing, valid_codes

__all__ = ["LayoutConfig", "Layout", "propose_layout", "TooFewCodes", "LayoutTimeLimit", "default_radii", "assign_codes", "tiled_world", "draw_layout",
           "plot_layout"]


@dataclass(frozen=True)
class LayoutConfig:
    """Settings of :func:`propose_layout`.

    Attributes
    ----------
    margin : float
        Distance from the walls within which every pose must be covered [m].
    step, headings : float, int
        Coarse design grid: spacing [m] and headings per position.
    check_step, check_headings : float, int
        Finer grid that the layout must also cover [m], [-].
    min_spread : float
        Smallest RMS distance [m] of the visible beacons from a line.
    border_px : float
        Margin a beacon's outer disk must keep from the image edge [pixels].
    iterations : int
        Local-search moves per attempt.
    attempts : int
        Beacons tried for removal (least useful first) before giving up on one fewer.
    seed : int
        Seed of the local search.
    max_beacons : int
        Give up above this many beacons.
    """

    margin: float = 0.25
    step: float = 0.25
    headings: int = 16
    check_step: float = 0.1
    check_headings: int = 16
    min_spread: float = 0.1
    border_px: float = 1.0
    iterations: int = 3000
    attempts: int = 3
    seed: int = 0
    max_beacons: int = 400

    def __post_init__(self):
        from ..validate import MAX_HEADINGS, check_int, check_number

        for name in ("margin", "step", "check_step", "min_spread", "border_px"):
            object.__setattr__(self, name, check_number(name, getattr(self, name)))
        for name in ("headings", "check_headings"):
            check_int(name, getattr(self, name), 1, MAX_HEADINGS)
        for name in ("iterations", "attempts", "seed", "max_beacons"):
            check_int(name, getattr(self, name), 0 if name == "seed" else 1)
        for name in ("step", "check_step"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name}: must be > 0 metres, got {getattr(self, name)!r}")
        for name in ("headings", "check_headings", "iterations", "attempts", "max_beacons"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"{name}: must be >= 1, got {getattr(self, name)!r}")
        if not self.margin >= 0:
            raise ValueError(f"margin: must be >= 0 metres, got {self.margin!r}")
        if not self.min_spread >= 0:
            raise ValueError(f"min_spread: must be >= 0 metres, got {self.min_spread!r}")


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
        Beacons of the best regular lattice, before the local search removed any.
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


class TooFewCodes(InputError):
    """The codes of the ring count asked for cannot repeat far enough apart; ``rings_needed`` would do."""

    def __init__(self, message: str, rings_needed: int):
        super().__init__(message)
        self.rings_needed = rings_needed


class LayoutTimeLimit(RuntimeError):
    """The time limit passed before any layout met the guarantees (three usable beacons at every pose)."""


def default_radii(rings: int) -> tuple[float, ...]:
    """Disk radii [m] for ``rings`` disks: the default three, else evenly spaced below 0.20 m."""
    if int(rings) != rings or rings < 2:
        raise ValueError(f"rings: must be an integer >= 2 (the detector needs two or more disks), got {rings!r}")
    if rings == 3:
        return DEFAULT_RADII
    outer = DEFAULT_RADII[0]
    return tuple(round(outer * (rings - k) / rings, 4) for k in range(rings))


# --------------------------------------------------------------------------- visibility


@dataclass(frozen=True, eq=False)
class _View:
    """What the margin kernel needs of the camera and the room."""

    R: np.ndarray  # R_robot_camera (3, 3)
    t: np.ndarray  # t_robot_camera (3,)
    fx: float
    fy: float
    cx: float
    cy: float
    lo: float  # smallest allowed pixel coordinate of a disk edge
    hi_u: float
    hi_v: float
    ceiling: float
    radius: float


def _view(room: Room, camera: Camera, radius: float, border_px: float) -> _View:
    K = camera.K
    return _View(
        R=camera.T_robot_camera[:3, :3].copy(), t=camera.T_robot_camera[:3, 3].copy(),
        fx=K[0, 0], fy=K[1, 1], cx=K[0, 2], cy=K[1, 2],
        lo=border_px - 0.5, hi_u=camera.width - 0.5 - border_px, hi_v=camera.height - 0.5 - border_px,
        ceiling=room.height, radius=radius,
    )


def _margins(view: _View, poses: np.ndarray, sites: np.ndarray) -> np.ndarray:
    """(P, S) pixels by which beacon disks at ``sites`` stay inside the image at ``poses`` (< 0: not in view).

    The disk is the circle of radius f * r / z around the projected centre,
    exact for a camera looking straight up (the ceiling is parallel to the image).
    """
    out = np.empty((len(poses), len(sites)))
    _margins_kernel(np.ascontiguousarray(poses, dtype=np.float64), np.ascontiguousarray(sites, dtype=np.float64),
                    np.ascontiguousarray(view.R), np.ascontiguousarray(view.t),
                    np.array([view.fx, view.fy, view.cx, view.cy, view.lo, view.hi_u, view.hi_v,
                              view.ceiling, view.radius]), out)
    return out


@njit
def _margins_kernel(poses, sites, R, t, par, out):
    fx, fy, cx, cy, lo, hi_u, hi_v, ceiling, radius = par[0], par[1], par[2], par[3], par[4], par[5], par[6], par[7], par[8]
    h = ceiling - t[2]
    for p in range(poses.shape[0]):
        c = np.cos(poses[p, 2])
        s = np.sin(poses[p, 2])
        for j in range(sites.shape[0]):
            dx = sites[j, 0] - poses[p, 0]
            dy = sites[j, 1] - poses[p, 1]
            # robot frame minus the camera offset, then into the camera frame: R^T (p_r - t)
            a = c * dx + s * dy - t[0]
            b = -s * dx + c * dy - t[1]
            z = a * R[0, 2] + b * R[1, 2] + h * R[2, 2]
            if z <= 0.0:
                out[p, j] = -np.inf
                continue
            u = fx * (a * R[0, 0] + b * R[1, 0] + h * R[2, 0]) / z + cx
            v = fy * (a * R[0, 1] + b * R[1, 1] + h * R[2, 1]) / z + cy
            m = min(min(u - lo, hi_u - u), min(v - lo, hi_v - v))
            out[p, j] = m - fx * radius / z


def _spread(vis: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """(P,) RMS distance [m] of the visible beacons from their best-fit line (0 for fewer than 3)."""
    w = vis.astype(float)
    n = w.sum(axis=1)
    safe = np.maximum(n, 1)
    mx, my = (w @ xy[:, 0]) / safe, (w @ xy[:, 1]) / safe
    a = (w @ (xy[:, 0] ** 2)) / safe - mx**2
    c = (w @ (xy[:, 1] ** 2)) / safe - my**2
    b = (w @ (xy[:, 0] * xy[:, 1])) / safe - mx * my
    lam = (a + c) / 2 - np.sqrt(((a - c) / 2) ** 2 + b**2)
    return np.where(n >= 3, np.sqrt(np.maximum(lam, 0.0)), 0.0)


@njit
def _score_kernel(M, xy, min_spread, px_per_m):
    """(uncovered poses, penalty [px]) of margins M (P, N) for beacons at xy (N, 2).

    A pose is covered with >= 3 beacons of margin >= 0 spread >= ``min_spread``
    from a line. The penalty adds, per pose, how far the third-best margin is
    below 0 (capped at 1000 px) and the missing spread in pixels.
    """
    P, N = M.shape
    fails = 0
    penalty = 0.0
    for p in range(P):
        n = 0
        sx = 0.0
        sy = 0.0
        sxx = 0.0
        syy = 0.0
        sxy = 0.0
        m1 = -np.inf
        m2 = -np.inf
        m3 = -np.inf
        for j in range(N):
            m = M[p, j]
            if m >= 0.0:
                n += 1
                x = xy[j, 0]
                y = xy[j, 1]
                sx += x
                sy += y
                sxx += x * x
                syy += y * y
                sxy += x * y
            if m > m1:
                m3 = m2
                m2 = m1
                m1 = m
            elif m > m2:
                m3 = m2
                m2 = m
            elif m > m3:
                m3 = m
        spread = 0.0
        if n >= 3:
            mx = sx / n
            my = sy / n
            a = sxx / n - mx * mx
            c = syy / n - my * my
            b = sxy / n - mx * my
            lam = 0.5 * (a + c) - np.sqrt(0.25 * (a - c) ** 2 + b * b)
            spread = np.sqrt(lam) if lam > 0.0 else 0.0
        if n < 3 or spread < min_spread:
            fails += 1
        if m3 < 0.0:
            penalty += min(-m3, 1000.0)
        if spread < min_spread:
            penalty += px_per_m * (min_spread - spread)
    return fails, penalty


# --------------------------------------------------------------------------- the search


class _State:
    """Beacon positions and codes with their margins over a set of design poses."""

    def __init__(self, problem: "_Problem", xy: np.ndarray, codes: np.ndarray):
        self.p = problem
        self.xy = np.array(xy, dtype=float).reshape(-1, 2)
        self.codes = np.array(codes, dtype=int)
        self.M = _margins(problem.view, problem.poses, self.xy)
        self.score = self._score()

    def copy(self) -> "_State":
        other = object.__new__(_State)
        other.p, other.xy, other.codes, other.M, other.score = self.p, self.xy.copy(), self.codes.copy(), self.M.copy(), self.score
        return other

    def _conflicts(self) -> int:
        d = np.hypot(*(self.xy[:, None, :] - self.xy[None, :, :]).transpose(2, 0, 1))
        same = self.codes[:, None] == self.codes[None, :]
        return int(np.triu((same & (d <= self.p.reuse)) | (d < self.p.min_gap), 1).sum())

    def good(self) -> np.ndarray:
        vis = self.M >= 0
        return (vis.sum(axis=1) >= 3) & (_spread(vis, self.xy) >= self.p.min_spread)

    def _score(self):
        fails, penalty = _score_kernel(self.M, self.xy, self.p.min_spread, self.p.px_per_m)
        return (int(fails) + self._conflicts(), float(penalty))

    def moved(self, i: int, xy_new, code: int | None = None) -> "_State":
        other = self.copy()
        other.xy[i] = xy_new
        if code is not None:
            other.codes[i] = code
        other.M[:, i] = _margins(self.p.view, self.p.poses, other.xy[i : i + 1])[:, 0]
        other.score = other._score()
        return other

    def without(self, i: int) -> "_State":
        return _State(self.p, np.delete(self.xy, i, axis=0), np.delete(self.codes, i))

    def with_poses(self, problem: "_Problem") -> "_State":
        return _State(problem, self.xy, self.codes)


@dataclass(frozen=True, eq=False)
class _Problem:
    view: _View
    poses: np.ndarray  # (P, 3) design poses
    min_spread: float
    reuse: float  # same-code beacons must be more than this apart [m]
    n_codes: int
    lim: np.ndarray  # |x|, |y| limits of a beacon centre [m]
    px_per_m: float
    min_gap: float  # any two beacons' centres at least this apart (disks must not touch) [m]
    deadline: float = math.inf  # time.monotonic() at which the search stops [s]


def _min_gap(radii) -> float:
    """Smallest distance [m] between two beacon centres: the disks keep a gap of half a radius."""
    return 2.5 * radii[0]


def _closest(xy: np.ndarray) -> float:
    """Smallest distance between two of the points (inf for fewer than two) [m]."""
    if len(xy) < 2:
        return math.inf
    d = np.hypot(*(xy[:, None, :] - xy[None, :, :]).transpose(2, 0, 1))
    return float(d[np.triu_indices(len(xy), 1)].min())


def _clip(p: _Problem, xy):
    return np.clip(xy, -p.lim, p.lim)


def _best_code(state: _State, i: int) -> int:
    """The code that gives beacon ``i`` the fewest same-code neighbours closer than the reuse spacing."""
    d = np.hypot(*(state.xy - state.xy[i]).T)
    near = (d <= state.p.reuse) & (np.arange(len(d)) != i)
    counts = np.bincount(state.codes[near], minlength=state.p.n_codes)
    return int(np.argmin(counts))  # lowest index wins ties: deterministic


def _assign_codes(p: _Problem, xy: np.ndarray, balanced: bool = True) -> np.ndarray:
    """Greedy colouring (most-constrained first) of the same-code conflict graph.

    ``balanced``: give each beacon the least used allowed code (codes repeat as
    little as possible); else the lowest allowed code (uses few codes).
    """
    n = len(xy)
    d = np.hypot(*(xy[:, None, :] - xy[None, :, :]).transpose(2, 0, 1))
    adj = (d <= p.reuse) & ~np.eye(n, dtype=bool)
    codes = np.full(n, -1)
    for _ in range(n):
        free = np.flatnonzero(codes < 0)
        sat = [len(set(codes[adj[i] & (codes >= 0)])) for i in free]
        deg = adj[free].sum(axis=1)
        i = free[np.lexsort((deg, sat))[-1]]
        used = set(codes[adj[i] & (codes >= 0)])
        options = [c for c in range(p.n_codes) if c not in used]
        if options:
            counts = np.bincount(codes[codes >= 0], minlength=p.n_codes) if balanced else np.zeros(p.n_codes)
            codes[i] = min(options, key=lambda c: (counts[c], c))
        else:  # a conflict the local search must resolve
            counts = np.bincount(codes[adj[i] & (codes >= 0)], minlength=p.n_codes)
            codes[i] = int(np.argmin(counts))
    return codes


def _optimise(state: _State, rng: np.random.Generator, iterations: int, sigma0: float) -> _State:
    """Simulated annealing towards zero uncovered poses and code conflicts; returns the best state seen.

    The energy is the count of uncovered poses and conflicts plus a small
    multiple of the pixels by which the third-best beacon misses the image, so
    moves that bring a beacon closer to an uncovered pose are rewarded.
    """
    p = state.p
    n_b = len(state.xy)

    def energy(s):
        return s.score[0] + 0.002 * s.score[1]

    best, e = state, energy(state)
    for it in range(iterations):
        if best.score[0] == 0 or (it % 64 == 0 and time.monotonic() > p.deadline):
            break
        frac = it / iterations
        temperature, sigma = 2.0 * (1 - frac) + 1e-3, sigma0 * (1 - 0.95 * frac)
        i = int(rng.integers(n_b))
        if rng.random() < 0.2:  # jump a beacon next to an uncovered pose
            bad = np.flatnonzero(~state.good())
            target = p.poses[rng.choice(bad), :2] if len(bad) else state.xy[i]
            target = target + rng.normal(0, sigma, 2)
        else:
            target = state.xy[i] + rng.normal(0, sigma, 2)
        cand = state.moved(i, _clip(p, target))
        if n_b > p.n_codes:
            cand = cand.moved(i, cand.xy[i], _best_code(cand, i))
        e_cand = energy(cand)
        if e_cand <= e or rng.random() < np.exp((e - e_cand) / temperature):
            state, e = cand, e_cand
            if state.score < best.score:
                best = state
    return best


def _lattices(room: Room, radius: float, max_beacons: int):
    """Regular and staggered lattice layouts, fewest beacons first: yields (count, xy)."""
    lim = np.array([room.length / 2 - radius, room.width / 2 - radius])
    shapes = []
    for ny in range(1, max_beacons + 1):
        for nx in range(1, max_beacons // ny + 1):
            for stagger in (0, 1):
                if stagger and (ny < 2 or nx < 2):
                    continue
                count = sum(nx - (stagger and j % 2) for j in range(ny))
                if count <= max_beacons:
                    shapes.append((count, nx, ny, stagger))
    shapes.sort()

    def fractions(k, half, lim_):
        cell = (half - half / k) / lim_ if lim_ > 0 else 0.0
        return sorted({1.0, min(cell, 1.0), (1.0 + min(cell, 1.0)) / 2})

    for count, nx, ny, stagger in shapes:
        for fx in fractions(nx, room.length / 2, lim[0]):
            for fy in fractions(ny, room.width / 2, lim[1]):
                ys = np.linspace(-fy * lim[1], fy * lim[1], ny) if ny > 1 else np.zeros(1)
                pts = []
                for j, y in enumerate(ys):
                    k = nx - (stagger and j % 2)
                    if stagger and j % 2:
                        xs = np.linspace(-fx * lim[0], fx * lim[0], nx)
                        xs = (xs[:-1] + xs[1:]) / 2
                    else:
                        xs = np.linspace(-fx * lim[0], fx * lim[0], k) if k > 1 else np.zeros(1)
                    pts += [(x, y) for x in xs]
                yield count, np.array(pts)


def propose_layout(room: Room, camera: CameraParams | None = None, rings: int | None = 3,
                   radii: tuple[float, ...] | None = None, config: LayoutConfig | None = None,
                   time_limit: float | None = None, progress=None) -> Layout:
    """Propose beacon positions and codes for ``room``.

    ``rings=None`` picks the fewest disks per beacon (from ``RING_COUNTS``) whose
    codes can repeat far enough apart. ``time_limit`` [s]: stop searching then and
    return the best layout found so far that meets the guarantees (raise
    :class:`LayoutTimeLimit` when none does yet). ``progress``: a callable that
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
    if rings is None and radii is not None:
        rings = len(tuple(radii))
    if rings is None:
        r = RING_COUNTS[0]
        while True:
            try:
                return _propose(room, camera, r, None if radii is None else radii, config, deadline, progress)
            except TooFewCodes as exc:
                if exc.rings_needed > RING_COUNTS[-1] or r == RING_COUNTS[-1]:
                    raise
                r = max(r + 1, exc.rings_needed)
    return _propose(room, camera, rings, radii, config, deadline, progress)


def _propose(room, camera, rings, radii, config, deadline, progress) -> Layout:
    """:func:`propose_layout` for one ring count, until ``deadline`` (``time.monotonic()`` [s])."""
    say = progress or (lambda text: None)
    camera = camera or CameraParams()
    config = config or LayoutConfig()
    default = default_radii(rings)  # validates rings
    radii = tuple(radii) if radii is not None else default
    if len(radii) != rings:
        raise ValueError(f"radii: {rings} rings need {rings} radii, got {list(radii)}")
    codes_all = valid_codes(rings)
    Beacon(codes_all[0], 0.0, 0.0, radii)  # validates the radii
    base = World(room=room, beacons=(), camera=camera)
    cam = Camera.from_params(camera)
    view = _view(room, cam, radii[0], config.border_px)
    design = pose_grid(base, config.step, config.headings, config.margin)[3].reshape(-1, 3)
    check = pose_grid(base, config.check_step, config.check_headings, config.margin)[3].reshape(-1, 3)
    lim = np.array([room.length / 2 - radii[0], room.width / 2 - radii[0]])
    problem = _Problem(view, design, config.min_spread, code_reuse_spacing(room, camera) + radii[0],
                       len(codes_all), lim, cam.K[0, 0] / (room.height - camera.mount_height), _min_gap(radii),
                       deadline)
    say(f"{rings} rings: regular lattice")
    rng = np.random.default_rng(config.seed)
    sigma0 = min(room.length, room.width, 2 * (room.height - camera.mount_height)) / 3

    lattice = None
    fit = int((2 * lim[0] / problem.min_gap + 1) * (2 * lim[1] / problem.min_gap + 1) * 1.2) + 1
    for count, xy in _lattices(room, radii[0], min(config.max_beacons, fit)):
        if time.monotonic() > deadline:
            raise LayoutTimeLimit("the time limit passed while searching the regular lattice; no layout yet")
        if count < 3 or _closest(xy) < problem.min_gap:
            continue
        state = _State(problem, xy, np.zeros(len(xy), dtype=int))
        if state.good().all():
            lattice = state
            break
    if lattice is None:
        raise ValueError(
            f"no lattice of up to {config.max_beacons} beacons gives three usable beacons at every pose of "
            f"the {room.length} x {room.width} m room; the camera sees too little of the ceiling "
            f"({room.height - camera.mount_height:g} m away) - widen hfov or raise the ceiling"
        )
    say(f"{rings} rings: {len(lattice.xy)}-beacon lattice; assigning codes")
    state = _State(problem, lattice.xy, _assign_codes(problem, lattice.xy))
    if state._conflicts():
        state = _optimise(state, rng, config.iterations, sigma0)
        if state._conflicts():
            needed = int(_assign_codes(replace(problem, n_codes=len(lattice.xy)), lattice.xy, balanced=False).max()) + 1
            rings_needed = next(n for n in range(rings, 64) if 3 * 2 ** (n - 1) >= needed)
            if time.monotonic() > deadline:
                raise LayoutTimeLimit("the time limit passed while separating equal codes; no layout yet")
            raise TooFewCodes(
                f"the {room.length:g} x {room.width:g} m room needs about {len(lattice.xy)} beacons, and a code may "
                f"repeat only {problem.reuse:.2f} m apart (camera footprint diagonal on the ceiling plus the disk "
                f"radius): {len(codes_all)} codes of {rings} rings are too few, about {needed} are needed; "
                f"use --rings {rings_needed}", rings_needed
            )
    say(f"{rings} rings: covering the check grid")
    state, problem = _robust(state, problem, check, rng, config, sigma0, grow=True)
    if state is None:
        if time.monotonic() > deadline:
            raise LayoutTimeLimit("the time limit passed before a layout covered every pose of the check grid")
        raise ValueError(
            f"could not cover the check grid of the {room.length:g} x {room.width:g} m room with codes that repeat "
            f"only more than {problem.reuse:.2f} m apart ({len(codes_all)} codes); use more rings (--rings) "
            "or more --iterations"
        )
    best = state
    while len(best.xy) > 3 and time.monotonic() <= deadline:
        say(f"{rings} rings: {len(best.xy)} beacons cover every pose; trying one fewer")
        found = None
        scores = [best.without(i).score for i in range(len(best.xy))]
        for i in sorted(range(len(scores)), key=scores.__getitem__)[: config.attempts]:
            trial = _optimise(best.without(i), rng, config.iterations, sigma0)
            if trial.score[0] == 0:
                trial, trial_problem = _robust(trial, problem, check, rng, config, sigma0, grow=False)
                if trial is not None:
                    found = trial, trial_problem
                    break
        if found is None:
            break
        best, problem = found
    say(f"{rings} rings: {len(best.xy)} beacons; checking that every view is unique")
    return _finish(best, base, radii, codes_all, len(lattice.xy), config)


def _robust(state, problem, check, rng, config, sigma0, grow: bool, rounds: int = 10):
    """Repair ``state`` until it covers both the design poses and the check grid; None when it cannot."""
    for _ in range(rounds):
        state = _optimise(state, rng, config.iterations, sigma0)
        grown = 0
        while (state.score[0] != 0 and grow and not state._conflicts() and grown < max(2, len(state.xy) // 5)
               and len(state.xy) < config.max_beacons):
            grown += 1
            bad = np.flatnonzero(~state.good())
            spot = problem.poses[bad[0], :2] if len(bad) else rng.uniform(-problem.lim, problem.lim)
            bigger = _State(problem, np.vstack([state.xy, _clip(problem, spot)]), np.append(state.codes, 0))
            state = _optimise(bigger.moved(len(bigger.xy) - 1, bigger.xy[-1], _best_code(bigger, len(bigger.xy) - 1)),
                              rng, config.iterations, sigma0)
        if state.score[0] != 0:
            return None, problem
        good = _State(replace(problem, poses=check), state.xy, state.codes).good()
        if good.all():
            return state, problem
        missed = check[~good]
        problem = replace(problem, poses=np.vstack([problem.poses, missed[:: max(1, len(missed) // 5000)]]))
        state = state.with_poses(problem)
    return None, problem


def _finish(state: _State, base: World, radii, codes_all, lattice_beacons: int, config: LayoutConfig) -> Layout:
    order = np.lexsort((np.round(state.xy[:, 1], 6), np.round(state.xy[:, 0], 6)))
    xy, codes = np.round(state.xy[order], 3), state.codes[order]
    if len(xy) <= len(codes_all):  # each beacon its own code, in map order
        codes = np.arange(len(xy))
    else:  # a balanced colouring when it has no conflicts, else the search's codes
        problem = state.p
        balanced = _assign_codes(problem, xy)
        d = np.hypot(*(xy[:, None, :] - xy[None, :, :]).transpose(2, 0, 1))
        if not np.triu((balanced[:, None] == balanced[None, :]) & (d <= problem.reuse), 1).any():
            codes = balanced
    beacons = tuple(Beacon(codes_all[c], float(x) + 0.0, float(y) + 0.0, radii) for c, (x, y) in zip(codes, xy))
    world = World(room=base.room, beacons=beacons, camera=base.camera, robot=base.robot)
    # codes only move to codes no neighbour within the reuse distance has: coverage is unchanged
    world, views = make_views_unique(world, step=max(config.check_step, 0.25), headings=8, margin=config.margin,
                                     seed=config.seed)
    cov = coverage(world, config.check_step, config.check_headings, config.margin, min_spread=config.min_spread)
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


# --------------------------------------------------------------------------- plots


def draw_layout(ax, world: World, labels: bool = True) -> None:
    """Draw the room outline and its beacons (outer disk, coloured by outer ring) on a matplotlib axis [m]."""
    from matplotlib.patches import Circle, Rectangle

    colours = {"1": "red", "2": "green", "3": "blue"}
    L, W = world.room.length, world.room.width
    ax.add_patch(Rectangle((-L / 2, -W / 2), L, W, fill=False, edgecolor="black", linewidth=1.2))
    for b in world.beacons:
        for r, c in zip(b.radii, b.code):
            ax.add_patch(Circle((b.x, b.y), r, facecolor=colours[c], edgecolor="black", linewidth=0.3))
        if labels:
            ax.annotate(b.code, (b.x, b.y + b.outer_radius), ha="center", va="bottom", fontsize=6)
    ax.set_xlim(-L / 2 - 0.1, L / 2 + 0.1)
    ax.set_ylim(-W / 2 - 0.1, W / 2 + 0.1)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")


def plot_layout(layout: Layout, path) -> None:
    """Save one figure: the layout over its map of the fewest beacons in view at any heading."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cov = layout.coverage
    worst = cov.counts.min(axis=2)
    fig, ax = plt.subplots(figsize=(8, 8 * layout.world.room.width / layout.world.room.length + 1.2))
    dx = cov.xs[1] - cov.xs[0] if len(cov.xs) > 1 else 0.1
    dy = cov.ys[1] - cov.ys[0] if len(cov.ys) > 1 else 0.1
    im = ax.imshow(worst.T, origin="lower", cmap="viridis", vmin=0,
                   extent=(cov.xs[0] - dx / 2, cov.xs[-1] + dx / 2, cov.ys[0] - dy / 2, cov.ys[-1] + dy / 2))
    bad = ~cov.good.all(axis=2)
    if bad.any():
        X, Y = np.meshgrid(cov.xs, cov.ys, indexing="ij")
        ax.plot(X[bad], Y[bad], "x", color="white", markersize=3, label="< 3 usable beacons")
        ax.legend(loc="upper right", fontsize=7)
    draw_layout(ax, layout.world)
    fig.colorbar(im, ax=ax, label="fewest complete beacons in view (any heading)", shrink=0.8)
    s = layout.summary()
    ax.set_title(f"{s['beacons']} beacons ({s['distinct_codes']} codes); "
                 f"{100 * s['fraction_at_least_3']:.1f}% of poses covered")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
