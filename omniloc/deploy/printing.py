"""Printable beacons at true scale: pages of disks, centre ticks, labels and a 100 mm scale bar.

:func:`beacon_pages` lays out every beacon of a world on pages of a paper
size. Each beacon is its disks, largest first, in the pure sRGB primaries the
detector looks for, four ticks outside the outer disk on two lines through the
centre (the inner disk stays whole; a ruler across opposite ticks finds the
centre), and a label with its index, code and where it goes. Every page has a
100 mm scale bar with the sentence to check it. A beacon larger than the
printable area is tiled across pages that overlap by ``overlap_mm``, with
alignment crosses in the overlaps, outside the disks.
"""

from __future__ import annotations

import math

from ..errors import InputError
from ..world.model import COLOUR_NAMES, World
from .page import Circle, Line, Page, Rect, Text, paper_size

__all__ = ["beacon_pages", "SRGB", "SCALE_BAR_MM", "MARGIN_MM"]

#: Fill of each code digit: the pure sRGB primaries.
SRGB = {"1": "#ff0000", "2": "#00ff00", "3": "#0000ff"}
#: Length of the scale bar on every page [mm].
SCALE_BAR_MM = 100.0
#: Unprinted border kept on every side of a page [mm] (most printers need 4-6).
MARGIN_MM = 10.0

_HEADER_MM = 28.0  # title, scale bar and notes
_TICK_GAP_MM, _TICK_LEN_MM = 3.0, 10.0  # ticks start this far outside the outer disk
_PAD_MM = 12.0  # canvas border around the ticks (holds the alignment crosses)
_LABEL_MM = 12.0
_CROSS_MM = 3.0  # half the arm of an alignment cross


def _header(page: Page, title: str) -> None:
    x0, y = MARGIN_MM, MARGIN_MM + 4.0
    page.add(Text(x0, y, title, size=4.0))
    y += 8.0
    page.add(Line(x0, y, x0 + SCALE_BAR_MM, y, width=0.5))
    for k in range(11):  # a tick every 10 mm
        h = 3.0 if k % 5 == 0 else 1.5
        page.add(Line(x0 + 10.0 * k, y - h, x0 + 10.0 * k, y, width=0.25))
    page.add(Text(x0 + SCALE_BAR_MM + 3.0, y, "<- exactly 100 mm", size=3.0))
    page.add(Text(x0, y + 5.0, "This bar should be exactly 100 mm long: print at 100 % (no 'fit to page') and "
                               "check it with a ruler.", size=2.5),
             Text(x0, y + 9.0, "Colours: pure sRGB red, green, blue. Print on matte paper: gloss reflects "
                               "lamps into the camera.", size=2.5))


def _beacon_shapes(page, b, cx, cy, clip=None) -> None:
    """The disks and the four centre ticks of beacon ``b`` centred at (cx, cy) [mm]."""
    for digit, r in zip(b.code, b.radii):
        page.add(Circle(cx, cy, 1000.0 * r, SRGB[digit], clip=clip))
    R = 1000.0 * b.outer_radius
    for ang in (0.0, 90.0, 180.0, 270.0):
        c, s = math.cos(math.radians(ang)), math.sin(math.radians(ang))
        r0, r1 = R + _TICK_GAP_MM, R + _TICK_GAP_MM + _TICK_LEN_MM
        page.add(Line(cx + c * r0, cy + s * r0, cx + c * r1, cy + s * r1, width=0.4, clip=clip))


def _label(i, b) -> tuple[str, str]:
    colours = ", ".join(COLOUR_NAMES[d] for d in b.code)
    return (f"beacon {i}: code {b.code} ({colours}), outer radius {1000 * b.outer_radius:g} mm",
            f"goes at x = {b.x:.3f} m, y = {b.y:.3f} m (world frame; see the installation plan)")


def _canvas_mm(b) -> float:
    """Side of the square that holds one beacon, its ticks and its border [mm]."""
    return 2.0 * (1000.0 * b.outer_radius + _TICK_GAP_MM + _TICK_LEN_MM + _PAD_MM)


def _area(paper) -> tuple[float, float, float, float]:
    w, h = paper
    return MARGIN_MM, MARGIN_MM + _HEADER_MM, w - 2 * MARGIN_MM, h - 2 * MARGIN_MM - _HEADER_MM


def beacon_pages(world: World, paper: str = "A4", overlap_mm: float = 10.0, title: str = "omniloc beacons"):
    """Pages that print every beacon of ``world`` at true scale.

    Parameters
    ----------
    world : World
        The beacons to print (all of them, in map order).
    paper : {"A4", "A3", "letter", "tabloid"}
        Portrait paper size.
    overlap_mm : float
        Overlap of neighbouring tiles of a beacon larger than the page [mm], in [5, 50].
    title : str
        First line of every page.

    Returns
    -------
    list of Page
        Small beacons share pages (rows of cells); a large one has pages of its own.

    Raises
    ------
    InputError
        For an unknown paper or an overlap out of range.
    """
    size = paper_size(paper)
    if not (isinstance(overlap_mm, (int, float)) and 5.0 <= overlap_mm <= 50.0):
        raise InputError(f"overlap_mm: must be a number in [5, 50] mm, got {overlap_mm!r}")
    ax, ay, aw, ah = _area(size)
    pages: list[Page] = []
    shelf = None  # (page, x, y, row height) of the page being filled with small beacons
    for i, b in enumerate(world.beacons):
        S = _canvas_mm(b)
        if S > aw or S + _LABEL_MM > ah:
            shelf = None
            pages += _tiled(i, b, size, overlap_mm, title)
            continue
        if shelf is not None:
            page, x, y, row = shelf
            if x + S > ax + aw:
                x, y, row = ax, y + row, 0.0
            if y + S + _LABEL_MM > ay + ah:
                shelf = None
        if shelf is None:
            page = Page(*size)
            _header(page, title)
            pages.append(page)
            x, y, row = ax, ay, 0.0
        _beacon_shapes(page, b, x + S / 2, y + S / 2)
        line1, line2 = _label(i, b)
        page.add(Text(x + S / 2, y + S + 3.0, line1, size=2.6, anchor="middle"),
                 Text(x + S / 2, y + S + 6.5, line2, size=2.4, anchor="middle"))
        shelf = (page, x + S, y, max(row, S + _LABEL_MM))
    return pages


def _tiled(i, b, size, overlap, title) -> list[Page]:
    """Pages of tiles of one beacon's canvas, overlapping by ``overlap`` with alignment crosses."""
    ax, ay, aw, ah = _area(size)
    ah -= _LABEL_MM
    S = _canvas_mm(b)
    nx = max(1, math.ceil((S - overlap) / (aw - overlap)))
    ny = max(1, math.ceil((S - overlap) / (ah - overlap)))
    # tiles as wide as the page allows, spread so the last one ends at the canvas edge
    sx = (S - aw) / (nx - 1) if nx > 1 else 0.0
    sy = (S - ah) / (ny - 1) if ny > 1 else 0.0
    tw, th = min(aw, S), min(ah, S)
    # crosses: the middle of every overlap strip, near both canvas edges (outside the disks and ticks)
    xs = [k * sx + aw - (aw - sx) / 2 for k in range(nx - 1)]
    ys = [k * sy + ah - (ah - sy) / 2 for k in range(ny - 1)]
    edge = (_PAD_MM / 2, S - _PAD_MM / 2)
    crosses = [(u, v) for u in xs for v in edge] + [(u, v) for v in ys for u in edge]
    line1, line2 = _label(i, b)
    shared = [v for v, n in ((aw - sx, nx), (ah - sy, ny)) if n > 1]  # the overlaps, at least ``overlap``
    pages = []
    for row in range(ny):
        for col in range(nx):
            x0, y0 = col * sx, row * sy
            page = Page(*size)
            _header(page, title)
            clip = (ax, ay, tw, th)
            _beacon_shapes(page, b, ax + S / 2 - x0, ay + S / 2 - y0, clip=clip)
            for u, v in crosses:
                px, py = ax + u - x0, ay + v - y0
                if ax <= px <= ax + tw and ay <= py <= ay + th:
                    page.add(Line(px - _CROSS_MM, py, px + _CROSS_MM, py, width=0.2),
                             Line(px, py - _CROSS_MM, px, py + _CROSS_MM, width=0.2))
            page.add(Rect(ax, ay, tw, th, width=0.15, colour="#808080"))  # cut line
            k = row * nx + col + 1
            page.add(Text(ax, ay + th + 3.5, line1, size=2.4),
                     Text(ax, ay + th + 7.0, line2, size=2.4),
                     Text(ax, ay + th + 10.5, f"tile {k} of {nx * ny} (row {row + 1}, column {col + 1}); tiles "
                                              f"overlap by {min(shared):.0f} mm or more: trim at the grey line and "
                                              "lay each cross on its twin", size=2.4))
            pages.append(page)
    return pages
