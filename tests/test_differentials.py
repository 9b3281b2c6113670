"""Differentials: open, locked and limited-slip, at operating points and in every analysis.

A locked differential puts the two half shafts in parallel between the case and the road: the
elastic network is statically indeterminate, and its static state comes from compatibility (the
force method). The closed forms: one deflection δ = T/(k_l + k_r) of both shafts, the torque
split k_l : k_r, and the stiffness k_l + k_r seen from the differential.
"""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys
import textwrap
import tomllib

import numpy as np
import pytest

from torsionkit.linear import linearize, modal_analysis
from torsionkit.toolkit import read_model
from torsionkit.toolkit.modelfile import model_from_dict
from torsionkit.toolkit.operating_points import solve_operating_point

K_LEFT, K_RIGHT = 11000.0, 7000.0
"""The reference vehicle's half-shaft stiffnesses. [N·m/rad]"""


def _with_differential(model, **changes):
    diff = model.component("open_differential")
    new = dataclasses.replace(diff, **changes)
    return dataclasses.replace(
        model, components=tuple(new if c is diff else c for c in model.components)
    )


def _replace(model, name, new):
    return dataclasses.replace(
        model, components=tuple(new if c.name == name else c for c in model.components)
    )


@pytest.fixture(scope="module")
def locked():
    return _with_differential(read_model("compact-fwd"), kind="locked")


SMALL_MODEL = textwrap.dedent(
    """\
    name = "locked-axle"
    description = "a differential case driving two half shafts to the road, locked"

    [[component]]
    type = "inertia"
    name = "case"
    inertia = "0.030 kg*m^2"

    [[component]]
    type = "inertia"
    name = "side_left"
    inertia = 0.0

    [[component]]
    type = "inertia"
    name = "side_right"
    inertia = 0.0

    [[component]]
    type = "differential"
    name = "axle"
    case = "case"
    left = "side_left"
    right = "side_right"
    kind = "locked"

    [[component]]
    type = "shaft"
    name = "halfshaft_left"
    upstream = "side_left"
    downstream = "wheel_left"
    stiffness = "11000 N*m/rad"

    [[component]]
    type = "shaft"
    name = "halfshaft_right"
    upstream = "side_right"
    downstream = "wheel_right"
    stiffness = "7000 N*m/rad"

    [[component]]
    type = "inertia"
    name = "wheel_left"
    inertia = "0.9 kg*m^2"

    [[component]]
    type = "inertia"
    name = "wheel_right"
    inertia = "0.9 kg*m^2"

    [[component]]
    type = "vehicle"
    name = "vehicle"
    mass = "1250 kg"
    rolling_radius = "0.295 m"
    wheels = ["wheel_left", "wheel_right"]
    """
)
J_CASE, J_WHEELS = 0.030, 2 * 0.9 + 1250.0 * 0.295**2


def test_locked_differential_splits_the_torque_by_stiffness(locked):
    # Equilibrium fixes the sum of the half-shaft torques (the same as with the open
    # differential: same loads, same rigid-body inertia); compatibility fixes one deflection.
    # The closed forms hold to rounding (1e-12 relative; the solve is one 1×1 system).
    shafts = ("halfshaft_left", "halfshaft_right")
    for point in ("drive-3", "coast-3", "idle-neutral"):
        opened = solve_operating_point(read_model("compact-fwd"), point)
        state = solve_operating_point(locked, point)
        left, right = (state.element(n) for n in shafts)
        total = sum(opened.element(n).torque for n in shafts)
        assert left.torque + right.torque == pytest.approx(total, rel=1e-12, abs=1e-9)
        assert left.deflection == pytest.approx(right.deflection, rel=1e-12, abs=1e-15)
        assert left.deflection == pytest.approx(total / (K_LEFT + K_RIGHT), rel=1e-12, abs=1e-15)
        if point != "idle-neutral":
            assert left.torque / right.torque == pytest.approx(K_LEFT / K_RIGHT, rel=1e-12)
    drive = solve_operating_point(locked, "drive-3")
    assert drive.element("halfshaft_left").torque == pytest.approx(184.50350706, rel=1e-9)


def test_locked_differential_with_a_nonlinear_shaft_is_solved_by_iteration(locked):
    # A half shaft with 2 deg of lash in parallel with a linear one: driving, both flanks
    # closed, k_l·δ + k_r·(δ − lash/2) = T; coasting at a torque the linear shaft carries inside
    # the lash, the contact rests in its lash with no torque (Brent's method to 1e-13).
    from torsionkit.toolkit.components import Backlash

    lash = math.radians(2.0)
    model = _replace(
        locked,
        "halfshaft_right",
        Backlash(
            name="halfshaft_right",
            upstream="side_right",
            downstream="wheel_front_right",
            lash=lash,
            stiffness=K_RIGHT,
        ),
    )
    drive = solve_operating_point(model, "drive-3")
    left, right = drive.element("halfshaft_left"), drive.element("halfshaft_right")
    total = left.torque + right.torque
    delta = (total + K_RIGHT * lash / 2) / (K_LEFT + K_RIGHT)
    assert (left.deflection, right.deflection) == pytest.approx((delta, delta), rel=1e-10)
    assert right.state == "drive flank"
    coast = solve_operating_point(model, "coast-3")
    left, right = coast.element("halfshaft_left"), coast.element("halfshaft_right")
    assert right.torque == 0.0
    assert right.state == "in lash"
    assert abs(left.deflection) < lash / 2
    assert left.deflection == pytest.approx(left.torque / K_LEFT, rel=1e-12)


def test_locked_axle_mode_sees_the_two_shafts_in_parallel():
    # Case against the road through k_l + k_r: ω² = (k_l + k_r)·(1/J_case + 1/J_road), with
    # J_road the wheels and the vehicle mass at the wheels (eigenvalue to 1e-10 relative).
    model = model_from_dict(tomllib.loads(SMALL_MODEL))
    modes = modal_analysis(linearize(model, None))
    flexible = [m for m in modes.modes if not m.rigid_body]
    assert len(flexible) == 1
    omega = math.sqrt((K_LEFT + K_RIGHT) * (1 / J_CASE + 1 / J_WHEELS))
    assert flexible[0].frequency == pytest.approx(omega / (2 * math.pi), rel=1e-10)


def test_modes_and_hb_at_drive_3_with_a_locked_differential(locked):
    from torsionkit.nonlinear.harmonic.drivetrain import RPM, DrivetrainHB
    from torsionkit.toolkit.operating_points import BUNDLED_POINTS

    lin = linearize(locked, "drive-3")
    opened = linearize(read_model("compact-fwd"), "drive-3")
    # locked, the side gears move with the case: one coordinate fewer than open
    assert len(lin.coordinates) == len(opened.coordinates) - 1
    modes = modal_analysis(lin)
    assert all(np.isfinite(m.frequency) for m in modes.modes)
    hb = DrivetrainHB(locked, BUNDLED_POINTS["drive-3"], harmonics=6)
    result = hb.solve_at(np.array([2000.0 * RPM]), stability=False)
    assert result.element_torque("isolator", 2.0)[0] > 0.0
    assert result.element_torque("halfshaft_left", 2.0)[0] > 0.0


def test_cli_modes_of_a_locked_axle_file(tmp_path):
    path = tmp_path / "locked-axle.toml"
    path.write_text(SMALL_MODEL)
    out = subprocess.run(
        [sys.executable, "-m", "torsionkit", "modes", str(path), "--json"],
        capture_output=True,
        text=True,
        check=False,
        timeout=600,
    )
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    omega = math.sqrt((K_LEFT + K_RIGHT) * (1 / J_CASE + 1 / J_WHEELS))
    frequencies = [m["frequency_hz"] for m in data["modes"] if not m["rigid_body"]]
    assert frequencies == pytest.approx([omega / (2 * math.pi)], rel=1e-9)
