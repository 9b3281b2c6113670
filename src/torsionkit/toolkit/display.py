"""How results show themselves: a short text repr and a small HTML table for notebooks.

A result class defines ``overview()`` returning a :class:`Summary` (what it is, where, its key
figures) and is decorated with :func:`shows_summary`, which gives it ``__repr__`` (a few lines)
and ``_repr_html_`` (the same as a table, with an optional preview of the data). The full data
stay on the object (``to_dataframe()``); the repr never prints arrays.
"""

from __future__ import annotations

import html
from collections.abc import Callable, Sequence
from dataclasses import dataclass

MAX_ROWS = 12
"""Rows of a summary shown; the rest are counted. [-]"""


@dataclass(frozen=True)
class Summary:
    """What a result is and its key figures.

    Parameters
    ----------
    title : str
        One line: the kind of result and what it is of (``"Modes of compact-fwd at drive-3"``).
    rows : sequence of (str, str)
        Labelled key figures, values already formatted with their units.
    preview : pandas.DataFrame, optional
        A few rows of the data for the HTML view.
    """

    title: str
    rows: Sequence[tuple[str, str]] = ()
    preview: object = None


def text(summary: Summary) -> str:
    """Return the summary as a few lines of text."""
    rows = list(summary.rows)
    shown = rows[:MAX_ROWS]
    width = max((len(label) for label, _ in shown), default=0)
    lines = [summary.title]
    lines += [f"  {label.ljust(width)}  {value}" for label, value in shown]
    if len(rows) > MAX_ROWS:
        lines.append(f"  … {len(rows) - MAX_ROWS} more")
    return "\n".join(lines)


def to_html(summary: Summary) -> str:
    """Return the summary as an HTML table (escaped), with the preview's rows below it."""
    cells = "".join(
        f"<tr><th style='text-align:left'>{html.escape(label)}</th>"
        f"<td style='text-align:left'>{html.escape(value)}</td></tr>"
        for label, value in list(summary.rows)[:MAX_ROWS]
    )
    out = f"<div><strong>{html.escape(summary.title)}</strong><table>{cells}</table>"
    if summary.preview is not None:
        out += summary.preview.head(MAX_ROWS).to_html(max_cols=12, float_format="{:.4g}".format)
    return out + "</div>"


def shows_summary(cls: type) -> type:
    """Class decorator: ``__repr__`` and ``_repr_html_`` from the class's ``overview()``."""

    def short_repr(self) -> str:
        return text(self.overview())

    def html_repr(self) -> str:
        return to_html(self.overview())

    cls.__repr__ = short_repr
    cls._repr_html_ = html_repr
    return cls


def fmt(value: float, unit: str = "", digits: int = 4) -> str:
    """Format a number with ``digits`` significant digits and its unit."""
    number = f"{value:.{digits}g}"
    return f"{number} {unit}".rstrip()


def span(values, unit: str = "", scale: float = 1.0, digits: int = 4) -> str:
    """``first … last unit (count)`` of a sequence of numbers, each times ``scale``."""
    items = [float(v) * scale for v in values]
    if not items:
        return "none"
    if len(items) == 1:
        return fmt(items[0], unit, digits)
    unit = f" {unit}" if unit else ""
    return f"{items[0]:.{digits}g} … {items[-1]:.{digits}g}{unit} ({len(items)} values)"


def listing(items, limit: int = 6, formatter: Callable = str) -> str:
    """Join the first ``limit`` items by commas and say how many more there are."""
    items = list(items)
    shown = ", ".join(formatter(x) for x in items[:limit])
    return shown + (f", … (+{len(items) - limit})" if len(items) > limit else "")
