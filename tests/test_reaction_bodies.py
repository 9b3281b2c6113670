"""Reaction bodies: the powertrain housing, a rear axle carrier, and what their mounts react.

Quasi-static equilibrium of a rigid body with its rotors, at an operating point where nothing
accelerates (the engine torque balances the drag and the road load): the only external torques
on the powertrain (block, gearbox housing, crank, gearbox shafts) are its mounts' torque and the
torque of what leaves it (the propshaft of a rear-wheel drive, the half shafts of a front-wheel
drive); the engine torque and the drags are internal. So the powertrain mounts react the gearbox
output torque (rear-wheel drive) or the whole axle torque (front-wheel drive). A rear axle
carrier with a crossed-axes (hypoid) final drive pitches about the wheel axis; the propshaft's
torque about its own axis does not reach that rotation, and its mounts react the axle torque,
the sum of the half-shaft torques. These hold to the rounding of the static solve (1e-9).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg

from drivetrain_variants import component as _component
from drivetrain_variants import rear_wheel_drive, reference
from torsionkit.errors import ModelError
from torsionkit.linear import linearize, modal_analysis
from torsionkit.toolkit import GearPair, Housing, Inertia, Shaft, VehicleModel
from torsionkit.toolkit.modelfile import model_from_dict
from torsionkit.toolkit.operating_point import OperatingPoint, solve_operating_point
from torsionkit.toolkit.units import to_si

GRADE = 0.05
"""Road grade of the test points, for a sizeable load at a steady speed. [rad]"""

POINT = OperatingPoint("steady-3", 3, 2000 * math.pi / 30, None)
"""Third gear at 2000 rpm, the engine torque balancing drag and road load: no acceleration."""


def _fwd_data() -> dict:
    data = reference()
    for c in data["component"]:
        if c["type"] == "vehicle":
            c["grade"] = GRADE
    return data


def _rwd_data() -> dict:
    return rear_wheel_drive(_fwd_data())


@pytest.fixture(scope="module")
def rwd():
    return model_from_dict(_rwd_data(), "rwd-test")


def _road_torque(data: dict) -> float:
    """Road-load torque at the wheels at the point's vehicle speed, closed form. [N·m]"""
    v = _component(data, "vehicle")
    mass, radius = to_si(v["mass"], "mass"), to_si(v["rolling_radius"], "length")
    area, rho = to_si(v["drag_area"], "area"), to_si(v["air_density"], "density")
    box = _component(data, "gearbox")
    third = next(g for g in box["gear"] if g["number"] == 3)
    final = _component(data, "final_drive")
    ratio = third["teeth_driven"] / third["teeth_drive"] * final["teeth_driven"] / 16
    speed = POINT.engine_speed / ratio * radius
    g = 9.80665
    road = mass * g * (v["rolling_resistance"] * math.cos(GRADE) + math.sin(GRADE))
    return (road + 0.5 * rho * area * speed**2) * radius


def test_rear_wheel_drive_mounts_react_the_gearbox_output_and_the_carrier_the_axle(rwd):
    state = solve_operating_point(rwd, POINT)
    dt = state.drivetrain
    assert dt.housings == ("housing", "axle_carrier")
    assert all(abs(a) < 1e-9 for a in state.acceleration.values())
    axle = state.element("halfshaft_left").torque + state.element("halfshaft_right").torque
    assert axle == pytest.approx(_road_torque(_rwd_data()), rel=1e-9)
    propshaft = state.element("propshaft").torque
    d_out, d_wheel = dt.sense[dt.dof_index("output_shaft")], dt.sense[dt.dof_index("side_left")]
    # The mount element's torque k·φ is minus the torque the mounts put on the body.
    assert -state.element("mounts").torque == pytest.approx(d_out * propshaft, rel=1e-9)
    assert -state.element("axle_carrier.mounts").torque == pytest.approx(d_wheel * axle, rel=1e-9)
    # The gearbox output torque is i_3 times the engine torque (drags on the input side aside,
    # it is of the size the user expected), far below the axle torque.
    assert abs(propshaft) < 0.3 * abs(axle)


def test_front_wheel_drive_mounts_react_the_whole_axle_torque():
    data = _fwd_data()
    state = solve_operating_point(model_from_dict(data, "fwd"), POINT)
    dt = state.drivetrain
    assert dt.housings == ("housing",)
    axle = state.element("halfshaft_left").torque + state.element("halfshaft_right").torque
    assert axle == pytest.approx(_road_torque(data), rel=1e-9)
    d_wheel = dt.sense[dt.dof_index("side_left")]
    assert -state.element("mounts").torque == pytest.approx(d_wheel * axle, rel=1e-9)


def _small_rwd(**final):
    """Engine inertia on a powertrain housing, a rigid gear, propshaft, hypoid drive, wheel."""
    return VehicleModel(
        name="small-rwd",
        mounts="flexible",
        components=(
            Inertia(name="crank", inertia=0.20),
            Inertia(name="output", inertia=0.010),
            Inertia(name="pinion", inertia=0.004),
            Inertia(name="ring", inertia=0.050),
            Inertia(name="wheel", inertia=3.0),
            Housing(name="housing", inertia=14.0, mount_stiffness=4.5e4),
            Housing(name="carrier", inertia=2.5, mount_stiffness=1.2e5),
            GearPair(name="gear", drive="crank", driven="output", ratio=I_GEAR),
            Shaft(name="propshaft", upstream="output", downstream="pinion", stiffness=1.5e4),
            GearPair(name="final", drive="pinion", driven="ring", ratio=I_AXLE, **final),
            Shaft(name="axle", upstream="ring", downstream="wheel", stiffness=1.8e4),
            Shaft(name="road", upstream="wheel", downstream="ground", stiffness=5.0e4),
        ),
    )


I_GEAR, I_AXLE = 1.7, 3.5


def _hand_assembled(reacting_carrier: bool) -> tuple[np.ndarray, np.ndarray]:
    """M and K over q = (crank, housing, pinion, carrier, wheel), written out by hand.

    Senses: crank +1, output −1 (external mesh), pinion −1, ring +1 (external bevel mesh);
    the housings turn in the crank's sense. Gear relation relative to the powertrain housing,
    (θ_c − φ_h) = i_g·(θ_o + φ_h), so θ_o = (θ_c − φ_h)/i_g − φ_h. Hypoid relation with the
    pinion absolute and the ring relative to the carrier about the wheel axis,
    θ_p = i_a·(θ_r − φ_c), so θ_r = θ_p/i_a + φ_c (φ_c = 0: the powertrain housing takes it,
    the parallel-axes form (θ_p + φ_h) = i_a·(θ_r − φ_h)).
    """
    crank, housing, pinion, carrier, wheel = np.eye(5)
    output = (crank - housing) / I_GEAR - housing
    carried = pinion / I_AXLE + carrier
    ring = carried if reacting_carrier else (pinion + housing) / I_AXLE + housing
    bodies = [(crank, 0.20), (output, 0.010), (pinion, 0.004), (ring, 0.050), (wheel, 3.0)]
    bodies += [(housing, 14.0), (carrier, 2.5)]
    m = sum(j * np.outer(t, t) for t, j in bodies)
    springs = [(housing, 4.5e4), (output - pinion, 1.5e4), (ring - wheel, 1.8e4), (wheel, 5.0e4)]
    springs.append((carrier, 1.2e5))
    k = sum(kk * np.outer(g, g) for g, kk in springs)
    return m, k


@pytest.mark.parametrize("reacting_carrier", [True, False])
def test_modes_with_an_axle_carrier_match_a_hand_assembly(reacting_carrier):
    # Generalized eigenvalues of the hand-assembled M, K; eigh's rounding on a 5×5 system of
    # condition ~1e6 leaves ~1e-10 relative, compared at 1e-8.
    final = {"axes": "crossed", "housing": "carrier"} if reacting_carrier else {}
    modes = modal_analysis(linearize(_small_rwd(**final), None))
    found = np.sort([m.frequency for m in modes.modes if not m.rigid_body])
    m, k = _hand_assembled(reacting_carrier)
    expected = np.sort(np.sqrt(np.abs(scipy.linalg.eigh(k, m, eigvals_only=True))) / (2 * np.pi))
    assert found == pytest.approx(expected, rel=1e-8)


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("housing", "pinion", "no housing of that name"),
        ("housing", "subframe", "no housing of that name"),
    ],
)
def test_a_reaction_body_must_be_a_housing(field, value, message):
    data = _rwd_data()
    _component(data, "final_drive")[field] = value
    with pytest.raises(ModelError, match=message) as err:
        model_from_dict(data, "rwd-test.toml")
    text = str(err.value)
    for part in ("rwd-test.toml", "final_drive", value):
        assert part in text


def test_a_housing_mounted_on_an_unknown_body_is_refused():
    data = _rwd_data()
    _component(data, "axle_carrier")["mounted_on"] = "subframe"
    with pytest.raises(ModelError, match="mounted_on") as err:
        model_from_dict(data, "rwd-test.toml")
    assert "subframe" in str(err.value)
