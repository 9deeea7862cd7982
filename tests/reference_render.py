"""A slow, plain reference ray-caster for testing omniloc.render (obvious loops, one ray per sample).

Model (the same as the renderer's): the ray through a pixel's centre decides the
surface and the depth; on the ceiling the colour is the average of the ceiling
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


def ray_direction(R, K, u, v):
    """World direction of the ray through pixel (u, v); its camera z component is 1."""
    fx, fy, cx, cy = K[0][0], K[1][1], K[0][2], K[1][2]
    xc = (u - cx) / fx
    yc = (v - cy) / fy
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
    room = world.room
    H, W = camera.height, camera.width
    rgb = np.zeros((H, W, 3))
    depth = np.zeros((H, W))
    faces = np.zeros((H, W), dtype=int)
    offsets = [(i + 0.5) / samples - 0.5 for i in range(samples)]
    for v in range(H):
        for u in range(W):
            d = ray_direction(R, K, u, v)
            face, t = exit_face(origin, d, room)
            depth[v, u] = t
            faces[v, u] = face
            if face != 5:
                rgb[v, u] = FACE_RGB[face]
                continue
            total = [0.0, 0.0, 0.0]
            for dv in offsets:
                for du in offsets:
                    ds = ray_direction(R, K, u + du, v + dv)
                    ts = (room.height - origin[2]) / ds[2]
                    colour = ceiling_colour(origin[0] + ts * ds[0], origin[1] + ts * ds[1], world.beacons)
                    for k in range(3):
                        total[k] += colour[k]
            rgb[v, u] = [c / samples**2 for c in total]
    return rgb, depth, faces
