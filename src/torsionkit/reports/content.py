"""The content model of a report: sections of paragraphs, tables and figures, rendering-free.

One content model feeds both renderings (HTML and PDF). Figures are kept as SVG text made
deterministic (fixed hash salt, no date), with the data of every number they draw.
"""

from __future__ import annotations

import io
from dataclasses import dataclass, field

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
    """

    id: str
    caption: str
    svg: str
    data: pd.DataFrame = field(default_factory=pd.DataFrame)
    interactive: dict | None = None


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


def svg_of(fig) -> str:
    """Render a matplotlib figure to deterministic SVG text (and close it)."""
    # deferred: matplotlib loads only to draw; rendering a built report needs none of it
    import matplotlib
    import matplotlib.pyplot as plt

    buffer = io.StringIO()
    with matplotlib.rc_context({"svg.hashsalt": "torsionkit", "svg.fonttype": "none"}):
        fig.savefig(buffer, format="svg", metadata={"Date": None}, bbox_inches="tight")
    plt.close(fig)
    text = buffer.getvalue()
    return text[text.index("<svg") :]
