"""Study files: design variants, operating range, analyses, validation data and targets (TOML).

A study says what to analyse and what counts as good (docs/reports.md, study files)::

    name = "compact-fwd isolator review"
    speed_range = ["800 rpm", "4500 rpm"]
    operating_points = ["idle-neutral", "drive-3", "coast-3"]
    campbell_gears = [3, "neutral"]

    [[variant]]
    name = "original"
    model = "compact-fwd"

    [[maneuver]]
    name = "coast-idle-3"

    [[harmonic_balance]]
    op = "coast-3"
    harmonics = 32

    [[validation]]
    variant = "original"
    test = "compact-fwd-runup-3"

    [[target]]
    name = "idle rattle of the 2nd-gear mesh"
    metric = "rattle_index"
    maneuver = "coast-idle-3"
    element = "gear2.mesh"
    maximum = 0.05          # [W]

Models, maneuver files and test files are looked up relative to the study file, by file name or
by name (``tipin-3`` for ``tipin-3.toml``, which comes before a bundled one), else by bundled
name; a maneuver is named without ``.toml`` in titles and results. Every problem is reported
with the file, the field path (list entries counted from 1) and the value, before anything is
computed: besides the fields themselves, the models of the variants, the maneuvers, operating
points and Campbell gears against every variant's gearbox, test files, outputs and elements.
Numbers must be finite; names that become parts of file names (variants, maneuvers, operating
points) must be safe there.
"""

from __future__ import annotations

import fnmatch
import math
import re
from pathlib import Path
from typing import Annotated, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    PlainValidator,
    ValidationError,
    field_validator,
    model_validator,
)

from torsionkit.datasets.bundled_studies import bundled_study_path
from torsionkit.datasets.bundled_tests import resolve_test_data
from torsionkit.errors import ConfigurationError, ModelError, Problem, UnitError
from torsionkit.nonlinear.timedomain.maneuvers import gear_problems, gear_value
from torsionkit.nonlinear.timedomain.maneuvers import maneuver as get_maneuver
from torsionkit.studies.overrides import apply_overrides
from torsionkit.toolkit import units
from torsionkit.toolkit.assembly import assemble
from torsionkit.toolkit.fields import FieldError
from torsionkit.toolkit.modelfile import read_model, read_toml, shorten
from torsionkit.toolkit.operating_points import operating_point
from torsionkit.toolkit.wording import with_article

RPM = math.pi / 30
_SAFE_NAME = re.compile(r"^[A-Za-z0-9_.+-]+$")
MAX_GRID_CASES = 1_000_000
"""Most cases of a grid sweep (the product of the parameters' levels)."""
_VALUE = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(.*?)\s*$")

#: Target metrics, their quantity kind and what they measure.
TARGET_METRICS: dict[str, tuple[str, str]] = {
    "order_amplitude": (
        "",
        "largest 0-peak amplitude of an order over the speed range (linear or harmonic balance)",
    ),
    "rattle_index": ("power", "mean impact kinetic-energy rate of a backlash in a maneuver [W]"),
    "impacts_per_second": ("frequency", "impacts per second of a backlash in a maneuver [1/s]"),
}


def _safe_name(value: str, what: str) -> str:
    """Refuse a name that cannot be part of a file name (it names figure and data files)."""
    if not _SAFE_NAME.match(value) or set(value) == {"."}:
        raise ValueError(
            f"{what} becomes part of file names (figures, data): use letters, digits and "
            "'-', '_', '.', '+' only"
        )
    return value


def _no_folders(value: str, what: str) -> str:
    """Refuse a name with a path separator (it names figure and data files)."""
    if "/" in value or "\\" in value or "\0" in value:
        raise ValueError(
            f"{what} becomes part of figure and data file names and must not hold '/' or '\\'"
            + (": put the maneuver file next to the study" if what.startswith("a maneuver") else "")
        )
    return value


def _speed_at(values, k: int, name: str) -> float:
    """Return the positive angular speed ``values[k]`` in SI, naming the entry if bad. [rad/s]"""
    try:
        return _positive_speed(values[k], name)
    except ValueError as exc:
        raise FieldError((k,), str(exc)) from None


def _positive_speed(value, name: str) -> float:
    """Return an angular speed of a study file in SI; it must be positive. [rad/s]"""
    speed = units.to_si(value, "angular speed")
    if not speed > 0:
        raise ValueError(f"{name} must be positive")
    return speed


class _Strict(BaseModel):
    # defaults pass the validators too (unit strings such as "2000 rpm" become SI numbers)
    model_config = ConfigDict(
        extra="forbid", frozen=True, validate_default=True, allow_inf_nan=False
    )


class Variant(_Strict):
    """A design variant: a model (file or bundled name), optionally with parameter overrides.

    ``overrides`` maps paths such as ``isolator.stage[2].engage_coast`` to SI numbers or unit
    strings (see :mod:`torsionkit.studies.overrides`).
    """

    name: str = Field(min_length=1)
    model: str = Field(min_length=1)
    description: str = ""
    overrides: dict[str, float | str] = Field(default_factory=dict)

    @field_validator("name")
    @classmethod
    def _name(cls, value):
        return _safe_name(value, "a variant name")


def load_variant(model_ref: str, overrides: dict | None = None, name: str = ""):
    """Read a variant's model: the file or bundled name with its overrides applied."""
    if not overrides:
        return read_model(model_ref)
    return apply_overrides(model_ref, dict(overrides), source=f"variant {name or model_ref!r}")


class ManeuverSpec(_Strict):
    """A maneuver to simulate for every variant (bundled name or file).

    ``duration`` shortens it. ``start_speeds`` makes it an ensemble, one run per initial engine
    speed: rattle is close to chaotic, so designs are compared on ensemble means.
    """

    name: str = Field(min_length=1)
    duration: float | str | None = None
    start_speeds: tuple[float | str, ...] = ()

    @field_validator("name")
    @classmethod
    def _name(cls, value):
        return maneuver_name(_no_folders(value, "a maneuver name"))

    @field_validator("start_speeds")
    @classmethod
    def _starts(cls, value):
        return tuple(_speed_at(value, k, "start speeds") for k in range(len(value)))

    @field_validator("duration")
    @classmethod
    def _duration(cls, value):
        if value is None:
            return None
        seconds = units.to_si(value, "time")
        if not seconds > 0:
            raise ValueError(f"duration must be positive (got {value!r})")
        return seconds


class HarmonicBalanceSpec(_Strict):
    """A harmonic-balance sweep at an operating point for every variant.

    ``free_gear_rattle``: also the free gears' rattle at every point, by shooting on the
    sweep's shaft motion (:func:`torsionkit.nonlinear.harmonic.free_gears.free_gear_rattle`) with
    that coupling; ``rattle_periods`` base periods averaged at most where it is irregular (the
    average stops once its standard error is ``rattle_precision`` of it [-]; 0: all).
    """

    op: str = Field(min_length=1)
    harmonics: int = Field(default=32, ge=1, le=256)
    points: int = Field(default=120, ge=5, le=5000)
    stability: bool = True
    free_gear_rattle: Literal["off", "one-way", "two-way"] = "off"
    rattle_periods: int = Field(default=60, ge=5, le=2000)
    rattle_precision: float = Field(default=0.03, ge=0.0, lt=1.0)

    @field_validator("op")
    @classmethod
    def _op(cls, value):
        return _no_folders(value, "an operating point")


class FlaggedHarmonicBalance(_Strict):
    """Harmonic balance around every flagged crossing, excited by all engine orders.

    Each flagged speed gets a window of ± ``window`` of its speed (overlapping windows of one
    operating point are merged), swept with ``points`` continuation points.
    """

    enabled: bool = True
    window: float = Field(default=0.15, gt=0.0, lt=1.0)
    harmonics: int = Field(default=24, ge=1, le=256)
    points: int = Field(default=16, ge=5, le=1000)
    stability: bool = True


class ValidationSpec(_Strict):
    """Test data to validate a variant against, with the tolerances the user states."""

    variant: str
    test: str
    orders: tuple[Annotated[float, Field(gt=0.0)], ...] | None = None
    tolerances: dict[str, str | float] = Field(default_factory=dict)


class Target(_Strict):
    """A design target: a metric, where it is taken, and its limit (SI or a unit string)."""

    name: str = Field(min_length=1)
    metric: Literal["order_amplitude", "rattle_index", "impacts_per_second"]
    maximum: float | str
    # order_amplitude
    output: str | None = None
    order: float | None = Field(default=None, gt=0.0)
    op: str | None = None
    analysis: Literal["linear", "harmonic_balance"] = "linear"
    # rattle metrics
    maneuver: str | None = None
    element: str | None = None
    phase: str | None = None

    @field_validator("maneuver")
    @classmethod
    def _maneuver(cls, value):
        return None if value is None else maneuver_name(value)

    @model_validator(mode="after")
    def _fields(self):
        if self.metric == "order_amplitude":
            missing = [k for k in ("output", "order", "op") if getattr(self, k) is None]
            if missing:
                raise FieldError(
                    missing[0], f"an order_amplitude target needs {', '.join(missing)}"
                )
        else:
            missing = [k for k in ("maneuver", "element") if getattr(self, k) is None]
            if missing:
                raise FieldError(
                    missing[0], f"{with_article(self.metric)} target needs {', '.join(missing)}"
                )
        return self

    def limit(self) -> float:
        """Return the maximum in SI (the output's unit for order amplitudes). [W], [1/s] or SI"""
        kind = TARGET_METRICS[self.metric][0]
        if kind == "":
            quantity = self.output.rsplit(".", 1)[-1] if self.output else ""
            kind = {"speed": "angular speed", "torque": "torque", "angle": "angle"}.get(
                quantity, "angle"
            )
        return units.to_si(self.maximum, kind)


class SweepParameter(_Strict):
    """A swept parameter: an override path between ``low`` and ``high`` (one unit)."""

    path: str = Field(min_length=3)
    low: float | str
    high: float | str
    levels: int = Field(default=3, ge=2, le=1000)


class SweepPoint(_Strict):
    """An evaluation point of every sweep case: operating point, engine speed, order, output."""

    op: str
    speed: float | str
    order: float = Field(default=2.0, gt=0.0)
    output: str = "input_shaft"

    @field_validator("speed")
    @classmethod
    def _speed(cls, value):
        return _positive_speed(value, "speed")


class Sweep(_Strict):
    """A sweep or design of experiments over the parameters of one variant."""

    base: str
    method: Literal["grid", "lhs", "monte-carlo"] = "lhs"
    samples: int = Field(default=50, ge=1, le=1_000_000)
    seed: int = Field(default=0, ge=0)
    harmonics: int = Field(default=16, ge=1, le=128)
    parameter: tuple[SweepParameter, ...] = Field(min_length=1)
    point: tuple[SweepPoint, ...] = Field(min_length=1)

    @model_validator(mode="after")
    def _grid(self):
        if self.method == "grid":
            cases = math.prod(p.levels for p in self.parameter)
            if cases > MAX_GRID_CASES:
                raise FieldError(
                    "parameter",
                    f"the grid has {cases} cases (the product of the levels): at most "
                    f"{MAX_GRID_CASES}",
                )
        return self


class Study(_Strict):
    """A study file's content (see the module docstring)."""

    name: str = Field(min_length=1)
    description: str = ""
    speed_range: tuple[float | str, float | str] = ("800 rpm", "4500 rpm")
    speed_points: int = Field(default=120, ge=5, le=5000)
    operating_points: tuple[str, ...] = ("idle-neutral", "drive-3", "coast-3")
    campbell_gears: tuple[Annotated[int | Literal["neutral"], PlainValidator(gear_value)], ...] = (
        3,
        "neutral",
    )
    engine_speed: float | str = "2000 rpm"
    engine_load: float = Field(default=0.5, ge=0.0, le=1.0)
    mounts: Literal["fixed", "flexible"] | None = None
    flag_amplification: float = Field(default=3.0, gt=0.0)
    verify_flagged: bool = True
    variant: tuple[Variant, ...] = Field(min_length=1)
    maneuver: tuple[ManeuverSpec, ...] = ()
    harmonic_balance: tuple[HarmonicBalanceSpec, ...] = ()
    flagged_harmonic_balance: FlaggedHarmonicBalance = FlaggedHarmonicBalance()
    validation: tuple[ValidationSpec, ...] = ()
    target: tuple[Target, ...] = ()
    sweep: Sweep | None = None

    @field_validator("speed_range")
    @classmethod
    def _range(cls, value):
        lo, hi = (_speed_at(value, k, "speed_range") for k in range(2))
        if not lo < hi:
            raise FieldError(
                (1,), f"speed_range must be increasing: the end is not above {value[0]!r}"
            )
        return (lo, hi)

    @field_validator("engine_speed")
    @classmethod
    def _speed(cls, value):
        return _positive_speed(value, "engine_speed")

    @field_validator("operating_points")
    @classmethod
    def _points(cls, value):
        for name in value:
            _no_folders(name, f"an operating point ({name!r})")
        return value

    @model_validator(mode="after")
    def _names(self):
        names = [v.name for v in self.variant]
        for k, name in enumerate(names):
            if name in names[:k]:
                raise FieldError(
                    ("variant", k, "name"), f"variant names must be unique (repeated: {name!r})"
                )
        for k, v in enumerate(self.validation):
            if v.variant not in names:
                raise FieldError(
                    ("validation", k, "variant"),
                    f"validation names variant {v.variant!r}; variants: {names}",
                )
        if self.sweep is not None and self.sweep.base not in names:
            raise FieldError(
                ("sweep", "base"),
                f"sweep base {self.sweep.base!r} is not a variant; variants: {names}",
            )
        if not self.operating_points:
            raise FieldError(
                "operating_points", "the operating grid is empty: give at least one operating point"
            )
        return self

    def variant_named(self, name: str) -> Variant:
        """Return the variant called ``name``."""
        return next(v for v in self.variant if v.name == name)


def target_elements(pattern: str, names: list[str]) -> list[str]:
    """Element names a target's ``element`` names: one name, or a pattern like ``gear*.mesh``."""
    return [n for n in names if fnmatch.fnmatchcase(n, pattern)]


def fast_settings(study: Study) -> Study:
    """Return the study with fast settings (tests, previews): short runs, few points.

    Maneuvers are cut to 0.6 s and their ensembles to one run; harmonic-balance sweeps (listed
    and flagged) to 8 harmonics and 8 points; linear sweeps to 15 speeds. Everything else is
    kept.
    """
    maneuvers = tuple(
        m.model_copy(
            update={
                "duration": min(m.duration or 0.6, 0.6),
                "start_speeds": m.start_speeds[:1],
            }
        )
        for m in study.maneuver
    )
    hb = tuple(
        h.model_copy(
            update={
                "harmonics": min(h.harmonics, 8),
                "points": min(h.points, 8),
                "rattle_periods": min(h.rattle_periods, 10),
            }
        )
        for h in study.harmonic_balance
    )
    flagged = study.flagged_harmonic_balance
    flagged = flagged.model_copy(
        update={"harmonics": min(flagged.harmonics, 8), "points": min(flagged.points, 8)}
    )
    return study.model_copy(
        update={
            "maneuver": maneuvers,
            "harmonic_balance": hb,
            "flagged_harmonic_balance": flagged,
            "speed_points": min(study.speed_points, 15),
        }
    )


def read_study(path: str | Path) -> tuple[Study, Path]:
    """Read and check a study file (or a bundled study by name); return it and its folder.

    Raises
    ------
    ModelError
        Every problem: TOML syntax, unknown or missing fields, bad values, unknown models,
        maneuvers, operating points, test files, outputs or elements, each with its field path.
    """
    file = bundled_study_path(str(path)) or Path(path)
    shown = str(path)
    data = read_toml(file, shown)
    try:
        study = Study.model_validate(data)
    except ValidationError as exc:
        problems = _problems(exc) + _references_of_valid_entries(data, file.parent)
        raise ModelError(shown, problems) from None
    problems = check_references(study, file.parent)
    if problems:
        raise ModelError(shown, problems)
    return study, file.parent


def _references_of_valid_entries(data, folder: Path) -> list[Problem]:
    """Check the models and maneuvers of the entries that validate, in a study that does not.

    A study with field errors elsewhere still reports its unreadable models and unknown
    maneuvers, so that one run lists every problem.
    """
    if not isinstance(data, dict):
        return []
    problems: list[Problem] = []
    variants = data.get("variant")
    for k, entry in enumerate(variants if isinstance(variants, list) else [], start=1):
        try:
            v = Variant.model_validate(entry)
        except ValidationError:
            continue  # reported with the fields
        problems += _model_problems(k, v, folder)[1]
    maneuvers = data.get("maneuver")
    for k, entry in enumerate(maneuvers if isinstance(maneuvers, list) else [], start=1):
        try:
            m = ManeuverSpec.model_validate(entry)
        except ValidationError:
            continue
        problems += [
            Problem(f"maneuver[{k}] > name", p.message, p.value)
            for p in _maneuver_problems(m.name, folder)
        ]
    return problems


def _model_problems(k: int, v: Variant, folder: Path) -> tuple[object, list[Problem]]:
    """Read variant ``k``'s model (1-based); return it (None if unreadable) and its problems."""
    try:
        return load_variant(resolve(v.model, folder), v.overrides, v.name), []
    except ModelError as exc:
        where = f"variant[{k}] > " + ("overrides" if v.overrides else "model")
        return None, [
            Problem(where, f"cannot be read: {p.format()}", v.model) for p in exc.problems
        ]


def _maneuver_problems(name: str, folder: Path) -> list[Problem]:
    """Return the problem of a maneuver that is neither a file next to the study nor bundled."""
    try:
        get_maneuver(resolve(name, folder))
    except ConfigurationError as exc:  # neither a file next to the study nor bundled
        message = (
            f"no file {name}{FILE_SUFFIX} next to the study (in {folder.resolve()}), and {exc}"
        )
        return [Problem("maneuver", message, name)]
    except Exception as exc:
        return [Problem("maneuver", str(exc).splitlines()[0], name)]
    return []


def _problems(exc: ValidationError) -> list[Problem]:
    out = []
    errors = exc.errors()
    for err in errors:
        loc = tuple(err["loc"])
        if err["type"] == "too_short" and any(
            len(e["loc"]) > len(loc) and tuple(e["loc"][: len(loc)]) == loc for e in errors
        ):
            continue  # a list whose items failed is not also too short
        value = err.get("input") if err["type"] != "missing" else None
        cause = (err.get("ctx") or {}).get("error")
        if isinstance(cause, FieldError):  # a check across fields that names its field
            loc = (*loc, *cause.field)
            value = _dig(value, cause.field)
        message = err["msg"].removeprefix("Value error, ")
        if err["type"] == "extra_forbidden":
            message = "unknown field"
        if isinstance(value, dict | list | tuple):
            value = None
        out.append(Problem(_path(loc), message, shorten(value)))
    return out


def _path(loc: tuple) -> str:
    """Return a field path as the study's messages write it: ``variant[1] > name`` (1-based)."""
    parts: list[str] = []
    for part in loc:
        if isinstance(part, int) and parts:
            parts[-1] = f"{parts[-1]}[{part + 1}]"
        else:
            parts.append(str(part))
    return " > ".join(parts) or "study"


def _dig(value, path: tuple):
    """Return the raw value at ``path`` (keys and list indices) inside ``value``, or None."""
    for part in path:
        if isinstance(part, int) and isinstance(value, list | tuple) and 0 <= part < len(value):
            value = value[part]
        elif isinstance(part, str) and isinstance(value, dict):
            value = value.get(part)
        else:
            return None
    return value


def resolve(reference: str, folder: Path) -> str:
    """Return the file a study's reference names, else the reference as is (a bundled name).

    A file next to the study is found by its file name (``tipin-3.toml``) or, like a bundled
    one, by its name (``tipin-3``: the file ``tipin-3.toml``); a file there comes first.
    """
    if (folder / reference).exists():
        return str(folder / reference)
    if (folder / f"{reference}{FILE_SUFFIX}").is_file():
        return str(folder / f"{reference}{FILE_SUFFIX}")
    return reference


FILE_SUFFIX = ".toml"
"""The suffix of model and maneuver files, which a reference by name leaves out."""


def maneuver_name(reference: str) -> str:
    """Return the name a maneuver reference stands for: the file name without ``.toml``."""
    return reference.removesuffix(FILE_SUFFIX) or reference


def check_references(study: Study, folder: Path) -> list[Problem]:
    """Check that models, maneuvers, operating points, tests, outputs and elements exist."""
    problems: list[Problem] = []
    models = {}
    for k, v in enumerate(study.variant, start=1):
        model, found = _model_problems(k, v, folder)
        if model is not None:
            models[v.name] = model
        problems += found
    points = set(study.operating_points) | {h.op for h in study.harmonic_balance}
    points |= {t.op for t in study.target if t.op}
    for name in sorted(points):
        try:
            operating_point(name)
        except Exception as exc:  # the operating-point parser raises several error kinds
            problems.append(Problem("operating point", str(exc), name))
    maneuvers = {m.name for m in study.maneuver} | {t.maneuver for t in study.target if t.maneuver}
    for name in sorted(maneuvers):
        problems += _maneuver_problems(name, folder)
    for k, spec in enumerate(study.validation, start=1):
        if not Path(resolve_test_data(resolve(spec.test, folder))).exists():
            problems.append(Problem(f"validation[{k}] > test", "no such test file", spec.test))
        for key in spec.tolerances:
            # deferred: the validation module loads scipy's signal tools; only tolerances need it
            from torsionkit.datasets.validation import Tolerances

            if key not in Tolerances.__dataclass_fields__:
                problems.append(Problem(f"validation[{k}] > tolerances", "unknown tolerance", key))
    for name, model in models.items():
        problems += _gear_problems(study, folder, name, model)
    if study.sweep is not None:
        problems += _check_sweep(study, folder)
    for k, t in enumerate(study.target, start=1):
        try:
            t.limit()
        except UnitError as exc:
            problems.append(Problem(f"target[{k}] > maximum", str(exc), t.maximum))
        for name, model in models.items():
            if t.metric == "order_amplitude":
                try:
                    # deferred: torsionkit.linear loads python-control and matplotlib
                    from torsionkit.linear import linearize

                    linearize(model, t.op).output_row(t.output)
                except Exception as exc:
                    problems.append(
                        Problem(f"target[{k}] > output", f"variant {name!r}: {exc}", t.output)
                    )
            else:
                try:
                    man = get_maneuver(resolve(t.maneuver, folder))
                    dt = assemble(model, man.gear, study.mounts)
                    matched = target_elements(t.element, [e.name for e in dt.elements])
                    if not matched:
                        dt.element(t.element)  # raises, listing the elements
                    for name_e in matched:
                        element = dt.element(name_e)
                        if element.kind not in ("contact", "mesh"):
                            problems.append(
                                Problem(
                                    f"target[{k}] > element",
                                    f"{name_e} is {with_article(element.kind)}, not a backlash "
                                    "or gear mesh",
                                    t.element,
                                )
                            )
                    labels = [label for label, _ in man.phases]
                    if t.phase is not None and t.phase not in labels:
                        problems.append(
                            Problem(
                                f"target[{k}] > phase",
                                f"not a phase of {man.name} (phases: {labels})",
                                t.phase,
                            )
                        )
                except Exception as exc:
                    problems.append(
                        Problem(f"target[{k}] > element", f"variant {name!r}: {exc}", t.element)
                    )
    return problems


def _gear_problems(study: Study, folder: Path, variant: str, model) -> list[Problem]:
    """Check the gears the study selects (Campbell gears, operating points, maneuvers)."""
    box = model.gearbox
    numbers = [g.number for g in box.gears] if box is not None else []
    known = ", ".join(str(n) for n in numbers)
    where = f"gears of {box.name!r}: {known} or 'neutral'" if box else "the model has no gearbox"

    def lacks(gear) -> bool:
        return _gear_number(gear) not in (None, "neutral", *numbers)

    def problem(field: str, gear) -> Problem:
        gear = _gear_number(gear)
        return Problem(
            field, f"variant {variant!r}: gear {gear!r} does not exist ({where})", shorten(gear)
        )

    problems = [
        problem(f"campbell_gears[{k}]", g)
        for k, g in enumerate(study.campbell_gears, start=1)
        if lacks(g)
    ]
    points = [(f"operating_points[{k}]", n) for k, n in enumerate(study.operating_points, start=1)]
    points += [
        (f"harmonic_balance[{k}] > op", h.op) for k, h in enumerate(study.harmonic_balance, start=1)
    ]
    points += [(f"target[{k}] > op", t.op) for k, t in enumerate(study.target, start=1) if t.op]
    if study.sweep is not None:
        points += [
            (f"sweep > point[{k}] > op", p.op) for k, p in enumerate(study.sweep.point, start=1)
        ]
    for field, name in points:
        try:
            gear = operating_point(name).gear
        except Exception:  # an unknown operating point is reported on its own
            continue
        if lacks(gear):
            problems.append(problem(f"{field} ({name})", gear))
    maneuvers = [(f"maneuver[{k}] > name", m.name) for k, m in enumerate(study.maneuver, start=1)]
    maneuvers += [
        (f"target[{k}] > maneuver", t.maneuver) for k, t in enumerate(study.target, start=1)
    ]
    for field, name in maneuvers:
        if name is None:
            continue
        try:
            man = get_maneuver(resolve(name, folder))
        except Exception:  # an unreadable maneuver is reported on its own
            continue
        for p in gear_problems(man, model):
            shown = f"{man.source}: {p.field}" if man.source else p.field
            problems.append(
                Problem(f"{field} ({shown})", f"variant {variant!r}: {p.message}", p.value)
            )
    return problems


def _gear_number(gear):
    """Return a gear of an operating point as a number where it is one (``"7"`` → 7)."""
    return int(gear) if isinstance(gear, str) and gear.strip().isdigit() else gear


def number_unit(value) -> tuple[float, str]:
    """Split a sweep bound such as ``"-2.5 deg"`` into its number and its unit text.

    Raises
    ------
    ValueError
        The value is not a number followed by an optional unit.
    """
    if isinstance(value, int | float):
        return float(value), ""
    match = _VALUE.match(str(value))
    if match is None:
        raise ValueError(f"cannot read {value!r} as '<number> <unit>'")
    return float(match.group(1)), match.group(2)


def _check_sweep(study: Study, folder: Path) -> list[Problem]:
    """Check the sweep: parameters apply to the base model, points and outputs exist."""
    problems = []
    sweep = study.sweep
    base = study.variant_named(sweep.base)
    for k, p in enumerate(sweep.parameter, start=1):
        try:
            lo, unit_lo = number_unit(p.low)
            hi, unit_hi = number_unit(p.high)
        except ValueError as exc:
            problems.append(Problem(f"sweep > parameter[{k}]", str(exc), p.low))
            continue
        if unit_lo != unit_hi:
            problems.append(
                Problem(f"sweep > parameter[{k}]", "low and high need the same unit", p.high)
            )
            continue
        for value in {lo, hi}:
            overrides = dict(base.overrides) | {p.path: f"{value!r} {unit_lo}".strip()}
            try:
                load_variant(resolve(base.model, folder), overrides, base.name)
            except ModelError as exc:
                for q in exc.problems:
                    problems.append(
                        Problem(f"sweep > parameter[{k}] > {p.path}", q.format(), value)
                    )
                break
    model = None
    try:
        model = load_variant(resolve(base.model, folder), base.overrides, base.name)
    except ModelError:
        return problems
    for k, pt in enumerate(sweep.point, start=1):
        try:
            point = operating_point(pt.op)
        except Exception as exc:
            problems.append(Problem(f"sweep > point[{k}] > op", str(exc), pt.op))
            continue
        try:
            dt = assemble(model, point.gear, study.mounts)
        except ConfigurationError:  # a gear the model lacks: reported by _gear_problems
            continue
        if pt.output not in dt.dof_names:
            problems.append(
                Problem(
                    f"sweep > point[{k}] > output",
                    f"no DOF {pt.output!r}; DOFs: {list(dt.dof_names)}",
                    pt.output,
                )
            )
    return problems
