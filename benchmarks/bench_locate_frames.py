"""Speed of ``omniloc locate --frames``: a recorded sequence in one process, with and without decoding.

Renders a sequence of 640 x 480 frames (default world, noise "realistic", a path along the corridor)
into a temporary folder, or takes ``--frames DIR``; then prints, after the kernels are loaded:

- processing only (detection, localization, and with ``--ekf`` the constant-velocity filter) over
  frames decoded beforehand into memory: median frames/s over ``--rounds`` passes, in wall time and
  per second of the process's CPU time (all its threads: on a machine that other jobs load, the
  CPU-time figure is the steadier one, and a lower bound of the unloaded wall-time rate);
- the whole run as ``locate --frames`` does it, reading and decoding the PNG files in two threads
  beside the processing: median frames/s over the passes.

    python benchmarks/bench_locate_frames.py [--n 120] [--rounds 5] [--frames DIR] [--lens K1,K2,P1,P2,K3]
"""

from __future__ import annotations

import argparse
import math
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from omniloc.io.sequence import open_sequence
from omniloc.localize.track import locate_sequence
from omniloc.world.model import default_world


class InMemory:
    """A sequence whose frames were decoded beforehand (so a pass times the processing only)."""

    def __init__(self, sequence):
        self.camera, self.times = sequence.camera, sequence.times
        self.frames = [sequence.frame(i) for i in range(len(sequence))]

    def __len__(self):
        return len(self.frames)

    def frame(self, i):
        return self.frames[i]


def make_sequence(folder: Path, n: int, lens=None) -> None:
    """Render ``n`` frames along the corridor into ``folder / "seq"`` (through ``lens`` when given:
    the camera file then carries it, and ``locate`` undistorts with it)."""
    from omniloc.cli import main

    path = folder / "path.csv"
    lines = ["t_s,x_m,y_m,theta_rad"]
    for i in range(n):
        t = i / 30
        lines.append(f"{t!r},{-3 + 6 * i / n!r},{0.5 * math.sin(t)!r},{0.3 * t!r}")
    path.write_text("\n".join(lines) + "\n")
    argv = ["render", "--path", str(path), "--out", str(folder / "seq"), "--noise", "realistic"]
    if lens is not None:
        import dataclasses

        from omniloc.world.model import world_to_toml

        world = default_world()
        world = dataclasses.replace(world, camera=dataclasses.replace(world.camera, distortion=lens))
        (folder / "lens.toml").write_text(world_to_toml(world))
        argv += ["--world", str(folder / "lens.toml")]
    status = main(argv)
    assert status == 0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=120, help="frames to render when no --frames is given")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--frames", help="an existing sequence folder")
    ap.add_argument("--lens", metavar="K1,K2,P1,P2,K3",
                    help="render the sequence through this lens (detection then goes through omniloc.vision.lens)")
    args = ap.parse_args()
    lens = None if args.lens is None else tuple(float(v) for v in args.lens.split(","))
    world = default_world()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(args.frames) if args.frames else Path(tmp) / "seq"
        if not args.frames:
            t0 = time.perf_counter()
            make_sequence(Path(tmp), args.n, lens)
            print(f"rendered {args.n} frames in {time.perf_counter() - t0:.1f} s"
                  + ("" if lens is None else f" through the lens {list(lens)}"))
        seq = open_sequence(folder)
        t0 = time.perf_counter()
        memory = InMemory(seq)
        decode_ms = 1e3 * (time.perf_counter() - t0) / len(seq)
        locate_sequence(memory, world, readers=1)  # loads the compiled kernels
        print(f"{len(seq)} frames {seq.camera.width} x {seq.camera.height}; decoding one frame (RGB + depth PNG) "
              f"takes {decode_ms:.1f} ms on one thread")
        for smooth in (False, True):
            proc, cpu, whole = [], [], []
            for _ in range(args.rounds):
                c0 = time.process_time()
                t = locate_sequence(memory, world, smooth=smooth, readers=1)
                cpu.append(len(t) / (time.process_time() - c0))
                proc.append(len(t) / t.process_s)
                t = locate_sequence(seq, world, smooth=smooth, readers=2)
                whole.append(len(t) / t.wall_s)
            fixes = t.fixes
            label = "--ekf" if smooth else "plain"
            print(f"{label:>6}: {statistics.median(proc):6.0f} frames/s decoding excluded "
                  f"({statistics.median(cpu):.0f} per CPU-second), "
                  f"{statistics.median(whole):5.0f} frames/s with reading and decoding "
                  f"(medians of {args.rounds}; {fixes}/{len(t)} frames with a fix)")
    print("(a shared machine: other processes' load shows in these figures)")


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
