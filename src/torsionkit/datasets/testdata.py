"""Test data: one labelled table per measurement, renamed into the nomenclature and in SI.

Four kinds, told apart by the ``kind`` metadata or by their columns (docs/test-data.md):

``time-history``
    ``time`` and channels (``engine_speed [rpm]``, ``engine_encoder [V]``, ...).
``order-cut``
    ``speed``, ``order``, ``amplitude`` (and optionally ``phase``) of one ``signal``; the order
    may be given once in the metadata instead (``order: 2``, or ``order: sum`` for the sum of the
    orders' magnitudes, stored as NaN); the
    amplitude convention (``peak``, ``peak-peak`` or ``rms``) is stated in the metadata and
    converted to 0-peak on load.
``torsion-curve``
    ``angle``, ``torque`` and optionally ``branch`` (``loading``/``unloading``; derived from the
    direction of the angle when absent).
``frf``
    ``frequency`` and ``magnitude``/``phase`` or ``real``/``imag`` of ``output``/``input``.

Every reader ends in :func:`build_test_data`, which checks the columns and returns
:class:`TestData`; every problem names the file, the column and the line or sample.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from torsionkit.datasets import channels
from torsionkit.errors import DataError, Problem, UnitError
from torsionkit.toolkit import units
from torsionkit.toolkit.display import Summary, listing, shows_summary
from torsionkit.toolkit.wording import with_article

DataKind = Literal["time-history", "order-cut", "torsion-curve", "frf"]
KINDS: tuple[str, ...] = ("time-history", "order-cut", "torsion-curve", "frf")

#: Amplitude conventions and their factor to 0-peak.
AMPLITUDE_CONVENTIONS: dict[str, float] = {
    "peak": 1.0,
    "0-peak": 1.0,
    "peak-peak": 0.5,
    "rms": math.sqrt(2.0),
}

_KIND_WORDS = {
    "time-history": "a time history",
    "order-cut": "an order cut",
    "torsion-curve": "a torsion curve",
    "frf": "an FRF",
}

_REQUIRED: dict[str, tuple[str, ...]] = {
    "time-history": ("time",),
    "order-cut": ("speed", "order", "amplitude"),
    "torsion-curve": ("angle", "torque"),
    "frf": ("frequency",),
}


@dataclass(frozen=True)
class RawColumn:
    """A column as read from a file, before renaming and unit conversion.

    Parameters
    ----------
    header : str
        Name as written in the file.
    unit : str
        Unit as written in the file (``""`` when none).
    values : ndarray
        Values: float (NaN where missing) or, for text columns, objects.
    bad : ndarray, optional
        Indices of entries that could not be read as numbers.
    """

    header: str
    unit: str
    values: NDArray
    bad: NDArray = field(default_factory=lambda: np.zeros(0, int))


@shows_summary
@dataclass(frozen=True)
class TestData:
    """A measurement in the toolkit's nomenclature and in SI.

    Parameters
    ----------
    kind : str
        One of :data:`KINDS`.
    table : pandas.DataFrame
        Columns by canonical name, in SI (amplitudes 0-peak; FRFs complex in ``response``).
    units : dict
        SI unit label of each column (``""`` dimensionless, ``None`` text).
    metadata : dict
        Key-value metadata of the file (provenance, maneuver, signal, ...), as strings.
    source : str
        File the data came from.
    original : dict
        Canonical name → (header, unit) as written in the file (extra channels included).
    extra : pandas.DataFrame, optional
        Channels that are not torsional quantities (a vehicle speed, temperatures, pressures,
        bus signals), one row per row of ``table``: in SI where their unit is known (NaN where a
        value is missing), text where they hold text. Not analysed unless asked for by name.
    extra_units : dict, optional
        Unit label of each extra channel: SI, the file's own when unknown, ``None`` for text.
    notes : tuple of str, optional
        What the reader detected or assumed (encoding, decimal comma, unit conventions, extra
        and skipped channels).
    """

    __test__ = False  # not a pytest class

    kind: str
    table: pd.DataFrame
    units: dict[str, str | None]
    metadata: dict[str, str]
    source: str
    original: dict[str, tuple[str, str]] = field(default_factory=dict)
    extra: pd.DataFrame = field(default_factory=pd.DataFrame)
    extra_units: dict[str, str | None] = field(default_factory=dict)
    notes: tuple[str, ...] = ()

    def overview(self) -> Summary:
        """Return the kind, source, rows and channels with their units."""
        rows = [
            ("kind", self.kind),
            ("source", self.source),
            ("rows", str(len(self.table))),
            (
                "channels",
                listing(
                    self.table.columns,
                    8,
                    lambda c: f"{c} [{self.units.get(c)}]" if self.units.get(c) else str(c),
                ),
            ),
        ]
        extra = [(k, str(v)) for k, v in self.metadata.items() if k not in ("kind", "source")]
        rows += extra[:4]
        return Summary("Test data", rows, self.table)

    def __getitem__(self, name: str) -> NDArray:
        """Column ``name`` in SI (a channel of :attr:`table`, else of :attr:`extra`)."""
        if name in self.table.columns:
            return self.table[name].to_numpy()
        if name in self.extra.columns:
            return self.extra[name].to_numpy()
        known = list(self.table.columns) + list(self.extra.columns)
        raise KeyError(
            f"{self.source}: no column {name!r}; it has {known}" + channels.suggestion(name, known)
        )

    @property
    def channels(self) -> list[str]:
        """Names of the columns other than the kind's abscissa."""
        axis = _REQUIRED[self.kind][0]
        return [c for c in self.table.columns if c != axis]

    @property
    def synthetic(self) -> bool:
        """True when the metadata labels the data as synthetic (generated, not measured)."""
        return self.metadata.get("provenance", "").lower().startswith("synthetic")

    def to_dataframe(self) -> pd.DataFrame:
        """Return a copy of the table (SI, canonical names)."""
        return self.table.copy()

    def columns_for_writing(self) -> list[tuple[str, str | None, NDArray]]:
        """(name, SI unit or None for text, values) per column as files store them.

        An FRF's complex ``response`` becomes ``real`` and ``imag`` in the response's unit; the
        extra channels follow the table's.
        """
        out = []
        for name in self.table.columns:
            values = self.table[name].to_numpy()
            if name == "response" and self.kind == "frf":
                unit = self.units.get("response")
                out += [("real", unit, values.real), ("imag", unit, values.imag)]
            else:
                out.append((name, self.units.get(name), values))
        for name in self.extra.columns:
            out.append((name, self.extra_units.get(name), self.extra[name].to_numpy()))
        return out


def _locate(index: int, first_line: int | None) -> str:
    return f"line {first_line + index}" if first_line is not None else f"sample {index}"


def _span(first: int, last: int, first_line: int | None) -> str:
    if first_line is None:
        return f"samples {first}-{last}"
    return f"lines {first_line + first}-{first_line + last}"


def _runs(mask: NDArray) -> list[tuple[int, int]]:
    """(first, last) index of each run of True in ``mask``."""
    idx = np.flatnonzero(mask)
    if idx.size == 0:
        return []
    breaks = np.flatnonzero(np.diff(idx) > 1)
    starts = np.concatenate([[idx[0]], idx[breaks + 1]])
    ends = np.concatenate([idx[breaks], [idx[-1]]])
    return list(zip(starts.tolist(), ends.tolist(), strict=True))


def unit_factor(unit: str, kind: str) -> tuple[float, str]:
    """Factor from ``unit`` to SI for a channel of ``kind`` and the SI label.

    For kind ``""`` (the unit decides) the unit is converted to pint's SI base units. Units
    with an offset (``degC``) or a logarithmic scale (``dB``) have no factor: refused.
    """
    factor, offset, label = unit_conversion(unit, kind)
    if offset:
        raise UnitError(
            f"unit {unit!r} has an offset (an absolute temperature scale), not a factor to SI: "
            "use K, or delta_degC for a difference"
        )
    return factor, label


def unit_conversion(unit: str, kind: str) -> tuple[float, float, str]:
    """``(factor, offset, label)``: SI = factor·value + offset for a channel of ``kind``.

    The offset is non-zero only for temperature scales such as ``degC``; logarithmic units
    (``dB``), units of zero or non-finite scale and unknown units raise :class:`UnitError`.
    """
    if kind:
        k = units.kind(kind)
        label = k.si

        def si(x: float) -> float:
            return units.to_si(f"{x:g} {unit}" if unit else x, kind)

    else:
        if not unit:
            return 1.0, 0.0, ""
        ureg = units.registry()
        try:
            quantity = ureg.Quantity(1.0, unit).to_base_units()
            label = f"{quantity.units:~}"
        except Exception:
            raise UnitError(f"unknown unit {unit!r}") from None

        def si(x: float) -> float:
            return float(ureg.Quantity(x, unit).to_base_units().magnitude)

    try:
        one, zero, two = si(1.0), si(0.0), si(2.0)
    except UnitError:
        raise
    except Exception as exc:  # pint's assorted errors of odd units (offsets in products, ...)
        raise UnitError(f"cannot convert unit {unit!r} to SI ({exc})") from None
    factor = one - zero
    if not (math.isfinite(factor) and math.isfinite(zero) and factor != 0):
        raise UnitError(f"unit {unit!r} is not a usable scale (1 {unit} = {one!r} {label})")
    if not math.isclose(two - zero, 2 * factor, rel_tol=1e-9):
        raise UnitError(
            f"unit {unit!r} is not linear (a logarithmic unit?): give the values as plain "
            "numbers of a linear unit"
        )
    return factor, zero, label


#: How a speed channel in a unit of frequency (``1/min``, ``1/s``, ``Hz``) is read (metadata
#: ``frequency_as_speed``): counting revolutions (the rotational frequency n of DIN 1301, as test
#: systems write ``1/min`` for rpm), counting radians, or refused as ambiguous.
FREQUENCY_AS_SPEED = ("revolutions", "radians", "refuse")

#: Test-system spellings of units, word by word → pint (see :func:`bench_unit`).
UNIT_WORDS: dict[str, str] = {
    "Nm": "N*m",
    "kNm": "kN*m",
    "daNm": "daN*m",
    "mNm": "mN*m",
    "Nmm": "N*mm",
    "Ncm": "N*cm",
    "lbft": "lbf*ft",
    "lbfft": "lbf*ft",
    "ftlb": "ft*lbf",
    "ftlbf": "ft*lbf",
    "inlb": "in*lbf",
    "lbin": "lbf*in",
    "U": "revolution",
    "Umdr": "revolution",
    "rev": "revolution",
    "revs": "revolution",
    "r": "revolution",
    "tr": "revolution",
    "Upm": "revolution/minute",
    "UpM": "revolution/minute",
    "UPM": "revolution/minute",
    "RPM": "rpm",
    "Rpm": "rpm",
    "kph": "km/h",
    "kmh": "km/h",
    "sec": "s",
    "msec": "ms",
    "°KW": "deg",
    "°CA": "deg",
    "degCA": "deg",
    "CAD": "deg",
    "°": "deg",
    "°C": "degC",
    "°F": "degF",
}

#: Spellings of "no unit" (dimensionless).
NO_UNIT = frozenset({"-", "–", "—", "1", "none", "n/a", "na", "()", "[]", "ratio", "dimensionless"})

_UNIT_TOKEN = re.compile(r"[A-Za-zµμ°]+")
_SUPERSCRIPTS = str.maketrans({"²": "**2", "³": "**3", "·": "*", "×": "*", "⋅": "*"})


def bench_unit(unit: str) -> str:
    """Return a unit as test systems write it in pint's syntax (``Nm`` → ``N*m``).

    Word by word through :data:`UNIT_WORDS` (``U/min`` → ``revolution/minute``, ``°KW`` →
    ``deg``); ``N.m`` and ``N-m`` are products, ``min-1`` and ``min⁻¹`` powers, ``° C`` is
    ``degC``; the spellings of :data:`NO_UNIT` are ``""``.
    """
    text = unit.strip()
    if text.lower() in NO_UNIT:
        return ""
    text = text.replace("⁻¹", "**-1").replace("⁻²", "**-2").translate(_SUPERSCRIPTS)
    text = re.sub(r"(?:°|\bdeg)\s+([CF])\b", r"deg\1", text)
    text = re.sub(r"(?<=[A-Za-z°])-(?=\d)", "**-", text)  # min-1, s-2
    text = re.sub(r"(?<=[A-Za-z])[.\-](?=[A-Za-z])", "*", text)  # N.m, N-m, lbf.ft
    return _UNIT_TOKEN.sub(lambda m: UNIT_WORDS.get(m.group(), m.group()), text)


def _dimensionality(unit: str):
    try:
        return units.registry().Quantity(1.0, unit or "dimensionless").dimensionality
    except Exception:  # pint's assorted errors of unknown or malformed units
        return None


def _count_rotations(unit: str, kind: str, mode: str) -> str:
    """Return ``unit`` × revolution (or radian) for a rotational rate given as a frequency."""
    if not kind or mode == "refuse" or not units.kind(kind).angular_rate or not unit:
        return unit
    si = units.kind(kind).si
    if units.angle_power(unit) != 0 or _dimensionality(unit) != _dimensionality(si):
        return unit
    return f"{'revolution' if mode == 'revolutions' else 'radian'}*({unit})"


#: Kinds of suffix channels whose linear counterpart is another machine's quantity (a vehicle
#: speed in km/h, a belt's acceleration in m/s²): such channels are extra channels.
_LINEAR_COUNTERPARTS = {
    "angular speed": "m/s",
    "angular acceleration": "m/s**2",
}


def _is_extra(name: str, kind: str, unit: str) -> bool:
    """Return whether channel ``name`` of ``kind`` in ``unit`` is not a torsional quantity."""
    if name in channels.FIXED:
        return False
    if kind == "":
        return True
    linear = _LINEAR_COUNTERPARTS.get(kind)
    if linear is None or not unit:
        return False
    return _dimensionality(unit) == _dimensionality(linear)


def is_extra_channel(header: str, unit: str, metadata: dict[str, str]) -> bool:
    """Return whether a file's channel ``header`` in ``unit`` is an extra (not torsional) one.

    Extra: a name with no torsional kind (temperatures, pressures, bus signals: the unit
    decides), a speed or acceleration in a linear unit (km/h, m/s²), or a name listed in the
    metadata ``extra_channels``.
    """
    name = channels.canonical(header)
    declared = {
        channels.canonical(n) for n in metadata.get("extra_channels", "").split(",") if n.strip()
    }
    kind = channels.kind_of(name)
    if kind is None:
        return False
    return name in declared or _is_extra(name, kind, bench_unit(unit))


def _extra_channel(
    col: RawColumn,
    unit: str,
    where: str,
    first_line: int | None,
    problems: list[Problem],
    notes: list[str],
) -> tuple[NDArray, str | None] | None:
    """Values and unit label of an extra channel: text, or numbers in SI (missing: NaN)."""
    values = col.values
    if col.bad.size:
        text = np.array([str(v).strip() for v in values], dtype=object)
        if col.bad.size == np.count_nonzero(text != ""):  # text throughout: a text channel
            return text, None
        i = int(col.bad[0])
        problems.append(
            Problem(
                f"{where} {_locate(i, first_line)}",
                f"not a number ({col.bad.size} such entr{'y' if col.bad.size == 1 else 'ies'})",
                values[i] if values.dtype == object else None,
            )
        )
        return None
    values = np.asarray(values, float)
    try:
        factor, offset, label = unit_conversion(unit, "")
    except UnitError as exc:
        notes.append(f"{where}: kept as written, not in SI ({exc})")
        return values, col.unit
    with np.errstate(over="ignore", invalid="ignore"):
        converted = values * factor + offset
    bad = np.isfinite(values) & ~np.isfinite(converted)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        problems.append(
            Problem(
                f"{where} {_locate(i, first_line)}",
                f"too large to convert from {col.unit} to SI ({label or '-'})",
                float(values[i]),
            )
        )
        return None
    return converted, label


def detect_kind(names: list[str], metadata: dict[str, str]) -> str | None:
    """Kind of a table from its ``kind`` metadata or from its column names."""
    given = metadata.get("kind")
    if given:
        return given
    cols = set(names)
    if "time" in cols:
        return "time-history"
    if {"speed", "order", "amplitude"} <= cols:
        return "order-cut"
    if {"angle", "torque"} <= cols:
        return "torsion-curve"
    if "frequency" in cols:
        return "frf"
    for kind, required in _REQUIRED.items():  # a misspelled abscissa: say so as a missing column
        if channels.suggestion(required[0], names):
            return kind
    return None


def build_test_data(
    raw: list[RawColumn],
    metadata: dict[str, str],
    source: str,
    first_line: int | None = None,
) -> TestData:
    """Check, rename and convert raw columns into :class:`TestData`.

    Parameters
    ----------
    raw : list of RawColumn
        The file's columns.
    metadata : dict
        The file's metadata.
    source : str
        File name used in messages.
    first_line : int, optional
        File line of the first data row (text files); binary files report sample indices.

    Raises
    ------
    DataError
        Every problem found, each naming the column and the line or sample.
    """
    problems: list[Problem] = []
    metadata = {str(k).strip().lower(): str(v).strip() for k, v in metadata.items()}
    names = [channels.canonical(c.header) for c in raw]
    seen: dict[str, int] = {}
    for k, (name, col) in enumerate(zip(names, raw, strict=True)):
        if not name:
            problems.append(Problem(f"column {k + 1}", "has no name"))
            continue
        if name in seen:
            j = seen[name]
            same = "" if raw[j].header == col.header else f" ({raw[j].header!r})"
            problems.append(
                Problem(
                    f"column {col.header!r}",
                    f"names the same channel {name!r} as column {j + 1}{same}: "
                    f"columns {j + 1} and {k + 1}",
                )
            )
        seen.setdefault(name, k)
    if not raw or len(raw[0].values) == 0:
        raise DataError(source, [Problem("", "no data rows")])
    lengths = [len(c.values) for c in raw]
    for col, n in zip(raw, lengths, strict=True):
        if n != lengths[0]:
            problems.append(
                Problem(
                    f"column {col.header!r}",
                    f"{n} samples where column {raw[0].header!r} has {lengths[0]}",
                )
            )
    if problems:
        raise DataError(source, problems)
    kind = detect_kind(names, metadata)
    if kind is None or kind not in KINDS:
        field_name = "metadata 'kind'" if kind else "columns"
        message = (
            f"unknown kind; use one of {list(KINDS)}"
            if kind
            else "cannot tell the kind of data: need a 'time' column (time history), "
            "'speed, order, amplitude' (order cut), 'angle, torque' (torsion curve) or "
            "'frequency' (FRF), or a 'kind' metadata line"
        )
        raise DataError(source, [Problem(field_name, message, kind or [c.header for c in raw])])
    order_given = metadata.get("order", "")
    for need in _REQUIRED[kind]:
        if need == "order" and order_given:
            continue
        if need not in names:
            problems.append(
                Problem(
                    f"column {need!r}",
                    f"missing (required in {with_article(kind)} file; columns are "
                    f"{[c.header for c in raw]})" + channels.suggestion(need, names),
                )
            )
    amplitude_factor = 1.0
    signal_kind = ""
    if kind == "order-cut":
        convention = metadata.get("amplitude", "").lower()
        if convention not in AMPLITUDE_CONVENTIONS:
            problems.append(
                Problem(
                    "metadata 'amplitude'",
                    f"state the amplitude convention: one of {list(AMPLITUDE_CONVENTIONS)}",
                    metadata.get("amplitude"),
                )
            )
        else:
            amplitude_factor = AMPLITUDE_CONVENTIONS[convention]
            metadata["amplitude"] = "peak"
            metadata["amplitude_as_given"] = convention
        signal = metadata.get("signal", "")
        if not signal and "signal" not in names:
            problems.append(Problem("metadata 'signal'", "name the signal the cut belongs to"))
        signal_kind = channels.kind_of(channels.canonical(signal)) or "" if signal else ""
    if kind == "frf":
        pairs = ({"magnitude", "phase"} <= set(names), {"real", "imag"} <= set(names))
        if not any(pairs):
            problems.append(
                Problem("columns", "an FRF needs 'magnitude' and 'phase', or 'real' and 'imag'")
            )
        for key in ("input", "output"):
            if not metadata.get(key):
                problems.append(Problem(f"metadata {key!r}", "name the FRF's " + key))
    if problems:
        raise DataError(source, problems)

    table: dict[str, NDArray] = {}
    unit_labels: dict[str, str | None] = {}
    original: dict[str, tuple[str, str]] = {}
    extra: dict[str, NDArray] = {}
    extra_units: dict[str, str | None] = {}
    notes: list[str] = []
    mode = metadata.get("frequency_as_speed", "revolutions").lower()
    if mode not in FREQUENCY_AS_SPEED:
        problems.append(
            Problem(
                "metadata 'frequency_as_speed'",
                f"one of {list(FREQUENCY_AS_SPEED)}",
                metadata.get("frequency_as_speed"),
            )
        )
        mode = "refuse"
    declared = {
        channels.canonical(n) for n in metadata.get("extra_channels", "").split(",") if n.strip()
    }
    for name, col in zip(names, raw, strict=True):
        original[name] = (col.header, col.unit)
        where = f"column {col.header!r}"
        ckind = channels.kind_of(name)
        if ckind is None:
            table[name] = np.array([str(v).strip().lower() for v in col.values], dtype=object)
            unit_labels[name] = None
            continue
        unit = bench_unit(col.unit)
        if name in declared or _is_extra(name, ckind, unit):
            found = _extra_channel(col, unit, where, first_line, problems, notes)
            if found is not None:
                extra[name], extra_units[name] = found
            continue
        if col.bad.size:
            i = int(col.bad[0])
            problems.append(
                Problem(
                    f"{where} {_locate(i, first_line)}",
                    f"not a number ({col.bad.size} such entr{'y' if col.bad.size == 1 else 'ies'})",
                    col.values[i] if col.values.dtype == object else None,
                )
            )
            continue
        values = np.asarray(col.values, float)
        missing = ~np.isfinite(values)
        if missing.any():
            runs = _runs(missing)
            a, b = runs[0]
            span = _locate(a, first_line) if a == b else _span(a, b, first_line)
            problems.append(
                Problem(
                    f"{where} {span}",
                    f"missing or non-finite values ({int(missing.sum())} in {len(runs)} "
                    f"run{'s' if len(runs) != 1 else ''})",
                )
            )
            continue
        if ckind == "" and name == "amplitude":
            ckind = signal_kind
        if ckind and ckind != "dimensionless" and not col.unit:
            what = units.kind(ckind).name
            problems.append(
                Problem(
                    where,
                    f"no unit: write the header as '{col.header} [unit]' "
                    f"({_article(what)} {what}, e.g. {units.kind(ckind).label})",
                )
            )
            continue
        counted = _count_rotations(unit, ckind, mode)
        if counted != unit:
            notes.append(
                f"{where}: {col.unit!r} read as {counted} (a rotational frequency counts "
                f"{mode}; metadata 'frequency_as_speed' to change)"
            )
        try:
            factor, offset, label = unit_conversion(counted, ckind)
            if offset and name in channels.FIXED:  # amplitudes, FRF parts: differences, ratios
                factor, label = unit_factor(counted, ckind)
        except UnitError as exc:
            message = str(exc).replace(repr(counted), repr(col.unit))
            problems.append(Problem(where, message, col.unit))
            continue
        with np.errstate(over="ignore"):
            values = values * factor
            if name == "amplitude":
                values = values * amplitude_factor
            if offset:
                values = values + offset
        if not np.all(np.isfinite(values)):
            i = int(np.flatnonzero(~np.isfinite(values))[0])
            problems.append(
                Problem(
                    f"{where} {_locate(i, first_line)}",
                    f"too large to convert from {col.unit} to SI ({label or '-'})",
                    float(col.values[i]),
                )
            )
            continue
        table[name] = values
        unit_labels[name] = label
    if extra:
        notes.append(
            "extra channels (not torsional quantities, kept, not analysed): " + ", ".join(extra)
        )
    if lengths[0] < 2:
        axis = _REQUIRED[kind][0]
        where = f"column {raw[names.index(axis)].header!r}" if axis in names else ""
        one = "sample" if first_line is None else "row"
        problems.append(Problem(where, f"one {one} only: {_KIND_WORDS[kind]} needs at least two"))
    if problems:
        raise DataError(source, problems)
    if kind == "order-cut" and "order" not in table:
        if order_given.lower() == "sum":
            table["order"] = np.full(len(next(iter(table.values()))), np.nan)
        else:
            try:
                order = float(order_given)
            except ValueError:
                order = math.nan
            if not (math.isfinite(order) and order > 0):
                raise DataError(
                    source,
                    [Problem("metadata 'order'", "a positive order number or 'sum'", order_given)],
                )
            table["order"] = np.full(len(next(iter(table.values()))), order)
        unit_labels["order"] = ""
    _check_abscissa(kind, table, source, first_line)
    if kind == "torsion-curve":
        table["branch"] = _branches(table, source, first_line, original)
        unit_labels["branch"] = None
    if kind == "frf":
        if "real" in table and "imag" in table:
            response = table["real"] + 1j * table["imag"]
            unit_labels["response"] = unit_labels["real"]
        else:
            response = table["magnitude"] * np.exp(1j * table["phase"])
            unit_labels["response"] = unit_labels["magnitude"]
        for key in ("real", "imag", "magnitude", "phase"):
            table.pop(key, None)
            unit_labels.pop(key, None)
        table["response"] = response
    frame = pd.DataFrame(table)
    extra_frame = pd.DataFrame(extra, index=frame.index)
    return TestData(
        kind, frame, unit_labels, metadata, source, original, extra_frame, extra_units, tuple(notes)
    )


def _check_abscissa(kind: str, table: dict, source: str, first_line: int | None) -> None:
    if kind == "time-history":
        t = table["time"]
        steps = np.diff(t)
        bad = np.flatnonzero(steps <= 0)
        if bad.size:
            i = int(bad[0]) + 1
            what = "repeats" if steps[bad[0]] == 0 else "decreases"
            raise DataError(
                source,
                [
                    Problem(
                        f"column 'time' {_locate(i, first_line)}",
                        f"time {what} ({t[i]:.9g} s after {t[i - 1]:.9g} s): the time "
                        f"column must increase strictly ({bad.size} such "
                        f"step{'s' if bad.size > 1 else ''})",
                    )
                ],
            )
    if kind == "frf" and np.any(np.diff(table["frequency"]) <= 0):
        i = int(np.flatnonzero(np.diff(table["frequency"]) <= 0)[0]) + 1
        raise DataError(
            source,
            [Problem(f"column 'frequency' {_locate(i, first_line)}", "must increase strictly")],
        )
    if kind == "order-cut":
        for name, bad, must in (
            ("speed", table["speed"] <= 0, "must be positive"),
            ("order", table["order"] <= 0, "must be positive"),
            ("amplitude", table["amplitude"] < 0, "must not be negative"),
        ):
            if np.any(bad):
                i = int(np.flatnonzero(bad)[0])
                raise DataError(
                    source,
                    [
                        Problem(
                            f"column {name!r} {_locate(i, first_line)}",
                            must,
                            float(table[name][i]),
                        )
                    ],
                )


def _article(word: str) -> str:
    return "an" if word[:1].lower() in "aeiou" else "a"


_BRANCH_WORDS = {
    "loading": "loading",
    "load": "loading",
    "up": "loading",
    "+1": "loading",
    "1": "loading",
    "unloading": "unloading",
    "unload": "unloading",
    "down": "unloading",
    "-1": "unloading",
}


def _branches(table: dict, source: str, first_line: int | None, original: dict) -> NDArray:
    """Loading/unloading label per sample (given, or from the direction of the angle)."""
    if "branch" in table:
        out = []
        for i, word in enumerate(table["branch"]):
            if word not in _BRANCH_WORDS:
                header = original["branch"][0]
                raise DataError(
                    source,
                    [
                        Problem(
                            f"column {header!r} {_locate(i, first_line)}",
                            "branch must be 'loading' or 'unloading'",
                            word,
                        )
                    ],
                )
            out.append(_BRANCH_WORDS[word])
        return np.array(out, dtype=object)
    angle, torque = table["angle"], table["torque"]
    # the direction of the angle; where it stands still (the vertical stretch of a loop at a
    # turning point) the direction of the torque; else the previous direction
    step = np.sign(np.diff(angle))
    step = np.where(step == 0, np.sign(np.diff(torque)), step)
    direction = np.concatenate([step[:1], step])
    for i in range(1, direction.size):
        if direction[i] == 0:
            direction[i] = direction[i - 1]
    return np.where(direction >= 0, "loading", "unloading").astype(object)
