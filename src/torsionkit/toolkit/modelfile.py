"""Model files (TOML): read with all problems reported, write in SI, resolve bundled names.

Reading goes TOML → pydantic validation (units, bounds, fields) → topology checks of every gear.
Every problem is collected into one :class:`~torsionkit.errors.ModelError` that names the file,
the field path and the value. Values outside their plausible range
(:mod:`~torsionkit.toolkit.plausibility`) give a
:class:`~torsionkit.toolkit.plausibility.PlausibilityWarning` each, or errors with ``strict``.
Files beyond the limits of :mod:`~torsionkit.toolkit.plausibility` (size, nesting, components,
DOFs) are refused before any validation. Writing gives plain SI numbers; reading what was written
gives an equal model.

A model file read and found valid is kept, with its warnings, in the toolkit's cache folder
(``models/``, :func:`~torsionkit.toolkit.jit.cache_folder`), under a digest of the file's bytes,
its path, ``strict`` and the model code (the files of :mod:`torsionkit.toolkit`, pydantic's and
Python's versions): reading it again, in any process, returns the model validated then without
validating again (a few milliseconds against a tenth of a second). A model that names data files
(an engine's pressure traces) is validated each time, and a cache entry that cannot be read is
removed and the file validated.
"""

from __future__ import annotations

import contextlib
import dataclasses
import difflib
import functools
import hashlib
import os
import pickle
import re
import sys
import tomllib
import warnings
from pathlib import Path
from typing import Any

import tomli_w
from pydantic import TypeAdapter, ValidationError

from torsionkit.errors import ModelError, Problem
from torsionkit.toolkit.checks import (
    NOT_CONNECTED,
    check,
    count_dofs,
    dof_limit_problem,
    static_problems,
)
from torsionkit.toolkit.fields import FieldError
from torsionkit.toolkit.model import COMPONENT_TYPES, VehicleModel
from torsionkit.toolkit.outputs import write_bytes_atomic, write_text_atomic
from torsionkit.toolkit.plausibility import (
    MAX_COMPONENTS,
    MAX_DOFS,
    MAX_FILE_BYTES,
    MAX_NESTING,
    PlausibilityWarning,
)
from torsionkit.toolkit.registry import registered_model_path


@functools.cache
def model_adapter() -> TypeAdapter:
    """Return the pydantic adapter that validates a model (built on first use; its JSON Schema)."""
    return TypeAdapter(VehicleModel)


def model_from_dict(
    data: dict, source: str = "<dict>", base_dir: Path | None = None, strict: bool = False
) -> VehicleModel:
    """Validate a model given as a dictionary (the parsed TOML) and check its topology.

    Parameters
    ----------
    data : dict
        The model as nested dictionaries and lists; values SI numbers or unit strings.
    source : str
        Name used in error messages (a file path or bundled name).
    base_dir : pathlib.Path, optional
        Directory that relative data-file paths are resolved against.
    strict : bool
        Refuse values outside their plausible range (errors instead of warnings).

    Raises
    ------
    ModelError
        With every problem found.

    Warns
    -----
    PlausibilityWarning
        One per value outside its plausible range (unless ``strict``).
    """
    model, found = _validate(data, source, base_dir, strict)
    _warn(source, found)
    return model


def _validate(
    data: dict, source: str, base_dir: Path | None, strict: bool
) -> tuple[VehicleModel, list[Problem]]:
    """Validate and check a model; return it with its plausibility warnings."""
    data = _rename_component_list(data)
    size = _size_problems(data)
    if size:
        raise ModelError(source, size)
    try:
        model = model_adapter().validate_python(data)
    except ValidationError as exc:
        problems = _problems_from_validation(exc, data)
        problems += _problems_of_valid_part(exc, data, base_dir)
        raise ModelError(source, problems) from None
    found = check(model, base_dir=base_dir)
    raw = raw_values(data)
    if found.errors:
        raise ModelError(source, [as_written(p, raw) for p in found.errors])
    warned = [as_written(p, raw) for p in found.warnings]
    if strict and warned:
        raise ModelError(source, warned)
    return model, warned


def _problems_of_valid_part(exc: ValidationError, data: dict, base_dir: Path | None) -> list:
    """Return the problems across components (names, references) of the components that validated.

    A file whose fields have errors is checked on the rest too, so that it reports every
    problem at once. Problems that a failed component could explain (a reference to its name, an
    inertia not connected: the failed one may connect it) are left out.
    """
    if not isinstance(data, dict) or not isinstance(data.get("components"), list):
        return []
    failed: set[int] = set()
    top: set[str] = set()
    for error in exc.errors(include_url=False):
        loc = tuple(error.get("loc", ()))
        if len(loc) >= 2 and loc[0] == "components" and isinstance(loc[1], int):
            failed.add(loc[1])
        elif loc:
            top.add(str(loc[0]))
    if "components" in top:
        return []
    components = data["components"]
    original = [k for k in range(len(components)) if k not in failed]
    kept = [components[k] for k in original]
    if not kept:
        return []
    partial = {k: v for k, v in data.items() if k not in top and k != "components"}
    partial.setdefault("name", "-")
    partial["components"] = kept
    try:
        model = model_adapter().validate_python(partial)
    except ValidationError:
        return []
    words = _strings([components[k] for k in sorted(failed)])
    gearbox_failed = any(
        isinstance(components[k], dict) and components[k].get("type") == "gearbox" for k in failed
    )
    raw = raw_values(data)
    out = []
    for problem in static_problems(model, base_dir):
        if problem.message == NOT_CONNECTED:  # a failed component may be what connects it
            continue
        explained = isinstance(problem.value, str) and (
            problem.value in words or (gearbox_failed and problem.value.startswith("gear"))
        )
        if explained and problem.message.startswith("no DOF of that name"):
            continue
        message = _INDEX.sub(
            lambda m: f"component[{original[int(m.group(1)) - 1] + 1}]", problem.message
        )
        out.append(as_written(Problem(problem.field, message, problem.value), raw))
    return out


_INDEX = re.compile(r"component\[(\d+)\]")


def _strings(value: Any) -> set[str]:
    """Every string inside nested tables and arrays."""
    found: set[str] = set()
    stack = [value]
    while stack:
        item = stack.pop()
        if isinstance(item, str):
            found.add(item)
        elif isinstance(item, dict):
            stack.extend(item.values())
        elif isinstance(item, list | tuple):
            stack.extend(item)
    return found


def raw_values(data: dict) -> dict[str, str]:
    """Map the field paths of a model file's values (as messages write them) to the text written.

    Only values written as strings (``"12 deg"``) are kept: they are what a message echoes in
    place of the SI number the field holds.
    """
    out: dict[str, str] = {}
    components = data.get("components") if isinstance(data, dict) else None
    if not isinstance(components, list):
        return out
    for index, item in enumerate(components):
        stack = [((), item)]
        while stack:
            loc, value = stack.pop()
            if isinstance(value, dict):
                stack.extend(((*loc, k), v) for k, v in value.items())
            elif isinstance(value, list):
                stack.extend(((*loc, k), v) for k, v in enumerate(value))
            elif isinstance(value, str) and loc:
                out[_field_path(("components", index, *loc), data)] = value
    return out


def as_written(problem: Problem, raw: dict[str, str]) -> Problem:
    """Return ``problem`` with its value as the file wrote it, where it was a unit string."""
    text = raw.get(problem.field)
    if text is None or problem.value is None or problem.value == text:
        return problem
    return Problem(problem.field, _without_got(problem.message), text)


_GOT = re.compile(r"\s*\(got [^()]*\)$")


def _without_got(message: str) -> str:
    """Drop a trailing ``(got <value>)`` from a message: the problem shows the value itself."""
    return _GOT.sub("", message)


def _warn(source: str, problems: list[Problem]) -> None:
    for problem in problems:
        warnings.warn_explicit(
            PlausibilityWarning(source, problem), PlausibilityWarning, source, 0, "torsionkit"
        )


def resolve_model_path(path: str | os.PathLike) -> Path:
    """Return the file a model path or bundled name refers to (names: :mod:`.registry`)."""
    file = Path(str(path))
    if not file.suffix and not file.exists():
        return registered_model_path(str(path))
    return file


def read_model(path: str | os.PathLike, strict: bool = False) -> VehicleModel:
    """Read a model file, or a bundled model by name (see ``torsionkit examples``).

    Parameters
    ----------
    path : str or os.PathLike
        The model file or a bundled name.
    strict : bool
        Refuse values outside their plausible range (errors instead of warnings).

    Raises
    ------
    ModelError
        The file is missing, is not valid TOML, is beyond the limits, or its content is invalid
        (all problems listed).

    Warns
    -----
    PlausibilityWarning
        One per value outside its plausible range (unless ``strict``).
    """
    model, found = read_model_checked(path, strict=strict)
    _warn(str(resolve_model_path(path)), found)
    return model


def read_model_checked(
    path: str | os.PathLike, strict: bool = False
) -> tuple[VehicleModel, list[Problem]]:
    """Read a model like :func:`read_model`; return it with its warnings instead of warning.

    Parameters
    ----------
    path : str or os.PathLike
        The model file or a bundled name.
    strict : bool
        Refuse values outside their plausible range (errors instead of warnings).

    Returns
    -------
    tuple of VehicleModel and list of Problem
        The model and a problem per value outside its plausible range (empty with ``strict``).

    Raises
    ------
    ModelError
        As :func:`read_model`.
    """
    file = resolve_model_path(path)
    raw = _read_bytes(file, shown=str(path))
    entry = _cache_entry(raw, file, strict)
    cached = _cached(entry)
    if cached is not None:
        return cached
    data = _parse_toml(raw, file)
    model, found = _validate(data, str(file), file.parent, strict)
    _keep(entry, model, found)
    return model, found


MODEL_CACHE_VERSION = 1
"""Bumped whenever the cached models' files change meaning."""


@functools.cache
def _code_signature() -> bytes:
    """Return what a cached model depends on besides its file: the model code and its libraries."""
    toolkit = Path(__file__).resolve().parent
    described: list = [MODEL_CACHE_VERSION, sys.version, pickle.HIGHEST_PROTOCOL]
    sources = [toolkit.parent / "errors.py", *sorted(toolkit.rglob("*.py"))]
    for path in [*sources, Path(_pydantic_file())]:
        with contextlib.suppress(OSError):
            st = path.stat()
            described.append([str(path), st.st_size, st.st_mtime_ns])
    return repr(described).encode()


def _pydantic_file() -> str:
    """Return the file of the pydantic package loaded (its installation marks its version)."""
    return sys.modules["pydantic"].__file__ or ""


def _cache_entry(raw: bytes, file: Path, strict: bool) -> Path | None:
    """Return the cache file of a model file's validated form (None: no cache folder)."""
    # deferred: the cache folder's rule lives with the kernels' cache, not needed to validate
    from torsionkit.toolkit.jit import cache_folder

    digest = hashlib.sha256()
    for part in (_code_signature(), str(file.resolve()).encode(), b"strict" * strict, raw):
        digest.update(len(part).to_bytes(8, "little"))
        digest.update(part)
    try:
        return cache_folder() / "models" / f"{digest.hexdigest()[:32]}.pickle"
    except (OSError, RuntimeError):  # no home folder
        return None


def _cached(entry: Path | None) -> tuple[VehicleModel, list[Problem]] | None:
    """Return the model and warnings kept in ``entry``, or None (missing or unreadable: removed)."""
    if entry is None:
        return None
    try:
        data = entry.read_bytes()
    except OSError:
        return None
    try:
        model, found = pickle.loads(data)  # the user's own cache folder, as pint's
        if isinstance(model, VehicleModel) and all(isinstance(p, Problem) for p in found):
            return model, list(found)
    except Exception:  # a damaged or foreign entry: validate the file instead
        pass
    with contextlib.suppress(OSError):
        entry.unlink()
    return None


def _keep(entry: Path | None, model: VehicleModel, found: list[Problem]) -> None:
    """Keep a validated model in the cache (not one that names data files; errors ignored)."""
    names_files = (model.engine is not None and model.engine.excitation is not None) or any(
        getattr(c, "torque_file", None) is not None for c in model.components
    )
    if entry is None or names_files:
        return
    with contextlib.suppress(Exception):  # a model that does not pickle, a folder not writable
        data = pickle.dumps((model, found), protocol=pickle.HIGHEST_PROTOCOL)
        entry.parent.mkdir(parents=True, exist_ok=True)
        write_bytes_atomic(entry, data)
        _prune(entry.parent)


MODEL_CACHE_ENTRIES = 256
"""Most validated models kept in the cache folder; the ones written longest ago go first."""


def _prune(folder: Path) -> None:
    """Remove the entries beyond :data:`MODEL_CACHE_ENTRIES`, the least recently written first."""
    entries = list(folder.glob("*.pickle"))
    if len(entries) <= MODEL_CACHE_ENTRIES:
        return
    dated = []
    for path in entries:
        with contextlib.suppress(OSError):
            dated.append((path.stat().st_mtime_ns, path))
    for _, path in sorted(dated)[: len(dated) - MODEL_CACHE_ENTRIES]:
        with contextlib.suppress(OSError):
            path.unlink()


def read_toml(file: Path, shown: str | None = None) -> dict:
    """Read a TOML file; a missing, unreadable, malformed or oversized file is a ModelError.

    ``shown`` is the path as the user gave it (for a missing file). Files larger than
    :data:`~torsionkit.toolkit.plausibility.MAX_FILE_BYTES` or nested deeper than
    :data:`~torsionkit.toolkit.plausibility.MAX_NESTING` are refused.
    """
    return _parse_toml(_read_bytes(file, shown), file)


def _read_bytes(file: Path, shown: str | None = None) -> bytes:
    """Read a file's bytes; missing, unreadable or larger than the most read is a ModelError."""
    try:
        with file.open("rb") as stream:
            raw = stream.read(MAX_FILE_BYTES + 1)
    except FileNotFoundError:
        raise ModelError(shown or str(file), [Problem("", "no such file")]) from None
    except OSError as exc:
        raise ModelError(
            shown or str(file), [Problem("", f"cannot read the file: {exc.strerror}")]
        ) from None
    if len(raw) > MAX_FILE_BYTES:
        raise ModelError(
            str(file),
            [
                Problem(
                    "",
                    f"the file is larger than {MAX_FILE_BYTES // 2**20} MiB, the most torsionkit "
                    "reads (docs/model-format.md, limits)",
                )
            ],
        )
    return raw


def _parse_toml(raw: bytes, file: Path) -> dict:
    """Parse a TOML file's bytes; malformed or too deeply nested is a ModelError."""
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise ModelError(
            str(file), [Problem("", f"not a UTF-8 text file (byte {exc.start})")]
        ) from None
    except tomllib.TOMLDecodeError as exc:
        raise ModelError(str(file), [Problem("", f"TOML syntax error: {exc}")]) from None
    except RecursionError:
        raise ModelError(str(file), [_nesting_problem()]) from None
    except ValueError as exc:  # integers of more digits than Python converts
        raise ModelError(str(file), [Problem("", f"TOML value error: {exc}")]) from None
    if _depth(data) > MAX_NESTING:
        raise ModelError(str(file), [_nesting_problem()])
    return data


def _nesting_problem() -> Problem:
    return Problem(
        "",
        f"tables and arrays are nested deeper than {MAX_NESTING} levels, the most torsionkit "
        "reads (a model needs 5; docs/model-format.md, limits)",
    )


def _depth(value: Any) -> int:
    """Nesting depth of tables and arrays (a flat table: 1), without recursion."""
    deepest = 0
    stack = [(value, 1)]
    while stack:
        item, level = stack.pop()
        if isinstance(item, dict):
            children = item.values()
        elif isinstance(item, list):
            children = item
        else:
            continue
        deepest = max(deepest, level)
        if deepest > MAX_NESTING:
            return deepest
        stack.extend((child, level + 1) for child in children)
    return deepest


def _size_problems(data: Any) -> list[Problem]:
    """Check the limits on components and DOFs on the raw data, before any validation."""
    if not isinstance(data, dict) or not isinstance(data.get("components"), list):
        return []
    components = data["components"]
    if len(components) > MAX_COMPONENTS:
        return [
            Problem(
                "component",
                f"{len(components)} components: at most {MAX_COMPONENTS} are read "
                "(docs/model-format.md, limits)",
            )
        ]
    dofs = count_dofs(components)
    if dofs > MAX_DOFS:
        return [dof_limit_problem(dofs)]
    return []


def model_to_dict(model: VehicleModel) -> dict:
    """Return the model as TOML-ready nested dictionaries of SI numbers (None fields omitted)."""
    data = _drop_none(dataclasses.asdict(model))
    data["component"] = data.pop("components")
    return data


def write_model(model: VehicleModel, path: str | os.PathLike) -> Path:
    """Write the model as a TOML file of SI numbers, atomically (temporary file, then rename)."""
    text = (
        "# torsionkit model file, all values in SI units "
        "(see docs/model-format.md)\n" + tomli_w.dumps(model_to_dict(model))
    )
    return write_text_atomic(Path(path), text)


def _drop_none(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _drop_none(v) for k, v in value.items() if v is not None}
    if isinstance(value, list | tuple):
        return [_drop_none(v) for v in value]
    return value


def _rename_component_list(data: dict) -> dict:
    """Map the file's ``[[component]]``, ``stage`` and ``gear`` arrays to field names."""
    if not isinstance(data, dict):
        return data
    data = dict(data)
    if "component" in data and "components" not in data:
        data["components"] = data.pop("component")
    components = data.get("components")
    if isinstance(components, list):
        renamed = []
        for item in components:
            if isinstance(item, dict):
                item = dict(item)
                for singular, plural in (("stage", "stages"), ("gear", "gears")):
                    if singular in item and plural not in item and item.get("type") != "engine":
                        item[plural] = item.pop(singular)
            renamed.append(item)
        data["components"] = renamed
    return data


_UNKNOWN = {"extra_forbidden", "unexpected_keyword_argument"}


def _problems_from_validation(exc: ValidationError, data: dict) -> list[Problem]:
    errors = []
    raw = exc.errors(include_url=False)
    for error in _without_branch_noise(raw):
        loc = _strip_union_tags(tuple(error.get("loc", ())))
        cause = (error.get("ctx") or {}).get("error")
        if isinstance(cause, FieldError):  # a check across fields that names its field
            error = {**error, "input": _dig(error.get("input"), cause.field), "named": True}
            loc = (*loc, *cause.field)
        errors.append((loc, error))
    # A misspelled field shows as an unknown field plus a missing one: report it once, with a hint.
    unknown = {loc[:-1]: loc[-1] for loc, e in errors if e.get("type") in _UNKNOWN and loc}
    missing = {loc[:-1]: loc[-1] for loc, e in errors if e.get("type") == "missing" and loc}
    component_failed = any(loc[:1] == ("components",) and len(loc) > 1 for loc, _ in errors)
    problems: list[Problem] = []
    seen: set[tuple] = set()
    for loc, error in errors:
        kind = error.get("type")
        key = (loc, kind)
        if key in seen:
            continue
        seen.add(key)
        if kind == "too_short" and loc == ("components",) and component_failed:
            continue
        if kind == "missing" and loc[:-1] in unknown and _similar(loc[-1], unknown[loc[:-1]]):
            continue
        message = _message(error)
        if kind in _UNKNOWN and loc[:-1] in missing and _similar(loc[-1], missing[loc[:-1]]):
            message = f"unknown field; did you mean '{missing[loc[:-1]]}'?"
        value = _value(error)
        if error.get("named") and value is not None:  # the value as written, not in SI
            message = _without_got(message)
        problems.append(Problem(_field_path(loc, data), message, value))
    return problems


def _without_branch_noise(errors: list[dict]) -> list[dict]:
    """Drop the complaint of the branch a value was not written for, in a value-or-list field.

    A field that takes one value or one per table entry (``A | tuple[A, ...]``) fails in both
    branches: a single value written is also "not a valid tuple", a list written also "not a
    number". The branch the value's form does not match is left out when the other branch
    reported on the same field.
    """

    def branch(error: dict) -> tuple[tuple, bool] | None:
        loc = tuple(error.get("loc", ()))
        if not loc or not isinstance(loc[-1], str) or "[" not in loc[-1]:
            return None
        return loc[:-1], loc[-1].startswith("tuple[")

    def noise(error: dict) -> bool:
        tag = branch(error)
        if tag is None:
            return False
        field, sequence_branch = tag
        written_sequence = isinstance(error.get("input"), list | tuple)
        if sequence_branch == written_sequence:
            return False
        return any(
            other is not error
            and tuple(other.get("loc", ()))[: len(field)] == field
            and branch(other) != tag
            for other in errors
        )

    return [error for error in errors if not noise(error)]


def _dig(value: Any, path: tuple) -> Any:
    """Return the raw value at ``path`` (keys and list indices) inside ``value``, or None."""
    for part in path:
        if isinstance(part, int) and isinstance(value, list) and 0 <= part < len(value):
            value = value[part]
        elif isinstance(part, str) and isinstance(value, dict):
            value = value.get(part, value.get(_SINGULAR.get(part, part)))
        else:
            return None
    return value


_SINGULAR = {"stages": "stage", "gears": "gear"}


def _similar(a: object, b: object) -> bool:
    return bool(difflib.get_close_matches(str(a), [str(b)], n=1, cutoff=0.7))


def _strip_union_tags(loc: tuple) -> tuple:
    """Drop the union-member tags pydantic inserts.

    These are ``'isolator'`` after the component index, and a validator's or a tuple branch's type.
    """
    out: list = []
    for i, part in enumerate(loc):
        if (
            i >= 2
            and loc[0] == "components"
            and isinstance(loc[i - 1], int)
            and i == 2
            and part in COMPONENT_TYPES
        ):
            continue
        if isinstance(part, str) and part.startswith(("function-", "tuple[")):
            continue
        out.append(part)
    return tuple(out)


def _field_path(loc: tuple, data: dict) -> str:
    if not loc:
        return ""
    parts: list[str] = []
    names = {"stages": "stage", "gears": "gear"}
    if loc[0] == "components" and len(loc) >= 2 and isinstance(loc[1], int):
        index = loc[1]
        items = data.get("components") or []
        item = items[index] if index < len(items) else {}
        label = f"component[{index + 1}]"
        if isinstance(item, dict) and isinstance(item.get("name"), str):
            label = f"component '{item['name']}'"
        parts.append(label)
        rest = loc[2:]
    else:
        rest = loc
    for part in rest:
        if isinstance(part, int):
            parts[-1] = f"{parts[-1]}[{part + 1}]"
        else:
            parts.append(names.get(part, "component" if part == "components" else str(part)))
    return " > ".join(parts)


def _message(error: dict) -> str:
    kind = error.get("type", "")
    ctx = error.get("ctx") or {}
    if kind == "missing":
        return "required field is missing"
    if kind in _UNKNOWN:
        return "unknown field (check the spelling; see docs/model-format.md)"
    if kind == "union_tag_invalid":
        return f"unknown component type; known types: {', '.join(COMPONENT_TYPES)}"
    if kind == "union_tag_not_found":
        return f"component has no 'type'; known types: {', '.join(COMPONENT_TYPES)}"
    message = error.get("msg", "invalid value")
    for prefix in ("Value error, ", "Assertion failed, "):
        if message.startswith(prefix):
            message = message[len(prefix) :]
    if ctx.get("error") and kind == "value_error":
        message = str(ctx["error"])
    return message


def _value(error: dict) -> object:
    if error.get("type") in {"missing"}:
        return None
    value = error.get("input")
    if isinstance(value, dict | list | tuple):
        if error.get("type") == "union_tag_invalid" and isinstance(value, dict):
            return value.get("type")
        return None
    return shorten(value)


def shorten(value: object) -> object:
    """Return a value as shown in a problem: huge integers and long strings abbreviated."""
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) >= 10**15:
        digits = str(abs(value))
        sign = "-" if value < 0 else ""
        return f"{sign}{digits[:6]}… (an integer of {len(digits)} digits)"
    if isinstance(value, str) and len(value) > 80:
        return f"{value[:60]}… ({len(value)} characters)"
    return value
