"""Figures of linear results on a matplotlib axis: Bode diagrams, mode shapes, modal energy.

Each function draws one result on the axes it is given (or on a new figure) and returns them,
so that a notebook, a script and the report draw alike: ``FrequencyResponse.plot`` and
``ModalResult.plot`` call these.
"""

from __future__ import annotations

import numpy as np

from torsionkit.reports._axes import axis


def bode(response, ax=None, *, phase: bool = True):
    """Draw |H| (log-log) and, with ``phase``, its phase of every output per input.

    Returns the magnitude axis and the phase axis (``None`` without ``phase``); ``ax`` may be a
    pair of axes.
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
            h = response.response[j, i]
            label = f"{name_out} / {name_in} [{response.units[j]}/(N·m)]"
            mag.loglog(f, np.abs(h), lw=1, label=label)
            if ph is not None:
                ph.semilogx(f, np.degrees(np.angle(h)), lw=1)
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
