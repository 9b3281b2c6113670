"""Modal and Rayleigh damping of a model's ``[damping]`` table, added to the explicit dampers.

The two-inertia system J₁ –k, c– J₂ has one flexible mode, ω² = k/J with 1/J = 1/J₁ + 1/J₂, whose
mass-normalized shape gives the explicit damper the ratio ζ_c = c/(2·√(k·J)). The damping the
model adds makes it ζ_c + ζ + α/(2ω) + β·ω/2, read from the eigenvalue λ = −ζω ± iω√(1 − ζ²).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import eig

from torsionkit.errors import ModelError
from torsionkit.linear import linearize, modal_analysis
from torsionkit.toolkit.modelfile import model_from_dict, model_to_dict

J1, J2, K, C = 0.2, 0.5, 4.0e4, 6.0
J = J1 * J2 / (J1 + J2)
OMEGA = math.sqrt(K / J)
ZETA_C = C / (2.0 * math.sqrt(K * J))


def _model(damping: dict | None = None, third: bool = False, c: float = C) -> dict:
    components = [
        {"type": "inertia", "name": "a", "inertia": J1},
        {"type": "inertia", "name": "b", "inertia": J2},
        {
            "type": "shaft",
            "name": "s",
            "upstream": "a",
            "downstream": "b",
            "stiffness": K,
            "damping": c,
        },
    ]
    if third:
        components += [
            {"type": "inertia", "name": "c", "inertia": J2},
            {"type": "shaft", "name": "t", "upstream": "b", "downstream": "c", "stiffness": K},
        ]
    data = {"name": "two-inertia", "component": components}
    if damping is not None:
        data["damping"] = damping
    return data


def _ratios(data: dict) -> np.ndarray:
    """Damping ratios of the flexible modes from the state matrix's eigenvalues, by frequency."""
    lin = linearize(model_from_dict(data), None)
    n = lin.mass.shape[0]
    a = np.block(
        [
            [np.zeros((n, n)), np.eye(n)],
            [-np.linalg.solve(lin.mass, lin.stiffness), -np.linalg.solve(lin.mass, lin.damping)],
        ]
    )
    lam = eig(a, right=False)
    lam = lam[(lam.imag > 0.0) & (np.abs(lam) > 1e-6 * OMEGA)]
    lam = lam[np.argsort(np.abs(lam))]
    return -lam.real / np.abs(lam)


def test_modal_ratio_adds_to_the_explicit_damper():
    # The eigenvalue solve holds the ratio to ~1e-13; 1e-10 relative leaves room.
    (zeta,) = _ratios(_model({"modal_ratio": 0.03}))
    assert zeta == pytest.approx(ZETA_C + 0.03, rel=1e-10)
    (bare,) = _ratios(_model())
    assert bare == pytest.approx(ZETA_C, rel=1e-10)


def test_rayleigh_damping_adds_alpha_over_two_omega_and_beta_omega_over_two():
    alpha, beta = 4.0, 2.0e-5
    (zeta,) = _ratios(_model({"rayleigh_mass": alpha, "rayleigh_stiffness": f"{beta * 1e3} ms"}))
    assert zeta == pytest.approx(ZETA_C + alpha / (2 * OMEGA) + beta * OMEGA / 2, rel=1e-10)


def test_per_mode_ratios_go_by_frequency_and_the_last_applies_above():
    # Two flexible modes of an undamped three-inertia chain (classical damping: the modes keep
    # their shapes), the given ratios in order of frequency; one ratio given applies to both.
    given = _ratios(_model({"modal_ratio": [0.01, 0.04]}, third=True, c=0.0))
    np.testing.assert_allclose(given, [0.01, 0.04], rtol=1e-10)
    one = _ratios(_model({"modal_ratio": [0.01]}, third=True, c=0.0))
    np.testing.assert_allclose(one, [0.01, 0.01], rtol=1e-10)
    modes = modal_analysis(
        linearize(model_from_dict(_model({"modal_ratio": [0.01, 0.04]}, third=True, c=0.0)), None)
    )
    flexible = [m.damping_ratio for m in modes.modes if not m.rigid_body]
    np.testing.assert_allclose(flexible, [0.01, 0.04], rtol=1e-9)


def test_damping_table_round_trips_and_is_validated():
    data = _model({"modal_ratio": [0.02, 0.05], "rayleigh_mass": "3 1/s"})
    model = model_from_dict(data)
    assert model.damping.rayleigh_mass == 3.0
    assert model_from_dict(model_to_dict(model)) == model
    for field, value, fragment in (
        ("modal_ratio", -0.1, "modal_ratio"),
        ("rayleigh_mass", "2 rad/s", "rayleigh_mass"),
        ("rayleigh_stiffness", -1e-4, "rayleigh_stiffness"),
        ("modal_ratio", [], "modal_ratio"),
        ("viscous", 1.0, "viscous"),
    ):
        with pytest.raises(ModelError) as info:
            model_from_dict(_model({field: value}), source="axle.toml")
        text = str(info.value)
        assert "axle.toml" in text
        assert fragment in text


def test_speed_sweeps_carry_the_models_damping_as_each_linear_model_does():
    # The order response's speed sweep builds its matrices apart from `linearize`: at each speed
    # its damping must be the linear model's, [damping] included (equal but for rounding).
    import dataclasses

    from torsionkit.linear.sweep import linear_sweep
    from torsionkit.toolkit import read_model
    from torsionkit.toolkit.components import ModelDamping
    from torsionkit.toolkit.operating_points import OperatingPoint, StaticSolver

    base = read_model("compact-fwd")
    model = dataclasses.replace(
        base, damping=ModelDamping(modal_ratio=(0.02,), rayleigh_mass=1.5, rayleigh_stiffness=1e-5)
    )
    speeds = np.array([1500.0, 3000.0]) * math.pi / 30
    sweep = linear_sweep(model, 3, 60.0, speeds)
    plain = linear_sweep(base, 3, 60.0, speeds)
    for i, w in enumerate(speeds):
        state = StaticSolver(sweep.builder.drivetrain).solve(OperatingPoint("x", 3, w, 60.0))
        lin = sweep.builder.build(state)
        scale = np.abs(lin.damping).max()
        np.testing.assert_allclose(sweep.damping[i], lin.damping, atol=1e-9 * scale)
        assert np.abs(sweep.damping[i] - plain.damping[i]).max() > 0.01 * scale
