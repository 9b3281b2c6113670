"""Render a :class:`~torsionkit.reports.content.Report` as self-contained HTML and as PDF.

HTML: one jinja2 template with autoescaping (every user-supplied string is escaped), the
stylesheet inlined, figures as inline vector SVG, no network access. PDF: WeasyPrint from the same
HTML without scripts, each figure as a ``data:`` image (:func:`pdf_source`): its raster image,
the same matplotlib drawing as a JPEG at :data:`~torsionkit.reports.content.RASTER_DPI`
(WeasyPrint draws SVG node by node, seconds for a report's figures, and embeds a JPEG as it is),
or its SVG where it has none. It reads nothing but the document's own inline content.
:func:`write_report` writes ``report.html``, ``report.pdf``, ``figures/*.svg`` and ``*.jpg``, and
``data/*`` (CSV of every table and figure, ``summary.json``) into a folder atomically.
"""

from __future__ import annotations

import base64
import json
import logging
import re
import time
from importlib.resources import files
from pathlib import Path

import jinja2
import pandas as pd
from markupsafe import Markup

from torsionkit import __version__
from torsionkit.errors import ConfigurationError
from torsionkit.reports.content import Figure, Paragraph, Report, Table
from torsionkit.reports.interactive import script_json
from torsionkit.toolkit.outputs import atomic_folder


def _blocks(section, interactive: bool = True):
    for block in section.blocks:
        if isinstance(block, Paragraph):
            yield {"kind": "paragraph", "item": block}
        elif isinstance(block, Table):
            yield {"kind": "table", "item": block}
        elif isinstance(block, Figure):
            # matplotlib writes the SVG and escapes the text in it: trusted markup; the
            # interactive specification's JSON escapes every <, > and &
            spec = block.interactive if interactive else None
            spec = None if spec is None else Markup(script_json(spec))
            yield {"kind": "figure", "item": block, "svg": Markup(block.svg), "spec": spec}


def render_html(report: Report, interactive: bool = True) -> str:
    """Return the report as one self-contained HTML document.

    With ``interactive``, the figures that carry a Plotly specification are drawn by Plotly
    (its script inlined once) in place of their SVG when JavaScript runs; without it (the
    PDF's source) the page holds no script.
    """
    templates = files("torsionkit.reports") / "templates"
    env = jinja2.Environment(
        autoescape=True, undefined=jinja2.StrictUndefined, trim_blocks=True, lstrip_blocks=True
    )
    template = env.from_string((templates / "report.html.j2").read_text(encoding="utf-8"))
    sections = [
        {"id": s.id, "title": s.title, "blocks": list(_blocks(s, interactive))}
        for s in report.sections
    ]
    view = {
        "title": report.title,
        "subtitle": report.subtitle,
        "verdict": report.verdict,
        "passed": report.passed,
        "sections": sections,
    }
    css = (templates / "report.css").read_text(encoding="utf-8")
    interactive = any(b.get("spec") for s in sections for b in s["blocks"])
    # the plotting library's script once, inline: the page fetches nothing
    library = Markup(_plotly_script()) if interactive else None
    return template.render(report=view, css=Markup(css), version=__version__, plotly=library)


def _plotly_script() -> str:
    """Return Plotly's library as the text of one inline script element.

    Raises
    ------
    ConfigurationError
        The library holds ``</script`` or ``<!--``, which would end or break the element.
    """
    # deferred: plotly (its 4.8 MB script) loads only to write an interactive page
    from plotly.offline import get_plotlyjs

    text = get_plotlyjs()
    if re.search(r"</script|<!--", text, flags=re.IGNORECASE):
        raise ConfigurationError("plotly's script cannot be inlined: it holds </script or <!--")
    return text


_SVG = re.compile(r"<svg\b.*?</svg>", flags=re.S)
_FIGURE_SVG = re.compile(
    r'(<figure id="figure-(?P<id>[^"]+)">\s*<div class="static">)(?P<svg><svg\b.*?</svg>)',
    flags=re.S,
)


def pdf_source(html: str, images: dict[str, bytes] | None = None) -> str:
    """Return ``html`` with every inline SVG as an ``<img>`` of a ``data:`` URI.

    A figure whose id (``figure-<id>``) is a key of ``images`` shows that JPEG; any other SVG
    is kept as a ``data:image/svg+xml`` image. The figures are matplotlib's SVG documents (one
    ``<svg>`` element each, no nesting; text in them escaped), so each is replaced whole.
    """
    images = images or {}

    def figure(match: re.Match) -> str:
        jpeg = images.get(match.group("id"))
        if jpeg is None:
            return match.group(0)
        data = base64.b64encode(jpeg).decode("ascii")
        return f'{match.group(1)}<img alt="" src="data:image/jpeg;base64,{data}">'

    def image(match: re.Match) -> str:
        data = base64.b64encode(match.group(0).encode("utf-8")).decode("ascii")
        return f'<img alt="" src="data:image/svg+xml;base64,{data}">'

    return _SVG.sub(image, _FIGURE_SVG.sub(figure, html))


def layout_pdf(html: str):
    """Return WeasyPrint's laid-out document of ``html`` (pages and boxes, before writing).

    Only inline ``data:`` resources are read; any other URL stops the rendering with an error
    (a fetcher that merely refused would leave the figure holding it silently undrawn).
    """
    # deferred: weasyprint (pango, cairo, fonts) loads only to write the PDF
    import weasyprint
    from weasyprint.urls import URLFetcher

    fetcher = URLFetcher(allowed_protocols={"data"}, fail_on_errors=True)
    return weasyprint.HTML(string=html, url_fetcher=fetcher).render()


class _Errors(logging.Handler):
    """Collects WeasyPrint's error records (e.g. an SVG it failed to draw)."""

    def __init__(self):
        super().__init__(logging.ERROR)
        self.messages: list[str] = []

    def emit(self, record):
        self.messages.append(record.getMessage())


def render_pdf(html: str) -> bytes:
    """Return the PDF of ``html`` (WeasyPrint; no network: only inline content).

    Raises
    ------
    ConfigurationError
        A resource outside the document, or an error WeasyPrint reported (a figure it could
        not draw would be left blank).
    """
    # deferred: weasyprint (pango, cairo, fonts) loads only to write the PDF
    from weasyprint.urls import FatalURLFetchingError

    errors = _Errors()
    logger = logging.getLogger("weasyprint")
    logger.addHandler(errors)
    try:
        document = layout_pdf(html)
        pdf = document.write_pdf(pdf_identifier=b"torsionkit-report", uncompressed_pdf=False)
    except FatalURLFetchingError as error:
        raise ConfigurationError(f"the report fetches nothing: {error}") from None
    finally:
        logger.removeHandler(errors)
    if errors.messages:
        raise ConfigurationError("the PDF renderer failed: " + "; ".join(errors.messages))
    return pdf


def write_report(
    report: Report, folder: Path, summary: dict | None = None, timings=None
) -> dict[str, float]:
    """Write the report into ``folder`` atomically; return the seconds per rendering step.

    ``summary`` is written as ``summary.json``; ``timings``, a callable given the rendering
    seconds, returns what is written as ``timings.json``, inside the same atomic write.
    """
    seconds = {}
    with atomic_folder(Path(folder)) as tmp:
        t0 = time.perf_counter()
        html = render_html(report)
        (tmp / "report.html").write_text(html, encoding="utf-8")
        seconds["html"] = time.perf_counter() - t0
        (tmp / "figures").mkdir()
        (tmp / "data").mkdir()
        for fig in report.figures():
            (tmp / "figures" / f"{fig.id}.svg").write_text(fig.svg, encoding="utf-8")
            if fig.raster:
                (tmp / "figures" / f"{fig.id}.jpg").write_bytes(fig.raster)
            if not fig.data.empty:
                fig.data.to_csv(tmp / "data" / f"figure-{fig.id}.csv", index=False)
        for table in report.tables():
            frame = table.data
            if frame.empty:
                frame = pd.DataFrame(table.rows, columns=table.columns)
            frame.to_csv(tmp / "data" / f"table-{table.id}.csv", index=False)
        if summary is not None:
            (tmp / "summary.json").write_text(
                json.dumps(summary, indent=2, allow_nan=False, sort_keys=True), encoding="utf-8"
            )
        t0 = time.perf_counter()
        images = {fig.id: fig.raster for fig in report.figures() if fig.raster}
        pdf = render_pdf(pdf_source(render_html(report, interactive=False), images))
        (tmp / "report.pdf").write_bytes(pdf)
        seconds["pdf"] = time.perf_counter() - t0
        if timings is not None:
            (tmp / "timings.json").write_text(
                json.dumps(timings(seconds), indent=2), encoding="utf-8"
            )
    return seconds
