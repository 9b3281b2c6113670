"""Limited-slip differentials: locked while the friction holds, open and biased once it slips.

The reference car's half shafts are unequal (k_l = 11000, k_r = 7000 N·m/rad): locked, they
share the case torque T_c by stiffness, a difference T_c·(k_l − k_r)/(k_l + k_r) = 0.222·T_c.
A torque-bias ratio b holds a difference up to C = (b − 1)/(b + 1)·|T_c| (plus any preload):
b = 2 holds 0.333·T_c, so the differential stays locked; b = 1.4 holds 0.167·T_c only, so it
slips and the difference is C, the sum T_c the same as open or locked (equilibrium). The linear
model is then the locked or the open differential's. The closed forms hold to the rounding of
the static solve (1e-9 relative; the side gears' equal inertias take equal d'Alembert torques).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from torsionkit.errors import ModelError
from torsionkit.linear import linearize, modal_analysis
from torsionkit.toolkit import read_model
from torsionkit.toolkit.modelfile import model_from_dict, model_to_dict
from torsionkit.toolkit.operating_points import BUNDLED_POINTS, solve_operating_point

K_LEFT, K_RIGHT = 11000.0, 7000.0
"""The reference vehicle's half-shaft stiffnesses. [N·m/rad]"""
SHAFTS = ("halfshaft_left", "halfshaft_right")
J_SIDE = 1.5e-3
"""The reference vehicle's side-gear inertia. [kg·m²]"""


def _differential(**changes):
    model = read_model("compact-fwd")
    diff = model.component("open_differential")
    new = dataclasses.replace(diff, **changes)
    return dataclasses.replace(
        model, components=tuple(new if c is diff else c for c in model.components)
    )


def _torques(state) -> tuple[float, float]:
    return tuple(state.element(n).torque for n in SHAFTS)


@pytest.mark.parametrize("point", ["drive-3", "coast-3"])
def test_a_bias_ratio_above_the_stiffness_split_holds_it_locked(point):
    state = solve_operating_point(_differential(kind="limited_slip", bias_ratio=2.0), point)
    locked = solve_operating_point(_differential(kind="locked"), point)
    assert state.drivetrain.slipping == ()
    assert state.differentials["open_differential"].startswith("locked")
    left, right = _torques(state)
    assert left / right == pytest.approx(K_LEFT / K_RIGHT, rel=1e-12)
    assert (left, right) == pytest.approx(_torques(locked), rel=1e-12)
    total = left + right
    assert abs(left - right) < (2.0 - 1.0) / (2.0 + 1.0) * abs(total)


@pytest.mark.parametrize("point", ["drive-3", "coast-3"])
@pytest.mark.parametrize(("bias", "preload"), [(1.4, 0.0), (1.0, 15.0), (1.2, 10.0)])
def test_a_slipping_differential_holds_the_difference_at_its_capacity(point, bias, preload):
    model = _differential(kind="limited_slip", bias_ratio=bias, preload=preload)
    state = solve_operating_point(model, point)
    assert state.drivetrain.slipping == ("open_differential",)
    assert state.differentials["open_differential"].startswith("slipping")
    left, right = _torques(state)
    opened = sum(_torques(solve_operating_point(read_model("compact-fwd"), point)))
    total = left + right
    assert total == pytest.approx(opened, rel=1e-12)
    # The case torque is the half shafts' plus the d'Alembert torque of the two side gears,
    # J_side·α_side each, α_side the group's quasi-static acceleration at the side gears.
    ((first, alpha),) = state.acceleration.items()
    side_acceleration = alpha * state.speed("side_left") / state.speed(first)
    case = total + 2 * J_SIDE * side_acceleration
    capacity = preload + (bias - 1.0) / (bias + 1.0) * abs(case)
    # The locked split puts more on the stiffer left shaft, driving or coasting: the friction
    # holds the difference in that sense.
    assert left - right == pytest.approx(np.sign(total) * capacity, rel=1e-9)


def _frequencies(model, point="drive-3"):
    modes = modal_analysis(linearize(model, point))
    return np.array([m.frequency for m in modes.modes if not m.rigid_body])


def test_the_linear_model_is_the_locked_or_the_open_differential():
    # Same matrices as the locked/open models: the frequencies agree to rounding (1e-12).
    holding = _frequencies(_differential(kind="limited_slip", bias_ratio=2.0))
    slipping = _frequencies(_differential(kind="limited_slip", bias_ratio=1.4))
    assert holding == pytest.approx(_frequencies(_differential(kind="locked")), rel=1e-12)
    assert slipping == pytest.approx(_frequencies(read_model("compact-fwd")), rel=1e-12)
    assert len(holding) == len(slipping) - 1


def test_hb_takes_the_differential_as_the_operating_point_has_it():
    from torsionkit.nonlinear.harmonic.drivetrain import RPM, DrivetrainHB

    point = BUNDLED_POINTS["drive-3"]
    for bias, slipping in ((2.0, ()), (1.4, ("open_differential",))):
        hb = DrivetrainHB(_differential(kind="limited_slip", bias_ratio=bias), point, harmonics=4)
        assert hb.dt.slipping == slipping
    result = hb.solve_at(np.array([2000.0 * RPM]), stability=False)
    assert result.element_torque("isolator", 2.0)[0] > 0.0


def _error(**diff) -> str:
    data = model_to_dict(read_model("compact-fwd"))
    for c in data["component"]:
        if c["type"] == "differential":
            c.update(diff)
    with pytest.raises(ModelError) as err:
        model_from_dict(data, "axle.toml")
    return str(err.value)


@pytest.mark.parametrize(
    ("diff", "field", "value"),
    [
        ({"kind": "limited_slip"}, "bias_ratio", "needs preload > 0 or bias_ratio > 1"),
        ({"kind": "limited_slip", "bias_ratio": 0.8}, "bias_ratio", "0.8"),
        ({"kind": "limited_slip", "preload": "-5 N*m"}, "preload", "-5"),
        ({"kind": "open", "preload": "20 N*m"}, "preload", "limited_slip"),
    ],
)
def test_bad_limited_slip_parameters_name_file_field_and_value(diff, field, value):
    text = _error(**diff)
    for part in ("axle.toml", f"open_differential' > {field}", value):
        assert part in text


def test_model_file_accepts_units_for_the_preload():
    data = model_to_dict(read_model("compact-fwd"))
    for c in data["component"]:
        if c["type"] == "differential":
            c.update(kind="limited_slip", preload="2.5 kgf*m", bias_ratio=1.5)
    model = model_from_dict(data, "axle.toml")
    assert model.component("open_differential").preload == pytest.approx(2.5 * 9.80665, rel=1e-12)
