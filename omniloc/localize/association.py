"""Which map beacon each detected beacon is: data association through an index of the map by code.

A detection knows its code and its position in the (levelled) robot frame; a
map beacon its code and its position in the world. When every code in view is
on one map beacon the association is immediate. When codes repeat (large maps
reuse them out of each other's view), every pair of detections proposes poses
from the pairs of map beacons with their codes whose distance matches (within
twice the outlier threshold), and each pose is scored by how many detections
it puts within the threshold of a map beacon with their code.

Cost. Map beacons are looked up per code (:class:`MapIndex`, CSR arrays), so a
frame costs O(n * k^2) for n detections and k beacons per code, independent
of the size of the map for a fixed number of codes in view. Each pair of
detections is tried once, anchor ``a`` with the later detections ``b > a``;
the search stops as soon as no pose not yet found could tie the best: after
the pair (a, a + 1), such a pose lacks a, a + 1 or an earlier anchor, so it
explains at most n - a - 1 detections. The usual frame (every detection
consistent) costs one pair. With a prior, map beacons farther from it than a
detection's reach plus the gate are skipped: the same poses within the gate
are found. :func:`associate` runs the search, the choice between the
hypotheses and the refit in one compiled call.

Poses that agree within twice the threshold are one hypothesis (scored once,
from the first pair that proposes it), so ambiguity is counted in places, not
in pairs; the fix itself is refitted to the chosen place's inliers.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .._jit import njit
from .alignment import align_kernel

__all__ = ["MapIndex", "map_index", "hypotheses", "inliers", "refit", "associate", "Association", "count_rivals",
           "OK", "TOO_MANY", "NO_TWO", "AMBIGUOUS", "UNDECIDED", "MAX_HYPOTHESES"]

#: Distinct poses one frame may propose; more means the map cannot tell them apart anyway.
MAX_HYPOTHESES = 512


class MapIndex(NamedTuple):
    """Map beacons grouped by code, as arrays that numba kernels accept.

    Attributes
    ----------
    xy : ndarray (B, 2)
        Beacon centres in the world [m], map order.
    code_start : ndarray (C + 1,) int64
        Code id ``c`` owns ``code_items[code_start[c]:code_start[c + 1]]``.
    code_items : ndarray (B,) int64
        Map indices grouped by code id, ascending within a code.
    """

    xy: np.ndarray
    code_start: np.ndarray
    code_items: np.ndarray


def map_index(codes, xy) -> tuple[MapIndex, dict]:
    """Group map beacons by code.

    Parameters
    ----------
    codes : sequence of str
        Code of each map beacon, map order.
    xy : array_like (B, 2)
        Beacon centres [m].

    Returns
    -------
    (MapIndex, dict)
        The index and the code id of each code (``code -> int``).
    """
    ids: dict[str, int] = {}
    cid = np.array([ids.setdefault(c, len(ids)) for c in codes], dtype=np.int64)
    order = np.argsort(cid, kind="stable").astype(np.int64)
    start = np.zeros(len(ids) + 1, dtype=np.int64)
    np.cumsum(np.bincount(cid, minlength=len(ids)), out=start[1:])
    xy = np.ascontiguousarray(np.asarray(xy, dtype=np.float64).reshape(-1, 2))
    return MapIndex(xy, start, order), ids


class _Search(NamedTuple):
    """Thresholds and the optional prior of one association search."""

    thr: float  # a detection within this of its map beacon is an inlier [m]
    use_prior: bool
    prior_x: float
    prior_y: float
    gate: float  # poses farther than this from the prior are not looked for [m]


@njit(inner=True)
def _admissible(m, search, j, reach) -> bool:
    """Map beacon j can be seen by a detection ``reach`` [m] from the robot centre at a pose within the gate."""
    if not search.use_prior:
        return True
    dx = m.xy[j, 0] - search.prior_x
    dy = m.xy[j, 1] - search.prior_y
    lim = reach + search.gate + search.thr
    return dx * dx + dy * dy <= lim * lim


@njit
def _score(src, det_code, m, thr, x, y, th, match, resid):
    """Inliers of pose (x, y, th): ``match[i]`` the map beacon of detection i (-1 for none), one
    detection per map beacon (the closer keeps it). Returns (inlier count, summed residual [m])."""
    c = math.cos(th)
    s = math.sin(th)
    n = src.shape[0]
    for i in range(n):
        wx = x + c * src[i, 0] - s * src[i, 1]
        wy = y + s * src[i, 0] + c * src[i, 1]
        best = thr
        match[i] = -1
        cd = det_code[i]
        for k in range(m.code_start[cd], m.code_start[cd + 1]):
            j = m.code_items[k]
            r = math.sqrt((m.xy[j, 0] - wx) ** 2 + (m.xy[j, 1] - wy) ** 2)
            if r <= best:
                best = r
                match[i] = j
        resid[i] = best
    count = 0
    cost = 0.0
    for i in range(n):
        if match[i] < 0:
            continue
        for o in range(n):  # one detection per map beacon: the closer one, then the earlier
            if o != i and match[o] == match[i] and (resid[o] < resid[i] or (resid[o] == resid[i] and o < i)):
                match[i] = -1
                break
        if match[i] >= 0:
            count += 1
            cost += resid[i]
    return count, cost


@njit(inner=True)
def _known(poses, h, x, y, th, tol) -> bool:
    """True when one of the first ``h`` poses agrees with (x, y, th) within ``tol`` [m, rad]."""
    for k in range(h):
        d = abs(th - poses[k, 2])
        d = min(d, 2.0 * math.pi - d)
        if abs(x - poses[k, 0]) <= tol and abs(y - poses[k, 1]) <= tol and d <= tol \
                and math.hypot(x - poses[k, 0], y - poses[k, 1]) <= tol:
            return True
    return False


@njit(inner=True)
def _add(poses, counts, costs, h, x, y, th, count, cost, tol):
    """Put a scored pose into the list, merging it with one that agrees within ``tol``; returns the new length."""
    for k in range(h):
        d = abs(th - poses[k, 2])
        d = min(d, 2.0 * math.pi - d)
        if math.hypot(x - poses[k, 0], y - poses[k, 1]) <= tol and d <= tol:
            if count > counts[k] or (count == counts[k] and cost < costs[k]):
                poses[k, 0], poses[k, 1], poses[k, 2] = x, y, th
                counts[k], costs[k] = count, cost
            return h
    if h == poses.shape[0]:
        return h + 1  # full: the caller reports it
    poses[h, 0], poses[h, 1], poses[h, 2] = x, y, th
    counts[h], costs[h] = count, cost
    return h + 1


@njit
def _hypotheses_kernel(src, det_code, m, search, poses, counts, costs):
    """Fill the scored hypotheses; returns how many (``poses.shape[0] + 1`` when there are too many)."""
    n = src.shape[0]
    thr = search.thr
    match = np.empty(n, dtype=np.int64)
    resid = np.empty(n)
    s2 = np.empty((2, 2))
    q2 = np.empty((2, 2))
    w2 = np.ones(2)
    h = 0
    best = 0
    for a in range(n):
        if n - a < max(best, 2):  # every pose not found yet has fewer inliers than the best
            break
        reach_a = math.hypot(src[a, 0], src[a, 1])
        for b in range(a + 1, n):  # the pairs (b, a) with b < a were proposed from anchor b
            if b > a + 1 and n - a - 1 < max(best, 2):
                # a pose not found yet lacks a or a + 1 (the pair (a, a + 1) would have proposed it), and
                # every earlier anchor: it has at most n - a - 1 inliers
                return h
            d_s = math.hypot(src[b, 0] - src[a, 0], src[b, 1] - src[a, 1])
            lo2 = max(d_s - 2.0 * thr, 0.0) ** 2
            hi2 = (d_s + 2.0 * thr) ** 2
            reach_b = math.hypot(src[b, 0], src[b, 1])
            for ka in range(m.code_start[det_code[a]], m.code_start[det_code[a] + 1]):
                ja = m.code_items[ka]
                if not _admissible(m, search, ja, reach_a):
                    continue
                for kb in range(m.code_start[det_code[b]], m.code_start[det_code[b] + 1]):
                    jb = m.code_items[kb]
                    if jb == ja or not _admissible(m, search, jb, reach_b):
                        continue
                    d2 = (m.xy[jb, 0] - m.xy[ja, 0]) ** 2 + (m.xy[jb, 1] - m.xy[ja, 1]) ** 2
                    if d2 < lo2 or d2 > hi2:  # the distances differ by more than twice the threshold
                        continue
                    s2[0, 0], s2[0, 1], s2[1, 0], s2[1, 1] = src[a, 0], src[a, 1], src[b, 0], src[b, 1]
                    q2[0, 0], q2[0, 1], q2[1, 0], q2[1, 1] = m.xy[ja, 0], m.xy[ja, 1], m.xy[jb, 0], m.xy[jb, 1]
                    x, y, th, spread, scale2 = align_kernel(s2, q2, w2)
                    if not spread > 1e-24 * scale2:
                        continue
                    if _known(poses, h, x, y, th, 2.0 * thr):  # a place already scored from another pair
                        continue
                    count, cost = _score(src, det_code, m, thr, x, y, th, match, resid)
                    h = _add(poses, counts, costs, h, x, y, th, count, cost, 2.0 * thr)
                    if h > poses.shape[0]:
                        return h
                    best = max(best, count)
    return h


def hypotheses(src, det_code, index: MapIndex, thr: float, prior=None, gate: float = math.inf):
    """Scored candidate poses for detections at ``src`` (levelled robot frame) with code ids ``det_code``.

    Parameters
    ----------
    src : ndarray (n, 2)
        Detected beacon centres in the levelled robot frame [m].
    det_code : ndarray (n,) int64
        Code id of each detection (from :func:`map_index`).
    index : MapIndex
    thr : float
        Inlier threshold [m].
    prior : array_like (3,), optional
        Expected pose (x, y, theta) [m, m, rad]; only poses within ``gate`` of it are looked for.
    gate : float
        Distance from the prior [m].

    Returns
    -------
    (poses (H, 3), inlier counts (H,), summed residuals (H,)) or None when there are
    more than ``MAX_HYPOTHESES`` distinct candidate poses.
    """
    poses = np.empty((MAX_HYPOTHESES, 3))
    counts = np.empty(MAX_HYPOTHESES, dtype=np.int64)
    costs = np.empty(MAX_HYPOTHESES)
    if prior is None:
        search = _Search(float(thr), False, 0.0, 0.0, math.inf)
    else:
        search = _Search(float(thr), True, float(prior[0]), float(prior[1]), float(gate))
    h = _hypotheses_kernel(np.ascontiguousarray(src, dtype=np.float64), np.ascontiguousarray(det_code, dtype=np.int64),
                           index, search, poses, counts, costs)
    if h > MAX_HYPOTHESES:
        return None
    return poses[:h], counts[:h], costs[:h]


def inliers(src, det_code, index: MapIndex, thr: float, pose):
    """Detections within ``thr`` [m] of a map beacon with their code under ``pose`` (one per map beacon).

    Returns
    -------
    (sel, mapi, cost)
        Detection indices (ascending), their map beacons, summed residual [m].
    """
    n = len(src)
    match = np.empty(n, dtype=np.int64)
    resid = np.empty(n)
    _, cost = _score(np.ascontiguousarray(src, dtype=np.float64), np.ascontiguousarray(det_code, dtype=np.int64),
                     index, float(thr), float(pose[0]), float(pose[1]), float(pose[2]), match, resid)
    sel = np.flatnonzero(match >= 0)
    return sel, match[sel], float(cost)


@njit(inner=True)
def _align_matched(src, m, match, s, q, w) -> tuple:
    """Alignment of the matched detections (``match[i] >= 0``) onto their map beacons:
    (count, x, y, theta, ok); ok False when fewer than two or their points coincide."""
    n = 0
    for i in range(src.shape[0]):
        if match[i] >= 0:
            s[n, 0], s[n, 1] = src[i, 0], src[i, 1]
            q[n, 0], q[n, 1] = m.xy[match[i], 0], m.xy[match[i], 1]
            n += 1
    if n < 2:
        return n, 0.0, 0.0, 0.0, False
    x, y, th, spread, scale2 = align_kernel(s[:n], q[:n], w[:n])
    return n, x, y, th, spread > 1e-24 * scale2


@njit
def _refit_kernel(src, det_code, m, thr, pose, match):
    """Inliers at ``pose``, the pose refitted to them, once more with the refitted pose when that keeps
    as many. ``match`` receives the final map beacon per detection; returns (count, x, y, theta, ok)."""
    n = src.shape[0]
    resid = np.empty(n)
    match2 = np.empty(n, dtype=np.int64)
    s = np.empty((n, 2))
    q = np.empty((n, 2))
    w = np.ones(n)
    _score(src, det_code, m, thr, pose[0], pose[1], pose[2], match, resid)
    count, x, y, th, ok = _align_matched(src, m, match, s, q, w)
    if not ok:
        return count, x, y, th, False
    count2, _ = _score(src, det_code, m, thr, x, y, th, match2, resid)
    if count2 >= count and count2 >= 2:
        count2, x2, y2, th2, ok2 = _align_matched(src, m, match2, s, q, w)
        if ok2:
            match[:] = match2
            return count2, x2, y2, th2, True
    return count, x, y, th, True


def refit(src, det_code, index: MapIndex, thr: float, pose):
    """Refine a candidate pose: its inliers (as :func:`inliers`), the rigid fit to them, and once more
    from the refitted pose when that keeps at least as many inliers (two or more).

    Parameters
    ----------
    src : ndarray (n, 2)
        Detected beacon centres in the levelled robot frame [m].
    det_code : ndarray (n,) int64
        Code id of each detection.
    index : MapIndex
    thr : float
        Inlier threshold [m].
    pose : array_like (3,)
        Candidate pose (x, y, theta) [m, m, rad].

    Returns
    -------
    (sel, mapi, pose) or None
        Inlier detection indices (ascending), their map beacons and the refitted
        pose (3,); None when fewer than two inliers or their points coincide.
    """
    src = np.ascontiguousarray(src, dtype=np.float64)
    match = np.empty(len(src), dtype=np.int64)
    count, x, y, th, ok = _refit_kernel(src, np.ascontiguousarray(det_code, dtype=np.int64), index, float(thr),
                                        np.asarray(pose, dtype=np.float64), match)
    if not ok or count < 2:
        return None
    sel = np.flatnonzero(match >= 0)
    return sel, match[sel], np.array([x, y, th])


# outcomes of :func:`associate`
OK, TOO_MANY, NO_TWO, AMBIGUOUS, UNDECIDED = 0, 1, 2, 3, 4


class Association(NamedTuple):
    """Result of :func:`associate`.

    Attributes
    ----------
    status : int
        ``OK``; ``TOO_MANY`` (more than ``MAX_HYPOTHESES`` distinct poses fit);
        ``NO_TWO`` (no two detections agree with the map); ``AMBIGUOUS`` (places
        that fit equally well and no prior); ``UNDECIDED`` (the prior does not
        pick one of them).
    sel : ndarray of int
        Inlier detections (ascending); empty unless OK.
    mapi : ndarray of int
        Their map beacons.
    pose : ndarray (3,)
        Pose (x, y, theta) [m, m, rad] refitted to the inliers (NaN unless OK).
    best : int
        Inliers of the best hypothesis (0 when none).
    places : int
        Different poses that fit ``best`` detections equally well (AMBIGUOUS, UNDECIDED).
    """

    status: int
    sel: np.ndarray
    mapi: np.ndarray
    pose: np.ndarray
    best: int
    places: int


@njit(inner=True)
def _angle_gap(a, b) -> float:
    """|a - b| wrapped to [0, pi] [rad]."""
    d = abs(a - b) % (2.0 * math.pi)
    return min(d, 2.0 * math.pi - d)


@njit(inner=True)
def _differ(poses, a, b, tol) -> bool:
    """Hypotheses a and b put the robot in clearly different places (farther than ``tol`` [m, rad])."""
    return math.hypot(poses[a, 0] - poses[b, 0], poses[a, 1] - poses[b, 1]) > tol \
        or _angle_gap(poses[a, 2], poses[b, 2]) > tol


@njit(inner=True)
def _choose_kernel(poses, counts, costs, h, search, has_prior):
    """The hypothesis with most inliers (least residual among equals, the earlier on ties); a prior
    decides between places that fit equally well. Returns (index, status, places)."""
    best_n = 0
    for k in range(h):
        best_n = max(best_n, counts[k])
    best = -1
    for k in range(h):
        if counts[k] == best_n and (best < 0 or costs[k] < costs[best]):
            best = k
    tol = 2.0 * search.thr
    places = 1
    for k in range(h):
        if counts[k] == best_n and k != best and _differ(poses, k, best, tol):
            places += 1
    if places == 1:
        return best, OK, 1
    if not has_prior:
        return best, AMBIGUOUS, places
    # the top hypothesis nearest the prior (in the order of least residual), no other top one within the gate
    near = -1
    near_d = math.inf
    order = np.empty(h, dtype=np.int64)
    m = 0
    for k in range(h):
        if counts[k] == best_n:
            order[m] = k
            m += 1
    order = order[:m][np.argsort(costs[order[:m]], kind="mergesort")]
    for k in order:
        d = math.hypot(poses[k, 0] - search.prior_x, poses[k, 1] - search.prior_y)
        if d < near_d:
            near, near_d = k, d
    if near_d > search.gate:
        return near, UNDECIDED, places
    for k in order:
        d = math.hypot(poses[k, 0] - search.prior_x, poses[k, 1] - search.prior_y)
        if d <= search.gate and _differ(poses, k, near, tol):
            return near, UNDECIDED, places
    return near, OK, places


@njit
def _associate_kernel(src, det_code, m, search, poses, counts, costs, match, out_pose):
    """Hypotheses (those within the prior's gate first, the whole map when they do not explain every
    detection), the choice between them and the refit; returns (status, best inliers, places)."""
    n = src.shape[0]
    h = -1
    if search.use_prior:
        h = _hypotheses_kernel(src, det_code, m, search, poses, counts, costs)
        if h <= poses.shape[0] and (h == 0 or counts[:h].max() < n):
            h = -1
        elif h > poses.shape[0]:
            h = -1
    if h < 0:
        free = _Search(search.thr, False, 0.0, 0.0, math.inf)
        h = _hypotheses_kernel(src, det_code, m, free, poses, counts, costs)
    if h > poses.shape[0]:
        return TOO_MANY, 0, 0
    if h == 0 or counts[:h].max() < 2:
        return NO_TWO, 0 if h == 0 else counts[:h].max(), 0
    k, status, places = _choose_kernel(poses, counts, costs, h, search, search.use_prior)
    best_n = counts[k]
    if status != OK:
        return status, best_n, places
    count, x, y, th, ok = _refit_kernel(src, det_code, m, search.thr, poses[k], match)
    if not ok or count < 2:
        return NO_TWO, best_n, 0
    out_pose[0], out_pose[1], out_pose[2] = x, y, th
    return OK, best_n, places


def associate(src, det_code, index: MapIndex, thr: float, prior=None, gate: float = math.inf) -> Association:
    """Which map beacon each detection is, and the pose that says so, in one compiled pass.

    The hypotheses of :func:`hypotheses` (with a prior: those within ``gate``
    of it first, the whole map when they do not explain every detection); the
    one with most inliers, least residual among equals; a prior decides between
    places that fit equally well; the pose refitted as :func:`refit` does.

    Parameters
    ----------
    src : ndarray (n, 2)
        Detected beacon centres in the levelled robot frame [m].
    det_code : ndarray (n,) int64
        Code id of each detection (from :func:`map_index`).
    index : MapIndex
    thr : float
        Inlier threshold [m].
    prior : array_like (3,), optional
        Expected pose (x, y, theta) [m, m, rad].
    gate : float
        How far from the prior [m] a pose may be.

    Returns
    -------
    Association
    """
    src = np.ascontiguousarray(src, dtype=np.float64)
    poses = np.empty((MAX_HYPOTHESES, 3))
    counts = np.empty(MAX_HYPOTHESES, dtype=np.int64)
    costs = np.empty(MAX_HYPOTHESES)
    match = np.full(len(src), -1, dtype=np.int64)
    pose = np.full(3, np.nan)
    if prior is None:
        search = _Search(float(thr), False, 0.0, 0.0, math.inf)
    else:
        search = _Search(float(thr), True, float(prior[0]), float(prior[1]), float(gate))
    status, best, places = _associate_kernel(src, np.ascontiguousarray(det_code, dtype=np.int64), index, search,
                                             poses, counts, costs, match, pose)
    sel = np.flatnonzero(match >= 0) if status == OK else np.zeros(0, dtype=np.int64)
    return Association(int(status), sel, match[sel], pose, int(best), int(places))


@njit
def _rivals_kernel(members, m, det_code_of, thr, pos_tol, ang_tol, out):
    """For each row of ``members`` (map indices of beacons seen together): how many other places of
    the map show the same codes at the same relative positions (poses farther than ``pos_tol`` [m]
    or ``ang_tol`` [rad] from the true one that explain every member within ``thr`` [m])."""
    k = members.shape[1]
    poses = np.empty((MAX_HYPOTHESES, 3))
    counts = np.empty(MAX_HYPOTHESES, dtype=np.int64)
    costs = np.empty(MAX_HYPOTHESES)
    src = np.empty((k, 2))
    det = np.empty(k, dtype=np.int64)
    search = _Search(thr, False, 0.0, 0.0, math.inf)
    for r in range(members.shape[0]):
        for i in range(k):
            j = members[r, i]
            src[i, 0] = m.xy[j, 0]  # the members in the world frame: the true pose is the identity
            src[i, 1] = m.xy[j, 1]
            det[i] = det_code_of[j]
        h = _hypotheses_kernel(src, det, m, search, poses, counts, costs)
        if h > MAX_HYPOTHESES:
            out[r] = MAX_HYPOTHESES
            continue
        n = 0
        for q in range(h):
            d = abs(poses[q, 2])
            if counts[q] == k and (math.hypot(poses[q, 0], poses[q, 1]) > pos_tol or min(d, 2 * math.pi - d) > ang_tol):
                n += 1
        out[r] = n


def count_rivals(members, codes, xy, thr: float = 0.01, pos_tol: float = 0.05, ang_tol: float = math.radians(2)):
    """Other places of the map that show the same view as each set of beacons.

    Parameters
    ----------
    members : array_like (S, k) of int
        Each row: map indices of k >= 2 beacons seen together.
    codes : sequence of str
        Code of every map beacon.
    xy : array_like (B, 2)
        Map beacon centres [m].
    thr : float
        How close [m] a beacon must be to explain a seen one (the localizer's outlier threshold).
    pos_tol, ang_tol : float
        A place counts as another one when its pose differs by more than these [m], [rad].

    Returns
    -------
    ndarray (S,) of int
        Rival places per row (0: the view identifies the pose).
    """
    index, ids = map_index(codes, xy)
    code_of = np.array([ids[c] for c in codes], dtype=np.int64)
    members = np.ascontiguousarray(np.asarray(members, dtype=np.int64).reshape(len(members), -1))
    out = np.zeros(len(members), dtype=np.int64)
    if len(members):
        _rivals_kernel(members, index, code_of, float(thr), float(pos_tol), float(ang_tol), out)
    return out
