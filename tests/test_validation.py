"""Isolator identification, model-vs-test validation, the bundled test data and their CLI verbs."""

import json
import math
import subprocess
import sys
import warnings

import numpy as np
import pytest

from torsionkit.datasets.bundled_tests import BUNDLED_TESTS, generate
from torsionkit.datasets.identification import identify_isolator
from torsionkit.datasets.readers import read_test_data
from torsionkit.datasets.synthetic import torsion_curve
from torsionkit.datasets.validation import Tolerances, validate
from torsionkit.errors import ConfigurationError, DataError
from torsionkit.toolkit import read_model

DEG = math.pi / 180
RPM = math.pi / 30


def run(*args):
    return subprocess.run(
        [sys.executable, "-m", "torsionkit", *args], capture_output=True, text=True, check=False
    )


def _isolator(name):
    return next(c for c in read_model(name).components if getattr(c, "type", "") == "isolator")


def _side_stages(isolator):
    """(side, angle, stiffness, loop width) of every stage on each side it acts on."""
    out = []
    for s in isolator.stages:
        if s.engage_drive is not None:
            out.append(("drive", s.engage_drive, s.stiffness, s.hysteresis))
        if s.engage_coast is not None:
            out.append(("coast", s.engage_coast, s.stiffness, s.hysteresis))
    return sorted(out, key=lambda x: (x[0], abs(x[1])))


# ------------------------------------------------------------------------------ identification
@pytest.mark.parametrize("model", ["compact-fwd", "compact-fwd-modified"])
def test_identification_recovers_the_stages_from_a_noisy_curve(model):
    iso = _isolator(model)
    data = torsion_curve(iso, 14 * DEG, -9 * DEG, 4000, noise=0.1, seed=7)
    fit = identify_isolator(data)
    found = sorted(
        ((s.side, s.angle, s.stiffness, s.hysteresis) for s in fit.stages),
        key=lambda x: (x[0], abs(x[1])),
    )
    truth = _side_stages(iso)
    assert [f[0] for f in found] == [t[0] for t in truth]
    for (_, angle, k, h), (_, angle0, k0, h0) in zip(found, truth, strict=True):
        # Identification targets: stiffness within 2 %, engagement angles within 0.1 deg, loop
        # widths within 5 % (0.1 N·m torque noise, 4000 samples: the fit's own scatter is
        # several times smaller)
        assert k == pytest.approx(k0, rel=0.02)
        assert abs(angle - angle0) < 0.1 * DEG
        assert h == pytest.approx(h0, rel=0.05)
    assert fit.stops_identified == (True, True)
    assert fit.stop_drive == pytest.approx(iso.stop_drive, abs=0.1 * DEG)
    assert fit.stop_coast == pytest.approx(iso.stop_coast, abs=0.1 * DEG)
    assert fit.stop_stiffness == pytest.approx(iso.stop_stiffness, rel=0.02)
    # residuals are the noise: 0.1 N·m within its sampling scatter
    for rms in fit.residual_rms.values():
        assert rms == pytest.approx(0.1, rel=0.1)


def test_identified_block_is_a_valid_model_file_isolator(tmp_path):
    import tomllib

    iso = _isolator("compact-fwd")
    fit = identify_isolator(torsion_curve(iso, 14 * DEG, -9 * DEG, 4000, noise=0.1, seed=8))
    block = tomllib.loads(fit.to_toml())["component"][0]
    source = BUNDLED_TESTS["compact-fwd-torsion-curve"].file.parents[1] / "vehicles"
    text = (source / "compact-fwd.toml").read_text(encoding="utf-8")
    model = tomllib.loads(text)
    model["component"] = [block if c.get("type") == "isolator" else c for c in model["component"]]
    import tomli_w

    path = tmp_path / "identified.toml"
    path.write_text(tomli_w.dumps(model), encoding="utf-8")
    rebuilt = _isolator(str(path))
    # paired into the model's three stages: pre-damper both sides, stage 2 drive, main damper
    assert len(rebuilt.stages) == 3
    assert rebuilt.stages[0].engage_drive == pytest.approx(0.0, abs=0.05 * DEG)
    assert rebuilt.stages[0].engage_coast == pytest.approx(0.0, abs=0.05 * DEG)
    assert rebuilt.stages[1].engage_coast is None
    assert rebuilt.stages[2].stiffness == pytest.approx(iso.stages[2].stiffness, rel=0.02)


def test_identification_without_stops_in_the_data_says_so():
    iso = _isolator("compact-fwd")
    fit = identify_isolator(torsion_curve(iso, 11 * DEG, -7 * DEG, 3000, noise=0.1, seed=9))
    assert fit.stops_identified == (False, False)
    assert fit.stop_drive > 11 * DEG
    assert fit.stop_coast < -7 * DEG
    assert any("beyond" in n for n in fit.notes)
    assert "beyond the measured range" in fit.to_toml()


# ---------------------------------------------------------------------------------- validation
def test_tolerances_parse_units_and_reject_unknown_keys():
    tol = Tolerances.parse(["peak_speed=50 rpm", "amplitude_db=3", "torque_rms=2 N*m"])
    assert tol.peak_speed == pytest.approx(50 * RPM, rel=1e-15)
    assert tol.amplitude_db == 3.0
    with pytest.raises(ConfigurationError, match="KEY one of"):
        Tolerances.parse(["amplitude=3"])
    with pytest.raises(ConfigurationError, match="peak_speed"):
        Tolerances.parse(["peak_speed=3 kg"])


@pytest.mark.parametrize(
    "item", ["amplitude_db=-3", "amplitude_db=0", "peak_speed=-50 rpm", "frf_db=inf", "frf_db=nan"]
)
def test_tolerances_must_be_positive_and_finite(item):
    with pytest.raises(ConfigurationError) as info:
        Tolerances.parse([item])
    assert f"tolerance {item!r}" in str(info.value)


def test_tolerances_refuse_a_key_given_twice_and_bad_values_in_code():
    with pytest.raises(ConfigurationError, match="amplitude_db is given twice"):
        Tolerances.parse(["amplitude_db=3", "amplitude_db=4"])
    for value in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(ConfigurationError, match="tolerance resonance: must be a positive"):
            Tolerances(resonance=value)


def test_cli_validate_refuses_a_negative_tolerance_naming_option_and_value():
    out = run("validate", "compact-fwd", "--test", "mwm-fig31", "--tol", "amplitude_db=-3")
    assert out.returncode == 2
    assert "Traceback" not in out.stderr
    assert "--tol: tolerance 'amplitude_db=-3': must be positive" in out.stderr


@pytest.mark.parametrize(
    ("lines", "where"),
    [
        # no operating point: the model's isolator has none to be linearized at
        ("# signal: crank_torque\n# amplitude: peak\n", "metadata 'op'"),
        ("# signal: crank_torque\n# amplitude: peak\n# op: nonsense\n", "metadata 'op'"),
        ("# signal: nothing_torque\n# amplitude: peak\n# op: drive-3\n", "metadata 'signal'"),
        # zero amplitudes: no ratio in dB anywhere
        (
            "# signal: isolator_torque\n# amplitude: peak\n# op: drive-3\n",
            "isolator_torque order 2 > amplitude: no common speed bin",
        ),
    ],
)
def test_order_cut_metadata_the_model_cannot_follow_names_the_file(tmp_path, lines, where):
    path = tmp_path / "cut.csv"
    scale = 0 if "isolator_torque" in lines else 1
    rows = "".join(f"{1000 + 100 * k},2,{scale * (1 + k)}\n" for k in range(4))
    path.write_text(lines + "speed [rpm],order,amplitude [N*m]\n" + rows)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        with pytest.raises(DataError) as info:
            validate("compact-fwd", read_test_data(path))
    assert f"{path}: " in str(info.value)
    assert where in str(info.value)


def test_frf_of_zero_magnitude_is_refused_naming_the_sample(tmp_path):
    path = tmp_path / "frf.csv"
    path.write_text(
        "# input: engine\n# output: input_shaft.speed\n# op: drive-3\n"
        "frequency [Hz],real,imag\n10,1,0\n20,0,0\n30,1,0\n"
    )
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        with pytest.raises(DataError, match=r"column 'frequency' sample 1: the test's FRF is zero"):
            validate("compact-fwd", read_test_data(path))


def test_order_cut_validation_equals_a_direct_comparison():
    from torsionkit.datasets import BUNDLED, read_mwm_vibratory_torque
    from torsionkit.linear import linearize
    from torsionkit.linear.orders import engine_harmonics, order_response

    model = read_model("mwm-6cyl")
    result = validate(model, read_test_data(BUNDLED_TESTS["mwm-fig31"].file))
    metrics = {m.metric: m for m in result.metrics}
    # the second method: the linear order response evaluated here, compared by hand
    speed, torque = read_mwm_vibratory_torque(31)
    harmonics = engine_harmonics(model, BUNDLED["mwm-6cyl"].file.parent)
    ours = order_response(linearize(model, None), harmonics, speed, ["throw6-flywheel"])
    ours = ours.order_sum("throw6-flywheel")
    db = 20 * np.log10(ours / torque)
    assert metrics["amplitude_db"].value == pytest.approx(np.sqrt(np.mean(db**2)), rel=1e-9)
    k, kt = int(np.argmax(ours)), int(np.argmax(torque))
    assert metrics["peak_speed"].value == pytest.approx((speed[k] - speed[kt]) / RPM, rel=1e-9)
    assert metrics["peak_amplitude"].value == pytest.approx(ours[k] / torque[kt] - 1, rel=1e-9)
    # and the published agreement (peak, its speed, median) holds through this path: peak within 5 %
    assert abs(metrics["peak_amplitude"].value) < 0.05
    assert result.passed


def test_torsion_curve_tells_the_isolator_designs_apart():
    data = read_test_data(BUNDLED_TESTS["compact-fwd-torsion-curve"].file)
    same = validate(read_model("compact-fwd"), data)
    other = validate(read_model("compact-fwd-modified"), data)
    # the data are compact-fwd's law plus 0.1 N·m noise: the RMS error is the noise
    assert same.passed
    assert all(m.value == pytest.approx(0.1, rel=0.1) for m in same.metrics)
    # the modified design's coast-side stage 2 (from -2 deg) is far off
    assert not other.passed
    assert all(m.value > 5.0 for m in other.metrics)


def test_frf_validation_against_the_synthetic_frf():
    data = read_test_data(BUNDLED_TESTS["compact-fwd-frf-drive-3"].file)
    result = validate(read_model("compact-fwd"), data)
    metrics = {m.metric: m.value for m in result.metrics}
    # 2 % multiplicative noise: the RMS of 20·log10(1 + 0.02·n) is 0.17 dB
    assert metrics["frf_db"] == pytest.approx(20 * math.log10(1.02), rel=0.15)
    assert metrics["resonance"] == pytest.approx(0.0, abs=0.01)


def test_time_history_validation_of_the_bundled_runup(tmp_path):
    data = read_test_data(BUNDLED_TESTS["compact-fwd-runup-3"].file)
    assert data.synthetic
    result = validate(read_model("compact-fwd"), data, orders=(2.0,))
    metrics = {(m.item, m.metric): m.value for m in result.metrics}
    # same model, sensor effects only: the mean speeds agree to the encoder's resolution and
    # the order-2 cuts within the noise of the edge timing (a few tenths of a dB)
    assert metrics[("engine_speed mean", "mean_speed")] < 1e-3
    assert metrics[("engine_speed order 2", "amplitude_db")] < 0.3
    assert metrics[("input_shaft_speed order 2", "amplitude_db")] < 0.3
    assert result.passed
    assert any("synthetic" in n for n in result.notes)
    from torsionkit.cli.testdata import write_validation

    folder = write_validation(result, tmp_path / "val")
    assert {p.name for p in folder.iterdir()} == {
        "metrics.csv",
        "summary.json",
        "overlays.csv",
        "validation.png",
    }
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["passed"] is True


def test_time_history_validation_over_engine_cycles():
    # test and simulation both tracked over two revolutions: the same model passes with the
    # same margins (the run's engine has identical cylinders: no half orders to remove)
    data = read_test_data(BUNDLED_TESTS["compact-fwd-runup-3"].file)
    result = validate(read_model("compact-fwd"), data, orders=(2.0,), cycle_windows=True)
    metrics = {(m.item, m.metric): m.value for m in result.metrics}
    assert metrics[("engine_speed order 2", "amplitude_db")] < 0.3
    assert metrics[("input_shaft_speed order 2", "amplitude_db")] < 0.3
    assert result.passed


# ---------------------------------------------------------------------------- bundled + CLI
@pytest.mark.parametrize("name", list(BUNDLED_TESTS))
def test_bundled_test_data_regenerate_identically(tmp_path, name):
    from torsionkit.datasets.readers import write_test_data

    entry = BUNDLED_TESTS[name]
    suffix = "".join(entry.file.suffixes)
    path = write_test_data(generate(name), tmp_path / f"x{suffix}", units_as=dict(entry.units_as))
    assert path.read_bytes() == entry.file.read_bytes()
    data = read_test_data(entry.file)
    assert data.metadata["provenance"].split(":")[0] in {"published", "synthetic"}


def test_cli_validate_exit_status_and_output(tmp_path):
    out = run("validate", "mwm-6cyl", "--test", "mwm-fig31", "--json")
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout)["passed"] is True
    out = run("validate", "compact-fwd-modified", "--test", "compact-fwd-torsion-curve")
    assert out.returncode == 3
    assert "FAIL" in out.stdout
    out = run("validate", "compact-fwd", "--test", "mwm-fig31")
    assert out.returncode == 2  # a signal the model does not have
    assert "Traceback" not in out.stderr


def test_cli_identify_isolator_writes_the_block(tmp_path):
    target = tmp_path / "isolator.toml"
    out = run("identify-isolator", "compact-fwd-torsion-curve", "-o", str(target))
    assert out.returncode == 0, out.stderr
    assert "residual RMS" in out.stdout
    assert "[[component]]" in target.read_text()
    out = run("identify-isolator", "mwm-fig31")
    assert out.returncode == 2
    assert "torsion curve" in out.stderr


def test_cli_orders_of_a_measurement(tmp_path):
    out = run(
        "orders", "--test", "compact-fwd-runup-3", "--orders", "2", "--json", "--convention", "rms"
    )
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    assert data["synthetic"] is True
    assert data["amplitude_convention"] == "rms"
    assert {c["signal"] for c in data["cuts"]} == {"engine_speed", "input_shaft_speed"}
    out = run("orders", "compact-fwd")
    assert out.returncode == 2
