"""Time-domain verification of a flagged resonance: harmonic balance against the simulator.

At a flagged (operating point, engine speed, order) the drivetrain is solved twice under the
same prescribed engine torque, its mean plus the one order at that speed and load:

- by harmonic balance (``structural="viscous"``, the simulator's damping model), with Hill
  stability;
- by the compiled simulator from the quasi-static state, after a transient, the order's
  amplitude fitted by least squares (mean, trend, cos, sin) over the last part of the run.

Agreement within a few percent confirms the periodic solution the screen relies on; a stable HB
point the time domain does not settle on, or a large difference, is reported as such.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

RPM = math.pi / 30


@dataclass(frozen=True)
class Verification:
    """HB and time domain at one flagged point.

    Parameters
    ----------
    op : str
        Operating point.
    speed : float
        Engine speed. [rad/s]
    order : float
        Engine order. [-]
    dofs : tuple of str
        DOFs compared.
    hb_amplitude : ndarray
        0-peak speed fluctuation by harmonic balance per DOF. [rad/s]
    td_amplitude : ndarray
        0-peak speed fluctuation fitted to the simulation per DOF. [rad/s]
    stable : bool or None
        Hill stability of the HB point.
    time : ndarray
        Time of the simulated trace (thinned). [s]
    trace : ndarray
        Speed of the last DOF over ``time``. [rad/s]
    fit_start : float
        Start of the fitted interval. [s]
    """

    op: str
    speed: float
    order: float
    dofs: tuple[str, ...]
    hb_amplitude: NDArray
    td_amplitude: NDArray
    stable: bool | None
    time: NDArray
    trace: NDArray
    fit_start: float

    @property
    def difference(self) -> NDArray:
        """Relative difference HB/time domain − 1 per DOF. [-]"""
        return self.hb_amplitude / self.td_amplitude - 1.0


def fit_amplitude(time: NDArray, signal: NDArray, omega: float, start: float) -> float:
    """0-peak amplitude at ``omega`` [rad/s] of ``signal`` after ``start`` [s] (least squares)."""
    keep = time > start
    t = np.linspace(time[keep][0], time[keep][-1], 20_000)
    s = np.interp(t, time[keep], signal[keep])
    a = np.column_stack([np.ones_like(t), t - t[0], np.cos(omega * t), np.sin(omega * t)])
    c = np.linalg.lstsq(a, s, rcond=None)[0]
    return math.hypot(c[2], c[3])


def verify_point(
    model,
    op: str,
    speed: float,
    order: float,
    dofs: tuple[str, ...] = ("engine", "hub", "input_shaft"),
    harmonics: int = 16,
    duration: float = 1.2,
    fit_start: float = 0.8,
) -> Verification:
    """Verify the HB periodic solution at (``op``, ``speed`` [rad/s], ``order``) in time.

    Parameters
    ----------
    model : VehicleModel
        The model.
    op : str
        Operating point (its gear and mean torque hold).
    speed : float
        Engine speed. [rad/s]
    order : float
        Engine order of the excitation. [-]
    dofs : tuple of str
        DOFs whose speed fluctuation is compared.
    harmonics : int
        HB harmonics of the order's base frequency. [-]
    duration, fit_start : float
        Simulated time and start of the fitted interval. [s]
    """
    from torsionkit.linear.operating_point import operating_point
    from torsionkit.nonlinear.hb_drivetrain import DrivetrainHB
    from torsionkit.nonlinear.lowering import lower, static_coordinates
    from torsionkit.nonlinear.simulate import run_free

    point = operating_point(op)
    hb = DrivetrainHB(model, point, harmonics=harmonics, orders=(order,), structural="viscous")
    dofs = tuple(d for d in dofs if d in hb.dt.dof_names)
    solved = hb.solve_at([speed])
    state = hb.solver.solve(dataclasses.replace(point, engine_speed=speed))
    low = lower(hb.dt)
    q0, v0 = static_coordinates(low, state)
    h = hb.excitation(speed)
    c = h.total()[int(np.flatnonzero(np.isclose(h.orders, order))[0])]
    omega = order * speed
    run = run_free(
        low,
        q0,
        v0,
        duration,
        hb.dt.transform.T @ hb.dt.engine_input(),
        (point.engine_torque, abs(c), omega, math.atan2(c.imag, c.real)),
    )
    td = np.array([fit_amplitude(run.time, run.dof_speed(d), omega, fit_start) for d in dofs])
    ours = np.array([solved.dof_speed(d, order)[0] for d in dofs])
    step = max(1, run.time.size // 3000)
    return Verification(
        op,
        speed,
        order,
        dofs,
        ours,
        td,
        solved.stable[0],
        run.time[::step],
        run.dof_speed(dofs[-1])[::step],
        fit_start,
    )
