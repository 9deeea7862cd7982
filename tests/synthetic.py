"""Synthetic beacon detections from exact geometry, for testing localization without images.

``true_camera`` is the camera as it really sits (e.g. ``camera.with_tilt((1, -2))``);
the localizer is then given the nominal ``camera`` and must measure the difference.
"""

from __future__ import annotations

import math

import numpy as np

from omniloc.vision.detection import Detection


def synthetic_detections(
    world,
    pose,
    camera,
    true_camera=None,
    *,
    pixel_std: float = 0.0,
    range_std: float = 0.0,
    normal_std: float = 0.0,
    rng: np.random.Generator | None = None,
    with_range: bool = True,
    with_normal: bool = True,
    full_only: bool = True,
) -> list[Detection]:
    """Detections of every beacon the true camera sees at robot ``pose``.

    Parameters
    ----------
    world : World
    pose : (x, y, theta) [m, m, rad]
    camera : Camera
        Intrinsics used for projection (the nominal camera).
    true_camera : Camera, optional
        The camera as mounted (default: ``camera``).
    pixel_std : float
        Gaussian noise on u, v [pixels].
    range_std : float
        Gaussian noise on the range [m].
    normal_std : float
        Gaussian noise on each component of the ceiling normal before normalising [rad].
    rng : numpy.random.Generator
        Required when any noise is non-zero.
    with_range, with_normal : bool
        Report point_camera/range_m and normal_camera (else None).
    full_only : bool
        Only beacons whose outer disk lies fully inside the image.
    """
    cam = camera if true_camera is None else true_camera
    if (pixel_std or range_std or normal_std) and rng is None:
        raise ValueError("rng: a Generator is needed for noise")
    T = cam.T_world_camera(pose)
    R, t = T[:3, :3], T[:3, 3]
    K = cam.K
    up_c = R.T @ np.array([0.0, 0.0, 1.0])
    out = []
    for b in world.beacons:
        pw = np.array([b.x, b.y, world.room.height])
        pc = R.T @ (pw - t)
        if pc[2] <= 0:
            continue
        u, v = (K @ pc)[:2] / pc[2]
        r_px = b.outer_radius * K[0, 0] / pc[2]
        margin = r_px + 1.0 if full_only else 0.0
        if not (margin - 0.5 <= u <= cam.width - 0.5 - margin and margin - 0.5 <= v <= cam.height - 0.5 - margin):
            continue
        if pixel_std:
            u += rng.normal(0, pixel_std)
            v += rng.normal(0, pixel_std)
        ray = np.linalg.solve(K, np.array([u, v, 1.0]))
        bearing = ray / np.linalg.norm(ray)
        rng_m = float(np.linalg.norm(pc))
        if range_std:
            rng_m += float(rng.normal(0, range_std))
        point = bearing * rng_m
        n = up_c.copy()
        if normal_std:
            n = n + rng.normal(0, normal_std, 3)
            n /= np.linalg.norm(n)
        out.append(
            Detection(
                code=b.code,
                u=float(u),
                v=float(v),
                radii_px=tuple(float(r * K[0, 0] / pc[2]) for r in b.radii),
                bearing=tuple(float(c) for c in bearing),
                point_camera=tuple(float(c) for c in point) if with_range else None,
                range_m=rng_m if with_range else None,
                normal_camera=tuple(float(c) for c in n) if with_normal else None,
                n_pixels=int(math.pi * r_px**2),
            )
        )
    return out


def camera_cast(rgb, gains=(1.0, 1.0, 1.0), exposure: float = 1.0, noise_sd: float = 0.0,
                rng: np.random.Generator | None = None) -> np.ndarray:
    """``rgb`` as a camera with another white balance and exposure would give it.

    Each channel is multiplied by ``exposure * gains[c]`` [dimensionless], then
    Gaussian noise of ``noise_sd`` [8-bit levels] is added (sensor noise, which a
    lower exposure does not scale down), and the result is rounded and clipped to
    0..255, as a sensor saturates.
    """
    out = np.asarray(rgb, dtype=np.float64) * (float(exposure) * np.asarray(gains, dtype=np.float64))
    if noise_sd:
        if rng is None:
            raise ValueError("rng: a Generator is needed for noise")
        out = out + rng.normal(0.0, noise_sd, out.shape)
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)


def score_detections(detections, uv, codes, visible, tol_px: float = 2.0) -> tuple[int, int, int]:
    """(found, expected, wrong) of one frame's ``detections`` against its beacons.

    ``uv`` (n, 2): each beacon's true image centre [pixels]; ``codes``: its code;
    ``visible`` (n,) bool: whether it is wholly in view. A detection is the
    nearest beacon when within ``tol_px`` of its centre with its code, else wrong;
    found and expected count the visible beacons only.
    """
    matched = np.zeros(len(codes), bool)
    wrong = 0
    for d in detections:
        dist = np.hypot(uv[:, 0] - d.u, uv[:, 1] - d.v)
        i = int(np.argmin(dist))
        if dist[i] > tol_px or codes[i] != d.code:
            wrong += 1
        else:
            matched[i] = True
    return int((matched & visible).sum()), int(visible.sum()), wrong
