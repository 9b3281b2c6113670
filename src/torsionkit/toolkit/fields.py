"""Annotated field types for model files: unit strings in, SI floats out, with bounds.

Each factory returns an ``Annotated[float, ...]`` type for pydantic dataclasses. The validators
raise pydantic custom errors whose messages name the unit, so a loader can report
``component 'hub' > inertia: must be > 0 kg·m² (got -0.1)``. Every quantity field also refuses
magnitudes beyond :data:`~torsionkit.toolkit.plausibility.LIMIT` and nonzero ones below
:data:`~torsionkit.toolkit.plausibility.SMALLEST` (no machine's values; they overflow the analyses).

Kinds name what a number counts: an ``"angular speed"`` is radians per second [rad/s] (from
``rpm``, ``rad/s``, ``deg/s``), a ``"frequency"`` cycles per second [Hz]; the converter refuses the
one for the other (see :mod:`torsionkit.toolkit.units`).

A check across fields (a model validator) raises :class:`FieldError` to name the field at fault.
"""

from __future__ import annotations

import typing
from dataclasses import dataclass
from typing import Annotated, Any

from pydantic import AfterValidator, BeforeValidator, WithJsonSchema
from pydantic_core import PydanticCustomError

from torsionkit.errors import UnitError
from torsionkit.toolkit.plausibility import LIMIT, SMALLEST
from torsionkit.toolkit.units import kind, to_si


class FieldError(ValueError):
    """A problem found by a check across fields, naming the field at fault.

    Parameters
    ----------
    field : str or tuple
        The field, or its path inside the component (``("stages", 2, "engage_drive")``, list
        indices counted from 0).
    message : str
        What is wrong.
    """

    def __init__(self, field: str | tuple, message: str):
        super().__init__(message)
        self.field = (field,) if isinstance(field, str) else tuple(field)


def _before(kind_name: str):
    def convert(value: Any) -> float:
        try:
            return to_si(value, kind_name)
        except UnitError as exc:
            raise PydanticCustomError("quantity", str(exc)) from None

    return convert


def _after(kind_name: str, ge: float | None, gt: float | None, le: float | None):
    label = kind(kind_name).label
    unit = "" if label == "-" else f" {label}"

    def check(value: float) -> float:
        if gt is not None and not value > gt:
            raise PydanticCustomError("bound", f"must be > {gt:g}{unit}")
        if ge is not None and not value >= ge:
            raise PydanticCustomError("bound", f"must be ≥ {ge:g}{unit}")
        if le is not None and not value <= le:
            raise PydanticCustomError("bound", f"must be ≤ {le:g}{unit}")
        if abs(value) > LIMIT:
            raise PydanticCustomError(
                "bound",
                f"must lie within ±{LIMIT:g}{unit}: no machine has such a value, and it would "
                "overflow the analyses",
            )
        if value != 0.0 and abs(value) < SMALLEST:
            raise PydanticCustomError(
                "bound",
                f"must be 0 or at least {SMALLEST:g}{unit} in magnitude: no machine has such a "
                "value, and its inverse would overflow the analyses",
            )
        return value

    return check


@dataclass(frozen=True)
class QuantityKind:
    """Marker in a field's ``Annotated`` metadata: the kind (and so the SI unit) of the field."""

    kind: str

    @property
    def label(self) -> str:
        """The SI unit as printed."""
        return kind(self.kind).label


def field_kinds(cls) -> dict[str, QuantityKind]:
    """Map each quantity field of a component class to its :class:`QuantityKind`."""
    hints = typing.get_type_hints(cls, include_extras=True)
    out: dict[str, QuantityKind] = {}
    for name, hint in hints.items():
        for candidate in _flatten(hint):
            for meta in getattr(candidate, "__metadata__", ()):
                if isinstance(meta, QuantityKind):
                    out[name] = meta
    return out


def _flatten(hint) -> list:
    args = typing.get_args(hint)
    if typing.get_origin(hint) is typing.Annotated:
        return [hint]
    if args:
        return [h for a in args for h in _flatten(a)]
    return [hint]


def quantity(
    kind_name: str, *, ge: float | None = None, gt: float | None = None, le: float | None = None
) -> Any:
    """Return a float field type of the given kind, read from SI numbers or unit strings.

    Parameters
    ----------
    kind_name : str
        A key of :data:`torsionkit.toolkit.units.KINDS`.
    ge, gt, le : float, optional
        Bounds in SI, checked after conversion.
    """
    return Annotated[
        float,
        QuantityKind(kind_name),
        BeforeValidator(_before(kind_name)),
        AfterValidator(_after(kind_name, ge, gt, le)),
        WithJsonSchema(_json_schema(kind_name, ge, gt, le)),
    ]


VALUE_PATTERN = r"^\s*[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?(\s*\S.*)?$"
"""A value string of a model file: a number and an optional unit (``"8 N*m/deg"``)."""


def _json_schema(kind_name: str, ge: float | None, gt: float | None, le: float | None) -> dict:
    """JSON Schema of a quantity field: an SI number (with its bounds) or a value string."""
    k = kind(kind_name)
    number: dict[str, Any] = {"type": "number"}
    if ge is not None:
        number["minimum"] = ge
    if gt is not None:
        number["exclusiveMinimum"] = gt
    if le is not None:
        number["maximum"] = le
    text = {"type": "string", "pattern": VALUE_PATTERN}
    return {
        "anyOf": [number, text],
        "description": f"{k.name} [{k.label}]: an SI number or a string with a unit",
        "x-kind": k.name,
        "x-si-unit": k.label,
    }


Angle = quantity("angle")
AngularSpeed = quantity("angular speed")
PositiveAngularSpeed = quantity("angular speed", gt=0.0)
Inertia = quantity("inertia", ge=0.0)
PositiveInertia = quantity("inertia", gt=0.0)
Stiffness = quantity("rotational stiffness", ge=0.0)
PositiveStiffness = quantity("rotational stiffness", gt=0.0)
Damping = quantity("rotational damping", ge=0.0)
Torque = quantity("torque")
NonNegativeTorque = quantity("torque", ge=0.0)
PositiveTorque = quantity("torque", gt=0.0)
Length = quantity("length", ge=0.0)
PositiveLength = quantity("length", gt=0.0)
Area = quantity("area", ge=0.0)
Mass = quantity("mass", ge=0.0)
PositiveMass = quantity("mass", gt=0.0)
LinearStiffness = quantity("linear stiffness", gt=0.0)
Pressure = quantity("pressure", gt=0.0)
Temperature = quantity("temperature", gt=0.0)
SpecificEnergy = quantity("specific energy", gt=0.0)
Density = quantity("density", ge=0.0)
Ratio = quantity("dimensionless", ge=0.0)
PositiveRatio = quantity("dimensionless", gt=0.0)
Fraction = quantity("dimensionless", ge=0.0, le=1.0)
