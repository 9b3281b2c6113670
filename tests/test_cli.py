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
    ("unknown_type.toml", "component 'converter'", "torque_converter", "unknown component type"),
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
    ("deep_arrays.toml", "deep_arrays.toml", "", "nested deeper than 16 levels"),
    ("deep_tables.toml", "deep_tables.toml", "", "nested deeper than 16 levels"),
    ("huge_integer.toml", "component 'a' > inertia", "401 digits", "not a finite number"),
    (
        "overflowing_unit.toml",
        "component 'shaft_ab' > stiffness",
        "'1e999 N*m/rad'",
        "not a finite number",
    ),
    ("huge_inertia.toml", "component 'a' > inertia", "1e+308", "must lie within ±1e+20 kg·m²"),
    (
        "torque_as_stiffness.toml",
        "component 'shaft_ab' > stiffness",
        "'209.44 N*m'",
        "no angle in its denominator",
    ),
    ("millihertz_for_speed.toml", "slip_speed[2]", "'13333 mHz'", "ambiguous"),
    ("shaft_to_itself.toml", "component 'loop' > downstream", "'hub'", "upstream and downstream"),
    ("conrod_too_short.toml", "component 'engine' > conrod", "'30 mm'", "crank radius"),
    ("too_many_dofs.toml", "component", "5001", "at most 5000"),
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


def test_implausible_values_warn_and_strict_refuses(tmp_path):
    # A valid model with an implausible value: a warning naming the file, field, range and value,
    # exit 0; with --strict the same as an error, exit 2.
    path = Path(__file__).parent / "data" / "implausible" / "oscillating_mass_500_kg.toml"
    out = run("check", str(path))
    assert out.returncode == 0, out.stderr
    assert "1 warning" in out.stdout
    (line,) = out.stderr.splitlines()
    assert line.startswith(f"{path}: warning: component 'engine' > oscillating_mass: ")
    assert "0.02-50 kg" in line
    assert "'500 kg'" in line
    data = json.loads(run("check", str(path), "--json").stdout)
    assert data["ok"]
    assert [w["field"] for w in data["models"][0]["warnings"]] == [
        "component 'engine' > oscillating_mass"
    ]
    out = run("check", str(path), "--strict")
    assert out.returncode == 2
    assert "Traceback" not in out.stderr
    assert "1 problem found" in out.stderr
    assert "component 'engine' > oscillating_mass" in out.stderr
    assert "'500 kg'" in out.stderr


DRAG_WARNING = (
    "warning: component 'vehicle' > drag_area: outside the plausible range of a drag area, "
    "0.01-30 m² (docs/model-format.md, plausibility) (got '45 m^2')"  # as written in the file
)


def _large_drag_area(folder: Path) -> Path:
    """Write compact-fwd with a drag area of 45 m² (plausible: 0.01-30 m²), valid otherwise."""
    text = BUNDLED["compact-fwd"].file.read_text(encoding="utf-8")
    assert 'drag_area = "0.62 m^2"' in text
    path = folder / "large-drag.toml"
    path.write_text(text.replace('drag_area = "0.62 m^2"', 'drag_area = "45 m^2"'), "utf-8")
    return path


@pytest.mark.parametrize(
    "argv",
    [
        ["info"],
        ["modes", "--op", "drive-3"],
        [
            "bode",
            "--op",
            "drive-3",
            "--input",
            "engine",
            "--response",
            "input_shaft",
            "--points",
            "5",
        ],
        ["campbell", "--gears", "3", "--rpm", "1000:2000:3"],
        ["orders", "--linear", "--op", "drive-3", "--rpm", "1000:2000:3"],
        ["engine", "--rpm", "2000"],
        ["hb", "--op", "drive-3", "--rpm", "1500:1600", "--harmonics", "4", "--points", "5"],
        ["simulate", "--maneuver", "coast-idle-3", "--duration", "0.02", "--no-progress", "-o"],
    ],
    ids=lambda argv: argv[0],
)
def test_every_verb_prints_a_plausibility_warning_once_as_check_does(tmp_path, capsys, argv):
    # The one-line style of `check` (file: warning: field: what (got value)) on stderr, once,
    # not Python's "file:0: PlausibilityWarning: ..." format.
    from torsionkit.cli.main import main

    model = _large_drag_area(tmp_path)
    argv = [argv[0], str(model), *argv[1:]] + ([str(tmp_path / "run")] if argv[-1] == "-o" else [])
    assert main(argv) in (0, 3)  # 3: a harmonic-balance sweep with gaps
    err = capsys.readouterr().err
    warned = [line for line in err.splitlines() if "warning" in line.lower()]
    assert warned == [f"{model}: {DRAG_WARNING}"]


def test_a_study_prints_each_plausibility_warning_once_over_its_variants_and_workers(tmp_path):
    # Two variants of one implausible model, read by the study's checks, by the runner and by the
    # forked worker that simulates: one line.
    _large_drag_area(tmp_path)
    study = tmp_path / "study.toml"
    study.write_text(
        'name = "warned"\nspeed_range = ["1500 rpm", "2600 rpm"]\nspeed_points = 5\n'
        'operating_points = ["drive-3"]\ncampbell_gears = [3]\nverify_flagged = false\n'
        "[flagged_harmonic_balance]\nenabled = false\n"
        '[[variant]]\nname = "a"\nmodel = "large-drag.toml"\n'
        '[[variant]]\nname = "b"\nmodel = "large-drag.toml"\n'
        '[[maneuver]]\nname = "coast-idle-3"\nduration = "0.02 s"\n',
        encoding="utf-8",
    )
    out = subprocess.run(
        [sys.executable, "-m", "torsionkit", "report", "study.toml", "-o", "out", "--quiet"],
        capture_output=True,
        text=True,
        check=False,
        cwd=tmp_path,
    )
    assert out.returncode == 0, out.stderr
    warned = [line for line in out.stderr.splitlines() if "warning" in line.lower()]
    assert warned == [f"large-drag.toml: {DRAG_WARNING}"]


def test_a_file_too_large_is_refused_before_parsing(tmp_path):
    # 316,607 inertias (about 50 MB): refused by its size at once, not parsed or assembled.
    path = tmp_path / "huge.toml"
    line = '[[component]]\ntype = "inertia"\nname = "inertia_{:06d}"\ninertia = 1.0e-3\n\n'
    with path.open("w") as f:
        f.write('name = "huge"\n' + "".join(line.format(k) for k in range(316_607)))
    assert path.stat().st_size > 16 * 2**20
    out = run("check", str(path))
    assert out.returncode == 2
    assert "Traceback" not in out.stderr
    assert f"{path}: the file is larger than 16 MiB" in out.stderr


@pytest.mark.parametrize(
    ("name", "field", "value"),
    [
        ("bad_clutch.toml", "initial_speed", "40 Hz"),
        ("bad_times.toml", "request", "0.5 s"),
        ("shift_into_gear_9.toml", "gear_schedule > value[3]", "gear 9 does not exist"),
        ("clutch_open_at_start.toml", "clutch > value[1]", "clamped (1) at t = 0"),
        ("gear_zero.toml", "gear", "a gear is a gear number"),
        ("infinite_duration.toml", "duration", "not a finite number"),
    ],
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


BAD_STUDIES = Path(__file__).parent / "data" / "bad-studies"

# Each broken study: (file, field path, value fragment, message fragment).
STUDY_CORPUS = [
    ("negative_seed.toml", "sweep > seed", "(got -1)", "greater than or equal to 0"),
    ("variant_name_with_slash.toml", "variant[1] > name", "'baseline/2024'", "file names"),
    ("reversed_speed_range.toml", "speed_range[2]", "'800 rpm'", "must be increasing"),
    ("infinite_speed_range.toml", "speed_range[2]", "'1e999 rpm'", "not a finite number"),
    ("hertz_engine_speed.toml", "engine_speed", "'33 Hz'", "ambiguous"),
    ("negative_speed_points.toml", "speed_points", "(got -5)", "greater than or equal to 5"),
    ("zero_harmonics.toml", "harmonic_balance[1] > harmonics", "(got 0)", "greater than or equal"),
    ("campbell_gear_9.toml", "campbell_gears[1]", "(got 9)", "gear 9 does not exist"),
    ("operating_point_gear_7.toml", "operating_points[2]", "(got 7)", "gear 7 does not exist"),
    ("maneuver_in_a_folder.toml", "maneuver[1] > name", "'maneuvers/shift-3-4.toml'", "'/'"),
    ("infinite_flag_amplification.toml", "flag_amplification", "(got inf)", "finite number"),
    ("grid_too_large.toml", "sweep > parameter", "1000000000 cases", "at most 1000000"),
    ("negative_target_order.toml", "target[1] > order", "(got -2)", "greater than 0"),
    ("nan_validation_order.toml", "validation[1] > orders[2]", "(got nan)", "finite number"),
    ("deep_nesting.toml", "", "", "nested deeper than 16 levels"),  # the whole file
]


@pytest.mark.parametrize(("name", "field", "value", "message"), STUDY_CORPUS)
def test_bad_study_corpus(tmp_path, capsys, name, field, value, message):
    # `torsionkit report STUDY -o DIR` as the command line runs it (in this process: the report
    # verb's imports once): exit 2 before any analysis, one problem naming the file, the field
    # and the value, nothing written.
    from torsionkit.cli.main import main

    path = BAD_STUDIES / name
    assert main(["report", str(path), "-o", str(tmp_path / "report")]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert "internal error" not in err
    assert "1 problem found" in err
    (line,) = [ln for ln in err.splitlines() if "problem found" not in ln]
    assert line.startswith(f"{path}: {field}")
    assert value in line
    assert message in line
    assert not (tmp_path / "report").exists()


def test_every_bad_study_is_tested():
    assert {p.name for p in BAD_STUDIES.iterdir()} == {c[0] for c in STUDY_CORPUS}


def test_a_bad_study_exits_2_from_the_shell(tmp_path):
    path = BAD_STUDIES / "variant_name_with_slash.toml"
    out = run("report", str(path), "-o", str(tmp_path / "report"))
    assert out.returncode == 2
    assert "Traceback" not in out.stderr
    assert f"{path}: variant[1] > name" in out.stderr
    assert not (tmp_path / "report").exists()
