"""Numbers in a report's prose that its own results do not hold, for the tests.

A number of the prose is held when a value of ``summary.json`` (any number, a number inside a
string, a list's length) or a cell of a ``data/table-*.csv`` equals it to the digits written,
in SI or in a display unit the report uses (%, rpm, deg, mW, bar). The figures' sampled curves
are left out: thousands of values would hold almost any number.
"""

from __future__ import annotations

import html as html_lib
import json
import math
import re
from pathlib import Path

import numpy as np
import pandas as pd

#: A number standing alone: not part of a name (``drive-3``, ``gear2``, a hash).
NUMBER = re.compile(r"(?<![\w.\-−+])[-+−]?\d+(?:\.\d+)?(?![\w.]|-\w)")

#: SI → display factors: itself, percent, rad/s → rpm, rad → deg, W → mW, Pa → bar.
FACTORS = (1.0, 100.0, 30.0 / math.pi, 180.0 / math.pi, 1e3, 1e-5)


def prose(page: str) -> list[str]:
    """Return the paragraphs of a report page (its cover line, every ``<p>``) as plain text."""
    return [
        html_lib.unescape(re.sub(r"<[^>]+>", "", p)).strip()
        for p in re.findall(r"<p\b[^>]*>(.*?)</p>", page, flags=re.S)
    ]


def _values(item, out: list[float]) -> None:
    if isinstance(item, bool) or item is None:
        return
    if isinstance(item, int | float):
        out.append(float(item))
    elif isinstance(item, str):
        out.extend(float(x.replace("−", "-")) for x in NUMBER.findall(item))
    elif isinstance(item, dict):
        out.append(float(len(item)))
        for value in item.values():
            _values(value, out)
    elif isinstance(item, list | tuple):
        out.append(float(len(item)))
        for value in item:
            _values(value, out)


def held_values(folder: Path) -> np.ndarray:
    """Every value of ``summary.json`` and of the table data in ``folder``."""
    out: list[float] = []
    _values(json.loads((folder / "summary.json").read_text(encoding="utf-8")), out)
    for path in sorted((folder / "data").glob("table-*.csv")):
        frame = pd.read_csv(path)
        out.append(float(len(frame)))
        for column in frame.columns:
            numbers = pd.to_numeric(frame[column], errors="coerce").dropna()
            out.extend(numbers.astype(float))
            if frame[column].dtype == object:
                for text in frame[column].dropna().astype(str):
                    _values(text, out)
    return np.abs(np.array(out, float))


def unheld(texts: list[str], values: np.ndarray) -> list[tuple[str, str]]:
    """Return (number, paragraph) of every number in ``texts`` that no value holds."""
    scaled = np.concatenate([values * f for f in FACTORS])
    missing = []
    for text in texts:
        for token in NUMBER.findall(text):
            number = abs(float(token.replace("−", "-")))
            decimals = len(token.partition(".")[2])
            half = 0.5 * 10.0**-decimals * (1 + 1e-9)
            if not np.any(np.abs(scaled - number) <= half):
                missing.append((token, text))
    return missing
