"""Figures of the linear analyses (the results' ``plot`` methods delegate here).

``CampbellResult.plot``, ``OrderResponse.plot``, ``FrequencyResponse.plot`` (Bode diagram) and
``ModalResult.plot`` (mode shapes, modal strain energy) draw with these functions, so that a
notebook, a script and the report draw alike.

Each function draws on a given matplotlib axis (or a new figure) and returns the axis; nothing
is written to disk here. The Campbell diagram fits the engine: its order lines are the orders
the result was computed for (by default the firing order, half the cylinder count, and its
multiples: half orders for an odd cylinder count), and its frequency axis reaches the modes
those orders can meet within the speed range.
"""

from __future__ import annotations

import math

import numpy as np

from torsionkit.reports._axes import axis

RPM = math.pi / 30.0

#: Headroom above the highest mode drawn. [-]
HEADROOM = 1.15


def campbell_frequency_top(result, speed_range=None) -> float:
    """Top of the Campbell diagram's frequency axis [Hz].

    The highest frequency the orders reach in the speed range, or, when lower, the highest
    flexible mode those orders can meet there (its largest frequency over speed) with
    :data:`HEADROOM`.

    Parameters
    ----------
    result : CampbellResult
        The diagram's data.
    speed_range : (float, float), optional
        Engine speeds drawn (default: the result's). [rad/s]
    """
    _, hi = _range(result, speed_range)
    reach = float(np.max(result.orders)) * hi / (2 * math.pi)
    highest = [
        float(np.nanmax(b.frequencies[:, m]))
        for b in result.branches
        for m in range(b.frequencies.shape[1])
        if not b.rigid[m] and float(np.nanmin(b.frequencies[:, m])) <= reach
    ]
    return min(reach, HEADROOM * max(highest)) if highest else reach


def campbell(result, ax=None, speed_range=None, flagged=None):
    """Modal frequencies [Hz] vs engine speed [rpm] per branch, the order lines, the crossings.

    Parameters
    ----------
    result : CampbellResult
        The diagram's data.
    ax : matplotlib axis, optional
        Axis to draw on (default: a new figure).
    speed_range : (float, float), optional
        Engine speeds drawn (default: the result's). [rad/s]
    flagged : pandas.DataFrame, optional
        Crossings to circle (columns ``rpm`` and ``frequency_hz``).
    """
    ax = axis(ax)
    lo, hi = _range(result, speed_range)
    top = campbell_frequency_top(result, (lo, hi))
    for k, branch in enumerate(result.branches):
        rpm = branch.speeds / RPM
        first = True
        for m in range(branch.frequencies.shape[1]):
            f = branch.frequencies[:, m]
            if branch.rigid[m] or np.nanmin(f) > top:
                continue
            name = (
                branch.condition
                if branch.gear is None
                else f"gear {branch.gear} {branch.condition}"
            )
            label = name if first else None
            ax.plot(rpm, f, color=f"C{k % 10}", lw=1.0, label=label)
            first = False
    for order in result.orders:
        f_lo, f_hi = order * lo / (2 * math.pi), order * hi / (2 * math.pi)
        ax.plot(
            [lo / RPM, hi / RPM], [f_lo, f_hi], color="0.6", lw=0.7, ls="--", gid=f"order-{order:g}"
        )
        # the label where the line leaves the chart: its right end or the top
        x, y = (hi / RPM, f_hi) if f_hi <= top else (top / order * 60, top)
        ax.text(x, y, f" {order:g}", fontsize=7, color="0.35", va="bottom", ha="left")
    if flagged is not None and not flagged.empty:
        ax.plot(
            flagged["rpm"],
            flagged["frequency_hz"],
            "o",
            mfc="none",
            mec="C3",
            ms=7,
            label="flagged crossing",
        )
    ax.set_xlim(lo / RPM, hi / RPM)
    ax.set_ylim(0.0, top)
    ax.set_xlabel("engine speed [rpm]")
    ax.set_ylabel("frequency [Hz]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="upper left")
    return ax


def order_response(result, output: str, orders=None, ax=None, log: bool = False, label=None):
    """0-peak amplitude of ``output`` per order vs engine speed [rpm] (speeds in rpm).

    Parameters
    ----------
    result : OrderResponse
        The response.
    output : str
        Output name (a DOF: its speed fluctuation, drawn in rpm).
    orders : sequence of float, optional
        Orders drawn (default: every order of the result). [-]
    ax : matplotlib axis, optional
        Axis to draw on (default: a new figure); curves take its next colours.
    log : bool
        Logarithmic amplitude axis.
    label : str, optional
        Prefix of the curves' legend labels (e.g. the variant).
    """
    ax = axis(ax)
    unit = result.units[result.outputs.index(output)]
    scale, shown = (1 / RPM, "rpm") if unit == "rad/s" else (1.0, unit)
    for order in result.orders if orders is None else orders:
        amplitude = result.amplitude(output, order) * scale
        name = f"{label} order {order:g}" if label else f"order {order:g}"
        (ax.semilogy if log else ax.plot)(result.speeds / RPM, amplitude, lw=1.1, label=name)
    ax.set_xlabel("engine speed [rpm]")
    ax.set_ylabel(f"{output} [{shown}, 0-peak]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    return ax


def _range(result, speed_range) -> tuple[float, float]:
    if speed_range is not None:
        return float(speed_range[0]), float(speed_range[1])
    speeds = np.concatenate([b.speeds for b in result.branches])
    return float(speeds.min()), float(speeds.max())


def bode(
    response,
    ax=None,
    *,
    phase: bool = True,
    outputs: list[str] | None = None,
    label: str | None = None,
    color=None,
):
    """Draw |H| (log-log) and, with ``phase``, its phase of every output per input.

    ``outputs`` picks outputs (default all); ``label`` (e.g. a variant's name) replaces the
    curves' "output / input [unit]" labels and ``color`` their colour. Returns the magnitude axis
    and the phase axis (``None`` without ``phase``); ``ax`` may be a pair of axes.
    """
    if ax is None and phase:
        # deferred: pyplot loads only to make a new figure
        import matplotlib.pyplot as plt

        _, (mag, ph) = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    elif isinstance(ax, tuple | list | np.ndarray):
        mag, ph = ax[0], (ax[1] if phase else None)
    else:
        mag, ph = axis(ax), None
    f = response.frequencies
    for i, name_in in enumerate(response.inputs):
        for j, name_out in enumerate(response.outputs):
            if outputs is not None and name_out not in outputs:
                continue
            h = response.response[j, i]
            text = label or f"{name_out} / {name_in} [{response.units[j]}/(N·m)]"
            mag.loglog(f, np.abs(h), lw=1, label=text, color=color)
            if ph is not None:
                ph.semilogx(f, np.degrees(np.angle(h)), lw=1, color=color)
    mag.set_ylabel("magnitude")
    mag.grid(True, which="both", alpha=0.3)
    mag.legend(fontsize=7)
    last = ph if ph is not None else mag
    if ph is not None:
        ph.set_ylabel("phase [deg]")
        ph.set_yticks([-180, -90, 0, 90, 180])
        ph.grid(True, which="both", alpha=0.3)
    last.set_xlabel("frequency [Hz]")
    return mag, ph


def mode_shapes(modal, ax=None, *, below: float = 300.0, count: int = 5):
    """Draw the shapes (physical DOFs, normalized) of the first flexible modes under ``below``.

    ``below`` [Hz], ``count`` modes at most. Returns the axis.
    """
    ax = axis(ax)
    flexible = [m for m in modal.modes if not m.rigid_body and m.frequency < below][:count]
    names = list(flexible[0].shape) if flexible else []
    for m in flexible:
        shape = np.real(np.array([m.shape[n] for n in names], complex))
        shape = shape / (np.max(np.abs(shape)) or 1.0)
        ax.plot(range(len(names)), shape, "o-", ms=3, lw=1, label=f"{m.frequency:.1f} Hz")
    ax.set_xticks(range(len(names)))
    ax.set_xticklabels(names, rotation=90, fontsize=6)
    ax.set_ylabel("normalized shape [-]")
    ax.axhline(0.0, color="0.6", lw=0.5)
    ax.grid(True, alpha=0.3)
    if flexible:
        ax.legend(fontsize=7)
    return ax


def modal_energy(modal, ax=None, *, below: float = 300.0, count: int = 5, least: float = 0.05):
    """Draw the strain-energy shares per element of the first flexible modes under ``below``.

    ``below`` [Hz]; elements whose share stays under ``least`` [-] in every mode are left out.
    Returns the axis.
    """
    ax = axis(ax)
    flexible = [m for m in modal.modes if not m.rigid_body and m.frequency < below][:count]
    elements = sorted({e for m in flexible for e in m.strain_energy})
    bottom = np.zeros(len(flexible))
    for e in elements:
        share = np.array([m.strain_energy.get(e, 0.0) for m in flexible])
        if share.size == 0 or share.max() < least:
            continue
        ax.bar(range(len(flexible)), share, bottom=bottom, label=e)
        bottom += share
    ax.set_xticks(range(len(flexible)))
    ax.set_xticklabels([f"{m.frequency:.0f} Hz" for m in flexible], fontsize=7)
    ax.set_ylabel("strain energy share [-]")
    if flexible:
        ax.legend(fontsize=7)
    return ax
