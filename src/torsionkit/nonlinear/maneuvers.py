"""Maneuvers of the reference vehicle sheet and user-defined ones.

A maneuver names the gear, the initial engine speed, the duration, and what the driver does: a
time table of the normalized torque request (linear between points), or idle speed control
(``request = None``) with its target; optionally an A/C schedule and a stop speed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from torsionkit.errors import ConfigurationError

RPM = math.pi / 30.0


@dataclass(frozen=True)
class Maneuver:
    """A maneuver.

    Parameters
    ----------
    name : str
        Maneuver name.
    gear : int or "neutral"
        Selected gear.
    initial_speed : float
        Engine speed at t = 0. [rad/s]
    duration : float
        Simulated time. [s]
    request_times, request_values : tuple of float
        Time table of the torque request (linear between points, held after the last); empty:
        idle speed control throughout. [s], [-]
    idle_target : float or None
        Idle speed target when the request is zero and fuel has resumed. [rad/s]
    air_conditioning_on_at : float or None
        Time at which the A/C compressor switches on. [s]
    stop_speed : float or None
        End the run when the engine reaches this speed. [rad/s]
    vehicle_speed : float
        Vehicle speed at t = 0 in neutral. [m/s]
    phases : tuple of (str, float)
        Named phases by start time, for rattle metrics per phase. [s]
    """

    name: str
    gear: int | str
    initial_speed: float
    duration: float
    request_times: tuple[float, ...] = ()
    request_values: tuple[float, ...] = ()
    idle_target: float | None = None
    air_conditioning_on_at: float | None = None
    stop_speed: float | None = None
    vehicle_speed: float = 0.0
    phases: tuple[tuple[str, float], ...] = (("all", 0.0),)

    def request(self, t: float) -> float | None:
        """Driver request at time ``t`` [s]; None means idle speed control."""
        if not self.request_times:
            return None
        return float(np.interp(t, self.request_times, self.request_values))

    def phase(self, t: float) -> str:
        """Name of the phase at time ``t`` [s]."""
        name = self.phases[0][0]
        for label, start in self.phases:
            if t >= start:
                name = label
        return name


#: The sheet's maneuvers (shared/reference/compact_fwd_vehicle.md).
BUNDLED_MANEUVERS: dict[str, Maneuver] = {
    m.name: m
    for m in (
        Maneuver(
            "idle-neutral",
            "neutral",
            800 * RPM,
            5.0,
            idle_target=800 * RPM,
            air_conditioning_on_at=2.5,
            phases=(("A/C off", 0.0), ("A/C on", 2.5)),
        ),
        Maneuver("drive-sweep-3", 3, 1000 * RPM, 30.0, (0.0,), (0.6,), stop_speed=4500 * RPM),
        Maneuver(
            "tip-out-3",
            3,
            4000 * RPM,
            6.0,
            (0.0, 1.0, 1.0 + 1e-3),
            (0.6, 0.6, 0.0),
            idle_target=850 * RPM,
            phases=(("drive", 0.0), ("tip-out", 1.0)),
        ),
        Maneuver(
            "coast-isc-3",
            3,
            2200 * RPM,
            12.0,
            (0.0,),
            (0.0,),
            idle_target=850 * RPM,
            phases=(("engine braking", 0.0),),
        ),
        # torsionkit's own (not in the sheet): the end of coast-isc-3, where fuel resumes and idle
        # speed control takes over in gear, at light coast load on the isolator (the rattle case
        # of the paper's section 6, which the sheet's vehicle reaches only after 12 s).
        Maneuver(
            "coast-idle-3",
            3,
            1260 * RPM,
            8.0,
            (0.0,),
            (0.0,),
            idle_target=850 * RPM,
            phases=(("fuel resumes", 0.0), ("idle control", 4.0)),
        ),
    )
}


def maneuver(name: str | Maneuver) -> Maneuver:
    """Return a bundled maneuver by name (or pass a Maneuver through)."""
    if isinstance(name, Maneuver):
        return name
    try:
        return BUNDLED_MANEUVERS[name]
    except KeyError:
        raise ConfigurationError(
            f"unknown maneuver {name!r}; bundled: {', '.join(BUNDLED_MANEUVERS)}"
        ) from None
