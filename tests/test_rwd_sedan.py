"""The bundled rear-wheel-drive turbo-diesel sedan ``rwd-sedan-i6d`` and its study.

Its reaction paths, modes, engine and a fast screen of ``rwd-sedan-i6d-study``, each against
a closed form or a second method of the toolkit.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest

from torsionkit.linear import linearize, modal_analysis
from torsionkit.toolkit import read_model
from torsionkit.toolkit.operating_points import OperatingPoint, solve_operating_point

RPM = math.pi / 30.0
NAME = "rwd-sedan-i6d"


@pytest.fixture(scope="module")
def model():
    return read_model(NAME)


STEADY = OperatingPoint("steady-3", 3, 2000 * RPM, None)
"""Third gear at 2000 rpm, the engine torque balancing drag and road load: no acceleration."""


def test_mounts_react_the_propshaft_and_the_carrier_the_axle(model):
    # Quasi-static equilibrium of each body with its rotors (tests/test_reaction_bodies.py
    # derives it): the powertrain's mounts react the torque that leaves it through the
    # propshaft, the axle carrier's mounts the sum of the half-shaft torques (hypoid final
    # drive: the propshaft's torque about its own axis does not pitch the carrier). To the
    # static solve's rounding, 1e-9. A front-wheel-drive housing would react the whole axle
    # torque, 3.1 times the propshaft's here.
    state = solve_operating_point(model, STEADY)
    dt = state.drivetrain
    assert dt.housings == ("housing", "axle_carrier")
    propshaft = state.element("propshaft_front").torque
    axle = state.element("halfshaft_left").torque + state.element("halfshaft_right").torque
    out, side = dt.sense[dt.dof_index("output_shaft")], dt.sense[dt.dof_index("side_left")]
    assert all(abs(a) < 1e-9 for a in state.acceleration.values())
    assert propshaft > 20.0  # the road load at 2000 rpm in 3rd, not a vanishing torque
    assert -state.element("mounts").torque == pytest.approx(out * propshaft, rel=1e-9)
    assert -state.element("axle_carrier.mounts").torque == pytest.approx(side * axle, rel=1e-9)
    # The axle carries 40/13 times the propshaft's torque (the final drive's ratio; nothing
    # between them accelerates or drags).
    assert abs(axle) == pytest.approx(abs(propshaft) * 40 / 13, rel=1e-9)


def test_the_shuffle_strains_the_half_shafts_not_the_mounts(model):
    # Rear-wheel drive: the powertrain mounts see the propshaft torque only, so the first
    # elastic mode (shuffle, 4-6 Hz for a 1650 kg car in 3rd) strains the half shafts and the
    # isolator; the mounts take under 1 % of its strain energy (with one housing reacting the
    # whole axle torque they took 17 %).
    modes = modal_analysis(linearize(model, "drive-3")).modes
    shuffle = next(m for m in modes if m.frequency > 0.5)
    assert 4.0 < shuffle.frequency < 6.0
    halfshafts = shuffle.strain_energy["halfshaft_left"] + shuffle.strain_energy["halfshaft_right"]
    assert halfshafts > 0.5
    assert shuffle.strain_energy.get("mounts", 0.0) < 0.01
    # The propshaft's own mode lies where its stiffness against the gearbox output and the
    # pinion puts it (150-250 Hz); the isolator's near 57 Hz.
    strained = {max(m.strain_energy, key=m.strain_energy.get): m.frequency for m in modes[1:]}
    assert 150.0 < strained["propshaft_front"] < 250.0
    assert 45.0 < strained["isolator"] < 70.0


def test_the_diesel_idles_at_zero_request_and_reaches_full_load(model, tmp_path):
    # Load control by fuel quantity: the maps solve the fuel of zero brake torque at zero
    # request and of the full-load curve at full request, at each speed of their grid (the boost
    # map's speeds among them); the engine model's own steady state at those controls, a second
    # evaluation, meets them to the maps' solve (0.05 N·m measured; held to 0.5 N·m). At idle
    # the full-load curve is out of reach (the boost has not built: the smoke limit caps the
    # fuel), so full load is checked where the boost map is at its plateau.
    from torsionkit.nonlinear.engine.controller import maps_for
    from torsionkit.nonlinear.engine.model import EngineModel

    engine = model.engine
    em, maps = EngineModel(engine), maps_for(engine, cache_dir=tmp_path)
    idle = engine.control.idle_speed
    assert min(abs(maps.speeds - idle)) < 1e-9  # a grid speed
    state = em.steady_state(idle, maps.control(idle, 0.0))
    assert state.brake_torque == pytest.approx(0.0, abs=0.5)
    for rpm in (1500.0, 2500.0):
        w = rpm * RPM
        assert min(abs(maps.speeds - w)) < 1e-9
        torque = em.steady_state(w, maps.control(w, 1.0)).brake_torque
        assert torque == pytest.approx(engine.control.full_load_curve.at(w), abs=0.5)


def test_a_smoke_limit_at_or_below_stoichiometric_is_refused():
    import tomllib

    from torsionkit.datasets import BUNDLED
    from torsionkit.errors import ModelError
    from torsionkit.toolkit.modelfile import model_from_dict

    with BUNDLED[NAME].file.open("rb") as f:
        data = tomllib.load(f)
    engine = next(c for c in data["component"] if c["type"] == "engine")
    engine["control"]["smoke_limit"] = 0.95
    with pytest.raises(ModelError, match=r"control > smoke_limit") as err:
        model_from_dict(data, "sedan.toml")
    assert "sedan.toml" in str(err.value)
    assert "0.95" in str(err.value)


def test_fast_screen_of_the_bundled_study(tmp_path, model):
    # The study screened end to end with fast settings. Each flagged crossing of the isolator
    # mode lies where the Campbell diagram's order line meets that mode: n = 60·f/order [rpm]
    # with f the mode's frequency at the flag's operating point (the modal analysis, a second
    # method); the soft main stage moves the order-3 crossing down by about √(24/32) (the stage
    # stiffness dominates the isolator mode: between 0.85 and 0.95 of the baseline's speed).
    out = tmp_path / "screen"
    run = subprocess.run(
        [sys.executable, "-m", "torsionkit", "screen", f"{NAME}-study", "-o", str(out), "--fast"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert run.returncode == 0, run.stderr
    assert "Traceback" not in run.stderr
    summary = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    assert (out / "report.html").is_file()
    assert (out / "report.pdf").is_file()
    variants = {v["name"]: v for v in summary["variants"]}
    assert set(variants) == {"baseline", "soft-main-stage"}
    crossing = {}
    for name, variant in variants.items():
        flags = [f for f in variant["flagged"] if "isolator" in f["why"] and f["order"] == 3.0]
        assert flags, name
        for flag in flags:
            assert flag["rpm"] == pytest.approx(60.0 * flag["frequency_hz"] / 3.0, rel=1e-9)
        drive = next(f for f in flags if f["condition"] == "drive")
        crossing[name] = drive["rpm"]
    modes = modal_analysis(linearize(model, "drive-3")).modes
    isolator = max(modes[1:], key=lambda m: m.strain_energy.get("isolator", 0.0))
    # The Campbell diagram follows the mode over speed; this linearization is at one speed.
    assert crossing["baseline"] == pytest.approx(60.0 * isolator.frequency / 3.0, rel=0.01)
    assert 0.85 < crossing["soft-main-stage"] / crossing["baseline"] < 0.95
