"""Quantities in model files: plain SI numbers or unit strings, converted to SI on read.

A value in a model file is either a number, taken as SI, or a string ``"<number> <unit>"`` such as
``"8 N*m/deg"``, ``"0.25 deg"``, ``"800 rpm"`` or ``"0.06 mm"``, parsed with pint and converted to
the SI unit of the field's kind. A unit of the wrong dimension (``"5 kg"`` for a stiffness) is an
error. Because pint treats the radian as dimensionless, ``Hz`` would silently convert to ``rad/s``
without the factor 2π; it is therefore refused for angular speeds (use ``rpm`` or ``rad/s``).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from functools import cache

import pint

from torsionkit.errors import UnitError


@dataclass(frozen=True)
class Kind:
    """A physical kind of quantity with its SI unit.

    Parameters
    ----------
    name : str
        Human name of the kind, e.g. ``"rotational stiffness"``.
    si : str
        The SI unit the value is stored in, in pint syntax (``""`` for dimensionless).
    label : str
        The SI unit as printed in tables and docs.
    angular_rate : bool
        True for angular speeds, which refuse ``Hz`` (ambiguous by 2π).
    """

    name: str
    si: str
    label: str
    angular_rate: bool = False


KINDS: dict[str, Kind] = {
    k.name: k
    for k in (
        Kind("dimensionless", "", "-"),
        Kind("angle", "rad", "rad"),
        Kind("angular speed", "rad/s", "rad/s", angular_rate=True),
        Kind("inertia", "kg*m**2", "kg·m²"),
        Kind("rotational stiffness", "N*m/rad", "N·m/rad"),
        Kind("rotational damping", "N*m*s/rad", "N·m·s/rad"),
        Kind("torque", "N*m", "N·m"),
        Kind("length", "m", "m"),
        Kind("area", "m**2", "m²"),
        Kind("volume", "m**3", "m³"),
        Kind("mass", "kg", "kg"),
        Kind("linear stiffness", "N/m", "N/m"),
        Kind("pressure", "Pa", "Pa"),
        Kind("temperature", "K", "K"),
        Kind("specific energy", "J/kg", "J/kg"),
        Kind("density", "kg/m**3", "kg/m³"),
        Kind("time", "s", "s"),
        Kind("velocity", "m/s", "m/s"),
        Kind("frequency", "Hz", "Hz"),
        Kind("angular acceleration", "rad/s**2", "rad/s²", angular_rate=True),
        Kind("voltage", "V", "V"),
        Kind("power", "W", "W"),
    )
}

_NUMBER = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(.*?)\s*$")
_FREQUENCY_UNITS = re.compile(r"\b(Hz|hertz|kHz|MHz)\b")


@cache
def registry() -> pint.UnitRegistry:
    """Return the shared pint unit registry (created on first use)."""
    return pint.UnitRegistry(autoconvert_offset_to_baseunit=True)


def kind(name: str) -> Kind:
    """Return the :class:`Kind` called ``name``; raise ``KeyError`` listing the known kinds."""
    try:
        return KINDS[name]
    except KeyError:
        raise KeyError(f"unknown quantity kind {name!r}; known: {sorted(KINDS)}") from None


def to_si(value: object, kind_name: str) -> float:
    """Convert a model-file value to a float in the SI unit of ``kind_name``.

    Parameters
    ----------
    value : float, int or str
        An SI number, or a string ``"<number> <unit>"``; a string with a number only is SI too.
    kind_name : str
        Name of the expected kind, a key of :data:`KINDS`.

    Returns
    -------
    float
        The value in the kind's SI unit.

    Raises
    ------
    UnitError
        The value is not a number, the unit is unknown or of the wrong dimension, or the result is
        not finite.
    """
    k = kind(kind_name)
    if isinstance(value, bool):
        raise UnitError(f"expected a {k.name} [{k.label}], not a boolean")
    if isinstance(value, int | float):
        result = float(value)
    elif isinstance(value, str):
        result = _parse_string(value, k)
    else:
        raise UnitError(
            f"expected a {k.name} as a number [{k.label}] or a string with a unit, "
            f"not {type(value).__name__}"
        )
    if not math.isfinite(result):
        raise UnitError(f"{k.name} must be finite")
    return result


def _parse_string(text: str, k: Kind) -> float:
    match = _NUMBER.match(text)
    if match is None:
        raise UnitError(f"cannot read {text!r} as '<number> <unit>' for a {k.name} [{k.label}]")
    number, unit = float(match.group(1)), match.group(2)
    if not unit:
        return number
    if k.angular_rate and _FREQUENCY_UNITS.search(unit):
        raise UnitError(
            f"'{unit}' is ambiguous for an angular speed (cycles or radians per second?): "
            "use rpm, rad/s or deg/s"
        )
    ureg = registry()
    try:
        quantity = ureg.Quantity(number, unit)
    except (pint.errors.UndefinedUnitError, pint.errors.DefinitionSyntaxError, AttributeError):
        raise UnitError(f"unknown unit {unit!r} in {text!r}") from None
    except Exception as exc:  # pint raises assorted parser errors for malformed expressions
        raise UnitError(f"cannot parse unit {unit!r} in {text!r}: {exc}") from None
    try:
        return float(quantity.to(k.si or "dimensionless").magnitude)
    except pint.errors.DimensionalityError:
        raise UnitError(
            f"unit {unit!r} is not a {k.name} (expected something convertible to {k.label})"
        ) from None


def from_si(value: float, kind_name: str, unit: str) -> float:
    """Convert an SI value of ``kind_name`` to ``unit`` (for display and file writers)."""
    k = kind(kind_name)
    quantity = registry().Quantity(value, k.si or "dimensionless")
    return float(quantity.to(unit).magnitude)
