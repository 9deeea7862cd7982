"""The installation plan: where each beacon goes, measured from a room corner, and in which order.

An installer with a tape measure starts from a corner, so the plan gives every
beacon's centre as distances from the corner at world (-length/2, -width/2),
named corner A: along the length (the world x axis, "x from A") and along the
width (y, "y from A"). Beacons are put up in a serpentine order: in bands
across the room from corner A's end, alternating direction, so the ladder
moves little. :func:`plan_rows` gives the table, :func:`write_plan_csv` the
CSV (millimetres), :func:`plan_pages` the pages to print.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass

from ..world.model import World
from .page import Circle, Line, Page, Rect, Text, paper_size
from .printing import MARGIN_MM, SRGB

__all__ = ["PlanRow", "plan_rows", "write_plan_csv", "plan_pages", "CSV_COLUMNS"]

CSV_COLUMNS = ("order", "index", "code", "x_from_corner_mm", "y_from_corner_mm", "x_world_m", "y_world_m",
               "outer_radius_mm")


@dataclass(frozen=True)
class PlanRow:
    """One beacon on the plan.

    Attributes
    ----------
    order : int
        When to put it up, from 1.
    index : int
        Its index in the world file.
    code : str
    x_mm, y_mm : float
        Centre measured from corner A along the length and the width [mm].
    x, y : float
        Centre in the world frame [m].
    outer_radius_mm : float
    """

    order: int
    index: int
    code: str
    x_mm: float
    y_mm: float
    x: float
    y: float
    outer_radius_mm: float


def plan_rows(world: World, band_m: float = 1.0) -> list[PlanRow]:
    """The beacons in the order to put them up, with corner-relative positions.

    Parameters
    ----------
    world : World
    band_m : float
        Width of the bands along the length in which the order goes back and
        forth across the room [m].
    """
    L, W = world.room.length, world.room.width
    items = []
    for i, b in enumerate(world.beacons):
        xc, yc = b.x + L / 2, b.y + W / 2
        band = int(math.floor(xc / band_m))
        items.append((band, yc if band % 2 == 0 else -yc, xc, i, b, yc))
    items.sort(key=lambda t: t[:3])
    return [PlanRow(k + 1, i, b.code, 1000 * xc, 1000 * yc, b.x, b.y, 1000 * b.outer_radius)
            for k, (_, _, xc, i, b, yc) in enumerate(items)]


def write_plan_csv(world: World, path) -> None:
    """Write the plan as CSV: one row per beacon, in order, with :data:`CSV_COLUMNS`."""
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(CSV_COLUMNS)
        for r in plan_rows(world):
            w.writerow([r.order, r.index, r.code, f"{r.x_mm:.1f}", f"{r.y_mm:.1f}", f"{r.x:.4f}", f"{r.y:.4f}",
                        f"{r.outer_radius_mm:g}"])


def plan_pages(world: World, paper: str = "A4") -> list[Page]:
    """The printed plan: a map of the ceiling (as a floor plan, from above) on the first page, then the table.

    The map is drawn in landscape on the paper, scaled to fit, with corner A
    and the two measuring directions named; each beacon is drawn at its
    position with its order number and code.
    """
    pw, ph = paper_size(paper)
    pw, ph = ph, pw  # landscape
    rows = plan_rows(world)
    L, W = world.room.length, world.room.width
    page = Page(pw, ph)
    page.add(Text(MARGIN_MM, MARGIN_MM + 5, f"omniloc installation plan: {L:g} x {W:g} m ceiling at "
                                           f"{world.room.height:g} m, {len(rows)} beacons", size=4.5))
    page.add(Text(MARGIN_MM, MARGIN_MM + 11, "Measure every centre from corner A: 'x from A' along the length, "
                                            "'y from A' along the width. Put the beacons up in the order numbered.",
                  size=3.0))
    top, bottom = MARGIN_MM + 22, ph - MARGIN_MM - 12
    scale = min((pw - 2 * MARGIN_MM - 20) / L, (bottom - top) / W)  # mm on paper per m of room
    ox, oy = MARGIN_MM + 10, top + W * scale  # corner A on the paper (bottom left: y up on the plan)

    def at(x, y):  # world [m] -> paper [mm]
        return ox + (x + L / 2) * scale, oy - (y + W / 2) * scale

    page.add(Rect(ox, top, L * scale, W * scale, width=0.5))
    page.add(Circle(ox, oy, 1.5, "#000000"), Text(ox - 3, oy + 6, "A (0, 0)", size=3.5))
    page.add(Line(ox, oy + 8, ox + 30, oy + 8, width=0.3), Text(ox + 32, oy + 9, "x from A (length)", size=3.0))
    page.add(Line(ox - 6, oy, ox - 6, oy - 30, width=0.3),
             Text(ox - 8, oy - 32, "y from A (width)", size=3.0))
    for r in rows:
        px, py = at(r.x, r.y)
        b = world.beacons[r.index]
        for digit, rad in zip(b.code, b.radii):
            page.add(Circle(px, py, max(rad * scale, 0.4), SRGB[digit]))
        page.add(Text(px, py - max(b.outer_radius * scale, 1.5) - 1.5, f"{r.order}: {r.code}", size=2.6,
                      anchor="middle"))
    page.add(Text(MARGIN_MM, ph - MARGIN_MM, f"scale 1 : {1000 / scale:.0f}; drawn as a floor plan (seen from "
                                            "above), corner A at the bottom left: mark each centre on the ceiling "
                                            "straight above its floor point", size=2.8))
    return [page] + _table_pages(rows, pw, ph)


def _table_pages(rows, pw, ph) -> list[Page]:
    head = ("order", "index", "code", "x from A [mm]", "y from A [mm]", "radius [mm]")
    cols = (MARGIN_MM, MARGIN_MM + 20, MARGIN_MM + 40, MARGIN_MM + 95, MARGIN_MM + 140, MARGIN_MM + 180)
    anchors = ("start", "start", "start", "end", "end", "end")
    per_page = int((ph - 2 * MARGIN_MM - 20) // 6)
    pages = []
    for start in range(0, len(rows), per_page):
        page = Page(pw, ph)
        page.add(Text(MARGIN_MM, MARGIN_MM + 5, "Beacon centres measured from corner A (world x = -length/2, "
                                               "y = -width/2)", size=4.0))
        y = MARGIN_MM + 16
        page.add(*(Text(c, y, h, size=3.2, anchor=a) for c, h, a in zip(cols, head, anchors)))
        for r in rows[start : start + per_page]:
            y += 6
            cells = (str(r.order), str(r.index), r.code, f"{r.x_mm:.0f}", f"{r.y_mm:.0f}", f"{r.outer_radius_mm:g}")
            page.add(*(Text(c, y, v, size=3.2, anchor=a) for c, v, a in zip(cols, cells, anchors)))
        pages.append(page)
    return pages
