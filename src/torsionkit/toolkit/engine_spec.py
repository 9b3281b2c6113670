"""Parameters of a reciprocating engine, as read from a model file (SI inside).

The engine component carries geometry, firing order, inertias and what its excitation is made
from: a thermodynamic description (valves, manifolds, combustion, heat transfer, fuel, friction)
and/or a measured excitation (a cylinder pressure trace). The physics that uses them lives in
:mod:`torsionkit.nonlinear`.

Crank angles of valve events follow the engineers' convention: intake opens before TDC and
closes after BDC, exhaust opens before BDC and closes after TDC, each given as a positive angle
when it lies on the named side. Firing TDC of a cylinder is at 0° of its 720° cycle.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from pydantic import Field, model_validator

from torsionkit.toolkit._base import component
from torsionkit.toolkit.components import _check_table
from torsionkit.toolkit.fields import (
    Angle,
    Damping,
    FieldError,
    Fraction,
    Inertia,
    NonNegativeTorque,
    Pressure,
    SpecificEnergy,
    Temperature,
    quantity,
)
from torsionkit.toolkit.plausibility import MAX_VALVES

_Length = quantity("length", gt=0.0)
_Mass = quantity("mass", ge=0.0)


@component
class ValveTrain:
    """Valve sizes and cam timing (two groups: intake and exhaust).

    Parameters
    ----------
    intake_count, exhaust_count : int
        Valves per cylinder.
    intake_diameter, exhaust_diameter : float
        Valve head diameter. [m]
    intake_max_lift, exhaust_max_lift : float
        Maximum valve lift. [m]
    intake_opens_btdc : float
        Intake opening before gas-exchange TDC. [rad]
    intake_closes_abdc : float
        Intake closing after BDC. [rad]
    exhaust_opens_bbdc : float
        Exhaust opening before BDC. [rad]
    exhaust_closes_atdc : float
        Exhaust closing after gas-exchange TDC. [rad]
    discharge_coefficient : float
        Discharge coefficient referred to the curtain area π·d·lift, capped at the port area. [-]
    """

    intake_count: int = Field(default=2, gt=0, le=MAX_VALVES)
    intake_diameter: _Length
    intake_max_lift: _Length
    intake_opens_btdc: Angle
    intake_closes_abdc: Angle
    exhaust_count: int = Field(default=2, gt=0, le=MAX_VALVES)
    exhaust_diameter: _Length
    exhaust_max_lift: _Length
    exhaust_opens_bbdc: Angle
    exhaust_closes_atdc: Angle
    discharge_coefficient: Fraction = 0.6

    @model_validator(mode="after")
    def _timing(self):
        for valve, duration in (
            ("intake", self.intake_duration),
            ("exhaust", self.exhaust_duration),
        ):
            if not 0.0 < duration < 2.0 * math.pi:
                closes = "intake_closes_abdc" if valve == "intake" else "exhaust_closes_atdc"
                raise FieldError(
                    closes,
                    f"the {valve} valve closes before it opens or stays open a whole revolution: "
                    f"open duration {math.degrees(duration):.4g} deg (must lie in 0-360 deg)",
                )
        return self

    @property
    def intake_duration(self) -> float:
        """Crank angle the intake valve is open. [rad]"""
        return self.intake_opens_btdc + math.pi + self.intake_closes_abdc

    @property
    def exhaust_duration(self) -> float:
        """Crank angle the exhaust valve is open. [rad]"""
        return self.exhaust_opens_bbdc + math.pi + self.exhaust_closes_atdc

    @property
    def intake_window(self) -> tuple[float, float]:
        """Intake opening and closing in the cylinder's 720° cycle (firing TDC = 0). [rad]"""
        opening = 2.0 * math.pi - self.intake_opens_btdc
        return (opening, opening + self.intake_duration)

    @property
    def exhaust_window(self) -> tuple[float, float]:
        """Exhaust opening and closing in the cylinder's 720° cycle (firing TDC = 0). [rad]"""
        opening = math.pi - self.exhaust_opens_bbdc
        return (opening, opening + self.exhaust_duration)


@component
class Manifolds:
    """Boundary conditions of the gas exchange.

    Parameters
    ----------
    intake_temperature : float
        Intake manifold temperature. [K]
    intake_pressure_min, intake_pressure_max : float
        Range of intake manifold pressure the controller may set. [Pa]
    exhaust_pressure : float
        Exhaust manifold pressure. [Pa]
    exhaust_temperature : float
        Exhaust manifold temperature. [K]
    """

    intake_temperature: Temperature
    intake_pressure_min: Pressure
    intake_pressure_max: Pressure
    exhaust_pressure: Pressure
    exhaust_temperature: Temperature

    @model_validator(mode="after")
    def _range(self):
        if not self.intake_pressure_min < self.intake_pressure_max:
            raise FieldError(
                "intake_pressure_min", "intake_pressure_min must be below intake_pressure_max"
            )
        return self


@component
class Combustion:
    """Wiebe burn-rate law, x_b = 1 − exp(−a·((θ − θ_s)/Δθ)^(m+1)): the exponent is m + 1.

    Parameters
    ----------
    model : {"wiebe"}
        Burn-rate model.
    wiebe_a : float
        Efficiency parameter a (a = 6.9 burns 99.9 %). [-]
    wiebe_m : float
        Form factor m; the exponent is m + 1. [-]
    premixed_fraction : float
        Diesel only: fuel fraction burnt in the premixed Wiebe (0 for a single Wiebe). [-]
    premixed_m : float
        Diesel only: form factor of the premixed Wiebe. [-]
    premixed_duration_ratio : float
        Diesel only: premixed burn duration over the diffusion burn duration. [-]
    """

    model: Literal["wiebe"] = "wiebe"
    wiebe_a: quantity("dimensionless", gt=0.0) = 5.0
    wiebe_m: quantity("dimensionless", ge=0.0) = 2.0
    premixed_fraction: Fraction = 0.0
    premixed_m: quantity("dimensionless", ge=0.0) = 2.0
    premixed_duration_ratio: quantity("dimensionless", gt=0.0) = 0.2


@component
class HeatTransfer:
    """Woschni in-cylinder heat transfer (standard constants by default).

    Parameters
    ----------
    model : {"woschni"}
        Heat-transfer correlation.
    wall_temperature : float
        Mean combustion-chamber wall temperature. [K]
    c1 : float
        Velocity factor on the mean piston speed, compression to expansion. [-]
    c1_gas_exchange : float
        Velocity factor during gas exchange. [-]
    c2 : float
        Combustion-induced velocity factor. [m/(s·K)]
    """

    model: Literal["woschni"] = "woschni"
    wall_temperature: Temperature
    c1: quantity("dimensionless", ge=0.0) = 2.28
    c1_gas_exchange: quantity("dimensionless", ge=0.0) = 6.18
    c2: quantity("dimensionless", ge=0.0) = 3.24e-3


@component
class Fuel:
    """Fuel properties.

    Parameters
    ----------
    lower_heating_value : float
        Lower heating value. [J/kg]
    stoichiometric_afr : float
        Stoichiometric air-fuel mass ratio. [-]
    combustion_efficiency : float
        Fraction of the fuel energy released. [-]
    """

    lower_heating_value: SpecificEnergy
    stoichiometric_afr: quantity("dimensionless", gt=0.0)
    combustion_efficiency: Fraction = 1.0


@component
class FrictionTable:
    """Engine friction torque vs speed, linearly interpolated (the paper's look-up table).

    Parameters
    ----------
    speed : tuple of float
        Engine speeds, strictly increasing. [rad/s]
    torque : tuple of float
        Friction torque at each speed (≥ 0). [N·m]
    """

    speed: tuple[quantity("angular speed", ge=0.0), ...]
    torque: tuple[NonNegativeTorque, ...]

    @model_validator(mode="after")
    def _table(self):
        _check_table(self.speed, self.torque, "speed", "torque")
        return self


@component
class Boost:
    """Turbocharger boost of a diesel: intake manifold pressure vs speed and load (a map).

    At full load the manifold pressure follows ``full_load_pressure`` vs speed (linearly
    interpolated, held flat outside the table); with no load it is ``no_load_pressure``; in
    between it rises linearly with the load (the brake torque over the full-load torque at that
    speed), as the exhaust energy that drives the turbine rises with the fuel.

    Parameters
    ----------
    speed : tuple of float
        Engine speeds, strictly increasing. [rad/s]
    full_load_pressure : tuple of float
        Absolute intake manifold pressure at full load at each speed. [Pa]
    no_load_pressure : float
        Absolute intake manifold pressure with no load (the turbocharger idling). [Pa]
    """

    speed: tuple[quantity("angular speed", ge=0.0), ...]
    full_load_pressure: tuple[Pressure, ...]
    no_load_pressure: Pressure = 101325.0

    @model_validator(mode="after")
    def _table(self):
        _check_table(self.speed, self.full_load_pressure, "speed", "full_load_pressure")
        for k, p in enumerate(self.full_load_pressure):
            if p < self.no_load_pressure:
                raise FieldError(
                    ("full_load_pressure", k),
                    f"the full-load boost {p:.6g} Pa lies below no_load_pressure "
                    f"({self.no_load_pressure:.6g} Pa)",
                )
        return self

    def pressure(self, speed: float, load: float) -> float:
        """Manifold pressure at ``speed`` [rad/s] and ``load`` (0 none … 1 full) [-]. [Pa]"""
        full = float(np.interp(speed, self.speed, self.full_load_pressure))
        x = min(max(load, 0.0), 1.0)
        return self.no_load_pressure + x * (full - self.no_load_pressure)


@component
class TorqueCurve:
    """A full-load brake torque curve vs speed, linearly interpolated.

    Parameters
    ----------
    speed : tuple of float
        Engine speeds, strictly increasing. [rad/s]
    torque : tuple of float
        Full-load brake torque at each speed. [N·m]
    """

    speed: tuple[quantity("angular speed", ge=0.0), ...]
    torque: tuple[quantity("torque", gt=0.0), ...]

    @model_validator(mode="after")
    def _table(self):
        _check_table(self.speed, self.torque, "speed", "torque")
        return self

    def at(self, speed: float) -> float:
        """Full-load torque at ``speed`` [rad/s] (held flat outside the table). [N·m]"""
        return float(np.interp(speed, self.speed, self.torque))


@component
class Accessories:
    """Accessory loads on the crankshaft.

    Parameters
    ----------
    alternator : float
        Alternator drag torque, always on. [N·m]
    air_conditioning : float
        A/C compressor torque when switched on. [N·m]
    air_conditioning_on : bool
        Default state of the A/C compressor.
    """

    alternator: NonNegativeTorque = 0.0
    air_conditioning: NonNegativeTorque = 0.0
    air_conditioning_on: bool = False


@component
class EngineControl:
    """Targets of the engine controller and idle speed control.

    Parameters
    ----------
    full_load_torque : float
        Target brake torque at full request (normalized torque 1). [N·m]
    full_load_speed : float
        Speed at which the full-load target holds. [rad/s]
    idle_speed : float
        Idle speed target in neutral. [rad/s]
    idle_speed_in_gear : float
        Idle speed target when coasting down to idle in gear. [rad/s]
    fuel_cut_above : float
        Fuel is cut on overrun while the speed is above this. [rad/s]
    fuel_resume_below : float
        Fuel resumes, and idle speed control takes over, below this. [rad/s]
    full_load_curve : TorqueCurve or None
        Diesel: the full-load torque the fuel quantity is limited to, vs speed (else the smoke
        limit alone sets the full load). [N·m]
    smoke_limit : float
        Diesel: the least air excess ratio λ = AFR / stoichiometric AFR of full load, above 1
        (a diesel's diffusion flame smokes long before the stoichiometric mixture). [-]
    """

    full_load_torque: quantity("torque", gt=0.0)
    full_load_speed: quantity("angular speed", gt=0.0)
    idle_speed: quantity("angular speed", gt=0.0)
    idle_speed_in_gear: quantity("angular speed", gt=0.0) | None = None
    fuel_cut_above: quantity("angular speed", gt=0.0)
    fuel_resume_below: quantity("angular speed", gt=0.0)
    full_load_curve: TorqueCurve | None = None
    smoke_limit: quantity("dimensionless", gt=1.0, le=10.0) = 1.3

    @model_validator(mode="after")
    def _speeds(self):
        if self.fuel_resume_below > self.fuel_cut_above:
            raise FieldError(
                "fuel_resume_below", "fuel_resume_below must not exceed fuel_cut_above"
            )
        if self.idle_speed >= self.fuel_resume_below:
            raise FieldError("idle_speed", "idle_speed must lie below fuel_resume_below")
        return self


@component
class PressureTrace:
    """A measured cylinder pressure curve over the 720° cycle, scaled by a peak pressure vs speed.

    p(θ, n) = curve(θ)/curve_peak · peak(n). Files are ``;``-separated, relative to the model file.

    Parameters
    ----------
    curve_file : str
        File of ``crank angle [deg] ; normalized pressure`` over 0-720°, firing TDC at 360°.
    peak_file : str
        File of ``engine speed [rpm] ; peak pressure [MPa]``.
    curve_peak : float
        Value of the curve's maximum, the normalizing constant. [-]
    firing_tdc : float
        Crank angle of firing TDC in the curve's own angle axis. [rad]
    """

    type: Literal["pressure_trace"] = "pressure_trace"
    curve_file: str
    peak_file: str
    curve_peak: quantity("dimensionless", gt=0.0)
    firing_tdc: Angle = 0.0


@component
class Engine:
    """A multi-cylinder four-stroke reciprocating engine (spark ignition or diesel).

    Unless ``cylinder_nodes`` is given, the engine adds one DOF named ``name`` (rigid crankshaft
    and flywheel) with inertia ``rotating_inertia + flywheel_inertia``; the cycle-mean oscillating
    inertia is added by the analyses that need it. With ``cylinder_nodes`` each cylinder acts on its
    own named inertia (a flexible crankshaft).

    Parameters
    ----------
    name : str
        Component name (and DOF name of a rigid crankshaft).
    kind : {"SI", "diesel"}
        Spark ignition or compression ignition.
    cylinders : int
        Number of cylinders.
    bore, stroke, conrod : float
        Bore, stroke and con-rod length centre to centre. [m]
    compression_ratio : float or None
        Geometric compression ratio; required by the thermodynamic model. [-]
    pin_offset : float
        Piston pin offset (desaxe). [m]
    firing_order : tuple of int
        Cylinder numbers in firing order, starting with cylinder 1.
    firing_angles : tuple of float or None
        Crank angle of each cylinder's firing TDC, by cylinder number; default: equal spacing of
        720°/cylinders along the firing order. [rad]
    oscillating_mass : float
        Reciprocating mass per cylinder (piston, pin, rings, small-end share of the rod). [kg]
    rotating_inertia : float
        Crankshaft, pulley, timing drive and big-end shares. [kg·m²]
    flywheel_inertia : float
        Flywheel and what turns with it on the engine side of the clutch. [kg·m²]
    cylinder_nodes : tuple of str or None
        Inertias the cylinders act on, by cylinder number (flexible crankshaft).
    oscillating_inertia_included : bool
        True when the DOF inertias already hold the cycle-mean oscillating inertia (as published
        crankshaft models often do); linear analysis then does not add it again.
    friction_damping : float
        Viscous part of the engine friction used by linear analysis. [N·m·s/rad]
    crankcase_pressure : float
        Pressure below the pistons. [Pa]
    cylinder_scaling : tuple of float or None
        Cylinder-to-cylinder variation: a factor on each cylinder's gas torque (its indicated
        work at an unchanged pressure shape), by cylinder number; default 1 for every cylinder.
        Unequal factors excite the half orders 0.5, 1, 1.5, … that equal cylinders cancel. [-]
    valves : ValveTrain or None
        Valve sizes and timing.
    manifolds : Manifolds or None
        Gas-exchange boundary conditions.
    combustion : Combustion or None
        Burn-rate law.
    heat_transfer : HeatTransfer or None
        In-cylinder heat transfer.
    fuel : Fuel or None
        Fuel properties.
    friction : FrictionTable or None
        Friction torque vs speed.
    accessories : Accessories
        Accessory loads.
    control : EngineControl or None
        Controller and idle-speed targets.
    boost : Boost or None
        Diesel: the turbocharger's boost map (without it a diesel runs at
        ``manifolds.intake_pressure_max`` at every load).
    excitation : PressureTrace or None
        A measured excitation instead of, or besides, the thermodynamic model.
    """

    type: Literal["engine"] = "engine"
    name: str = "engine"
    kind: Literal["SI", "diesel"] = "SI"
    cylinders: int = Field(gt=0, le=24)
    bore: _Length
    stroke: _Length
    conrod: _Length
    compression_ratio: quantity("dimensionless", gt=1.0) | None = None
    pin_offset: quantity("length") = 0.0
    firing_order: tuple[int, ...]
    firing_angles: tuple[Angle, ...] | None = None
    oscillating_mass: _Mass
    rotating_inertia: Inertia = 0.0
    flywheel_inertia: Inertia = 0.0
    cylinder_nodes: tuple[str, ...] | None = None
    oscillating_inertia_included: bool = False
    friction_damping: Damping = 0.0
    crankcase_pressure: Pressure = 101325.0
    cylinder_scaling: tuple[quantity("dimensionless", gt=0.0, le=2.0), ...] | None = None
    valves: ValveTrain | None = None
    manifolds: Manifolds | None = None
    combustion: Combustion | None = None
    heat_transfer: HeatTransfer | None = None
    fuel: Fuel | None = None
    friction: FrictionTable | None = None
    accessories: Accessories = Field(default_factory=Accessories)
    control: EngineControl | None = None
    boost: Boost | None = None
    excitation: PressureTrace | None = None

    @model_validator(mode="after")
    def _consistent(self):
        n = self.cylinders
        if sorted(self.firing_order) != list(range(1, n + 1)):
            raise FieldError(
                "firing_order",
                f"firing_order must list each of the cylinders 1-{n} once "
                f"(got {list(self.firing_order)})",
            )
        if self.firing_angles is not None and len(self.firing_angles) != n:
            raise FieldError(
                "firing_angles", f"firing_angles must have {n} entries, one per cylinder"
            )
        if self.cylinder_nodes is not None and len(self.cylinder_nodes) != n:
            raise FieldError(
                "cylinder_nodes", f"cylinder_nodes must have {n} entries, one per cylinder"
            )
        if self.cylinder_scaling is not None and len(self.cylinder_scaling) != n:
            raise FieldError(
                "cylinder_scaling", f"cylinder_scaling must have {n} entries, one per cylinder"
            )
        if self.crank_radius >= self.conrod:
            raise FieldError(
                "conrod",
                "the con-rod must be longer than the crank radius "
                f"(stroke/2 = {self.crank_radius * 1e3:.4g} mm)",
            )
        if self.cylinder_nodes is None and self.rotating_inertia + self.flywheel_inertia <= 0.0:
            raise FieldError(
                "rotating_inertia",
                "a rigid crankshaft needs rotating_inertia + flywheel_inertia > 0",
            )
        thermo = (self.valves, self.manifolds, self.combustion, self.fuel)
        if self.excitation is None and any(part is None for part in thermo):
            missing = next(
                name
                for name, part in zip(
                    ("valves", "manifolds", "combustion", "fuel"), thermo, strict=True
                )
                if part is None
            )
            raise FieldError(
                missing,
                "an engine needs an excitation: either valves, manifolds, combustion and fuel "
                "(the thermodynamic model), or a measured excitation",
            )
        if self.boost is not None and self.kind != "diesel":
            raise FieldError(
                "boost", "a boost map drives the fuel-quantity control of a diesel: kind = 'diesel'"
            )
        if self.boost is not None and self.manifolds is not None:
            top = max(self.boost.full_load_pressure)
            if top > self.manifolds.intake_pressure_max:
                k = self.boost.full_load_pressure.index(top)
                raise FieldError(
                    ("boost", "full_load_pressure", k),
                    f"the boost {top:.6g} Pa exceeds manifolds.intake_pressure_max "
                    f"({self.manifolds.intake_pressure_max:.6g} Pa)",
                )
        if self.valves is not None and self.compression_ratio is None:
            raise FieldError("compression_ratio", "the thermodynamic model needs compression_ratio")
        return self

    @property
    def crank_radius(self) -> float:
        """Crank radius r = stroke/2. [m]"""
        return 0.5 * self.stroke

    @property
    def rod_ratio(self) -> float:
        """λ = r/l. [-]"""
        return self.crank_radius / self.conrod

    @property
    def displacement(self) -> float:
        """Displacement of one cylinder. [m³]"""
        return 0.25 * math.pi * self.bore**2 * self.stroke

    @property
    def total_displacement(self) -> float:
        """Displacement of all cylinders. [m³]"""
        return self.cylinders * self.displacement

    @property
    def phases(self) -> tuple[float, ...]:
        """Firing-TDC crank angle of each cylinder, by cylinder number (1 = index 0). [rad]"""
        if self.firing_angles is not None:
            return tuple(self.firing_angles)
        spacing = 4.0 * math.pi / self.cylinders
        by_cylinder = [0.0] * self.cylinders
        for position, cylinder in enumerate(self.firing_order):
            by_cylinder[cylinder - 1] = position * spacing
        return tuple(by_cylinder)

    @property
    def gas_scaling(self) -> tuple[float, ...]:
        """Factor on each cylinder's gas torque, by cylinder number (1 without variation). [-]"""
        if self.cylinder_scaling is None:
            return (1.0,) * self.cylinders
        return tuple(self.cylinder_scaling)

    @property
    def rigid_inertia(self) -> float:
        """Inertia of the engine DOF of a rigid crankshaft, without the oscillating mass. [kg·m²]"""
        return self.rotating_inertia + self.flywheel_inertia

    def friction_torque(self, speed: float) -> float:
        """Friction torque at ``speed`` [rad/s] from the table (held flat outside it). [N·m]"""
        if self.friction is None:
            return 0.0
        return float(np.interp(speed, self.friction.speed, self.friction.torque))


__all__ = [
    "Accessories",
    "Boost",
    "Combustion",
    "Engine",
    "EngineControl",
    "FrictionTable",
    "Fuel",
    "HeatTransfer",
    "Manifolds",
    "PressureTrace",
    "TorqueCurve",
    "ValveTrain",
]
