"""One description of a printed page, written as SVG or as a PDF page (matplotlib) at true scale.

A :class:`Page` is a list of shapes in millimetres from the page's top-left
corner, y downwards (as SVG draws). :func:`write_svg` and :func:`write_pdf`
write the same shapes, so a test that reads the SVG's geometry checks what the
PDF prints too. Shapes may carry a clip rectangle (a tile of a beacon larger
than the paper).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from xml.sax.saxutils import escape

from ..errors import InputError

__all__ = ["Circle", "Line", "Text", "Rect", "Page", "PAPER_MM", "paper_size", "write_svg", "write_pdf"]

#: Portrait paper sizes, (width, height) [mm].
PAPER_MM = {"A4": (210.0, 297.0), "A3": (297.0, 420.0), "letter": (215.9, 279.4), "tabloid": (279.4, 431.8)}

_PT_PER_MM = 72.0 / 25.4


def paper_size(name: str) -> tuple[float, float]:
    """(width, height) [mm] of a paper name (case-insensitive); InputError naming the allowed ones."""
    for key, size in PAPER_MM.items():
        if str(name).lower() == key.lower():
            return size
    raise InputError(f"paper: {name!r} is not known; choose one of {', '.join(PAPER_MM)}")


@dataclass(frozen=True)
class Circle:
    """A filled disk: centre (cx, cy) and radius r [mm]; fill as "#rrggbb"."""

    cx: float
    cy: float
    r: float
    fill: str
    clip: tuple | None = None  # (x, y, width, height) [mm]


@dataclass(frozen=True)
class Line:
    """A straight line from (x1, y1) to (x2, y2) [mm], ``width`` [mm] wide."""

    x1: float
    y1: float
    x2: float
    y2: float
    width: float = 0.3
    colour: str = "#000000"
    clip: tuple | None = None


@dataclass(frozen=True)
class Rect:
    """An unfilled rectangle, top-left (x, y), size w x h [mm]."""

    x: float
    y: float
    w: float
    h: float
    width: float = 0.3
    colour: str = "#000000"


@dataclass(frozen=True)
class Text:
    """One line of text with its baseline start at (x, y) [mm]; ``size`` [mm] (cap height about 0.7 of it)."""

    x: float
    y: float
    text: str
    size: float = 3.5
    anchor: str = "start"  # or "middle", "end"
    colour: str = "#000000"


@dataclass
class Page:
    """A page: its size [mm] and the shapes on it, drawn in order."""

    width: float
    height: float
    shapes: list = field(default_factory=list)

    def add(self, *shapes) -> None:
        self.shapes.extend(shapes)


# --------------------------------------------------------------------------- SVG


def _f(v: float) -> str:
    return f"{v:.4f}".rstrip("0").rstrip(".")


def page_svg(page: Page) -> str:
    """The page as SVG text: user units are millimetres (``viewBox`` = page size, ``width``/``height`` in mm)."""
    out = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        f'<svg xmlns="http://www.w3.org/2000/svg" width="{_f(page.width)}mm" height="{_f(page.height)}mm" '
        f'viewBox="0 0 {_f(page.width)} {_f(page.height)}">',
    ]
    clips: dict[tuple, str] = {}
    body = []
    for s in page.shapes:
        clip = getattr(s, "clip", None)
        attr = ""
        if clip is not None:
            if clip not in clips:
                clips[clip] = f"clip{len(clips)}"
            attr = f' clip-path="url(#{clips[clip]})"'
        if isinstance(s, Circle):
            body.append(f'<circle cx="{_f(s.cx)}" cy="{_f(s.cy)}" r="{_f(s.r)}" fill="{s.fill}"{attr}/>')
        elif isinstance(s, Line):
            body.append(f'<line x1="{_f(s.x1)}" y1="{_f(s.y1)}" x2="{_f(s.x2)}" y2="{_f(s.y2)}" '
                        f'stroke="{s.colour}" stroke-width="{_f(s.width)}"{attr}/>')
        elif isinstance(s, Rect):
            body.append(f'<rect x="{_f(s.x)}" y="{_f(s.y)}" width="{_f(s.w)}" height="{_f(s.h)}" fill="none" '
                        f'stroke="{s.colour}" stroke-width="{_f(s.width)}"/>')
        elif isinstance(s, Text):
            body.append(f'<text x="{_f(s.x)}" y="{_f(s.y)}" font-family="Helvetica, Arial, sans-serif" '
                        f'font-size="{_f(s.size)}" text-anchor="{s.anchor}" fill="{s.colour}">{escape(s.text)}</text>')
    if clips:
        out.append("<defs>")
        out += [f'<clipPath id="{cid}"><rect x="{_f(c[0])}" y="{_f(c[1])}" width="{_f(c[2])}" height="{_f(c[3])}"/>'
                "</clipPath>" for c, cid in clips.items()]
        out.append("</defs>")
    out += body
    out.append("</svg>")
    return "\n".join(out) + "\n"


def write_svg(pages, folder, stem: str = "page") -> list[Path]:
    """Write every page as ``folder/stem_001.svg``, ... (the folder is made); the paths written."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for i, page in enumerate(pages, start=1):
        path = folder / f"{stem}_{i:03d}.svg"
        path.write_text(page_svg(page))
        paths.append(path)
    return paths


# --------------------------------------------------------------------------- PDF


def _draw(ax, page: Page) -> None:
    from matplotlib.lines import Line2D
    from matplotlib.patches import Circle as MplCircle
    from matplotlib.patches import Rectangle

    def clipped(artist, clip):  # after adding: adding an artist resets its clip to the axes
        if clip is not None:
            artist.set_clip_path(Rectangle((clip[0], clip[1]), clip[2], clip[3], transform=ax.transData))

    for s in page.shapes:
        if isinstance(s, Circle):
            clipped(ax.add_patch(MplCircle((s.cx, s.cy), s.r, facecolor=s.fill, edgecolor="none", linewidth=0)), s.clip)
        elif isinstance(s, Line):
            clipped(ax.add_line(Line2D([s.x1, s.x2], [s.y1, s.y2], color=s.colour, linewidth=s.width * _PT_PER_MM,
                                       solid_capstyle="butt")), s.clip)
        elif isinstance(s, Rect):
            ax.add_patch(Rectangle((s.x, s.y), s.w, s.h, fill=False, edgecolor=s.colour, linewidth=s.width * _PT_PER_MM))
        elif isinstance(s, Text):
            ha = {"start": "left", "middle": "center", "end": "right"}[s.anchor]
            ax.text(s.x, s.y, s.text, fontsize=s.size * _PT_PER_MM, ha=ha, va="baseline", color=s.colour,
                    family="sans-serif")


def write_pdf(pages, path) -> None:
    """Write the pages as one PDF, each page its own size, drawn at true scale (1 mm = 72 / 25.4 pt)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.backends.backend_pdf import PdfPages

    with matplotlib.rc_context({"pdf.fonttype": 42}), PdfPages(path) as pdf:  # TrueType: text stays text
        for page in pages:
            fig = plt.figure(figsize=(page.width / 25.4, page.height / 25.4))
            ax = fig.add_axes((0, 0, 1, 1))
            ax.set_xlim(0, page.width)
            ax.set_ylim(page.height, 0)
            ax.set_axis_off()
            _draw(ax, page)
            pdf.savefig(fig)
            plt.close(fig)
