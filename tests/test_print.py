"""Printed beacons and the installation plan: true scale in the SVG, page size and text in the PDF."""

import csv
import math
import xml.etree.ElementTree as ET
from dataclasses import replace

import numpy as np
import pytest

pypdf = pytest.importorskip("pypdf")

from omniloc.cli import main  # noqa: E402
from omniloc.deploy.page import PAPER_MM, page_svg, paper_size, write_pdf  # noqa: E402
from omniloc.deploy.plan import plan_pages, plan_rows, write_plan_csv  # noqa: E402
from omniloc.deploy.printing import MARGIN_MM, SRGB, beacon_pages  # noqa: E402
from omniloc.errors import InputError  # noqa: E402
from omniloc.world.layout import default_radii  # noqa: E402
from omniloc.world.model import Beacon, Room, World, default_world, world_to_toml  # noqa: E402

NS = "{http://www.w3.org/2000/svg}"
PT_PER_MM = 72 / 25.4


def svg_tree(page):
    root = ET.fromstring(page_svg(page))
    assert root.get("width") == f"{page.width:g}mm" and root.get("viewBox") == f"0 0 {page.width:g} {page.height:g}"
    return root


def scale_bar(root):
    """Length [mm] of the longest horizontal line: the scale bar."""
    lines = [(float(e.get("x1")), float(e.get("y1")), float(e.get("x2")), float(e.get("y2"))) for e in root.iter(NS + "line")]
    return max(abs(x2 - x1) for x1, y1, x2, y2 in lines if y1 == y2)


def disks(root):
    """[(cx, cy, r, fill)] of the page's circles [mm]."""
    return [(float(e.get("cx")), float(e.get("cy")), float(e.get("r")), e.get("fill")) for e in root.iter(NS + "circle")]


def small_world(rings=3, n=5, shrink=3.0):
    radii = tuple(r / shrink for r in default_radii(rings))  # by default small enough for several per page
    from omniloc.world.model import valid_codes

    codes = valid_codes(rings)[:n]
    return World(room=Room(), beacons=tuple(Beacon(c, -3 + 0.9 * k, 0.3, radii) for k, c in enumerate(codes)))


@pytest.mark.parametrize("world", [default_world(), small_world(4, 7, shrink=1.0), small_world(4, 7)],
                         ids=["default", "four rings", "four rings, small"])
def test_every_beacon_is_printed_at_true_scale(world):
    pages = beacon_pages(world, "A4")
    seen = {}
    for page in pages:
        root = svg_tree(page)
        assert scale_bar(root) == pytest.approx(100.0, abs=1e-9)
        assert "exactly 100 mm" in page_svg(page)
        for cx, cy, r, fill in disks(root):
            seen.setdefault((round(r, 3), fill), 0)
            seen[(round(r, 3), fill)] += 1
    for b in world.beacons:  # each disk of each beacon, in its colour and radius in millimetres
        for digit, r in zip(b.code, b.radii):
            assert (round(1000 * r, 3), SRGB[digit]) in seen
    text = "".join(page_svg(p) for p in pages)
    for i, b in enumerate(world.beacons):
        assert f"beacon {i}: code {b.code}" in text


def test_concentric_disks_and_ticks_outside_them():
    world = small_world(3, 1)
    (page,) = beacon_pages(world, "A4")
    root = svg_tree(page)
    circles = disks(root)
    assert len({(cx, cy) for cx, cy, _, _ in circles}) == 1  # one centre
    assert [r for *_, r, _ in circles] == pytest.approx([1000 * r for r in world.beacons[0].radii])
    cx, cy, R, _ = circles[0]
    ticks = [e for e in root.iter(NS + "line") if float(e.get("y1")) > MARGIN_MM + 20]
    assert len(ticks) == 4
    for e in ticks:
        x1, y1, x2, y2 = (float(e.get(k)) for k in ("x1", "y1", "x2", "y2"))
        d1, d2 = math.hypot(x1 - cx, y1 - cy), math.hypot(x2 - cx, y2 - cy)
        assert min(d1, d2) > R  # outside the outer disk: the inner disk stays whole
        # on a line through the centre
        assert abs((x2 - x1) * (cy - y1) - (y2 - y1) * (cx - x1)) < 1e-6


def test_a_beacon_larger_than_the_page_is_tiled_with_overlap():
    world = replace(default_world(), beacons=default_world().beacons[:1])
    pages = beacon_pages(world, "A4", overlap_mm=10)
    assert len(pages) == 6  # a 450 mm canvas on 190 x 237 mm tiles: 3 x 2
    # each tile shows the outer disk clipped to its tile; together the tiles cover the beacon
    for page in pages:
        root = svg_tree(page)
        assert root.find(NS + "defs") is not None
        assert all(e.get("clip-path") for e in root.iter(NS + "circle"))
        assert "tile" in page_svg(page) and "cross" in page_svg(page)
    centres = [disks(svg_tree(p))[0][:2] for p in pages]
    xs = sorted({round(c[0], 6) for c in centres})
    ys = sorted({round(c[1], 6) for c in centres})
    assert len(xs) == 3 and len(ys) == 2
    tile_w = PAPER_MM["A4"][0] - 2 * MARGIN_MM
    assert tile_w - (xs[1] - xs[0]) >= 10 - 1e-9  # neighbouring tiles share at least the overlap
    # the alignment crosses are outside the disks
    for page in pages:
        root = svg_tree(page)
        cx, cy, R, _ = disks(root)[0]
        short = [e for e in root.iter(NS + "line") if float(e.get("stroke-width")) == 0.2]
        assert short and all(math.hypot(float(e.get("x1")) - cx, float(e.get("y1")) - cy) > R for e in short)


def test_pdf_pages_have_the_paper_size_and_the_text(tmp_path):
    world = small_world(4, 3)
    for paper in ("A4", "letter"):
        path = tmp_path / f"b_{paper}.pdf"
        pages = beacon_pages(world, paper)
        write_pdf(pages, path)
        reader = pypdf.PdfReader(path)
        assert len(reader.pages) == len(pages)
        w, h = paper_size(paper)
        box = reader.pages[0].mediabox
        assert float(box.width) == pytest.approx(w * PT_PER_MM, abs=0.01)
        assert float(box.height) == pytest.approx(h * PT_PER_MM, abs=0.01)
        text = reader.pages[0].extract_text()
        assert "exactly 100 mm" in text and f"code {world.beacons[0].code}" in text


def test_plan_measures_from_corner_a(tmp_path):
    world = default_world()
    rows = plan_rows(world)
    assert sorted(r.index for r in rows) == list(range(12)) and [r.order for r in rows] == list(range(1, 13))
    for r in rows:
        b = world.beacons[r.index]
        assert r.x_mm == pytest.approx(1000 * (b.x + 4.0)) and r.y_mm == pytest.approx(1000 * (b.y + 1.5))
    path = tmp_path / "plan.csv"
    write_plan_csv(world, path)
    with open(path) as fh:
        table = list(csv.DictReader(fh))
    assert [int(t["index"]) for t in table] == [r.index for r in rows]
    assert float(table[0]["x_from_corner_mm"]) == pytest.approx(rows[0].x_mm, abs=0.05)
    pages = plan_pages(world)
    pdf = tmp_path / "plan.pdf"
    write_pdf(pages, pdf)
    reader = pypdf.PdfReader(pdf)
    assert float(reader.pages[0].mediabox.width) == pytest.approx(297 * PT_PER_MM, abs=0.01)  # landscape
    text = "".join(p.extract_text() for p in reader.pages)
    assert "A (0, 0)" in text and "corner A" in text and f"{rows[0].x_mm:.0f}" in text


def test_bad_paper_and_overlap():
    with pytest.raises(InputError, match="A4"):
        paper_size("A5")
    with pytest.raises(InputError, match="overlap"):
        beacon_pages(default_world(), overlap_mm=1)


def test_cli_print(tmp_path, capsys):
    world = tmp_path / "w.toml"
    world.write_text(world_to_toml(small_world(4, 4)))
    out, plan, plan_csv, svg = tmp_path / "b.pdf", tmp_path / "p.pdf", tmp_path / "p.csv", tmp_path / "svg"
    assert main(["print", "--world", str(world), "--out", str(out), "--svg", str(svg), "--plan", str(plan),
                 "--plan-csv", str(plan_csv), "--paper", "A3"]) == 0
    assert out.exists() and plan.exists() and plan_csv.exists() and sorted(svg.glob("beacons_*.svg"))
    assert float(pypdf.PdfReader(out).pages[0].mediabox.height) == pytest.approx(420 * PT_PER_MM, abs=0.01)
    capsys.readouterr()
    for argv, word in ((["--paper", "A5", "--out", str(out)], "--paper"), ([], "nothing to write"),
                       (["--out", str(tmp_path / "b.png")], "--out"), (["--out", str(out), "--overlap", "80"],
                                                                       "--overlap")):
        assert main(["print", "--world", str(world)] + argv) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and word in err
