"""Figures of a time-domain simulation (``SimulationResult.plot`` delegates here).

Each function draws on a given matplotlib axis (or a new figure) and returns the axis; nothing
is written to disk here.
"""

from __future__ import annotations

import math

import numpy as np

from torsionkit.errors import ConfigurationError
from torsionkit.reports._axes import axis

RPM = math.pi / 30.0


def speeds(result, dofs=None, ax=None):
    """Crank speed and DOF speeds [rpm] vs time [s]."""
    ax = axis(ax)
    ax.plot(result.time, result.crank_speed / RPM, label="crank (relative to block)", lw=0.8)
    for name in dofs or ():
        ax.plot(result.time, result.dof_speed(name) / RPM, label=name, lw=0.8)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("speed [rpm]")
    ax.legend(loc="best", fontsize="small")
    ax.grid(True, alpha=0.3)
    return ax


def orders(result, signal="crank", order=None, ax=None, versus="time"):
    """Tracked order amplitude of ``signal`` per crank-angle window vs time or mean speed."""
    ax = axis(ax)
    keys = [k for k in result.orders if k[0] == signal and (order is None or k[1] == order)]
    if not keys:
        raise ConfigurationError(
            f"no tracked order of {signal!r}; tracked: "
            + ", ".join(f"{s}:{k:g}" for s, k in result.orders)
        )
    for key in keys:
        tr = result.orders[key]
        x = tr.time if versus == "time" else tr.speed / RPM
        ax.plot(x, tr.amplitude, label=f"{signal} order {key[1]:g}", lw=0.9)
    ax.set_xlabel("time [s]" if versus == "time" else "window mean crank speed [rpm]")
    ax.set_ylabel("amplitude (0-peak, signal unit)")
    ax.legend(loc="best", fontsize="small")
    ax.grid(True, alpha=0.3)
    return ax


def friction(result, ax=None):
    """Clutch and synchronizer torques [N·m] vs time, with their stick (+) and slip (×) events."""
    ax = axis(ax)
    for k, name in enumerate(result.lowered.friction_names):
        torque = result.friction_torque[:, k]
        if not np.any(torque):
            continue
        (line,) = ax.plot(result.time, torque, label=name, lw=0.8)
        ev = result.friction_events(name)
        for kind, marker in ((2, "+"), (-2, "x")):
            sel = ev[:, 1] == kind
            ax.plot(ev[sel, 0], ev[sel, 2], marker, color=line.get_color(), ms=6)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("transmitted torque [N·m]")
    ax.legend(loc="best", fontsize="small")
    ax.grid(True, alpha=0.3)
    return ax


def rattle(metrics, ax=None):
    """Collisions per second and impact power per 0.02 s window of one backlash element."""
    ax = axis(ax)
    w = metrics.windows
    ax.step(w["window_start_s"], w["impact_power_w"] * 1e3, where="post", lw=0.8)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("impact power [mW]")
    ax.set_title(f"{metrics.element}: {metrics.impacts} impacts")
    ax.grid(True, alpha=0.3)
    return ax
