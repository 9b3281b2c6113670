"""Unit parsing of model-file values: exact conversions, dimension checks, property tests."""

import math
import re
import time

import pytest
from hypothesis import given
from hypothesis import strategies as st

from torsionkit.errors import UnitError
from torsionkit.toolkit.units import KINDS, from_si, to_si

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


@pytest.mark.parametrize(
    ("text", "kind"),
    [
        ("13333 mHz", "angular speed"),
        ("1 kHz", "angular speed"),
        ("2 GHz", "angular speed"),
        ("3 µHz", "angular speed"),
        ("1 megahertz", "angular speed"),
        ("5 hertz", "angular speed"),
        ("5 1/s", "angular speed"),
        ("5 s**-1", "angular speed"),
        ("3 Hz/s", "angular acceleration"),
    ],
)
def test_every_frequency_is_ambiguous_for_an_angular_rate(text, kind):
    # Pint would read each as rad/s (rad/s²) without the factor 2π.
    with pytest.raises(UnitError, match="ambiguous"):
        to_si(text, kind)


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("1 cycle/s", 2 * math.pi),
        ("1 revolution/s", 2 * math.pi),
        ("1 turn/s", 2 * math.pi),
        ("60 rpm", 2 * math.pi),
        ("360 deg/s", 2 * math.pi),
        ("2 rad/s", 2.0),
        ("2", 2.0),
    ],
)
def test_angular_speeds_carry_an_angle(text, expected):
    assert to_si(text, "angular speed") == pytest.approx(expected, rel=1e-12)


def test_frequencies_count_cycles_and_refuse_angular_units():
    assert to_si("5 Hz", "frequency") == 5.0
    assert to_si("5 1/s", "frequency") == 5.0
    assert to_si("2 kHz", "frequency") == 2000.0
    for text in ("1 rad/s", "60 rpm", "1 deg/s"):
        with pytest.raises(UnitError, match="not a frequency"):
            to_si(text, "frequency")


@pytest.mark.parametrize(
    ("text", "kind"),
    [
        ("209.44 N*m", "rotational stiffness"),
        ("2 N*m*s", "rotational damping"),
        ("3 J", "rotational stiffness"),
    ],
)
def test_a_stiffness_needs_an_angle_in_its_denominator(text, kind):
    with pytest.raises(UnitError, match="no angle in its denominator"):
        to_si(text, kind)
    assert to_si(text.split()[0], kind) == float(text.split()[0])  # a plain number is SI


def test_an_angle_where_none_belongs_is_refused():
    with pytest.raises(UnitError, match="angle to the power -1"):
        to_si("5 N*m/rad", "torque")


@pytest.mark.parametrize(
    "value",
    [
        10**400,
        -(10**400),
        "1e999 N*m",
        "-1e999",
        "1e308 kN*m",
        "1 N*m*(Ym/m)**12*(Ym/m)**12",
        "1e300 N*m*(Ym/m)**2",
    ],
)
def test_beyond_the_float_range_is_not_a_finite_number(value):
    with pytest.raises(UnitError, match="not a finite number"):
        to_si(value, "torque")


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("1 m**9**9**9", "a power to a power"),
        ("1 (m)**2**3**4", "a power to a power"),
        ("1 m**(9**9)", "a power to a power"),
        ("1 (km/m)**99999", "the exponent 99999"),
        ("1 m**1e300", "the exponent 1e300"),
        ("1 " + "m*" * 150 + "m", "at most 200 characters"),
    ],
)
def test_unit_strings_that_pint_would_compute_for_long_are_refused(text, fragment):
    start = time.perf_counter()
    with pytest.raises(UnitError, match=re.escape(fragment)):
        to_si(text, "length")
    assert time.perf_counter() - start < 1.0


@pytest.mark.parametrize(
    ("noun", "expected"),
    [
        ("angular speed", "an angular speed"),
        ("angular acceleration", "an angular acceleration"),
        ("inertia", "an inertia"),
        ("area", "an area"),
        ("torque", "a torque"),
        ("rotational stiffness", "a rotational stiffness"),
        ("isolator", "an isolator"),
        ("engine", "an engine"),
        ("order_amplitude", "an order_amplitude"),
        ("rattle_index", "a rattle_index"),
        ("unit", "a unit"),
        ("one-way coupling", "a one-way coupling"),
        ("frf", "an frf"),
        ("FRF file", "an FRF file"),
        ("MDF4 file", "an MDF4 file"),
        ("TDMS file", "a TDMS file"),
    ],
)
def test_nouns_get_the_article_of_their_first_sound(noun, expected):
    from torsionkit.toolkit.wording import with_article

    assert with_article(noun) == expected


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_unit_errors_name_every_kind_with_its_article(kind):
    # A unit of another dimension for each kind: "is not an angular speed", "is not a torque".
    wrong = "V" if kind != "voltage" else "kg"
    with pytest.raises(UnitError) as info:
        to_si(f"5 {wrong}", kind)
    text = str(info.value)
    article = "an" if kind[0] in "aeiou" else "a"
    assert f"is not {article} {kind} " in text
    assert not re.search(r"\ba [aeiou]", text), text


@pytest.mark.parametrize(
    ("override", "says"),
    [("isolator.stifness", "no field 'stifness' in an isolator"), ("engine.bor", "in an engine")],
)
def test_messages_naming_a_component_type_use_its_article(override, says):
    from torsionkit.errors import ModelError
    from torsionkit.studies.overrides import apply_overrides

    with pytest.raises(ModelError, match=says):
        apply_overrides("compact-fwd", {override: 1.0})
