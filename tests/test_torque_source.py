"""A torque source (a motor's mean torque and order spectrum) drives a model without engine.

Checked against:

- closed form: a rotor J₁ on a shaft (k, c) to a load J₂, free at both ends, forced on the rotor
  by C·e^{ikΩt}: Θ₁ = (k + iωc − ω²J₂)·C / det Z(ω), ω = kΩ, det Z = (k + iωc − ω²J₁)(k + iωc −
  ω²J₂) − (k + iωc)²; the linear order response solves the same 2 × 2 system, to rounding;
- a second method: the e-drive test model (tests/data/e-drive.toml, an electric motor's ripple at
  orders 6, 12 and 24 per revolution, linear drivetrain) by the linear order response, the
  harmonic balance and the simulator. They must agree within 1 % (the issue's check). The HB
  solves the same linear structure (its one nonlinear element, the rotor spline without free
  play, stays closed); the simulator integrates in time (rtol 1e-7) and tracks the orders over
  revolutions, the order 24 resolved by 40 steps per period (max_step 2e-5 s at 3000 rpm), its
  tracking error ~(ωh)² below 0.3 %.
"""

from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from torsionkit.errors import ConfigurationError, ModelError
from torsionkit.linear import linearize
from torsionkit.linear.orders import engine_harmonics, order_response
from torsionkit.linear.sweep import linear_sweep
from torsionkit.nonlinear.harmonic.drivetrain import DrivetrainHB
from torsionkit.nonlinear.timedomain.maneuvers import Maneuver
from torsionkit.nonlinear.timedomain.simulation import Tolerances, run_free, simulate
from torsionkit.toolkit.modelfile import model_from_dict, read_model
from torsionkit.toolkit.operating_points import operating_point, solve_operating_point

RPM = math.pi / 30.0
E_DRIVE = Path(__file__).parent / "data" / "e-drive.toml"
ORDERS = (6.0, 12.0, 24.0)


def _two_inertias(**source) -> dict:
    return {
        "name": "rotor-on-shaft",
        "components": [
            {"type": "inertia", "name": "rotor", "inertia": "0.02 kg*m^2"},
            {"type": "inertia", "name": "load", "inertia": "0.10 kg*m^2"},
            {
                "type": "shaft",
                "name": "shaft",
                "upstream": "rotor",
                "downstream": "load",
                "stiffness": "10000 N*m/rad",
                "damping": "0.5 N*m*s/rad",
            },
            {
                "type": "torque_source",
                "name": "motor",
                "dof": "rotor",
                "speed": ["1000 rpm", "5000 rpm"],
                "orders": [
                    {"order": 6, "amplitude": ["2 N*m", "6 N*m"], "phase": ["0 deg", "90 deg"]},
                    {"order": 12, "amplitude": "1 N*m", "phase": "30 deg"},
                ],
                **source,
            },
        ],
    }


def test_spectrum_interpolates_the_complex_coefficient_and_accepts_units():
    model = model_from_dict(_two_inertias())
    source = model.torque_source
    # halfway along the table: (2 + 6i)/2 for order 6 (its amplitude √10, phase atan 3)
    c = source.coefficients(3000 * RPM)
    assert c[0] == pytest.approx(1.0 + 3.0j, rel=1e-12)
    assert c[1] == pytest.approx(np.exp(1j * math.radians(30.0)), rel=1e-12)
    assert source.coefficients(0.0)[0] == pytest.approx(2.0)  # held flat outside the table
    assert source.coefficients(9000 * RPM)[0] == pytest.approx(6.0j)


def test_linear_order_response_equals_the_closed_form_of_a_rotor_on_a_shaft():
    model = model_from_dict(_two_inertias())
    speeds = np.array([800.0, 2200.0, 3000.0, 4700.0]) * RPM
    result = order_response(linearize(model, None), engine_harmonics(model), speeds, ["rotor"])
    j1, j2, k, c = 0.02, 0.10, 10000.0, 0.5
    for o, order in enumerate(ORDERS[:2]):
        w = order * speeds
        z = k + 1j * w * c
        det = (z - w**2 * j1) * (z - w**2 * j2) - z**2
        forcing = np.array([model.torque_source.coefficients(s)[o] for s in speeds])
        speed = 1j * w * (z - w**2 * j2) * forcing / det
        np.testing.assert_allclose(result.response[0, o], speed, rtol=1e-10)


def test_the_source_is_the_speed_reference_and_its_mean_torque_the_points():
    state = solve_operating_point(model_from_dict(_two_inertias(mean_torque="5 N*m")), "rpm=2000")
    assert state.speed("rotor") == pytest.approx(2000 * RPM)
    assert state.engine_torque == 5.0
    # free rotor and load: 5 N·m accelerate both, 5/(0.02 + 0.10) rad/s²
    assert state.acceleration["rotor"] == pytest.approx(5.0 / 0.12, rel=1e-12)
    given = solve_operating_point(model_from_dict(_two_inertias()), "rpm=2000,torque=1.2")
    assert given.engine_torque == 1.2


@pytest.mark.parametrize(
    ("change", "field", "words"),
    [
        (lambda s: s["orders"][1].update(order=-12), "orders[2] > order", "must be > 0"),
        (lambda s: s["orders"][1].update(order=6.3), "orders[2] > order", "not a multiple of 0.5"),
        (
            lambda s: s["orders"][0].update(amplitude=["2 N*m"]),
            "orders[1] > amplitude",
            "amplitude has 1 values, speed has 2",
        ),
        (lambda s: s.pop("speed"), "orders[1] > amplitude", "needs the source's speed table"),
        (
            lambda s: s["orders"][1].update(order=6.0),
            "orders[2] > order",
            "order 6 is given twice (also orders[1])",
        ),
        (lambda s: s.update(dof="ground"), "dof", "acts on an inertia"),
        (lambda s: s.update(dof="rotr"), "dof", "no DOF of that name"),
        (lambda s: s.update(speed=["2000 rpm", "1000 rpm"]), "speed[2]", "must increase"),
        (lambda s: s["orders"][0].update(phase="2 N*m"), "orders[1] > phase", "angle"),
    ],
)
def test_bad_source_parameters_name_file_field_and_value(change, field, words):
    data = _two_inertias()
    change(data["components"][3])
    with pytest.raises(ModelError) as caught:
        model_from_dict(data, source="motor.toml")
    text = str(caught.value)
    assert "motor.toml" in text
    assert f"component 'motor' > {field}" in text
    assert words in text


@pytest.mark.parametrize(
    ("amplitude", "problems"),
    [
        ("-1 N*m", ["orders[2] > amplitude: must be ≥ 0 N·m (got '-1 N*m')"]),
        (
            ["1 N*m", "-1 N*m"],
            ["orders[2] > amplitude[2]: must be ≥ 0 N·m (got '-1 N*m')"],
        ),
    ],
)
def test_a_value_or_list_field_reports_only_the_form_written(amplitude, problems):
    # a single value is not also "not a valid tuple", a list not also "not a number"; the
    # element of a list is named by its 1-based index, without pydantic's branch tags
    data = _two_inertias()
    data["components"][3]["orders"][1]["amplitude"] = amplitude
    data["components"][3]["speed"] = ["1000 rpm", "5000 rpm"]
    with pytest.raises(ModelError) as caught:
        model_from_dict(data, source="motor.toml")
    lines = [line for line in str(caught.value).splitlines() if "component 'motor'" in line]
    assert [line.split("component 'motor' > ", 1)[1] for line in lines] == problems


def test_a_source_beside_an_engine_is_refused():
    engine = tomllib.loads(
        (Path(__file__).parent / "data" / "flexible-crank-i6d.toml").read_text(encoding="utf-8")
    )
    components = engine.get("component", engine.get("components"))
    first = next(c["name"] for c in components if c["type"] == "inertia")
    source = {"type": "torque_source", "name": "motor", "dof": first}
    source["orders"] = [{"order": 6, "amplitude": "1 N*m"}]
    components.append(source)
    with pytest.raises(ModelError, match="a torque source drives a model without an engine"):
        model_from_dict(engine, source="hybrid.toml")


@pytest.fixture(scope="module")
def e_drive():
    return read_model(E_DRIVE)


def test_e_drive_linear_order_response_and_harmonic_balance_agree(e_drive):
    speeds = np.array([3000.0, 5000.0]) * RPM
    sweep = linear_sweep(e_drive, None, None, speeds, None)
    linear = order_response(sweep, engine_harmonics(e_drive), None, ["rotor", "rotor_shaft"])
    hb = DrivetrainHB(e_drive, operating_point("rpm=3000"), harmonics=24, samples=64)
    assert hb.names == ("rotor_shaft",)  # the spline: a contact, held closed by the drive
    assert list(hb.orders) == list(ORDERS)
    result = hb.solve_at(speeds, stability=False)
    for order in ORDERS:
        np.testing.assert_allclose(
            result.dof_speed("rotor", order), linear.amplitude("rotor", order), rtol=0.01
        )
        np.testing.assert_allclose(
            result.element_torque("rotor_shaft", order),
            linear.amplitude("rotor_shaft", order),
            rtol=0.01,
        )


def test_harmonic_balance_refuses_a_drivetrain_without_nonlinear_element():
    model = model_from_dict(_two_inertias())
    with pytest.raises(ConfigurationError, match=r"no nonlinear element.*orders MODEL --linear"):
        DrivetrainHB(model, operating_point("rpm=3000"), harmonics=12)


def test_e_drive_simulator_agrees_with_the_linear_order_response(e_drive):
    speed = 3000 * RPM
    tight = Tolerances(rtol=1e-7, atol_angle=1e-10, atol_speed=1e-7, max_step=2e-5)
    run = simulate(
        e_drive,
        Maneuver("steady-3000", "neutral", speed, 0.06),
        tolerances=tight,
        order_signals=("rotor", "side_left"),
    )
    assert run.status == "reached the end time"
    lin = linearize(e_drive, "rpm=3000")
    linear = order_response(
        lin, engine_harmonics(e_drive), np.array([speed]), ["rotor", "side_left"]
    )
    for signal in ("rotor", "side_left"):
        for order in ORDERS:
            tracked = run.orders[(signal, order)]
            assert tracked.speed[-1] == pytest.approx(speed, rel=1e-4)  # held by the controller
            assert tracked.amplitude[-1] == pytest.approx(
                linear.amplitude(signal, order)[0], rel=0.01
            )
    # the drivetrain stayed linear: the spline's flanks never opened
    assert run.element_angle("rotor_shaft").min() > 0.0


def test_e_drive_follows_a_speed_ramp(e_drive):
    man = Maneuver(
        "ramp",
        "neutral",
        3000 * RPM,
        0.3,
        speed_target_times=(0.0, 0.3),
        speed_target_values=(3000 * RPM, 3300 * RPM),
    )
    run = simulate(e_drive, man)
    revolution = run.orders[("crank", 6.0)]
    target = np.interp(revolution.time, man.speed_target_times, man.speed_target_values)
    # the revolution means follow the target; the feed-forward torque lifts the mean torque by
    # the group's inertia times the slope (1000 rpm/s)
    np.testing.assert_allclose(revolution.speed, target, rtol=2e-3)
    balance = solve_operating_point(e_drive, "rpm=3000").engine_torque
    assert run.request[0] > balance + 1.0


def _torque_file(folder: Path, rows: list[str]) -> Path:
    file = folder / "torque.csv"
    file.write_text("\n".join(rows) + "\n", encoding="utf-8")
    return file


def test_a_measured_torque_table_equals_the_same_torque_as_a_harmonic(tmp_path):
    # 10 N·m·sin(ωt) at 40 Hz, sampled every 50 µs: linear between the samples it departs from
    # the sine by at most (ωΔt)²/8 = 2e-5 of its amplitude; both runs at rtol 1e-8.
    w = 2 * math.pi * 40.0
    times = np.arange(0.0, 0.1 + 1e-9, 5e-5)
    _torque_file(tmp_path, [f"{float(t)!r}; {10.0 * math.sin(w * t)!r}" for t in times])
    model = model_from_dict(_two_inertias(torque_file="torque.csv"), base_dir=tmp_path)
    tight = Tolerances(rtol=1e-8, atol_angle=1e-11, atol_speed=1e-8, max_step=1e-4)
    man = Maneuver("measured", "neutral", 1000 * RPM, 0.1)
    run = simulate(model, man, tolerances=tight, base_dir=tmp_path)
    low = run.lowered
    q0, v0 = np.zeros(low.n), np.full(low.n, 1000 * RPM)  # at rest relative, no torque at t = 0
    forcing = (0.0, 10.0, w, -math.pi / 2)
    reference = run_free(low, q0, v0, 0.1, low.engine_row, forcing, tight)
    swing = np.ptp(reference.dof_speed("rotor"))
    assert swing > 0.1  # the torque moves the rotor: rad/s
    assert run.time[-1] == reference.time[-1] == pytest.approx(0.1)
    # the end states: the table's departure (2e-5 of the torque) and the integrators' (1e-8 of
    # 105 rad/s) stay far below 1e-4 of the swing
    np.testing.assert_allclose(run.speeds[-1], reference.speeds[-1], atol=1e-4 * swing)
    np.testing.assert_allclose(
        run.coordinates[-1], reference.coordinates[-1], atol=1e-4 * swing * 0.1
    )


def test_a_bad_torque_table_names_the_file_row_and_text(tmp_path):
    model = model_from_dict(_two_inertias(torque_file="torque.csv"))
    _torque_file(tmp_path, ["0; 0", "0.1; 1", "0.1; 2"])
    with pytest.raises(ModelError, match=r"torque.csv: row 3: time \[s\] must increase"):
        simulate(model, Maneuver("m", "neutral", 1000 * RPM, 0.01), base_dir=tmp_path)
    _torque_file(tmp_path, ["0; 0", "0.1; one"])
    with pytest.raises(ModelError, match=r"row 2.*'0.1; one'"):
        simulate(model, Maneuver("m", "neutral", 1000 * RPM, 0.01), base_dir=tmp_path)
    with pytest.raises(ModelError, match=r"component 'motor' > torque_file: file not found"):
        model_from_dict(_two_inertias(torque_file="absent.csv"), base_dir=tmp_path)


def test_cli_runs_a_torque_source_model(tmp_path, capsys, e_drive):
    from torsionkit.cli.main import main

    args = ["orders", str(E_DRIVE), "--linear", "--rpm", "2000:4000:3", "--orders", "6,24"]
    assert main(args) == 2  # the operating point closes the spline: it is required
    assert "needs an operating point" in capsys.readouterr().err
    assert main([*args, "--op", "rpm=3000", "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)
    speeds = np.array([2000.0, 3000.0, 4000.0]) * RPM
    sweep = linear_sweep(e_drive, None, None, speeds, None)
    direct = order_response(sweep, engine_harmonics(e_drive), None, ["rotor"])
    rotor = next(o for o in printed["outputs"] if o["name"] == "rotor")
    np.testing.assert_allclose(
        rotor["amplitude"]["24"], direct.amplitude("rotor", 24.0), rtol=1e-12
    )
    ramp = Path(__file__).parent / "data" / "maneuvers" / "e-drive-ramp.toml"
    out = tmp_path / "run"
    assert (
        main(["simulate", str(E_DRIVE), "--maneuver", str(ramp), "-o", str(out), "--no-progress"])
        == 0
    )
    summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    assert summary["status"] == "reached the end time"
    assert {"crank:6", "crank:12", "crank:24"} <= set(summary["orders"])
