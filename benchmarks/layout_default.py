"""How the default corridor's beacon positions were chosen (run: python benchmarks/layout_default.py).

A seeded local search over layouts that are symmetric under a half turn about
the room's centre ((x, y) -> (-x, -y); six free beacons), scoring each candidate by the fraction of
poses at least 0.25 m from the walls, at every heading, that see fewer than
three complete, non-collinear beacons, with a heavy penalty for poses that
see fewer than two. Prints the best layout and its coverage.

Twelve beacons cannot give three at every pose and heading with the default
camera: see docs/coverage.md for the bound. The search gets close.
"""

import sys

import numpy as np

from omniloc.world.coverage import coverage
from omniloc.world.model import Beacon, World, default_world, valid_codes


def layout(params, base: World) -> World:
    half = np.asarray(params).reshape(-1, 2)
    pts = [(x, y) for x, y in half] + [(-x, -y) for x, y in half]
    beacons = tuple(Beacon(c, float(x), float(y), base.beacons[0].radii) for c, (x, y) in zip(valid_codes(3), pts))
    return World(room=base.room, beacons=beacons, camera=base.camera, robot=base.robot)


def score(params, base, step=0.2, headings=24):
    q = np.asarray(params).reshape(-1, 2)
    r = base.beacons[0].radii[0]
    lim = np.array([base.room.length / 2 - r - 0.01, base.room.width / 2 - r - 0.01])
    if np.any(q[:, 0] < -0.05) or np.any(np.abs(q) > lim):
        return np.inf
    cov = coverage(layout(params, base), step=step, headings=headings)
    return 100 * (1 - cov.fraction_good) + 500 * float((cov.counts < 2).mean()) + 5000 * float((cov.counts < 1).mean())


def main(seed: int = 1, iters: int = 400):
    rng = np.random.default_rng(seed)
    base = default_world()
    best = np.array([[3.3, 0.75], [3.3, -0.75], [2.4, 0.0], [1.3, 0.6], [1.3, -0.6], [0.3, 0.0]]).ravel()
    best_s = score(best, base)
    print(f"start: score {best_s:.3f}", flush=True)
    for it in range(iters):
        cand = best + rng.normal(0, 0.12 if it < iters // 2 else 0.04, size=best.shape)
        s = score(cand, base)
        if s <= best_s:
            best, best_s = cand, s
            print(f"iter {it}: score {s:.3f} layout {np.round(best, 3).tolist()}", flush=True)
    world = layout(np.round(best, 2), base)
    cov = coverage(world, step=0.1, headings=36)
    print("final:", [(b.code, b.x, b.y) for b in world.beacons])
    print("coverage (0.1 m grid, 36 headings):", cov.summary())


if __name__ == "__main__":
    main(iters=int(sys.argv[1]) if len(sys.argv) > 1 else 400)
