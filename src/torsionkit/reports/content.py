"""The content model of a report: sections of paragraphs, tables and figures, rendering-free.

One content model feeds both renderings (HTML and PDF). Figures are kept as SVG text made
deterministic (fixed hash salt, no date) for the HTML and as a raster image of the same drawing
for the PDF, with the data of every number they draw.
"""

from __future__ import annotations

import io
from dataclasses import dataclass, field

import numpy as np
import pandas as pd


@dataclass(frozen=True)
class Paragraph:
    """Plain text (escaped on rendering)."""

    text: str


@dataclass(frozen=True)
class Table:
    """A table of display strings with its data.

    Parameters
    ----------
    id : str
        Identifier (file name of its data).
    caption : str
        Caption.
    columns : list of str
        Column headers with units.
    rows : list of list of str
        Display strings.
    data : pandas.DataFrame
        The numbers (SI) behind it.
    status : list of str, optional
        Per row ``pass``, ``fail`` or ``""`` (styling).
    """

    id: str
    caption: str
    columns: list[str]
    rows: list[list[str]]
    data: pd.DataFrame = field(default_factory=pd.DataFrame)
    status: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class Figure:
    """A figure as SVG text with its caption and data.

    Parameters
    ----------
    id : str
        Identifier (file names of its SVG and data).
    caption : str
        Caption.
    svg : str
        The SVG document (``<svg ...>...</svg>``, no XML prolog).
    data : pandas.DataFrame
        Every number drawn.
    interactive : dict or None
        A Plotly figure specification of the same data for the HTML (JSON-ready; see
        :mod:`torsionkit.reports.interactive`), or None.
    raster : bytes
        The same drawing as a JPEG at :data:`RASTER_DPI` (see :func:`images_of`), which the
        PDF shows; empty: the PDF draws the SVG.
    """

    id: str
    caption: str
    svg: str
    data: pd.DataFrame = field(default_factory=pd.DataFrame)
    interactive: dict | None = None
    raster: bytes = b""


@dataclass(frozen=True)
class Section:
    """A report section.

    Parameters
    ----------
    id : str
        Anchor (``modes``, ``campbell``, ...).
    title : str
        Heading.
    blocks : list
        Paragraphs, tables and figures in order.
    seconds : float
        Wall time to build it. [s]
    """

    id: str
    title: str
    blocks: list = field(default_factory=list)
    seconds: float = 0.0


@dataclass(frozen=True)
class Report:
    """A whole report.

    Parameters
    ----------
    title : str
        Title (the study's name).
    subtitle : str
        Subtitle.
    verdict : str
        One line: targets met or not.
    passed : bool
        Whether every variant meets every target.
    sections : list of Section
        The sections in order.
    """

    title: str
    subtitle: str
    verdict: str
    passed: bool
    sections: list[Section]

    def tables(self) -> list[Table]:
        """Every table of the report."""
        return [b for s in self.sections for b in s.blocks if isinstance(b, Table)]

    def figures(self) -> list[Figure]:
        """Every figure of the report."""
        return [b for s in self.sections for b in s.blocks if isinstance(b, Figure)]

    def text(self) -> str:
        """All text of the report (headings, paragraphs, captions, table cells), one per line."""
        lines = [self.title, self.subtitle, self.verdict]
        for s in self.sections:
            lines.append(s.title)
            for b in s.blocks:
                if isinstance(b, Paragraph):
                    lines.append(b.text)
                elif isinstance(b, Table):
                    lines.append(b.caption)
                    lines += [" | ".join(r) for r in b.rows]
                elif isinstance(b, Figure):
                    lines.append(b.caption)
        return "\n".join(lines)


#: Resolution of a figure's raster image: 200 pixels per inch of the figure, about 210 on the
#: PDF's page (a 7.5 in figure over the A4 text width of 7.2 in): sharp in print. [1/in]
RASTER_DPI = 200

#: JPEG settings of the raster image: quality 95 without chroma subsampling keeps one-pixel
#: lines and small text crisp, and WeasyPrint embeds a JPEG as it is (a PNG it decodes and
#: compresses again, as long as drawing the SVG itself).
JPEG = {"quality": 95, "subsampling": 0}


def svg_of(fig) -> str:
    """Render a matplotlib figure to deterministic SVG text (and close it)."""
    return _svg(fig, "tight")


def images_of(fig, dpi: float = RASTER_DPI) -> tuple[str, bytes]:
    """Render a matplotlib figure as deterministic SVG text and a JPEG at ``dpi`` [1/in].

    Both cropped to the figure's tight bounding box (padded as ``savefig`` pads it), found on
    the raster drawing whose pixels are the JPEG: the figure is drawn once to pixels and once
    to SVG. Closes the figure.
    """
    # deferred: matplotlib loads only to draw; rendering a built report needs none of it
    import matplotlib
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(fig)
    own = fig.get_dpi()  # the SVG's rasterized artists keep the figure's resolution
    fig.set_dpi(dpi)
    canvas.draw()
    tight = fig.get_tightbbox(canvas.get_renderer())
    bbox = tight.padded(matplotlib.rcParams["savefig.pad_inches"])
    image = _jpeg(fig, canvas, tight, bbox, dpi)
    fig.set_dpi(own)
    return _svg(fig, bbox), image


def _svg(fig, bbox) -> str:
    """SVG text of ``fig`` inside ``bbox`` (``"tight"`` or a box [in]); closes the figure."""
    # deferred: matplotlib loads only to draw; rendering a built report needs none of it
    import matplotlib
    import matplotlib.pyplot as plt

    buffer = io.StringIO()
    with matplotlib.rc_context({"svg.hashsalt": "torsionkit", "svg.fonttype": "none"}):
        fig.savefig(buffer, format="svg", metadata={"Date": None}, bbox_inches=bbox)
    plt.close(fig)
    text = buffer.getvalue()
    return text[text.index("<svg") :]


def _jpeg(fig, canvas, tight, bbox, dpi: float) -> bytes:
    """JPEG of the drawn pixels inside ``bbox`` [in], its padding beyond the figure white.

    A figure whose drawing (``tight`` [in]) leaves its own area is drawn again to that box.
    """
    # deferred: Pillow writes the JPEG (a dependency of matplotlib)
    from PIL import Image

    width, height = fig.get_size_inches()
    buffer = io.BytesIO()
    if tight.x0 < 0 or tight.y0 < 0 or tight.x1 > width or tight.y1 > height:
        fig.savefig(buffer, format="jpeg", dpi=dpi, bbox_inches=bbox, pil_kwargs=JPEG)
        return buffer.getvalue()
    pixels = np.asarray(canvas.buffer_rgba())[..., :3]
    rows, columns = pixels.shape[:2]
    top, left = round(rows - bbox.y1 * dpi), round(bbox.x0 * dpi)
    out = np.full((round(bbox.height * dpi), round(bbox.width * dpi), 3), 255, np.uint8)
    r0, r1 = max(top, 0), min(top + out.shape[0], rows)
    c0, c1 = max(left, 0), min(left + out.shape[1], columns)
    out[r0 - top : r1 - top, c0 - left : c1 - left] = pixels[r0:r1, c0:c1]
    Image.fromarray(out).save(buffer, format="jpeg", **JPEG)
    return buffer.getvalue()
