"""The settings and errors of :func:`omniloc.world.layout.propose_layout`, apart from the layout code.

They are what a caller checks its input with before anything compiles (``omniloc layout`` does
so before its compile notice); :mod:`omniloc.world.layout` itself is built on compiled kernels
and imports numba. All three are also names of :mod:`omniloc.world.layout`.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..errors import InputError

__all__ = ["LayoutConfig", "TooFewCodes", "LayoutTimeLimit"]


@dataclass(frozen=True)
class LayoutConfig:
    """Settings of :func:`omniloc.world.layout.propose_layout`.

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
        Most beacons tried for removal after the check grid is covered.
    lattices : int
        Lattices tried in rooms whose first lattice has at most 60 beacons: the sparsest
        that covers the design grid and the next denser ones; the fewest beacons after
        repair and removal wins (fewer beacons, with less slack between the poses of
        the check grid).
    attempts : int
        Most rounds of adding beacons where the check grid is short.
    seed : int
        Seed of the removal order and of the code changes for unique views.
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
    lattices: int = 1
    attempts: int = 10
    seed: int = 0
    max_beacons: int = 400

    def __post_init__(self):
        from ..validate import MAX_HEADINGS, check_int, check_number

        for name in ("margin", "step", "check_step", "min_spread", "border_px"):
            object.__setattr__(self, name, check_number(name, getattr(self, name)))
        for name in ("headings", "check_headings"):
            check_int(name, getattr(self, name), 1, MAX_HEADINGS)
        for name in ("iterations", "lattices", "attempts", "seed", "max_beacons"):
            check_int(name, getattr(self, name), 0 if name == "seed" else 1)
        for name in ("step", "check_step"):
            if not getattr(self, name) > 0:
                raise InputError(f"{name}: must be > 0 metres, got {getattr(self, name)!r}")
        for name in ("headings", "check_headings", "iterations", "lattices", "attempts", "max_beacons"):
            if int(getattr(self, name)) < 1:
                raise InputError(f"{name}: must be >= 1, got {getattr(self, name)!r}")
        if not self.margin >= 0:
            raise InputError(f"margin: must be >= 0 metres, got {self.margin!r}")
        if not self.min_spread >= 0:
            raise InputError(f"min_spread: must be >= 0 metres, got {self.min_spread!r}")


class TooFewCodes(InputError):
    """The codes of the ring count asked for cannot repeat far enough apart; ``rings_needed`` would do."""

    def __init__(self, message: str, rings_needed: int):
        super().__init__(message)
        self.rings_needed = rings_needed


class LayoutTimeLimit(RuntimeError):
    """The time limit passed before any layout met the guarantees (three usable beacons at every pose)."""
