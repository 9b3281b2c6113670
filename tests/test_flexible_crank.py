"""A flexible crankshaft driven by the thermodynamic engine: the cylinders act on their throws.

Model: tests/data/flexible-crank-i6d.toml, the compact car with the 3.0 L I6 diesel of
tests/data/engines/diesel-i6.toml on a six-throw crank (nose, six throws, flywheel). References:
the rigid-crank model of the same engine (the stiff-crank limit), the harmonic balance (a second
method), and a hand-assembled inertia-stiffness chain for the modes.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg

from torsionkit.errors import ConfigurationError
from torsionkit.toolkit import read_model

RPM = math.pi / 30.0
MODEL = Path(__file__).parent / "data" / "flexible-crank-i6d.toml"
CRANK = "# ---------------------------------------------------------------- flexible crankshaft"
CLUTCH = "# ---------------------------------------------------------------- clutch"
THROWS = ["pulley", *[f"throw{k}" for k in range(1, 7)], "flywheel"]


def _text() -> str:
    return MODEL.read_text(encoding="utf-8")


def _rigid(folder: Path) -> Path:
    """Write the same car with the engine's rigid crank (rotating 0.09, flywheel 0.32 kg·m²)."""
    text = _text()
    text = text[: text.index(CRANK)] + text[text.index(CLUTCH) :]
    nodes = next(line for line in text.splitlines() if line.startswith("cylinder_nodes"))
    text = text.replace(nodes, 'rotating_inertia = "0.09 kg*m^2"\nflywheel_inertia = "0.32 kg*m^2"')
    text = text.replace('upstream = "flywheel"', 'upstream = "engine"')
    path = folder / "rigid.toml"
    path.write_text(text, encoding="utf-8")
    return path


def _stiff(folder: Path, factor: float) -> Path:
    """Write the flexible crank with every crank shaft ``factor`` times stiffer."""
    text = _text()
    lo, hi = text.index(CRANK), text.index(CLUTCH)
    crank = text[lo:hi]
    for k in ("1.4e6", "1.0e6", "1.6e6"):
        crank = crank.replace(f'"{k} N*m/rad"', f'"{float(k) * factor:.6g} N*m/rad"')
    path = folder / "stiff.toml"
    path.write_text(text[:lo] + crank + text[hi:], encoding="utf-8")
    return path


def _held_orders(model, dof: str, speed: float, torque: float, duration=1.2, window=0.5):
    """Order 3 and 6 amplitudes of ``dof``'s speed on a dyno at a fixed request. [rad/s]"""
    from torsionkit.nonlinear.engine.controller import maps_for
    from torsionkit.nonlinear.timedomain.maneuvers import Maneuver
    from torsionkit.nonlinear.timedomain.simulation import simulate
    from torsionkit.nonlinear.verification import held_speed_model

    held = held_speed_model(model)
    maps = maps_for(held.engine)
    request = maps.request_for(speed, torque)
    man = Maneuver("held", 3, speed, duration, (0.0,), (request,))
    run = simulate(held, man, maps=maps, order_signals=(dof,), orders=(3.0, 6.0))
    out = []
    for order in (3.0, 6.0):
        track = run.orders[(dof, order)]
        late = track.time >= duration - window
        out.append(float(np.mean(track.amplitude[late])))
    return np.array(out)


def test_stiff_flexible_crank_is_the_rigid_crank_in_the_simulator(tmp_path):
    # Throw shafts 100 times stiffer (first crank mode near 3.2 kHz): at 2000 rpm and 120 N·m in
    # 3rd the flywheel's order 3 and 6 speed fluctuation is the rigid crank's (whose cylinders
    # all act on one DOF with its exact variable inertia) within 1 %: the stiff-limit error is
    # about (f_6/f_crank)² = (200/3200)² = 0.4 % at order 6, 0.1 % at order 3 (measured 0.39 %
    # and 0.09 %). The crank of the data file (mode near 320 Hz) is 7.5 % and 43 % above them.
    rigid = _held_orders(read_model(_rigid(tmp_path)), "engine", 2000 * RPM, 120.0)
    stiff = _held_orders(read_model(_stiff(tmp_path, 100.0)), "flywheel", 2000 * RPM, 120.0)
    assert rigid[0] > 0.5  # orders 3 and 6 are excited
    assert rigid[1] > 0.1
    np.testing.assert_allclose(stiff, rigid, rtol=0.01)
    flexible = _held_orders(read_model(MODEL), "flywheel", 2000 * RPM, 120.0)
    assert np.all(flexible / rigid - 1 > 0.05)


def test_flexible_crank_hb_against_the_simulator_in_orders_3_and_6():
    # 2000 rpm, 120 N·m in 3rd (order 6 at 200 Hz, below the crank mode near 320 Hz): the
    # simulator runs its per-throw engine on a dyno, the HB is excited per throw by the engine
    # model's harmonics with each cylinder's firing phase. Orders 3 and 6 of the flywheel and the
    # crank nose (pulley) within 1 % (measured: order 3 within 0.1 %, order 6 within 0.7 %, the
    # simulator's exact per-throw variable inertia against the HB's cycle mean).
    from torsionkit.nonlinear.verification import verify_with_engine

    check = verify_with_engine(
        read_model(MODEL),
        3,
        2000 * RPM,
        120.0,
        dofs=("flywheel", "pulley"),
        orders=(3.0, 6.0),
        duration=2.0,
        window=0.8,
    )
    assert check.stable
    assert check.speed == pytest.approx(2000 * RPM, rel=2e-3)
    assert np.abs(check.difference).max() < 0.01
    # The crank twists: the nose's order 6 differs from the flywheel's.
    assert abs(check.td_amplitude[1, 1] / check.td_amplitude[0, 1] - 1) > 0.1


def _mean_x_prime_squared(r: float, lam: float) -> float:
    """Cycle mean of the piston's x′(θ)² by quadrature of the exact slider-crank kinematics."""
    theta = np.linspace(0.0, 2 * math.pi, 20001)[:-1]
    s = np.sin(theta)
    xp = r * (s + lam * np.sin(2 * theta) / (2 * np.sqrt(1 - (lam * s) ** 2)))
    return float(np.mean(xp**2))


def test_flexible_crank_modes_against_a_hand_assembled_chain(tmp_path):
    # The crank alone (nose, six throws, flywheel; mounts fixed): M = diag(J) with each throw's
    # J raised by the cycle-mean oscillating inertia m·mean(x′²) (exact slider-crank kinematics
    # by quadrature, 2e4 points: 1e-12), K the tridiagonal chain of the seven shafts. The
    # eigenvalues of (K, M) against the linear modes: 1e-9 relative.
    from torsionkit.linear.linearization import linearize
    from torsionkit.linear.modal import modal_analysis

    text = _text()
    body = text[text.index("[[component]]") : text.index(CLUTCH)]
    path = tmp_path / "crank.toml"
    path.write_text('name = "crank"\nmounts = "fixed"\n\n' + body, encoding="utf-8")
    model = read_model(path)
    e = model.engine
    osc = e.oscillating_mass * _mean_x_prime_squared(0.045, 0.045 / 0.150)
    j = np.array([0.0222, *[0.0113 + osc] * 6, 0.32])
    k = np.array([1.4e6, *[1.0e6] * 5, 1.6e6])
    stiffness = np.zeros((8, 8))
    for i, ki in enumerate(k):
        stiffness[np.ix_([i, i + 1], [i, i + 1])] += ki * np.array([[1, -1], [-1, 1]])
    eig = scipy.linalg.eigh(stiffness, np.diag(j), eigvals_only=True)
    expected = np.sqrt(np.clip(eig[1:], 0, None)) / (2 * math.pi)
    result = modal_analysis(linearize(model, None))
    flexible = np.sort(result.frequencies[result.frequencies > 1.0])
    np.testing.assert_allclose(flexible, expected, rtol=1e-9)
    assert 300 < flexible[0] < 340  # the first crank mode of the data file's comment


def test_engine_alone_refuses_a_flexible_crank():
    from torsionkit.nonlinear.engine.controller import maps_for
    from torsionkit.nonlinear.engine.model import EngineModel
    from torsionkit.nonlinear.engine.standalone import simulate_engine

    engine = read_model(MODEL).engine
    with pytest.raises(ConfigurationError, match="cylinder_nodes"):
        simulate_engine(EngineModel(engine), maps_for(engine), 0.01, initial_speed=800 * RPM)


def test_included_oscillating_inertia_is_taken_out_before_the_exact_one(tmp_path):
    # Throws that hold the cycle-mean oscillating inertia (oscillating_inertia_included) lower
    # to the simulator's mass matrix of throws that do not (the kernel adds the exact m·x′(θ)²
    # itself): equal to rounding, 1e-12. Throws lighter than what they would include are refused.
    from torsionkit.nonlinear.timedomain.lowering import lower
    from torsionkit.toolkit.assembly import assemble

    osc = 0.95 * _mean_x_prime_squared(0.045, 0.045 / 0.150)
    text = _text()
    held = text.replace(
        "oscillating_inertia_included = false", "oscillating_inertia_included = true"
    ).replace('inertia = "0.0113 kg*m^2"', f'inertia = "{0.0113 + osc:.12g} kg*m^2"')
    assert held.count(f"{0.0113 + osc:.12g}") == 6
    plain = lower(assemble(read_model(MODEL), 3, "fixed"))
    included = lower(assemble(read_model(_write(tmp_path / "held.toml", held)), 3, "fixed"))
    np.testing.assert_allclose(included.minv, plain.minv, rtol=1e-9, atol=1e-12 * plain.minv.max())
    light = held.replace(f'inertia = "{0.0113 + osc:.12g} kg*m^2"', 'inertia = "0.0009 kg*m^2"')
    model = read_model(_write(tmp_path / "light.toml", light))
    with pytest.raises(ConfigurationError, match=r"oscillating_inertia_included.*'throw1'"):
        lower(assemble(model, 3, "fixed"))


def _write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path
