"""Quantities in model files: plain SI numbers or unit strings, converted to SI on read.

A value in a model file is either a number, taken as SI, or a string ``"<number> <unit>"`` such as
``"8 N*m/deg"``, ``"0.25 deg"``, ``"800 rpm"`` or ``"0.06 mm"``, parsed with pint and converted to
the SI unit of the field's kind. A unit of the wrong dimension (``"5 kg"`` for a stiffness) is an
error, and so is a value that is not a finite number (``"1e999 N*m"``, an integer beyond the float
range).

Pint treats the radian as dimensionless, so dimensions alone would let ``"50 Hz"`` pass as 50 rad/s
(without the factor 2π) and ``"209 N*m"`` as a stiffness of 209 N·m/rad. A unit string must
therefore also carry the angle to the power the kind's SI unit does (the power of the radian in
its root units, after expanding ``rpm``, ``deg``, ``revolution``, ``cycle``…): an angular speed
needs an angle per time (``rpm``, ``rad/s``, ``deg/s``), so every frequency in hertz (``Hz``,
``mHz``, ``kHz``, ``megahertz``…) and ``1/s`` are refused; a rotational stiffness or damping needs
an angle in its denominator (``N*m/rad``, ``N*m/deg``); a **frequency** counts cycles per second
[Hz] and refuses angular units (``rad/s``, ``rpm``). Plain numbers are SI and need no angle.

pint is the one authority on units, and it loads on the first unit string it converts (its import
and registry take a few tenths of a second). Each unit it converts (and checks) for a kind is
remembered by its **factor**, the SI value of one of it, pint's own: pint converts a
multiplicative unit as ``value * factor`` with that same factor, so ``number * factor`` is pint's
result to the bit. The factors are kept in the toolkit's cache folder (``units.json``, for this
pint installation and this module's rules), so a later process reads a model written with units
it has seen (the bundled ones, a user's own) without loading pint. A unit not seen before, an
offset unit (``degC``), a refused one or a registry changed in the process (a unit defined, a
context enabled) goes through pint.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import re
import shutil
import sys
import threading
from dataclasses import dataclass
from functools import cache, lru_cache
from importlib.util import find_spec
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from torsionkit.errors import UnitError
from torsionkit.toolkit.wording import with_article

if TYPE_CHECKING:
    import pint
    from numpy.typing import NDArray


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
        True for angular speeds and accelerations, which refuse frequencies in hertz (ambiguous by
        2π).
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
        Kind("force", "N", "N"),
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
        Kind("inverse time", "1/s", "1/s"),
        Kind("velocity", "m/s", "m/s"),
        Kind("frequency", "Hz", "Hz"),
        Kind("angular acceleration", "rad/s**2", "rad/s²", angular_rate=True),
        Kind("voltage", "V", "V"),
        Kind("power", "W", "W"),
    )
}

_NUMBER = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(.*?)\s*$")
# An exponent whose base is itself a power (``m**2**3``, ``m**(9**9)``): pint would evaluate it.
_EXPONENT_CHAIN = re.compile(r"(?:\*\*|\^)[^*/^]*(?:\*\*|\^)")
_EXPONENT = re.compile(r"(?:\*\*|\^)\s*\(?\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)")

MAX_TEXT = 200
"""Longest value string read. [characters]"""

MAX_EXPONENT = 12
"""Largest magnitude of an exponent in a unit string (``m**3``, ``s^-2``). [-]"""


@cache
def registry() -> pint.UnitRegistry:
    """Return the shared pint unit registry (created on first use).

    Parsing pint's definitions takes most of a second; pint keeps the parsed form in a cache
    folder (``pint-<version>`` in the toolkit's cache folder,
    :func:`torsionkit.toolkit.jit.cache_folder`), which a process builds in a scratch folder of
    its own and renames into place whole, so that no process reads a half-written one. A cache
    that cannot be read or written costs only the time: the registry is then built without it
    (and a damaged folder is removed).
    """
    # deferred: pint loads with the first unit it converts, not with the toolkit's numbers
    import pint

    built = _build_registry(pint)
    _watch(built)
    return built


def _build_registry(pint) -> pint.UnitRegistry:
    folder = _registry_cache(pint.__version__)
    if folder is not None and folder.is_dir():
        try:
            return pint.UnitRegistry(autoconvert_offset_to_baseunit=True, cache_folder=folder)
        except Exception:  # a damaged cache (truncated pickle, foreign files): build it anew
            shutil.rmtree(folder, ignore_errors=True)
    if folder is not None:
        scratch = folder.with_name(f".{folder.name}.{os.getpid()}.tmp")
        try:
            scratch.mkdir(parents=True)
            built = pint.UnitRegistry(autoconvert_offset_to_baseunit=True, cache_folder=scratch)
            scratch.rename(folder)  # fails if another process put one in place first: fine
            return built
        except OSError:
            pass
        finally:
            shutil.rmtree(scratch, ignore_errors=True)
    return pint.UnitRegistry(autoconvert_offset_to_baseunit=True)


def _registry_cache(pint_version: str) -> Path | None:
    """Return the folder of pint's parsed definitions, or None where there is no cache folder."""
    try:
        return _cache_folder() / f"pint-{pint_version}"
    except (OSError, RuntimeError):  # no home folder
        return None


def _cache_folder() -> Path:
    # deferred: the kernels' cache module is this module's neighbour, not needed to parse units
    from torsionkit.toolkit.jit import cache_folder

    return cache_folder()


_CHANGED: list[str] = []  # the registry's changes in this process (a unit defined…)
_WATCHED = ("define", "load_definitions", "enable_contexts")


def _watch(ureg) -> None:
    """Note any change of ``ureg`` through its public methods (see :func:`_pristine`)."""
    for name in _WATCHED:
        method = getattr(ureg, name)

        def noted(*args, _method=method, _name=name, **kwargs):
            _CHANGED.append(_name)
            return _method(*args, **kwargs)

        setattr(ureg, name, noted)
    _PRISTINE.append((tuple(ureg.preprocessors), ureg.case_sensitive))


_PRISTINE: list[tuple] = []


def _pristine() -> bool:
    """Whether pint's registry is as built (or not built): remembered factors are pint's."""
    if not registry.cache_info().currsize:
        return True
    ureg = registry()
    return not _CHANGED and (tuple(ureg.preprocessors), ureg.case_sensitive) == _PRISTINE[0]


FACTORS_VERSION = 1
"""Bumped whenever the remembered factors' file changes meaning."""

_FACTORS: dict[str, float] = {}
_FACTORS_STATE: dict[str, object] = {}  # "loaded": True once read, "signature": of this setup
_FACTORS_LOCK = threading.Lock()


def _factors_path() -> Path:
    return _cache_folder() / "units.json"


def _signature() -> dict:
    """Return pint's installation (its files) and this module's digest: the factors' validity."""
    if "signature" not in _FACTORS_STATE:
        spec = find_spec("pint")
        installed: list = []
        if spec is not None and spec.origin:
            with contextlib.suppress(OSError):
                st = os.stat(spec.origin)
                installed = [spec.origin, st.st_size, st.st_mtime_ns]
        digest = hashlib.sha256(Path(__file__).read_bytes()).hexdigest()
        _FACTORS_STATE["signature"] = {
            "version": FACTORS_VERSION,
            "pint": installed,
            "rules": digest,
        }
    return _FACTORS_STATE["signature"]  # type: ignore[return-value]


def _load_factors() -> None:
    """Read the remembered factors once per process (a missing or damaged file: none)."""
    if _FACTORS_STATE.get("loaded"):
        return
    _FACTORS_STATE["loaded"] = True
    try:
        data = json.loads(_factors_path().read_text(encoding="utf-8"))
    except (OSError, ValueError, RuntimeError):
        return
    if not isinstance(data, dict) or data.get("signature") != _signature():
        return
    factors = data.get("factors")
    if not isinstance(factors, dict):
        return
    for key, value in factors.items():
        if isinstance(key, str) and isinstance(value, float) and math.isfinite(value):
            _FACTORS.setdefault(key, value)


def _factor_key(direction: str, k: Kind, unit: str) -> str:
    return f"{direction}|{k.name}|{unit}"


def _known_factor(direction: str, k: Kind, unit: str) -> float | None:
    """Return pint's factor remembered for ``unit`` (``"to"`` or ``"from"`` SI), or None."""
    with _FACTORS_LOCK:
        _load_factors()
        factor = _FACTORS.get(_factor_key(direction, k, unit))
    if factor is None or not _pristine():
        return None
    return factor


def _remember(direction: str, k: Kind, unit: str, ureg, number: float, result: float) -> None:
    """Remember pint's factor of ``unit`` if pint converts it by that factor (not an offset)."""
    if not _pristine():
        return
    source, target = (unit, k.si or "dimensionless")
    if direction == "from":
        source, target = target, source
    try:
        one = ureg.Quantity(1.0, source)
        if not one._is_multiplicative:
            return
        factor = float(one.to(target).magnitude)
    except Exception:  # no plain factor (logarithmic units): left to pint
        return
    if not math.isfinite(factor) or number * factor != result:
        return
    key = _factor_key(direction, k, unit)
    with _FACTORS_LOCK:
        _load_factors()
        if _FACTORS.get(key) == factor:
            return
        _FACTORS[key] = factor
        snapshot = dict(_FACTORS)
    _write_factors(snapshot)


def _write_factors(factors: dict[str, float]) -> None:
    """Write the remembered factors atomically (merged with another process's; errors ignored)."""
    # deferred: the output helpers are needed only when a new factor is remembered
    from torsionkit.toolkit.outputs import write_text_atomic

    with contextlib.suppress(OSError, ValueError, RuntimeError):
        path = _factors_path()
        with contextlib.suppress(OSError, ValueError):
            data = json.loads(path.read_text(encoding="utf-8"))
            if isinstance(data, dict) and data.get("signature") == _signature():
                others = data.get("factors")
                if isinstance(others, dict):
                    factors = {**others, **factors}
        path.parent.mkdir(parents=True, exist_ok=True)
        text = json.dumps({"signature": _signature(), "factors": factors}, indent=0)
        write_text_atomic(path, text)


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
        The value is not a number, the unit is unknown, of the wrong dimension or without the
        angle the kind needs, or the result is not a finite number.
    """
    k = kind(kind_name)
    if isinstance(value, bool):
        raise UnitError(f"expected {with_article(k.name)} [{k.label}], not a boolean")
    if isinstance(value, int | float):
        try:
            result = float(value)
        except OverflowError:
            raise UnitError(_not_finite(k)) from None
    elif isinstance(value, str):
        result = _parse_string(value, k)
    elif _is_quantity(value):
        magnitude = value.magnitude
        if np.ndim(magnitude) != 0:
            raise UnitError(f"expected one {k.name} [{k.label}], got an array quantity")
        result = _convert(float(magnitude), str(value.units), str(value), k)
    else:
        raise UnitError(
            f"expected {with_article(k.name)} as a number [{k.label}], a string with a unit or "
            f"a pint quantity, not {type(value).__name__}"
        )
    if not math.isfinite(result):
        raise UnitError(_not_finite(k))
    return result


def _not_finite(k: Kind) -> str:
    return f"not a finite number (expected {with_article(k.name)} [{k.label}])"


def _parse_string(text: str, k: Kind) -> float:
    if len(text) > MAX_TEXT:
        raise UnitError(f"a value string is at most {MAX_TEXT} characters long (got {len(text)})")
    match = _NUMBER.match(text)
    if match is None:
        raise UnitError(
            f"cannot read {text!r} as '<number> <unit>' for {with_article(k.name)} [{k.label}]"
        )
    number, unit = float(match.group(1)), match.group(2)
    if not unit:
        return number
    return _convert(number, unit, text, k)


def _convert(number: float, unit: str, text: str, k: Kind) -> float:
    """Convert ``number`` in ``unit`` (as written in ``text``) to the SI unit of ``k``."""
    factor = _known_factor("to", k, unit)
    if factor is not None:
        return number * factor  # pint's product to the bit (see the module docstring)
    _check_exponents(unit, text)
    ureg = registry()
    # deferred: pint's errors are those of the registry just built
    import pint

    try:
        quantity = ureg.Quantity(number, unit)
    except (pint.errors.UndefinedUnitError, pint.errors.DefinitionSyntaxError, AttributeError):
        raise UnitError(f"unknown unit {unit!r} in {text!r}") from None
    except OverflowError:
        raise UnitError(_not_finite(k)) from None
    except Exception as exc:  # pint raises assorted parser errors for malformed expressions
        raise UnitError(f"cannot parse unit {unit!r} in {text!r}: {exc}") from None
    try:
        result = float(quantity.to(k.si or "dimensionless").magnitude)
    except pint.errors.DimensionalityError:
        raise UnitError(
            f"unit {unit!r} is not {with_article(k.name)} (expected something convertible to "
            f"{k.label})"
        ) from None
    except (OverflowError, ZeroDivisionError):
        raise UnitError(_not_finite(k)) from None
    except Exception as exc:  # e.g. logarithmic units, which have no plain conversion factor
        raise UnitError(f"cannot convert {unit!r} to {k.label}: {exc}") from None
    _check_angle(quantity, unit, k)
    _remember("to", k, unit, ureg, number, result)
    return result


def _check_exponents(unit: str, text: str) -> None:
    if _EXPONENT_CHAIN.search(unit):
        raise UnitError(f"unit {unit!r} in {text!r} raises a power to a power: write one exponent")
    for match in _EXPONENT.finditer(unit):
        if not abs(float(match.group(1))) <= MAX_EXPONENT:
            raise UnitError(
                f"unit {unit!r} in {text!r} has the exponent {match.group(1)}: at most "
                f"{MAX_EXPONENT} in magnitude"
            )


@lru_cache(maxsize=1024)
def angle_power(unit: str) -> float | None:
    """Power of the angle in ``unit``'s root units: 1 for rpm or deg/s, −1 for N·m/deg, 0 for Hz.

    Returns None for a unit without a plain conversion factor (logarithmic units).
    """
    try:
        root = registry().Quantity(1.0, unit or "dimensionless").to_root_units()
    except Exception:  # logarithmic and other units without a plain factor
        return None
    return float(dict(root.unit_items()).get("radian", 0))


def _check_angle(quantity, unit: str, k: Kind) -> None:
    expected = angle_power(k.si)
    given = angle_power(str(quantity.units))
    if expected is None or given is None or given == expected:
        return
    if k.angular_rate and given == 0:
        examples = "rpm, rad/s or deg/s" if k.name == "angular speed" else "rad/s**2 or rpm/s"
        raise UnitError(
            f"'{unit}' is ambiguous for {with_article(k.name)} (cycles or radians per second?): "
            f"use {examples}"
        )
    if k.name == "frequency":
        raise UnitError(
            f"unit {unit!r} is an angular unit, not a frequency: a frequency counts cycles per "
            "second [Hz]; write Hz or 1/s (1 rpm is 1/60 Hz, 1 rad/s is 1/(2π) Hz)"
        )
    if expected == -1 and given == 0:
        raise UnitError(
            f"unit {unit!r} has no angle in its denominator, so it is not "
            f"{with_article(k.name)} [{k.label}] (pint takes the radian as dimensionless): "
            "write e.g. "
            f"{k.label.replace('·', '*').replace('rad', 'deg')} or {k.label.replace('·', '*')}"
        )
    raise UnitError(
        f"unit {unit!r} has the angle to the power {given:g}, {with_article(k.name)} "
        f"[{k.label}] to the power {expected:g} (pint takes the radian as dimensionless)"
    )


def _is_quantity(value: object) -> bool:
    """Whether ``value`` is a pint quantity (of any registry; none before pint is loaded)."""
    pint = sys.modules.get("pint")
    return (pint is not None and isinstance(value, pint.Quantity)) or (
        hasattr(value, "magnitude") and hasattr(value, "units") and hasattr(value, "to")
    )


def si_values(value: object, kind_name: str, name: str) -> NDArray:
    """Convert the values of an argument ``name`` to a float array in the SI unit of a kind.

    Parameters
    ----------
    value : number, array, pint quantity, str or sequence of str
        Plain numbers and arrays are SI; a pint quantity (scalar or array, of any registry) and
        strings ``"<number> <unit>"`` are converted, with the same checks as model files (the
        dimension and the angle: ``rpm`` is an angular speed, ``Hz`` is not).
    kind_name : str
        Name of the expected kind, a key of :data:`KINDS`.
    name : str
        The argument's name, for messages.

    Raises
    ------
    UnitError
        A unit of the wrong dimension or angle, a value that is not a finite number.
    """
    k = kind(kind_name)
    try:
        if _is_quantity(value):
            magnitude = np.asarray(value.magnitude, dtype=float)
            unit = str(value.units)
            factor = _convert(1.0, unit, f"{unit}", k)
            # pint converts offset units (degC) by an offset, not a factor
            offset = _convert(0.0, unit, f"{unit}", k)
            out = offset + (factor - offset) * magnitude
        elif isinstance(value, str):
            out = np.asarray(to_si(value, kind_name), dtype=float)
        else:
            items = np.asarray(value, dtype=object)
            if items.dtype == object and any(
                isinstance(x, str) or _is_quantity(x) for x in items.ravel()
            ):
                flat = [to_si(x, kind_name) for x in items.ravel()]
                out = np.asarray(flat, dtype=float).reshape(items.shape)
            else:
                out = np.asarray(value, dtype=float)
    except UnitError as exc:
        raise UnitError(f"{name}: {exc}") from None
    except (TypeError, ValueError) as exc:
        raise UnitError(f"{name}: expected numbers [{k.label}] ({exc})") from None
    if not np.all(np.isfinite(out)):
        raise UnitError(f"{name}: {_not_finite(k)}")
    return out


def from_si(value: float, kind_name: str, unit: str) -> float:
    """Convert an SI value of ``kind_name`` to ``unit`` (for display and file writers)."""
    k = kind(kind_name)
    factor = _known_factor("from", k, unit)
    if factor is not None:
        return float(value * factor)  # pint's product to the bit (see the module docstring)
    ureg = registry()
    quantity = ureg.Quantity(value, k.si or "dimensionless")
    result = float(quantity.to(unit).magnitude)
    _remember("from", k, unit, ureg, value, result)
    return result
