"""Dual-mass flywheel: model file, closed-form modes, the friction law in the simulator, HB."""

import math

import numpy as np
import pytest

from order_levels import order_level
from torsionkit.errors import ModelError
from torsionkit.linear import linearize, modal_analysis
from torsionkit.toolkit import model_from_dict, read_model
from torsionkit.toolkit.laws import DualMassTable, evaluate, tangent
from torsionkit.toolkit.operating_points import OperatingPoint

DEG = math.pi / 180.0
RPM = math.pi / 30.0


def dmf_dict(primary=0.14, secondary=0.06, **dmf) -> dict:
    """Return a free two-inertia model: primary and secondary joined by a DMF."""
    fields = {
        "type": "dual_mass_flywheel",
        "name": "dmf",
        "upstream": "primary",
        "downstream": "secondary",
        "stop_drive": "38 deg",
        "stop_coast": "-30 deg",
        "stop_stiffness": "50000 N*m/rad",
        "base_friction": "3 N*m",
        "friction_coefficient": 0.06,
        "spring_mass": "0.4 kg",
        "spring_radius": "90 mm",
        "stage": [
            {"stiffness": "4 N*m/deg"},
            {"stiffness": "12 N*m/deg", "engage_drive": "25 deg", "engage_coast": "-20 deg"},
        ],
    }
    fields.update(dmf)
    return {
        "name": "dmf-pair",
        "mounts": "fixed",
        "component": [
            {"type": "inertia", "name": "primary", "inertia": primary},
            {"type": "inertia", "name": "secondary", "inertia": secondary},
            fields,
        ],
    }


def test_model_file_units_and_the_law():
    model = model_from_dict(dmf_dict())
    dmf = next(c for c in model.components if c.type == "dual_mass_flywheel")
    assert dmf.stages[0].stiffness == pytest.approx(4.0 / DEG, rel=1e-14)
    assert dmf.stages[1].engage_drive == pytest.approx(25 * DEG, rel=1e-14)
    assert dmf.spring_radius == pytest.approx(0.09, rel=1e-14)
    assert dmf.centrifugal_friction == pytest.approx(0.06 * 0.4 * 0.09**2, rel=1e-14)
    law = DualMassTable.from_component(dmf)
    # the elastic law: stage 1 to 25 deg, then both stages; the tangent is theirs
    delta = np.array([10.0, 30.0, -25.0]) * DEG
    k1, k2 = 4.0 / DEG, 12.0 / DEG
    expected = [k1 * 10 * DEG, k1 * 30 * DEG + k2 * 5 * DEG, k1 * -25 * DEG + k2 * -5 * DEG]
    np.testing.assert_allclose(law.elastic_torque(delta), expected, rtol=1e-13)
    np.testing.assert_allclose(tangent(law, delta)[0], [k1, k1 + k2, k1 + k2], rtol=1e-13)
    np.testing.assert_allclose(law.deflection(np.array(expected)), delta, rtol=1e-12)


@pytest.mark.parametrize("rpm", [0.0, 1000.0, 3000.0])
def test_loop_width_is_twice_the_centrifugal_friction(rpm):
    # The law's torque sliding forward minus sliding backward at one angle is the loop width,
    # 2·(T_0 + μ·m·r²·Ω²) at the primary speed Ω, written out here by hand.
    law = DualMassTable.from_component(
        next(c for c in model_from_dict(dmf_dict()).components if c.type == "dual_mass_flywheel")
    ).at_speed(rpm * RPM)
    up = evaluate(law, 5 * DEG, 1.0)[0]
    down = evaluate(law, 5 * DEG, -1.0)[0]
    damping = 0.0  # the model has none
    width = 2.0 * (3.0 + 0.06 * 0.4 * 0.09**2 * (rpm * RPM) ** 2)
    assert up - down - 2 * damping == pytest.approx(width, rel=1e-13)


@pytest.mark.parametrize(
    ("change", "field", "value"),
    [
        ({"stage": [{"stiffness": "4 N*m/deg", "engage_drive": "2 deg"}]}, "engage_drive", "2 deg"),
        (
            {"stage": [{"stiffness": "4 N*m/deg"}, {"stiffness": 1e3, "engage_drive": "40 deg"}]},
            "engage_drive",
            "40 deg",
        ),
        ({"stop_coast": "5 deg"}, "stop_coast", "5 deg"),
        ({"spring_mass": "-1 kg"}, "spring_mass", "-1 kg"),
        ({"stiffness": 5.0}, "unknown field", "5.0"),
    ],
)
def test_bad_parameters_name_file_field_and_value(change, field, value):
    with pytest.raises(ModelError) as info:
        model_from_dict(dmf_dict(**change), source="dmf.toml")
    text = str(info.value)
    assert "dmf.toml" in text
    assert field in text
    assert value in text


def test_two_mass_natural_frequency_on_the_first_stage():
    # Free primary and secondary on the first arc-spring stage: ω² = k1·(J1 + J2)/(J1·J2)
    # (the two-inertia closed form; exact to rounding).
    j1, j2, k1 = 0.14, 0.06, 4.0 / DEG
    at_rest = OperatingPoint("free", None, 100.0, 0.0)
    f = modal_analysis(linearize(model_from_dict(dmf_dict(j1, j2)), at_rest)).frequencies
    assert f[1] == pytest.approx(math.sqrt(k1 * (j1 + j2) / (j1 * j2)) / (2 * math.pi), rel=1e-12)


def test_bundled_dmf_isolation_mode_below_idle_firing():
    # compact-fwd-dmf at idle in neutral: the DMF mode (the mode with most of its strain
    # energy in the arc springs) lies below order 2 of the idle speed (800 rpm: 26.7 Hz).
    result = modal_analysis(linearize(read_model("compact-fwd-dmf"), "idle-neutral"))
    dmf_mode = max(result.modes, key=lambda m: m.strain_energy.get("dmf", 0.0))
    assert dmf_mode.strain_energy["dmf"] > 0.9
    assert dmf_mode.frequency < 2 * 800 / 60


def _crossing_torques(time, delta, torque):
    """Torques where ``delta`` crosses zero rising and falling (linear interpolation)."""
    rising, falling = [], []
    for i in np.flatnonzero(np.sign(delta[1:]) != np.sign(delta[:-1])):
        x = delta[i] / (delta[i] - delta[i + 1])
        value = torque[i] + x * (torque[i + 1] - torque[i])
        (rising if delta[i + 1] > delta[i] else falling).append(value)
    return np.array(rising), np.array(falling)


@pytest.mark.parametrize("rpm", [1000.0, 3000.0])
def test_simulated_loop_width_follows_the_centrifugal_formula(rpm):
    # The simulator's exact stick-slip: the primary (10⁴ kg·m², its speed held) turns at Ω, the
    # secondary is driven by 60 N·m at 0.5 Hz, far below the DMF mode, so the springs slide to
    # and fro. The arc-spring torque on the secondary, τ = J2·θ̈2 − T(t), where the relative
    # angle crosses zero is ±T_f: the loop is 2·(T_0 + μ·m·r²·Ω²) wide (10.3 N·m at 1000 rpm,
    # 44.4 N·m at 3000 rpm). Within 1e-3 (measured 3e-6: the recorded speed differentiated
    # numerically, the crossing interpolated).
    from torsionkit.nonlinear.timedomain.lowering import lower
    from torsionkit.nonlinear.timedomain.simulation import run_free
    from torsionkit.toolkit import assemble

    j2, amplitude, f = 0.06, 60.0, 0.5
    dt = assemble(model_from_dict(dmf_dict(primary=1.0e4, secondary=j2)), None, None)
    low = lower(dt)
    speed = rpm * RPM
    force = dt.transform.T @ np.array([0.0, 1.0])
    run = run_free(
        low, np.zeros(low.n), np.full(low.n, speed), 8.5, force, (0.0, amplitude, 2 * np.pi * f, 0)
    )
    t = run.time
    torque = j2 * np.gradient(run.dof_speed("secondary"), t) - amplitude * np.cos(2 * np.pi * f * t)
    later = t > 2.0
    rising, falling = _crossing_torques(t[later], run.element_angle("dmf")[later], torque[later])
    assert rising.size >= 3
    assert falling.size >= 3
    width = 2.0 * (3.0 + 0.06 * 0.4 * 0.09**2 * speed**2)
    assert rising.mean() - falling.mean() == pytest.approx(width, rel=1e-3)
    assert np.ptp(rising) < 1e-3 * width  # the same loop every period


def test_bundled_dmf_isolates_order_2_at_the_transmission_input():
    # Linear order response at drive-3 (60 N·m, 3rd gear), order 2 of the engine model's
    # harmonics: the transmission input's speed fluctuation of compact-fwd-dmf is at least 3×
    # below compact-fwd's (single-mass flywheel, clutch isolator) at every speed of 1200-4000
    # rpm (measured: 9.1× at 1200 rpm, 194× at the single-mass isolator resonance near 2200 rpm).
    speeds = np.arange(1200.0, 4001.0, 100.0) * RPM
    amplitude = {
        n: order_level(n, 3, 60.0, speeds, "input_shaft", 2.0)
        for n in ("compact-fwd", "compact-fwd-dmf")
    }
    assert (amplitude["compact-fwd"] >= 3.0 * amplitude["compact-fwd-dmf"]).all()


def test_bundled_dmf_hb_against_the_simulator():
    # compact-fwd-dmf at drive-3, 1500 rpm, order 2: HB (H = 16, the arc-spring friction
    # regularized, at the primary's mean speed: 3 + 4.8 N·m) against the compiled simulator
    # under the same torque with the same friction, after 1 s of transient. The springs slide
    # (the secondary's fluctuation is a quarter of the engine's). Within 3 % as the single-mass
    # vehicle's check (measured: engine 1.3 %, secondary and input shaft 0.6 %).
    from torsionkit.nonlinear.verification import verify_point

    check = verify_point(
        read_model("compact-fwd-dmf"),
        "drive-3",
        1500 * RPM,
        2.0,
        dofs=("engine", "secondary", "input_shaft"),
        duration=1.5,
        fit_start=1.0,
    )
    assert check.stable
    assert check.hb_amplitude[1] < 0.3 * check.hb_amplitude[0]
    np.testing.assert_allclose(check.hb_amplitude, check.td_amplitude, rtol=0.03)


def test_two_mass_transmissibility_closed_form():
    # The free primary J1 driven by a torque, the secondary J2 on the first stage k1 with the
    # arc springs' grease c: the secondary's motion over the primary's is
    # (k1 + iωc)/(k1 + iωc − ω²·J2), the two-mass transmissibility (exact to rounding); it is
    # below 1 beyond √2 times the secondary's own frequency √(k1/J2).
    j1, j2, k1, c = 0.14, 0.06, 4.0 / DEG, 0.1
    from torsionkit.linear.frequency import transmissibility

    model = model_from_dict(dmf_dict(j1, j2, damping=c))
    lin = linearize(model, OperatingPoint("free", None, 100.0, 0.0))
    f = np.array([1.0, 5.0, 20.0, 60.0])
    w = 2 * np.pi * f
    ours = transmissibility(lin, "primary", "secondary", f, excitation="primary")
    expected = (k1 + 1j * w * c) / (k1 + 1j * w * c - w**2 * j2)
    np.testing.assert_allclose(ours, expected, rtol=1e-10)
    assert abs(ours[w > np.sqrt(2 * k1 / j2)]).max() < 1.0


def test_the_simulator_rows_take_the_friction_at_the_primary_speed():
    # Lowered with exact stick-slip the DMF has two rows (its springs with the friction left
    # out, its stick-slip friction); both carry the loop width 2·T_f(Ω) at the primary speed
    # set, here 2500 rpm written out by hand.
    from torsionkit.nonlinear.timedomain.lowering import lower, set_carrier_speeds
    from torsionkit.toolkit import assemble
    from torsionkit.toolkit.laws.dual_mass import LOOP_WIDTH

    low = lower(assemble(model_from_dict(dmf_dict()), None, None))
    rows = [k for k, name in enumerate(low.names) if name == "dmf"]
    assert len(rows) == 2
    params = low.params.copy()
    set_carrier_speeds(low, params, np.full(low.n, 2500 * RPM))
    width = 2.0 * (3.0 + 0.06 * 0.4 * 0.09**2 * (2500 * RPM) ** 2)
    np.testing.assert_allclose(params[rows, LOOP_WIDTH], width, rtol=1e-13)


def test_friction_table_as_suppliers_state_it():
    # The friction torque given against speed (rpm and N·m in the file) in place of the formula:
    # linear between the points (1500 rpm: halfway between 5 and 11 N·m), constant beyond; the
    # law's loop width is twice that (to 1e-13). Beside the formula's fields it is an error.
    table = {
        "base_friction": 0.0,
        "friction_coefficient": 0.0,
        "spring_mass": 0.0,
        "spring_radius": 0.0,
        "friction_speed": ["1000 rpm", "2000 rpm", "4000 rpm"],
        "friction_torque": ["5 N*m", "11 N*m", "30 N*m"],
    }
    model = model_from_dict(dmf_dict(**table))
    dmf = next(c for c in model.components if c.type == "dual_mass_flywheel")
    law = DualMassTable.from_component(dmf)
    np.testing.assert_allclose(
        law.friction(np.array([500.0, 1500.0, 3000.0, 5000.0]) * RPM), [5, 8, 20.5, 30], rtol=1e-13
    )
    at = law.at_speed(1500 * RPM)
    width = evaluate(at, 0.1, 1.0)[0] - evaluate(at, 0.1, -1.0)[0]
    assert width == pytest.approx(16.0, rel=1e-13)
    with pytest.raises(ModelError) as info:
        model_from_dict(dmf_dict(**{**table, "spring_mass": "0.4 kg"}), source="dmf.toml")
    assert "spring_mass" in str(info.value)
    assert "friction table" in str(info.value)


def test_the_command_line_runs_the_bundled_dmf_vehicle(tmp_path):
    # check, modes, campbell, hb and simulate on compact-fwd-dmf: each succeeds and names the
    # DMF (its isolation mode, its torque, its secondary among the tracked signals).
    import json
    import subprocess
    import sys

    def run(*args):
        cmd = [sys.executable, "-m", "torsionkit", *args]
        out = subprocess.run(cmd, capture_output=True, text=True, check=False)
        assert out.returncode == 0, out.stderr
        assert "Traceback" not in out.stderr
        return out.stdout

    assert ": ok" in run("check", "compact-fwd-dmf")
    modes = json.loads(run("modes", "compact-fwd-dmf", "--op", "idle-neutral", "--json"))
    assert "dmf" in json.dumps(modes)
    assert "dmf" in run("campbell", "compact-fwd-dmf", "--gear", "3")
    hb = run("hb", "compact-fwd-dmf", "--op", "drive-3", "--rpm", "1400:1600", "--orders", "2")
    assert "dmf torque, order 2" in hb
    run(
        "simulate", "compact-fwd-dmf", "--maneuver", "drive-sweep-3", "--duration", "0.3",
        "-o", str(tmp_path / "sim"), "--no-progress",
    )  # fmt: skip
    summary = json.loads((tmp_path / "sim" / "summary.json").read_text(encoding="utf-8"))
    assert "secondary" in json.dumps(summary)


def test_the_drivetrain_at_speeds_takes_each_law_at_its_upstream_speed():
    # Drivetrain.at_speeds: the DMF's law at its primary's speed (the loop width 2·T_f there),
    # every other law kept as it is.
    from torsionkit.toolkit import assemble

    dt = assemble(read_model("compact-fwd-dmf"), 3, None)
    speeds = np.full(len(dt.dofs), 1.0)
    speeds[dt.dof_index("engine")] = 3000 * RPM
    at = dt.at_speeds(speeds)
    width = 2.0 * (3.0 + 0.06 * 0.4 * 0.09**2 * (3000 * RPM) ** 2)
    assert at.element("dmf").law.hysteresis[0] == pytest.approx(width, rel=1e-13)
    assert at.element("dmf").law.speed == 3000 * RPM
    kept = [e.name for e, f in zip(dt.elements, at.elements, strict=True) if e.law is f.law]
    assert kept == [e.name for e in dt.elements if e.name != "dmf"]
