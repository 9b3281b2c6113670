"""Centrifugal pendulum absorber, linearized: closed forms of the order-tuned absorber."""

import math

import numpy as np
import pytest

from order_levels import order_level
from torsionkit.errors import ConfigurationError, ModelError
from torsionkit.linear import linearize, modal_analysis
from torsionkit.linear.frequency import frequency_response
from torsionkit.toolkit import assemble, model_from_dict, read_model
from torsionkit.toolkit.operating_points import OperatingPoint

RPM = math.pi / 30.0
COUNT, MASS, R, r = 4, 0.25, 0.08, 0.02  # n = √(R/r) = 2: tuned to order 2


def rotor(carrier=0.05, **absorber) -> dict:
    """Return a free rotor ``carrier`` with a pendulum absorber ``cpa``."""
    fields = {
        "type": "pendulum_absorber",
        "name": "cpa",
        "carrier": "carrier",
        "count": COUNT,
        "mass": f"{MASS * 1000} g",
        "path_centre_radius": f"{R * 1000} mm",
        "path_radius": f"{r * 1000} mm",
    }
    fields.update(absorber)
    return {
        "name": "rotor",
        "mounts": "fixed",
        "component": [{"type": "inertia", "name": "carrier", "inertia": carrier}, fields],
    }


def spinning(rpm: float) -> OperatingPoint:
    return OperatingPoint("spinning", None, rpm * RPM, 0.0)


def test_the_pendulums_inertia_and_order():
    model = model_from_dict(rotor())
    cpa = next(c for c in model.components if c.type == "pendulum_absorber")
    assert cpa.tuning_order == pytest.approx(2.0, rel=1e-14)
    assert cpa.inertia == pytest.approx(COUNT * MASS * (R + r) ** 2, rel=1e-14)


@pytest.mark.parametrize("rpm", [1000.0, 3000.0])
def test_natural_frequency_is_the_tuning_order_times_the_speed(rpm):
    # Pendulums of inertia J_p on their centrifugal spring J_p·n²·Ω², the carrier J free: the
    # two-inertia closed form ω² = n²Ω²·(J + J_p)/J; on a carrier a million times heavier the
    # pendulums swing at n·Ω (Thomson, Theory of Vibration, §5.7). Exact to rounding.
    jp = COUNT * MASS * (R + r) ** 2
    speed = rpm * RPM
    for j in (0.05, 0.05e6):
        f = modal_analysis(linearize(model_from_dict(rotor(carrier=j)), spinning(rpm))).frequencies
        assert f[1] * 2 * math.pi == pytest.approx(2.0 * speed * math.sqrt((j + jp) / j), rel=1e-9)
    assert f[1] * 2 * math.pi == pytest.approx(2.0 * speed, rel=1e-6)


def test_carrier_response_vanishes_at_the_tuning_order():
    # The carrier J under a torque at ω has the receptance −1/(ω²·J_eff) with the absorber's
    # effective inertia J_eff = J + J_p/(1 − ω²/(n²Ω²)) (closed form of the tuned absorber);
    # at ω = n·Ω (order 2 at 2000 rpm) the undamped carrier stands still. To 1e-9.
    jp, j, speed = COUNT * MASS * (R + r) ** 2, 0.05, 2000 * RPM
    lin = linearize(model_from_dict(rotor(carrier=j)), spinning(2000.0))
    orders = np.array([0.5, 1.0, 1.5, 2.5, 4.0])
    fr = frequency_response(lin, ["carrier"], ["carrier.angle"], orders * speed / (2 * math.pi))
    w = orders * speed
    expected = -1.0 / (w**2 * (j + jp / (1.0 - w**2 / (2.0 * speed) ** 2)))
    np.testing.assert_allclose(fr.response[0, 0].real, expected, rtol=1e-9)
    at_tuning = frequency_response(lin, ["carrier"], ["carrier.angle"], [2 * speed / (2 * math.pi)])
    assert abs(at_tuning.response[0, 0, 0]) < 1e-9 * abs(expected).max()


def test_bad_absorber_parameters_name_file_field_and_value():
    with pytest.raises(ModelError) as info:
        model_from_dict(rotor(path_radius="-2 mm"), source="cpa.toml")
    text = str(info.value)
    assert "cpa.toml" in text
    assert "path_radius" in text
    assert "-2 mm" in text
    with pytest.raises(ModelError) as info:
        model_from_dict(rotor(carrier_name="x"), source="cpa.toml")
    assert "carrier_name" in str(info.value)


def test_the_simulator_refuses_the_linearized_absorber():
    from torsionkit.nonlinear.timedomain.lowering import lower

    with pytest.raises(ConfigurationError, match="pendulum absorber 'cpa'"):
        lower(assemble(model_from_dict(rotor()), None, None))


def test_bundled_absorber_lowers_order_2_at_the_transmission_input():
    # compact-fwd-dmf-cpa (the pendulums on the secondary, order 2.05) against compact-fwd-dmf
    # in the linear order response at drive-3 (60 N·m, 3rd gear): order 2 at the transmission
    # input at least 3× lower at every speed of 1200-4000 rpm (measured 4.7-5.7×); and the
    # pendulums' mode runs on an order line: its frequency over the engine speed is the same at
    # 1500 and 3500 rpm to 1 % (measured 2.24 and 2.22 per rev, 0.8 % apart: the carrier and
    # the drivetrain, whose modes do not scale with speed, couple it a little).
    speeds = np.arange(1200.0, 4001.0, 100.0) * RPM
    amplitude = {
        n: order_level(n, 3, 60.0, speeds, "input_shaft", 2.0)
        for n in ("compact-fwd-dmf", "compact-fwd-dmf-cpa")
    }
    assert (amplitude["compact-fwd-dmf"] >= 3.0 * amplitude["compact-fwd-dmf-cpa"]).all()
    model = read_model("compact-fwd-dmf-cpa")
    per_rpm = []
    for rpm in (1500.0, 3500.0):
        point = OperatingPoint("drive", 3, rpm * RPM, 60.0)
        modes = modal_analysis(linearize(model, point)).modes
        swing = max(modes, key=lambda m: m.strain_energy.get("cpa.swing", 0.0))
        per_rpm.append(swing.frequency * 60.0 / rpm)
    assert per_rpm[0] == pytest.approx(per_rpm[1], rel=0.01)
    assert per_rpm[0] > 2.05  # above the tuning order: the carrier moves with the pendulums
