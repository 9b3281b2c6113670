"""Linear analysis against closed forms, the friswell-5 reference and python-control."""

import json
import math
import subprocess
import sys

import control
import numpy as np
import pytest

from torsionkit.datasets import read_friswell_reference
from torsionkit.errors import ConfigurationError, NumericalError
from torsionkit.linear import frequency_response, linearize, modal_analysis, solve_operating_point
from torsionkit.nonlinear.engine.crank import mean_oscillating_inertia
from torsionkit.toolkit import GearPair, Inertia, Shaft, VehicleModel, read_model

DEG = math.pi / 180


@pytest.fixture(scope="module")
def friswell():
    return read_model("friswell-5"), read_friswell_reference()


def test_friswell_natural_frequencies(friswell):
    model, ref = friswell
    result = modal_analysis(linearize(model, None))
    # The reference is rounded to 0.01 Hz: agree within half of that.
    assert result.frequencies == pytest.approx(ref["documented_reference_undamped_hz"], abs=0.005)
    assert result.modes[0].rigid_body
    assert not any(m.rigid_body for m in result.modes[1:])


def test_friswell_forced_response(friswell):
    model, ref = friswell
    lin = linearize(model, None, modal_damping=0.02)
    cases = ref["results"]["forced_response"]
    outputs = [f"disk{i}.angle" for i in range(5)] + ["shaft01", "shaft12", "shaft23", "shaft34"]
    fr = frequency_response(lin, ["disk0"], outputs, np.array([c["f_hz"] for c in cases]))
    for k, case in enumerate(cases):
        angles = [case["angle_amplitude_rad"][str(i)] for i in range(5)]
        torques = list(case["element_torque_amplitude_Nm"].values())
        # openTorsion prints 16 digits from the same linear algebra: agree to 1e-9 relative.
        assert np.abs(fr.response[:5, 0, k]) == pytest.approx(angles, rel=1e-9)
        assert np.abs(fr.response[5:, 0, k]) == pytest.approx(torques, rel=1e-9)
    modes = modal_analysis(lin).modes[1:]
    assert [m.damping_ratio for m in modes] == pytest.approx([0.02] * 4, rel=1e-9)


def _two_inertia(j1, j2, k, ratio=None):
    parts = [Inertia(name="a", inertia=j1), Inertia(name="b", inertia=j2)]
    if ratio is None:
        parts.append(Shaft(name="s", upstream="a", downstream="b", stiffness=k))
    else:
        parts += [
            Inertia(name="c", inertia=0.0),
            GearPair(name="g", drive="b", driven="c", ratio=ratio),
            Shaft(name="s", upstream="a", downstream="b", stiffness=k),
        ]
    return VehicleModel(name="two", components=tuple(parts), mounts="fixed")


def test_two_inertia_closed_form():
    j1, j2, k = 0.15, 0.02, 800.0
    f = modal_analysis(linearize(_two_inertia(j1, j2, k), None)).frequencies
    assert f[1] == pytest.approx(math.sqrt(k * (j1 + j2) / (j1 * j2)) / (2 * math.pi), rel=1e-12)


def test_geared_chain_equals_reflected_equivalent():
    j1, j2, j3, k1, k2, i = 0.1, 0.01, 0.5, 2e3, 500.0, 3.0
    geared = VehicleModel(
        name="geared",
        mounts="fixed",
        components=(
            Inertia(name="a", inertia=j1),
            Inertia(name="b", inertia=j2),
            Inertia(name="c", inertia=0.0),
            Inertia(name="d", inertia=j3),
            Shaft(name="s1", upstream="a", downstream="b", stiffness=k1),
            GearPair(name="g", drive="b", driven="c", ratio=i),
            Shaft(name="s2", upstream="c", downstream="d", stiffness=k2),
        ),
    )
    reflected = VehicleModel(
        name="reflected",
        mounts="fixed",
        components=(
            Inertia(name="a", inertia=j1),
            Inertia(name="b", inertia=j2),
            Inertia(name="d", inertia=j3 / i**2),
            Shaft(name="s1", upstream="a", downstream="b", stiffness=k1),
            Shaft(name="s2", upstream="b", downstream="d", stiffness=k2 / i**2),
        ),
    )
    fg = modal_analysis(linearize(geared, None)).frequencies
    fr = modal_analysis(linearize(reflected, None)).frequencies
    assert fg == pytest.approx(fr, rel=1e-12, abs=1e-9)


def _grounded_chain():
    return VehicleModel(
        name="grounded",
        mounts="fixed",
        components=(
            Inertia(name="a", inertia=0.2),
            Inertia(name="b", inertia=0.05),
            Shaft(name="s0", upstream="a", downstream="ground", stiffness=3e3, damping=0.5),
            Shaft(name="s1", upstream="a", downstream="b", stiffness=1e3, damping=0.2),
        ),
    )


def test_static_limit_and_reciprocity():
    lin = linearize(_grounded_chain(), None)
    fr = frequency_response(lin, ["a", "b"], ["a.angle", "b.angle"], np.array([1e-6]))
    compliance = np.linalg.inv(lin.stiffness)  # closed form of the static limit
    assert fr.response[:, :, 0].real == pytest.approx(compliance, rel=1e-9)
    f = np.geomspace(1, 500, 50)
    fr = frequency_response(lin, ["a", "b"], ["a.angle", "b.angle"], f)
    assert fr.response[0, 1] == pytest.approx(fr.response[1, 0], rel=1e-12)


def test_batched_solve_agrees_with_python_control():
    model = read_model("compact-fwd")
    lin = linearize(model, "drive-3", mounts="flexible")
    inputs = ["engine", "road"]
    outputs = ["engine", "input_shaft", "vehicle.acceleration", "isolator.torque", "halfshaft_left"]
    f = np.geomspace(0.5, 3000, 300)
    ours = frequency_response(lin, inputs, outputs, f)
    sys_ss = lin.to_statespace(inputs, outputs)
    theirs = control.frequency_response(sys_ss, 2 * np.pi * f)
    ref = np.asarray(theirs.complex).reshape(len(outputs), len(inputs), len(f))
    # Same linear algebra in two forms (second-order vs state space): 1e-9 relative.
    assert np.abs(ours.response - ref).max() <= 1e-9 * np.abs(ref).max()
    assert sys_ss.input_labels == inputs
    assert sys_ss.output_labels == [o.replace(".", ":") for o in outputs]
    assert sys_ss.state_labels[0] == f"{lin.coordinates[0]}:angle".replace(".", ":")


def test_energies_are_fractions_that_sum_to_one():
    result = modal_analysis(linearize(read_model("compact-fwd"), "coast-3"))
    for m in result.modes:
        assert sum(m.kinetic_energy.values()) == pytest.approx(1.0)
        if not m.rigid_body:
            assert sum(m.strain_energy.values()) == pytest.approx(1.0)
            assert all(0 <= v <= 1 for v in m.strain_energy.values())


def test_operating_points_match_hand_statics():
    model = read_model("compact-fwd")
    drive = solve_operating_point(model, "drive-3")
    iso = drive.element("isolator")
    # Engine at 60 N·m accelerates the whole car: the isolator carries 60 − J_engine·α.
    alpha = drive.acceleration["engine"]
    assert iso.torque == pytest.approx(60.0 - 0.150 * alpha, rel=1e-9)
    # Its angle satisfies the stage sum of the reference vehicle (all three stages engaged).
    d = iso.deflection / DEG
    assert 0.6 * d + 6.0 * (d - 3) + 15.0 * (d - 7) == pytest.approx(iso.torque, rel=1e-9)
    assert iso.state == "stages 1+2+3"
    assert drive.element("gear3.mesh").state == "drive flank"
    coast = solve_operating_point(model, "coast-3")
    assert coast.element("isolator").state == "stages 1+3"  # original: no coast stage 2
    assert coast.element("gear3.mesh").state == "coast flank"
    modified = solve_operating_point(read_model("compact-fwd-modified"), "coast-3")
    assert modified.element("isolator").state == "stages 1+2+3"
    idle = solve_operating_point(model, "idle-neutral")
    assert idle.acceleration["engine"] == pytest.approx(0.0, abs=1e-9)


def test_engine_inertia_includes_oscillating_mass():
    engine = read_model("compact-fwd").engine
    osc = 4 * mean_oscillating_inertia(0.5, engine.crank_radius, engine.rod_ratio)
    assert osc == pytest.approx(0.00170, abs=5e-6)  # sheet: ≈ 0.00170 kg·m²
    lam = engine.rod_ratio  # the slider-crank mean: n·m r²(½ + λ²/8)
    assert osc == pytest.approx(4 * 0.5 * engine.crank_radius**2 * (0.5 + lam**2 / 8), rel=2e-3)


@pytest.mark.parametrize(
    ("point", "fragment"),
    [
        ("gear=9,rpm=2000,torque=60", "gear 9 does not exist"),
        ("gear=3,rpm=9000,torque=60", "exceeds the engine's range"),
        ("gear=3,rpm=100,torque=60", "below half the idle speed"),
        ("gear=3,rpm=2000,torque=900", "beyond the isolator stop"),
        ("drive-9", "unknown operating point"),
    ],
)
def test_bad_operating_points(point, fragment):
    with pytest.raises(ConfigurationError, match=fragment):
        linearize(read_model("compact-fwd"), point)


def _modes_json(mounts):
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "torsionkit",
            "modes",
            "compact-fwd",
            "--op",
            "drive-3",
            "--mounts",
            mounts,
            "--json",
        ],
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(out.stdout)


def test_cli_modes_json_keys():
    mode = _modes_json("fixed")["modes"][1]
    assert set(mode) >= {"frequency_hz", "damping_ratio", "rigid_body", "shape", "energy"}
    assert "housing" not in mode["shape"] or mode["shape"]["housing"] == 0.0
    flexible = _modes_json("flexible")
    assert any(abs(m["shape"]["housing"]) > 1e-3 for m in flexible["modes"])
    assert "mounts" in {n for m in flexible["modes"] for n in m["energy"]}


@pytest.fixture(scope="module")
def mwm():
    from torsionkit.datasets import BUNDLED
    from torsionkit.linear.orders import engine_harmonics

    model = read_model("mwm-6cyl")
    return model, engine_harmonics(model, BUNDLED["mwm-6cyl"].file.parent)


def test_mwm_first_crank_mode(mwm):
    model, _ = mwm
    f = modal_analysis(linearize(model, None)).frequencies
    # The case's README: the resonance is the first crank mode, about 217 Hz (given to 3 digits).
    assert f[1] == pytest.approx(217.0, abs=1.0)


@pytest.mark.parametrize(("figure", "shaft"), [(31, "throw6-flywheel"), (32, "gear_train-pulley")])
def test_mwm_vibratory_torque_against_published(mwm, figure, shaft):
    from torsionkit.datasets import read_mwm_vibratory_torque
    from torsionkit.linear.orders import order_response

    model, harmonics = mwm
    speeds = np.linspace(1000, 2600, 801) * np.pi / 30
    result = order_response(linearize(model, None), harmonics, speeds, [shaft])
    ours = result.order_sum(shaft)
    speed_ref, torque_ref = read_mwm_vibratory_torque(figure)
    k, kp = int(np.argmax(ours)), int(np.argmax(torque_ref))
    # Tolerances for digitized published curves: peak 5 %, its speed 2 %, median 10 %.
    assert ours[k] == pytest.approx(torque_ref[kp], rel=0.05)
    assert speeds[k] == pytest.approx(speed_ref[kp], rel=0.02)
    deviation = np.abs(np.interp(speed_ref, speeds, ours) - torque_ref) / torque_ref
    assert np.median(deviation) < 0.10


def test_trace_harmonics_agree_with_an_independent_dft(mwm):
    from torsionkit.datasets import BUNDLED
    from torsionkit.nonlinear.engine.excitation import cylinder_torque, read_pressure_trace

    model, harmonics = mwm
    engine = model.engine
    speed = 1800 * np.pi / 30
    h = harmonics(speed)
    trace = read_pressure_trace(engine, BUNDLED["mwm-6cyl"].file.parent)
    theta = np.linspace(0, 4 * np.pi, 2880, endpoint=False)  # a different grid: 0.25°
    torque = cylinder_torque(engine, theta, trace.pressure(theta, speed), speed)
    for order in (0.5, 1.0, 3.0, 6.0):
        direct = 2 * np.mean(torque * np.exp(-1j * order * theta))  # plain DFT sum
        # Two grids over a piecewise-linear trace: agree to 0.5 % of the order's amplitude.
        assert abs(h.coefficients[h.orders == order][0] - direct) < 5e-3 * abs(direct)
    # An inline six on a rigid crank sums to orders 3, 6, 9, … only.
    total = np.abs(h.total())
    multiples = np.isclose(np.mod(h.orders, 3.0), 0.0)
    assert total[~multiples].max() < 1e-9 * total[multiples].max()


def test_cli_orders_linear():
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "torsionkit",
            "orders",
            "mwm-6cyl",
            "--linear",
            "--rpm",
            "2000:2300:31",
            "--response",
            "throw6-flywheel",
            "--orders",
            "6",
            "--sum",
            "--json",
        ],
        capture_output=True,
        text=True,
        check=True,
    )
    data = json.loads(out.stdout)
    assert data["amplitude_convention"] == "0-peak"
    amplitude = np.array(data["outputs"][0]["amplitude"]["6"])
    assert 2100 < data["rpm"][int(np.argmax(amplitude))] < 2250


def test_campbell_equals_pointwise_modal_analysis():
    import dataclasses

    from torsionkit.linear.campbell_diagram import campbell
    from torsionkit.toolkit.operating_points import operating_point

    model = read_model("compact-fwd")
    speeds = np.array([1000.0, 2500.0, 4000.0]) * np.pi / 30
    result = campbell(model, speeds, gears=[3], conditions={"drive": 60.0})
    branch = result.branches[0]
    for s, speed in enumerate(speeds):
        point = dataclasses.replace(operating_point("drive-3"), engine_speed=float(speed))
        reference = modal_analysis(linearize(model, point)).frequencies
        # Batched eigh of the Cholesky-reduced problem vs scipy's generalized eigh: 1e-9.
        assert np.sort(branch.frequencies[s]) == pytest.approx(reference, rel=1e-9, abs=1e-6)


def test_campbell_crossings_closed_form():
    from torsionkit.linear.campbell_diagram import campbell

    model = read_model("friswell-5")
    speeds = np.linspace(1000, 10000, 50) * np.pi / 30
    result = campbell(model, speeds, orders=np.array([1.0]))
    rpm = result.crossings["rpm"].to_numpy()
    # Speed-independent modes: crossing of order 1 at n = 60·f_n exactly.
    assert rpm == pytest.approx([60 * 81.20762902, 60 * 141.2140714], rel=1e-9)
    assert list(result.crossings["label"]) == ["shaft34", "shaft23"]


def test_campbell_flags_the_transmission_resonance():
    from torsionkit.linear.campbell_diagram import campbell

    speeds = np.linspace(800, 6000, 100) * np.pi / 30
    result = campbell(read_model("compact-fwd"), speeds, gears=[3])
    table = result.crossings
    hit = table[
        (table["condition"] == "drive") & (table["order"] == 2.0) & (table["label"] == "isolator")
    ]
    assert len(hit) == 1
    row = hit.iloc[0]
    # The isolator mode in drive-3 (73 Hz, modes of this test file) crosses order 2 near 2190 rpm;
    # the transmission input then fluctuates more than the engine (the paper's Fig. 14 overshoot).
    assert row["rpm"] == pytest.approx(60 * row["frequency_hz"] / 2.0, rel=1e-12)
    assert 2000 < row["rpm"] < 2400
    assert row["amplification"] > 1.0
    assert row["amplification_dof"] == "hub"
    tracked = result.branches[0]
    r = tracked.labels.index("isolator")
    assert np.ptp(tracked.frequencies[:, r]) < 1.0  # one mode, tracked across the range


def test_cli_campbell_json():
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "torsionkit",
            "campbell",
            "compact-fwd",
            "--gears",
            "3",
            "--rpm",
            "800:6000:40",
            "--json",
        ],
        capture_output=True,
        text=True,
        check=True,
    )
    data = json.loads(out.stdout)
    assert data["orders"] == [2.0, 4.0, 6.0]
    assert {b["condition"] for b in data["branches"]} == {"drive", "coast"}
    assert all({"gear", "order", "rpm", "amplification"} <= set(c) for c in data["crossings"])


@pytest.fixture(scope="module")
def drive_fixed():
    return linearize(read_model("compact-fwd"), "drive-3", mounts="fixed")


def test_modal_truncation_with_every_mode_is_exact(drive_fixed):
    from torsionkit.linear.reduction import modal_truncation

    lin = drive_fixed
    n_flexible = sum(not m.rigid_body for m in modal_analysis(lin).modes)
    reduced = modal_truncation(lin, ["engine"], ["engine", "hub"], n_flexible, band=(1, 5000))
    # A change of basis only: the same response to rounding.
    assert reduced.max_relative_error < 1e-9
    small = modal_truncation(lin, ["engine"], ["engine", "hub"], 2, band=(1, 200))
    assert small.states == 6  # rigid-body pair + two flexible modes
    assert small.max_relative_error < 0.01


def test_balanced_truncation_meets_the_hankel_bound_and_keeps_rigid_body(drive_fixed):
    from torsionkit.linear.reduction import balanced_truncation

    lin = drive_fixed
    inputs, outputs = ["engine"], ["engine", "hub", "isolator"]
    full = lin.to_statespace(inputs, outputs)
    reduced = balanced_truncation(lin, inputs, outputs, order=6, band=(1, 200))
    assert reduced.rigid_states == 2
    s = reduced.hankel_singular_values
    bound = 2 * s[reduced.states - reduced.rigid_states :].sum()
    f = np.geomspace(1e-3, 1e4, 3000)
    h = np.asarray(control.frequency_response(full, 2 * np.pi * f).complex).reshape(3, 1, -1)
    hr = np.asarray(control.frequency_response(reduced.system, 2 * np.pi * f).complex)
    error = np.abs(h - hr.reshape(3, 1, -1))[:, 0, :]
    # Theory: ‖G − G_r‖∞ ≤ 2 Σ (discarded Hankel singular values); the slow part is exact.
    assert np.linalg.norm(error, axis=0).max() <= bound * (1 + 1e-6)
    # The slow (rigid-body) part is kept exactly: its poles are the full model's slow poles.
    poles = full.poles()
    slow_full = np.sort_complex(poles[np.abs(poles) < 2 * np.pi * 0.05])
    n = reduced.rigid_states
    slow_reduced = np.sort_complex(np.linalg.eigvals(np.asarray(reduced.system.A)[:n, :n]))
    # Eigenvalues carry rounding of about eps·‖A‖ (‖A‖ ≈ 2e8 s⁻² here): 1e-7 rad/s absolute.
    assert slow_reduced == pytest.approx(slow_full, abs=1e-7)
    with pytest.raises(NumericalError, match="largest meaningful order"):
        balanced_truncation(lin, inputs, outputs, order=20)


def test_linear_sweep_equals_pointwise_linearization():
    import dataclasses

    from torsionkit.linear.sweep import linear_sweep
    from torsionkit.toolkit.operating_points import operating_point

    model = read_model("compact-fwd")
    speeds = np.array([900.0, 2000.0, 5000.0]) * np.pi / 30
    sweep = linear_sweep(model, 3, -25.0, speeds)
    for s, speed in enumerate(speeds):
        point = dataclasses.replace(operating_point("coast-3"), engine_speed=float(speed))
        lin = linearize(model, point)
        # Batched einsum assembly vs per-point assembly of the same tangents: rounding only.
        assert sweep.stiffness[s] == pytest.approx(lin.stiffness, rel=1e-12, abs=1e-9)
        assert sweep.damping[s] == pytest.approx(lin.damping, rel=1e-12, abs=1e-12)


def test_transmissibility_low_frequency_and_resonance():
    from torsionkit.linear import transmissibility

    lin = linearize(read_model("compact-fwd"), "drive-3", mounts="fixed")
    t = transmissibility(lin, "engine", "input_shaft", np.array([0.05, 73.0, 400.0]))
    # Far below the isolator mode the drivetrain moves as one body: |T| → 1 (a rigid-body
    # closed form); near the 73 Hz isolator mode the input shaft overshoots the engine.
    assert abs(t[0]) == pytest.approx(1.0, rel=1e-3)
    assert abs(t[1]) > 1.0
    assert abs(t[2]) < 0.1
