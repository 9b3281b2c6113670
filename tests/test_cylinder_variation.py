"""Cylinder-to-cylinder variation: half orders from one cylinder's gas torque scaled by 1 + ε.

Closed form: cylinder j contributes (T_k + (s_j − 1)·G_k)·e^{−ikφ_j} to order k (T_k, G_k one
cylinder's total and gas-torque coefficients, φ_j its firing angle). With even firing the
equal parts cancel at every order that is not a multiple of cylinders/2, so that with cylinder m
at 1 + ε the orders 0.5, 1, 1.5 of the crank torque are exactly ε·G_k·e^{−ikφ_m}, and nothing
with ε = 0. G_k is taken here by the FFT of the cylinder's gas torque, a second path beside the
harmonics' own; the time-domain crank torque summed over the cylinders is a third.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from torsionkit.errors import ModelError
from torsionkit.linear.linearization import linearize
from torsionkit.linear.orders import order_response
from torsionkit.nonlinear.engine.excitation import cylinder_torque_parts
from torsionkit.nonlinear.engine.model import CylinderControl, EngineModel
from torsionkit.toolkit import read_model
from torsionkit.toolkit.modelfile import model_from_dict

RPM = math.pi / 30.0
SPEED = 2000 * RPM
CONTROL = CylinderControl(0.6e5, 14.6, math.radians(-20), math.radians(50))
HALF_ORDERS = (0.5, 1.0, 1.5)
PERTURBED = 3  # cylinder number


@pytest.fixture(scope="module")
def model():
    return read_model("compact-fwd")


def _varied(model, epsilon: float):
    scaling = [1.0] * model.engine.cylinders
    scaling[PERTURBED - 1] = 1.0 + epsilon
    engine = dataclasses.replace(model.engine, cylinder_scaling=tuple(scaling))
    return dataclasses.replace(
        model, components=tuple(engine if c is model.engine else c for c in model.components)
    )


def _steady(model):
    return EngineModel(model.engine).steady_state(SPEED, CONTROL)


def test_half_orders_of_one_varied_cylinder_against_the_closed_form(model):
    epsilon = 0.05
    varied = _varied(model, epsilon)
    steady = _steady(varied)
    harmonics = steady.harmonics
    total = harmonics.total()
    # G_k: the FFT of cylinder 1's gas torque over its cycle (its pressure at its own angle).
    gas, _ = cylinder_torque_parts(varied.engine, steady.angle, steady.pressure[0], SPEED)
    spectrum = 2.0 * np.fft.rfft(gas) / gas.size
    firing = abs(total[np.isclose(harmonics.orders, 2.0)][0])
    phase = varied.engine.phases[PERTURBED - 1]
    for k in HALF_ORDERS:
        i = int(np.flatnonzero(np.isclose(harmonics.orders, k))[0])
        closed = epsilon * spectrum[round(2 * k)] * np.exp(-1j * k * phase)
        # The equal parts cancel to round-off of the firing order's size (1e-12 of it).
        assert total[i] == pytest.approx(closed, abs=1e-12 * firing)
        assert abs(closed) > 1e-3 * firing  # a half order well above the round-off
    # The crank torque summed in the time domain over the cylinders has the same half orders.
    crank = 2.0 * np.fft.rfft(steady.gas_torque + steady.inertia_torque) / steady.angle.size
    for k in (*HALF_ORDERS, 2.0, 4.0):
        i = int(np.flatnonzero(np.isclose(harmonics.orders, k))[0])
        assert crank[round(2 * k)] == pytest.approx(total[i], abs=1e-9 * firing)
    # The mean indicated pressure of the varied cylinder carries its factor.
    assert steady.imep[PERTURBED - 1] == pytest.approx((1 + epsilon) * steady.imep[0], rel=1e-12)


def test_equal_cylinders_have_no_half_orders(model):
    for m in (model, _varied(model, 0.0)):
        harmonics = _steady(m).harmonics
        total = harmonics.total()
        firing = abs(total[np.isclose(harmonics.orders, 2.0)][0])
        for k in HALF_ORDERS:
            assert abs(total[np.isclose(harmonics.orders, k)][0]) < 1e-12 * firing


def test_half_orders_in_the_linear_order_response(model):
    point = "gear=3,rpm=2000,torque=60"
    outputs = ["engine", "isolator"]
    speeds = np.array([1500.0, 2500.0]) * RPM

    def response(m):
        engine = EngineModel(m.engine)
        return order_response(
            linearize(m, point),
            lambda w: engine.steady_state(w, CONTROL).harmonics,
            speeds,
            outputs,
            np.array([*HALF_ORDERS, 2.0]),
        )

    nominal = response(model)
    small, large = response(_varied(model, 0.02)), response(_varied(model, 0.04))
    for o, name in enumerate(outputs):
        for k in range(len(HALF_ORDERS)):
            # Linear in ε (the variation scales a fixed gas torque): doubling ε doubles them.
            assert large.response[o, k] == pytest.approx(2 * small.response[o, k], rel=1e-9)
            assert np.all(np.abs(small.response[o, k]) > 0.0)
            assert np.all(np.abs(nominal.response[o, k]) < 1e-9 * nominal.amplitude(name, 2.0))
        # The firing order moves by the varied cylinder's ε·G_2, linearly in ε as well.
        change = small.response[o, -1] - nominal.response[o, -1]
        assert large.response[o, -1] - nominal.response[o, -1] == pytest.approx(
            2 * change, rel=1e-9
        )


def test_a_scaling_per_cylinder_is_checked():
    import tomllib

    from torsionkit.datasets import BUNDLED

    data = tomllib.loads(BUNDLED["compact-fwd"].file.read_text(encoding="utf-8"))
    engine = next(c for c in data["component"] if c["type"] == "engine")
    engine["cylinder_scaling"] = [1.0, 1.02, 0.98]
    with pytest.raises(ModelError) as err:
        model_from_dict(data, "variation.toml")
    for part in ("variation.toml", "cylinder_scaling", "4 entries"):
        assert part in str(err.value)
    engine["cylinder_scaling"] = [1.0, 1.02, 0.98, 1.0]
    assert model_from_dict(data, "variation.toml").engine.gas_scaling == (1.0, 1.02, 0.98, 1.0)


def test_half_orders_in_the_simulator(model):
    # On a dyno at 2000 rpm, 60 N·m in 3rd, the simulator's per-cylinder gas torque with the
    # third cylinder at 1 + ε: the half orders of the engine speed (over engine-cycle windows)
    # grow with ε, doubling with it to the second-order terms of the isolator's and the
    # thermodynamics' response (measured 1.6-2 %: 5 %); with ε = 0 what is left (the
    # controller's per-firing-interval steps, 3 % of the ε = 0.05 values) stays below 10 %.
    # (verify_with_engine, the harmonic balance against a 2 s run at this point, gives orders
    # 0.5 and 1.5 within 2.5 %.)
    from torsionkit.nonlinear.engine.controller import maps_for
    from torsionkit.nonlinear.timedomain.maneuvers import Maneuver
    from torsionkit.nonlinear.timedomain.simulation import simulate
    from torsionkit.nonlinear.verification import held_speed_model

    maps = maps_for(model.engine)
    man = Maneuver("held", 3, SPEED, 0.6, (0.0,), (maps.request_for(SPEED, 60.0),))

    def half_orders(epsilon):
        run = simulate(
            held_speed_model(_varied(model, epsilon)),
            man,
            maps=maps,
            order_signals=("engine",),
            orders=HALF_ORDERS,
            cycle_windows=True,
        )
        out = []
        for k in HALF_ORDERS:
            track = run.orders[("engine", k)]
            out.append(float(np.mean(track.amplitude[track.time >= 0.3])))
        return np.array(out)

    nominal, small, large = half_orders(0.0), half_orders(0.05), half_orders(0.10)
    assert np.all(small > 0.03)  # rad/s, orders 0.5, 1, 1.5
    np.testing.assert_allclose(large, 2 * small, rtol=0.05)
    assert np.all(nominal < 0.1 * small)
