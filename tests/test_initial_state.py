"""A maneuver starts in equilibrium: the control unit's first torque and the periodic firing.

Reference: the same run's own steady state a few engine cycles later (a long steady run of the
overrun), and the quasi-static trend of the cycle-mean speed, against which a started shuffle
mode (about 5 Hz) would stand out.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from torsionkit.nonlinear.timedomain.initial_state import first_instant
from torsionkit.nonlinear.timedomain.maneuvers import Maneuver
from torsionkit.toolkit import read_model

RPM = math.pi / 30.0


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


def test_overrun_before_a_tip_in_starts_on_the_steady_firing_fluctuation(maps):
    from torsionkit.nonlinear.timedomain.simulate import simulate

    man = _tip_in()
    run = simulate(read_model("compact-fwd"), man, maps=maps)
    # The order-2 crank-speed fluctuation of the first revolution equals that of the steady
    # overrun that follows (revolutions 2-6, 0.03-0.18 s, while the speed drops by 0.4 %): 1 %.
    # Started from the quasi-static state alone it is 13 % high (9.06 against 8.0 rpm).
    order2 = run.orders[("crank", 2.0)]
    assert order2.time[0] < 0.05
    steady = float(np.mean(order2.amplitude[1:6]))
    assert order2.amplitude[0] == pytest.approx(steady, rel=0.01)
    # No shuffle: the engine-cycle mean speed follows its quadratic (quasi-static) trend until
    # the tip-in within 5 % of the firing fluctuation. A start under the fired engine's torque
    # while the fuel is cut sets the shuffle off at 11 rpm, more than the firing fluctuation.
    theta, t = run.crank_angle(), run.time
    edges = np.arange(theta[0], theta[-1], 4 * math.pi)
    times = np.interp(edges, theta, t)
    means = np.diff(edges) / np.diff(times)
    middle = 0.5 * (times[1:] + times[:-1])
    before = middle < man.request_times[1]
    trend = np.polyval(np.polyfit(middle[before], means[before], 2), middle[before])
    assert np.max(np.abs(means[before] - trend)) < 0.05 * steady
