"""The first instant of a maneuver: the control unit's decision, its torque, the periodic start.

A run starts from the quasi-static state of its first instant (the static equilibrium of the
mean engine torque with the elastic windup and the uniform acceleration of the vehicle). That
state holds only if the engine then delivers the torque it was solved for: the control unit's
first decision (the request, idle speed control, the fuel cut on overrun) and the accessories of
the first instant decide it (:func:`first_instant`). A state solved for the fired engine while
the fuel is cut (or the other way round) starts the shuffle mode with the difference. On that
state the firing's periodic steady response (:func:`periodic_start`) is laid, so that the run
does not start the transient of the firing fluctuation either.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from torsionkit.linear.linearization import LinearBuilder
from torsionkit.linear.orders import coordinate_orders
from torsionkit.nonlinear.engine.control_unit import EngineControlUnit
from torsionkit.nonlinear.engine.controller import ControllerMaps, SpeedDriver
from torsionkit.nonlinear.engine.excitation import TorqueHarmonics
from torsionkit.nonlinear.engine.model import CylinderControl
from torsionkit.nonlinear.timedomain.maneuvers import Maneuver
from torsionkit.toolkit.engine_spec import Engine


@dataclass(frozen=True)
class FirstInstant:
    """The control unit's decision at t = 0 and the mean brake torque it gives.

    Parameters
    ----------
    request : float
        Torque request u of the first firing interval. [-]
    fuel : bool
        Whether the cylinders fire (False: fuel cut on overrun).
    control : CylinderControl
        The cylinder controls of that decision (the cylinders' initial cycle runs on them).
    torque : float
        Mean brake torque at the initial speed: the fired map at ``request``, or the motored
        torque under fuel cut, with the accessories of the first instant. [N·m]
    """

    request: float
    fuel: bool
    control: CylinderControl
    torque: float


def maneuver_control_unit(engine: Engine, maps: ControllerMaps, man: Maneuver) -> EngineControlUnit:
    """Return the control unit of a run of ``man``: idle target, fuel cut, driver if any.

    The driver (a vehicle-speed target) starts from the request of the first instant: the
    schedule's, or the one giving zero brake torque at the initial speed.
    """
    u0 = man.request(0.0)
    feedforward = u0 if u0 is not None else maps.request_for(man.initial_speed, 0.0)
    v_target = man.vehicle_target(0.0)
    driver = None if v_target is None else SpeedDriver(target=v_target, feedforward=feedforward)
    target = man.speed_target(0.0) or engine.control.idle_speed
    return EngineControlUnit.of(engine, maps, target, driver=driver)


def accessory_torque(engine: Engine, air_conditioning: bool) -> float:
    """Accessory load on the crank: the alternator, plus the A/C when on. [N·m]"""
    acc = engine.accessories
    return acc.alternator + (acc.air_conditioning if air_conditioning else 0.0)


def first_instant(
    engine: Engine,
    maps: ControllerMaps,
    man: Maneuver,
    ecu: EngineControlUnit | None = None,
    vehicle_speed: float | None = None,
) -> FirstInstant:
    """Return the decision of the first firing interval of ``man`` and its mean brake torque.

    ``ecu`` (default :func:`maneuver_control_unit`) is not changed: a copy takes the step, on
    the initial speed over one firing interval at that speed; a driver sees ``vehicle_speed``
    [m/s] (None: the driver's request is its feedforward). The maps hold the brake torque with
    the engine's default accessories; the first instant's (the A/C on from t = 0 or not) replace
    them.
    """
    ecu = copy.deepcopy(ecu if ecu is not None else maneuver_control_unit(engine, maps, man))
    speed = float(man.initial_speed)
    interval = 4.0 * math.pi / engine.cylinders / speed
    wanted = man.request(0.0)
    if ecu.driver is not None and vehicle_speed is None:
        wanted = ecu.driver.feedforward
    decision = ecu.step(speed, interval, wanted, vehicle_speed=vehicle_speed)
    mapped = maps.torque(speed, decision.request) if decision.fuel else maps.motored(speed)
    on_at = man.air_conditioning_on_at
    default = accessory_torque(engine, engine.accessories.air_conditioning_on)
    actual = accessory_torque(engine, on_at is not None and on_at <= 0.0)
    control = maps.control(speed, decision.request, decision.fuel)
    return FirstInstant(decision.request, bool(decision.fuel), control, mapped + default - actual)


def periodic_start(
    state, lowered, harmonics: TorqueHarmonics, speed: float, theta: float
) -> tuple[NDArray, NDArray]:
    """Return the periodic part of the steady firing response at crank angle ``theta``.

    The drivetrain linearized at ``state`` (its quasi-static operating state) under the
    engine's torque harmonics at ``speed`` [rad/s] responds at each order k with
    Q_k = Z(kΩ)⁻¹·Σ_j b_j·T_k·e^{−ikφ_j} (the linear order response); at crank angle θ [rad]
    the steady motion is q = Re Σ_k Q_k·e^{ikθ}, v = Re Σ_k ikΩ·Q_k·e^{ikθ}. Added to the
    quasi-static state, a run starts on the periodic steady state of the firing instead of
    starting its transient. Returns (Δq [rad], Δv [rad/s]) in ``lowered``'s coordinates.
    """
    src = state.drivetrain
    w, q = coordinate_orders(LinearBuilder(src).build(state), harmonics, speed)  # q: (orders, n)
    turn = np.exp(1j * harmonics.orders * theta)[:, None]
    dq = np.real(np.sum(q * turn, axis=0))
    dv = np.real(np.sum(1j * w[:, None] * q * turn, axis=0))
    dst = lowered.drivetrain
    if dst is src:
        return dq, dv
    order = [src.dof_index(name) for name in dst.dof_names]
    physical = (src.transform @ np.column_stack([dq, dv]))[order]
    both = np.linalg.lstsq(dst.transform, physical, rcond=None)[0]
    return both[:, 0], both[:, 1]
