"""The simulator run of a model driven by a torque source (no engine) through a maneuver.

The source's order spectrum acts at the angle of its DOF (relative to the housing) as the
compiled kernels' prescribed torque; its mean torque is that of a speed controller holding the
source's DOF on the maneuver's speed: the initial speed, then its engine-speed target table when
it has one. The controller's torque is the feed-forward T_ff = T_bal(Ω*) + J·dΩ*/dt (the torque
balancing the drag and road loads at the target speed Ω*, and the inertia J of the source's
kinematic group referred to its DOF times the target's slope) plus a proportional-integral
correction on the speed error. It is set once per revolution of the source from that
revolution's mean speed, which holds none of the orders (integer orders average out over a
revolution): the controller acts below the first order only. Its proportional gain
K_p = ``SPEED_GAIN``·J_s/T_rev (J_s the inertia of the source's own coordinate, T_rev the
revolution's duration) keeps the sampled loop stable on the inertia the torque meets first; the
integral gain is K_p·``SPEED_INTEGRAL``. The run starts on the quasi-static state at the
initial speed with the linear periodic response to the spectrum laid on it
(:func:`~torsionkit.nonlinear.timedomain.initial_state.periodic_start`), so that a steady-speed
maneuver starts on its steady state. A measured torque vs time (the source's ``torque_file``)
is applied as it is instead, without a controller.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from torsionkit.errors import ConfigurationError
from torsionkit.linear.orders import source_harmonics
from torsionkit.nonlinear.engine.excitation import _read_two_columns
from torsionkit.nonlinear.timedomain import _kernels as sk
from torsionkit.nonlinear.timedomain.initial_state import periodic_start
from torsionkit.nonlinear.timedomain.lowering import lower, set_carrier_speeds, static_coordinates
from torsionkit.nonlinear.timedomain.maneuvers import Maneuver
from torsionkit.nonlinear.timedomain.simulation import (
    SimulationResult,
    Tolerances,
    _FrictionSchedule,
    _order_tracker,
    _Run,
    _start_dry_friction,
)
from torsionkit.nonlinear.timedomain.status import RunStatus
from torsionkit.toolkit.assembly import assemble
from torsionkit.toolkit.operating_points import OperatingPoint, StaticSolver

SPEED_GAIN = 0.25
"""Speed change per revolution the proportional correction asks for, per unit error. [-]"""
SPEED_INTEGRAL = 2 * math.pi * 0.5
"""Integral over proportional gain of the source's speed controller. [1/s]"""


class SpeedTarget:
    """The maneuver's speed of the source's DOF vs time: the target table, else the initial one.

    Parameters
    ----------
    man : Maneuver
        The maneuver (``initial_speed``, ``speed_target_times``/``speed_target_values``).
    """

    def __init__(self, man: Maneuver):
        self.times = np.asarray(man.speed_target_times, float)
        self.values = np.asarray(man.speed_target_values, float)
        self.initial = float(man.initial_speed)

    def speed(self, t: float) -> float:
        """Target speed at time ``t`` [s]. [rad/s]"""
        if self.times.size == 0:
            return self.initial
        return float(np.interp(t, self.times, self.values))

    def slope(self, t: float) -> float:
        """Slope of the target speed at time ``t`` [s] (the segment's, 0 outside). [rad/s²]"""
        if self.times.size < 2 or not self.times[0] <= t < self.times[-1]:
            return 0.0
        k = int(np.searchsorted(self.times, t, side="right")) - 1
        span = self.times[k + 1] - self.times[k]
        return float((self.values[k + 1] - self.values[k]) / span) if span > 0 else 0.0


def read_torque_table(path: Path) -> np.ndarray:
    """Read a measured torque: rows ``time [s] ; torque [N·m]``, times strictly increasing.

    Returns an array (rows, 2) of times [s] and torques [N·m].

    Raises
    ------
    ModelError
        Naming the file, the row and its text: unreadable, a row that is not two numbers, times
        that do not increase.
    """
    return _read_two_columns(path, "time [s]", "torque [N*m]")


def group_inertia(state) -> float:
    """Inertia of the source's kinematic group referred to its DOF, Σ J_i·(Ω_i/Ω_s)². [kg·m²]"""
    dt = state.drivetrain
    speeds = np.asarray(state.speeds, float)
    reference = speeds[dt.dof_index(dt.engine_dofs[0])]
    return float(dt.inertias @ (speeds / reference) ** 2)


def simulate_source(
    model,
    man: Maneuver,
    *,
    mounts: str | None = None,
    tolerances: Tolerances | None = None,
    progress=None,
    friction_regularization: float | None = None,
    slip: bool = False,
    order_signals: tuple[str, ...] | None = None,
    orders: tuple[float, ...] | None = None,
    cycle_windows: bool = False,
    base_dir: Path | None = None,
) -> SimulationResult:
    """Simulate ``model``, driven by its torque source, through ``man`` (see the module docs).

    Parameters as :func:`~torsionkit.nonlinear.timedomain.simulation.simulate` (``tolerances``
    None: the defaults); the order signals default to ``crank`` (the source's DOF relative to
    the housing) and the orders to the source's. The result's ``crank_speed`` is the speed of
    the source's DOF relative to the housing, ``request`` the mean torque [N·m] per step (the
    controller's, or the measured torque at each revolution's start).

    A source with a measured ``torque_file`` (read from ``base_dir``, the model file's folder)
    applies it instead of the mean torque and the spectrum: the run starts on the quasi-static
    state at the maneuver's initial speed under the table's first torque, and no controller acts
    (the speed is the drivetrain's response).
    """
    source = model.torque_source
    if source is None or model.engine is not None:
        raise ConfigurationError(
            "simulate_source needs a model without engine, with a torque source"
        )
    tolerances = tolerances if tolerances is not None else Tolerances()
    locked = assemble(model, man.gear, mounts)
    dt = assemble(model, man.gear, mounts, slip=True) if (slip or man.shifts) else locked
    low = lower(dt, friction_regularization=friction_regularization)
    n = low.n
    frictions = _FrictionSchedule(low, man)
    solver = StaticSolver(locked, source_mean=False)
    target = SpeedTarget(man)

    def feedforward(t: float) -> tuple[float, float]:
        speed = max(target.speed(t), 1e-3)
        point = OperatingPoint(man.name, man.gear, speed, None, man.vehicle_speed)
        state = solver.solve(point)
        return state.engine_torque, group_inertia(state)

    table = None
    if source.torque_file is not None:
        if base_dir is None:
            raise ConfigurationError(
                f"the torque source {source.name!r} reads its torque_file from the model "
                "file's folder: give base_dir"
            )
        table = read_torque_table(Path(base_dir) / source.torque_file)
        torque0, inertia = float(table[0, 1]), 1.0
    else:
        torque0, inertia = feedforward(0.0)
        torque0 += inertia * target.slope(0.0)
    point = OperatingPoint(man.name, man.gear, man.initial_speed, torque0, man.vehicle_speed)
    state = solver.solve(point)
    q0, v0 = static_coordinates(low, state)
    order_values = source.order_values
    if table is None:
        harmonics = source_harmonics(model)
        theta = float(low.engine_row @ q0)
        dq, dv = periodic_start(state, low, harmonics(man.initial_speed), man.initial_speed, theta)
        q0, v0 = q0 + dq, v0 + dv
    y = np.concatenate([q0, v0])
    local = locked.effective_inertia(locked.engine_dofs[0])
    vector = np.asarray(low.engine_row, float)
    run = _Run(low, 400_000)
    tracked = tuple(orders) if orders is not None else tuple(float(k) for k in order_values)
    signals = order_signals if order_signals is not None else ("crank",)
    run.tracker = _order_tracker(low, signals, tracked, 1, cycle_windows)
    frictions.initial(run.params)
    set_carrier_speeds(low, run.params, v0)
    clutches = set(low.friction_rows)
    _start_dry_friction(low, run.params, v0, [k for k in low.stick_slip_rows if k not in clutches])
    engine = sk.KernelEngine.none()
    t, h = 0.0, 1e-5
    measured = float(man.initial_speed)
    integral = 0.0
    status = 0
    measured_torque = (
        sk.Prescribed(
            vector,
            np.zeros(4),
            table_time=np.ascontiguousarray(table[:, 0]),
            table_torque=np.ascontiguousarray(table[:, 1]),
        )
        if table is not None
        else None
    )
    while t < man.duration:
        goal = target.speed(t)
        if measured_torque is not None:
            mean = float(np.interp(t, table[:, 0], table[:, 1]))
            prescribed = measured_torque
        else:
            ff, _ = feedforward(t) if target.times.size else (torque0, inertia)
            kp = SPEED_GAIN * local * abs(measured) / (2.0 * math.pi)
            error = goal - measured + SPEED_INTEGRAL * integral
            mean = ff + inertia * target.slope(t) + kp * error
            coefficients = source.coefficients(max(measured, 0.0))
            prescribed = sk.Prescribed(
                vector,
                np.array([mean, 0.0, 0.0, 0.0]),
                vector,
                0.0,
                np.asarray(order_values, float),
                np.ascontiguousarray(coefficients.real),
                np.ascontiguousarray(coefficients.imag),
            )
        t_start, theta_start = t, float(low.engine_row @ y[:n])
        t_revolution = min(man.duration, t + 2.0 * math.pi / max(abs(measured), 1.0))
        set_carrier_speeds(low, run.params, y[n : 2 * n])
        while True:  # one revolution, in pieces where the friction capacities change
            gear = frictions.update(run.params, t)
            t_stop = min(t_revolution, frictions.next_update(t))
            status, t, h = run.integrate(
                t,
                y,
                t_stop,
                math.nan,
                engine,
                None,
                None,
                tolerances,
                h,
                request=mean,
                gear=gear,
                prescribed=prescribed,
            )
            if status == RunStatus.BUFFER_FULL:  # the chunk is kept; the revolution goes on
                continue
            if status != RunStatus.END or t >= t_revolution:
                break
        if not RunStatus(status).ok:
            break
        if t > t_start:
            measured = (float(low.engine_row @ y[:n]) - theta_start) / (t - t_start)
            integral += (goal - measured) * (t - t_start)
        if progress is not None:
            progress(t)
        if man.stop_speed is not None and measured >= man.stop_speed:
            break
    result = run.result(status, t, with_request=True)
    return dataclasses.replace(result, crank_speed=result.speeds @ low.engine_row)
