"""Channel nomenclature of test data: canonical names, accepted aliases and physical kinds.

Test-data columns are renamed into the toolkit's nomenclature on load (docs/test-data.md):

- ``time`` [s]; order cuts ``speed`` [rad/s], ``order`` [-], ``amplitude``, ``phase`` [rad];
  torsion curves ``angle`` [rad], ``torque`` [N·m], ``branch``; FRFs ``frequency`` [Hz],
  ``magnitude``/``phase`` or ``real``/``imag``;
- time-history channels named after the model: ``<dof>_speed`` [rad/s], ``<dof>_acceleration``
  [rad/s²], ``<element>_angle`` [rad], ``<element>_torque`` [N·m], and raw pulse channels
  ``<dof>_encoder`` / ``<dof>_tacho`` [V] (a toothed wheel's sensor voltage).

A header is normalized (lower case, spaces and hyphens to underscores) and looked up in
:data:`ALIASES` before its kind is decided by the name or its suffix.
"""

from __future__ import annotations

import difflib
import re

#: Accepted spellings → canonical names (after normalization).
ALIASES: dict[str, str] = {
    "t": "time",
    "time_s": "time",
    "zeit": "time",
    "zeitstempel": "time",
    "timestamp": "time",
    "crank_speed": "engine_speed",
    "engine_rpm": "engine_speed",
    "n_engine": "engine_speed",
    "n_eng": "engine_speed",
    "n_mot": "engine_speed",
    "nmot": "engine_speed",
    "n_motor": "engine_speed",
    "enginespeed": "engine_speed",
    "engspeed": "engine_speed",
    "eng_speed": "engine_speed",
    "motordrehzahl": "engine_speed",
    "drehzahl_motor": "engine_speed",
    "rpm": "speed",
    "drehzahl": "speed",
    "getriebeeingangsdrehzahl": "input_shaft_speed",
    "drehzahl_getriebeeingang": "input_shaft_speed",
    "n_getriebe": "input_shaft_speed",
    "n_ge": "input_shaft_speed",
    "kurbelwinkel": "crank_angle",
    "crankangle": "crank_angle",
    "fahrzeuggeschwindigkeit": "vehicle_speed",
    "v_fzg": "vehicle_speed",
    "drehmoment": "torque",
    "engine_speed_rpm": "engine_speed",
    "transmission_input_speed": "input_shaft_speed",
    "gearbox_input_speed": "input_shaft_speed",
    "n_input": "input_shaft_speed",
    "deflection": "angle",
    "twist": "angle",
    "isolator_angle_deg": "angle",
    "moment": "torque",
    "freq": "frequency",
    "f": "frequency",
    "amp": "amplitude",
    "mag": "magnitude",
    "re": "real",
    "im": "imag",
    "imaginary": "imag",
    "direction": "branch",
}

#: Fixed names and their kinds (keys of :data:`torsionkit.toolkit.units.KINDS`).
FIXED: dict[str, str] = {
    "time": "time",
    "speed": "angular speed",
    "order": "dimensionless",
    "phase": "angle",
    "angle": "angle",
    "torque": "torque",
    "frequency": "frequency",
    "real": "",
    "imag": "",
    "magnitude": "",
    "amplitude": "",
    "coherence": "dimensionless",
}

#: Suffixes of time-history channels and their kinds.
SUFFIXES: dict[str, str] = {
    "_speed": "angular speed",
    "_acceleration": "angular acceleration",
    "_angle": "angle",
    "_torque": "torque",
    "_encoder": "voltage",
    "_tacho": "voltage",
}

#: Text columns (no unit, not converted).
TEXT = frozenset({"branch", "signal"})

_HEADER = re.compile(r"^\s*(?P<name>[^\[\]]*?)\s*(?:\[(?P<unit>[^\[\]]*)\])?\s*$")


def normalize(name: str) -> str:
    """Return ``name`` in lower case with spaces, dots and hyphens as underscores."""
    return re.sub(r"[\s.\-/]+", "_", name.strip().lower()).strip("_")


def canonical(name: str) -> str:
    """Return the canonical channel name of a file's column name (see :data:`ALIASES`)."""
    key = normalize(name)
    return ALIASES.get(key, key)


def split_header(header: str) -> tuple[str, str]:
    """Split ``"engine speed [rpm]"`` into its name and unit (``""`` when no unit is given)."""
    match = _HEADER.match(header)
    if match is None:
        raise ValueError(f"cannot read column header {header!r} as 'name [unit]'")
    return match.group("name"), (match.group("unit") or "").strip()


def kind_of(name: str) -> str | None:
    """Return the kind of channel ``name``: ``""`` when the file's unit decides, ``None``: text."""
    if name in TEXT:
        return None
    if name in FIXED:
        return FIXED[name]
    for suffix, kind in SUFFIXES.items():
        if name.endswith(suffix):
            return kind
    return ""


def suggestion(name: str, known: list[str]) -> str:
    """Return ``" (did you mean 'x'?)"`` for the closest of ``known``, or ``""``."""
    close = difflib.get_close_matches(name, known, n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""
