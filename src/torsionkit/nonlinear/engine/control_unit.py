"""The engine control unit: the driver's request, fuel cut, idle speed control and the maps.

Stepped once per firing interval on the segment-mean crank speed, as an engine control unit
measures it, by the engine-only and the drivetrain simulations alike.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

from numpy.typing import NDArray

from torsionkit.nonlinear.engine.controller import (
    ControllerMaps,
    FuelCut,
    IdleSpeedControl,
    SpeedDriver,
)
from torsionkit.toolkit.engine_spec import Engine


class Decision(NamedTuple):
    """What the control unit decided for one firing interval.

    ``request`` the torque request u [-], ``fuel`` whether the cylinders fire, ``demand`` the
    cylinder controls from the maps (the engine kernels' control vector).
    """

    request: float
    fuel: bool
    demand: NDArray


@dataclass
class EngineControlUnit:
    """The controller of one run: maps, fuel cut, idle speed control and an optional driver.

    Parameters
    ----------
    maps : ControllerMaps
        The controller maps.
    idle : IdleSpeedControl
        Idle speed control.
    fuel_cut : FuelCut
        Fuel cut on overrun.
    driver : SpeedDriver, optional
        A driver following a vehicle-speed target (its request replaces the schedule's).
    idle_at_zero_request : bool
        Idle speed control also takes over when the request is zero once fuel is back on (a
        driver off the pedal); False: only when there is no request at all.
    """

    maps: ControllerMaps
    idle: IdleSpeedControl
    fuel_cut: FuelCut
    driver: SpeedDriver | None = None
    idle_at_zero_request: bool = True

    @classmethod
    def of(
        cls,
        engine: Engine,
        maps: ControllerMaps,
        idle_target: float | None = None,
        **options,
    ) -> EngineControlUnit:
        """Return the control unit of ``engine``: its idle target [rad/s] and fuel-cut speeds."""
        control = engine.control
        target = control.idle_speed if idle_target is None else idle_target
        idle = IdleSpeedControl(target=target)
        idle.feedforward = maps.request_for(target, 0.0)
        cut = FuelCut(control.fuel_cut_above, control.fuel_resume_below)
        return cls(maps, idle, cut, **options)

    def set_idle_target(self, target: float) -> None:
        """Change the idle speed target [rad/s] (and its feedforward request)."""
        if target != self.idle.target:
            self.idle.target = target
            self.idle.feedforward = self.maps.request_for(target, 0.0)

    def step(
        self,
        measured: float,
        interval: float,
        wanted: float | None,
        *,
        vehicle_speed: float | None = None,
        map_speed: float | None = None,
    ) -> Decision:
        """Decide the next firing interval.

        Parameters
        ----------
        measured : float
            Segment-mean crank speed of the last interval. [rad/s]
        interval : float
            Its duration. [s]
        wanted : float or None
            The schedule's torque request [-], None for none (idle speed control).
        vehicle_speed : float, optional
            The vehicle speed the driver sees, when there is a driver. [m/s]
        map_speed : float, optional
            The speed at which the maps are read (default ``measured``). [rad/s]
        """
        if self.driver is not None and vehicle_speed is not None:
            wanted = self.driver.request(vehicle_speed, interval)
        fuel = self.fuel_cut.firing(measured, 0.0 if wanted is None else wanted)
        idle = wanted is None or (self.idle_at_zero_request and wanted == 0.0 and fuel)
        u = self.idle.request(measured, interval) if idle else wanted
        speed = measured if map_speed is None else map_speed
        return Decision(u, fuel, self.maps.control(speed, u, fuel).vector())
