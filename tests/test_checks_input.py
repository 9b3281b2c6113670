"""Checks of hostile input: plausibility warnings, strict loading, limits, self-connections.

Also the fields that cross-field checks name, and maneuvers and studies against the model's
gearbox.
"""

import copy
import re
import time
import warnings
from pathlib import Path

import pytest

from torsionkit.datasets import BUNDLED
from torsionkit.errors import ModelError
from torsionkit.nonlinear.timedomain.maneuvers import BUNDLED_MANEUVERS, check_gears
from torsionkit.toolkit.checks import check, check_model, count_dofs
from torsionkit.toolkit.components import Inertia, Shaft
from torsionkit.toolkit.model import VehicleModel
from torsionkit.toolkit.modelfile import (
    model_from_dict,
    read_model,
    read_model_checked,
    read_toml,
    resolve_model_path,
)
from torsionkit.toolkit.plausibility import (
    LIMIT,
    MAX_DOFS,
    MAX_GEAR_NUMBER,
    MAX_NESTING,
    MAX_TEETH,
    MAX_VALVES,
    RANGES,
    SMALLEST,
    PlausibilityWarning,
    range_for,
)

DATA = Path(__file__).parent / "data"
DOCS = Path(__file__).parent.parent / "docs"
IMPLAUSIBLE = DATA / "implausible" / "oscillating_mass_500_kg.toml"


def problems_of(doc, **kwargs) -> list:
    with pytest.raises(ModelError) as info:
        model_from_dict(doc, source="m.toml", **kwargs)
    return info.value.problems


def fields_of(doc) -> list[str]:
    return [p.field for p in problems_of(doc)]


def chain(*extra, a=0.1, k=1000.0) -> dict:
    """Return a two-inertia model (a, b) grounded by shafts, with extra components."""
    return {
        "name": "chain",
        "component": [
            {"type": "inertia", "name": "a", "inertia": a},
            {"type": "inertia", "name": "b", "inertia": 0.1},
            {
                "type": "shaft",
                "name": "sa",
                "upstream": "a",
                "downstream": "ground",
                "stiffness": k,
            },
            {"type": "shaft", "name": "sb", "upstream": "b", "downstream": "a", "stiffness": 1000},
            *extra,
        ],
    }


# ----------------------------------------------------------------------------- plausibility


@pytest.mark.parametrize("name", list(BUNDLED))
def test_bundled_models_give_no_warnings(name):
    with warnings.catch_warnings():
        warnings.simplefilter("error", PlausibilityWarning)
        model = read_model(name, strict=True)
    assert check(model).warnings == []


@pytest.mark.parametrize(
    "path",
    [
        "compact-fwd-study",
        "compact-fwd-isolation-study",
        DATA / "studies" / "fast-study.toml",
        DATA / "studies" / "worn-damper-study.toml",
    ],
)
def test_bundled_and_test_studies_give_no_warnings(path):
    from torsionkit.studies.study import read_study

    with warnings.catch_warnings():
        warnings.simplefilter("error", PlausibilityWarning)
        read_study(path)


def test_an_implausible_value_warns_with_file_field_range_and_value():
    with pytest.warns(PlausibilityWarning) as record:
        model = read_model(IMPLAUSIBLE)
    assert model.engine.oscillating_mass == 500.0  # loaded as given
    (w,) = record.list
    assert w.filename == str(IMPLAUSIBLE)
    assert w.message.source == str(IMPLAUSIBLE)
    assert w.message.problem.field == "component 'engine' > oscillating_mass"
    assert w.message.problem.value == "500 kg"
    assert "oscillating mass per cylinder, 0.02-50 kg" in str(w.message)


def test_the_checked_reader_returns_the_warnings_instead_of_warning():
    with warnings.catch_warnings():
        warnings.simplefilter("error", PlausibilityWarning)
        model, found = read_model_checked(IMPLAUSIBLE)
    assert model.name == "oscillating-mass-500-kg"
    assert [p.field for p in found] == ["component 'engine' > oscillating_mass"]


def test_strict_makes_warnings_errors():
    with pytest.raises(ModelError) as info:
        read_model(IMPLAUSIBLE, strict=True)
    (p,) = info.value.problems
    assert info.value.source == str(IMPLAUSIBLE)
    assert p.field == "component 'engine' > oscillating_mass"
    assert "0.02-50 kg" in p.message


def test_warnings_name_every_implausible_field_and_only_those():
    doc = chain(
        {
            "type": "clutch",
            "name": "clutch",
            "upstream": "b",
            "downstream": "ground",
            "capacity": "5e6 N*m",
            "slip_speed": ["0 rpm", "100 rpm", "30000 rpm"],
            "friction_ratio": [1.0, 0.9, 0.8],
            "engaged": False,
        },
        a="1e6 kg*m^2",
        k="1e11 N*m/rad",
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PlausibilityWarning)
        model = model_from_dict(doc)
    found = {p.field: p.value for p in check(model).warnings}
    assert found == {
        "component 'a' > inertia": "1e6 kg·m²",
        "component 'sa' > stiffness": "1e11 N·m/rad",
        "component 'clutch' > capacity": "5e6 N·m",
        "component 'clutch' > slip_speed[3]": "30000 rpm",
    }


def test_zero_is_not_implausible():
    doc = chain(a=0.0)  # a massless node between two springs
    doc["component"][1]["inertia"] = 0.1
    with warnings.catch_warnings():
        warnings.simplefilter("error", PlausibilityWarning)
        model_from_dict(doc)


@pytest.mark.parametrize(
    ("key", "kind", "what"),
    [
        ("engine.oscillating_mass", "mass", "an oscillating mass per cylinder"),
        ("vehicle.mass", "mass", "a vehicle mass"),
        ("gearbox.gear.backlash", "length", "a gear backlash"),
        ("gearbox.center_distance", "length", "a length"),
        ("engine.valves.intake_diameter", "length", "a valve diameter or lift"),
        ("engine.valves.intake_opens_btdc", "angle", "an angle"),
        ("isolator.stage.stiffness", "rotational stiffness", "a rotational stiffness"),
        ("engine.control.idle_speed", "angular speed", "an engine speed"),
        ("clutch.slip_speed", "angular speed", "an angular speed"),
        ("gearbox.gear.teeth_drive", "count", "a tooth count"),
    ],
)
def test_each_field_finds_its_range(key, kind, what):
    assert range_for(key, kind).what == what


def test_docs_show_the_plausibility_table_and_the_limits():
    text = (DOCS / "model-format.md").read_text(encoding="utf-8")
    for r in RANGES:
        fields = ", ".join(f"`{f}`" for f in r.fields) or f"every other {r.kind} field"
        assert f"| {r.what} | {fields} | {r.text()} |" in text
    rows = re.findall(r"^\| (an? [^|]+) \| [^|]+ \| [^|]+ \|$", text, re.M)
    assert len(rows) == len(RANGES)
    assert f"at most {MAX_DOFS}" in text
    assert f"at most {MAX_NESTING} levels" in text
    assert f"at most {MAX_TEETH} teeth" in text
    assert f"gear numbers at most {MAX_GEAR_NUMBER}" in text
    assert f"at most {MAX_VALVES} intake" in text


# ----------------------------------------------------------------------------- limits


@pytest.mark.parametrize(
    ("value", "message"),
    [(1e21, f"±{LIMIT:g}"), (-1e21, f"±{LIMIT:g}"), (1e-21, f"at least {SMALLEST:g}")],
)
def test_magnitudes_no_machine_has_are_refused(value, message):
    (p,) = problems_of(chain({"type": "drag", "name": "d", "dof": "b", "viscous": abs(value)}))
    assert p.field == "component 'd' > viscous"
    assert message in p.message


def test_the_dof_limit_is_checked_on_the_raw_file_before_validation():
    gears = [
        {"number": n, "teeth_drive": 11, "teeth_driven": 38, "free": "driven", "free_inertia": 1}
        for n in range(1, MAX_DOFS + 1)
    ]
    doc = chain({"type": "gearbox", "name": "gb", "input_shaft": "a", "output_shaft": "b"})
    doc["component"][-1]["gear"] = gears  # also missing center_distance: never looked at
    start = time.perf_counter()
    (p,) = problems_of(doc)
    assert time.perf_counter() - start < 1.0
    assert p.field == "component"
    assert f"{MAX_DOFS + 2} degrees of freedom" in p.message
    assert count_dofs(doc["component"]) == MAX_DOFS + 2


def test_the_dof_limit_holds_for_models_made_in_python():
    dofs = [Inertia(name=f"i{k}", inertia=1.0) for k in range(MAX_DOFS + 1)]
    shaft = Shaft(name="s", upstream="i0", downstream="ground", stiffness=1.0)
    model = VehicleModel(name="big", components=(*dofs, shaft))
    (p,) = check_model(model)
    assert f"{MAX_DOFS + 1} degrees of freedom" in p.message


@pytest.mark.parametrize(("depth", "ok"), [(MAX_NESTING, True), (MAX_NESTING + 1, False)])
def test_the_nesting_limit(tmp_path, depth, ok):
    path = tmp_path / "deep.toml"
    path.write_text("x = " + "[" * (depth - 1) + "]" * (depth - 1) + "\n")
    if ok:
        read_toml(path)
    else:
        with pytest.raises(ModelError, match=f"deeper than {MAX_NESTING} levels"):
            read_toml(path)


def test_integers_beyond_what_python_converts_are_a_problem_of_the_file(tmp_path):
    path = tmp_path / "digits.toml"
    path.write_text("x = 1" + "0" * 5000 + "\n")
    with pytest.raises(ModelError, match="TOML value error") as info:
        read_toml(path)
    assert info.value.source == str(path)


# ----------------------------------------------------------------------------- self-connections

SELF = [
    (
        {"type": "shaft", "name": "e", "upstream": "a", "downstream": "a", "stiffness": 1},
        "downstream",
    ),
    (
        {"type": "backlash", "name": "e", "upstream": "b", "downstream": "b", "lash": 0.01}
        | {"stiffness": 1000},
        "downstream",
    ),
    (
        {"type": "clutch", "name": "e", "upstream": "a", "downstream": "a", "capacity": 100},
        "downstream",
    ),
    ({"type": "gear_pair", "name": "e", "drive": "a", "driven": "a", "ratio": 2.0}, "driven"),
    ({"type": "drag", "name": "e", "dof": "a", "relative_to": "a"}, "relative_to"),
    ({"type": "differential", "name": "e", "case": "a", "left": "b", "right": "b"}, "right"),
    (
        {"type": "gearbox", "name": "e", "input_shaft": "a", "output_shaft": "a", "mesh": "rigid"}
        | {"center_distance": 0.07}
        | {
            "gear": [
                {"number": 1, "teeth_drive": 11, "teeth_driven": 38, "free": "driven"}
                | {"free_inertia": 1e-3}
            ]
        },
        "output_shaft",
    ),
    (
        {"type": "vehicle", "name": "car", "mass": 1200, "rolling_radius": 0.3}
        | {"wheels": ["a", "a"]},
        "wheels[2]",
    ),
]


@pytest.mark.parametrize(("element", "field"), SELF, ids=[e["type"] for e, _ in SELF])
def test_an_element_from_a_node_to_itself_is_an_error(element, field):
    problems = problems_of(chain(element))
    name = element["name"]
    mine = [p for p in problems if p.field == f"component '{name}' > {field}"]
    assert len(mine) == 1, problems
    assert "itself" in mine[0].message or "listed twice" in mine[0].message


def test_a_shaft_from_ground_to_ground_is_an_error():
    problems = problems_of(
        chain(
            {"type": "shaft", "name": "g", "upstream": "ground", "downstream": "ground"}
            | {"stiffness": 1}
        )
    )
    assert [p.field for p in problems] == ["component 'g' > downstream"]


# ----------------------------------------------------------------------------- fields named


def _path(name):
    return resolve_model_path(name)


def _component(doc, name):
    return next(c for c in doc["component"] if c.get("name") == name)


@pytest.mark.parametrize(
    ("component", "change", "field", "value"),
    [
        ("engine", {"conrod": "30 mm"}, "component 'engine' > conrod", "30 mm"),
        ("engine", {"firing_order": [1, 2, 2, 4]}, "component 'engine' > firing_order", None),
        ("isolator", {"stop_drive": "-1 deg"}, "component 'isolator' > stop_drive", "-1 deg"),
        (
            "clutch",
            {"slip_speed": ["0 rpm", "0 rpm"], "friction_ratio": [1, 1]},
            "component 'clutch' > slip_speed[2]",
            "0 rpm",
        ),
        ("vehicle", {"tyre": "compliant"}, "component 'vehicle' > tyre_stiffness", None),
    ],
)
def test_cross_field_checks_name_their_field(component, change, field, value):
    doc = copy.deepcopy(read_toml(_path("compact-fwd")))
    target = _component(doc, component)
    target.update(change)
    (p,) = problems_of(doc, base_dir=_path("compact-fwd").parent)
    assert p.field == field
    assert p.value == value


def test_stage_order_and_gear_numbers_name_their_entry():
    doc = copy.deepcopy(read_toml(_path("compact-fwd")))
    _component(doc, "isolator")["stage"][2]["engage_drive"] = "2 deg"
    (p,) = problems_of(doc)
    assert p.field == "component 'isolator' > stage[3] > engage_drive"
    assert p.value == "2 deg"
    doc = copy.deepcopy(read_toml(_path("compact-fwd")))
    _component(doc, "gearbox")["gear"][3]["number"] = 2
    (p,) = problems_of(doc)
    assert p.field == "component 'gearbox' > gear[4] > number"
    assert p.value == 2


# ----------------------------------------------------------------------------- maneuvers


def test_a_maneuver_is_checked_against_the_gearbox_of_the_model():
    friswell = read_model("friswell-5")  # no gearbox
    with pytest.raises(ModelError) as info:
        check_gears(BUNDLED_MANEUVERS["shift-2-3"], friswell)
    assert info.value.source == "maneuver 'shift-2-3'"
    fields = [p.field for p in info.value.problems]
    assert fields == ["gear", "gear_schedule > value[1]", "gear_schedule > value[3]"]
    assert "the model has no gearbox" in info.value.problems[0].message
    check_gears(BUNDLED_MANEUVERS["shift-2-3"], read_model("compact-fwd"))


def test_simulate_refuses_a_gear_the_model_lacks_before_any_work():
    from torsionkit.nonlinear.timedomain.maneuvers import maneuver
    from torsionkit.nonlinear.timedomain.simulation import simulate

    path = DATA / "maneuvers" / "shift_into_gear_9.toml"
    man = maneuver(str(path))
    assert man.source == str(path)
    start = time.perf_counter()
    with pytest.raises(ModelError) as info:
        simulate(read_model("compact-fwd"), man)
    assert time.perf_counter() - start < 5.0
    (p,) = info.value.problems
    assert info.value.source == str(path)
    assert p.field == "gear_schedule > value[3]"
    assert p.value == 9


def test_a_study_refuses_a_maneuver_shifting_into_a_gear_the_variant_lacks(tmp_path):
    from torsionkit.studies.study import read_study

    (tmp_path / "shift-9.toml").write_text(
        (DATA / "maneuvers" / "shift_into_gear_9.toml").read_text(), encoding="utf-8"
    )
    study = tmp_path / "study.toml"
    study.write_text(
        'name = "s"\n[[variant]]\nname = "a"\nmodel = "compact-fwd"\n'
        '[[maneuver]]\nname = "shift-9.toml"\n',
        encoding="utf-8",
    )
    with pytest.raises(ModelError) as info:
        read_study(study)
    (p,) = info.value.problems
    assert p.field == f"maneuver[1] > name ({tmp_path / 'shift-9.toml'}: gear_schedule > value[3])"
    assert "gear 9 does not exist" in p.message
    assert "variant 'a'" in p.message
