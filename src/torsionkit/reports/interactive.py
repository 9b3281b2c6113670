"""Interactive versions of report figures: Plotly figure specifications built from their data.

A specification is plain JSON-ready data (``{"data": [...], "layout": {...}}``) drawn in the
HTML report by the Plotly library (its script inlined once in the page; nothing is fetched):
zoom, pan, and values with their units on hovering. The static SVG stays in the page for the
PDF and for readers without JavaScript. Plotly, unlike Bokeh or Vega-Lite, ships its whole
library as one script inside its Python package (``plotly.offline.get_plotlyjs``) and takes a
plain dictionary per figure, so neither the report builder nor the content model needs it.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd


def spec(
    data: pd.DataFrame,
    x: str,
    y: str,
    group: str | list[str],
    x_label: str,
    y_label: str,
    *,
    log_x: bool = False,
    log_y: bool = False,
) -> dict:
    """Line traces of ``y`` over ``x`` per ``group`` of ``data``, with units on hovering.

    Parameters
    ----------
    data : pandas.DataFrame
        The figure's data (its columns named with units).
    x, y : str
        Columns drawn.
    group : str or list of str
        Columns whose values name one trace each.
    x_label, y_label : str
        Axis titles with their units in brackets, e.g. ``engine speed [rpm]``; the unit
        (the bracket's content) follows each value on hovering.
    log_x, log_y : bool
        Logarithmic axes.
    """
    groups = [group] if isinstance(group, str) else list(group)
    traces = []
    for key, rows in data.groupby(groups, sort=False):
        name = " ".join(str(k) for k in (key if isinstance(key, tuple) else (key,)))
        traces.append(
            {
                "type": "scatter",
                "mode": "lines",
                "name": name,
                "x": _values(rows[x]),
                "y": _values(rows[y]),
                "hovertemplate": (
                    f"{_quantity(x_label)} %{{x:.4g}} {_unit(x_label)}<br>"
                    f"{_quantity(y_label)} %{{y:.4g}} {_unit(y_label)}"
                    "<extra>%{fullData.name}</extra>"
                ),
            }
        )
    layout = {
        "xaxis": {"title": {"text": x_label}, "type": "log" if log_x else "linear"},
        "yaxis": {"title": {"text": y_label}, "type": "log" if log_y else "linear"},
        "margin": {"l": 60, "r": 20, "t": 20, "b": 50},
        "height": 380,
        "legend": {"font": {"size": 10}},
        "hovermode": "closest",
    }
    return {"data": traces, "layout": layout}


def script_json(specification: dict) -> str:
    """JSON text of ``specification`` safe inside an HTML ``<script>`` element.

    ``<``, ``>`` and ``&`` are written as JSON escapes, so that no string of the data (a
    variant's name) can close the element or open another.
    """
    text = json.dumps(specification, allow_nan=False, separators=(",", ":"))
    return text.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")


def _values(column: pd.Series) -> list:
    """Numbers as floats, NaN and infinities as None (gaps in the line)."""
    out = []
    for value in np.asarray(column, float):
        out.append(float(value) if math.isfinite(value) else None)
    return out


def _unit(label: str) -> str:
    return label[label.rfind("[") + 1 : label.rfind("]")] if "[" in label else ""


def _quantity(label: str) -> str:
    return label[: label.rfind("[")].strip() if "[" in label else label
