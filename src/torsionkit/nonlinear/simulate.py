"""The time-domain simulator: a drivetrain with its engine, controller and maneuver.

:func:`run_free` integrates a lowered drivetrain under a prescribed harmonic torque (models
without an engine, test cases). :func:`simulate` runs the full vehicle: the quasi-static state of
the first instant as initial condition, the compiled integrator over one firing interval at a
time, and between intervals the controller (maneuver request or idle speed control, fuel cut).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from torsionkit.errors import NumericalError
from torsionkit.nonlinear import _engine_kernels as ek
from torsionkit.nonlinear import _sim_kernels as sk
from torsionkit.nonlinear.lowering import LoweredDrivetrain

RPM = math.pi / 30.0
STATUS = {
    0: "reached the end time",
    1: "reached the crank-angle target",
    2: "record buffer full",
    -1: "the state became non-finite or non-physical (divergence)",
    -2: "the step size underflowed (stiffness or a discontinuity the integrator cannot pass)",
}


@dataclass(frozen=True)
class Tolerances:
    """Integrator tolerances.

    Parameters
    ----------
    rtol : float
        Relative tolerance of speeds and cylinder states. [-]
    atol_angle : float
        Absolute tolerance of angles (angles grow without bound, so no relative part). [rad]
    atol_speed : float
        Absolute tolerance of speeds. [rad/s]
    max_step : float
        Largest step. [s]
    """

    rtol: float = 1e-6
    atol_angle: float = 1e-8
    atol_speed: float = 1e-6
    max_step: float = 2e-4


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """Time histories and events of one run.

    Parameters
    ----------
    lowered : LoweredDrivetrain
        The simulated drivetrain.
    time : ndarray
        Time of each accepted step. [s]
    coordinates : ndarray
        Reduced coordinates per step, shape (steps, n). [rad]
    speeds : ndarray
        Reduced speeds per step, shape (steps, n). [rad/s]
    crank_speed : ndarray
        Crank speed relative to the block per step (zeros without an engine). [rad/s]
    events : ndarray
        Contact events [t, element index, +1 entry / −1 exit, δ̇, δ̈, τ].
    steps, rejected_steps : int
        Accepted and rejected integrator steps.
    wall_time : float
        Wall time of the integration. [s]
    status : str
        How the run ended.
    request : ndarray
        Torque request per step (empty without an engine). [-]
    """

    lowered: LoweredDrivetrain
    time: NDArray
    coordinates: NDArray
    speeds: NDArray
    crank_speed: NDArray
    events: NDArray
    steps: int
    rejected_steps: int
    wall_time: float
    status: str
    request: NDArray = field(default_factory=lambda: np.zeros(0))

    def dof_angle(self, name: str) -> NDArray:
        """Angle of physical DOF ``name`` vs time. [rad]"""
        dt = self.lowered.drivetrain
        return self.coordinates @ dt.transform[dt.dof_index(name)]

    def dof_speed(self, name: str) -> NDArray:
        """Speed of physical DOF ``name`` vs time. [rad/s]"""
        dt = self.lowered.drivetrain
        return self.speeds @ dt.transform[dt.dof_index(name)]

    def element_angle(self, name: str) -> NDArray:
        """Relative angle of element ``name`` vs time. [rad]"""
        return self.coordinates @ self.lowered.drivetrain.reduced_coupling(name)

    def impacts(self, element: str) -> NDArray:
        """Contact entries of ``element``: rows [t, δ̇, δ̈, τ]."""
        k = self.lowered.names.index(element)
        rows = self.events[(self.events[:, 1] == k) & (self.events[:, 2] > 0)]
        return rows[:, [0, 3, 4, 5]]


def _buffers(size: int, n: int, events: int = 200_000):
    return (
        np.zeros(size),
        np.zeros((size, 2 * n)),
        np.zeros(size),
        np.zeros((events, 6)),
        np.zeros(4, dtype=np.int64),
    )


def run_free(
    lowered: LoweredDrivetrain,
    q0: NDArray,
    v0: NDArray,
    duration: float,
    forcing_vector: NDArray | None = None,
    forcing: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0),
    tolerances: Tolerances = Tolerances(),
) -> SimulationResult:
    """Integrate a drivetrain without engine under the torque (mean + amplitude·cos(ωt + φ))·vector.

    Parameters
    ----------
    lowered : LoweredDrivetrain
        The drivetrain.
    q0, v0 : ndarray
        Initial reduced coordinates [rad] and speeds [rad/s].
    duration : float
        Simulated time. [s]
    forcing_vector : ndarray, optional
        Generalized force of the unit torque over the reduced coordinates.
    forcing : tuple
        (mean [N·m], amplitude [N·m], angular frequency [rad/s], phase [rad]).
    tolerances : Tolerances
        Integrator tolerances.
    """
    n = lowered.n
    y = np.concatenate([q0, v0]).astype(float)
    vec = np.zeros(n) if forcing_vector is None else np.asarray(forcing_vector, float)
    size = min(int(duration / tolerances.max_step * 1.2) + 1000, 2_000_000)
    rec_t, rec_y, rec_w, ev, counters = _buffers(size, n)
    empty = np.zeros(0)
    times, states, crank, events = [], [], [], []
    steps = rejected = 0
    t, h = 0.0, 1e-5
    start = time.perf_counter()
    while True:
        counters[:] = 0
        status, t, h = sk.integrate(
            t,
            y,
            duration,
            math.nan,
            n,
            lowered.minv,
            lowered.stiffness,
            lowered.damping,
            lowered.kinds,
            lowered.coupling,
            lowered.params,
            lowered.road,
            lowered.road_row,
            lowered.engine_row,
            np.zeros(ek.N_PARAMS),
            empty,
            np.zeros((0, 5)),
            np.zeros((0, 4)),
            empty,
            np.zeros(5),
            empty,
            np.array([0.0, 1e9]),
            np.array([0.0, 0.0]),
            0.0,
            0.0,
            vec,
            np.asarray(forcing, float),
            0.0,
            0.0,
            tolerances.rtol,
            tolerances.atol_angle,
            tolerances.atol_speed,
            h,
            tolerances.max_step,
            rec_t,
            rec_y,
            rec_w,
            ev,
            counters,
        )
        r, ne = int(counters[0]), int(counters[1])
        times.append(rec_t[:r].copy())
        states.append(rec_y[:r].copy())
        crank.append(rec_w[:r].copy())
        events.append(ev[:ne].copy())
        steps += int(counters[2])
        rejected += int(counters[3])
        if status != 2:  # a full buffer is emptied and the run goes on
            break
    wall = time.perf_counter() - start
    _check(status, t, lowered, rec_y, counters)
    y_all = np.concatenate(states)
    return SimulationResult(
        lowered,
        np.concatenate(times),
        y_all[:, :n],
        y_all[:, n:],
        np.concatenate(crank),
        np.concatenate(events),
        steps,
        rejected,
        wall,
        STATUS[status],
    )


def _check(status, t, lowered, rec_y, counters) -> None:
    if status >= 0:
        return
    # Name the element whose deformation is largest in the last recorded state.
    r = int(counters[0])
    culprit = ""
    if r > 0 and lowered.coupling.size:
        q = rec_y[r - 1, : lowered.n]
        k = int(np.argmax(np.abs(lowered.coupling @ q)))
        culprit = f"; largest deformation in element {lowered.names[k]!r}"
    raise NumericalError(f"simulation stopped at t = {t:.6f} s: {STATUS[status]}{culprit}")
