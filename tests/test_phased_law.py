"""Laws with explicitly time-dependent terms (``HarmonicProblem(phased=True)``).

A phased law ``law(x, v, tau)`` also depends on the samples' phase τ = ωt. Checked against a
closed form (a force of the phase is a forcing), against finite differences of the residual
(a parametric stiffness with a cubic term) and, for the stability, against the fundamental
matrix of the Mathieu equation by time integration.
"""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from torsionkit.errors import ConfigurationError
from torsionkit.nonlinear.harmonic.basis import FourierBasis
from torsionkit.nonlinear.harmonic.bifurcation import doubled_problem
from torsionkit.nonlinear.harmonic.solve import (
    HarmonicProblem,
    Solution,
    frequency_parameter,
    newton,
    second_order,
)
from torsionkit.nonlinear.harmonic.stability import hill_selection

ZETA = 0.05


def _problem(law, force=0.0):
    def forcing(p, b):
        f = np.zeros((1, b.size))
        f[0, 1] = force
        return f, np.zeros_like(f)

    return HarmonicProblem(
        1, second_order(1.0, 2 * ZETA, 1.0), law, forcing, frequency_parameter, phased=True
    )


def test_a_force_of_the_phase_is_the_closed_form_forced_response():
    # f(x, v, τ) = k·x − F2·sin τ on the left-hand side, F1·cos τ the external forcing:
    # x'' + 2ζx' + (1 + k)·x = F1·cos Ωt + F2·sin Ωt, X = (F1 − i·F2) / (1 + k − Ω² + 2iζΩ)
    # (x = Re X·e^{iΩt}); Newton to 1e-12 (relative): held to 1e-10.
    k, f1, f2, w = 0.3, 0.2, 0.15, 0.8

    def law(x, v, tau):
        return k * x - f2 * np.sin(tau), np.full_like(x, k), np.zeros_like(v)

    b = FourierBasis(4, 32)
    y, _, _ = newton(_problem(law, f1), b, np.zeros(b.size), w, tol=1e-12)
    x = (f1 - 1j * f2) / (1 + k - w * w + 2j * ZETA * w)
    np.testing.assert_allclose(y[1] - 1j * y[2], x, atol=1e-10)
    np.testing.assert_allclose(y[3:], 0.0, atol=1e-10)


def test_phased_law_jacobian_against_finite_differences():
    # f = ε·cos(2τ)·x + γ·x³ + β·sin(τ)·v at random coefficients, Ω = 1.3: dR/dU and dR/dp
    # against central differences (step 1e-6: truncation ~1e-12, round-off ~1e-10): within
    # 1e-7 of the largest entry. The phase-dependent stiffness couples harmonic k to k ± 2.
    eps, gamma, beta = 0.4, 1.5, 0.2

    def law(x, v, tau):
        f = eps * np.cos(2 * tau) * x + gamma * x**3 + beta * np.sin(tau) * v
        return f, eps * np.cos(2 * tau) + 3 * gamma * x**2, beta * np.sin(tau) + 0 * v

    problem = _problem(law, 0.1)
    b = FourierBasis(5, 64)
    y = np.random.default_rng(5).normal(scale=0.3, size=b.size)
    _, jac, drdp = problem.residual(b, y, 1.3)
    fd = np.empty_like(jac)
    for j in range(y.size):
        e = np.zeros_like(y)
        e[j] = 1e-6
        fd[:, j] = (
            problem.residual(b, y + e, 1.3, False) - problem.residual(b, y - e, 1.3, False)
        ) / 2e-6
    np.testing.assert_allclose(jac, fd, atol=1e-7 * np.abs(jac).max())
    fdp = (
        problem.residual(b, y, 1.3 + 1e-6, False) - problem.residual(b, y, 1.3 - 1e-6, False)
    ) / 2e-6
    np.testing.assert_allclose(drdp, fdp, atol=1e-7 * np.abs(drdp).max())
    # about x = 0 the parametric stiffness alone couples harmonics two apart: cos 1 from
    # cos 3 by ε/2 (the product formula cos τ·cos 3τ = (cos 2τ + cos 4τ)/2), to round-off
    _, jac0, _ = problem.residual(b, np.zeros(b.size), 1.3)
    assert jac0[1, 5] == pytest.approx(eps / 2, abs=1e-12)


@pytest.mark.parametrize(("delta", "eps"), [(0.25, 0.1), (0.3, 0.1), (2.0, 1.5)])
def test_mathieu_by_a_phased_law_against_time_integration(delta, eps):
    # x'' + 2ζx' + (δ + ε·cos τ)·x = 0 as the phased law (δ − 1 + ε·cos τ)·x about the zero
    # solution at Ω = 1: Hill's multipliers (3 × 8 stability harmonics; smooth coefficients:
    # spectrally exact) against the eigenvalues of the fundamental matrix by DOP853 over one
    # period (rtol 1e-12: precision ~1e-10), paired by nearest: within 1e-7.
    def law(x, v, tau):
        a = delta - 1 + eps * np.cos(tau)
        return a * x, a + 0 * x, np.zeros_like(v)

    problem = _problem(law)
    b = FourierBasis(8, 64)
    zero = Solution(1.0, 1.0, np.zeros((1, b.size)), 0.0, 0, b.samples)
    mu = hill_selection(problem, b, zero).multipliers

    def rhs(t, q):
        return [q[1], -2 * ZETA * q[1] - (delta + eps * math.cos(t)) * q[0]]

    cols = [
        solve_ivp(rhs, (0, 2 * math.pi), e, method="DOP853", rtol=1e-12, atol=1e-14).y[:, -1]
        for e in np.eye(2)
    ]
    ref = np.linalg.eigvals(np.column_stack(cols))
    for r in ref:
        assert np.min(np.abs(mu - r)) <= 1e-7


def test_a_phased_law_has_no_period_two_problem():
    def law(x, v, tau):
        return x, 1 + 0 * x, 0 * v

    with pytest.raises(ConfigurationError, match="phased"):
        doubled_problem(_problem(law), 1.0)
