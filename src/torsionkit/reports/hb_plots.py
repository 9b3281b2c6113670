"""Figures of a harmonic balance sweep (``HBResult.plot`` delegates here)."""

from __future__ import annotations

import math

import numpy as np

from torsionkit.reports._axes import axis
from torsionkit.toolkit.topology import ContactLaw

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


def rattle(rattle_result, meshes=None, ax=None):
    """Free-gear rattle index vs engine speed, per free-gear mesh.

    A line through the points; irregular points carry the range of their 5-period block
    means as a bar, periodic orbits a filled marker, points on the flank none.
    """
    ax = axis(ax)
    rpm = rattle_result.speeds / RPM
    for mesh in rattle_result.meshes if meshes is None else meshes:
        orbits = rattle_result.orbits[mesh]
        index = 1e3 * rattle_result.rattle_index(mesh)
        (line,) = ax.plot(rpm, index, lw=1.0, label=mesh)
        lo = np.array([1e3 * o.rattle_range[0] for o in orbits])
        hi = np.array([1e3 * o.rattle_range[1] for o in orbits])
        irregular = np.array([o.regime == "irregular" for o in orbits])
        periodic = np.array([o.regime == "periodic" for o in orbits])
        if irregular.any():
            ax.vlines(rpm[irregular], lo[irregular], hi[irregular], color=line.get_color(), lw=0.6)
        if periodic.any():
            ax.plot(rpm[periodic], index[periodic], "o", ms=3, color=line.get_color())
    ax.set_xlabel("engine speed [rpm]")
    ax.set_ylabel("free-gear rattle index [mW]")
    ax.set_ylim(bottom=0.0)
    ax.legend(loc="best", fontsize="small", title=f"{rattle_result.coupling} coupling")
    ax.grid(True, alpha=0.3)
    return ax
