"""The MWM six-cylinder crank driven by the thermodynamic engine instead of its pressure trace.

The bundled ``mwm-6cyl`` is a linear crank model (nine inertias, eight shafts) excited by a
measured pressure trace. Here the same crank, its per-throw inertias and stiffnesses unchanged,
carries the thermodynamic diesel of tests/data/engines/diesel-i6.toml given the MWM geometry:
its linear modes must be the crank model's, the simulator's mass matrix with the exact
oscillating inertia must average to the linear one, and the thermodynamic harmonics must put the
order-6 resonance where the first crank mode (217 Hz, the case's README) meets order 6.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from torsionkit.datasets import BUNDLED
from torsionkit.linear.linearization import linearize
from torsionkit.linear.modal import modal_analysis
from torsionkit.linear.orders import order_response
from torsionkit.nonlinear.engine.model import CylinderControl, EngineModel
from torsionkit.nonlinear.timedomain.lowering import lower
from torsionkit.toolkit import read_model
from torsionkit.toolkit.assembly import assemble
from torsionkit.toolkit.modelfile import model_from_dict

RPM = math.pi / 30.0
DIESEL = Path(__file__).parent / "data" / "engines" / "diesel-i6.toml"
GEOMETRY = (
    "bore",
    "stroke",
    "conrod",
    "firing_order",
    "oscillating_mass",
    "cylinder_nodes",
    "oscillating_inertia_included",
)


@pytest.fixture(scope="module")
def models():
    crank = tomllib.loads(BUNDLED["mwm-6cyl"].file.read_text(encoding="utf-8"))
    thermo = tomllib.loads(DIESEL.read_text(encoding="utf-8"))["component"][0]
    components = []
    for c in crank["component"]:
        if c["type"] == "engine":
            engine = {
                k: v for k, v in thermo.items() if k not in ("rotating_inertia", "flywheel_inertia")
            }
            engine.update({k: c[k] for k in GEOMETRY})
            c = engine
        components.append(c)
    data = {**crank, "name": "mwm-thermodynamic", "component": components}
    return read_model("mwm-6cyl"), model_from_dict(data, "mwm-thermodynamic")


def _mean_x_prime_squared(r: float, lam: float) -> float:
    """Cycle mean of the piston's x′(θ)² by quadrature of the exact slider-crank kinematics."""
    theta = np.linspace(0.0, 2 * math.pi, 20001)[:-1]
    s = np.sin(theta)
    xp = r * (s + lam * np.sin(2 * theta) / (2 * np.sqrt(1 - (lam * s) ** 2)))
    return float(np.mean(xp**2))


def test_the_thermodynamic_engine_keeps_the_crank_models_modes(models):
    crank, thermo = models
    assert thermo.engine.valves is not None
    assert thermo.engine.excitation is None
    expected = modal_analysis(linearize(crank, None)).frequencies
    result = modal_analysis(linearize(thermo, None)).frequencies
    # The same M and K: the eigenvalues to round-off (1e-12 relative).
    np.testing.assert_allclose(result, expected, rtol=1e-12, atol=1e-9)
    assert result[1] == pytest.approx(217.0, abs=1.0)  # the case's first crank mode


def test_the_simulators_mass_averages_to_the_linear_crank(models):
    _, thermo = models
    e = thermo.engine
    lin = linearize(thermo, None)
    low = lower(assemble(thermo, None, None))
    # The throws' inertias hold the cycle-mean oscillating inertia; the simulator takes it out
    # and adds the exact m·x′(θ)² per throw, whose cycle mean (quadrature, 2e4 points: 1e-12) is
    # that share back.
    osc = e.oscillating_mass * _mean_x_prime_squared(e.crank_radius, e.rod_ratio)
    mean_mass = np.linalg.inv(low.minv) + osc * low.throw_rows.T @ low.throw_rows
    np.testing.assert_allclose(mean_mass, lin.mass, rtol=1e-9, atol=1e-12 * lin.mass.max())


def test_the_thermodynamic_harmonics_excite_the_first_crank_mode_at_order_6(models):
    crank, thermo = models
    engine = EngineModel(thermo.engine)
    control = CylinderControl(1.6e5, 30.0, math.radians(-6), math.radians(50))
    speeds = np.linspace(1900.0, 2450.0, 56) * RPM
    response = order_response(
        linearize(thermo, None),
        lambda w: engine.steady_state(w, control).harmonics,
        speeds,
        ["throw6-flywheel"],
        np.array([6.0]),
    )
    f1 = modal_analysis(linearize(crank, None)).frequencies[1]
    amplitude = response.amplitude("throw6-flywheel", 6.0)
    peak = speeds[int(np.argmax(amplitude))]
    assert amplitude.max() > 3 * amplitude.min()  # a resonance, not a flat response
    # Order 6 meets the first crank mode at n = 60·f₁/6; damped (loss factor 0.035) the peak
    # lies within the 10 rpm grid of it (the damped shift is below 0.1 %).
    assert peak / RPM == pytest.approx(60 * f1 / 6, abs=12.0)
