"""A fast start: what reading and describing a model loads, and that its shortcuts change nothing.

Three shortcuts keep numba, pint and pydantic's validation out of a model's reading:

- kernels declared with :func:`torsionkit.toolkit.jit.njit` are handed to numba on the first call
  of one (numba's own dispatchers then stand in the modules that hold them);
- unit strings converted once by pint are converted again by pint's own factor
  (:mod:`torsionkit.toolkit.units`): the tests hold the factors to pint's results bit for bit on
  every unit string of the bundled files and on every bundled model;
- a model file validated once is read back from the toolkit's cache folder
  (:mod:`torsionkit.toolkit.modelfile`): equal to the model validated anew, with its warnings.
"""

from __future__ import annotations

import json
import math
import os
import pickle
import re
import struct
import subprocess
import sys
import textwrap
import tomllib
import warnings
from pathlib import Path

import pytest

from torsionkit.datasets import BUNDLED
from torsionkit.errors import UnitError
from torsionkit.toolkit import jit, modelfile, units
from torsionkit.toolkit.plausibility import RANGES, PlausibilityWarning

DATA = Path(units.__file__).resolve().parents[1] / "datasets" / "data"
HEAVY = ("numba", "pint", "scipy", "pandas")


def _run(code: str, env: dict | None = None) -> str:
    done = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        capture_output=True,
        text=True,
        check=False,
        env={**os.environ, **(env or {})},
    )
    assert done.returncode == 0, done.stderr
    return done.stdout


def _unit_strings() -> dict[str, set[float]]:
    """Every unit written in a bundled file, with the numbers written with it."""
    found: dict[str, set[float]] = {}
    number = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(.*?)\s*$")
    for path in sorted(DATA.rglob("*.toml")):
        stack = [tomllib.loads(path.read_text(encoding="utf-8"))]
        while stack:
            item = stack.pop()
            if isinstance(item, dict):
                stack.extend(item.values())
            elif isinstance(item, list):
                stack.extend(item)
            elif isinstance(item, str) and (match := number.match(item)) and match.group(2):
                found.setdefault(match.group(2), set()).add(float(match.group(1)))
    return found


UNIT_STRINGS = _unit_strings()
# numbers beyond those written: signs, zeros, tiny and huge magnitudes, inexact decimals
SAMPLES = (0.0, -0.0, 1.0, -1.0, 0.1, 2.0 / 3.0, 12.5, -3.75e-7, 6.02e23, 1e-300, 1e300)


def _bits(x: float) -> bytes:
    return struct.pack("<d", x)


def _bitwise(a, b) -> bool:
    """Whether two nested structures are equal, their floats to the bit (−0.0 is not 0.0)."""
    if type(a) is not type(b):
        return False
    if isinstance(a, float):
        return _bits(a) == _bits(b)
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_bitwise(a[k], b[k]) for k in a)
    if isinstance(a, list | tuple):
        return len(a) == len(b) and all(_bitwise(x, y) for x, y in zip(a, b, strict=True))
    return a == b


@pytest.fixture
def fresh_factors(tmp_path, monkeypatch):
    """Give an empty toolkit cache folder and no factor remembered in this process."""
    monkeypatch.setenv("TORSIONKIT_CACHE", str(tmp_path))
    monkeypatch.setattr(units, "_FACTORS", {})
    monkeypatch.setattr(units, "_FACTORS_STATE", {})
    return tmp_path


def test_the_bundled_files_write_units():
    # the test below is only as good as the unit strings found: the bundled files use many
    assert {"rpm", "deg", "N*m/deg", "N*m/rad", "kg*m^2", "mm", "bar"} <= set(UNIT_STRINGS)


@pytest.mark.parametrize("unit", sorted(UNIT_STRINGS))
def test_a_remembered_factor_gives_pints_result_to_the_bit(fresh_factors, unit):
    # pint converts a multiplicative unit as value * factor; the factor remembered is pint's
    # value of one unit, so number * factor must equal pint's conversion exactly, for every
    # kind pint accepts the unit as and for every number (those written and the samples)
    ureg = units.registry()
    kinds = []
    for kind in units.KINDS.values():
        try:
            units.to_si(f"1 {unit}", kind.name)  # through pint (nothing remembered yet)
        except UnitError:
            continue
        kinds.append(kind)
        assert units._known_factor("to", kind, unit) is not None
    assert kinds, f"no kind accepts {unit!r}"
    for kind in kinds:
        for x in sorted(UNIT_STRINGS[unit] | set(SAMPLES)):
            by_pint = float(ureg.Quantity(x, unit).to(kind.si or "dimensionless").magnitude)
            assert _bits(units.to_si(f"{x!r} {unit}", kind.name)) == _bits(by_pint), (x, kind)


@pytest.mark.parametrize("rng", RANGES, ids=lambda r: f"{r.kind}-{r.unit or 'si'}")
def test_a_remembered_display_factor_gives_pints_result_to_the_bit(fresh_factors, rng):
    # from_si, used by the plausibility messages, remembers pint's factor of the other direction
    if rng.kind == "count" or not rng.unit:
        return
    ureg = units.registry()
    si = units.kind(rng.kind).si or "dimensionless"
    units.from_si(1.0, rng.kind, rng.unit)
    assert units._known_factor("from", units.kind(rng.kind), rng.unit) is not None
    for x in (*SAMPLES, rng.low, rng.high):
        by_pint = float(ureg.Quantity(x, si).to(rng.unit).magnitude)
        assert _bits(units.from_si(x, rng.kind, rng.unit)) == _bits(by_pint)


def test_factors_are_kept_across_processes_and_pint_stays_unloaded(tmp_path):
    env = {"TORSIONKIT_CACHE": str(tmp_path)}
    code = """
        import sys, json
        from torsionkit.toolkit.units import to_si
        values = [to_si(t, k) for t, k in (("800 rpm", "angular speed"), ("8 N*m/deg",
                  "rotational stiffness"), ("0.06 mm", "length"))]
        print(json.dumps([[v.hex() for v in values], "pint" in sys.modules]))
    """
    first, loaded = json.loads(_run(code, env))
    assert loaded  # nothing remembered yet: pint converted
    assert (tmp_path / "units.json").is_file()
    again, loaded = json.loads(_run(code, env))
    assert again == first
    assert not loaded
    (tmp_path / "units.json").write_text('{"signature": 1, "factors": {"to|angle|deg": 2.0}}')
    damaged, loaded = json.loads(_run(code, env))  # a file not of this setup: ignored
    assert damaged == first
    assert loaded


def test_what_pint_refuses_or_converts_by_an_offset_is_never_remembered(fresh_factors):
    with pytest.raises(UnitError, match="no angle"):
        units.to_si("209 N*m", "rotational stiffness")
    with pytest.raises(UnitError, match="ambiguous"):
        units.to_si("50 Hz", "angular speed")
    assert units.to_si("20 degC", "temperature") == pytest.approx(293.15, abs=1e-12)
    assert units.to_si("-40 degC", "temperature") == pytest.approx(233.15, abs=1e-12)
    assert units._FACTORS == {}
    with pytest.raises(UnitError):  # and the refusal holds the second time too
        units.to_si("209 N*m", "rotational stiffness")


def test_a_registry_changed_in_the_process_is_asked_again(fresh_factors):
    # after a unit is defined (or a context enabled) the remembered factors may no longer be
    # what this registry says: every conversion goes through pint again, and none is kept
    ureg = units.registry()
    assert units.to_si("2 deg", "angle") == 2 * math.pi / 180
    assert units._known_factor("to", units.kind("angle"), "deg") is not None
    watched = list(units._CHANGED)
    try:
        ureg.define("torsionkit_test_turn = 360 * degree")
        assert not units._pristine()
        assert units._known_factor("to", units.kind("angle"), "deg") is None
        assert units.to_si("1 torsionkit_test_turn", "angle") == pytest.approx(2 * math.pi)
        assert "to|angle|torsionkit_test_turn" not in units._FACTORS
    finally:
        units._CHANGED[:] = watched


# -- the model cache ------------------------------------------------------------------------

READ_ALL = """
    import pickle, sys
    from torsionkit.datasets import BUNDLED
    from torsionkit.toolkit.modelfile import model_to_dict, read_model
    dumped = {name: model_to_dict(read_model(name)) for name in sorted(BUNDLED)}
    sys.stdout.buffer.write(pickle.dumps((dumped, [m for m in HEAVY if m in sys.modules])))
"""


def _read_all(env: dict) -> tuple[dict, list]:
    done = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(READ_ALL.replace("HEAVY", repr(HEAVY)))],
        capture_output=True,
        check=False,
        env={**os.environ, **env},
    )
    assert done.returncode == 0, done.stderr.decode()
    return pickle.loads(done.stdout)


def test_every_bundled_model_reads_alike_through_pint_the_factors_and_the_cache(tmp_path):
    # the first process converts every unit with pint and validates every model; the second,
    # without cached models, converts with the remembered factors (pint unloaded); the third
    # reads the cached models. Their SI values are the same to the bit.
    env = {"TORSIONKIT_CACHE": str(tmp_path)}
    by_pint, loaded = _read_all(env)
    assert "pint" in loaded
    assert len(by_pint) == len(BUNDLED)
    cached = sorted((tmp_path / "models").glob("*.pickle"))
    assert len(cached) == len(BUNDLED) - 1  # all but the one naming pressure-trace files
    for entry in cached:
        entry.unlink()
    by_factors, loaded = _read_all(env)
    assert loaded == []
    assert _bitwise(by_factors, by_pint)
    from_cache, loaded = _read_all(env)
    assert loaded == []
    assert _bitwise(from_cache, by_pint)
    assert not _bitwise({"x": 0.0}, {"x": -0.0})  # the comparison tells the bits apart


HOUSING = 'inertia = "14 kg*m^2"'


@pytest.fixture
def model_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("TORSIONKIT_CACHE", str(tmp_path / "cache"))
    return tmp_path / "cache" / "models"


def _implausible_model(tmp_path) -> Path:
    """compact-fwd with a housing of 5e6 kg·m² (plausible: at most 1e5): one warning."""
    text = BUNDLED["compact-fwd"].file.read_text(encoding="utf-8")
    assert HOUSING in text
    path = tmp_path / "heavy.toml"
    path.write_text(text.replace(HOUSING, 'inertia = "5e6 kg*m^2"', 1), encoding="utf-8")
    return path


def test_a_cached_model_equals_the_one_validated_and_warns_alike(tmp_path, model_cache):
    path = _implausible_model(tmp_path)
    with pytest.warns(PlausibilityWarning) as first:
        model = modelfile.read_model(path)
    (entry,) = model_cache.glob("*.pickle")
    with pytest.warns(PlausibilityWarning) as again:
        cached = modelfile.read_model(path)
    assert cached == model
    assert cached is not model
    assert len(first) == 1
    assert "housing" in str(first[0].message)
    assert [str(w.message) for w in again] == [str(w.message) for w in first]
    _, found = modelfile.read_model_checked(path)
    assert len(found) == 1
    assert found[0].value == "5e6 kg*m^2"  # the value as written, kept with the model
    with pytest.raises(Exception, match="housing"):  # strict: an error, never from the cache
        modelfile.read_model(path, strict=True)
    assert len(list(model_cache.glob("*.pickle"))) == 1
    assert entry.exists()


def test_a_changed_file_is_validated_again(tmp_path, model_cache):
    path = tmp_path / "model.toml"
    text = BUNDLED["compact-fwd"].file.read_text(encoding="utf-8")
    path.write_text(text, encoding="utf-8")
    before = modelfile.read_model(path)
    path.write_text(text.replace(HOUSING, 'inertia = "15 kg*m^2"', 1), encoding="utf-8")
    after = modelfile.read_model(path)
    assert before != after
    assert after.component("housing").inertia == 15.0
    path.write_text(text.replace(HOUSING, 'inertia = "-1 kg*m^2"', 1), encoding="utf-8")
    with pytest.raises(Exception, match="housing"):
        modelfile.read_model(path)
    assert len(list(model_cache.glob("*.pickle"))) == 2  # an invalid file is never kept


def test_the_cache_keeps_the_newest_models_only(tmp_path, model_cache, monkeypatch):
    monkeypatch.setattr(modelfile, "MODEL_CACHE_ENTRIES", 2)
    text = BUNDLED["compact-fwd"].file.read_text(encoding="utf-8")
    for k in range(4):
        path = tmp_path / f"model-{k}.toml"
        path.write_text(text, encoding="utf-8")
        modelfile.read_model(path)
    assert len(list(model_cache.glob("*.pickle"))) == 2


def test_a_damaged_cache_entry_is_removed_and_the_file_validated(tmp_path, model_cache):
    path = tmp_path / "model.toml"
    path.write_text(BUNDLED["compact-fwd"].file.read_text(encoding="utf-8"), encoding="utf-8")
    model = modelfile.read_model(path)
    (entry,) = model_cache.glob("*.pickle")
    entry.write_bytes(entry.read_bytes()[:50])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert modelfile.read_model(path) == model
    assert entry.stat().st_size > 50  # kept anew
    entry.write_bytes(pickle.dumps(("not", "a model")))
    assert modelfile.read_model(path) == model


# -- the kernels, declared without numba ------------------------------------------------------

KERNELS = '''
from torsionkit.toolkit.jit import njit


@njit(cache=False, inline="always")
def callee(x):
    """Three times x."""
    return 3.0 * x


@njit(cache=False)
def caller(x):
    return callee(x) + 1.0
'''
ELSEWHERE = """
import numba

from torsionkit._test_declared import callee


@numba.njit
def outside(x):
    return callee(x) * 2.0
"""


def test_kernels_are_declared_without_numba_and_built_on_first_call(tmp_path):
    (tmp_path / "declared.py").write_text(KERNELS)
    (tmp_path / "elsewhere_kernels.py").write_text(ELSEWHERE)
    code = f"""
        import importlib.util, json, sys
        sys.path.insert(0, {str(tmp_path)!r})
        spec = importlib.util.spec_from_file_location(
            "torsionkit._test_declared", {str(tmp_path / "declared.py")!r})
        module = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = module
        spec.loader.exec_module(module)
        before = [type(module.caller).__name__, module.callee.__doc__, "numba" in sys.modules,
                  module.callee.py_func(2.0)]
        import elsewhere_kernels  # numba's own kernel calling a declared one
        value = elsewhere_kernels.outside(2.0)
        after = [type(module.caller).__name__, module.caller(2.0), value,
                 type(elsewhere_kernels.callee).__name__, elsewhere_kernels.callee(1.0)]
        print(json.dumps([before, after]))
    """
    before, after = json.loads(_run(code))
    assert before == ["Kernel", "Three times x.", False, 6.0]
    # a torsionkit module's kernels are numba's once built; another module keeps the declared
    # kernel, which calls (and types, inside numba's kernels) as the built one
    assert after == ["CPUDispatcher", 7.0, 12.0, "Kernel", 3.0]


def test_the_laws_are_numbas_kernels_once_built():
    from numba.core.registry import CPUDispatcher

    from torsionkit.toolkit.laws import contact, point

    jit.build_kernels()
    assert jit.kernels_built()
    assert isinstance(point.law_point, CPUDispatcher)
    assert isinstance(contact.point, CPUDispatcher)
    assert point.contact is contact  # the law modules hold the built kernels themselves


def test_the_warm_ups_stamp_covers_every_module_with_kernels():
    # a module left out of the stamp is not checked as compiled: its kernels would compile in
    # every process of a pool while the stamp says the cache is complete
    from torsionkit.nonlinear import warmup

    package = Path(jit.__file__).resolve().parents[1]
    declaring = {
        ".".join(("torsionkit", *path.relative_to(package).with_suffix("").parts))
        for path in package.rglob("*.py")
        if "@njit(" in path.read_text(encoding="utf-8") and path.name != "jit.py"
    }
    assert declaring == {m.__name__ for m in warmup._kernel_modules()}


# -- what the command line loads ----------------------------------------------------------------

LOADED = """
    import json, sys
    from torsionkit.cli.main import main
    try:
        status = main(sys.argv[1:])
    finally:  # --version exits from the parser
        print("LOADED " + json.dumps([m for m in HEAVY if m in sys.modules]), file=sys.stderr)
    sys.exit(status)
"""


@pytest.mark.parametrize(
    "argv",
    [["--version"], ["info", "compact-fwd"], ["check", "compact-fwd"], ["examples"]],
    ids=" ".join,
)
def test_describing_a_model_loads_none_of_the_numerical_libraries(tmp_path, argv):
    env = {**os.environ, "TORSIONKIT_CACHE": str(tmp_path)}
    command = [sys.executable, "-c", textwrap.dedent(LOADED.replace("HEAVY", repr(HEAVY))), *argv]

    def run():
        done = subprocess.run(command, capture_output=True, text=True, check=False, env=env)
        assert done.returncode == 0, done.stderr
        (line,) = [x for x in done.stderr.splitlines() if x.startswith("LOADED ")]
        return done.stdout, json.loads(line.removeprefix("LOADED "))

    first, _ = run()  # a cold cache folder: pint converts the model's units, once
    again, loaded = run()
    assert again == first
    assert loaded == []
