"""Figures of test data and validation: model-vs-test overlays, torsion-curve fits, order maps."""

from __future__ import annotations

import math

import numpy as np

from torsionkit.reports._axes import axis


def validation_plot(result, columns: int = 2):
    """One panel per overlay of a :class:`~torsionkit.datasets.validation.ValidationResult`.

    Test in black, model in colour; the title carries the verdict. Returns the figure.
    """
    # deferred: pyplot loads only to make a new figure; the panels draw on given axes without it
    import matplotlib.pyplot as plt

    count = max(1, len(result.overlays))
    cols = min(columns, count)
    rows = math.ceil(count / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(6 * cols, 3.2 * rows), squeeze=False)
    for ax, ov in zip(axes.flat, result.overlays, strict=False):
        overlay(ov, ax=ax)
    for ax in list(axes.flat)[count:]:
        ax.set_visible(False)
    verdict = "pass" if result.passed else "FAIL"
    fig.suptitle(f"{result.model} vs {result.test}: {verdict}")
    fig.tight_layout()
    return fig


def overlay(ov, ax=None):
    """Draw one :class:`~torsionkit.datasets.validation.Overlay`; return the axis."""
    ax = axis(ax)
    plot = ax.semilogy if ov.log else ax.plot
    test_style = {"color": "k", "lw": 1.0}
    if ov.x_label.startswith("angle"):  # a measured curve as points, rasterized when dense
        test_style = {
            "color": "k",
            "ls": "none",
            "marker": ".",
            "ms": 1.5,
            "rasterized": ov.x_test.size > 500,
        }
    plot(ov.x_test * ov.x_scale, ov.y_test * ov.y_scale, label="test", **test_style)
    plot(ov.x_model * ov.x_scale, ov.y_model * ov.y_scale, color="C3", lw=1.2, label="model")
    ax.set_xlabel(ov.x_label)
    ax.set_ylabel(ov.y_label)
    ax.set_title(ov.name, fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    return ax


def isolator_fit(fit, ax=None):
    """Measured torsion curve and the identified law of an :class:`IsolatorFit`; return the axis."""
    ax = axis(ax)
    deg = 180 / math.pi
    ax.plot(
        fit.angle * deg,
        fit.torque,
        ".",
        ms=1.5,
        color="k",
        label="test",
        rasterized=fit.angle.size > 500,
    )
    order = np.arange(fit.angle.size)
    ax.plot(fit.angle[order] * deg, fit.predicted[order], color="C3", lw=1.0, label="identified")
    for s in fit.stages:
        ax.axvline(s.angle * deg, color="0.6", lw=0.6, ls="--")
    ax.set_xlabel("isolator angle [deg]")
    ax.set_ylabel("torque [N·m]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    return ax


def order_map_plot(order_map, ax=None, unit: str = "", scale: float = 1.0):
    """Colour map of an order map; return the axis.

    ``order_map`` is an :class:`~torsionkit.nonlinear.signals.order_tracking.OrderMap`.
    """
    ax = axis(ax)
    rpm = order_map.speed * 30 / math.pi
    mesh = ax.pcolormesh(
        order_map.orders, rpm, order_map.amplitude * scale, shading="nearest", cmap="viridis"
    )
    ax.figure.colorbar(mesh, ax=ax, label=f"{order_map.convention} amplitude [{unit}]")
    ax.set_xlabel("engine order [-]")
    ax.set_ylabel("engine speed [rpm]")
    ax.set_title(order_map.signal, fontsize=9)
    return ax


def order_cut(cut, ax=None):
    """Amplitude of an order cut over engine speed; return the axis.

    ``cut`` is an :class:`~torsionkit.nonlinear.signals.order_tracking.OrderCut`.
    """
    ax = axis(ax)
    ax.plot(
        cut.speed * 30 / math.pi, cut.amplitude, lw=1, label=f"{cut.signal} order {cut.order:g}"
    )
    ax.set_xlabel("engine speed [rpm]")
    ax.set_ylabel(f"{cut.convention} amplitude [{cut.unit or '-'}]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    return ax
