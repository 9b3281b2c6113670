"""Ink of every report figure as drawn in the PDF (pdftoppm) and in Chromium, for the tests.

The ink of an image is its mean darkness, 1 − luminance averaged over the figure's area: a
share of the area, so nearly the same for one figure drawn at two sizes. A plot frame with its
tick labels but without its lines holds a fraction of the ink of the drawn figure.
"""

from __future__ import annotations

import io
import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

#: Resolution the PDF pages are rasterized at: one pixel per CSS pixel. [1/in]
DPI = 96

#: Range of the PDF's ink over Chromium's that counts as drawn alike. On the bundled fast
#: report every drawn figure lies within 0.90-1.26 (antialiasing and rasterized markers differ);
#: the speed traces whose SVG WeasyPrint failed to draw (frame and tick labels only) at 0.21-0.32.
ALIKE = (0.7, 1.4)


def require(tool: str) -> str:
    """Path of ``tool``; skip without it, but fail under CI (``CI`` set): nothing skips there."""
    path = shutil.which(tool)
    if path is None:
        message = f"{tool} is not installed (`make system-deps` installs it)"
        if os.environ.get("CI"):
            pytest.fail(f"CI is set and {message}", pytrace=False)
        pytest.skip(message)
    return path


def darkness(pixels: np.ndarray) -> float:
    """Mean 1 − luminance of an RGB(A) image in [0, 1] (transparent pixels count as white)."""
    rgb = pixels[..., :3].astype(float)
    if rgb.max() > 1.0:
        rgb = rgb / 255.0
    if pixels.shape[-1] == 4:
        alpha = pixels[..., 3].astype(float)
        alpha = alpha / 255.0 if alpha.max() > 1.0 else alpha
        rgb = rgb * alpha[..., None] + (1.0 - alpha[..., None])
    luminance = rgb @ np.array([0.2126, 0.7152, 0.0722])
    return float(np.mean(1.0 - luminance))


def pdf_figure_ink(html: str, pdf: Path, folder: Path) -> dict[str, float]:
    """Ink of each figure's image box on the rasterized pages of ``pdf``, by figure id.

    The boxes come from WeasyPrint's layout of ``html`` without its scripts and with the
    figures' JPEGs of ``figures/`` beside ``pdf`` (the page the PDF is written from).
    """
    import matplotlib.image as mpimg

    from torsionkit.reports.render import layout_pdf, pdf_source

    pdftoppm = require("pdftoppm")
    images = {p.stem: p.read_bytes() for p in (pdf.parent / "figures").glob("*.jpg")}
    document = layout_pdf(pdf_source(static_page(html), images))
    subprocess.run(
        [pdftoppm, "-r", str(DPI), "-png", str(pdf), str(folder / "page")],
        check=True,
        capture_output=True,
    )
    images = sorted(folder.glob("page-*.png"))
    assert len(images) == len(document.pages), "the PDF and the layout differ in pages"
    ink = {}
    for page, image in zip(document.pages, images, strict=True):
        pixels = mpimg.imread(image)
        scale = pixels.shape[1] / page.width  # pixels per CSS pixel (1 at 96 dpi)
        for box in page._page_box.descendants():
            if getattr(box, "element_tag", None) != "figure":
                continue
            id_ = box.element.get("id", "").removeprefix("figure-")
            svg = next((d for d in box.descendants() if _is_svg(d)), None)
            if svg is None or id_ in ink:
                continue
            x0, y0 = svg.content_box_x() * scale, svg.content_box_y() * scale
            x1, y1 = x0 + svg.width * scale, y0 + svg.height * scale
            crop = pixels[round(y0) : round(y1), round(x0) : round(x1)]
            ink[id_] = darkness(crop)
    return ink


def static_page(html: str) -> str:
    """Return ``html`` without its scripts and interactive figures' placeholders."""
    html = re.sub(r"<script\b.*?</script>", "", html, flags=re.S)
    return html.replace('<div class="interactive" hidden></div>', "")


def not_alike(pdf: dict[str, float], chromium: dict[str, float]) -> dict[str, float]:
    """Figures whose PDF ink over Chromium ink is outside :data:`ALIKE`, with the ratio."""
    ratios = {k: pdf[k] / chromium[k] for k in chromium if k in pdf and chromium[k] > 0}
    return {k: r for k, r in ratios.items() if not ALIKE[0] <= r <= ALIKE[1]}


def _is_svg(box) -> bool:
    """Whether a layout box is a figure's drawing: inline SVG, or a ``data:`` SVG or JPEG."""
    tag = str(getattr(box, "element_tag", ""))
    if tag.endswith("}svg"):
        return True
    element = getattr(box, "element", None)
    source = element.get("src", "") if element is not None else ""
    return tag == "img" and source.startswith(("data:image/svg+xml", "data:image/jpeg"))


def script_ran(page_path: Path) -> bool:
    """Whether a script of ``page_path`` ran in Chromium: one that sets ``window.alerted``."""
    from playwright.sync_api import sync_playwright

    chromium = require("chromium")
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=chromium, args=CHROMIUM_ARGS)
        page = browser.new_page()
        page.goto(page_path.as_uri())
        page.wait_for_load_state("load")
        ran = page.evaluate("typeof window.alerted !== 'undefined'")
        browser.close()
    return bool(ran)


def chromium_figure_ink(page_path: Path) -> dict[str, float]:
    """Ink of each figure's SVG as Chromium draws ``page_path`` without JavaScript.

    Without JavaScript the page shows the static figures, which the PDF holds (element
    screenshots).
    """
    import matplotlib.image as mpimg
    from playwright.sync_api import sync_playwright

    chromium = require("chromium")
    ink = {}
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=chromium, args=CHROMIUM_ARGS)
        page = browser.new_page(viewport={"width": 900, "height": 1200}, java_script_enabled=False)
        page.goto(page_path.as_uri())
        page.wait_for_load_state("load")
        for figure in page.query_selector_all("figure"):
            shot = figure.query_selector("svg").screenshot()
            pixels = mpimg.imread(io.BytesIO(shot), format="png")
            ink[figure.get_attribute("id").removeprefix("figure-")] = darkness(pixels)
        browser.close()
    return ink


#: Headless Chromium with nothing of its own on the network.
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
