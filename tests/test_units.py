"""Unit parsing of model-file values: exact conversions, dimension checks, property tests."""

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from torsionkit.errors import UnitError
from torsionkit.toolkit.units import from_si, to_si

# Conversion factors from their definitions (exact in SI).
DEG = math.pi / 180.0
RPM = 2.0 * math.pi / 60.0


@pytest.mark.parametrize(
    ("text", "kind", "expected"),
    [
        ("8 N*m/deg", "rotational stiffness", 8.0 / DEG),
        ("0.25 deg", "angle", 0.25 * DEG),
        ("800 rpm", "angular speed", 800 * RPM),
        ("0.06 mm", "length", 0.06e-3),
        ("0.0012 kg*m^2", "inertia", 0.0012),
        ("1.05 bar", "pressure", 1.05e5),
        ("43.5 MJ/kg", "specific energy", 43.5e6),
        ("2.0e8 N/m", "linear stiffness", 2.0e8),
        ("0.30 N*m*s/rad", "rotational damping", 0.30),
        ("-3.5 deg", "angle", -3.5 * DEG),
        ("37 degC", "temperature", 310.15),
        ("  12  ", "torque", 12.0),
    ],
)
def test_known_conversions(text, kind, expected):
    assert to_si(text, kind) == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize(
    ("text", "kind", "fragment"),
    [
        ("5 kg", "rotational stiffness", "not a rotational stiffness"),
        ("50 Hz", "angular speed", "ambiguous"),
        ("1 furlong_per_fortnightx", "length", "unknown unit"),
        ("N*m", "torque", "cannot read"),
        ("", "torque", "cannot read"),
        ("inf N*m", "torque", "cannot read"),
    ],
)
def test_bad_strings(text, kind, fragment):
    with pytest.raises(UnitError, match=fragment):
        to_si(text, kind)


@pytest.mark.parametrize("value", [True, None, [1.0], {"a": 1}, float("nan"), float("inf")])
def test_bad_types(value):
    with pytest.raises(UnitError):
        to_si(value, "torque")


finite = st.floats(min_value=-1e9, max_value=1e9, allow_nan=False, allow_infinity=False)


@given(finite)
def test_plain_numbers_are_si(x):
    assert to_si(x, "rotational stiffness") == x
    assert to_si(repr(x), "rotational stiffness") == x


@given(finite, st.sampled_from([("deg", DEG), ("rad", 1.0), ("arcmin", DEG / 60.0)]))
def test_angles_scale_by_their_factor(x, unit):
    name, factor = unit
    assert to_si(f"{x!r} {name}", "angle") == pytest.approx(x * factor, rel=1e-12, abs=1e-300)


@given(finite, st.sampled_from(["N*m/deg", "N*m/rad", "kN*m/rad", "lbf*ft/deg"]))
def test_round_trip_through_display_unit(x, unit):
    si = to_si(f"{x!r} {unit}", "rotational stiffness")
    assert from_si(si, "rotational stiffness", unit) == pytest.approx(x, rel=1e-12, abs=1e-300)


@given(finite, st.sampled_from(["kg", "m", "s", "N", "Pa", "K"]))
def test_wrong_dimension_always_raises(x, unit):
    with pytest.raises(UnitError):
        to_si(f"{x!r} {unit}", "rotational stiffness")
