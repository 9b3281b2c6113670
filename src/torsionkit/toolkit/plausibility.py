"""Plausible ranges of model values, and the limits of what torsionkit reads at all.

A value can be valid (the right dimension, within its field's bounds) and still nonsense: an
oscillating mass of 500 kg per cylinder, an inertia of 1e12 kg·m². :data:`RANGES` states, per kind
of field, the range of values a vehicle powertrain plausibly has; a value outside it gives a
**warning** (:class:`PlausibilityWarning` on loading; ``torsionkit check`` prints it; with
``strict`` it is an error). Zero is never checked here: where it is allowed it means "none" (no
damping, a massless node). Only the physically impossible is refused outright:

* a magnitude above :data:`LIMIT` or a nonzero one below :data:`SMALLEST` in SI (no machine has
  such a value, and squares, products and inverses of them overflow the analyses);
* a model file larger than :data:`MAX_FILE_BYTES`, nested deeper than :data:`MAX_NESTING`, with
  more than :data:`MAX_COMPONENTS` components or more than :data:`MAX_DOFS` degrees of freedom
  (the dense matrices of the analyses grow with the square of the DOFs).

docs/model-format.md ("Limits and plausibility") shows the same table.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator
from dataclasses import dataclass
from fnmatch import fnmatchcase

from torsionkit.errors import Problem
from torsionkit.toolkit.units import from_si
from torsionkit.toolkit.units import kind as unit_kind

LIMIT = 1e20
"""Largest magnitude of any value in SI; larger ones are refused. [SI unit of the field]"""

SMALLEST = 1e-20
"""Smallest magnitude of a nonzero value in SI; smaller ones are refused. [SI unit of the field]"""

MAX_DOFS = 5000
"""Most degrees of freedom a model may create (inertias, free gears, engine, vehicle, housing)."""

MAX_COMPONENTS = 20000
"""Most components in a model file."""

MAX_FILE_BYTES = 16 * 2**20
"""Largest model, study or maneuver file read. [bytes]"""

MAX_NESTING = 16
"""Deepest nesting of tables and arrays in a model, study or maneuver file (a model needs 5)."""

MAX_TEETH = 100_000
"""Most teeth of a gear (whole numbers have no float limit of their own)."""

MAX_GEAR_NUMBER = 1000
"""Largest gear number of a gearbox."""

MAX_VALVES = 16
"""Most intake (or exhaust) valves per cylinder."""


@dataclass(frozen=True)
class Range:
    """A plausible range of values of one kind of field.

    Parameters
    ----------
    what : str
        What the range is for, as said in warnings (``"an oscillating mass per cylinder"``).
    kind : str
        Quantity kind of the fields (a key of :data:`torsionkit.toolkit.units.KINDS`), or
        ``"count"`` for whole numbers.
    low, high : float
        Smallest and largest plausible magnitude, in SI (``low`` 0: no lower end). [SI unit]
    unit : str
        Unit the range is shown in (pint syntax; ``""``: the SI unit).
    fields : tuple of str
        Fields of its kind it applies to, as ``type.field`` patterns (``*.backlash``);
        empty: every field of the kind that no other range names.
    """

    what: str
    kind: str
    low: float
    high: float
    unit: str = ""
    fields: tuple[str, ...] = ()

    def shown(self, value: float) -> str:
        """Return ``value`` [SI] in the range's unit, as text (``"500 kg"``)."""
        return _shown(value, self.kind, self.unit)

    def text(self) -> str:
        """Return the range as text, e.g. ``0.02-50 kg`` or ``at most 20000 rpm``."""
        unit = _label(self.unit) if self.unit else _si_label(self.kind)
        high = _number(self._in_unit(self.high))
        if self.low == 0.0:
            return f"at most {high} {unit}".rstrip()
        return f"{_number(self._in_unit(self.low))}-{high} {unit}".rstrip()

    def _in_unit(self, value: float) -> float:
        if not self.unit or self.kind == "count":
            return value
        return from_si(value, self.kind, self.unit)


RPM = math.pi / 30.0

#: Plausible ranges, first match wins: the rows naming fields, then the rows of a whole kind.
RANGES: tuple[Range, ...] = (
    Range(
        "an oscillating mass per cylinder", "mass", 0.02, 50.0, "kg", ("engine.oscillating_mass",)
    ),
    Range("a vehicle mass", "mass", 50.0, 1e5, "kg", ("vehicle.mass",)),
    Range(
        "an engine's bore, stroke or con-rod",
        "length",
        0.02,
        1.5,
        "mm",
        ("engine.bore", "engine.stroke", "engine.conrod"),
    ),
    Range(
        "a valve diameter or lift",
        "length",
        1e-3,
        0.3,
        "mm",
        ("engine.valves.*_diameter", "engine.valves.*_lift"),
    ),
    Range("a tyre's rolling radius", "length", 0.1, 1.5, "m", ("vehicle.rolling_radius",)),
    Range("a gear backlash", "length", 1e-7, 5e-3, "mm", ("*.backlash",)),
    Range("a length", "length", 1e-7, 10.0, "m"),
    Range("an inertia", "inertia", 1e-7, 1e5, "kg*m^2"),
    Range("a rotational stiffness", "rotational stiffness", 0.1, 1e10, "N*m/rad"),
    Range("a rotational damping", "rotational damping", 1e-7, 1e6, "N*m*s/rad"),
    Range("a torque", "torque", 1e-4, 1e6, "N*m"),
    Range(
        "an engine speed",
        "angular speed",
        10 * RPM,
        20000 * RPM,
        "rpm",
        ("engine.control.*", "engine.friction.speed"),
    ),
    Range("an angular speed", "angular speed", 0.0, 20000 * RPM, "rpm"),
    Range("an angle", "angle", 0.0, 4 * math.pi, "deg"),
    Range("a mesh stiffness", "linear stiffness", 1e6, 1e11, "N/m"),
    Range("a pressure", "pressure", 1e3, 1e8, "bar"),
    Range("a temperature", "temperature", 150.0, 4000.0, "K"),
    Range("a fuel's heating value", "specific energy", 1e7, 1.5e8, "MJ/kg"),
    Range("an air density", "density", 0.1, 3.0, "kg/m^3"),
    Range("a drag area", "area", 0.01, 30.0, "m^2"),
    Range("a compression ratio", "dimensionless", 4.0, 30.0, "", ("engine.compression_ratio",)),
    Range("a gear ratio", "dimensionless", 0.02, 50.0, "", ("gear_pair.ratio",)),
    Range("an air-fuel ratio", "dimensionless", 2.0, 40.0, "", ("engine.fuel.stoichiometric_afr",)),
    Range("a rolling resistance", "dimensionless", 1e-4, 0.1, "", ("vehicle.rolling_resistance",)),
    Range(
        "a loss factor or damping ratio",
        "dimensionless",
        1e-5,
        2.0,
        "",
        ("*.loss_factor", "*damping_ratio"),
    ),
    Range("a tooth count", "count", 5, 1000, "", ("*.teeth_drive", "*.teeth_driven")),
)


class PlausibilityWarning(UserWarning):
    """A model value outside its plausible range (:data:`RANGES`).

    The message is the problem (field path, range, value); the warning's file name the model's.

    Parameters
    ----------
    source : str
        The model file or name.
    problem : Problem
        The field path, what is implausible and the value.
    """

    def __init__(self, source: str, problem: Problem):
        self.source = source
        self.problem = problem
        super().__init__(problem.format())


def range_for(key: str, kind: str | None) -> Range | None:
    """Return the range of the field ``key`` (``type.field``: ``engine.valves.intake_diameter``)."""
    for r in RANGES:
        if r.kind == kind and any(fnmatchcase(key, pattern) for pattern in r.fields):
            return r
    for r in RANGES:
        if not r.fields and r.kind == kind:
            return r
    return None


def plausibility_problems(model) -> list[Problem]:
    """Return a warning for every nonzero value of ``model`` outside its plausible range."""
    problems = []
    for c in model.components:
        for path, key, kind, value in _values(c, f"component '{c.name}'", c.type):
            r = range_for(key, kind)
            if r is None or value == 0 or r.low <= abs(value) <= r.high:
                continue
            problems.append(
                Problem(
                    path,
                    f"outside the plausible range of {r.what}, {r.text()} "
                    "(docs/model-format.md, plausibility)",
                    r.shown(value),
                )
            )
    return problems


_PLURALS = {"stages": "stage", "gears": "gear"}


def _values(obj, path: str, key: str) -> Iterator[tuple[str, str, str | None, float]]:
    """(field path, ``type.field`` key, kind, value) of every number in a component."""
    # deferred: the field types import this module's limits
    from torsionkit.toolkit.fields import field_kinds

    kinds = field_kinds(type(obj))
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        name = _PLURALS.get(f.name, f.name)
        kind = kinds[f.name].kind if f.name in kinds else None
        if kind is None and f.name.startswith("teeth"):
            kind = "count"
        items = value if isinstance(value, tuple) else (value,)
        for index, item in enumerate(items, start=1):
            where = f"{path} > {name}" + (f"[{index}]" if isinstance(value, tuple) else "")
            if dataclasses.is_dataclass(item):
                yield from _values(item, where, f"{key}.{name}")
            elif isinstance(item, int | float) and not isinstance(item, bool):
                try:
                    number = float(item)
                except OverflowError:  # whole numbers beyond floats are refused by their fields
                    continue
                yield where, f"{key}.{name}", kind, number


def _si_label(kind: str) -> str:
    if kind == "count":
        return ""
    label = unit_kind(kind).label
    return "" if label == "-" else label


def _shown(value: float, kind: str, unit: str) -> str:
    if kind == "count":
        return f"{value:g}"
    if unit:
        return f"{_number(from_si(value, kind, unit))} {_label(unit)}"
    return f"{_number(value)} {_si_label(kind)}".rstrip()


def _number(value: float) -> str:
    """Return a number as text: ``20000``, ``0.02``, ``1e10``, ``1e-7``."""
    text = f"{value:.6g}"
    if "e" in text:
        mantissa, exponent = text.split("e")
        return f"{mantissa}e{int(exponent)}"
    return text


def _label(unit: str) -> str:
    """Return a pint unit string as printed: ``kg*m^2`` → ``kg·m²``."""
    return unit.replace("*", "·").replace("^2", "²").replace("^3", "³")
