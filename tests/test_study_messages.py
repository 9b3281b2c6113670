"""Messages of model, study and maneuver files.

Every problem at once, 1-based paths, values as written, maneuver files referred to by name.
"""

import subprocess
import sys
from pathlib import Path

import pytest

from torsionkit.errors import ModelError
from torsionkit.studies.study import read_study, resolve
from torsionkit.toolkit.modelfile import model_from_dict, read_model_checked

DATA = Path(__file__).parent / "data"

TIPIN = """\
name = "tipin-3"
gear = 3
initial_speed = "1500 rpm"
duration = "1 s"

[request]
time = ["0 s", "0.4 s", "0.5 s"]
value = [0.0, 0.0, 0.8]

[[phase]]
name = "tip-in"
start = "0.4 s"
"""

# Three independent problems of three kinds: a bound (field), a unit of the wrong dimension
# (field), and a reference to no DOF (a check across components, found after field validation).
THREE_PROBLEMS = """\
name = "three"
mounts = "fixed"

[[component]]
type = "inertia"
name = "a"
inertia = "-0.1 kg*m**2"

[[component]]
type = "inertia"
name = "b"
inertia = 0.2

[[component]]
type = "shaft"
name = "s"
upstream = "a"
downstream = "nowhere"
stiffness = "12000 N*m/rad"

[[component]]
type = "shaft"
name = "s2"
upstream = "a"
downstream = "b"
stiffness = "12 kg"
"""

ISOLATOR = """\
name = "iso"
mounts = "fixed"

[[component]]
type = "inertia"
name = "a"
inertia = 0.1

[[component]]
type = "inertia"
name = "b"
inertia = 0.1

[[component]]
type = "isolator"
name = "isolator"
upstream = "a"
downstream = "b"
stop_drive = "STOP"
stop_coast = "-8.0 deg"
stop_stiffness = "50000 N*m/rad"

  [[component.stage]]
  stiffness = "0.60 N*m/deg"
  engage_drive = "0 deg"
  engage_coast = "0 deg"
"""


def _study(tmp_path: Path, body: str) -> Path:
    path = tmp_path / "study.toml"
    path.write_text('name = "s"\n' + body, encoding="utf-8")
    return path


def test_a_maneuver_file_is_found_by_its_name_like_a_bundled_one(tmp_path):
    (tmp_path / "tipin-3.toml").write_text(TIPIN, encoding="utf-8")
    path = _study(
        tmp_path,
        '[[variant]]\nname = "a"\nmodel = "compact-fwd"\n'
        '[[maneuver]]\nname = "tipin-3"\n'
        '[[maneuver]]\nname = "coast-idle-3"\n'
        "[[target]]\nname = 't'\nmetric = 'rattle_index'\nmaneuver = 'tipin-3.toml'\n"
        "element = 'gear2.mesh'\nmaximum = '1 W'\n",
    )
    study, folder = read_study(path)
    # the name as written, without the file's suffix (figure titles: "Maneuver tipin-3")
    assert [m.name for m in study.maneuver] == ["tipin-3", "coast-idle-3"]
    # a target naming the file by its file name names the same maneuver
    assert study.target[0].maneuver == "tipin-3"
    assert resolve("tipin-3", folder) == str(tmp_path / "tipin-3.toml")
    assert resolve("coast-idle-3", folder) == "coast-idle-3"  # bundled


def test_a_maneuver_by_a_name_nothing_has_says_where_it_was_looked_for(tmp_path):
    path = _study(
        tmp_path, '[[variant]]\nname = "a"\nmodel = "compact-fwd"\n[[maneuver]]\nname = "tipin-9"\n'
    )
    with pytest.raises(ModelError) as info:
        read_study(path)
    (p,) = info.value.problems
    assert p.field == "maneuver"
    assert p.value == "tipin-9"
    assert "no file tipin-9.toml next to the study" in p.message
    assert "coast-idle-3" in p.message  # the bundled ones listed


def test_study_paths_count_list_entries_from_1(tmp_path):
    # the second variant repeats a name, the second target has a limit in a wrong unit
    path = _study(
        tmp_path,
        '[[variant]]\nname = "a"\nmodel = "compact-fwd"\n'
        '[[variant]]\nname = "a"\nmodel = "compact-fwd"\n',
    )
    with pytest.raises(ModelError) as info:
        read_study(path)
    (p,) = info.value.problems
    assert p.field == "variant[2] > name"
    target = "[[target]]\nname = '{}'\nmetric = 'rattle_index'\nmaneuver = 'coast-idle-3'\n"
    target += "element = 'gear2.mesh'\nmaximum = '{}'\n"
    path = _study(
        tmp_path,
        '[[variant]]\nname = "a"\nmodel = "compact-fwd"\n'
        + target.format("t1", "1 W")
        + target.format("t2", "1 kg"),
    )
    with pytest.raises(ModelError) as info:
        read_study(path)
    (p,) = info.value.problems
    assert p.field == "target[2] > maximum"
    assert p.value == "1 kg"


def test_model_file_reports_field_errors_and_checks_across_components_at_once(tmp_path):
    path = tmp_path / "three.toml"
    path.write_text(THREE_PROBLEMS, encoding="utf-8")
    with pytest.raises(ModelError) as info:
        read_model_checked(path)
    found = {(p.field, p.value) for p in info.value.problems}
    assert found == {
        ("component 'a' > inertia", "-0.1 kg*m**2"),
        ("component 's2' > stiffness", "12 kg"),
        ("component 's' > downstream", "nowhere"),
    }


def test_check_prints_all_three_problems_and_exits_2(tmp_path):
    # as a user runs it on a file of their own
    path = tmp_path / "three.toml"
    path.write_text(THREE_PROBLEMS, encoding="utf-8")
    out = subprocess.run(
        [sys.executable, "-m", "torsionkit", "check", str(path)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert out.returncode == 2
    assert "Traceback" not in out.stderr
    lines = out.stderr.splitlines()
    assert lines[0] == f"{path}: 3 problems found"
    assert f"{path}: component 'a' > inertia: must be ≥ 0 kg·m² (got '-0.1 kg*m**2')" in lines
    assert any(ln.startswith(f"{path}: component 's2' > stiffness: unit 'kg'") for ln in lines)
    assert f"{path}: component 's' > downstream: no DOF of that name" in out.stderr


def test_a_failed_component_does_not_make_its_neighbours_look_unconnected():
    # 'b' is connected by the shaft whose stiffness is bad: no "not connected" for 'b', no
    # unknown DOF for the shaft that names the failed inertia 'a'
    data = {
        "name": "x",
        "mounts": "fixed",
        "component": [
            {"type": "inertia", "name": "a", "inertia": -1.0},
            {"type": "inertia", "name": "b", "inertia": 0.1},
            {"type": "inertia", "name": "c", "inertia": 0.1},
            {"type": "shaft", "name": "ab", "upstream": "a", "downstream": "b", "stiffness": 1e3},
            {"type": "shaft", "name": "bc", "upstream": "b", "downstream": "c", "stiffness": "x"},
        ],
    }
    with pytest.raises(ModelError) as info:
        model_from_dict(data)
    assert [p.field for p in info.value.problems] == [
        "component 'a' > inertia",
        "component 'bc' > stiffness",
    ]


@pytest.mark.parametrize(
    ("stop", "shown"), [("-12 deg", "'-12 deg'"), ("-0.2 rad", "'-0.2 rad'"), ("-0.2", "-0.2")]
)
def test_a_value_checked_across_fields_is_echoed_as_written(tmp_path, stop, shown):
    value = f'"{stop}"' if " " in stop else stop
    path = tmp_path / "iso.toml"
    path.write_text(ISOLATOR.replace('"STOP"', value), encoding="utf-8")
    with pytest.raises(ModelError) as info:
        read_model_checked(path)
    (p,) = info.value.problems
    assert p.field == "component 'isolator' > stop_drive"
    line = p.format()
    assert line.endswith(f"(got {shown})")
    assert line.count("(got") == 1  # not also the value in radians
    assert "0.2094" not in line  # 12 deg in rad


def test_a_plausibility_warning_echoes_the_value_as_written(tmp_path):
    # written in grams: echoed so, not in the range's unit (kg)
    text = (DATA / "implausible" / "oscillating_mass_500_kg.toml").read_text(encoding="utf-8")
    path = tmp_path / "grams.toml"
    path.write_text(text.replace('"500 kg"', '"500000 g"'), encoding="utf-8")
    _, found = read_model_checked(path)
    (p,) = found
    assert p.field == "component 'engine' > oscillating_mass"
    assert p.value == "500000 g"


def test_a_study_reports_field_errors_with_unreadable_models_and_unknown_maneuvers(tmp_path):
    # three problems of three kinds in one study: a field (harmonics 0), a variant's model
    # with a field error of its own, a maneuver that is neither next to the study nor bundled
    (tmp_path / "three.toml").write_text(THREE_PROBLEMS, encoding="utf-8")
    path = _study(
        tmp_path,
        '[[variant]]\nname = "a"\nmodel = "three"\n'
        '[[maneuver]]\nname = "tipin-9"\n'
        '[[harmonic_balance]]\nop = "coast-3"\nharmonics = 0\n',
    )
    with pytest.raises(ModelError) as info:
        read_study(path)
    fields = [p.field for p in info.value.problems]
    assert fields[0] == "harmonic_balance[1] > harmonics"
    assert fields.count("variant[1] > model") == 3  # each of the model's problems
    assert "maneuver[1] > name" in fields
    model = [p for p in info.value.problems if p.field == "variant[1] > model"]
    assert any("'-0.1 kg*m**2'" in p.message for p in model)


def test_check_reads_study_and_maneuver_files_too(tmp_path):
    # as a user runs it: a maneuver file of their own, and a study with problems of three kinds
    (tmp_path / "tipin-3.toml").write_text(TIPIN, encoding="utf-8")
    (tmp_path / "three.toml").write_text(THREE_PROBLEMS, encoding="utf-8")
    study = _study(
        tmp_path,
        '[[variant]]\nname = "a"\nmodel = "three"\n'
        '[[maneuver]]\nname = "tipin-9"\n'
        '[[harmonic_balance]]\nop = "coast-3"\nharmonics = 0\n',
    )
    out = subprocess.run(
        [sys.executable, "-m", "torsionkit", "check", "tipin-3.toml", str(study)],
        capture_output=True,
        text=True,
        check=False,
        cwd=tmp_path,
    )
    assert out.returncode == 2
    assert "Traceback" not in out.stderr
    assert "tipin-3.toml: ok (maneuver tipin-3)" in out.stdout
    lines = out.stderr.splitlines()
    assert lines[0] == f"{study}: 5 problems found"
    assert sum(ln.startswith(f"{study}: variant[1] > model: cannot be read") for ln in lines) == 3
    assert any(ln.startswith(f"{study}: harmonic_balance[1] > harmonics") for ln in lines)
    assert any(ln.startswith(f"{study}: maneuver[1] > name: no file tipin-9.toml") for ln in lines)
