"""Property tests of the input readers: any document gives a model or torsionkit's own error.

Random model files are built from a grammar of the model format (every component type with its
fields and sub-tables, values drawn from numbers of every size, unit strings good and bad, names,
lists and tables); random unit strings and numbers go to the unit converter; random study files
to the study loader. Nothing may raise an exception other than torsionkit's error types.
"""

import contextlib
import copy
import dataclasses
import math
import tomllib
import types
import typing
import warnings

import pytest
import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from torsionkit.datasets import BUNDLED
from torsionkit.errors import TorsionkitError
from torsionkit.toolkit import components, engine_spec, sources
from torsionkit.toolkit.fields import QuantityKind
from torsionkit.toolkit.model import COMPONENT_TYPES
from torsionkit.toolkit.modelfile import model_from_dict, read_toml, resolve_model_path
from torsionkit.toolkit.plausibility import PlausibilityWarning
from torsionkit.toolkit.units import KINDS, to_si

SETTINGS = settings(
    max_examples=150,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)

NAMES = ["a", "b", "c", "a", "b", "ground", "housing", "engine", "vehicle", "gear1.free", "", "a/b"]
UNITS = [
    "",
    "N*m/rad",
    "N*m/deg",
    "N*m",
    "kg*m^2",
    "kg",
    "rpm",
    "Hz",
    "mHz",
    "GHz",
    "megahertz",
    "1/s",
    "rad/s",
    "deg",
    "mm",
    "m",
    "bar",
    "K",
    "degC",
    "MJ/kg",
    "N/m",
    "s",
    "m**9**9",
    "(km/m)**99999",
    "m^2^3",
    "N*m**1000",
    "furlong",
    "dB",
    "1e400*m",
    "m/0",
    "((m))",
    "%",
    "percent",
    "µm",
    "kg*m^2/s^2*s^2",
]

numbers = st.one_of(
    st.integers(),
    st.integers(min_value=-(10**500), max_value=10**500),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, 1, -1, 0.5, 1e308, -1e308, 1e-308, 5e-324, 1e20, 1e21, 1e-21, 2**63 - 1]),
)
unit_strings = st.builds(
    lambda x, unit, sep: f"{x!r}{sep}{unit}",
    st.one_of(st.floats(allow_nan=False), st.integers(min_value=-(10**400), max_value=10**400)),
    st.sampled_from(UNITS),
    st.sampled_from([" ", "", "  "]),
)
scalars = st.one_of(
    numbers,
    unit_strings,
    st.text(max_size=30),
    st.booleans(),
    st.sampled_from(NAMES),
    st.sampled_from(["neutral", "rigid", "compliant", "drive", "driven", "open", "SI"]),
)
values = st.recursive(
    scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=4), st.dictionaries(st.sampled_from(NAMES), inner, max_size=3)
    ),
    max_leaves=8,
)

CLASSES = {
    "inertia": components.Inertia,
    "shaft": components.Shaft,
    "isolator": components.Isolator,
    "dual_mass_flywheel": components.DualMassFlywheel,
    "pendulum_absorber": components.PendulumAbsorber,
    "torsional_damper": components.TorsionalDamper,
    "backlash": components.Backlash,
    "gear_pair": components.GearPair,
    "gearbox": components.Gearbox,
    "drag": components.Drag,
    "clutch": components.Clutch,
    "differential": components.Differential,
    "vehicle": components.Vehicle,
    "housing": components.Housing,
    "engine": engine_spec.Engine,
    "torque_source": sources.TorqueSource,
}
assert set(CLASSES) == set(COMPONENT_TYPES)

# The file's spelling of sub-table arrays.
_FILE_NAMES = {"stages": "stage", "gears": "gear"}


# Units of the right kind, so that many documents get past the fields to the checks.
GOOD_UNITS = {
    "angle": ["deg", "rad"],
    "angular speed": ["rpm", "rad/s", "deg/s"],
    "inertia": ["kg*m^2", "g*cm^2"],
    "rotational stiffness": ["N*m/rad", "N*m/deg"],
    "rotational damping": ["N*m*s/rad"],
    "torque": ["N*m"],
    "length": ["mm", "m"],
    "mass": ["kg"],
    "linear stiffness": ["N/m", "N/mm"],
    "pressure": ["bar", "Pa"],
    "temperature": ["K", "degC"],
    "specific energy": ["MJ/kg"],
}
plain = st.one_of(
    st.sampled_from([0.0, 0.001, 0.1, 1.0, 2.0, 10.0, 100.0, 1000.0, 1e5, -1.0]),
    st.floats(min_value=-10.0, max_value=1e4, allow_nan=False),
)


def quantity(kind: str):
    units = GOOD_UNITS.get(kind, [""])
    with_unit = st.builds(lambda x, u: f"{x!r} {u}".strip(), plain, st.sampled_from(units))
    return st.one_of(plain, with_unit, plain, with_unit, numbers, unit_strings)


def for_hint(hint, depth: int):
    """Return values for a field of type ``hint``: the right type mostly, junk sometimes."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin is typing.Annotated:
        kinds = [m.kind for m in hint.__metadata__ if isinstance(m, QuantityKind)]
        typed = quantity(kinds[0]) if kinds else for_hint(args[0], depth)
    elif origin in (typing.Union, types.UnionType):
        typed = st.one_of(*(for_hint(a, depth) for a in args if a is not type(None)))
    elif origin is typing.Literal:
        typed = st.sampled_from(args)
    elif origin is tuple:
        typed = st.lists(for_hint(args[0], depth), max_size=4)
    elif hint is str:
        typed = st.sampled_from(NAMES)
    elif hint is bool:
        typed = st.booleans()
    elif hint is int:
        typed = st.one_of(st.integers(min_value=-1, max_value=12), numbers)
    elif dataclasses.is_dataclass(hint):
        typed = table(hint, depth + 1) if depth < 2 else st.fixed_dictionaries({})
    else:
        typed = scalars
    return st.one_of(typed, typed, typed, values)


def table(cls, depth: int = 0):
    """Return tables of a random subset of ``cls``'s fields, sub-tables by the grammar."""
    hints = typing.get_type_hints(cls, include_extras=True)
    fields = {
        _FILE_NAMES.get(f.name, f.name): for_hint(hints[f.name], depth)
        for f in dataclasses.fields(cls)
        if f.name != "type"
    }
    keys = sorted(fields)
    return st.fixed_dictionaries(
        {}, optional={**{k: fields[k] for k in keys}, "unknown_key": scalars}
    )


TABLES = {kind: table(cls) for kind, cls in CLASSES.items()}
inertias = st.builds(
    lambda name, j: {"type": "inertia", "name": name, "inertia": j},
    st.sampled_from(["a", "b", "c"]),
    quantity("inertia"),
)
components_ = st.one_of(
    inertias,
    st.sampled_from(sorted(CLASSES)).flatmap(
        lambda kind: TABLES[kind].map(lambda d, kind=kind: {**d, "type": kind})
    ),
)


documents = st.fixed_dictionaries(
    {"name": st.one_of(st.just("fuzz"), scalars)},
    optional={
        "component": st.one_of(st.lists(components_, min_size=1, max_size=6), values),
        "gear": scalars,
        "mounts": scalars,
        "description": scalars,
        "extra": values,
    },
)


def _only_our_errors(call):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PlausibilityWarning)
        with contextlib.suppress(TorsionkitError):
            call()


@SETTINGS
@given(documents)
def test_model_loader_raises_only_its_own_errors(data):
    _only_our_errors(lambda: model_from_dict(data, source="fuzz.toml"))


TINY_MODEL = """name = "tiny"
gear = 1
[[component]]
type = "inertia"
name = "input_shaft"
inertia = 0.003
[[component]]
type = "inertia"
name = "output_shaft"
inertia = 0.0045
[[component]]
type = "shaft"
name = "input"
upstream = "input_shaft"
downstream = "ground"
stiffness = 1000
[[component]]
type = "shaft"
name = "output"
upstream = "output_shaft"
downstream = "ground"
stiffness = 1000
[[component]]
type = "gearbox"
name = "gearbox"
input_shaft = "input_shaft"
output_shaft = "output_shaft"
center_distance = "75 mm"
mesh = "rigid"
  [[component.gear]]
  number = 1
  teeth_drive = 11
  teeth_driven = 38
  free = "driven"
  free_inertia = "1.1e-3 kg*m^2"
"""


def _bases() -> dict[str, tuple[dict, object]]:
    bases = {}
    for name in BUNDLED:
        path = resolve_model_path(name)
        bases[name] = (read_toml(path), path.parent)
    bases["tiny"] = (tomllib.loads(TINY_MODEL), None)
    return bases


BASES = _bases()


def _leaves(value, path=()):
    """Every path to a value inside a document (keys and list indices)."""
    items = value.items() if isinstance(value, dict) else enumerate(value)
    for key, item in items:
        yield (*path, key)
        if isinstance(item, dict | list):
            yield from _leaves(item, (*path, key))


def _mutate(doc, path, op, new):
    *parents, last = path
    target = doc
    for part in parents:
        target = target[part]
    if op == "delete":
        del target[last]
    elif op == "duplicate" and isinstance(target, list):
        target.append(copy.deepcopy(target[last]))
    else:
        target[last] = new


@settings(SETTINGS, max_examples=200)
@given(st.data())
def test_mutated_bundled_models_raise_only_their_own_errors(data):
    # Valid models with one to three values replaced, deleted or duplicated: these get past the
    # fields to the checks and the assembly in every gear.
    name = data.draw(st.sampled_from(sorted(BASES)))
    base, folder = BASES[name]
    doc = copy.deepcopy(base)
    for _ in range(data.draw(st.integers(min_value=1, max_value=3))):
        leaves = list(_leaves(doc))
        if not leaves:
            break
        path = data.draw(st.sampled_from(leaves))
        op = data.draw(st.sampled_from(["value", "value", "value", "delete", "duplicate"]))
        new = data.draw(st.one_of(plain, unit_strings, numbers, scalars, values))
        _mutate(doc, path, op, new)
    _only_our_errors(lambda: model_from_dict(doc, source=name, base_dir=folder))


@settings(SETTINGS, max_examples=60)
@given(documents)
def test_model_files_raise_only_their_own_errors(tmp_path_factory, data):
    path = tmp_path_factory.mktemp("fuzz") / "model.toml"
    try:
        path.write_text(tomli_w.dumps(data), encoding="utf-8")
    except (TypeError, ValueError):  # not representable in TOML (e.g. a list of mixed tables)
        return
    _only_our_errors(lambda: model_from_dict(read_toml(path), source=str(path)))


@SETTINGS
@given(
    st.one_of(numbers, unit_strings, st.text(max_size=300), values), st.sampled_from(sorted(KINDS))
)
def test_unit_converter_raises_only_unit_errors(value, kind):
    try:
        result = to_si(value, kind)
    except TorsionkitError:
        return
    assert math.isfinite(result)


study_scalars = st.one_of(
    scalars,
    st.sampled_from(["drive-3", "coast-3", "idle-neutral", "gear=7,rpm=2000", "runup-3"]),
    st.sampled_from(["1500 rpm", "50 Hz", "-3 deg", "1e999 rpm", "0.5 W", "order_amplitude"]),
)
variant = st.fixed_dictionaries(
    {"name": st.one_of(st.just("v"), study_scalars), "model": st.just("tiny.toml")},
    optional={"overrides": st.dictionaries(st.sampled_from(["shaft.stiffness", "x"]), scalars)},
)


def _tables(keys):
    return st.fixed_dictionaries({}, optional=dict.fromkeys(keys, study_scalars))


studies = st.fixed_dictionaries(
    {"name": st.one_of(st.just("fuzz"), study_scalars), "variant": st.lists(variant, max_size=2)},
    optional={
        "speed_range": st.one_of(st.lists(study_scalars, max_size=3), study_scalars),
        "speed_points": study_scalars,
        "operating_points": st.lists(study_scalars, max_size=3),
        "campbell_gears": st.lists(study_scalars, max_size=3),
        "engine_speed": study_scalars,
        "engine_load": study_scalars,
        "flag_amplification": study_scalars,
        "maneuver": st.lists(_tables(["name", "duration", "start_speeds"]), max_size=2),
        "harmonic_balance": st.lists(_tables(["op", "harmonics", "points"]), max_size=2),
        "target": st.lists(
            _tables(["name", "metric", "maximum", "output", "order", "op", "element"]), max_size=2
        ),
        "sweep": st.fixed_dictionaries(
            {"base": st.just("v")},
            optional={
                "seed": study_scalars,
                "samples": study_scalars,
                "method": study_scalars,
                "parameter": st.lists(_tables(["path", "low", "high", "levels"]), max_size=2),
                "point": st.lists(_tables(["op", "speed", "order", "output"]), max_size=2),
            },
        ),
    },
)


@settings(SETTINGS, max_examples=60)
@given(studies)
def test_study_loader_raises_only_its_own_errors(tmp_path_factory, data):
    from torsionkit.studies.study import read_study

    folder = tmp_path_factory.mktemp("study")
    (folder / "tiny.toml").write_text(TINY_MODEL, encoding="utf-8")
    path = folder / "study.toml"
    try:
        path.write_text(tomli_w.dumps(data), encoding="utf-8")
    except (TypeError, ValueError):
        return
    _only_our_errors(lambda: read_study(path))


@pytest.mark.parametrize(
    "doc",
    [{"name": "x", "component": [{"type": "inertia", "name": "a", "inertia": 10**400}]}],
)
def test_a_known_crash_stays_fixed(doc):
    with pytest.raises(TorsionkitError, match="not a finite number"):
        model_from_dict(doc)
