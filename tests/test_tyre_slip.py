"""Slip tyres: the wheels and the vehicle mass joined by the longitudinal slip of each tyre."""

import copy
import math

import numpy as np
import pytest
from scipy.linalg import eig

from torsionkit.errors import ConfigurationError, ModelError
from torsionkit.linear import linearize
from torsionkit.toolkit import assemble
from torsionkit.toolkit.laws import TyreSlipLaw, evaluate
from torsionkit.toolkit.modelfile import model_from_dict, read_toml, resolve_model_path
from torsionkit.toolkit.operating_points import BUNDLED_POINTS, OperatingPoint, StaticSolver

J1, JW, MASS, R, K, CX = 2.0, 1.2, 1300.0, 0.3, 8000.0, 5.0e4  # drive, wheel, vehicle, shaft
G = 9.80665


def shuffle_model(**tyre) -> dict:
    """Return a drive inertia, a half shaft, one wheel and the vehicle on a slip tyre."""
    vehicle = {
        "type": "vehicle",
        "name": "vehicle",
        "mass": MASS,
        "rolling_radius": R,
        "wheels": ["wheel"],
        "tyre": "slip",
        "slip_stiffness": CX,
    }
    vehicle.update(tyre)
    return {
        "name": "shuffle",
        "mounts": "fixed",
        "component": [
            {"type": "inertia", "name": "drive", "inertia": J1},
            {
                "type": "shaft",
                "name": "half_shaft",
                "upstream": "drive",
                "downstream": "wheel",
                "stiffness": K,
            },
            {"type": "inertia", "name": "wheel", "inertia": JW},
            vehicle,
        ],
    }


def oscillatory_roots(lam: np.ndarray) -> np.ndarray:
    """Return the roots with positive imaginary part, by frequency."""
    lam = lam[lam.imag > 1e-6]
    return lam[np.argsort(np.abs(lam))]


@pytest.mark.parametrize("speed", [5.0, 15.0, 40.0])
def test_shuffle_mode_with_slip_tyres_is_the_three_inertia_closed_form(speed):
    # J1 −k− J_w −c− J_v with c = C_x·r²/v and J_v = m·r²: det(λ²M + λC + K) = λ³·P(λ) with
    # P = J1·J_w·J_v·λ³ + c·J1·(J_w + J_v)·λ² + k·J_v·(J1 + J_w)·λ + k·c·(J1 + J_w + J_v)
    # (expanded by hand). Its complex root is the shuffle mode; the linearization's matrices
    # give it by a state-space eigenproblem, equal to rounding (1e-9).
    lin = linearize(
        model_from_dict(shuffle_model()), OperatingPoint("rolling", None, speed / R, 0.0)
    )
    c = CX * R**2 / speed
    assert lin.state.element("wheel.tyre").damping == pytest.approx(c, rel=1e-12)
    assert lin.state.element("wheel.tyre").stiffness == 0.0
    jv = MASS * R**2
    poly = [J1 * JW * jv, c * J1 * (JW + jv), K * jv * (J1 + JW), K * c * (J1 + JW + jv)]
    (closed,) = oscillatory_roots(np.roots(poly))
    n = lin.mass.shape[0]
    a = np.block(
        [
            [np.zeros((n, n)), np.eye(n)],
            [-np.linalg.solve(lin.mass, lin.stiffness), -np.linalg.solve(lin.mass, lin.damping)],
        ]
    )
    (found,) = oscillatory_roots(eig(a)[0])
    assert abs(found) == pytest.approx(abs(closed), rel=1e-9)  # natural frequency
    assert -found.real / abs(found) == pytest.approx(-closed.real / abs(closed), rel=1e-9)


def test_a_stiff_slip_tyre_gives_the_kinematic_shuffle_mode():
    # c = C_x·r²/v → ∞ locks the wheel to the vehicle: the kinematic shuffle mode
    # ω² = k·(J1 + J_w + J_v)/(J1·(J_w + J_v)), approached as ω·J_w/c (here 1e-6; 1e-4 asked).
    lin = linearize(
        model_from_dict(shuffle_model(slip_stiffness=5.0e9)), OperatingPoint("r", None, 5 / R, 0)
    )
    n = lin.mass.shape[0]
    a = np.block(
        [
            [np.zeros((n, n)), np.eye(n)],
            [-np.linalg.solve(lin.mass, lin.stiffness), -np.linalg.solve(lin.mass, lin.damping)],
        ]
    )
    found = oscillatory_roots(eig(a)[0])[0]
    jv = MASS * R**2
    assert abs(found) == pytest.approx(math.sqrt(K * (J1 + JW + jv) / (J1 * (JW + jv))), rel=1e-4)
    assert -found.real / abs(found) < 1e-4


def test_steady_slip_at_an_operating_point_is_the_magic_formula_root():
    # The bundled car on slip tyres at drive-3: each front tyre carries its torque τ by the
    # slip s with r·D·sin(C·atan(B·s)) = τ (E = 0), D = μ·m·g/4, B = C_x/(C·D); its tangent is
    # r²·F′(s)/v. Rounding-exact (1e-9). F = C_x·s holds to the curve's bend there,
    # F/(C_x·s) = 1 − (B·s)²·(2 + C²)/6 + O((B·s)⁴) (series of sin∘atan, about 0.8 % here);
    # the undriven rear tyres carry their wheel's inertia torque only.
    path = resolve_model_path("compact-fwd")
    doc = copy.deepcopy(read_toml(path))
    vehicle = next(c for c in doc["component"] if c.get("type") == "vehicle")
    vehicle.update({"tyre": "slip", "slip_stiffness": "60000 N", "peak_friction": 1.0})
    model = model_from_dict(doc, base_dir=path.parent)
    state = StaticSolver(assemble(model, 3)).solve(BUNDLED_POINTS["drive-3"])
    r, m = 0.295, 1250.0
    d = m * G / 4
    b = 6.0e4 / (1.65 * d)
    v = state.speed("vehicle") * r
    front = state.element("wheel_front_left.tyre")
    s = front.slip
    assert 0.002 < s < 0.02
    assert r * d * math.sin(1.65 * math.atan(b * s)) == pytest.approx(front.torque, rel=1e-9)
    slope = d * 1.65 * b * math.cos(1.65 * math.atan(b * s)) / (1 + (b * s) ** 2)
    assert front.damping == pytest.approx(r**2 * slope / v, rel=1e-9)
    bend = (b * s) ** 2 * (2 + 1.65**2) / 6
    assert front.torque / r == pytest.approx(6.0e4 * s, rel=1.2 * bend)
    assert front.torque / r == pytest.approx(6.0e4 * s * (1 - bend), rel=(b * s) ** 4)
    assert abs(state.element("wheel_rear_left.tyre").slip) < 0.02 * s
    assert front.state == "slipping"


def test_the_slip_tyre_law_has_the_linear_slip_stiffness_at_zero_slip():
    # The law the vehicle builds: at rolling speed ω_v = v/r its slope in the slip speed at zero
    # slip is r·C_x/ω_v = C_x·r²/v (the magic formula's slope B·C·D = C_x, exact), and below
    # 1 m/s the slip is referred to 1 m/s (the regularization).
    dt = assemble(model_from_dict(shuffle_model(slip_curvature=-0.5)))
    law = dt.element("wheel.tyre").law
    assert isinstance(law, TyreSlipLaw)
    assert law.peak_force == pytest.approx(MASS * G, rel=1e-15)  # one wheel: all the weight
    normalized = assemble(
        model_from_dict(shuffle_model(slip_stiffness=None, normalized_slip_stiffness=12.0))
    )
    assert normalized.element("wheel.tyre").law.slip_stiffness == pytest.approx(
        12.0 * MASS * G, rel=1e-15
    )
    at = law.at_speed(20.0 / R)
    assert evaluate(at, 0.0, 0.0)[2] == pytest.approx(CX * R**2 / 20.0, rel=1e-12)
    assert law.at_speed(0.0).rolling_speed == pytest.approx(1.0 / R, rel=1e-15)
    # The steady slip speed inverts the curve up to its peak and refuses beyond it.
    for torque in (-0.9 * at.peak_torque, 10.0, 0.5 * at.peak_torque):
        rate = at.slip_speed(torque)
        assert float(evaluate(at, 0.0, rate)[0]) == pytest.approx(torque, rel=1e-9)
    with pytest.raises(ConfigurationError, match="peak"):
        at.slip_speed(1.01 * at.peak_torque)


def test_a_torque_beyond_the_tyres_grip_names_the_element():
    # μ = 0.05: the front tyres' peak, 0.295 m · 0.05 · 3065 N = 45 N·m, is below the 149 N·m
    # each carries at drive-3.
    path = resolve_model_path("compact-fwd")
    doc = copy.deepcopy(read_toml(path))
    vehicle = next(c for c in doc["component"] if c.get("type") == "vehicle")
    vehicle.update({"tyre": "slip", "slip_stiffness": "60000 N", "peak_friction": 0.05})
    model = model_from_dict(doc, base_dir=path.parent)
    with pytest.raises(ConfigurationError, match=r"wheel_front_left\.tyre.*peak"):
        StaticSolver(assemble(model, 3)).solve(BUNDLED_POINTS["drive-3"])


@pytest.mark.parametrize(
    ("change", "field", "value"),
    [
        ({"slip_stiffness": "-50000 N"}, "slip_stiffness", "-50000 N"),
        ({"slip_stiffness": None}, "slip_stiffness", None),
        ({"peak_friction": -1.0}, "peak_friction", -1.0),
        ({"wheel_load": "0 N"}, "wheel_load", "0 N"),
        ({"slip_curvature": 2.0}, "slip_curvature", 2.0),
        ({"normalized_slip_stiffness": 12.0}, "normalized_slip_stiffness", 12.0),
    ],
)
def test_bad_slip_tyre_parameters_name_file_field_and_value(change, field, value):
    doc = shuffle_model(**change)
    vehicle = doc["component"][-1]
    for key in [k for k, v in vehicle.items() if v is None]:
        del vehicle[key]
    with pytest.raises(ModelError) as info:
        model_from_dict(doc, source="car.toml")
    (p,) = info.value.problems
    assert p.field == f"component 'vehicle' > {field}"
    assert p.value == value
    text = str(info.value)
    assert "car.toml" in text
    assert field in text
    if value is not None:
        assert str(value) in text


def test_simulated_steady_slip_matches_the_operating_point_and_the_momentum_balance():
    # The bundled car on slip tyres accelerating in 3rd at 0.6 throttle (drive-sweep-3, 0.5 s).
    # Over the last 0.2 s: (1) the vehicle's momentum, J_v·Δω_v + ∫T_road = Σ∫τ_tyre dt with the
    # rear tyres carrying J_w·α_w, gives the front tyres' mean torque, and the magic formula
    # inverted at it the slip; (2) the static solver at the window's mean engine speed, with the
    # engine torque that gives the simulated vehicle acceleration (acceleration is linear in the
    # torque: two points), gives its steady slip; (3) F = C_x·s holds to the curve's bend,
    # (B·s)²·(2 + C²)/6 ≈ 1.3 %. The simulated mean slip oscillates ±20 % with the firing and
    # the shuffle: its mean differs from the quasi-static slip by the curvature of F over that
    # swing, (B·Δs)² ≈ 6e-4, and the road load at the mean speed by less; 5e-3 is asked of
    # (1) and (2) (measured: 0.2 %).
    import dataclasses

    from scipy.optimize import brentq

    from torsionkit.nonlinear.timedomain.maneuvers import BUNDLED_MANEUVERS
    from torsionkit.nonlinear.timedomain.simulation import simulate

    path = resolve_model_path("compact-fwd")
    doc = copy.deepcopy(read_toml(path))
    vehicle = next(c for c in doc["component"] if c.get("type") == "vehicle")
    vehicle.update({"tyre": "slip", "slip_stiffness": "60000 N"})
    model = model_from_dict(doc, base_dir=path.parent)
    run = simulate(model, dataclasses.replace(BUNDLED_MANEUVERS["drive-sweep-3"], duration=0.5))
    r, m, jw, cx = 0.295, 1250.0, 0.75, 6.0e4
    d = m * G / 4
    b = cx / (1.65 * d)
    window = run.time > 0.3
    t = run.time[window]

    def mean(x):
        return float(np.trapezoid(x[window], t) / (t[-1] - t[0]))

    def change(x):
        return float((x[window][-1] - x[window][0]) / (t[-1] - t[0]))

    wheel, car = run.dof_speed("wheel_front_left"), run.dof_speed("vehicle")
    slip = mean(wheel - car) / mean(car)
    speed = car * r
    road = (m * G * 0.011 + 0.5 * 1.2 * 0.62 * speed**2) * r
    rear = jw * change(run.dof_speed("wheel_rear_left"))
    front = (m * r**2 * change(car) + mean(road) + 2 * rear) / 2
    momentum = brentq(lambda s: r * d * math.sin(1.65 * math.atan(b * s)) - front, 0.0, 0.1)
    assert slip == pytest.approx(momentum, rel=5e-3)
    solver = StaticSolver(assemble(model, 3))
    engine = mean(run.dof_speed("engine"))

    def car_acceleration(torque):
        state = solver.solve(OperatingPoint("drive", 3, engine, torque))
        ((key, alpha),) = state.acceleration.items()
        return alpha * state.speed("vehicle") / state.speed(key)

    low, high = car_acceleration(50.0), car_acceleration(100.0)
    torque = 50.0 + 50.0 * (change(car) - low) / (high - low)
    state = solver.solve(OperatingPoint("drive", 3, engine, torque))
    assert slip == pytest.approx(state.element("wheel_front_left.tyre").slip, rel=5e-3)
    assert slip == pytest.approx(front / r / cx, rel=1.2 * (b * slip) ** 2 * (2 + 1.65**2) / 6)


def test_simulated_free_shuffle_on_slip_tyres_is_the_linear_three_inertia_response():
    # The simulator's magic formula against the linear closed form: the three-inertia model at
    # 15 m/s, the drive inertia kicked by 0.5 rad/s, integrated freely for 1 s, against
    # x(t) = exp(A·t)·x0 of M, C, K written out with c = C_x·r²/v. The slip stays below
    # 0.3/50 = 0.6 %, B·s < 0.015, where the curve departs from its tangent by
    # (B·s)²·(2 + C²)/6 < 2e-4; 5e-4 of the kick is asked (measured: 1.2e-5).
    from scipy.linalg import expm

    from torsionkit.nonlinear.timedomain.lowering import lower
    from torsionkit.nonlinear.timedomain.simulation import run_free

    speed, kick = 15.0, 0.5
    dt = assemble(model_from_dict(shuffle_model()))
    low = lower(dt)
    rolling = speed / R
    v0 = np.full(low.n, rolling)
    v0[dt.coordinates.index("drive")] += kick
    run = run_free(low, np.zeros(low.n), v0, 1.0)
    c, jv = CX * R**2 / speed, MASS * R**2
    m = np.diag([J1, JW, jv])
    k = np.array([[K, -K, 0.0], [-K, K, 0.0], [0.0, 0.0, 0.0]])
    damper = np.array([[0.0, 0.0, 0.0], [0.0, c, -c], [0.0, -c, c]])
    a = np.block(
        [[np.zeros((3, 3)), np.eye(3)], [-np.linalg.solve(m, k), -np.linalg.solve(m, damper)]]
    )
    order = [dt.coordinates.index(name) for name in ("drive", "wheel", "vehicle")]
    x0 = np.r_[np.zeros(3), v0[order] - rolling]
    reference = np.array([(expm(a * t) @ x0)[3] for t in run.time[::10]])
    simulated = run.dof_speed("drive")[::10] - rolling
    np.testing.assert_allclose(simulated, reference, rtol=0, atol=5e-4 * kick)
    # The comparison spans the oscillation: the drive swings back below the common speed, to
    # which the shared momentum J1·kick/(J1 + J_w + J_v) brings it.
    assert reference.min() < -0.3 * kick
    assert simulated[-1] == pytest.approx(J1 * kick / (J1 + JW + jv), rel=0.05)


def test_slip_tyres_need_an_operating_point_and_are_regularized_at_standstill():
    # Without an operating point there is no rolling speed to refer the slip to. At standstill
    # the slip is that of 1 m/s: the damper C_x·r²/(1 m/s), exact.
    model = model_from_dict(shuffle_model())
    with pytest.raises(ConfigurationError, match=r"wheel\.tyre.*operating point"):
        linearize(model, None)
    lin = linearize(model, OperatingPoint("standing", None, 1e-6, 0.0))
    assert lin.state.element("wheel.tyre").damping == pytest.approx(CX * R**2 / 1.0, rel=1e-12)
