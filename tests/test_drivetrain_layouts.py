"""Rear-wheel drive, a layshaft gearbox and limited-slip differentials through every analysis.

One source of truth: the simulator's right-hand side, lowered from the same element laws and
couplings, has at each operating point the numerical Jacobian the linear model assembles from
the tangents (as tests/test_simulator.py holds for the reference car), here with two housings,
a layshaft box in an indirect and in the direct gear, and a limited-slip differential holding
and slipping. The harmonic balance runs on the layshaft box with its free gears.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from drivetrain_variants import component, layshaft, rear_wheel_drive, reference
from kernel_tangent import kernel_tangent
from torsionkit.linear.linearization import LinearBuilder
from torsionkit.toolkit.modelfile import model_from_dict
from torsionkit.toolkit.operating_points import operating_point, solve_operating_point


def _without_hysteresis(data: dict) -> dict:
    """Isolator friction left out: hysteresis has no tangent, its regularized law is steep."""
    for stage in component(data, "isolator")["stage"]:
        stage["hysteresis"] = 0.0
    component(data, "engine")["oscillating_inertia_included"] = True
    return data


def _limited_slip(bias: float) -> dict:
    data = reference()
    component(data, "open_differential").update(kind="limited_slip", bias_ratio=bias)
    return data


CASES = {
    "rear-wheel drive": (rear_wheel_drive, "drive-3"),
    "layshaft, 3rd": (layshaft, "drive-3"),
    "layshaft, direct 4th": (layshaft, "gear=4,rpm=2000,torque=60"),
    "limited-slip holding": (lambda: _limited_slip(2.0), "drive-3"),
    "limited-slip slipping": (lambda: _limited_slip(1.4), "coast-3"),
}


@pytest.mark.parametrize("case", list(CASES))
def test_jacobian_of_the_simulator_equals_the_linear_model(case):
    build, point = CASES[case]
    model = model_from_dict(_without_hysteresis(build()), case)
    state = solve_operating_point(model, operating_point(point))
    lin = LinearBuilder(state.drivetrain).build(state)
    k_num, c_num = kernel_tangent(state)
    # Central differences over 1e-9 rad of piecewise-linear laws away from their kinks: 1e-5
    # of the largest entry (the rounding at stiffnesses up to 5e5 N·m/rad).
    assert k_num == pytest.approx(lin.stiffness, abs=1e-5 * np.abs(lin.stiffness).max())
    assert c_num == pytest.approx(lin.damping, abs=1e-5 * np.abs(lin.damping).max())


def test_hb_with_the_free_gears_of_a_layshaft_box():
    from torsionkit.nonlinear.harmonic.drivetrain import RPM, DrivetrainHB
    from torsionkit.toolkit.operating_points import BUNDLED_POINTS

    model = model_from_dict(layshaft(), "layshaft-test")
    hb = DrivetrainHB(model, BUNDLED_POINTS["drive-3"], harmonics=6)
    result = hb.solve_at(np.array([2000.0 * RPM]), stability=False)
    # Free on their shafts in 3rd: gears 1, 2 (on the output shaft) and 5 (on the layshaft);
    # the direct 4th has no free gear. Each rests on a flank or lifts off: a finite margin.
    assert set(result.free_gear_meshes) == {"gear1.mesh", "gear2.mesh", "gear5.mesh"}
    for mesh in result.free_gear_meshes:
        assert np.all(np.isfinite(result.free_gear_margin(mesh)))
    assert result.element_torque("constant.mesh", 2.0)[0] > 0.0
    assert result.element_torque("gear3.mesh", 2.0)[0] > 0.0


def test_layshaft_ratios_carry_to_the_vehicle_speed():
    # Overall ratio i_c·i_3 = (29/17)·(22/29) = 22/17 and the final drive 65/16: the quasi-static
    # vehicle speed is ω_e·r_w/(i_c·i_3·i_f) (rounding only).
    model = model_from_dict(layshaft(), "layshaft-test")
    state = solve_operating_point(model, "drive-3")
    radius = 0.295
    expected = 2000 * math.pi / 30 * radius / (22 / 17 * 65 / 16)
    speed = state.speed("vehicle") * radius
    assert speed == pytest.approx(expected, rel=1e-12)
    assert dataclasses.replace(model, gear=4).gearbox.overall_ratio(4) == 1.0


def test_cli_checks_and_analyses_a_rear_wheel_drive_layshaft_file(tmp_path):
    # The three together in one model file written with units: rear axle carrier, layshaft box
    # with a direct gear, limited-slip rear differential. `check` assembles it in every gear and
    # neutral with both mountings; `modes` at a point in the direct gear agrees with the API.
    import json
    import subprocess
    import sys

    import tomli_w

    from torsionkit.linear import linearize, modal_analysis

    data = rear_wheel_drive(layshaft())
    component(data, "open_differential").update(
        kind="limited_slip", preload="40 N*m", bias_ratio=2.0
    )
    path = tmp_path / "rwd-layshaft.toml"
    path.write_text(tomli_w.dumps(data), encoding="utf-8")

    def run(*args):
        out = subprocess.run(
            [sys.executable, "-m", "torsionkit", *args],
            capture_output=True,
            text=True,
            check=False,
            timeout=600,
        )
        assert out.returncode == 0, out.stderr
        return out.stdout

    assert "axle_carrier" in run("info", str(path))
    run("check", str(path))
    point = "gear=4,rpm=2200,torque=80"
    modes = json.loads(run("modes", str(path), "--op", point, "--json"))
    found = [m["frequency_hz"] for m in modes["modes"] if not m["rigid_body"]]
    model = model_from_dict(data, "rwd-layshaft")
    expected = [
        m.frequency for m in modal_analysis(linearize(model, point)).modes if not m.rigid_body
    ]
    assert found == pytest.approx(expected, rel=1e-9)
