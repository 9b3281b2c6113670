"""Maneuver files (TOML): a user-defined maneuver as time tables, with units.

Example (``torsionkit simulate compact-fwd --maneuver my-shift.toml``)::

    name = "shift-3-4"
    gear = 3
    initial_speed = "3500 rpm"
    duration = "3 s"
    idle_target = "850 rpm"

    [request]                       # normalized torque request, linear between points
    time = ["0 s", "0.5 s", "0.6 s", "1.3 s", "1.6 s"]
    value = [0.5, 0.5, 0.0, 0.0, 0.5]

    [clutch]                        # engagement: 0 open ... 1 clamped, linear between points
    time = ["0 s", "0.55 s", "0.65 s", "1.0 s", "1.5 s"]
    value = [1, 1, 0, 0, 1]

    [gear_schedule]                 # held from each time on (``gear`` may then be left out)
    time = ["0 s", "0.7 s", "0.8 s"]
    value = [3, "neutral", 4]

    [[phase]]
    name = "shift"
    start = "0.5 s"

Further optional tables: ``[engine_speed_target]`` (idle speed control target, linear; values as
angular speeds), ``[vehicle_speed_target]`` (a driver controller follows it; values as speeds,
e.g. "50 km/h"). Optional scalars: ``description``, ``air_conditioning_on_at``, ``stop_speed``,
``vehicle_speed`` (at t = 0). Every problem is reported with the file, the field and the value.
"""

from __future__ import annotations

import dataclasses
import itertools
import os
from pathlib import Path
from typing import Annotated, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    PlainValidator,
    ValidationError,
    model_validator,
)

from torsionkit.errors import ConfigurationError, ModelError, Problem
from torsionkit.nonlinear.timedomain.maneuvers import Maneuver, gear_value
from torsionkit.toolkit.fields import FieldError, quantity
from torsionkit.toolkit.modelfile import _problems_from_validation, read_toml

Time = quantity("time", ge=0.0)
PositiveTime = quantity("time", gt=0.0)
Speed = quantity("angular speed", gt=0.0)
VehicleSpeed = quantity("velocity", ge=0.0)


Gear = Annotated[int | Literal["neutral"], PlainValidator(gear_value)]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class _Table(_Strict):
    time: tuple[Time, ...] = Field(min_length=1)

    @model_validator(mode="after")
    def _shape(self):
        values = getattr(self, "value")  # noqa: B009 - every subclass defines it
        if len(values) != len(self.time):
            raise FieldError(
                "value",
                f"time has {len(self.time)} entries and value {len(values)}; they must match",
            )
        for k, (a, b) in enumerate(itertools.pairwise(self.time), start=1):
            if b < a:
                raise FieldError(("time", k), f"time must not decrease: {b} s follows {a} s")
        return self


class _Fractions(_Table):
    value: tuple[float, ...] = Field(min_length=1)

    @model_validator(mode="after")
    def _range(self):
        bad = [k for k, v in enumerate(self.value) if not 0.0 <= v <= 1.0]
        if bad:
            values = [self.value[k] for k in bad]
            raise FieldError(("value", bad[0]), f"values must lie in [0, 1]: {values}")
        return self


class _Gears(_Table):
    value: tuple[Gear, ...] = Field(min_length=1)


class _Speeds(_Table):
    value: tuple[Speed, ...] = Field(min_length=1)


class _VehicleSpeeds(_Table):
    value: tuple[VehicleSpeed, ...] = Field(min_length=1)


class _Phase(_Strict):
    name: str = Field(min_length=1)
    start: Time


class ManeuverFile(_Strict):
    """The content of a maneuver file (see the module docstring)."""

    name: str = Field(min_length=1)
    description: str = ""
    gear: Gear | None = None
    initial_speed: Speed
    duration: PositiveTime
    idle_target: Speed | None = None
    air_conditioning_on_at: Time | None = None
    stop_speed: Speed | None = None
    vehicle_speed: VehicleSpeed = 0.0
    request: _Fractions | None = None
    clutch: _Fractions | None = None
    gear_schedule: _Gears | None = None
    engine_speed_target: _Speeds | None = None
    vehicle_speed_target: _VehicleSpeeds | None = None
    phase: tuple[_Phase, ...] = ()

    @model_validator(mode="after")
    def _gear(self):
        if self.gear is None and self.gear_schedule is None:
            raise FieldError("gear", "give the gear, or a [gear_schedule] table")
        schedule = self.gear_schedule
        if self.gear is not None and schedule is not None:
            first = [k for k, t in enumerate(schedule.time) if t <= 0.0]
            if first and schedule.value[first[-1]] != self.gear:
                raise FieldError(
                    ("gear_schedule", "value", first[-1]),
                    f"the gear schedule starts in {schedule.value[first[-1]]!r}, the maneuver's "
                    f"gear is {self.gear!r}",
                )
        clutch = self.clutch
        if clutch is not None:
            at_start = max((k for k, t in enumerate(clutch.time) if t <= 0.0), default=0)
            if clutch.value[at_start] != 1.0:
                raise FieldError(
                    ("clutch", "value", at_start),
                    "the clutch must be clamped (1) at t = 0: the run starts from the static "
                    "equilibrium of its first instant",
                )
        return self

    def maneuver(self) -> Maneuver:
        """Return the :class:`Maneuver`."""

        def table(t):
            return ((), ()) if t is None else (tuple(t.time), tuple(t.value))

        req_t, req_v = table(self.request)
        clu_t, clu_v = table(self.clutch)
        gear_t, gear_v = table(self.gear_schedule)
        gear = self.gear if self.gear is not None else gear_v[0]
        spd_t, spd_v = table(self.engine_speed_target)
        veh_t, veh_v = table(self.vehicle_speed_target)
        phases = tuple((p.name, p.start) for p in self.phase) or (("all", 0.0),)
        return Maneuver(
            self.name,
            gear,
            self.initial_speed,
            self.duration,
            req_t,
            req_v,
            idle_target=self.idle_target,
            air_conditioning_on_at=self.air_conditioning_on_at,
            stop_speed=self.stop_speed,
            vehicle_speed=self.vehicle_speed,
            phases=phases,
            gear_times=gear_t,
            gear_values=gear_v,
            clutch_times=clu_t,
            clutch_values=clu_v,
            speed_target_times=spd_t,
            speed_target_values=spd_v,
            vehicle_target_times=veh_t,
            vehicle_target_values=veh_v,
            description=self.description,
        )


def maneuver_from_dict(data: dict, source: str = "<maneuver>") -> Maneuver:
    """Validate a maneuver description (a TOML table) and return the :class:`Maneuver`.

    The maneuver's gears are checked against a model when a simulation starts
    (:func:`~torsionkit.nonlinear.timedomain.maneuvers.check_gears`).

    Raises
    ------
    ModelError
        Every problem, with the field and the value.
    """
    try:
        spec = ManeuverFile.model_validate(data)
    except ValidationError as exc:
        raise ModelError(source, _problems_from_validation(exc, data)) from None
    try:
        return dataclasses.replace(spec.maneuver(), source=source)
    except ConfigurationError as exc:
        raise ModelError(source, [Problem("", str(exc))]) from None


def read_maneuver(path: str | os.PathLike) -> Maneuver:
    """Read a maneuver file.

    Raises
    ------
    ModelError
        The file is missing, is not valid TOML, or its content is invalid (all problems listed).
    """
    file = Path(path)
    return maneuver_from_dict(read_toml(file, shown=str(path)), source=str(file))
