"""The engine in the time domain: rigid crankshaft and flywheel, controller and idle control.

The compiled kernels integrate crank angle by crank angle (RK4, fixed angle step) the crank
speed with the variable inertia J(θ) = J₀ + Σ m·x′² and every cylinder's mass and temperature.
The controller runs once per firing interval (as an engine control unit does): idle speed control
or a torque-request schedule → maps → manifold pressure (acting at once) and the cylinder controls
latched at each intake valve closing; fuel cut on overrun (the
:class:`~torsionkit.nonlinear.engine.control_unit.EngineControlUnit`, which the drivetrain
simulator steps too).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from torsionkit.errors import ConfigurationError, NumericalError
from torsionkit.nonlinear.engine import _kernels as kern
from torsionkit.nonlinear.engine.control_unit import EngineControlUnit
from torsionkit.nonlinear.engine.controller import ControllerMaps
from torsionkit.nonlinear.engine.crank import mean_oscillating_inertia
from torsionkit.nonlinear.engine.model import EngineModel

RPM = math.pi / 30.0


@dataclass(frozen=True, eq=False)
class EngineRun:
    """Time histories of an engine simulation, one sample per integration step.

    Parameters
    ----------
    theta : ndarray
        Crank angle. [rad]
    time : ndarray
        Time. [s]
    speed : ndarray
        Crank speed. [rad/s]
    gas_torque, inertia_torque : ndarray
        Crank torque from gas and from the oscillating masses. [N·m]
    request : ndarray
        Torque request per step (held over each firing interval). [-]
    firing : ndarray
        Whether the cylinders were fuelled, per step.
    """

    theta: NDArray
    time: NDArray
    speed: NDArray
    gas_torque: NDArray
    inertia_torque: NDArray
    request: NDArray
    firing: NDArray


def simulate_engine(
    model: EngineModel,
    maps: ControllerMaps,
    duration: float,
    *,
    initial_speed: float,
    request: Callable[[float, float], float] | None = None,
    idle_target: float | None = None,
    load: Callable[[float, float], float] | None = None,
    extra_inertia: float = 0.0,
    misfire: tuple[int, ...] = (),
    air_conditioning: Callable[[float], bool] | None = None,
    step: float = math.radians(1.0),
) -> EngineRun:
    """Simulate the engine alone (rigid crank and flywheel, plus ``extra_inertia`` [kg·m²]).

    Parameters
    ----------
    model : EngineModel
        The engine.
    maps : ControllerMaps
        Controller maps (see :func:`~torsionkit.nonlinear.engine.controller.build_maps`).
    duration : float
        Simulated time. [s]
    initial_speed : float
        Crank speed at t = 0. [rad/s]
    request : callable, optional
        (t [s], ω [rad/s]) → torque request u; default: idle speed control.
    idle_target : float, optional
        Idle speed target [rad/s] (default: the engine's idle speed).
    load : callable, optional
        (t, ω) → external load torque on the crank [N·m] (besides friction and accessories).
    extra_inertia : float
        Inertia turning rigidly with the crank. [kg·m²]
    misfire : tuple of int
        Cylinder numbers that never fire.
    air_conditioning : callable, optional
        t → A/C compressor on (its torque comes from the engine's accessories).
    step : float
        Crank-angle step. [rad]
    """
    e = model.engine
    if e.cylinder_nodes is not None:
        raise ConfigurationError(
            f"engine {e.name!r}: cylinder_nodes = {list(e.cylinder_nodes)} is a flexible "
            "crankshaft, which the engine-alone run (a rigid crank) does not model; simulate the "
            "drivetrain that holds the throws instead"
        )
    n = e.cylinders
    params = model.params
    phases = np.array(e.phases, float)
    ecu = EngineControlUnit.of(e, maps, idle_target, idle_at_zero_request=False)
    inertia0 = e.rigid_inertia + extra_inertia
    fric_w = np.array(e.friction.speed, float)
    fric_t = np.array(e.friction.torque, float)
    mask = np.array([0.0 if (j + 1) in misfire else 1.0 for j in range(n)])
    u0 = request(0.0, initial_speed) if request is not None else ecu.idle.feedforward
    y, latch, residual, cyl_controls = _initial_state(model, maps, initial_speed, u0, phases, mask)
    span = 4 * math.pi / n
    segments = []
    theta, t = 0.0, 0.0
    requests, firings = [], []
    measured, interval = float(y[0]), span / float(y[0])
    while t < duration:
        # The controller sees the segment-mean speed (angle over time, as an ECU measures it);
        # a sample at a fixed crank angle would be biased by the firing-order fluctuation.
        omega = float(y[0])
        wanted = request(t, measured) if request is not None else None
        u, fires, demand = ecu.step(measured, interval, wanted, map_speed=omega)
        acc = e.accessories
        ac_on = air_conditioning(t) if air_conditioning is not None else acc.air_conditioning_on
        external = acc.alternator + (acc.air_conditioning if ac_on else 0.0)
        if load is not None:
            external += load(t, omega)
        out = np.zeros((5, int(span / step + 0.5)))
        steps = kern.engine_segment(
            theta,
            y,
            params,
            phases,
            cyl_controls,
            latch,
            residual,
            demand,
            mask,
            inertia0,
            external,
            fric_w,
            fric_t,
            span,
            step,
            out,
        )
        if steps < 0:
            k = -steps - 1
            raise NumericalError(
                f"engine simulation left the physical range at t = {t + out[1, :k].sum():.4f} s, "
                f"crank angle {math.degrees(out[0, k]):.1f} deg (speed {out[2, k] / RPM:.0f} rpm)"
            )
        segments.append(out)
        requests.append(np.full(out.shape[1], u))
        firings.append(np.full(out.shape[1], fires))
        theta += span
        interval = float(out[1].sum())
        measured = span / interval
        t += interval
    data = np.concatenate(segments, axis=1)
    time = np.concatenate([[0.0], np.cumsum(data[1])[:-1]])
    return EngineRun(
        data[0], time, data[2], data[3], data[4], np.concatenate(requests), np.concatenate(firings)
    )


def _initial_state(model, maps, speed, u, phases, mask):
    """Engine state [ω, masses, temperatures] and cylinder data at θ = 0 from the steady cycle."""
    mass, temperature, latch, residual, cyl = model.initial_cylinders(
        maps.control(speed, u, True), speed
    )
    cyl[:, kern.U_FIRE] *= mask
    y = np.concatenate([[speed], mass, temperature])
    return y, latch, residual, cyl


def mean_inertia(model: EngineModel, extra_inertia: float = 0.0) -> float:
    """Cycle-mean inertia of the rigid crank: J₀ + n·m·mean(x′²) + extra. [kg·m²]"""
    e = model.engine
    osc = mean_oscillating_inertia(e.oscillating_mass, e.crank_radius, e.rod_ratio)
    return e.rigid_inertia + extra_inertia + e.cylinders * osc
