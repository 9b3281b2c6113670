"""Results are data: immutable, with to_dict (JSON) and to_dataframe holding the same numbers.

Each analysis's result is frozen (a field cannot be reassigned), serializes to JSON, and its
table repeats its own arrays exactly; analyses that build on a result take it as an argument.
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from torsionkit.linear import linearize, modal_analysis
from torsionkit.linear.campbell_diagram import campbell
from torsionkit.nonlinear.harmonic.drivetrain import DrivetrainHB
from torsionkit.nonlinear.timedomain.lowering import lower, static_coordinates
from torsionkit.nonlinear.timedomain.simulation import run_free
from torsionkit.toolkit import read_model
from torsionkit.toolkit.operating_points import BUNDLED_POINTS, solve_operating_point

RPM = math.pi / 30


@pytest.fixture(scope="module")
def model():
    return read_model("compact-fwd")


def _frozen(result) -> None:
    field = dataclasses.fields(result)[0].name
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(result, field, None)


def test_modal_result(model):
    modes = modal_analysis(linearize(model, "drive-3"))
    _frozen(modes)
    data = json.loads(json.dumps(modes.to_dict()))
    table = modes.to_dataframe()
    assert len(table) == len(modes.modes)
    np.testing.assert_array_equal(table["frequency_hz"], [m.frequency for m in modes.modes])
    assert [m["frequency_hz"] for m in data["modes"]] == list(table["frequency_hz"])


def test_campbell_result(model):
    result = campbell(
        model, np.linspace(1000, 3000, 5) * RPM, gears=[3], conditions={"drive": 60.0}
    )
    _frozen(result)
    data = json.loads(json.dumps(result.to_dict(), default=str))
    table = result.to_dataframe()
    branch = result.branches[0]
    assert len(table) == branch.frequencies.size
    first = table[table["mode_index"] == 1]
    np.testing.assert_array_equal(first["frequency_hz"], branch.frequencies[:, 1])
    np.testing.assert_array_equal(first["rpm"], branch.speeds / RPM)
    assert data["branches"][0]["modes"][1]["frequency_hz"] == list(first["frequency_hz"])


def test_harmonic_balance_result(model):
    hb = DrivetrainHB(model, BUNDLED_POINTS["coast-3"], harmonics=8)
    result = hb.sweep(1500 * RPM, 1600 * RPM, points=3, stability=False)
    _frozen(result)
    data = json.loads(json.dumps(result.to_dict(orders=[2.0])))
    table = result.to_dataframe(orders=[2.0])
    assert len(table) == len(result.branch.solutions)
    np.testing.assert_array_equal(table["isolator_nm"], result.element_torque("isolator", 2.0))
    assert [p["amplitudes"]["isolator"]["2"] for p in data["points"]] == list(table["isolator_nm"])


def test_simulation_result(model):
    state = solve_operating_point(model, "drive-3")
    low = lower(state.drivetrain)
    q0, v0 = static_coordinates(low, state)
    result = run_free(low, q0, v0, 0.05)
    _frozen(result)
    data = json.loads(json.dumps(result.to_dict()))
    table = result.to_dataframe()
    assert len(table) == result.time.size == data["steps"]
    np.testing.assert_array_equal(table["time_s"], result.time)
    contacts = data["events"]["gear3.mesh"]["contact_entries"]
    k = low.names.index("gear3.mesh")
    assert contacts == int(np.sum((result.events[:, 1] == k) & (result.events[:, 2] == 1)))
    assert data["duration_s"] == pytest.approx(0.05, abs=1e-12)
