"""Stability of harmonic balance solutions: Floquet multipliers by the monodromy or by Hill.

The linearization about a periodic solution is the linear periodic system

    M·q̈ + C·q̇ + K·q + Gᵀ·(a(t)·G·q + b(t)·G·q̇) = 0,

a, b the nonlinear laws' derivatives along the orbit, at the AFT's N samples of the period.

**Monodromy** (:func:`floquet_multipliers`, the default): the fundamental matrix of that system
over one period, with the law derivatives held constant over each sample's interval (the
linearization the AFT samples; at least ``MIN_SAMPLES`` of them, the series sampled finer where
the basis has fewer), its eigenvalues the 2n multipliers, one per state. Each law derivative
is split into a constant part (the median of a(t), the minimum of b(t)) and the departure from
it; in the eigenvectors of the constant part's state matrix the constant part is propagated
exactly (e^{Λh}: stiff modes at any step), and the departures, which act only on the nonlinear
elements' coordinates and rates, by exponential collocation at two Gauss nodes per block of
samples (:mod:`torsionkit.nonlinear.harmonic._floquet_kernels`). A run of samples where no
departure acts is one exact step; elsewhere a block holds at most N/``BLOCKS`` samples, over
which each departure is a straight line within ``LINE_TOL`` of its range, and lasts at most
``REACH`` over the frequency a coordinate's departure imposes (down to single samples at kinks
and at the narrow peaks of regularized friction, and substeps of a sample beyond). The
multipliers converge to those of the continuous linearization as N grows (the error of holding
the samples: O(1/N²) where the derivatives are smooth, O(1/N) at their jumps).

**Hill's method** (:func:`hill_exponents`): the periodic solution perturbed by e^{λt}·p(τ), p
expanded on the same basis; for Z(s) = K + s·C + s²·M this is the quadratic eigenproblem
(λ²·Δ2 + λ·Δ1 + Δ0)·P = 0, Δ0 the harmonic balance Jacobian. Its 2m(2H+1) eigenvalues are the
2m Floquet exponents, each repeated with shifts i·k·ω. One exponent per multiplier is kept: the
one whose eigenvector is most centred on the harmonic index (the centroid of its energy over
k = −H…H closest to 0). Sorting by the imaginary part instead would mis-select the exponents of
a period doubling, whose two most central replicas sit at ±ω/2. The perturbation is expanded on
``HILL_HARMONICS`` × H harmonics (twice that where two multipliers nearly meet) and the law
derivatives sampled at ``HILL_SAMPLES`` points, their jumps located between the samples
(:func:`hill_selection`): truncated to the solution's own few harmonics and samples it smears
the law derivatives' kinks and peaks, and its multipliers converge slowly with both.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import linalg
from scipy.linalg import lapack

from torsionkit.errors import ConfigurationError, NumericalError
from torsionkit.nonlinear.harmonic import _floquet_kernels as kernels
from torsionkit.nonlinear.harmonic.basis import FourierBasis
from torsionkit.nonlinear.harmonic.basis import basis as fourier_basis

METHODS = ("monodromy", "hill")
# The monodromy holds the law derivatives at no fewer samples of the period than this.
MIN_SAMPLES = 1024
# Most blocks of samples of the monodromy where the law derivatives depart from their constant
# part: a block holds at most N/BLOCKS samples.
BLOCKS = 32
# Over a block each departure is a straight line within this fraction of its range.
LINE_TOL = 0.01
# The most (frequency a departure of a coordinate imposes) × (duration) of a block.
REACH = 0.25
# A departure below this fraction of its range is zero (that sample's block is exact).
ZERO_TOL = 1e-9
# Condition number of the constant part's eigenvectors beyond which they are not a basis.
MAX_CONDITION = 1e10
# Hill's method: stability harmonics per harmonic of the solution, and the fewest samples of
# the law derivatives along the orbit (see :func:`hill_selection`).
HILL_HARMONICS = 3
HILL_SAMPLES = 2**18
# Two multipliers closer than this: Hill's on twice the stability harmonics (see
# :func:`hill_selection`).
CLOSE = 0.02
# Hill's selection checks (:func:`_check_selection`): a family is resolved where its replicas
# lie within this fraction of ω of λ ± i·ω; the bound on the exponents' sum against Liouville's
# formula over one period, absolute and per unit of Hill's accuracy Σ T·δ.
RESOLVED = 0.05
# A law derivative's step between two samples over this fraction of its range is a jump to
# locate (``hill_selection(locate_jumps=True)``, the default).
JUMP_TOL = 0.05
NEGLIGIBLE = 1e-6
# Replicas within this fraction of ω of each other are replicas whatever Hill's accuracy says
# (the eigenvalues' rounding; two families that close are one multiplier to within 6e-9).
ROUNDING = 1e-9
LIOUVILLE_TOL = 1e-6
LIOUVILLE_FACTOR = 10.0


# |μ| ≤ 1 + STABLE_MARGIN is stable (the multipliers' precision on a neutral mode).
STABLE_MARGIN = 1e-6


def is_stable(multipliers: NDArray, margin: float = STABLE_MARGIN) -> bool:
    """Whether every multiplier has |μ| ≤ 1 + ``margin``. [-]"""
    return bool(np.all(np.abs(multipliers) <= 1 + margin))


def hill_exponents(problem, basis: FourierBasis, solution, harmonics=None, samples=None) -> NDArray:
    """Return the 2m Floquet exponents of ``solution`` by Hill's (:func:`hill_selection`). [1/s]"""
    return hill_selection(problem, basis, solution, harmonics, samples).exponents


def hill_selection(
    problem,
    basis: FourierBasis,
    solution,
    harmonics: int | None = None,
    samples: int | None = None,
    locate_jumps: bool = True,
) -> HillFloquet:
    """Hill's exponents, multipliers and their accuracy at ``solution`` (:func:`hill_floquet`).

    The perturbation is expanded on ``harmonics`` stability harmonics (default
    ``HILL_HARMONICS`` × the solution's H, and twice that where two multipliers lie within
    ``CLOSE`` of each other; at least H), the solution's coefficients padded with zeros, and
    the law derivatives along the orbit sampled at ``samples`` points (default
    ``HILL_SAMPLES``; never fewer than the basis's N). Both truncations converge slowly where
    the law derivatives jump (a contact, a clearance): the eigenvectors' harmonics decay only
    as 1/k, and a jump's sampled Fourier coefficients place it within half a sample (an error
    in the multipliers of about the jump's stiffness × T/(2N) relative to the modes it acts
    on). Where two multipliers nearly meet (a complex pair about to become two reals, or the
    reverse) an error ε of the characteristic polynomial moves them by about ε over their
    distance (√ε where they meet): there the stability harmonics are doubled (ε about 8 times
    smaller for a jump).

    ``locate_jumps`` (default): the law derivatives' jumps between samples located on the
    solution's Fourier series and their Fourier coefficients corrected
    (:func:`_located_spectrum`; laws per channel, not phased): the coefficients' error from
    O(1/N) to O(1/N²).
    """
    if problem.mass is None or problem.damping is None:
        raise ConfigurationError("Hill's method needs a problem with constant mass and damping")
    h = basis.harmonics
    hs = HILL_HARMONICS * h if harmonics is None else int(harmonics)
    if hs < h:
        raise ConfigurationError(
            f"Hill's method: {hs} stability harmonics, fewer than the solution's {h}"
        )
    out = _hill_on(problem, basis, solution, hs, samples, locate_jumps)
    if harmonics is None and _closest(out.multipliers) < CLOSE:
        out = _hill_on(problem, basis, solution, 2 * hs, samples, locate_jumps)
    return out


def _closest(mu: NDArray) -> float:
    """Least distance between two of the multipliers ``mu`` above ``CLOSE`` in modulus. [-]

    inf for fewer than two (the multipliers near 0, of strongly damped modes, are left out).
    """
    mu = mu[np.abs(mu) > CLOSE]
    if mu.size < 2:
        return math.inf
    gaps = np.abs(mu[:, None] - mu[None, :])
    return float(np.min(gaps[np.triu_indices(mu.size, 1)]))


def _hill_on(problem, basis, solution, hs: int, samples, locate_jumps: bool) -> HillFloquet:
    """Hill's selection at ``solution`` on ``hs`` stability harmonics (:func:`hill_selection`)."""
    h = basis.harmonics
    ns = max(basis.samples, HILL_SAMPLES if samples is None else int(samples), 4 * hs + 2)
    big = fourier_basis(hs, ns)
    m, size = problem.m, big.size
    u = np.zeros((m, size))
    u[:, : 2 * h + 1] = np.reshape(solution.y, (m, basis.size))
    w, p = solution.omega, solution.p
    z, _ = problem.linear_operator(big, p)
    located = None
    if locate_jumps and not problem.phased:
        located = _located_jacobian(problem, big, u, w, p)
    if located is None:
        _, jnl, rate = problem._nonlinear(big, u, w, p, memo=False)
    else:
        jnl, rate = located
    eye = np.eye(size)
    mass = np.atleast_2d(problem.mass)
    damping = np.atleast_2d(problem.damping)
    d1 = 2 * w * np.kron(mass, big.derivative) + np.kron(damping, eye)
    if rate is not None:
        d1 += rate
    return hill_floquet(z + jnl, d1, np.kron(mass, eye), m, size, w)


def _located_jacobian(problem, big: FourierBasis, u: NDArray, w: float, p: float):
    """Hill's law Jacobian and rate blocks on ``big`` with the derivatives' jumps located.

    None where the law has full derivative blocks (q, q, N) (the plain AFT's then).
    """
    g = problem.directions
    law = problem.law_for(p)
    xq = u if g is None else g @ u
    q, size, d = xq.shape[0], big.size, big.derivative
    both = big.to_time(np.concatenate([xq, xq @ d.T]))
    _, dfx, dfv = law(both[:q], w * both[q:])
    dfx, dfv = np.atleast_2d(np.asarray(dfx, float)), np.atleast_2d(np.asarray(dfv, float))
    if dfx.shape != (q, big.samples) or dfv.shape != dfx.shape:
        return None
    jx = big.spectrum_multiplication(_located_spectrum(big, law, xq, w, dfx, 1))
    jv = None
    if np.any(dfv):
        jv = big.spectrum_multiplication(_located_spectrum(big, law, xq, w, dfv, 2))
    jac = np.zeros((q * size, q * size))
    rate = None if jv is None else np.zeros_like(jac)
    for e in range(q):
        sl = slice(e * size, (e + 1) * size)
        jac[sl, sl] = jx[e] if jv is None else jx[e] + w * jv[e] @ d
        if jv is not None:
            rate[sl, sl] = jv[e]
    if g is None:
        return jac, rate
    gk = np.kron(g, np.eye(size))
    return gk.T @ jac @ gk, None if rate is None else gk.T @ rate @ gk


def _located_spectrum(big: FourierBasis, law, xq: NDArray, w: float, values, which: int):
    """Half spectra (q, N/2+1) of law derivatives sampled at ``values`` (q, N), jumps located.

    A jump: a step between two samples over ``JUMP_TOL`` of the channel's range and over 10 ×
    both neighbouring steps. Its instant is bisected to 1e-12 of a sample on the Fourier
    series (the law evaluated there, ``which`` 1: ∂f/∂x, 2: ∂f/∂v; the side it is on the
    nearer sample value), and over that sample interval the trapezoid rule of the DFT is
    replaced by the exact integral of each side's value times e^{−inτ}, n up to 2H: the
    coefficients' error from O(1/N) to O(1/N²).
    """
    n = big.samples
    spec = np.fft.rfft(values, axis=-1) / n
    step = np.roll(values, -1, axis=-1) - values
    size = np.abs(step)
    span = np.ptp(values, axis=-1, keepdims=True)
    big_step = (size > JUMP_TOL * span) & (size > 0)
    isolated = (size > 10 * np.roll(size, 1, axis=-1)) & (size > 10 * np.roll(size, -1, axis=-1))
    rows, cols = np.nonzero(big_step & isolated)
    if rows.size == 0:
        return spec
    h = 2 * math.pi / n
    left = values[rows, cols]
    right = values[rows, (cols + 1) % n]
    lo, hi = np.zeros(rows.size), np.ones(rows.size)
    q = xq.shape[0]
    both = np.concatenate([xq, xq @ big.derivative.T])
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        at = big.at(both, (cols + mid) * h)
        out = np.atleast_2d(np.asarray(law(at[:q], w * at[q:])[which], float))
        val = out[rows, np.arange(rows.size)]
        on_left = np.abs(val - left) <= np.abs(val - right)
        lo, hi = np.where(on_left, mid, lo), np.where(on_left, hi, mid)
    cut = (cols + 0.5 * (lo + hi)) * h
    a, b = cols * h, (cols + 1) * h
    m = np.arange(0, min(4 * big.harmonics + 2, n // 2 + 1))[:, None]  # G_n, n up to 2H

    def integral(t0, t1):
        safe = np.where(m == 0, 1, m)
        part = (np.exp(-1j * safe * t1) - np.exp(-1j * safe * t0)) / (-1j * safe)
        return np.where(m == 0, t1 - t0, part) / (2 * math.pi)

    exact = left * integral(a, cut) + right * integral(cut, b)
    trapezoid = 0.5 * (left * np.exp(-1j * m * a) + right * np.exp(-1j * m * b)) / n
    np.add.at(spec, (rows, slice(0, m.shape[0])), (exact - trapezoid).T)
    return spec


def hill_from_matrices(
    d0: NDArray, d1: NDArray, d2: NDArray, m: int, size: int, omega: float
) -> NDArray:
    """Return the 2m Floquet exponents of (λ²·Δ2 + λ·Δ1 + Δ0)·P = 0 (m coordinates, 2H+1 each).

    ``omega`` the base frequency [rad/s]; see :func:`hill_floquet`. [1/s]
    """
    return hill_floquet(d0, d1, d2, m, size, omega).exponents


@dataclass(frozen=True)
class HillFloquet:
    """Floquet exponents and multipliers selected from Hill's eigenvalues.

    Parameters
    ----------
    exponents : ndarray
        The 2m exponents λ, one per family of replicas λ + i·k·ω. [1/s]
    multipliers : ndarray
        exp(λ·T), T = 2π/ω; real (the sign of its real part times its modulus) where the family
        is its own conjugate. [-]
    accuracy : ndarray
        Per multiplier, |μ|·T·δ with δ the distance between the exponent shifted by ±i·ω and its
        nearest replica: how far Hill's truncation leaves its replicas from being exact copies
        (0 for an exact Hill matrix). [-]
    real : ndarray of bool
        Per multiplier, whether its family is its own conjugate (a real multiplier). [-]
    """

    exponents: NDArray
    multipliers: NDArray
    accuracy: NDArray
    real: NDArray


def hill_floquet(
    d0: NDArray, d1: NDArray, d2: NDArray, m: int, size: int, omega: float
) -> HillFloquet:
    """Floquet exponents and multipliers of (λ²·Δ2 + λ·Δ1 + Δ0)·P = 0 by family selection.

    The 2m(2H+1) eigenvalues are 2m families of replicas λ + i·k·ω (the same multiplier, the
    eigenvector's harmonics shifted by k). The eigenvalues are visited in the order of their
    eigenvectors' harmonic centroid (closest to 0 first: the best converged replicas); one is
    kept unless it is a replica of one already kept: its difference from it, less the nearest
    nonzero multiple i·k·ω, within 1.5 × the lesser of the two's replica distances δ (at most
    ω/4). δ is the distance of λ ± i·ω from the nearest other eigenvalue: Hill's own accuracy.
    A family whose conjugate is a replica of itself (|λ̄ − λ − i·k·ω| within the same bound for
    some integer k) has a real multiplier: a positive one (λ real) or a negative one
    (Im λ = ω/2 up to the truncation), which the truncation alone would split into a complex
    pair. Centroids alone would keep both ±ω/2 replicas of a negative real multiplier's family
    and drop another.

    Raises
    ------
    HillSelectionError
        The selection lost multipliers (:func:`_check_selection`): fewer than 2m families, an
        eigenvalue left out of every kept family whose replicas are resolved and whose
        multiplier is larger than a kept one's (the stiff modes' eigenvalues beyond the
        harmonic window are centred too and take its place), or, where every kept family is
        resolved, the exponents' sum off Liouville's formula.
    """
    n = m * size
    inv2 = np.linalg.inv(d2)
    a = np.zeros((2 * n, 2 * n))
    a[:n, n:] = np.eye(n)
    a[n:, :n] = -inv2 @ d0
    a[n:, n:] = -inv2 @ d1
    lam, vec = linalg.eig(a)
    if not np.all(np.isfinite(lam)):
        raise NumericalError("Hill's method: the eigenvalues are not finite")
    centroid = _centroids(vec[:n], m, size)
    order = np.argsort(np.abs(centroid), kind="stable")
    delta = _replica_distance(lam, omega)
    kept: list[int] = []
    for i in order:
        if not any(_replicas(lam[i], lam[j], omega, _tol(delta[i], delta[j], omega)) for j in kept):
            kept.append(int(i))
        if len(kept) == 2 * m:
            break
    if len(kept) < 2 * m:
        raise HillSelectionError(
            f"Hill's method: only {len(kept)} of {2 * m} families of exponents found "
            "(the harmonics do not resolve the replicas)"
        )
    exponents = lam[kept]
    period = 2 * math.pi / omega
    _check_selection(lam, kept, delta, centroid, omega, np.einsum("ij,ji->", inv2, d1).real / size)
    mu = np.exp(exponents * period)
    real = np.array(
        [
            z.imag == 0.0
            or _replicas(np.conj(z), z, omega, _tol(delta[i], delta[i], omega), conjugate=True)
            for z, i in zip(exponents, kept, strict=True)
        ]
    )
    mu = np.where(real, np.sign(mu.real) * np.abs(mu) + 0j, mu)
    accuracy = np.abs(mu) * period * delta[kept]
    return HillFloquet(exponents, mu, accuracy, real)


class HillSelectionError(NumericalError):
    """Hill's family selection lost multipliers (its harmonics do not resolve the replicas)."""


def _check_selection(lam, kept: list[int], delta, centroid, omega: float, trace: float) -> None:
    """Raise :class:`HillSelectionError` where the 2m kept families lost a multiplier.

    ``trace`` = tr(Δ2⁻¹·Δ1)/(2H+1): −(the sum of the 2m exponents) by Liouville's formula
    (det Φ(T) = exp(∫ tr A dt), A the first-order system's matrix; tr A = −tr(M⁻¹·(C + b(t)))
    and the mean of b(t) is its harmonic 0, exact in the truncation). Two checks:

    - **Left out:** an eigenvalue whose replicas are resolved (δ ≤ ``RESOLVED`` · ω), a replica
      of no kept family (within the greater of the two's bounds), with a multiplier larger
      than the smallest kept one by more than Hill's accuracy and above ``NEGLIGIBLE`` in
      modulus, its eigenvector as centred as a kept one's (within half a harmonic; the
      replicas at the window's edge are the least converged): a family the centring gave away
      to an unresolved one (a multiplier below ``NEGLIGIBLE`` cannot move a stability decision).
    - **Liouville:** where every kept family is resolved, T·|Σ Re λ + trace| within
      ``LIOUVILLE_TOL`` + ``LIOUVILLE_FACTOR`` · Σ T·δ (Hill's own accuracy of the exponents).
    """
    period = 2 * math.pi / omega
    chosen = lam[kept]
    resolved = delta <= RESOLVED * omega
    weakest = max(float(np.min(chosen.real)), math.log(NEGLIGIBLE) / period)
    taken = np.zeros(lam.size, bool)
    taken[kept] = True
    centred = np.abs(centroid) <= np.abs(centroid[kept]).max() + 0.5
    for i in np.flatnonzero(resolved & centred & ~taken & (lam.real > weakest)):
        if (lam[i].real - weakest) * period <= 2 * delta[i] * period:
            continue
        if not any(
            _replicas(lam[i], lam[j], omega, _tol(*[max(delta[i], delta[j])] * 2, omega), True)
            for j in kept
        ):
            raise HillSelectionError(
                f"Hill's method: the exponent {lam[i]:.6g} [1/s] (multiplier modulus "
                f"{math.exp(lam[i].real * period):.4g}) is in no kept family: the selection "
                "lost multipliers (the harmonics do not centre the replicas)"
            )
    if np.all(resolved[kept]):
        off = abs(float(np.sum(chosen.real)) + trace) * period
        bound = LIOUVILLE_TOL + LIOUVILLE_FACTOR * float(np.sum(delta[kept])) * period
        if off > bound:
            raise HillSelectionError(
                f"Hill's method: the exponents' sum is off Liouville's formula by {off:.3g} "
                f"over the period (bound {bound:.3g}): the selection lost multipliers"
            )


def liouville_determinant(mass, damping, dfv, omega: float, coupling=None) -> float:
    """Return det Φ(T) of M·q̈ + C·q̇ + K·q + Gᵀ·(a(t)·G·q + b(t)·G·q̇) = 0 by Liouville's formula.

    exp(−T·tr(M⁻¹·C) − Σ_e κ_e·∫ b_e dt), κ = diag(G·M⁻¹·Gᵀ): the product of the 2n
    multipliers, whatever K and a(t). ``mass`` [kg·m²], ``damping`` [N·m·s/rad] (n, n); ``dfv``
    b(t) [N·m·s/rad] at N uniform samples, (m, N); ``omega`` [rad/s]; ``coupling`` G (m, n)
    (default the identity). [-]
    """
    mass = np.atleast_2d(np.asarray(mass, float))
    inv = np.linalg.inv(mass)
    g = np.eye(mass.shape[0]) if coupling is None else np.atleast_2d(np.asarray(coupling, float))
    kappa = np.einsum("ej,jk,ek->e", g, inv, g)
    period = 2 * math.pi / omega
    mean = np.atleast_2d(np.asarray(dfv, float)).mean(axis=1)
    return math.exp(-period * (np.trace(inv @ np.atleast_2d(damping)) + kappa @ mean))


def _replica_distance(lam: NDArray, omega: float) -> NDArray:
    """Per eigenvalue, the distance of λ ± i·ω from the nearest other eigenvalue. [1/s]"""
    out = np.empty(lam.size)
    for i, z in enumerate(lam):
        d = np.minimum(np.abs(lam - (z + 1j * omega)), np.abs(lam - (z - 1j * omega)))
        d[i] = math.inf
        out[i] = d.min()
    return out


def _tol(a: float, b: float, omega: float) -> float:
    """Bound on the distance of two replicas: 1.5 × the lesser replica distance, below ω/4.

    Never below ``ROUNDING`` · ω: where Hill's matrix is exact to rounding (a smooth law) the
    replica distances are themselves rounding, and a negative real multiplier's conjugate
    replica (Im λ = ω/2) lies as far from ω/2 as they do.
    """
    return min(max(1.5 * min(a, b), ROUNDING * omega), 0.25 * omega)


def _replicas(a: complex, b: complex, omega: float, tol: float, conjugate: bool = False) -> bool:
    """Whether ``a`` − ``b`` is a nonzero multiple of i·ω within ``tol``.

    Any multiple, 0 too, if ``conjugate`` (the conjugate of a family in the family).
    """
    diff = a - b
    k = round(diff.imag / omega)
    if k == 0 and not conjugate:
        return False
    return abs(diff - 1j * k * omega) <= tol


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


def hill_stability(
    problem,
    basis: FourierBasis,
    solution,
    margin: float = STABLE_MARGIN,
    harmonics: int | None = None,
    samples: int | None = None,
    locate_jumps: bool = True,
):
    """``(stable, multipliers)`` of a solution by Hill's method (|μ| ≤ 1 + margin is stable).

    ``harmonics``, ``samples``, ``locate_jumps``: the stability harmonics, the law
    derivatives' samples and whether their jumps are located (:func:`hill_selection`). Where
    the selection loses multipliers (a :class:`HillSelectionError`) they are the monodromy's
    (:func:`monodromy_stability`): the returned :class:`Stability` names the method and why.
    """
    try:
        mu = hill_selection(problem, basis, solution, harmonics, samples, locate_jumps).multipliers
    except HillSelectionError as error:
        try:
            stable, mu = monodromy_stability(problem, basis, solution, margin)
        except (ConfigurationError, NumericalError) as other:
            raise HillSelectionError(f"{error}; no monodromy to fall back to: {other}") from None
        return Stability(stable, mu, "monodromy", str(error))
    return Stability(is_stable(mu, margin), mu, "hill")


class Stability(tuple):
    """``(stable, multipliers)`` with the method that gave the multipliers.

    ``method``: ``"hill"`` or ``"monodromy"``; ``fallback``: why Hill's selection was set aside
    for the monodromy (empty where it was not).
    """

    def __new__(cls, stable: bool, multipliers: NDArray, method: str, fallback: str = ""):
        """Hold ``(stable, multipliers)`` and the method (and fallback) that gave them."""
        out = super().__new__(cls, (stable, multipliers))
        out.method = method
        out.fallback = fallback
        return out


def monodromy_stability(problem, basis: FourierBasis, solution, margin: float = STABLE_MARGIN):
    """``(stable, multipliers)`` of a solution by its monodromy (|μ| ≤ 1 + margin is stable).

    For problems with constant mass and damping, Z(s) = K + s·C + s²·M: K is Z(0) (Z checked
    against K − ω²·M + i·ω·C once per problem).
    """
    if problem.mass is None or problem.damping is None:
        raise ConfigurationError("the monodromy needs a problem with constant mass and damping")
    w, p = solution.omega, solution.p
    if not problem._cached(("second order",), lambda: _second_order(problem, p, w)):
        raise ConfigurationError(
            "the monodromy needs Z(s) = K + s·C + s²·M: the problem's dynamic stiffness is not "
            "that of its mass and damping"
        )
    # K = Re Z(0): the cos-cos entries of the real operator's harmonic 0 (memoized at p).
    size = basis.size
    stiffness = problem.linear_operator(basis, p)[0][::size, ::size]
    dfx, dfv = _derivatives(problem, basis, solution)
    if dfx.ndim != 2:
        raise ConfigurationError(
            "the monodromy needs each force channel's law on its own channel (derivatives "
            "(q, N)); a law with full blocks (q, q, N) has Hill's method (method='hill')"
        )
    mu = floquet_multipliers(
        problem.mass, problem.damping, stiffness, dfx, dfv, w, coupling=problem.directions
    )
    return Stability(is_stable(mu, margin), mu, "monodromy")


def _second_order(problem, p: float, w: float) -> bool:
    """Whether Z(ω) at ``p`` is Z(0) − ω²·M + i·ω·C with Z(0) real."""
    z0 = np.atleast_2d(problem.stiffness(p, 0)[0])
    z1 = np.atleast_2d(problem.stiffness(p, 1)[0])
    second = np.real(z0) - w * w * np.asarray(problem.mass) + 1j * w * np.asarray(problem.damping)
    scale = max(float(np.abs(z1).max()), 1e-300)
    return bool(np.abs(z1 - second).max() <= 1e-9 * scale and not np.any(np.imag(z0)))


def stability(
    problem, basis: FourierBasis, solution, method: str = "monodromy", margin=STABLE_MARGIN
):
    """``(stable, multipliers)`` by ``method``: ``monodromy`` (default) or ``hill``."""
    if method == "monodromy":
        return monodromy_stability(problem, basis, solution, margin)
    if method == "hill":
        return hill_stability(problem, basis, solution, margin)
    raise ConfigurationError(f"unknown stability method {method!r}; choose from {METHODS}")


def _derivatives(problem, basis: FourierBasis, solution):
    """Return the law derivatives along a solution at ``MIN_SAMPLES`` or more samples.

    Those of the problem's last Jacobian where it was at the solution (a continuation point).
    """
    if basis.samples >= MIN_SAMPLES:
        last = problem.derivatives_at(basis, solution.y, solution.p)
        if last is not None:
            return last
    law = problem.law_for(solution.p)
    g = problem.directions
    u = solution.y if g is None else g @ solution.y
    return law_derivatives(basis, law, u, solution.omega, MIN_SAMPLES)


def law_derivatives(basis: FourierBasis, law, u: NDArray, omega: float, samples: int = 0):
    """Return the laws' derivatives ∂f/∂x, ∂f/∂v along coefficients ``u``, (m, N) each.

    ``u`` (m, 2H+1); ``omega`` the base frequency [rad/s]. At the basis's N samples, or at
    ``samples`` when that is more (the series sampled finer: the held samples of the monodromy
    converge to the continuous linearization as their number grows). [-]
    """
    u = np.atleast_2d(u)
    if samples > basis.samples:
        basis = fourier_basis(basis.harmonics, samples)
    both = basis.to_time(np.concatenate([u, u @ basis.derivative.T]))
    m = u.shape[0]
    _, dfx, dfv = law(both[:m], omega * both[m:])
    return np.atleast_2d(np.asarray(dfx, float)), np.atleast_2d(np.asarray(dfv, float))


def floquet_multipliers(
    mass: NDArray,
    damping: NDArray,
    stiffness: NDArray,
    dfx: NDArray,
    dfv: NDArray,
    omega: float,
    coupling: NDArray | None = None,
) -> NDArray:
    """Floquet multipliers of M·q̈ + C·q̇ + K·q + Gᵀ·(a(t)·G·q + b(t)·G·q̇) = 0 by its monodromy.

    Parameters
    ----------
    mass, damping, stiffness : ndarray
        M [kg·m²], C [N·m·s/rad], K [N·m/rad] of the n coordinates, (n, n).
    dfx, dfv : ndarray
        a(t) [N·m/rad] and b(t) [N·m·s/rad]: the derivatives of the m element laws by their
        coordinate and rate at N uniform samples of the period, (m, N); held over each sample.
    omega : float
        Base angular frequency: the period is 2π/ω. [rad/s]
    coupling : ndarray, optional
        G (m, n): each element's coordinate as a combination of the n coordinates [rad/rad]
        (default the identity: the elements act on the coordinates themselves).

    Returns
    -------
    ndarray
        The 2n multipliers (complex), by decreasing modulus. [-]

    Raises
    ------
    NumericalError
        A singular mass matrix, a linearization that is not finite, a constant part without a
        basis of eigenvectors (e.g. a free rigid-body mode without damping to ground), a
        singular collocation step or a monodromy that is not finite.

    Notes
    -----
    The constant part of a(t) is its median, that of b(t) its minimum: the departures of the
    rates then only add damping to the exactly propagated part (a block of samples longer than
    the time constant of damping the exact part applies could not take it away again). The
    departures of the coordinates impose a frequency √(|Δa|·κ) (κ = G·M⁻¹·Gᵀ of the element),
    and a block is at most ``REACH`` / that frequency long.
    """
    mass = np.ascontiguousarray(np.atleast_2d(mass), dtype=float)
    n = mass.shape[0]
    g = np.eye(n) if coupling is None else np.atleast_2d(np.asarray(coupling, float))
    a = np.ascontiguousarray(np.atleast_2d(dfx), dtype=float)
    b = np.ascontiguousarray(np.atleast_2d(dfv), dtype=float)
    # The constant parts, and the departures from them: the channels (an element's coordinate
    # or rate) where one acts at all, each fed back into its element's torque.
    try:
        parts = kernels.prepare(
            mass,
            np.ascontiguousarray(np.atleast_2d(damping), dtype=float),
            np.ascontiguousarray(np.atleast_2d(stiffness), dtype=float),
            np.ascontiguousarray(g),
            a,
            b,
            ZERO_TOL,
        )
    except np.linalg.LinAlgError:
        raise NumericalError("monodromy: the mass matrix is singular") from None
    if parts[0]:
        raise NumericalError("monodromy: the linearization is not finite")
    wr, wi, _, vr, info = lapack.dgeev(parts[1], compute_vl=0)
    if info != 0:
        raise NumericalError("monodromy: the eigenvalues of the constant part did not converge")
    samples = a.shape[1]
    try:
        code, condition, mono = kernels.finish(
            wr,
            wi,
            vr,
            *parts[2:],
            2 * math.pi / omega / samples,
            max(samples // BLOCKS, 1),
            LINE_TOL,
            REACH,
            MAX_CONDITION,
        )
    except np.linalg.LinAlgError:
        code, condition, mono = 0, math.inf, None
    if not condition <= MAX_CONDITION:
        raise NumericalError(
            f"monodromy: the eigenvectors of the constant part are not a basis (condition "
            f"{condition:.1e}: a defective mode, e.g. a free rigid-body mode without damping to "
            "ground); Hill's method (method='hill') does not need them"
        )
    if code == 1:
        raise NumericalError("monodromy: a singular collocation step (law derivatives too large)")
    if code == 2:
        raise NumericalError("monodromy: the fundamental matrix is not finite")
    wr, wi, _, _, info = lapack.dgeev(mono, compute_vl=0, compute_vr=0)
    if info != 0:
        raise NumericalError("monodromy: the multipliers did not converge")
    mu = wr + 1j * wi
    return mu[np.argsort(-np.abs(mu), kind="stable")]


def bifurcation_kind(mu: NDArray, tol: float = 1e-6) -> str:
    """Name the loss of stability from the multiplier of largest modulus.

    ``fold`` (real, > 0: a turning point or a branch point), ``period doubling`` (real, < 0) or
    ``Neimark-Sacker`` (a complex pair). Real: |Im μ| ≤ ``tol``·max(|μ|, 1) (the monodromy's
    real multipliers are exactly real; Hill's are made real by :func:`hill_floquet` where its
    replicas say so, within its own accuracy).
    """
    k = int(np.argmax(np.abs(mu)))
    z = complex(np.asarray(mu)[k])
    if abs(z.imag) <= tol * max(abs(z), 1.0):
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
