"""The crank-angle resolved engine at steady speed: cylinder cycles, torque, mean pressures.

:class:`EngineModel` lowers an :class:`~torsionkit.toolkit.engine_spec.Engine` to the kernels'
parameter array and runs cylinder cycles at constant speed (RK4 in crank angle, 1° steps by
default: IMEP within 0.01 % of 0.125° steps, see the tests; several cycles until the residual
gas settles). Cylinders with equal controls share one
cycle computation, phased by their firing angles; a misfiring cylinder runs its own (motored).

Outputs (:class:`SteadyState`): crank torque vs crank angle (gas, oscillating-inertia, friction
and accessories, the paper's Fig. 2), cylinder pressure, IMEP/BMEP/FMEP, and the torque harmonics
per order with firing phases, the excitation consumed by the linear order response and harmonic
balance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from torsionkit.errors import ConfigurationError, NumericalError
from torsionkit.nonlinear.engine import _kernels as kern
from torsionkit.nonlinear.engine.crank import piston_travel
from torsionkit.nonlinear.engine.excitation import (
    TorqueHarmonics,
    crank_torque_parts,
    cylinder_torque_parts,
    harmonics_of_trace,
)
from torsionkit.toolkit.engine_spec import Engine

RPM = math.pi / 30.0
BAR = 1e5


@dataclass(frozen=True)
class CylinderControl:
    """Operating conditions of one cylinder for one cycle.

    Parameters
    ----------
    intake_pressure : float
        Intake manifold pressure. [Pa]
    air_fuel_ratio : float
        Air-fuel mass ratio. [-]
    combustion_start : float
        Start of combustion relative to firing TDC (negative: before TDC), i.e. minus the spark
        advance (SI) or the start of combustion (diesel). [rad]
    burn_duration : float
        Combustion duration. [rad]
    firing : bool
        False for a misfire or fuel cut (the cylinder is motored).
    """

    intake_pressure: float
    air_fuel_ratio: float
    combustion_start: float
    burn_duration: float
    firing: bool = True

    def vector(self) -> NDArray:
        """Return the kernels' control vector."""
        return np.array(
            [
                self.intake_pressure,
                self.air_fuel_ratio,
                self.combustion_start,
                self.burn_duration,
                1.0 if self.firing else 0.0,
            ]
        )


@dataclass(frozen=True, eq=False)
class SteadyState:
    """The engine at constant speed and controls, over one 720° cycle.

    Parameters
    ----------
    speed : float
        Crank speed. [rad/s]
    angle : ndarray
        Crank angle of the cycle, cylinder 1 firing TDC at 0. [rad]
    pressure : ndarray
        Cylinder pressure per cylinder, shape (cylinders, samples). [Pa]
    gas_torque, inertia_torque : ndarray
        Crank torque of all cylinders from gas and from the oscillating masses. [N·m]
    friction_torque : float
        Friction torque at this speed. [N·m]
    accessory_torque : float
        Accessory load. [N·m]
    imep : ndarray
        Net indicated mean effective pressure per cylinder (over 720°). [Pa]
    fuel_mass : ndarray
        Fuel burnt per cylinder per cycle. [kg]
    trapped_mass : ndarray
        Cylinder mass at intake valve closing. [kg]
    harmonics : TorqueHarmonics
        Harmonics of cylinder 1's torque (gas + inertia) with the firing phases of all.
    total_harmonics : ndarray
        Complex 0-peak coefficients of the total crank torque per order. [N·m]
    displacement : float
        Total displacement. [m³]
    """

    speed: float
    angle: NDArray
    pressure: NDArray
    gas_torque: NDArray
    inertia_torque: NDArray
    friction_torque: float
    accessory_torque: float
    imep: NDArray
    fuel_mass: NDArray
    trapped_mass: NDArray
    harmonics: TorqueHarmonics
    total_harmonics: NDArray
    displacement: float

    @property
    def crank_torque(self) -> NDArray:
        """Torque at the crankshaft (gas + inertia − friction − accessories) vs angle. [N·m]"""
        return self.gas_torque + self.inertia_torque - self.friction_torque - self.accessory_torque

    @property
    def block_torque(self) -> NDArray:
        """Reaction torque on the engine block (for the mounts) vs angle. [N·m]

        The crank train's gas and inertia torque reacts on the block, and friction and the
        accessories (driven by the crank, mounted on the block) react there too, so that crank
        and block torques sum to zero inside the engine.
        """
        return (
            -(self.gas_torque + self.inertia_torque) + self.friction_torque + self.accessory_torque
        )

    @property
    def brake_torque(self) -> float:
        """Mean brake torque. [N·m]"""
        return float(np.mean(self.crank_torque))

    @property
    def indicated_torque(self) -> float:
        """Mean indicated (gas) torque. [N·m]"""
        return float(np.mean(self.gas_torque))

    @property
    def mean_imep(self) -> float:
        """IMEP averaged over the cylinders. [Pa]"""
        return float(np.mean(self.imep))

    @property
    def fmep(self) -> float:
        """Friction mean effective pressure, T_f·4π/V_d,total. [Pa]"""
        return self.friction_torque * 4 * math.pi / self.displacement

    @property
    def bmep(self) -> float:
        """Brake mean effective pressure, T_b·4π/V_d,total. [Pa]"""
        return self.brake_torque * 4 * math.pi / self.displacement

    def to_dataframe(self) -> pd.DataFrame:
        """Torque trace: crank angle [deg], gas, inertia and crank torque [N·m], pressures [bar]."""
        data = {
            "crank_angle_deg": np.degrees(self.angle),
            "gas_torque_nm": self.gas_torque,
            "inertia_torque_nm": self.inertia_torque,
            "crank_torque_nm": self.crank_torque,
        }
        for j, p in enumerate(self.pressure, start=1):
            data[f"pressure_cyl{j}_bar"] = p / BAR
        return pd.DataFrame(data)


class EngineModel:
    """An engine component lowered to the compiled kernels.

    Parameters
    ----------
    engine : Engine
        The engine parameters; needs the thermodynamic description (valves, manifolds,
        combustion, fuel, heat transfer).
    step : float
        Crank-angle step of the cycle integration. [rad]
    cycles : int
        Cycles run before the one reported (residual gas settles in 2-3).
    """

    def __init__(self, engine: Engine, step: float = math.radians(1.0), cycles: int = 4):
        missing = [
            name
            for name in ("valves", "manifolds", "combustion", "heat_transfer", "fuel")
            if getattr(engine, name) is None
        ]
        if missing or engine.compression_ratio is None:
            raise ConfigurationError(
                f"engine {engine.name!r} has no thermodynamic description (missing: "
                f"{', '.join(missing or ['compression_ratio'])}); use its pressure trace instead"
            )
        self.engine = engine
        self.step = step
        self.cycles = cycles
        self.params = lower(engine)

    def cylinder_cycle(self, control: CylinderControl, speed: float):
        """Run one cylinder to a periodic cycle; return (angle, pressure, record) arrays."""
        manifolds = self.engine.manifolds
        p0 = control.intake_pressure
        v_bdc = kern.cylinder_volume(math.pi, self.params)
        m0 = p0 * v_bdc / (kern.R_GAS * manifolds.intake_temperature)
        t0 = manifolds.intake_temperature
        # Start at firing TDC with the charge compressed from BDC (isentropic guess).
        v_tdc = kern.cylinder_volume(0.0, self.params)
        t_start = t0 * (v_bdc / v_tdc) ** 0.35
        traces, record = kern.run_cycles(
            self.params, control.vector(), speed, self.step, self.cycles, m0, t_start
        )
        if record[0] < 0:
            raise NumericalError(
                f"engine cycle diverged at {speed / RPM:.0f} rpm, local crank angle "
                f"{math.degrees(record[1]):.1f} deg (controls {control}); try a smaller step"
            )
        return traces, record

    def initial_cylinders(
        self, control: CylinderControl, speed: float, theta: float = 0.0
    ) -> tuple[NDArray, NDArray, NDArray, NDArray, NDArray]:
        """Cylinder states for a simulation starting at crank angle ``theta`` [rad].

        Each cylinder takes the periodic steady cycle at ``speed`` [rad/s] and ``control`` at its
        own local angle; its latched cycle data (fuel, and the pressure, volume and temperature at
        intake valve closing, from the trapped mass at intake temperature) and residual mass come
        from the same cycle.

        Returns
        -------
        mass, temperature : ndarray
            Per cylinder. [kg], [K]
        latch : ndarray
            Per cylinder [fuel mass, p_ivc, V_ivc, T_ivc]. [kg, Pa, m³, K]
        residual : ndarray
            Residual mass per cylinder. [kg]
        controls : ndarray
            The kernels' control vector per cylinder.
        """
        traces, record = self.cylinder_cycle(control, speed)
        phases = np.array(self.engine.phases, float)
        local = np.mod(theta - phases, 4 * math.pi)
        mass = np.interp(local, traces[0], traces[3], period=4 * math.pi)
        temperature = np.interp(local, traces[0], traces[2], period=4 * math.pi)
        ivc = (self.params[kern.IV_OPEN] + self.params[kern.IV_DUR]) % (4 * math.pi)
        volume = kern.cylinder_volume(ivc, self.params)
        t_intake = self.engine.manifolds.intake_temperature
        n = phases.size
        latch = np.tile(
            [record[0], record[1] * kern.R_GAS * t_intake / volume, volume, t_intake], (n, 1)
        )
        residual = np.full(n, record[2])
        controls = np.tile(control.vector(), (n, 1))
        return mass, temperature, latch, residual, controls

    def brake_torque(self, speed: float, control: CylinderControl) -> float:
        """Mean brake torque with all cylinders alike: n·∮p dV/(4π) − friction − accessories.

        The mean of the gas torque (p − p_cc)·A·x′ over 720° is ∮p dV/(4π) exactly (∮dV = 0), and
        the oscillating-inertia torque has zero mean. [N·m]
        """
        e = self.engine
        traces, _ = self.cylinder_cycle(control, speed)
        work = _cycle_work(traces[1], _volume(e, self.params[kern.VC], traces[0]))
        accessories = _accessory_torque(e)
        return e.cylinders * work / (4 * math.pi) - e.friction_torque(speed) - accessories

    def steady_state(
        self,
        speed: float,
        controls: list[CylinderControl] | CylinderControl,
        accessories: float | None = None,
        max_order: float = 12.0,
    ) -> SteadyState:
        """Return the engine at constant ``speed`` [rad/s] with per-cylinder (or common) controls.

        ``accessories`` [N·m] defaults to the alternator plus the A/C when it is on.
        """
        e = self.engine
        n = e.cylinders
        if not speed > 0:
            raise ConfigurationError(f"engine speed must be > 0 (got {speed!r} rad/s)")
        if isinstance(controls, CylinderControl):
            controls = [controls] * n
        if len(controls) != n:
            raise ConfigurationError(f"{n} cylinder controls needed, got {len(controls)}")
        cache: dict = {}
        samples = None
        pressure_local, records = [], []
        for control in controls:
            if control not in cache:
                cache[control] = self.cylinder_cycle(control, speed)
            traces, record = cache[control]
            samples = traces.shape[1]
            pressure_local.append(traces[1])
            records.append(record)
        theta = np.arange(samples) * (4 * math.pi / samples)
        phases = np.array(e.phases)
        # Each cylinder's periodic trace at its own local angle (the grids coincide when the
        # phases are multiples of the step; otherwise linear interpolation).
        pressure = np.array(
            [
                np.interp(
                    np.mod(theta - phases[j], 4 * math.pi),
                    theta,
                    pressure_local[j],
                    period=4 * math.pi,
                )
                for j in range(n)
            ]
        )
        gas, inertia = crank_torque_parts(e, theta, pressure, speed)
        volume = _volume(e, self.params[kern.VC], theta)
        work = np.array([_cycle_work(pressure_local[j], volume) for j in range(n)])
        imep = work * np.array(e.gas_scaling) / e.displacement  # the variation scales the work
        friction = e.friction_torque(speed)
        if accessories is None:
            accessories = _accessory_torque(e)
        single_gas, single_inertia = cylinder_torque_parts(e, theta, pressure_local[0], speed)
        harmonics = harmonics_of_trace(
            single_gas + single_inertia, phases, max_order, single_gas, e.gas_scaling
        )
        total = harmonics_of_trace(gas + inertia, np.zeros(1), max_order).coefficients
        return SteadyState(
            speed=speed,
            angle=theta,
            pressure=pressure,
            gas_torque=gas,
            inertia_torque=inertia,
            friction_torque=friction,
            accessory_torque=float(accessories),
            imep=imep,
            fuel_mass=np.array([rec[0] for rec in records]),
            trapped_mass=np.array([rec[1] for rec in records]),
            harmonics=harmonics,
            total_harmonics=total,
            displacement=e.total_displacement,
        )


def _volume(engine: Engine, clearance: float, theta: NDArray) -> NDArray:
    """Cylinder volume over crank angles: clearance + A·x(θ). [m³]"""
    travel = piston_travel(theta, engine.crank_radius, engine.rod_ratio, engine.pin_offset)
    return clearance + 0.25 * math.pi * engine.bore**2 * travel


def _accessory_torque(engine: Engine) -> float:
    """Accessory load in the engine's default state: alternator, plus the A/C when on. [N·m]"""
    acc = engine.accessories
    return acc.alternator + (acc.air_conditioning if acc.air_conditioning_on else 0.0)


def _cycle_work(pressure: NDArray, volume: NDArray) -> float:
    """∮p dV over a periodic cycle (trapezoid on the closed loop). [J]"""
    dv = np.diff(np.append(volume, volume[0]))
    p_mid = 0.5 * (pressure + np.roll(pressure, -1))
    return float(np.sum(p_mid * dv))


def lower(engine: Engine) -> NDArray:
    """Pack an engine's thermodynamic parameters into the kernels' array (SI)."""
    v = engine.valves
    man = engine.manifolds
    comb = engine.combustion
    heat = engine.heat_transfer
    fuel = engine.fuel
    p = np.zeros(kern.N_PARAMS)
    p[kern.BORE] = engine.bore
    p[kern.CRANK] = engine.crank_radius
    p[kern.ROD] = engine.conrod
    p[kern.OFFSET] = engine.pin_offset
    p[kern.VC] = engine.displacement / (engine.compression_ratio - 1.0)
    p[kern.AREA] = 0.25 * math.pi * engine.bore**2
    p[kern.IV_N], p[kern.IV_D], p[kern.IV_L] = v.intake_count, v.intake_diameter, v.intake_max_lift
    p[kern.IV_OPEN], p[kern.IV_DUR] = v.intake_window[0], v.intake_duration
    p[kern.EV_N], p[kern.EV_D], p[kern.EV_L] = (
        v.exhaust_count,
        v.exhaust_diameter,
        v.exhaust_max_lift,
    )
    p[kern.EV_OPEN], p[kern.EV_DUR] = v.exhaust_window[0], v.exhaust_duration
    p[kern.CD] = v.discharge_coefficient
    p[kern.T_IM] = man.intake_temperature
    p[kern.P_EM] = man.exhaust_pressure
    p[kern.T_EM] = man.exhaust_temperature
    p[kern.T_WALL] = heat.wall_temperature
    p[kern.C1], p[kern.C1_GE], p[kern.C2] = heat.c1, heat.c1_gas_exchange, heat.c2
    p[kern.LHV] = fuel.lower_heating_value
    p[kern.ETA_C] = fuel.combustion_efficiency
    p[kern.W_A], p[kern.W_M] = comb.wiebe_a, comb.wiebe_m
    p[kern.PRE_FRAC], p[kern.PRE_M] = comb.premixed_fraction, comb.premixed_m
    p[kern.PRE_RATIO] = comb.premixed_duration_ratio
    p[kern.P_CC] = engine.crankcase_pressure
    p[kern.M_OSC] = engine.oscillating_mass
    p[kern.DIESEL] = 1.0 if engine.kind == "diesel" else 0.0
    p[kern.WOSCHNI_K] = 3.26 * engine.bore**-0.2
    return p


def steady_state_from_trace(engine: Engine, trace, speed: float, max_order: float = 12.0):
    """Return the steady state of a pressure-trace engine at ``speed`` [rad/s].

    Friction comes from the engine's table if it has one, else zero; IMEP from ∮p dV.
    """
    n = engine.cylinders
    theta = np.linspace(0.0, 4 * math.pi, 7200, endpoint=False)
    phases = np.array(engine.phases)
    pressure = np.array([trace.pressure(np.mod(theta - p, 4 * math.pi), speed) for p in phases])
    gas, inertia = crank_torque_parts(engine, theta, pressure, speed)
    clearance = (
        engine.displacement / (engine.compression_ratio - 1) if engine.compression_ratio else 0
    )
    local_p = trace.pressure(theta, speed)
    work = _cycle_work(local_p, _volume(engine, clearance, theta))
    imep = work * np.array(engine.gas_scaling) / engine.displacement
    single_gas, single_inertia = cylinder_torque_parts(engine, theta, local_p, speed)
    return SteadyState(
        speed=speed,
        angle=theta,
        pressure=pressure,
        gas_torque=gas,
        inertia_torque=inertia,
        friction_torque=engine.friction_torque(speed),
        accessory_torque=0.0,
        imep=imep,
        fuel_mass=np.full(n, np.nan),
        trapped_mass=np.full(n, np.nan),
        harmonics=harmonics_of_trace(
            single_gas + single_inertia, phases, max_order, single_gas, engine.gas_scaling
        ),
        total_harmonics=harmonics_of_trace(gas + inertia, np.zeros(1), max_order).coefficients,
        displacement=engine.total_displacement,
    )
