"""Stability of harmonic balance solutions: Hill's method, and monodromy by time integration.

Hill's method perturbs the periodic solution by e^{λt}·p(τ) with p expanded on the same basis;
for Z(s) = K + s·C + s²·M this is the quadratic eigenproblem (λ²·Δ2 + λ·Δ1 + Δ0)·P = 0, Δ0 the
harmonic balance Jacobian. Its 2m(2H+1) eigenvalues are the 2m Floquet exponents, each repeated
with shifts i·k·ω. One exponent per multiplier is kept: the one whose eigenvector is most
centred on the harmonic index (the centroid of its energy over k = −H…H closest to 0). Sorting
by the imaginary part instead would mis-select the exponents of a period doubling, whose two
most central replicas sit at ±ω/2.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from scipy import linalg

from torsionkit.errors import ConfigurationError
from torsionkit.nonlinear.harmonic.basis import FourierBasis, aft


def hill_exponents(problem, basis: FourierBasis, solution) -> NDArray:
    """Return the 2m Floquet exponents of ``solution`` by Hill's method. [1/s]"""
    if problem.mass is None or problem.damping is None:
        raise ConfigurationError("Hill's method needs a problem with constant mass and damping")
    m, size = problem.m, basis.size
    w = solution.omega
    y = solution.y.ravel()
    _, jac, _ = problem.residual(basis, y, solution.p)
    _, _, jv, _ = aft(basis, problem.law_for(solution.p), solution.y, w)
    eye = np.eye(size)
    d = basis.derivative
    mass = np.atleast_2d(problem.mass)
    damping = np.atleast_2d(problem.damping)
    d1 = 2 * w * np.kron(mass, d) + np.kron(damping, eye)
    for e in range(m):
        sl = slice(e * size, (e + 1) * size)
        d1[sl, sl] += jv[e]
    return hill_from_matrices(jac, d1, np.kron(mass, eye), m, size)


def hill_from_matrices(d0: NDArray, d1: NDArray, d2: NDArray, m: int, size: int) -> NDArray:
    """Return the 2m Floquet exponents of (λ²·Δ2 + λ·Δ1 + Δ0)·P = 0 (m coordinates, 2H+1 each)."""
    n = m * size
    inv2 = np.linalg.inv(d2)
    a = np.zeros((2 * n, 2 * n))
    a[:n, n:] = np.eye(n)
    a[n:, :n] = -inv2 @ d0
    a[n:, n:] = -inv2 @ d1
    lam, vec = linalg.eig(a)
    centroid = _centroids(vec[:n], m, size)
    keep = np.argsort(np.abs(centroid), kind="stable")[: 2 * m]
    return lam[keep]


def _centroids(vectors: NDArray, m: int, size: int) -> NDArray:
    """Energy centroid over the harmonic index k = −H…H of each eigenvector (columns)."""
    c = vectors.reshape(m, size, -1)
    a, b = c[:, 1::2], c[:, 2::2]
    pos = np.sum(np.abs(0.5 * (a - 1j * b)) ** 2, axis=0)  # (H, vectors)
    neg = np.sum(np.abs(0.5 * (a + 1j * b)) ** 2, axis=0)
    zero = np.sum(np.abs(c[:, 0]) ** 2, axis=0)
    k = np.arange(1, pos.shape[0] + 1)
    total = zero + pos.sum(axis=0) + neg.sum(axis=0)
    return np.where(total > 0, (k @ pos - k @ neg) / np.where(total > 0, total, 1.0), 0.0)


def multipliers(exponents: NDArray, omega: float) -> NDArray:
    """Floquet multipliers exp(λ·T) of exponents λ over the period T = 2π/ω."""
    return np.exp(np.asarray(exponents) * 2 * math.pi / omega)


def hill_stability(problem, basis: FourierBasis, solution, margin: float = 1e-6):
    """``(stable, multipliers)`` of a solution by Hill's method (|μ| ≤ 1 + margin is stable)."""
    mu = multipliers(hill_exponents(problem, basis, solution), solution.omega)
    return bool(np.all(np.abs(mu) <= 1 + margin)), mu


def bifurcation_kind(mu: NDArray) -> str:
    """Name the loss of stability from the multiplier of largest modulus.

    ``fold`` (real, > 0: a turning point or a branch point), ``period doubling`` (real, < 0) or
    ``Neimark-Sacker`` (a complex pair).
    """
    k = int(np.argmax(np.abs(mu)))
    z = mu[k]
    if abs(z.imag) <= 1e-6 * max(abs(z), 1.0):
        return "fold" if z.real > 0 else "period doubling"
    return "Neimark-Sacker"


def monodromy_multipliers(rhs, y0: NDArray, period: float, rtol: float = 1e-11) -> NDArray:
    """Floquet multipliers from the monodromy matrix of ``rhs`` over one period (time domain).

    The flow's Jacobian is formed by central differences of solutions of scipy's DOP853 started
    at perturbed initial states (relative perturbation 1e-6). The cross-check of Hill's method.
    """
    # deferred: scipy.integrate loads only for this time-domain cross-check of Hill's method
    from scipy.integrate import solve_ivp

    y0 = np.asarray(y0, float)
    n = y0.size
    mono = np.zeros((n, n))
    for j in range(n):
        h = 1e-6 * max(1.0, abs(y0[j]))
        ends = []
        for sign in (1, -1):
            start = y0.copy()
            start[j] += sign * h
            sol = solve_ivp(rhs, (0, period), start, method="DOP853", rtol=rtol, atol=rtol * 1e-2)
            ends.append(sol.y[:, -1])
        mono[:, j] = (ends[0] - ends[1]) / (2 * h)
    return np.linalg.eigvals(mono)
