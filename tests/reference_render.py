"""A slow, plain reference ray-caster for testing omniloc.render (obvious loops, one ray per sample).

Model (the same as the renderer's): the ray through a pixel's centre (through
the camera's lens distortion, undistorted by plain fixed-point iteration) decides
the surface and the planar depth; on the ceiling the colour is the average of the ceiling
texture (grey, or the smallest beacon disk that contains the point) over
``samples x samples`` rays spread evenly over the pixel, each intersected with
the ceiling plane.
"""

from __future__ import annotations

import math

import numpy as np

from omniloc.geometry.camera import Camera
from omniloc.render.renderer import CEILING_RGB, DISK_RGB, END_WALL_RGB, FLOOR_RGB, SIDE_WALL_RGB

FACE_NAMES = ("x-", "x+", "y-", "y+", "floor", "ceiling")
FACE_RGB = (END_WALL_RGB, END_WALL_RGB, SIDE_WALL_RGB, SIDE_WALL_RGB, FLOOR_RGB, CEILING_RGB)


def undistort_fixed_point(xd, yd, lens, iterations=500):
    """Undistorted normalized (x, y) of distorted (xd, yd): OpenCV's fixed-point iteration, run to convergence.

    x = (xd - tangential(x, y)) / radial(x, y), repeated until it stops moving
    (an algorithm independent of omniloc's Newton solver).
    """
    k1, k2, p1, p2, k3 = lens
    x, y = xd, yd
    for _ in range(iterations):
        r2 = x * x + y * y
        radial = 1 + k1 * r2 + k2 * r2**2 + k3 * r2**3
        dx = 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
        dy = p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
        nx, ny = (xd - dx) / radial, (yd - dy) / radial
        if abs(nx - x) < 1e-15 and abs(ny - y) < 1e-15:
            return nx, ny
        x, y = nx, ny
    raise AssertionError(f"reference undistortion did not converge at ({xd}, {yd}) for lens {lens}")


def ray_direction(R, K, u, v, lens=(0.0, 0.0, 0.0, 0.0, 0.0)):
    """World direction of the ray through pixel (u, v) of a camera with distortion ``lens``; its camera z is 1."""
    fx, fy, cx, cy = K[0][0], K[1][1], K[0][2], K[1][2]
    xc = (u - cx) / fx
    yc = (v - cy) / fy
    if any(lens):
        xc, yc = undistort_fixed_point(xc, yc, lens)
    return [R[i][0] * xc + R[i][1] * yc + R[i][2] for i in range(3)]


def exit_face(origin, d, room):
    """(face index, t) where the ray origin + t d leaves the room's box."""
    lo = (-room.length / 2, -room.width / 2, 0.0)
    hi = (room.length / 2, room.width / 2, room.height)
    best_t = math.inf
    best_face = None
    for axis in range(3):
        if d[axis] > 0:
            t = (hi[axis] - origin[axis]) / d[axis]
            face = 2 * axis + 1
        elif d[axis] < 0:
            t = (lo[axis] - origin[axis]) / d[axis]
            face = 2 * axis
        else:
            continue
        if t < best_t:
            best_t, best_face = t, face
    return best_face, best_t


def ceiling_colour(x, y, beacons):
    """Colour of the ceiling at (x, y): the smallest disk that contains the point, else grey."""
    colour = CEILING_RGB
    smallest = math.inf
    for b in beacons:
        r = math.hypot(x - b.x, y - b.y)
        for radius, digit in zip(b.radii, b.colours):
            if r <= radius and radius < smallest:
                smallest = radius
                colour = DISK_RGB[digit]
    return colour


def reference_render(world, pose, camera: Camera | None = None, samples: int = 8):
    """Render with plain Python loops.

    Returns
    -------
    rgb : ndarray (H, W, 3) float
        Average colour of the samples (not rounded).
    depth : ndarray (H, W) float
        Planar depth of the pixel-centre ray [m].
    face : ndarray (H, W) int
        Face of the pixel-centre ray (index into FACE_NAMES).
    """
    camera = camera or Camera.from_params(world.camera)
    T = camera.T_world_camera(pose)
    R = T[:3, :3].tolist()
    origin = T[:3, 3].tolist()
    K = camera.K.tolist()
    lens = tuple(camera.distortion)
    room = world.room
    H, W = camera.height, camera.width
    rgb = np.zeros((H, W, 3))
    depth = np.zeros((H, W))
    faces = np.zeros((H, W), dtype=int)
    offsets = [(i + 0.5) / samples - 0.5 for i in range(samples)]
    for v in range(H):
        for u in range(W):
            d = ray_direction(R, K, u, v, lens)
            face, t = exit_face(origin, d, room)
            depth[v, u] = t
            faces[v, u] = face
            if face != 5:
                rgb[v, u] = FACE_RGB[face]
                continue
            total = [0.0, 0.0, 0.0]
            for dv in offsets:
                for du in offsets:
                    ds = ray_direction(R, K, u + du, v + dv, lens)
                    ts = (room.height - origin[2]) / ds[2]
                    colour = ceiling_colour(origin[0] + ts * ds[0], origin[1] + ts * ds[1], world.beacons)
                    for k in range(3):
                        total[k] += colour[k]
            rgb[v, u] = [c / samples**2 for c in total]
    return rgb, depth, faces


def _undistort_np(xd, yd, lens, iterations=300):
    """Arrays: OpenCV's fixed-point undistortion (see undistort_fixed_point), run until nothing moves."""
    k1, k2, p1, p2, k3 = lens
    x, y = xd.copy(), yd.copy()
    for _ in range(iterations):
        r2 = x * x + y * y
        radial = 1 + k1 * r2 + k2 * r2**2 + k3 * r2**3
        nx = (xd - (2 * p1 * x * y + p2 * (r2 + 2 * x * x))) / radial
        ny = (yd - (p1 * (r2 + 2 * y * y) + 2 * p2 * x * y)) / radial
        moved = max(np.abs(nx - x).max(), np.abs(ny - y).max())
        x, y = nx, ny
        if moved < 1e-14:
            return x, y
    raise AssertionError(f"reference undistortion did not converge for lens {lens}")


def reference_render_np(world, pose, camera: Camera | None = None, samples: int = 8):
    """The same model as :func:`reference_render` in array form (numpy), fast enough for larger images.

    Returns rgb (H, W, 3) float, depth (H, W) float, face (H, W) int.
    """
    camera = camera or Camera.from_params(world.camera)
    T = camera.T_world_camera(pose)
    R, origin = T[:3, :3], T[:3, 3]
    K = camera.K
    lens = tuple(camera.distortion)
    room = world.room
    H, W = camera.height, camera.width
    lo = np.array([-room.length / 2, -room.width / 2, 0.0])
    hi = np.array([room.length / 2, room.width / 2, room.height])

    def rays(u, v):
        x = (u - K[0, 2]) / K[0, 0]
        y = (v - K[1, 2]) / K[1, 1]
        if any(lens):
            x, y = _undistort_np(x, y, lens)
        return np.stack([x, y, np.ones_like(x)], -1) @ R.T

    v, u = np.mgrid[0:H, 0:W].astype(float)
    d = rays(u, v)
    with np.errstate(divide="ignore", invalid="ignore"):
        t_axis = np.where(d > 0, (hi - origin) / d, np.where(d < 0, (lo - origin) / d, np.inf))
    axis = np.argmin(t_axis, -1)
    depth = np.take_along_axis(t_axis, axis[..., None], -1)[..., 0]
    faces = 2 * axis + (np.take_along_axis(d, axis[..., None], -1)[..., 0] > 0)
    rgb = np.array(FACE_RGB, dtype=float)[faces]
    lamp = np.zeros((H, W), dtype=bool)
    for obj in world.objects:  # the centre ray decides: nearest object in front of the room's surface
        t = object_hits(obj, origin, d, room.height)
        near = t <= depth * (1 + 1e-6)
        depth[near] = t[near]
        faces[near] = -1
        rgb[near] = obj.colour
        lamp[near] = obj.kind == "lamp"
    rgb[lamp] = 255.0
    offsets = (np.arange(samples) + 0.5) / samples - 0.5
    on = faces == 5
    du, dv = np.meshgrid(offsets, offsets)
    us = u[on][:, None] + du.ravel()[None, :]
    vs = v[on][:, None] + dv.ravel()[None, :]
    ds = rays(us, vs)
    ts = (room.height - origin[2]) / ds[..., 2]
    px = origin[0] + ts * ds[..., 0]
    py = origin[1] + ts * ds[..., 1]
    colour = np.broadcast_to(np.array(CEILING_RGB, dtype=float), px.shape + (3,)).copy()
    smallest = np.full(px.shape, np.inf)
    for b in world.beacons:
        r = np.hypot(px - b.x, py - b.y)
        for radius, digit in zip(b.radii, b.colours):
            inside = (r <= radius) & (radius < smallest)
            smallest[inside] = radius
            colour[inside] = DISK_RGB[digit]
    rgb[on] = colour.mean(axis=1)
    return rgb, depth, faces


def object_hits(obj, origin, d, ceiling):
    """Ray parameter (..., ) of each ray origin + t d's first hit with a CeilingObject; inf where it misses."""
    a = math.radians(obj.angle_deg)
    ca, sa = math.cos(a), math.sin(a)
    ox, oy, oz = origin[0] - obj.x, origin[1] - obj.y, origin[2]
    px, py = ca * ox + sa * oy, -sa * ox + ca * oy  # the object's frame: x along its length
    dx, dy, dz = ca * d[..., 0] + sa * d[..., 1], -sa * d[..., 0] + ca * d[..., 1], d[..., 2]
    z0 = ceiling - obj.drop
    with np.errstate(divide="ignore", invalid="ignore"):
        if obj.shape in ("rect", "disk"):
            t = (z0 - oz) / dz
            x, y = px + t * dx, py + t * dy
            if obj.shape == "rect":
                inside = (np.abs(x) <= obj.size[0] / 2) & (np.abs(y) <= obj.size[1] / 2)
            else:
                inside = np.hypot(x, y) <= obj.size[0] / 2
            return np.where(inside & (t > 0) & (dz > 0), t, np.inf)
        if obj.shape == "box":
            L, Wd, Hh = obj.size
            lo = [(-L / 2, px, dx), (-Wd / 2, py, dy), (z0, oz, dz)]
            hi = [L / 2, Wd / 2, z0 + Hh]
            t_in = np.zeros(dx.shape)
            t_out = np.full(dx.shape, np.inf)
            for (low, o, dd), high in zip(lo, hi):
                ta, tb = (low - o) / dd, (high - o) / dd
                t_in = np.maximum(t_in, np.where(dd == 0, np.where((o >= low) & (o <= high), -np.inf, np.inf),
                                                 np.minimum(ta, tb)))
                t_out = np.minimum(t_out, np.where(dd == 0, np.where((o >= low) & (o <= high), np.inf, -np.inf),
                                                   np.maximum(ta, tb)))
            return np.where((t_in <= t_out) & (t_in > 0), t_in, np.inf)
        # cylinder along x: lateral surface, then the two end caps
        L, D = obj.size
        r, zc = D / 2, z0 + D / 2
        qa = dy**2 + dz**2
        qb = 2 * (py * dy + (oz - zc) * dz)
        qc = py**2 + (oz - zc) ** 2 - r * r
        disc = qb**2 - 4 * qa * qc
        best = np.full(dx.shape, np.inf)
        for sign in (-1, 1):
            t = (-qb + sign * np.sqrt(np.maximum(disc, 0))) / (2 * qa)
            ok = (disc >= 0) & (t > 0) & (np.abs(px + t * dx) <= L / 2)
            best = np.where(ok & (t < best), t, best)
        for cap in (-L / 2, L / 2):
            t = (cap - px) / dx
            ok = (t > 0) & ((py + t * dy) ** 2 + (oz - zc + t * dz) ** 2 <= r * r)
            best = np.where(ok & (t < best), t, best)
        return best
