"""Time ``propose_layout`` on a 10 x 6 x 4 m hall and a 40 x 20 x 4 m warehouse (issue targets: 20 s and 2 min).

Usage::

    python benchmarks/bench_layout.py [--rooms 10,6,4 40,20,4] [--rings N] [--repeat 1]

Each room is laid out with the default :class:`~omniloc.world.layout.LayoutConfig`
and the fewest rings that work (``--rings`` to fix them), after a warm-up layout
of a 3 x 2 x 3 m room compiles the kernels. Prints, per room, the median seconds
over ``--repeat`` runs (wall, and CPU: user + system of every thread, the fairer figure on a
loaded machine), the beacons, the rings, the margin (smallest number of
beacons seen together that identify the pose; "-" when above 3), whether every
view is unique, and the fewest complete beacons in view over the check grid from
an independent :func:`omniloc.world.coverage.coverage` of the written world.
Times come from one process on whatever else the machine runs.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

from omniloc.world.coverage import coverage
from omniloc.world.layout import LayoutConfig, propose_layout
from omniloc.world.model import CameraParams, Room


def _room(text: str) -> Room:
    length, width, height = (float(v) for v in text.split(","))
    return Room(length, width, height)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rooms", nargs="+", default=["10,6,4", "40,20,4"], metavar="L,W,H")
    ap.add_argument("--rings", type=int, default=None)
    ap.add_argument("--repeat", type=int, default=1)
    args = ap.parse_args(argv)
    config = LayoutConfig()
    propose_layout(Room(3.0, 2.0, 3.0), CameraParams(), rings=args.rings, config=config)  # JIT warm-up
    print(f"{'room [m]':>14} {'seconds':>8} {'cpu s':>7} {'beacons':>8} {'rings':>6} {'margin':>7} {'unique':>7} {'min in view':>12}")
    for text in args.rooms:
        room = _room(text)
        times, cpu = [], []
        for _ in range(args.repeat):
            t0, c0 = time.perf_counter(), time.process_time()
            layout = propose_layout(room, CameraParams(), rings=args.rings, config=config)
            times.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
        world = layout.world
        cov = coverage(world, config.check_step, config.check_headings, config.margin, min_spread=config.min_spread)
        rings = "/".join(str(r) for r in world.ring_counts)
        margin = layout.uniqueness.margin
        print(f"{text:>14} {statistics.median(times):8.1f} {statistics.median(cpu):7.1f} {len(world.beacons):8d} {rings:>6} "
              f"{margin if margin else '-':>7} {str(layout.uniqueness.unique):>7} {cov.min_visible:12d}"
              f"{'' if cov.good.all() else '  (some pose has fewer than 3 usable)'}", flush=True)
    print(f"load average {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
