"""Floquet multipliers of harmonic balance solutions: the monodromy against references and Hill.

The monodromy (``harmonic.stability.floquet_multipliers``, the default stability) against the
fundamental matrix of scipy's DOP853 (Mathieu), the time-domain monodromy of the nonlinear flow
(Duffing), the exact product of the held samples' exponentials (clearance oscillator,
drivetrain), and against Hill's method (``method="hill"``), each at a tolerance derived from the
methods' precision (stated at each test).
"""

import itertools
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm
from scipy.optimize import brentq, linear_sum_assignment

from torsionkit.errors import ConfigurationError, NumericalError
from torsionkit.nonlinear.harmonic.basis import FourierBasis, basis
from torsionkit.nonlinear.harmonic.examples import (
    clearance_oscillator,
    duffing,
    in_contact_start,
)
from torsionkit.nonlinear.harmonic.solve import HarmonicProblem, continuation, stability_summary
from torsionkit.nonlinear.harmonic.stability import (
    HillSelectionError,
    bifurcation_kind,
    floquet_multipliers,
    hill_selection,
    hill_stability,
    law_derivatives,
    liouville_determinant,
    monodromy_multipliers,
    monodromy_stability,
    stability,
)


def _matched(mu, ref):
    """``mu`` reordered to pair each of ``ref`` with its nearest (multipliers of one system)."""
    mu, out = list(np.asarray(mu, complex)), []
    for r in np.asarray(ref, complex):
        k = int(np.argmin([abs(m - r) for m in mu]))
        out.append(mu.pop(k))
    return np.array(out)


def _held_reference(mass, damping, stiffness, g, dfx, dfv, omega):
    """Monodromy of the held samples as the product of each sample's exact exponential."""
    n, samples = mass.shape[0], dfx.shape[1]
    minv = np.linalg.inv(mass)
    h = 2 * math.pi / omega / samples
    phi, cache = np.eye(2 * n), {}
    for k in range(samples):
        key = (dfx[:, k].tobytes(), dfv[:, k].tobytes())
        if key not in cache:
            a = np.zeros((2 * n, 2 * n))
            a[:n, n:] = np.eye(n)
            a[n:, :n] = -minv @ (stiffness + g.T @ (dfx[:, k, None] * g))
            a[n:, n:] = -minv @ (damping + g.T @ (dfv[:, k, None] * g))
            cache[key] = expm(a * h)
        phi = cache[key] @ phi
    return np.linalg.eigvals(phi)


# ---------------------------------------------------------------- Mathieu


@pytest.mark.parametrize(
    ("delta", "eps", "kind"),
    [
        (0.25, 0.1, "period doubling"),  # first tongue: a real multiplier below −1
        (1.0, 0.6, "fold"),  # second tongue: a real multiplier above 1
        (0.3, 0.1, None),  # stable, a complex pair
        (2.0, 1.5, None),  # stable, strongly modulated
    ],
)
def test_mathieu_multipliers_against_time_integration(delta, eps, kind):
    # x'' + 2ζx' + (δ + ε·cos t)·x = 0 (ζ = 0.01): the monodromy from the law derivative's 1024
    # samples equals the eigenvalues of the fundamental matrix integrated by DOP853 (rtol 1e-12)
    # over one period. Precision: the samples held over each interval and the collocation over
    # blocks of at most 1/32 period, measured 1.9e-7 to 7.7e-6 on these cases: held to 3e-5.
    zeta, omega, samples = 0.01, 1.0, 1024

    def rhs(t, y):
        a = np.array([[0.0, 1.0], [-(delta + eps * math.cos(omega * t)), -2 * zeta]])
        return (a @ y.reshape(2, 2)).ravel()

    period = 2 * math.pi / omega
    fund = solve_ivp(rhs, (0, period), np.eye(2).ravel(), method="DOP853", rtol=1e-12, atol=1e-14)
    ref = np.linalg.eigvals(fund.y[:, -1].reshape(2, 2))
    tau = 2 * math.pi * np.arange(samples) / samples
    a = (eps * np.cos(tau))[None]
    mu = floquet_multipliers([[1.0]], [[2 * zeta]], [[delta]], a, np.zeros_like(a), omega)
    np.testing.assert_allclose(_matched(mu, ref), ref, atol=3e-5)
    assert np.all(np.diff(np.abs(mu)) <= 0)  # by decreasing modulus
    if kind is None:
        assert np.abs(mu).max() < 1
    else:
        assert np.abs(mu).max() > 1.01
        assert bifurcation_kind(mu) == kind


@pytest.mark.parametrize(
    ("delta", "eps", "zeta", "samples", "measured"),
    [
        (1.0, 0.5, 0.02, 64, 3.2e-6),  # a fold
        (0.3, 0.2, 0.01, 64, 2.7e-7),  # a period doubling
        (100.0, 80.0, 0.02, 64, 8.1e-5),  # stiff: √ε·dt = 0.88, each sample in 4 substeps
        (25.0, 20.0, 0.0, 128, 6.0e-7),  # undamped, a period doubling, √ε·dt = 0.22
    ],
)
def test_meissner_square_wave_against_its_exact_monodromy(delta, eps, zeta, samples, measured):
    # x'' + 2ζx' + (δ ± ε)·x = 0, the stiffness a square wave of the period 2π held exactly by
    # the samples (+ε over the first and last quarter of them): the monodromy is the product of
    # the two halves' exponentials. The only error is the collocation's over the blocks (each
    # half a run of constant departure: blocks of 1/32 period or shorter where √ε·duration
    # exceeds the reach 0.25): measured 2.7e-7 to 8.1e-5 (the stiff case): held to 3 times that
    # plus 1e-9.
    k = np.arange(samples)
    a = np.where((k < samples // 4) | (k >= 3 * samples // 4), eps, -eps)[None].astype(float)

    def state(stiff):
        return np.array([[0.0, 1.0], [-(delta + stiff), -2 * zeta]])

    ref = np.linalg.eigvals(expm(state(-eps) * math.pi) @ expm(state(eps) * math.pi))
    mu = floquet_multipliers([[1.0]], [[2 * zeta]], [[delta]], a, np.zeros_like(a), 1.0)
    np.testing.assert_allclose(_matched(mu, ref), ref, atol=3 * measured + 1e-9)
    assert np.abs(mu).max() > 1  # each case unstable


# ---------------------------------------------------------------- Duffing

ZETA, GAMMA, FORCE = 0.05, 0.1, 0.3  # x'' + 2ζx' + x + γx³ = F·cos(Ωt), as in test_hb


def test_duffing_monodromy_equals_the_time_domain_and_hill():
    # H = 7 along the resonance's branch. At a stable and an unstable point the monodromy's
    # multipliers equal those of the time-domain monodromy of the nonlinear flow (central
    # differences of DOP853 runs: precision 1e-4) and Hill's (spectrally exact for this smooth
    # law, 1e-7 from the time domain): held to 1e-4. The monodromy's own precision, its law
    # derivative (degree 2 in x) held at 1024 samples: measured 4.7e-6 and 1.6e-5 from the time
    # domain. The stability decision is the same at every point, the loss of stability a fold.
    problem = duffing(ZETA, GAMMA, FORCE)
    b = FourierBasis(7, 64)
    y0 = np.zeros((1, b.size))
    y0[0, 1] = FORCE
    branch = continuation(problem, b, y0, 0.3, 2.0, 0.02, stability=monodromy_stability)
    hill = [hill_stability(problem, b, s) for s in branch.solutions]
    assert [s.stable for s in branch.solutions] == [h[0] for h in hill]
    assert not all(s.stable for s in branch.solutions)
    picks = [next(s for s in branch.solutions if s.stable and s.omega > 1.1)]
    picks.append(next(s for s in branch.solutions if not s.stable))
    for s in picks:
        x0 = b.to_time(s.y[0])[0]
        v0 = s.omega * b.to_time(s.y[0] @ b.derivative.T)[0]

        def rhs(t, y, omega=s.omega):
            return [y[1], FORCE * math.cos(omega * t) - 2 * ZETA * y[1] - y[0] - GAMMA * y[0] ** 3]

        td = monodromy_multipliers(rhs, np.array([x0, v0]), 2 * math.pi / s.omega)
        np.testing.assert_allclose(_matched(s.multipliers, td), td, atol=1e-4)
        _, mu_hill = hill_stability(problem, b, s)
        np.testing.assert_allclose(_matched(s.multipliers, mu_hill), mu_hill, atol=1e-4)
    assert bifurcation_kind(picks[1].multipliers) == "fold"
    # the dispatcher gives either method
    assert stability(problem, b, picks[1], "hill")[0] is False
    np.testing.assert_array_equal(stability(problem, b, picks[1])[1], picks[1].multipliers)


# ---------------------------------------------------------------- clearance oscillator


def test_clearance_oscillator_monodromy_and_hill_agree():
    # Comparin-Singh clearance oscillator (ζ = 0.05, F_m = 0.1, F_a = 0.05), H = 15, Ω 0.2-1.4:
    # the branch through the impacting softening resonance, unstable between its folds. The
    # law's derivative jumps at each contact loss and gain. There the held samples place the
    # switch to half a sample: the moduli of the two methods' multipliers differ by up to
    # 9.0e-3 (measured; Hill's, on 45 harmonics and 2^18 samples with the jumps located, is
    # within 3.9e-4 of the exact monodromy, test below): held to 3e-2. The
    # stability decision is the same at every point (the largest modulus is at least 1.0e-2
    # from 1 at each). At every point the monodromy equals the exact product of the held
    # samples' exponentials to the collocation's precision (measured up to 4.2e-5 with blocks
    # of a reach of 0.25 rad): held to 2e-4.
    zeta, fm, fa = 0.05, 0.1, 0.05
    problem = clearance_oscillator(zeta, fm, fa)
    b = FourierBasis(15, 1024)
    y0 = in_contact_start(zeta, fm, fa, 0.2, b.size)
    branch = continuation(problem, b, y0, 0.2, 1.4, 0.01, stability=monodromy_stability)
    unstable = 0
    for s in branch.solutions:
        used = basis(15, s.samples)
        out = hill_stability(problem, used, s)
        stable, mu = out
        assert (out.method, out.fallback) == ("hill", "")  # the selection's checks all pass
        assert stable == s.stable
        np.testing.assert_allclose(np.abs(_matched(s.multipliers, mu)), np.abs(mu), atol=3e-2)
        unstable += not stable
        dfx, dfv = law_derivatives(used, problem.law, s.y, s.omega, 1024)
        ref = _held_reference(
            np.eye(1), np.array([[2 * zeta]]), np.eye(1), np.eye(1), dfx, dfv, s.omega
        )
        np.testing.assert_allclose(_matched(s.multipliers, ref), ref, atol=2e-4)
    assert unstable > 5


def _clearance_exact(c, omega, zeta):
    """Monodromy of the clearance oscillator's linearization along coefficients ``c``.

    The restoring force's slope is 1 beyond the unit half-gap (|x| > 1) and 0 within: the
    product of the exact exponentials between the crossings of x(t) = ±1, located on the
    Fourier series to 1e-15 rad.
    """
    h = (c.size - 1) // 2
    k = np.arange(1, h + 1)

    def x(t):
        return c[0] + np.sum(c[1::2] * np.cos(k * t) + c[2::2] * np.sin(k * t))

    grid = np.linspace(0.0, 2 * math.pi, 4097)
    on_grid = c[0] + np.cos(np.outer(grid, k)) @ c[1::2] + np.sin(np.outer(grid, k)) @ c[2::2]
    cuts = [0.0, 2 * math.pi]
    for level in (1.0, -1.0):
        vals = on_grid - level
        cuts += [
            brentq(lambda t, lv=level: x(t) - lv, grid[j], grid[j + 1], xtol=1e-15)
            for j in range(4096)
            if vals[j] * vals[j + 1] < 0
        ]
    cuts.sort()
    phi = np.eye(2)
    for a0, a1 in itertools.pairwise(cuts):
        slope = float(abs(x(0.5 * (a0 + a1))) > 1)
        phi = expm(np.array([[0.0, 1.0], [-slope, -2 * zeta]]) * (a1 - a0) / omega) @ phi
    return np.linalg.eigvals(phi)


def test_clearance_oscillator_hill_against_the_exact_monodromy():
    # The same branch (H = 15, Ω 0.2-1.4, through both folds and the impacts): at every point
    # Hill's multipliers (the default 3H = 45 stability harmonics, the law derivative at 2^18
    # samples, its jumps located) against the exact monodromy of the orbit's linearization,
    # paired one to one: within 1e-3 (measured at most 3.9e-4, at Ω = 0.4558 near the lower
    # fold; 5.4e-4 with the jumps unlocated; the held-sample monodromy at the solution's
    # N ≤ 8192 is 9.4e-3 off there, the contact placed within half a sample).
    zeta, fm, fa = 0.05, 0.1, 0.05
    problem = clearance_oscillator(zeta, fm, fa)
    b = FourierBasis(15, 1024)
    y0 = in_contact_start(zeta, fm, fa, 0.2, b.size)
    branch = continuation(problem, b, y0, 0.2, 1.4, 0.01)
    kinds = set()
    for s in branch.solutions:
        ref = _clearance_exact(s.y[0], s.omega, zeta)
        mu = hill_selection(problem, basis(15, s.samples), s).multipliers
        cost = np.abs(mu[:, None] - ref[None, :])
        rows, cols = linear_sum_assignment(cost)
        assert cost[rows, cols].max() <= 1e-3
        # the contacts located between 4096 samples instead of 2^18 samples: the same
        # accuracy (measured at most 3.9e-4), the harmonics' truncation left
        located = hill_selection(problem, basis(15, s.samples), s, samples=4096, locate_jumps=True)
        cost = np.abs(located.multipliers[:, None] - ref[None, :])
        rows, cols = linear_sum_assignment(cost)
        assert cost[rows, cols].max() <= 1e-3
        kinds.add((bool(np.any(ref.imag != 0)), bool(np.max(np.abs(ref)) > 1)))
    # complex pairs and real ones, stable and unstable points
    assert kinds >= {(True, False), (False, False), (False, True)}


# ---------------------------------------------------------------- drivetrain


@pytest.fixture(scope="module")
def coast():
    from torsionkit.nonlinear.harmonic.drivetrain import DrivetrainHB
    from torsionkit.toolkit import read_model
    from torsionkit.toolkit.operating_points import BUNDLED_POINTS

    return DrivetrainHB(read_model("compact-fwd"), BUNDLED_POINTS["coast-3"], harmonics=32)


def test_drivetrain_monodromy_against_the_held_reference_and_hill(coast):
    # compact-fwd coast-3, H = 32, all orders, at 1400 rpm (the isolator's friction regularized
    # over the whole period) and 3000 rpm (its derivative a narrow peak at each reversal). The
    # reference: the exact product of the held samples' exponentials at 8192 samples (converged:
    # at 16384 the multipliers above 0.5 in modulus move by 8.5e-7). The monodromy at the
    # point's own samples (1024): the held samples' error and the collocation's, measured 7e-10
    # (1400 rpm) and 6.5e-5 (3000 rpm) on the multipliers above 0.5, 1.1e-3 on the others:
    # held to 2e-4 and 3e-3. Hill's method on 4 harmonics smears the peaks: at 3000 rpm its
    # multipliers above 0.5 are up to 2.8e-2 off the reference (7e-6 at 1400 rpm). The two
    # methods are held within 4e-2 of each other there, with the same stability decision.
    from torsionkit.nonlinear.harmonic.drivetrain import RPM, STRUCTURAL_FREQUENCY

    result = coast.solve_at(np.array([1400.0, 3000.0]) * RPM, stability=False)
    for sol in result.branch.solutions:
        b = basis(coast.harmonics, sol.samples)
        stable, mu = coast.floquet(sol, b)
        s = coast.structure(sol.p)
        damping = s.lin.damping + s.lin.structural / STRUCTURAL_FREQUENCY
        fine = basis(coast.harmonics, 8192)
        dfx, dfv = law_derivatives(fine, coast.residual_law(sol.p), sol.y, sol.omega)
        ref = _held_reference(s.lin.mass, damping, s.stiffness, s.g, dfx, dfv, sol.omega)
        big = np.abs(ref) > 0.5
        err = np.abs(_matched(mu, ref) - ref)
        assert err[big].max() < 2e-4
        assert err.max() < 3e-3
        hill_stable, mu_hill = coast.floquet(sol, b, "hill", 4)
        assert stable is True
        assert hill_stable is True
        ref_big = ref[big]
        np.testing.assert_allclose(_matched(mu_hill, ref_big), _matched(mu, ref_big), atol=4e-2)
        assert mu.size == mu_hill.size == 2 * s.lin.mass.shape[0]


def test_drivetrain_sweep_stability_by_either_method(coast):
    # A coast-3 sweep 1400-2200 rpm with the stability at every point by the monodromy (the
    # default) and by Hill (``stability_method="hill"``): the same points (the stability does
    # not steer the continuation), every point stable by both, the largest multipliers other
    # than the rigid-body mode's (1, and 0.9998: the rigid speed's road load) within Hill's
    # precision there (measured 7.1e-4 apart: held to 2e-3; the rigid-body pair to 1e-4).
    from torsionkit.nonlinear.harmonic.drivetrain import RPM

    mono = coast.sweep(1400 * RPM, 2200 * RPM, points=20)
    hill = coast.sweep(1400 * RPM, 2200 * RPM, points=20, stability_method="hill")
    np.testing.assert_array_equal(mono.speeds, hill.speeds)
    assert all(mono.stable)
    assert all(hill.stable)
    for a, b in zip(mono.branch.solutions, hill.branch.solutions, strict=True):
        top_a, top_b = np.sort(np.abs(a.multipliers))[::-1], np.sort(np.abs(b.multipliers))[::-1]
        np.testing.assert_allclose(top_a[:2], [1.0, 0.9998], atol=1e-4)
        np.testing.assert_allclose(top_a[2:6], top_b[2:6], atol=2e-3)
    with pytest.raises(ConfigurationError, match="stability method"):
        coast.sweep(1400 * RPM, 1500 * RPM, points=4, stability_method="floquet")


# ---------------------------------------------------------------- faults


def test_drivetrain_at_600_rpm_hill_and_the_monodromy(coast):
    # compact-fwd coast-3 at 600 rpm (the sweep's lowest speed: base frequency 10 Hz, the
    # stiff modes far beyond the harmonics), H = 32: Hill's method on the drivetrain's 4
    # harmonics against the monodromy, paired one to one: within 5e-3 (measured 2.2e-3), the
    # rigid-body multiplier 1 and the decision (stable) the same by both.
    from torsionkit.nonlinear.harmonic.drivetrain import RPM

    res = coast.solve_at([600 * RPM], stability=False)
    sol = res.branch.solutions[0]
    b = basis(32, sol.samples)
    stable, mono = coast.floquet(sol, b, "monodromy")
    hill_stable, mu = coast.floquet(sol, b, "hill", 4)
    assert stable is hill_stable is True
    cost = np.abs(mu[:, None] - mono[None, :])
    rows, cols = linear_sum_assignment(cost)
    assert cost[rows, cols].max() <= 5e-3
    assert np.abs(mono).max() == pytest.approx(1.0, abs=1e-6)


@pytest.mark.parametrize("harmonics", [16, 32])
def test_drivetrain_at_600_rpm_hill_falls_back_to_the_monodromy(coast, harmonics):
    # compact-fwd coast-3 at 600 rpm on 16 and 32 stability harmonics: the stiff modes'
    # overdamped eigenvalues beyond the harmonic window are as centred as the slow families
    # and take their places (the largest kept |μ| was 0, the rigid-body 1 lost). The check
    # finds a resolved family left out of the kept ones and the multipliers are the
    # monodromy's (the same orbit and linearization: equal to rounding), said by the result
    # and recorded per point of a sweep. On 4 harmonics the selection holds (no fallback).
    from torsionkit.nonlinear.harmonic.drivetrain import RPM

    res = coast.solve_at([600 * RPM], stability=False)
    sol = res.branch.solutions[0]
    b = basis(32, sol.samples)
    _, mono = coast.floquet(sol, b, "monodromy")
    out = coast.floquet(sol, b, "hill", harmonics)
    assert out.method == "monodromy"
    assert "lost multipliers" in out.fallback
    np.testing.assert_allclose(out[1], mono, rtol=0, atol=1e-12)
    assert np.abs(out[1]).max() == pytest.approx(1.0, abs=1e-6)
    assert coast.floquet(sol, b, "hill", 4).method == "hill"
    sol.set_stability(out)
    assert stability_summary([sol, sol]) == "hill (fallback: monodromy at 2 points)"


def test_liouville_determinant_against_the_closed_form():
    # x'' + (c + b(t))·x' + (1 + a(t))·x = 0, b(t) = b0 + b1·cos(ωt), a(t) = ε·cos(ωt): the
    # product of the two multipliers is exp(−(c + b0)·T) whatever a(t) (Liouville).
    # Liouville's determinant from the samples (their mean of b exact) against it to 1e-12
    # relative (rounding); the monodromy's product of multipliers to 1e-6 (its exponential
    # collocation of the departures: measured 4.5e-8 off).
    c, b0, b1, eps, w = 0.05, 0.03, 0.02, 0.3, 1.7
    period = 2 * math.pi / w
    closed = math.exp(-(c + b0) * period)
    t = np.arange(2048) * period / 2048
    dfx = (eps * np.cos(w * t))[None]
    dfv = (b0 + b1 * np.cos(w * t))[None]
    assert liouville_determinant([[1.0]], [[c]], dfv, w) == pytest.approx(closed, rel=1e-12)
    mu = floquet_multipliers([[1.0]], [[c]], [[1.0]], dfx, dfv, w)
    assert np.prod(mu).real == pytest.approx(closed, rel=1e-6)
    # a coupled law on x1 − x2 of two unit masses: κ = 2
    g = np.array([[1.0, -1.0]])
    two = liouville_determinant(np.eye(2), c * np.eye(2), dfv, w, coupling=g)
    assert two == pytest.approx(math.exp(-(2 * c + 2 * b0) * period), rel=1e-12)
    mu2 = floquet_multipliers(
        np.eye(2), c * np.eye(2), np.array([[2.0, -1.0], [-1.0, 2.0]]), dfx, dfv, w, coupling=g
    )
    assert np.prod(mu2).real == pytest.approx(two, rel=1e-6)


def test_hill_selection_errors_are_numerical_errors():
    # the fallback's trigger is a NumericalError: callers that ask for Hill's selection
    # itself (hill_selection, hill_floquet) still see the loss as a fault, never silently
    assert issubclass(HillSelectionError, NumericalError)


def test_monodromy_faults_are_reported():
    a = np.zeros((1, 64))
    with pytest.raises(NumericalError, match="mass matrix is singular"):
        floquet_multipliers([[0.0]], [[0.1]], [[1.0]], a, a, 1.0)
    bad = a.copy()
    bad[0, 3] = np.nan
    with pytest.raises(NumericalError, match="not finite"):
        floquet_multipliers([[1.0]], [[0.1]], [[1.0]], bad, a, 1.0)
    # Two free inertias on a spring without damping: the rigid-body mode is a Jordan block.
    two = np.zeros((2, 64))
    with pytest.raises(NumericalError, match="method='hill'"):
        floquet_multipliers(np.eye(2), np.zeros((2, 2)), [[1.0, -1.0], [-1.0, 1.0]], two, two, 1.0)
    problem = duffing(ZETA, GAMMA, FORCE)
    b = FourierBasis(3, 64)
    y0 = np.zeros((1, b.size))
    y0[0, 1] = FORCE
    sol = continuation(problem, b, y0, 0.3, 0.32, 0.01).solutions[0]
    with pytest.raises(ConfigurationError, match="stability method"):
        stability(problem, b, sol, "floquet")

    # a dynamic stiffness given as a bare function says nothing of the mass and damping
    def stiffness(p, k):
        return problem.stiffness(p, k)

    bare = HarmonicProblem(1, stiffness, problem.law, problem.forcing, problem.omega)
    with pytest.raises(ConfigurationError, match="constant mass and damping"):
        monodromy_stability(bare, b, sol)
