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

from drivetrain_variants import all_wheel_drive, rear_wheel_drive, reference
from drivetrain_variants import component as _component
from torsionkit.errors import ModelError
from torsionkit.linear import linearize, modal_analysis
from torsionkit.toolkit import GearPair, Housing, Inertia, Shaft, VehicleModel
from torsionkit.toolkit.modelfile import model_from_dict
from torsionkit.toolkit.operating_points import OperatingPoint, solve_operating_point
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


def _boundary_torque(state, inside: set[str], other_axis: tuple[str, ...] = ()) -> float:
    """Absolute torque that the shafts crossing a body's boundary put on it, and ground damping.

    A shaft's torque τ acts as −τ on its upstream DOF and +τ on its downstream one, each in
    its own sense d; summed over the shafts with one end inside, except those ``other_axis``
    turning about an axis square to the body's (a hypoid pinion's propshaft). [N·m]
    """
    dt = state.drivetrain
    sense = {n: dt.sense[dt.dof_index(n)] for n in dt.dof_names}
    total = 0.0
    for e in dt.elements:
        if e.kind != "spring" or e.name in other_axis:
            continue
        up, down = e.upstream in inside, e.downstream in inside
        torque = state.element(e.name).torque
        if up and not down:
            total -= sense[e.upstream] * torque
        elif down and not up:
            total += sense[e.downstream] * torque
    for d in dt.dofs:
        if d.name in inside:
            total -= sense[d.name] * d.damping_to_ground * state.speed(d.name)
    return total


def test_all_wheel_drive_every_body_reacts_what_crosses_its_boundary():
    # Each body with its rotors, nothing accelerating: its mounts balance the torques of the
    # shafts that cross its boundary (the mounts between the transfer case and the powertrain
    # count for both). The powertrain holds every DOF not in another body or on the road.
    data = all_wheel_drive(_fwd_data())
    state = solve_operating_point(model_from_dict(data, "awd-test"), POINT)
    dt = state.drivetrain
    assert dt.housings == ("housing", "axle_carrier", "transfer_case", "front_carrier")
    assert all(abs(a) < 1e-9 for a in state.acceleration.values())
    bodies = {
        "transfer_case": {"centre_case", "front_output", "rear_output", "front_shaft"},
        "front_carrier": {
            "front_pinion",
            "front_differential",
            "front_side_left",
            "front_side_right",
        },
        "axle_carrier": {"pinion", "differential", "side_left", "side_right"},
    }
    road = {n for n in dt.dof_names if n.startswith("wheel_")} | {"vehicle"}
    inside_other = set().union(*bodies.values()) | road | set(dt.housings)
    bodies["housing"] = {n for n in dt.dof_names if n not in inside_other}
    # Mount element torques k·φ: minus what each mount puts on its body; the transfer case's
    # mounts hold it to the powertrain, so they put the opposite on the powertrain.
    mount = {h: state.element("mounts" if h == "housing" else f"{h}.mounts").torque for h in bodies}
    on_body = {h: -mount[h] for h in bodies}
    on_body["housing"] += mount["transfer_case"]
    # The carriers turn about the wheel axes: their pinions' propshafts, about the vehicle's
    # long axis, give them nothing about theirs.
    square = {"front_carrier": ("front_propshaft",), "axle_carrier": ("propshaft",)}
    for body, inside in bodies.items():
        expected = -_boundary_torque(state, inside, square.get(body, ()))
        assert on_body[body] == pytest.approx(expected, rel=1e-9), body
    # The open centre differential gives both outputs one torque, and both axles have the
    # overall ratio 65/16 behind them: equal axle torques, whose sum is the road load.
    front = sum(state.element(f"front_halfshaft_{s}").torque for s in ("left", "right"))
    rear = sum(state.element(f"halfshaft_{s}").torque for s in ("left", "right"))
    assert front == pytest.approx(rear, rel=1e-9)
    assert front + rear == pytest.approx(_road_torque(data), rel=1e-9)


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


def test_housings_mounted_on_each_other_in_a_ring_are_refused():
    # The powertrain on the carrier and the carrier on the powertrain: no mount reaches the
    # ground, the static solve has no solution. Refused at check time, naming the field.
    data = _rwd_data()
    _component(data, "housing")["mounted_on"] = "axle_carrier"
    _component(data, "axle_carrier")["mounted_on"] = "housing"
    with pytest.raises(ModelError, match="ring") as err:
        model_from_dict(data, "rwd-test.toml")
    text = str(err.value)
    for part in ("rwd-test.toml", "mounted_on", "housing on axle_carrier on housing"):
        assert part in text
    assert text.count("ring") == 1
