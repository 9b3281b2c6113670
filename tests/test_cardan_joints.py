"""Cardan (Hooke) joints: kinematics against the closed form, linear order response vs simulator.

References: the joint's relation tan φ = cos β·tan θ and its speed ratio
cos β/(1 − sin²β·sin²θ) (textbook kinematics of the Hooke joint); the lead's Fourier series
Σ tⁿ/n·sin 2nx, t = tan²(β/2), derived in :mod:`torsionkit.toolkit.laws.cardan`; and the exact
kinematics in the simulator as the second method for the linear order response.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from torsionkit.errors import ModelError
from torsionkit.linear.joint_excitation import joint_excitation, static_angles
from torsionkit.linear.linearization import LinearBuilder
from torsionkit.nonlinear.timedomain.lowering import lower
from torsionkit.nonlinear.timedomain.simulation import Tolerances, run_free
from torsionkit.toolkit.assembly import assemble
from torsionkit.toolkit.components import CardanJoint, Inertia, Shaft
from torsionkit.toolkit.laws.cardan import (
    lead,
    lead_harmonics,
    lead_parameter,
    output_angle,
    speed_ratio,
)
from torsionkit.toolkit.model import VehicleModel
from torsionkit.toolkit.modelfile import model_from_dict

BETA = math.radians(6.0)


def test_output_angle_and_speed_ratio_against_the_closed_form():
    theta = np.linspace(-3.0, 9.0, 2001)
    for beta in (math.radians(3.0), math.radians(12.0), math.radians(30.0)):
        phi = output_angle(theta, beta)
        # tan φ = cos β·tan θ, and φ continuous (within half a turn of θ): round-off only.
        assert np.sin(phi) * np.cos(theta) == pytest.approx(
            math.cos(beta) * np.cos(phi) * np.sin(theta), abs=1e-14
        )
        assert np.all(np.abs(phi - theta) < math.pi / 4)
        # Central differences of step h: error h²·φ‴/6 < 1e-9 at h = 1e-5.
        h = 1e-5
        slope = (output_angle(theta + h, beta) - output_angle(theta - h, beta)) / (2 * h)
        closed = math.cos(beta) / (1.0 - math.sin(beta) ** 2 * np.sin(theta) ** 2)
        assert slope == pytest.approx(closed, abs=1e-8)
        assert speed_ratio(theta, beta) == pytest.approx(closed, rel=1e-15)


def test_second_order_amplitude_against_the_closed_form():
    samples = 256  # the series converges like tⁿ: 256 points resolve it to round-off
    theta = 2 * np.pi * np.arange(samples) / samples
    for beta in (math.radians(2.0), math.radians(6.0), math.radians(20.0)):
        t = math.tan(beta / 2) ** 2
        ratio = np.fft.rfft(speed_ratio(theta, beta)) / samples
        deviation = np.fft.rfft(output_angle(theta, beta) - theta) / samples
        assert abs(ratio[0]) == pytest.approx(1.0, rel=1e-13)  # the mean ratio is 1
        assert 2 * abs(ratio[2]) == pytest.approx(2 * t, rel=1e-12)
        assert 2 * abs(deviation[2]) == pytest.approx(t, rel=1e-12)
        assert 2 * abs(deviation[4]) == pytest.approx(t**2 / 2, rel=1e-9)
        # Small angles: t = tan²(β/2) → sin²β/4, to the relative order β²/2.
        assert t == pytest.approx(math.sin(beta) ** 2 / 4, rel=beta**2)
        assert lead_parameter(beta) == pytest.approx(t, rel=1e-15)
        assert lead_harmonics(beta, 2) == pytest.approx([t, t**2 / 2], rel=1e-15)


def test_lead_inverts_the_joint_and_its_slope_is_the_speed_ratio():
    # The shaft end φ led by the joint from θ relates back by the joint itself: θ = out(φ)
    # referred to the yoke 90° away, tan θ = cos β·tan φ; and 1 + s′ = dφ/dθ.
    beta = math.radians(15.0)
    t = lead_parameter(beta)
    x = np.linspace(-4.0, 4.0, 801)
    s, ds = np.array([lead.py_func(v, t) for v in x]).T
    assert output_angle(x + s, beta) == pytest.approx(x, abs=1e-13)
    assert 1.0 + ds == pytest.approx(1.0 / speed_ratio(x + s, beta), rel=1e-12)
    assert 1.0 + ds == pytest.approx(
        math.cos(beta) / (1 - math.sin(beta) ** 2 * np.cos(x) ** 2), rel=1e-12
    )


# A two-inertia chain turning at Ω under a constant torque on its input, its output braked by
# viscous damping to ground (the mean shaft torque c₂·Ω); the shaft's mode (≈ 75 Hz) lies above
# order 2 of the shaft speed (32 Hz).
OMEGA, K, C, C2, J1, J2 = 100.0, 1e4, 2.0, 5.0, 0.05, 0.5


def _chain(upstream=None, downstream=None, brake=C2) -> VehicleModel:
    return VehicleModel(
        name="cardan-chain",
        mounts="fixed",
        components=(
            Inertia(name="input", inertia=J1),
            Shaft(
                name="propshaft",
                upstream="input",
                downstream="output",
                stiffness=K,
                damping=C,
                joint_upstream=upstream,
                joint_downstream=downstream,
            ),
            Inertia(name="output", inertia=J2, damping_to_ground=brake),
        ),
    )


def _linear_amplitude(model, torque) -> complex:
    """Complex 0-peak order-2 speed fluctuation of the output from the linear excitation. [rad/s]

    Referred to the input's angle, the output at the static twist τ₀/k behind it.
    """
    dt = assemble(model)
    lin = LinearBuilder(dt).build(None)
    speeds, angles = np.array([OMEGA, OMEGA]), np.array([0.0, -torque / K])
    ex = joint_excitation(lin, OMEGA, speeds, {"propshaft": torque}, 1, angles)
    assert ex.orders == pytest.approx([2.0])
    w = 2.0 * OMEGA
    z = lin.stiffness - w**2 * lin.mass + 1j * w * lin.damping
    q = np.linalg.solve(z, ex.forces[0])
    return 1j * w * (lin.physical[dt.dof_index("output")] @ q)


def _simulated_amplitude(model, torque) -> complex:
    """Complex order-2 speed fluctuation of the output, referred to the input's angle. [rad/s]"""
    dt = assemble(model)
    q0 = np.linalg.lstsq(dt.transform, np.array([torque / K, 0.0]), rcond=None)[0]
    v0 = np.linalg.lstsq(dt.transform, np.array([OMEGA, OMEGA]), rcond=None)[0]
    drive = dt.transform.T @ np.array([1.0, 0.0])
    end = 1.0  # the start's transients decay within 0.2 s (J_total/c₂ = 0.11 s)
    run = run_free(lower(dt), q0, v0, end, drive, (torque, 0, 0, 0), Tolerances(rtol=1e-9))
    window = np.linspace(end - 16 * math.pi / OMEGA, end, 4096, endpoint=False)  # 16 periods
    speed = np.interp(window, run.time, run.speeds @ dt.transform[dt.dof_index("output")])
    angle = np.interp(window, run.time, run.coordinates @ dt.transform[dt.dof_index("input")])
    return 2 * np.mean((speed - speed.mean()) * np.exp(-2j * angle))


@pytest.mark.parametrize(
    "joints",
    [
        (CardanJoint(working_angle=BETA), None),
        (CardanJoint(working_angle=BETA), CardanJoint(working_angle=BETA, phase=math.pi / 2)),
        (None, CardanJoint(working_angle=BETA, phase=0.3)),
    ],
    ids=["one joint", "two at 90 deg", "downstream joint"],
)
def test_linear_order_response_against_the_simulator(joints):
    model = _chain(*joints)
    torque = C2 * OMEGA
    linear = _linear_amplitude(model, torque)
    simulated = _simulated_amplitude(model, torque)
    # The linear excitation is first order in t = tan²(β/2) = 2.7e-3; what it leaves out (the
    # lead times the vibration, the joints' parametric stiffness) is of the relative order
    # t·(resonant gain) < 1 %, in amplitude and phase (the complex ratio).
    assert abs(simulated / linear - 1.0) < 0.01
    assert abs(linear) > 1e-2  # rad/s: a fluctuation well above the integrator's precision


def test_two_equal_joints_in_phase_cancel():
    single = _chain(CardanJoint(working_angle=BETA))
    pair = _chain(CardanJoint(working_angle=BETA), CardanJoint(working_angle=BETA, phase=0.0))
    crossed = _chain(
        CardanJoint(working_angle=BETA), CardanJoint(working_angle=BETA, phase=math.pi / 2)
    )
    # Unloaded (no brake, no mean torque), the output turns with the input through one joint
    # (order 2 of its lead on the shaft) and exactly with it through the in-phase pair.
    one = abs(_simulated_amplitude(_chain(CardanJoint(working_angle=BETA), brake=0.0), 0.0))
    both = abs(
        _simulated_amplitude(
            _chain(CardanJoint(working_angle=BETA), CardanJoint(working_angle=BETA), brake=0.0), 0.0
        )
    )
    assert one > 1e-2
    assert both < 1e-6 * one  # round-off of the integrator's rtol 1e-9 on the lead's cancellation
    # Linear: the pair's leads cancel on the spring; 90° apart they double it.
    lin = LinearBuilder(assemble(pair)).build(None)
    speeds = np.array([OMEGA, OMEGA])
    assert np.abs(joint_excitation(lin, OMEGA, speeds, {"propshaft": 0.0}).forces).max() == 0.0
    for model, factor in ((crossed, 2.0), (single, 1.0)):
        lin = LinearBuilder(assemble(model)).build(None)
        ex = joint_excitation(lin, OMEGA, speeds, {"propshaft": 0.0}, 1)
        assert abs(ex.leads["propshaft"][0]) == pytest.approx(factor * lead_parameter(BETA))


def test_joint_fields_in_a_model_file():
    data = {
        "name": "joint-file",
        "mounts": "fixed",
        "component": [
            {"type": "inertia", "name": "a", "inertia": "0.1 kg*m^2"},
            {
                "type": "shaft",
                "name": "propshaft",
                "upstream": "a",
                "downstream": "b",
                "stiffness": "10 kN*m/rad",
                "joint_upstream": {"working_angle": "4 deg", "phase": "90 deg"},
            },
            {"type": "inertia", "name": "b", "inertia": "0.1 kg*m^2"},
        ],
    }
    model = model_from_dict(data, "joint-file.toml")
    joint = model.component("propshaft").joint_upstream
    assert joint.working_angle == pytest.approx(math.radians(4.0), rel=1e-15)
    assert joint.phase == pytest.approx(math.pi / 2, rel=1e-15)
    data["component"][1]["joint_upstream"]["working_angle"] = "50 deg"
    with pytest.raises(ModelError) as err:
        model_from_dict(data, "joint-file.toml")
    for part in ("joint-file.toml", "propshaft", "joint_upstream", "working_angle", "50 deg"):
        assert part in str(err.value)


def test_the_bundled_sedans_joints_in_the_linear_order_response():
    from pathlib import Path

    from torsionkit.datasets import BUNDLED
    from torsionkit.linear.linearization import linearize
    from torsionkit.linear.orders import order_response
    from torsionkit.nonlinear.engine.excitation import TorqueHarmonics
    from torsionkit.toolkit import read_model
    from torsionkit.toolkit.operating_points import OperatingPoint

    path = BUNDLED["rwd-sedan-i6d"].file
    doc = (Path(__file__).parents[1] / "docs" / "model-format.md").read_text(encoding="utf-8")
    block = doc.split("### Cardan joints", 1)[1].split("```\n", 1)[1].split("```", 1)[0]
    assert block in path.read_text(encoding="utf-8")  # the doc shows the file verbatim

    model = read_model("rwd-sedan-i6d")
    rpm = math.pi / 30
    lin = linearize(model, OperatingPoint("fifth", 5, 2000 * rpm, 150.0))
    # The engine's order 3 only (a harmonics table of one order), so that orders 2 and 4 come
    # from the joints alone: the direct 5th turns the propshaft at the engine's speed.
    table = TorqueHarmonics(
        np.array([3.0]), np.array([100.0 + 0j]), 40.0, np.array(model.engine.phases, float)
    )
    speeds = np.array([1500.0, 2500.0]) * rpm
    response = order_response(lin, lambda w: table, speeds, ["pinion", "propshaft_rear"])
    assert response.orders == pytest.approx([2.0, 3.0, 4.0])
    dt, state = lin.drivetrain, lin.state
    deflections = np.array([state.element(e.name).deflection for e in dt.elements])
    angles = static_angles(dt, deflections, state.speeds / state.point.engine_speed)
    expected = [
        joint_excitation(
            lin,
            w,
            lin.state.speeds * w / lin.state.point.engine_speed,
            {"propshaft_rear": lin.state.element("propshaft_rear").torque},
            dof_angles=angles,
        )
        for w in speeds
    ]
    for s, (w, ex) in enumerate(zip(speeds, expected, strict=True)):
        z = lin.stiffness - (2 * w) ** 2 * lin.mass + 2j * w * lin.damping
        q = np.linalg.solve(z, ex.forces[0])
        pinion = 2j * w * (lin.physical[lin.drivetrain.dof_index("pinion")] @ q)
        assert response.response[0, 0, s] == pytest.approx(pinion, rel=1e-12)
        # In phase, the centre and rear joints leave tan²(1.25°) − tan²(1°) of lead at order 2,
        # each turned by twice its end's static angle (the shaft's twist between them).
        up, down = (dt.dof_index(x) for x in ("propshaft_centre", "pinion"))
        lead = lead_parameter(math.radians(2.5)) * np.exp(2j * angles[up]) - lead_parameter(
            math.radians(2.0)
        ) * np.exp(2j * angles[down])
        assert abs(ex.leads["propshaft_rear"][0]) == pytest.approx(abs(lead), rel=1e-12)
    assert np.all(np.abs(response.response[:, 0]) > 0.0)
