"""Figures of a harmonic balance sweep (``HBResult.plot`` delegates here)."""

from __future__ import annotations

import math

import numpy as np

from torsionkit.reports._axes import axis

RPM = math.pi / 30.0


def response(result, name: str, orders=None, ax=None):
    """Order amplitudes of element ``name`` (torque) or DOF ``name`` (speed) vs engine speed.

    Stable points are drawn solid, unstable ones dashed; turning points are marked.
    """
    ax = axis(ax)
    hb = result.hb
    orders = list(hb.orders if orders is None else orders)
    is_dof = name in hb.dt.dof_names
    rpm = result.speeds / RPM
    stable = np.array([s is not False for s in result.stable])
    for order in orders:
        y = result.dof_speed(name, order) if is_dof else result.element_torque(name, order)
        (line,) = ax.plot(rpm, np.where(stable, y, np.nan), lw=1.0, label=f"order {order:g}")
        ax.plot(rpm, np.where(~stable, y, np.nan), "--", lw=1.0, color=line.get_color())
    for jump in result.jump_speeds:
        ax.axvline(jump / RPM, color="0.5", lw=0.6, ls=":")
    ax.set_xlabel("engine speed [rpm]")
    ax.set_ylabel(f"{name} {'speed [rad/s]' if is_dof else 'torque [N·m]'} (0-peak)")
    ax.legend(loc="best", fontsize="small")
    ax.grid(True, alpha=0.3)
    return ax


def contact(result, ax=None):
    """Fraction of each period in contact, per loaded contact, vs engine speed."""
    from torsionkit.toolkit.topology import ContactLaw

    ax = axis(ax)
    rpm = result.speeds / RPM
    for e in result.hb.elements:
        if isinstance(e.law, ContactLaw):
            ax.plot(rpm, result.contact_fraction(e.name), lw=1.0, label=e.name)
    ax.set_xlabel("engine speed [rpm]")
    ax.set_ylabel("fraction of the period in contact [-]")
    ax.set_ylim(-0.02, 1.02)
    ax.legend(loc="best", fontsize="small")
    ax.grid(True, alpha=0.3)
    return ax
