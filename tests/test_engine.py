"""Engine model: check values, closed forms, misfire, Fig. 9 trend, idle control."""

import dataclasses
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from torsionkit.nonlinear.engine import _kernels as kern
from torsionkit.nonlinear.engine.controller import maps_for
from torsionkit.nonlinear.engine.crank import piston_lever, piston_lever_derivative, piston_travel
from torsionkit.nonlinear.engine.model import CylinderControl, EngineModel
from torsionkit.nonlinear.engine.standalone import mean_inertia, simulate_engine
from torsionkit.nonlinear.signals.fourier import angle_fourier
from torsionkit.toolkit import read_model

RPM = math.pi / 30
DEG = math.pi / 180


@pytest.fixture(scope="module")
def engine():
    return read_model("compact-fwd").engine


@pytest.fixture(scope="module")
def model(engine):
    return EngineModel(engine)


@pytest.fixture(scope="module")
def maps(engine, tmp_path_factory):
    # Built by the mapping process into a fresh cache folder: no state from outside the test.
    return maps_for(engine, cache_dir=tmp_path_factory.mktemp("maps"))


# ---------------------------------------------------------------- crank train


def test_crank_kinematics_check_values():
    r, lam = 0.04, 0.3
    assert piston_travel(0.0, r, lam) == pytest.approx(0.0, abs=1e-15)
    assert piston_travel(math.pi, r, lam) == pytest.approx(2 * r, rel=1e-14)
    assert piston_lever(math.pi / 2, r, lam) == pytest.approx(r, rel=1e-14)
    # With pin offset: the kernel's analytic derivatives equal finite differences of travel.
    for theta in np.linspace(0.1, 6.0, 7):
        h = 1e-5
        for e in (0.0, 0.002):
            x = [kern.piston_travel(theta + d, r, r / lam, e) for d in (-h, 0.0, h)]
            assert kern.piston_lever(theta, r, r / lam, e) == pytest.approx(
                (x[2] - x[0]) / (2 * h), rel=1e-7, abs=1e-12
            )
            # x″ against a central difference of the analytic x′ (rounding ≈ eps·x′/h).
            lever = [kern.piston_lever(theta + d, r, r / lam, e) for d in (-1e-6, 1e-6)]
            assert kern.piston_lever_derivative(theta, r, r / lam, e) == pytest.approx(
                (lever[1] - lever[0]) / 2e-6, rel=1e-6, abs=1e-10
            )


@pytest.mark.parametrize("lam", [0.2, 0.3, 0.35])
def test_inertia_torque_order_two_coefficient(lam):
    """The slider-crank series: −½·m r² ω² within 0.1 % for λ ≤ 0.35.

    The exact coefficient is ½·m r² ω²·(1 + λ⁴/16 + O(λ⁶)): 0.056 % off at λ = 0.3 but 0.107 %
    at λ = 0.35, so the reference's bound is held where it is true, and the series everywhere.
    """
    r, m, w = 0.04, 0.5, 300.0
    theta = np.linspace(0, 2 * math.pi, 4096, endpoint=False)
    torque = -m * piston_lever(theta, r, lam) * piston_lever_derivative(theta, r, lam) * w**2
    c2 = 2 * np.mean(torque * np.exp(-2j * theta))
    ratio = abs(c2) / (0.5 * m * r**2 * w**2)
    assert abs(ratio - 1 - lam**4 / 16) <= lam**6 / 10  # remainder of order λ⁶
    if lam <= 0.3:
        assert ratio == pytest.approx(1.0, rel=1e-3)


def test_inline_four_inertia_orders():
    r, lam, m, w = 0.04, 0.3, 0.5, 300.0
    theta = np.linspace(0, 4 * math.pi, 8192, endpoint=False)
    total = sum(
        -m * piston_lever(theta - p, r, lam) * piston_lever_derivative(theta - p, r, lam) * w**2
        for p in np.radians([0, 540, 180, 360])
    )
    spectrum = 2 * np.fft.rfft(total) / total.size  # index k ↔ order k/2
    scale = m * r**2 * w**2
    assert abs(spectrum[4]) == pytest.approx(2.00 * scale, rel=1e-3)  # order 2: in phase
    assert abs(spectrum[2]) < 1e-9 * scale  # order 1 cancels
    assert abs(spectrum[6]) < 1e-9 * scale  # order 3 cancels


# ---------------------------------------------------------------- check values


def test_woschni_check_value():
    # p = 50 bar, T = 1500 K, B = 86 mm, w = 30 m/s → 1319 W/(m²K) (given to 4 digits).
    assert kern.woschni_coefficient(0.086, 50e5, 1500.0, 30.0) == pytest.approx(1319, abs=0.5)


def test_orifice_check_values():
    critical = (2 / 2.4) ** (1.4 / 0.4)
    assert critical == pytest.approx(0.52828, abs=5e-6)
    assert kern.flow_function(0.3, 1.4) == pytest.approx(0.68473, abs=5e-6)  # choked: Ψ*
    below = kern.flow_function(critical - 1e-9, 1.4)
    above = kern.flow_function(critical + 1e-9, 1.4)
    assert above == pytest.approx(below, abs=1e-7)  # continuous at π*
    assert kern.flow_function(1.0, 1.4) == 0.0


def test_wiebe_check_values():
    a, m = 5.0, 2.0  # exponent m + 1 = 3
    xb_end, _ = kern.wiebe(1.0, 0.0, 1.0, a, m)
    assert xb_end == pytest.approx(0.99326, abs=5e-6)
    grid = np.linspace(0, 1, 200001)
    xb = np.array([kern.wiebe(y, 0.0, 1.0, a, m)[0] for y in grid[::10]])
    for target, fraction in ((0.10, 0.276), (0.50, 0.518), (0.90, 0.772)):
        assert np.interp(target, xb, grid[::10]) == pytest.approx(fraction, abs=5e-4)


# ---------------------------------------------------------------- cycle and torque


def test_motored_inertia_torque_is_the_exact_formula(engine, model):
    w = 3000 * RPM
    s = model.steady_state(w, CylinderControl(0.5e5, 14.6, 0.0, 1.0, firing=False))
    r, lam = engine.crank_radius, engine.rod_ratio
    exact = sum(
        -engine.oscillating_mass
        * piston_lever(s.angle - p, r, lam)
        * piston_lever_derivative(s.angle - p, r, lam)
        * w**2
        for p in engine.phases
    )
    assert s.inertia_torque == pytest.approx(exact, rel=1e-12, abs=1e-9)
    assert s.fuel_mass.max() == 0.0 or s.brake_torque < 0  # no combustion: the engine is dragged


def test_mean_gas_torque_equals_imep(engine, model, maps):
    w = 2500 * RPM
    s = model.steady_state(w, maps.control(w, 0.6))
    # Two quadratures of one cycle (mean of p·A·x′ vs ∮p dV): agree to 1e-4 at 1° steps.
    expected = s.mean_imep * engine.total_displacement / (4 * math.pi)
    assert s.indicated_torque == pytest.approx(expected, rel=1e-4)
    assert s.bmep == pytest.approx(
        s.mean_imep - s.fmep - 2.5 * 4 * math.pi / engine.total_displacement, rel=1e-3
    )


def test_step_convergence(engine):
    w = 2000 * RPM
    control = CylinderControl(0.6e5, 14.6, math.radians(-20), math.radians(50))
    coarse = EngineModel(engine, step=math.radians(1.0)).steady_state(w, control)
    fine = EngineModel(engine, step=math.radians(0.25)).steady_state(w, control)
    assert coarse.mean_imep == pytest.approx(fine.mean_imep, rel=5e-4)


def test_misfire_brings_half_orders(model, maps):
    w = 2000 * RPM
    control = maps.control(w, 0.5)
    healthy = model.steady_state(w, control)
    h = np.abs(healthy.total_harmonics)  # index k ↔ order (k + 1)/2
    assert max(h[0], h[1], h[2]) < 1e-6 * h[3]  # orders 0.5, 1, 1.5 vanish
    misfire = model.steady_state(w, [dataclasses.replace(control, firing=False)] + [control] * 3)
    m = np.abs(misfire.total_harmonics)
    assert m[0] > 0.2 * m[3]  # strong order 0.5
    assert m[1] > 0.2 * m[3]  # strong order 1


def test_full_load_target_and_monotone_maps(maps):
    # The sheet: about 150 N·m at 4000 rpm at full request, within 10 %.
    assert maps.torque(4000 * RPM, 1.0) == pytest.approx(150.0, rel=0.10)
    assert np.all(np.diff(maps.brake_torque, axis=1) > 0)


def test_trend_reversal_of_order_two_speed_fluctuation(engine, model, maps):
    # Fig. 9: at constant load the order-2 speed fluctuation of a rigid engine + flywheel first
    # falls, then rises with speed; the dip lies near n_c = (30/π)·√(2·T_g2,cyl/(m r²)).
    speeds = np.linspace(1000, 6000, 26) * RPM
    inertia = mean_inertia(model)
    fluctuation, gas2 = [], []
    for w in speeds:
        s = model.steady_state(w, maps.control(w, 0.5))
        fluctuation.append(abs(s.total_harmonics[3]) / (inertia * 2 * w))
        gas = s.gas_torque  # cylinder 1's share of order 2 from the phased gas torque
        gas2.append(abs(2 * np.mean(gas * np.exp(-2j * s.angle))) / engine.cylinders)
    k = int(np.argmin(fluctuation))
    assert 0 < k < len(speeds) - 1  # a minimum inside the range: falls, then rises
    n_c = (30 / math.pi) * math.sqrt(
        2 * gas2[k] / (engine.oscillating_mass * engine.crank_radius**2)
    )
    # The gas harmonic changes with speed, so the dip matches n_c to the grid's 200 rpm steps.
    assert speeds[k] / RPM == pytest.approx(n_c, abs=250)


def test_idle_speed_control_with_and_without_air_conditioning(model, maps):
    run = simulate_engine(
        model, maps, 6.0, initial_speed=800 * RPM, air_conditioning=lambda t: t > 3.0
    )
    inertia = mean_inertia(model)
    for t0, t1, ac in ((2.0, 3.0, False), (5.0, 6.0, True)):
        sel = (run.time >= t0) & (run.time < t1)
        mean = np.trapezoid(run.speed[sel], run.time[sel]) / (run.time[sel][-1] - run.time[sel][0])
        assert mean / RPM == pytest.approx(800, abs=5)  # held by the idle controller
        request = float(np.mean(run.request[sel]))
        windows = angle_fourier(run.theta[sel], run.speed[sel], 2.0)
        measured = float(np.median(windows.amplitude))
        s = model.steady_state(
            mean, maps.control(mean, request), accessories=2.5 + (7.0 if ac else 0.0)
        )
        expected = abs(s.total_harmonics[3]) / (inertia * 2 * mean)
        # Δω = T₂/(J·2ω) neglects J(θ)'s own order-2 variation (about 1 % of J) and the
        # request's per-cycle steps: 3 %.
        assert measured == pytest.approx(expected, rel=0.03)


# ---------------------------------------------------------------- compiled core vs twin


def test_kernel_matches_pure_python_twin(model):
    rng = np.random.default_rng(7)
    control = np.array([0.6e5, 14.6, -0.3, 0.9, 1.0])
    latch = np.array([2e-5, 1.2e5, 4e-4, 350.0])
    out_c, out_p = np.zeros(11), np.zeros(11)
    for _ in range(50):
        phi = rng.uniform(0, 4 * math.pi)
        m = rng.uniform(1e-4, 5e-4)
        t = rng.uniform(300, 2500)
        kern.cylinder_rhs(phi, m, t, 250.0, model.params, control, latch, out_c)
        kern.cylinder_rhs.py_func(phi, m, t, 250.0, model.params, control, latch, out_p)
        assert out_c == pytest.approx(out_p, rel=1e-12, abs=1e-300)


def test_steady_state_without_jit_equals_compiled(model):
    code = (
        "import math; from torsionkit.toolkit import read_model;"
        "from torsionkit.nonlinear.engine.model import EngineModel, CylinderControl;"
        "e = read_model('compact-fwd').engine;"
        "m = EngineModel(e, step=math.radians(2.0), cycles=2);"
        "print(repr(m.brake_torque(2000*math.pi/30, CylinderControl(0.6e5, 14.6, -0.35, 0.9))))"
    )
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True
    )
    compiled = EngineModel(model.engine, step=math.radians(2.0), cycles=2).brake_torque(
        2000 * RPM, CylinderControl(0.6e5, 14.6, -0.35, 0.9)
    )
    assert float(out.stdout) == pytest.approx(compiled, rel=1e-10)


# ---------------------------------------------------------------- bad data, CLI, diesel


def _engine_file(tmp_path, replace: dict, extra: str = "") -> str:
    from torsionkit.datasets import BUNDLED

    text = BUNDLED["compact-fwd"].file.read_text(encoding="utf-8")
    for old, new in replace.items():
        assert old in text
        text = text.replace(old, new, 1)
    path = tmp_path / "engine.toml"
    path.write_text(text + extra, encoding="utf-8")
    return str(path)


def _cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "torsionkit", *args], capture_output=True, text=True, check=False
    )


def test_bore_of_zero_is_a_clear_error(tmp_path):
    out = _cli("check", _engine_file(tmp_path, {'bore = "79.0 mm"': 'bore = "0 mm"'}))
    assert out.returncode == 2
    assert "Traceback" not in out.stderr
    assert "component 'engine' > bore: must be > 0 m (got '0 mm')" in out.stderr


def test_pressure_trace_must_span_720_degrees(tmp_path):
    from torsionkit.datasets import BUNDLED

    folder = BUNDLED["mwm-6cyl"].file.parent
    model = (folder / "model.toml").read_text(encoding="utf-8")
    (tmp_path / "model.toml").write_text(model, encoding="utf-8")
    (tmp_path / "peak_data.csv").write_text((folder / "peak_data.csv").read_text())
    short = [
        ln
        for ln in (folder / "pressure_data.csv").read_text().splitlines()
        if float(ln.split(";")[0]) <= 540.0
    ]
    (tmp_path / "pressure_data.csv").write_text("\n".join(short) + "\n")
    out = _cli("engine", str(tmp_path / "model.toml"), "--rpm", "2000")
    assert out.returncode == 2
    assert "Traceback" not in out.stderr
    assert "pressure_data.csv" in out.stderr
    assert "must span 720 deg" in out.stderr


def test_cli_engine_json(maps, tmp_path):
    path = tmp_path / "maps.json"
    maps.save(path)
    out = _cli(
        "engine",
        "compact-fwd",
        "--rpm",
        "2000",
        "--load",
        "0.5",
        "--maps",
        str(path),
        "--json",
        "-o",
        str(tmp_path / "torque.csv"),
    )
    assert out.returncode == 0, out.stderr
    import json

    data = json.loads(out.stdout)
    assert {"brake_torque_nm", "imep_bar", "fmep_bar", "harmonics"} <= set(data)
    assert set(data["harmonics"][0]) == {"order", "amplitude_nm", "phase_deg"}
    assert data["brake_torque_nm"] == pytest.approx(maps.torque(2000 * RPM, 0.5), rel=0.01)
    trace = (tmp_path / "torque.csv").read_text().splitlines()
    assert trace[0].startswith("crank_angle_deg,gas_torque_nm")
    assert len(trace) == 721
    bad = _cli("engine", "compact-fwd", "--rpm", "2000", "--misfire", "7")
    assert bad.returncode == 2
    assert "no cylinder [7]" in bad.stderr


def test_block_reaction_balances_the_crank(model, maps):
    w = 1800 * RPM
    s = model.steady_state(w, maps.control(w, 0.4))
    # Inside the engine the crank and block torques sum to zero at every angle.
    assert s.block_torque + s.crank_torque == pytest.approx(np.zeros_like(s.angle), abs=1e-9)


def test_diesel_double_wiebe_runs(engine):
    from torsionkit.toolkit.engine_spec import Combustion

    diesel = dataclasses.replace(
        engine,
        kind="diesel",
        compression_ratio=17.0,
        combustion=Combustion(
            wiebe_a=6.9,
            wiebe_m=1.0,
            premixed_fraction=0.15,
            premixed_m=2.0,
            premixed_duration_ratio=0.2,
        ),
    )
    m = EngineModel(diesel)
    s = m.steady_state(2000 * RPM, CylinderControl(1.0e5, 30.0, math.radians(-8), math.radians(50)))
    # A plausible diesel cycle: high peak pressure from compression, IMEP of a lean mixture.
    assert 50e5 < s.pressure.max() < 150e5
    assert 4e5 < s.mean_imep < 12e5
    # At the end of the diffusion burn (−8° + 50°) the premixed Wiebe is complete (y = 5):
    # x_b = β + (1 − β)(1 − e^{−a}) exactly.
    x_end, _ = kern.burn_rate(math.radians(42), m.params, math.radians(-8), math.radians(50))
    assert x_end == pytest.approx(0.15 + 0.85 * (1 - math.exp(-6.9)), rel=1e-12)


def test_inlined_woschni_equals_the_check_value_function(model):
    # The kernel's inlined Woschni (bore factor precomputed) against woschni_coefficient.
    p, t, w = 40e5, 1800.0, 25.0
    inline = model.params[kern.WOSCHNI_K] * math.exp(
        0.8 * math.log(p / 1000.0 * w) - 0.55 * math.log(t)
    )
    assert inline == pytest.approx(kern.woschni_coefficient(model.engine.bore, p, t, w), rel=1e-13)


def test_coast_down_fuel_cut_then_idle_control(model, maps):
    # Fig. 10 shape, engine alone with a drivetrain-like inertia: overrun from 2200 rpm with no
    # request → fuel cut; fuel resumes at 1200 rpm and idle speed control holds 850 rpm.
    run = simulate_engine(
        model, maps, 8.0, initial_speed=2200 * RPM, idle_target=850 * RPM, extra_inertia=0.1
    )
    cut = ~run.firing.astype(bool)
    assert cut[0]  # fuel cut from the start (request 0, above 1200 rpm)
    resumed = int(np.flatnonzero(~cut)[0])
    assert run.speed[resumed] / RPM == pytest.approx(1200, abs=40)  # within one firing interval
    assert np.all(run.speed[:resumed] / RPM > 1150)  # no fuel below the resume speed
    late = run.time > 6.5
    mean = np.trapezoid(run.speed[late], run.time[late]) / (run.time[late][-1] - run.time[late][0])
    assert mean / RPM == pytest.approx(850, abs=5)
    assert run.speed.min() / RPM > 700  # the anti-windup leaves no deep undershoot


def test_linear_order_response_from_the_engine_model(engine, maps, model):
    from torsionkit.linear import linearize
    from torsionkit.linear.orders import engine_harmonics, order_response
    from torsionkit.toolkit import VehicleModel

    # The engine alone (rigid crank and flywheel): the linear order response is the rigid-body
    # closed form |T_k|/(J·kΩ), J with the cycle-mean oscillating inertia.
    alone = VehicleModel(name="engine-alone", components=(engine,), mounts="fixed")
    speeds = np.array([800.0, 1500.0]) * RPM
    harmonics = engine_harmonics(alone, request=0.3)
    result = order_response(
        linearize(alone, None), harmonics, speeds, ["engine"], orders=np.array([2.0, 4.0])
    )
    inertia = mean_inertia(model)
    for s, w in enumerate(speeds):
        state = model.steady_state(w, maps.control(w, 0.3))
        for k, order in enumerate((2.0, 4.0)):
            expected = abs(state.total_harmonics[int(2 * order) - 1]) / (inertia * order * w)
            assert abs(result.response[0, k, s]) == pytest.approx(expected, rel=1e-9)


def test_numpy_crank_functions_with_pin_offset_equal_the_kernels():
    # The steady-state torque uses the numpy functions, the simulator the compiled ones.
    r, lam, e = 0.04, 0.3, 0.002
    theta = np.linspace(0, 4 * math.pi, 97)
    for numpy_f, kernel_f in (
        (piston_travel, kern.piston_travel),
        (piston_lever, kern.piston_lever),
        (piston_lever_derivative, kern.piston_lever_derivative),
    ):
        expected = [kernel_f(t, r, r / lam, e) for t in theta]
        assert numpy_f(theta, r, lam, e) == pytest.approx(expected, rel=1e-12, abs=1e-15)


# ---------------------------------------------------------------- turbo diesel

DIESEL_FILE = os.path.join(os.path.dirname(__file__), "data", "engines", "diesel-i6.toml")


@pytest.fixture(scope="module")
def diesel(tmp_path_factory):
    engine = read_model(DIESEL_FILE).engine
    return engine, EngineModel(engine), maps_for(engine, cache_dir=tmp_path_factory.mktemp("d"))


def test_diesel_zero_request_is_zero_brake_torque(diesel):
    # Load control by fuel quantity: a zero request burns the fuel that overcomes friction,
    # pumping and the alternator, at the no-load boost. The engine model's own steady state at
    # the maps' controls, at idle and at speeds between the maps' grid points: within ±15 N·m
    # of zero (a fixed lean limit at full boost gave +92 N·m at 750 rpm, +98 N·m at 1500 rpm).
    engine, model, maps = diesel
    for rpm in (750.0, 900.0, 1500.0, 1700.0, 2700.0):
        w = rpm * RPM
        state = model.steady_state(w, maps.control(w, 0.0))
        assert state.brake_torque == pytest.approx(0.0, abs=15.0), rpm
        assert maps.control(w, 0.0).intake_pressure == pytest.approx(
            engine.boost.no_load_pressure, rel=1e-12
        )


def test_diesel_full_load_follows_its_target_curve(diesel):
    # u = 1: the fuel of the full-load curve at full-load boost, or less where the smoke limit
    # (λ = 1.3) caps it (below 1000 rpm the turbocharger has not built its boost up): within
    # 10 % of the curve at the map's grid points and between them.
    engine, model, maps = diesel
    curve = engine.control.full_load_curve
    for rpm in (750.0, 1000.0, 1300.0, 1500.0, 2000.0, 3000.0, 4000.0):
        w = rpm * RPM
        control = maps.control(w, 1.0)
        state = model.steady_state(w, control)
        assert state.brake_torque == pytest.approx(curve.at(w), rel=0.10), rpm
        assert control.air_fuel_ratio >= engine.control.smoke_limit * 14.5 * (1 - 1e-9)
    # Boost rises with the load at every speed of the map, from no load to its full-load map.
    assert np.all(np.diff(maps.intake_pressure, axis=1) >= 0.0)
    full = np.interp(maps.speeds, engine.boost.speed, engine.boost.full_load_pressure)
    assert maps.intake_pressure[:, -1] == pytest.approx(full, rel=1e-12)


def test_diesel_idles_on_idle_speed_control(diesel):
    # The engine alone on idle speed control at 750 rpm under a 6 N·m load (a gearbox's drag in
    # neutral): the controller holds the target with the request of that load, 6 N·m over the
    # full-load torque at 750 rpm (the accessories are in the maps' brake torque). With +92 N·m
    # at zero request the speed ran away upwards.
    _engine, model, maps = diesel
    run = simulate_engine(
        model, maps, 3.0, initial_speed=750 * RPM, idle_target=750 * RPM, load=lambda t, w: 6.0
    )
    late = run.time > 2.0  # the PI loop, tuned for a lighter crank, settles in about 2 s
    assert np.mean(run.speed[late]) == pytest.approx(750 * RPM, abs=5 * RPM)
    # The request's torque within 1 N·m (the maps interpolate the fuel linearly in the request).
    held = maps.torque(750 * RPM, float(np.mean(run.request[late])))
    assert held == pytest.approx(6.0, abs=1.0)


def test_diesel_boost_errors_name_the_field(tmp_path):
    from torsionkit.errors import ModelError

    with open(DIESEL_FILE, encoding="utf-8") as f:
        text = f.read()
    high = tmp_path / "high.toml"
    high.write_text(text.replace('"2.7 bar"', '"3.2 bar"', 1), encoding="utf-8")
    out = _cli("check", str(high))
    assert out.returncode == 2
    assert "Traceback" not in out.stderr
    assert f"{high}: component 'engine' > boost > full_load_pressure[5]" in out.stderr
    assert "exceeds manifolds.intake_pressure_max (280000 Pa) (got '3.2 bar')" in out.stderr
    petrol = tmp_path / "petrol.toml"
    petrol.write_text(text.replace('kind = "diesel"', 'kind = "SI"', 1), encoding="utf-8")
    with pytest.raises(ModelError, match="boost: a boost map drives the fuel-quantity control"):
        read_model(str(petrol))
    low = tmp_path / "low.toml"
    low.write_text(text.replace('no_load_pressure = "1.0 bar"', 'no_load_pressure = "1.2 bar"'))
    with pytest.raises(ModelError, match=r"boost > full_load_pressure\[1\]: the full-load boost"):
        read_model(str(low))


def test_model_format_doc_shows_the_diesel_test_engine():
    # The doc's turbo-diesel example is the test engine's boost and control, line by line.
    from pathlib import Path

    doc = (Path(__file__).parents[1] / "docs" / "model-format.md").read_text(encoding="utf-8")
    section = doc.split("## A turbo diesel engine", 1)[1]
    block = section.split("```toml\n", 1)[1].split("```", 1)[0]
    with open(DIESEL_FILE, encoding="utf-8") as f:
        lines = {line.split("#")[0].rstrip() for line in f.read().splitlines()}
    shown = [line for line in block.splitlines() if line.strip()]
    assert len(shown) > 10
    assert [line for line in shown if line not in lines] == []
