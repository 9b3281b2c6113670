"""Harmonic balance on a speed grid.

``--points`` speeds, refinement points counted apart, speeds in messages in rpm.
"""

import json
import subprocess
import sys

import numpy as np
import pytest

from torsionkit.nonlinear.harmonic.drivetrain import RPM, DrivetrainHB
from torsionkit.nonlinear.harmonic.grid import on_grid
from torsionkit.toolkit.modelfile import read_model
from torsionkit.toolkit.operating_points import operating_point
from torsionkit.toolkit.wording import speed_text, speeds_in_rpm


@pytest.fixture(scope="module")
def coast_sweep():
    hb = DrivetrainHB(read_model("compact-fwd"), operating_point("coast-3"), harmonics=8)
    # the isolator's resonance region: the continuation refines where the response grows fast
    return hb, hb.sweep(2300 * RPM, 3000 * RPM, points=12, stability=False)


def test_the_grid_holds_exactly_the_speeds_asked_for(coast_sweep):
    _, sweep = coast_sweep
    speeds = np.linspace(2300, 3000, 12) * RPM
    grid = on_grid(sweep, speeds, stability=False)
    assert len(sweep.speeds) > 12  # the continuation's own points: more than asked for
    np.testing.assert_allclose(grid.result.speeds, speeds, rtol=1e-12)
    assert grid.refinement_points == len(sweep.speeds) - 12
    assert grid.missed == []


def test_a_grid_point_is_the_solution_solved_on_its_own_at_that_speed(coast_sweep):
    # second method: the forcing homotopy at that speed alone (DrivetrainHB.solve_at); both
    # Newton to 1e-8 of the forcing, so the order-2 isolator torques agree to 1e-6
    hb, sweep = coast_sweep
    speed = float(np.linspace(2300, 3000, 12)[7] * RPM)
    grid = on_grid(sweep, [speed], stability=False).result
    alone = hb.solve_at([speed], stability=False)
    a = grid.element_torque("isolator", 2.0)[0]
    b = alone.element_torque("isolator", 2.0)[0]
    assert a == pytest.approx(b, rel=1e-6)
    assert a > 1.0  # near the resonance, not a trivial point [N·m]


def test_continuation_messages_give_the_speed_in_rpm(coast_sweep):
    _, sweep = coast_sweep
    failures = sweep.branch.failures
    assert failures  # steps rejected where the tangent turns (near the resonance)
    assert not any("p = " in f for f in failures)
    assert all(" rpm" in f for f in failures)
    assert speeds_in_rpm(["p = 262.097, step 2.50e-02: rejected"]) == [
        "2503 rpm, step 2.50e-02: rejected"  # 262.097 rad/s · 30/π = 2502.8 rpm
    ]
    assert speed_text(80 * RPM) == "80.0 rpm"


HB = [sys.executable, "-m", "torsionkit", "hb", "compact-fwd", "--op", "coast-3"]
HB += ["--rpm", "2300:3000", "--harmonics", "8", "--points", "12"]


def test_cli_hb_points_is_the_number_of_speeds():
    out = subprocess.run(
        [*HB, "--json"],
        capture_output=True,
        text=True,
        check=False,
        timeout=600,
    )
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    rpm = [p["rpm"] for p in data["points"]]
    np.testing.assert_allclose(rpm, np.linspace(2300, 3000, 12), rtol=1e-9)
    assert data["speeds"] == 12
    assert data["refinement_points"] > 0
    assert all(isinstance(p["stable"], bool) for p in data["points"])
    assert not any("p = " in f for f in data["failures"])
    text = subprocess.run(
        HB,
        capture_output=True,
        text=True,
        check=False,
        timeout=600,
    )
    assert "harmonic balance at 12 speeds 2300-3000 rpm" in text.stdout
    steps = [ln for ln in text.stdout.splitlines() if ln.startswith("  continuation: ")]
    assert steps  # the rejected steps near the resonance, each at its speed in rpm
    assert all(" rpm" in ln and "p = " not in ln for ln in steps)
    assert f"{data['refinement_points']} refinement points" in text.stdout


def test_order_tracking_names_a_crank_speed_too_low_to_track_in_rpm():
    from torsionkit.errors import NumericalError
    from torsionkit.nonlinear.signals.order_tracking import resample_to_angle

    speed = 1e-7  # [rad/s]: 9.55e-07 rpm
    t = np.linspace(0.0, 1.0, 101)
    with pytest.raises(NumericalError) as info:
        resample_to_angle("n", t, np.ones_like(t), lambda x: speed * x, lambda a: a / speed)
    assert "the crank speed falls to 9.55e-07 rpm" in str(info.value)
    assert "rad/s" not in str(info.value)
