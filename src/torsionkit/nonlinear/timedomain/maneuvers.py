"""Maneuvers of the reference vehicle and user-defined ones.

A maneuver names the gear, the initial engine speed, the duration, and what the driver does: a
time table of the normalized torque request (linear between points), or idle speed control
(``request = None``) with its target; optionally time tables of the gear (held from each time
on), the clutch engagement (0 open … 1 clamped, linear), the idle-control engine-speed target and
a vehicle-speed target (a driver controller then sets the request), an A/C schedule and a stop
speed. Files in this form: :mod:`torsionkit.nonlinear.timedomain.maneuver_file`.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from torsionkit.errors import ConfigurationError, ModelError, Problem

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
    gear_times, gear_values : tuple
        Gear schedule: gear ``gear_values[k]`` (int or "neutral") from ``gear_times[k]`` on; empty:
        ``gear`` throughout. [s]
    clutch_times, clutch_values : tuple of float
        Clutch engagement (0 open … 1 clamped, linear between points); empty: clamped. [s], [-]
    speed_target_times, speed_target_values : tuple of float
        Engine-speed target of idle speed control (linear); empty: ``idle_target``. [s], [rad/s]
    vehicle_target_times, vehicle_target_values : tuple of float
        Vehicle-speed target (linear); a driver controller sets the request to follow it. [s],
        [m/s]
    description : str
        What the maneuver does.
    source : str
        The maneuver file it was read from (empty for a bundled maneuver).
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
    gear_times: tuple[float, ...] = ()
    gear_values: tuple[int | str, ...] = ()
    clutch_times: tuple[float, ...] = ()
    clutch_values: tuple[float, ...] = ()
    speed_target_times: tuple[float, ...] = ()
    speed_target_values: tuple[float, ...] = ()
    vehicle_target_times: tuple[float, ...] = ()
    vehicle_target_values: tuple[float, ...] = ()
    description: str = ""
    source: str = ""

    def __post_init__(self):
        tables = {
            "request": (self.request_times, self.request_values),
            "gear": (self.gear_times, self.gear_values),
            "clutch": (self.clutch_times, self.clutch_values),
            "engine_speed_target": (self.speed_target_times, self.speed_target_values),
            "vehicle_speed_target": (self.vehicle_target_times, self.vehicle_target_values),
        }
        for label, (times, values) in tables.items():
            if len(times) != len(values):
                raise ConfigurationError(
                    f"maneuver {self.name!r}: {label} has {len(times)} times and "
                    f"{len(values)} values"
                )
            if any(b < a for a, b in itertools.pairwise(times)):
                raise ConfigurationError(
                    f"maneuver {self.name!r}: {label} times must not decrease: {list(times)}"
                )
        if any(not 0.0 <= c <= 1.0 for c in self.clutch_values):
            raise ConfigurationError(
                f"maneuver {self.name!r}: clutch engagement must lie in [0, 1]: "
                f"{list(self.clutch_values)}"
            )
        if self.clutch_values and self.clutch_at(0.0) != 1.0:
            raise ConfigurationError(
                f"maneuver {self.name!r}: the clutch must be clamped (1) at t = 0: the run starts "
                f"from the static equilibrium of its first instant; got {self.clutch_at(0.0)}"
            )
        if self.gear_values and self.gear_at(0.0) != self.gear:
            raise ConfigurationError(
                f"maneuver {self.name!r}: the gear table starts in {self.gear_at(0.0)!r}, "
                f"the maneuver's gear is {self.gear!r}"
            )

    @property
    def shifts(self) -> bool:
        """True when the clutch or the gear changes: the run needs the stick-slip topology."""
        return bool(self.clutch_values) or len(set(self.gear_values) | {self.gear}) > 1

    def gear_at(self, t: float) -> int | str:
        """Return the gear selected at time ``t`` [s]."""
        gear = self.gear
        for start, value in zip(self.gear_times, self.gear_values, strict=True):
            if t >= start:
                gear = value
        return gear

    def clutch_at(self, t: float) -> float:
        """Clutch engagement at time ``t`` [s] (1: clamped). [-]"""
        if not self.clutch_times:
            return 1.0
        return float(np.interp(t, self.clutch_times, self.clutch_values))

    def speed_target(self, t: float) -> float | None:
        """Idle-control engine-speed target at time ``t`` [s]. [rad/s]"""
        if self.speed_target_times:
            return float(np.interp(t, self.speed_target_times, self.speed_target_values))
        return self.idle_target

    def vehicle_target(self, t: float) -> float | None:
        """Vehicle-speed target at time ``t`` [s], if any. [m/s]"""
        if not self.vehicle_target_times:
            return None
        return float(np.interp(t, self.vehicle_target_times, self.vehicle_target_values))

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


#: The reference vehicle's maneuvers, and torsionkit's own.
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
        # torsionkit's own (not in the reference data): the end of coast-isc-3, where fuel
        # resumes and idle speed control takes over in gear, at light coast load on the isolator
        # (the rattle case of the paper's section 6, which the reference vehicle reaches only
        # after 12 s).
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
        # torsionkit's own: a short run-up in 3rd through the drive-3 resonance (about 2190 rpm),
        # the maneuver of the bundled synthetic test data (datasets: compact-fwd-runup-3)
        Maneuver(
            "runup-3",
            3,
            1500 * RPM,
            5.0,
            (0.0,),
            (0.8,),
            stop_speed=3000 * RPM,
            description="3rd gear, request 0.8 from 1500 rpm for 5 s (stops at 3000 rpm)",
        ),
        # torsionkit's own: an upshift 2 → 3 under part load, with clutch slip and synchronizer.
        Maneuver(
            "shift-2-3",
            2,
            3000 * RPM,
            3.0,
            (0.0, 0.5, 0.6, 1.3, 1.6),
            (0.5, 0.5, 0.0, 0.0, 0.5),
            idle_target=850 * RPM,
            phases=(("2nd", 0.0), ("shift", 0.5), ("engagement", 1.0), ("3rd", 1.6)),
            gear_times=(0.0, 0.7, 0.8),
            gear_values=(2, "neutral", 3),
            clutch_times=(0.0, 0.55, 0.65, 1.0, 1.5),
            clutch_values=(1.0, 1.0, 0.0, 0.0, 1.0),
            description="2nd at 3000 rpm, request 0.5; tip-out, clutch open, shift to 3rd through "
            "the synchronizer, clutch re-engaged with slip, tip-in",
        ),
    )
}


def gear_value(value: object) -> int | str:
    """Return a gear as given in a file: a gear number (1, 2, …; digits too) or ``"neutral"``.

    Raises
    ------
    ValueError
        Anything else.
    """
    if isinstance(value, str) and value.strip().isdigit():
        value = int(value)
    if value == "neutral" or (isinstance(value, int) and not isinstance(value, bool) and value > 0):
        return value
    raise ValueError("a gear is a gear number (1, 2, …) or 'neutral'")


def gear_problems(man: Maneuver, model) -> list[Problem]:
    """Return a problem for every gear of ``man`` that ``model``'s gearbox does not have.

    The fields are named as in a maneuver file: ``gear`` and ``gear_schedule > value[k]``.
    """
    box = model.gearbox
    numbers = [g.number for g in box.gears] if box is not None else []
    known = ", ".join(str(n) for n in numbers)
    where = f"gears of {box.name!r}: {known} or 'neutral'" if box else "the model has no gearbox"
    fields = [("gear", man.gear)] + [
        (f"gear_schedule > value[{k}]", g) for k, g in enumerate(man.gear_values, start=1)
    ]
    problems = []
    for field, gear in fields:
        if gear == "neutral" or gear in numbers:
            continue
        problems.append(
            Problem(field, f"gear {gear!r} does not exist in model {model.name!r} ({where})", gear)
        )
    return problems


def check_gears(man: Maneuver, model) -> None:
    """Raise a ModelError naming the maneuver's file and field if ``model`` lacks one of its gears.

    Raises
    ------
    ModelError
        Every gear of the maneuver (``gear``, the gear schedule) the model's gearbox does not have.
    """
    problems = gear_problems(man, model)
    if problems:
        raise ModelError(man.source or f"maneuver {man.name!r}", problems)


def maneuver(name: str | Maneuver) -> Maneuver:
    """Return a bundled maneuver by name, read a maneuver file (``*.toml``), or pass one through."""
    if isinstance(name, Maneuver):
        return name
    if str(name).endswith(".toml"):
        # deferred: maneuver files load pydantic and pint; maneuver_file imports Maneuver from here
        from torsionkit.nonlinear.timedomain.maneuver_file import read_maneuver

        return read_maneuver(name)
    try:
        return BUNDLED_MANEUVERS[name]
    except KeyError:
        raise ConfigurationError(
            f"unknown maneuver {name!r}; bundled: {', '.join(BUNDLED_MANEUVERS)}"
        ) from None
