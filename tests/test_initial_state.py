"""A maneuver starts in equilibrium: the control unit's first torque and the periodic firing.

Reference: the same run's own steady state a few engine cycles later (a long steady run of the
overrun), and the quasi-static trend of the cycle-mean speed, against which a started shuffle
mode (about 5 Hz) would stand out.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from torsionkit.nonlinear.timedomain.initial_state import first_instant
from torsionkit.nonlinear.timedomain.maneuvers import Maneuver
from torsionkit.toolkit import read_model

RPM = math.pi / 30.0
DATA = Path(__file__).parent / "data"


@pytest.fixture(scope="module")
def maps():
    from torsionkit.nonlinear.engine.controller import maps_for

    return maps_for(read_model("compact-fwd").engine)


def _tip_in(duration: float = 0.8) -> Maneuver:
    """Overrun in 3rd from 2000 rpm (fuel cut), a tip-in to 0.5 in the last 50 ms."""
    return Maneuver(
        "tip-in-3",
        3,
        2000 * RPM,
        duration,
        (0.0, duration - 0.05, duration),
        (0.0, 0.0, 0.5),
        idle_target=850 * RPM,
    )


def test_first_instant_is_the_control_units_decision(maps):
    engine = read_model("compact-fwd").engine
    overrun = first_instant(engine, maps, _tip_in())
    # Request 0 above the fuel-cut speed: the cylinders are motored from the first interval on.
    assert not overrun.fuel
    assert not overrun.control.firing
    assert overrun.torque == pytest.approx(maps.motored(2000 * RPM), abs=1e-12)
    driven = Maneuver("drive", 3, 2000 * RPM, 1.0, (0.0,), (0.5,))
    first = first_instant(engine, maps, driven)
    assert first.fuel
    assert first.request == 0.5
    assert first.torque == pytest.approx(maps.torque(2000 * RPM, 0.5), abs=1e-12)
    # The A/C on from t = 0 loads the crank by its torque (the maps hold the alternator only).
    cooled = Maneuver("drive", 3, 2000 * RPM, 1.0, (0.0,), (0.5,), air_conditioning_on_at=0.0)
    extra = engine.accessories.air_conditioning
    assert first_instant(engine, maps, cooled).torque == pytest.approx(first.torque - extra)


def _diesel_car(folder) -> str:
    """Write the compact car with the six-cylinder diesel of the engine tests; return its path."""
    from torsionkit.datasets import BUNDLED

    car = BUNDLED["compact-fwd"].file.read_text(encoding="utf-8")
    diesel = (DATA / "engines" / "diesel-i6.toml").read_text(encoding="utf-8")
    start = car.index('[[component]]\ntype = "engine"')
    end = car.index("# ---------------------------------------------------------------- clutch")
    engine = diesel[diesel.index("[[component]]") :]
    text = car[:start] + engine + "\n" + car[end:]
    text = text.replace('capacity = "250 N*m"', 'capacity = "700 N*m"', 1)
    path = folder / "diesel-car.toml"
    path.write_text(text, encoding="utf-8")
    return str(path)


@pytest.mark.parametrize(
    ("vehicle", "order"),
    [("compact-fwd", 2.0), ("diesel", 3.0)],
)
def test_overrun_before_a_tip_in_starts_on_the_steady_firing_fluctuation(vehicle, order, tmp_path):
    from torsionkit.nonlinear.engine.controller import maps_for
    from torsionkit.nonlinear.timedomain.simulation import simulate

    model = read_model(vehicle if vehicle != "diesel" else _diesel_car(tmp_path))
    man = _tip_in()
    run = simulate(model, man, maps=maps_for(model.engine))
    # The firing-order crank-speed fluctuation of the first revolution equals that of the
    # steady overrun that follows (revolutions 2-9, 0.03-0.27 s, their trend with the falling
    # speed extrapolated back to the first): 1 %. Started from the quasi-static state alone, the
    # four-cylinder's is 13 % high (9.06 against 8.0 rpm), the six-cylinder diesel's 14 % in
    # its second revolution.
    tracked = run.orders[("crank", order)]
    assert tracked.time[0] < 0.05
    later = slice(1, 9)
    fit = np.polyfit(tracked.time[later], tracked.amplitude[later], 1)
    steady = float(np.polyval(fit, tracked.time[0]))
    assert tracked.amplitude[0] == pytest.approx(steady, rel=0.01)
    # No shuffle: the engine-cycle mean speed follows its quadratic (quasi-static) trend until
    # the tip-in within 5 % of the firing fluctuation. A start under the fired engine's torque
    # while the fuel is cut sets the shuffle off: 11 rpm on the four-cylinder, 42 rpm on the
    # diesel, more than their firing fluctuations (8 and 3.3 rpm).
    theta, t = run.crank_angle(), run.time
    edges = np.arange(theta[0], theta[-1], 4 * math.pi)
    times = np.interp(edges, theta, t)
    means = np.diff(edges) / np.diff(times)
    middle = 0.5 * (times[1:] + times[:-1])
    before = middle < man.request_times[1]
    trend = np.polyval(np.polyfit(middle[before], means[before], 2), middle[before])
    assert np.max(np.abs(means[before] - trend)) < 0.05 * steady
