"""The command line as a user runs it: verbs, JSON, and the bad-input corpus."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from torsionkit.datasets import BUNDLED

BAD = Path(__file__).parent / "data" / "bad"


def run(*args):
    return subprocess.run(
        [sys.executable, "-m", "torsionkit", *args], capture_output=True, text=True, check=False
    )


def test_version_and_help():
    out = run("--version")
    assert out.returncode == 0
    assert out.stdout.startswith("torsionkit ")
    out = run("--help")
    assert out.returncode == 0
    for verb in ("info", "check", "examples"):
        assert f"torsionkit {verb}" in out.stdout  # an example per verb


def test_examples_lists_bundled():
    out = run("examples", "--json")
    assert out.returncode == 0
    names = [e["name"] for e in json.loads(out.stdout)]
    assert names == list(BUNDLED)
    assert all(e["source"] and e["license"] for e in json.loads(out.stdout))


def test_check_every_bundled_model():
    out = run("check", *BUNDLED)
    assert out.returncode == 0, out.stderr
    assert out.stdout.count(": ok") == len(BUNDLED)


def test_info_text_and_json():
    out = run("info", "compact-fwd")
    assert out.returncode == 0
    assert "gear       3" in out.stdout
    assert "isolator" in out.stdout
    assert "N·m/rad" in out.stdout
    out = run("info", "compact-fwd", "--gear", "neutral", "--mounts", "fixed", "--json")
    data = json.loads(out.stdout)
    assert data["gear"] == "neutral"
    assert data["mounts"] == "fixed"
    assert "housing" not in data["coordinates"]
    names = {d["name"] for d in data["dofs"]}
    assert {"engine", "hub", "input_shaft", "gear1.free", "vehicle"} <= names


# Each broken file: (file, field path fragment, value fragment, message fragment).
CORPUS = [
    ("syntax_error.toml", "TOML syntax error", "line 5", "column"),
    ("unknown_type.toml", "component 'dmf'", "dual_mass_flywheel", "unknown component type"),
    ("missing_field.toml", "component 'shaft_ab' > stiffness", "", "required field is missing"),
    ("wrong_dimension.toml", "component 'shaft_ab' > stiffness", "'5 kg'", "not a rotational"),
    ("negative_inertia.toml", "component 'a' > inertia", "-0.1 kg*m^2", "must be ≥ 0"),
    ("massless_loop.toml", "node_a, node_b", "", "no inertia"),
    ("stage_order.toml", "component 'isolator'", "3 deg", "engages before stage 2"),
    ("gear_on_missing_shaft.toml", "output_shaft", "countershaft", "no DOF of that name"),
    ("duplicate_names.toml", "component 'hub' > name", "'hub'", "duplicate name"),
    ("unknown_field.toml", "component 'shaft_a' > stifness", "", "did you mean 'stiffness'"),
    ("hz_for_speed.toml", "slip_speed[2]", "50 Hz", "ambiguous"),
    ("unknown_gear.toml", "gear", "7", "no such gear"),
    ("valve_closes_before_open.toml", "valves", "-10 deg", "closes before it opens"),
    ("binary.toml", "binary.toml", "", "not a UTF-8 text file"),
]


@pytest.mark.parametrize(("name", "field", "value", "message"), CORPUS)
@pytest.mark.parametrize("verb", ["check", "info"])
def test_bad_input_corpus(verb, name, field, value, message):
    path = BAD / name
    out = run(verb, str(path))
    assert out.returncode == 2
    assert "Traceback" not in out.stderr
    assert "1 problem found" in out.stderr
    problem = [ln for ln in out.stderr.splitlines() if "problem found" not in ln]
    assert len(problem) == 1
    line = problem[0]
    assert str(path) in line
    assert field in line
    assert value in line
    assert message in line


def test_every_corpus_file_is_tested():
    assert {p.name for p in BAD.iterdir()} == {c[0] for c in CORPUS}


def test_unknown_bundled_name():
    out = run("info", "compact-fwdd")
    assert out.returncode == 2
    assert "Traceback" not in out.stderr
    assert "compact-fwdd" in out.stderr
    assert "bundled: compact-fwd" in out.stderr


def test_check_json_lists_all_problems(tmp_path):
    bad = tmp_path / "two.toml"
    bad.write_text(
        'name = "two"\n[[component]]\ntype = "inertia"\nname = "a"\ninertia = -1\n'
        '[[component]]\ntype = "shaft"\nname = "s"\nupstream = "a"\ndownstream = "ground"\n'
        'stiffness = "5 kg"\n'
    )
    out = run("check", str(bad), "--json")
    assert out.returncode == 2
    data = json.loads(out.stdout)
    fields = [p["field"] for p in data["models"][0]["problems"]]
    assert fields == ["component 'a' > inertia", "component 's' > stiffness"]


def test_bad_arguments_exit_2():
    out = run("info", "compact-fwd", "--gear", "9")
    assert out.returncode == 2
    assert "gear 9 does not exist" in out.stderr
    out = run("info")
    assert out.returncode == 2
    assert "Traceback" not in out.stderr


@pytest.mark.parametrize(
    ("name", "field", "value"),
    [("bad_clutch.toml", "initial_speed", "40 Hz"), ("bad_times.toml", "request", "0.5 s")],
)
def test_bad_maneuver_files(tmp_path, name, field, value):
    # A malformed maneuver file: exit 2, the file, the field and the value named, no traceback,
    # nothing written.
    path = Path(__file__).parent / "data" / "maneuvers" / name
    out = run("simulate", "compact-fwd", "--maneuver", str(path), "-o", str(tmp_path / "run"))
    assert out.returncode == 2
    assert "Traceback" not in out.stderr
    assert str(path) in out.stderr
    assert field in out.stderr
    assert value in out.stderr
    assert not (tmp_path / "run").exists()


def test_maneuver_file_reads_as_the_table_says():
    from torsionkit.nonlinear.timedomain.maneuvers import RPM, maneuver

    man = maneuver(str(Path(__file__).parent / "data" / "maneuvers" / "shift-3-4.toml"))
    assert man.gear == 3
    assert man.initial_speed == pytest.approx(3500 * RPM)
    assert man.gear_at(0.75) == "neutral"
    assert man.gear_at(0.8) == 4
    assert man.clutch_at(0.6) == pytest.approx(0.5)
    assert man.request(1.45) == pytest.approx(0.25)
    assert man.shifts
