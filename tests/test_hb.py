"""Harmonic balance machinery against closed forms, time integration and Hill vs monodromy.

The monodromy method of the stability against references and Hill: tests/test_floquet.py.
"""

import functools
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from torsionkit.errors import NumericalError
from torsionkit.nonlinear.harmonic.basis import FourierBasis, extrema
from torsionkit.nonlinear.harmonic.examples import clearance_oscillator, duffing
from torsionkit.nonlinear.harmonic.solve import (
    continuation,
    locate,
    newton,
)
from torsionkit.nonlinear.harmonic.stability import (
    bifurcation_kind,
    hill_exponents,
    hill_stability,
    monodromy_multipliers,
    multipliers,
)


def test_fourier_basis_round_trip_and_derivative():
    basis = FourierBasis(5, 64)
    rng = np.random.default_rng(0)
    c = rng.normal(size=(3, basis.size))
    x = basis.to_time(c)
    tau = basis.tau
    direct = c[:, :1] + sum(
        c[:, 2 * k - 1 : 2 * k] * np.cos(k * tau) + c[:, 2 * k : 2 * k + 1] * np.sin(k * tau)
        for k in range(1, 6)
    )
    np.testing.assert_allclose(x, direct, atol=1e-12)
    np.testing.assert_allclose(basis.from_time(x), c, atol=1e-12)
    np.testing.assert_allclose(basis.sampling @ c.T, x.T, atol=1e-12)
    np.testing.assert_allclose(basis.projection @ basis.sampling, np.eye(basis.size), atol=1e-12)
    # d/dτ of the series, term by term.
    dx = basis.to_time(c @ basis.derivative.T)
    direct_d = sum(
        -k * c[:, 2 * k - 1 : 2 * k] * np.sin(k * tau)
        + k * c[:, 2 * k : 2 * k + 1] * np.cos(k * tau)
        for k in range(1, 6)
    )
    np.testing.assert_allclose(dx, direct_d, atol=1e-11)
    lo, hi = extrema(basis, c[0])
    # The AFT Jacobian operator is the sampled product's projection P·diag(g)·T, also when N is
    # small enough for the product to alias (N = 33 < 4H + 1 for H = 15).
    for h, n in ((5, 64), (15, 33), (15, 1024)):
        b = FourierBasis(h, n)
        g = rng.normal(size=(2, n))
        direct = np.einsum("kn,en,nj->ekj", b.projection, g, b.sampling)
        np.testing.assert_allclose(b.multiplication(g), direct, atol=1e-13)
    # A 2^20-sample grid misses the extremes by at most (Δτ)²·Σk²|c_k|/8 ≈ 2e-10.
    fine = FourierBasis(5, 1 << 20).to_time(c[0])
    assert lo == pytest.approx(fine.min(), abs=1e-9)
    assert hi == pytest.approx(fine.max(), abs=1e-9)


def test_vectorized_isolator_law_equals_the_table():
    from torsionkit.toolkit import read_model
    from torsionkit.toolkit.laws import IsolatorTable, evaluate

    table = IsolatorTable.from_component(read_model("compact-fwd").component("isolator"))
    delta = np.linspace(-0.3, 0.3, 4001)
    rate = np.linspace(-3.0, 3.0, 4001)
    delta[2000] = 0.0  # exactly at rest
    tau, k_t, d_rate = evaluate(table, delta, rate, 0.01)
    friction = table.friction_torque(delta)
    th = np.tanh(rate / 0.01)
    expected = table.elastic_torque(delta) + table.damping * rate + friction * th
    np.testing.assert_allclose(tau, expected, atol=1e-12)
    np.testing.assert_allclose(k_t, table.tangent_stiffness(delta))
    np.testing.assert_allclose(d_rate, table.damping + friction * (1 - th * th) / 0.01)


def test_packed_laws_are_the_element_laws():
    """All elements' residual laws in one compiled call equal each law's own, to rounding.

    compact-fwd's isolator, a contact and a drag about operating values (δ_op, δ̇_op, τ_op,
    k_t, c_t): r = τ(δ_op + x, δ̇_op + v) − τ_op − k_t·x − c_t·v and its slopes, held to 1e-12
    relative (the same arithmetic in another order); a row left inactive is not written.
    """
    from torsionkit.nonlinear.harmonic.laws import PackedLaws
    from torsionkit.toolkit import read_model
    from torsionkit.toolkit.laws import ContactLaw, DragLaw, IsolatorTable, evaluate

    table = IsolatorTable.from_component(read_model("compact-fwd").component("isolator"))
    contact = ContactLaw(5.0e4, 0.3, 2.0e-3)
    drag = DragLaw(0.4, 0.002)
    packed = PackedLaws.of([table, contact, drag], 0.01)
    rng = np.random.default_rng(5)
    x = rng.uniform(-0.05, 0.05, (3, 2000))
    v = rng.uniform(-4.0, 4.0, (3, 2000))
    x[1] *= 0.05  # the contact's lash scale
    op = np.array(
        [[-0.06, 0.3, -20.0, 300.0, 0.5], [1.2e-3, 0.0, 10.0, 5e4, 0.3], [0.0, 2.0, 0.4, 0.0, 0.0]]
    )
    f, dfx, dfv = packed.residual(x, v, op, np.array([True, True, True]))
    own = [
        evaluate(table, op[0, 0] + x[0], op[0, 1] + v[0], 0.01),
        evaluate(contact, op[1, 0] + x[1], op[1, 1] + v[1], 0.01),
        evaluate(drag, op[2, 0] + x[2], op[2, 1] + v[2], 0.01),
    ]
    for i, (tau, dx, dv) in enumerate(own):
        _, _, t0, kt, ct = op[i]
        np.testing.assert_allclose(f[i], tau - t0 - kt * x[i] - ct * v[i], rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(dfx[i], dx - kt, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(dfv[i], dv - ct, rtol=1e-12, atol=1e-9)
    marked = packed.residual(x, v, op, np.array([True, False, True]))[0]
    np.testing.assert_array_equal(marked[[0, 2]], f[[0, 2]])


# ---------------------------------------------------------------- Duffing oscillator

ZETA, GAMMA, FORCE = 0.05, 0.1, 0.3  # x'' + 2ζx' + x + γx³ = F·cos(Ωt)


def _duffing():
    return duffing(ZETA, GAMMA, FORCE)


def _own_hill(harmonics):
    """Hill's stability on the solution's own harmonics and samples, at every point of a branch.

    The stability decisions these branches are checked for; the defaults (3H harmonics, 2^18
    samples) against exact monodromies in tests/test_hill_selection.py and test_floquet.py.
    """
    return functools.partial(hill_stability, harmonics=harmonics, samples=0)


def _duffing_branch(harmonics):
    basis = FourierBasis(harmonics, 64)
    y0 = np.zeros((1, basis.size))
    y0[0, 1] = FORCE
    return continuation(_duffing(), basis, y0, 0.3, 2.0, 0.02, stability=_own_hill(harmonics))


def _first_harmonic(branch):
    return np.array([math.hypot(s.y[0, 1], s.y[0, 2]) for s in branch.solutions])


def test_duffing_single_harmonic_closed_form():
    # H = 1: the amplitude equation [(1 − Ω² + ¾γA²)² + (2ζΩ)²]·A² = F² holds on the whole branch
    # (the AFT of a cubic is exact with N ≥ 4), and the turning points are those of the
    # closed form, where dΩ/dA = 0 on its solution curve.
    branch = _duffing_branch(1)
    a, w = _first_harmonic(branch), branch.p
    residual = ((1 - w**2 + 0.75 * GAMMA * a**2) ** 2 + (2 * ZETA * w) ** 2) * a**2 - FORCE**2
    assert np.abs(residual).max() < 1e-9
    # Closed-form folds: on P(A, s) = ((β − s)² + 4ζ²s)·A² − F² = 0 (s = Ω², β = 1 + ¾γA²), Ω
    # turns where ∂P/∂A = 0; both equations solved to 1e-12 from the HB folds.
    from scipy.optimize import fsolve

    def equations(z):
        amp, sq = z
        beta = 1 + 0.75 * GAMMA * amp**2
        p = ((beta - sq) ** 2 + 4 * ZETA**2 * sq) * amp**2 - FORCE**2
        dp = 2 * amp * ((beta - sq) ** 2 + 4 * ZETA**2 * sq) + 3 * GAMMA * amp**3 * (beta - sq)
        return [p, dp]

    closed = []
    for fold in branch.folds:
        k = int(np.argmin(np.abs(w - fold)))
        _amp, sq = fsolve(equations, [a[k], fold**2], xtol=1e-13)
        closed.append(math.sqrt(sq))
    assert len(branch.folds) == 2
    # The folds are interpolated between continuation points where dΩ/ds changes sign; 1e-4 is
    # the interpolation's precision at the steps used.
    np.testing.assert_allclose(branch.folds, closed, rtol=1e-4)
    # Between the folds the middle branch is unstable (Hill), elsewhere stable.
    stable = np.array([s.stable for s in branch.solutions])
    assert not stable.all()
    assert stable[w < 1.0].all()
    assert stable[w > 1.5].all()


def _duffing_steady(omega, y0, periods=120):
    def rhs(t, y):
        return [y[1], FORCE * math.cos(omega * t) - 2 * ZETA * y[1] - y[0] - GAMMA * y[0] ** 3]

    period = 2 * math.pi / omega
    sol = solve_ivp(rhs, (0, periods * period), y0, method="DOP853", rtol=1e-10, atol=1e-12)
    end = sol.y[:, -1]
    last = solve_ivp(
        rhs, (0, period), end, method="DOP853", rtol=1e-10, atol=1e-12, dense_output=True
    )
    x = last.sol(np.linspace(0, period, 2001))[0]
    return 0.5 * (x.max() - x.min()), end


def test_duffing_multiharmonic_against_time_integration():
    # H = 7 against scipy DOP853 run to the steady state: amplitudes within 1 % on stable
    # branches; the jump frequencies of slow sweeps up and down within 1 % of the HB folds; the
    # unstable middle branch is not a steady state of the time domain.
    branch = _duffing_branch(7)
    w = branch.p
    basis = FourierBasis(7, 64)
    fold_lo, fold_hi = min(branch.folds), max(branch.folds)

    def hb_peak(s):
        x = basis.to_time(s.y[0])
        return 0.5 * (x.max() - x.min())

    for s in branch.solutions[::10]:
        if not s.stable:
            continue
        x0 = basis.to_time(s.y[0])[0]
        v0 = s.omega * basis.to_time(s.y[0] @ basis.derivative.T)[0]
        amp, _ = _duffing_steady(s.omega, [x0, v0], periods=40)
        assert amp == pytest.approx(hb_peak(s), rel=0.01)
    # Sweep up on the resonant branch: it jumps down just past the upper fold.
    state = [2.0, 0.0]
    jump_up = None
    for omega in np.arange(fold_hi - 0.03, fold_hi + 0.03, 0.003):
        amp, state = _duffing_steady(omega, state, periods=80)
        if amp < 1.0:
            jump_up = omega
            break
    assert jump_up == pytest.approx(fold_hi, rel=0.01)
    # Sweep down on the low branch: it jumps up just past the lower fold.
    state = [0.3, 0.0]
    jump_down = None
    for omega in np.arange(fold_lo + 0.03, fold_lo - 0.03, -0.003):
        amp, state = _duffing_steady(omega, state, periods=80)
        if amp > 1.2:
            jump_down = omega
            break
    assert jump_down == pytest.approx(fold_lo, rel=0.01)
    # A middle-branch (unstable) solution, started exactly, is left for another one.
    middle = [
        s
        for s, ok in zip(branch.solutions, [s.stable for s in branch.solutions], strict=True)
        if not ok
    ]
    s = middle[len(middle) // 2]
    x0 = basis.to_time(s.y[0])[0]
    v0 = s.omega * basis.to_time(s.y[0] @ basis.derivative.T)[0]
    amp, _ = _duffing_steady(s.omega, [x0, v0], periods=200)
    assert abs(amp - hb_peak(s)) > 0.1 * hb_peak(s)
    assert w.size > 40


def test_hill_multipliers_equal_monodromy():
    # At a stable and an unstable point the Floquet multipliers of Hill's method (H = 7) equal
    # the eigenvalues of the monodromy matrix from time integration over one period, to the
    # monodromy's finite-difference precision (1e-4).
    branch = _duffing_branch(7)
    basis = FourierBasis(7, 64)
    problem = _duffing()
    picks = [next(s for s in branch.solutions if s.stable and s.omega > 1.1)]
    picks.append(next(s for s in branch.solutions if not s.stable))
    for s in picks:
        mu_hill = multipliers(hill_exponents(problem, basis, s), s.omega)
        x0 = basis.to_time(s.y[0])[0]
        v0 = s.omega * basis.to_time(s.y[0] @ basis.derivative.T)[0]

        def rhs(t, y, omega=s.omega):
            return [y[1], FORCE * math.cos(omega * t) - 2 * ZETA * y[1] - y[0] - GAMMA * y[0] ** 3]

        mu_td = monodromy_multipliers(rhs, np.array([x0, v0]), 2 * math.pi / s.omega)
        np.testing.assert_allclose(np.sort_complex(mu_hill), np.sort_complex(mu_td), atol=1e-4)
    unstable = picks[1]
    assert bifurcation_kind(unstable.multipliers) == "fold"


# ---------------------------------------------------------------- clearance oscillator
# Comparin & Singh (1989): x'' + 2ζx' + f(x) = F_m + F_a·cos(Ωτ), f the dead-zone spring of unit
# half-gap. The linear part x carries the unit stiffness; the law is f(x) − x.


def _clearance(zeta, fm, fa):
    return clearance_oscillator(zeta, fm, fa)


def _clearance_branch(zeta, fm, fa, harmonics=15, w0=0.2, w1=1.4, stability="hill"):
    stability = _own_hill(harmonics) if stability == "hill" else stability
    basis = FourierBasis(harmonics, 1024)
    y0 = np.zeros((1, basis.size))
    y0[0, 0] = 1 + fm
    y0[0, 1] = fa / math.hypot(1 - w0**2, 2 * zeta * w0)
    problem = _clearance(zeta, fm, fa)
    return problem, continuation(problem, basis, y0, w0, w1, 0.01, stability=stability)


def _margin(s):
    return extrema(FourierBasis(15, s.samples), s.y[0])[0] - 1.0


def test_clearance_oscillator_closed_forms():
    zeta, fm, fa = 0.05, 0.1, 0.05
    problem, branch = _clearance_branch(zeta, fm, fa)
    w = branch.p
    margin = np.array([_margin(s) for s in branch.solutions])
    # In contact the response is linear: x = 1 + F_m + F_a/|1 − Ω² + 2iζΩ|·cos(...).
    first = np.array([math.hypot(s.y[0, 1], s.y[0, 2]) for s in branch.solutions])
    linear = fa / np.hypot(1 - w**2, 2 * zeta * w)
    mean = np.array([s.y[0, 0] for s in branch.solutions])
    inside = margin > 1e-9
    np.testing.assert_allclose(first[inside], linear[inside], rtol=1e-8)
    np.testing.assert_allclose(mean[inside], 1 + fm, rtol=1e-8)
    # Contact loss where the linear amplitude equals F_m: (1 − Ω²)² + 4ζ²Ω² = (F_a/F_m)².
    b = 4 * zeta**2 - 2
    r = (fa / fm) ** 2
    closed = [math.sqrt((-b - s * math.sqrt(b * b - 4 * (1 - r))) / 2) for s in (1, -1)]
    crossings = np.nonzero(np.sign(margin[:-1]) != np.sign(margin[1:]))[0]
    located = [
        locate(
            problem,
            FourierBasis(15, branch.solutions[j].samples),
            branch.solutions[j],
            branch.solutions[j + 1],
            _margin,
        ).p
        for j in crossings
    ]
    # The first crossing (loss, sweeping up) and the last (regain, on the way back down to the
    # linear branch beyond the resonance) are the two closed-form roots; the Newton solves at
    # located points converge to 1e-9, the roots to 1e-8.
    assert located[0] == pytest.approx(closed[0], abs=1e-8)
    assert located[-1] == pytest.approx(closed[1], abs=1e-8)
    # Softening: past the contact loss the branch bends back (two folds, an unstable middle).
    assert len(branch.folds) == 2
    assert min(branch.folds) < closed[0] < max(branch.folds)
    assert not all(s.stable for s in branch.solutions)


def test_clearance_oscillator_no_impact_below_threshold():
    # No contact loss anywhere when F_a < 2ζ√(1 − ζ²)·F_m (the linear resonance peak stays
    # below F_m): just below the threshold the whole sweep stays in contact; just above it
    # loses contact near resonance.
    zeta, fm = 0.05, 0.1
    threshold = 2 * zeta * math.sqrt(1 - zeta**2) * fm
    _, below = _clearance_branch(zeta, fm, 0.98 * threshold, stability=None)
    assert min(_margin(s) for s in below.solutions) > 0
    assert below.folds == []
    _, above = _clearance_branch(zeta, fm, 1.1 * threshold, stability=None)
    assert min(_margin(s) for s in above.solutions) < 0


def test_clearance_oscillator_double_sided_impacts():
    # A larger excitation drives the response across the whole gap onto the far side (x < −1)
    # near resonance: the no-impact, single-sided and double-sided regimes along one sweep.
    _, branch = _clearance_branch(0.05, 0.1, 0.08, stability=None)
    lows = np.array([extrema(FourierBasis(15, s.samples), s.y[0])[0] for s in branch.solutions])
    assert lows.max() > 1.0  # in contact at the ends of the sweep
    assert lows.min() < -1.0  # double-sided impacts near resonance


def _clearance_steady(zeta, fm, fa, omega, y0, periods):
    def f(x):
        return x - 1 if x > 1 else (x + 1 if x < -1 else 0.0)

    def rhs(t, y):
        return [y[1], fm + fa * math.cos(omega * t) - 2 * zeta * y[1] - f(y[0])]

    def entry(t, y):
        return y[0] - 1.0

    entry.direction = 1
    period = 2 * math.pi / omega
    sol = solve_ivp(rhs, (0, periods * period), y0, method="DOP853", rtol=1e-10, atol=1e-12)
    last = solve_ivp(
        rhs,
        (0, period),
        sol.y[:, -1],
        method="DOP853",
        rtol=1e-11,
        atol=1e-13,
        dense_output=True,
        events=entry,
    )
    x = last.sol(np.linspace(0, period, 4001))[0]
    speeds = last.y_events[0][:, 1] if last.y_events[0].size else np.zeros(0)
    return 0.5 * (x.max() - x.min()), sol.y[:, -1], speeds


def test_clearance_oscillator_against_time_integration():
    # On the stable impacting branch: HB peak amplitude and impact (contact-entry) velocity
    # within 1 % of scipy DOP853 run to the steady state; the up-sweep jump (lower fold) and
    # down-sweep jump within 1 % of the HB folds.
    zeta, fm, fa = 0.05, 0.1, 0.05
    _, branch = _clearance_branch(zeta, fm, fa)
    fold_lo, fold_hi = min(branch.folds), max(branch.folds)
    upper = [
        s
        for s in branch.solutions
        if s.stable and _margin(s) < -0.05 and fold_lo + 0.02 < s.omega < 1.0
    ]
    assert len(upper) >= 3
    for s in upper[:: max(1, len(upper) // 3)]:
        basis = FourierBasis(15, s.samples)
        x = basis.to_time(s.y[0])
        v = s.omega * basis.to_time(s.y[0] @ basis.derivative.T)
        # HB impact velocity: x crossing 1 upwards, interpolated on the samples.
        k = int(np.nonzero((x[:-1] < 1) & (x[1:] >= 1))[0][0])
        frac = (1 - x[k]) / (x[k + 1] - x[k])
        v_hb = v[k] + frac * (v[k + 1] - v[k])
        amp, _, speeds = _clearance_steady(zeta, fm, fa, s.omega, [x[0], v[0]], 30)
        assert amp == pytest.approx(0.5 * (x.max() - x.min()), rel=0.01)
        assert speeds.size == 1
        assert speeds[0] == pytest.approx(v_hb, rel=0.01)
    # Sweep up along the contact (linear) branch: it jumps onto the impacting branch at the
    # upper fold; sweeping down on the impacting branch falls back at the lower fold.
    omega0 = fold_hi - 0.02
    lin = fa / (1 - omega0**2 + 2j * zeta * omega0)  # the in-contact (linear) solution
    state = [1 + fm + lin.real, -omega0 * lin.imag]
    jump = None
    for omega in np.arange(omega0, fold_hi + 0.03, 0.002):
        amp, state, _ = _clearance_steady(zeta, fm, fa, omega, state, 60)
        if amp > 0.2:
            jump = omega
            break
    assert jump == pytest.approx(fold_hi, rel=0.01)
    s = upper[0]
    basis = FourierBasis(15, s.samples)
    state = [basis.to_time(s.y[0])[0], s.omega * basis.to_time(s.y[0] @ basis.derivative.T)[0]]
    jump = None
    for omega in np.arange(s.omega, fold_lo - 0.03, -0.002):
        amp, state, _ = _clearance_steady(zeta, fm, fa, omega, state, 60)
        if amp < 0.15:
            jump = omega
            break
    assert jump == pytest.approx(fold_lo, rel=0.01)


def test_non_convergence_is_reported_with_where_and_why():
    problem = _clearance(0.05, 0.1, 0.05)
    basis = FourierBasis(15, 1024)
    y0 = np.zeros((1, basis.size))  # far from any solution: in the gap, no contact
    y0[0, 0] = 5.0
    with pytest.raises(NumericalError, match=r"p = 0\.8.*did not converge in 2 iterations"):
        newton(problem, basis, y0, 0.8, max_iter=2)


def test_clearance_oscillator_period_two_orbit():
    # ζ = 0.02, F_m = 0.1, F_a = 0.2, Ω = 1.9: the time domain settles on an orbit of period 2T
    # (found by a scan of Ω). HB with base frequency Ω/2 (forcing on its 2nd harmonic) finds
    # it from the time-domain orbit's coefficients: its odd harmonics are not zero, its peak
    # amplitude is the time domain's within 1 %, and Hill's method finds it stable. The period-1
    # solution at the same Ω is unstable through a period doubling (a multiplier below −1).
    zeta, fm, fa, omega = 0.02, 0.1, 0.2, 1.9

    def f(x):
        return x - 1 if x > 1 else (x + 1 if x < -1 else 0.0)

    def rhs(t, y):
        return [y[1], fm + fa * math.cos(omega * t) - 2 * zeta * y[1] - f(y[0])]

    period = 2 * math.pi / omega
    settle = solve_ivp(rhs, (0, 400 * period), [1 + fm, 0.0], method="DOP853", rtol=1e-10)
    orbit = solve_ivp(
        rhs,
        (0, 2 * period),
        settle.y[:, -1],
        method="DOP853",
        rtol=1e-11,
        atol=1e-13,
        dense_output=True,
    )
    half = FourierBasis(30, 2048)
    x_td = orbit.sol(2 * period * np.arange(half.samples) / half.samples)[0]
    # (the orbit starts at t = 400T, a whole number of forcing periods: phases line up)
    problem = clearance_oscillator(zeta, fm, fa, omega=lambda p: (p / 2, 0.5), forcing_harmonic=2)
    from torsionkit.nonlinear.harmonic.solve import solve

    sol, used = solve(problem, half, half.from_time(x_td[None]), omega)
    x_hb = used.to_time(sol.y[0])
    odd = used.amplitudes(sol.y[0])[0::2]  # harmonics 1, 3, 5 … of Ω/2
    assert odd.max() > 0.01
    assert 0.5 * np.ptp(x_hb) == pytest.approx(0.5 * np.ptp(x_td), rel=0.01)
    stable, mu = hill_stability(problem, used, sol)
    assert stable
    # Hill's multipliers of the period-2 orbit equal the monodromy matrix's over 2T.
    x0, v0 = x_hb[0], sol.omega * used.to_time(sol.y[0] @ used.derivative.T)[0]
    mu_td = monodromy_multipliers(rhs, np.array([x0, v0]), 2 * period, rtol=1e-10)
    np.testing.assert_allclose(np.sort(np.abs(mu)), np.sort(np.abs(mu_td)), atol=1e-3)
    # The in-contact period-1 solution coexists and is stable too (Hill = monodromy): started
    # on it, the time domain stays on it.
    one = _clearance(zeta, fm, fa)
    y1 = np.zeros((1, 31))
    y1[0, 0], y1[0, 1] = 1 + fm, fa / (1 - omega**2)
    p1, b1 = solve(one, FourierBasis(15, 2048), y1, omega)
    stable1, mu1 = hill_stability(one, b1, p1)
    assert stable1
    x1 = b1.to_time(p1.y[0])
    v1 = omega * b1.to_time(p1.y[0] @ b1.derivative.T)
    mu1_td = monodromy_multipliers(rhs, np.array([x1[0], v1[0]]), period, rtol=1e-10)
    np.testing.assert_allclose(np.sort(np.abs(mu1)), np.sort(np.abs(mu1_td)), atol=1e-3)
    later = solve_ivp(rhs, (0, 100 * period), [x1[0], v1[0]], method="DOP853", rtol=1e-10)
    assert later.y[0, -1] == pytest.approx(x1[0], abs=1e-6)


# ---------------------------------------------------------------- drivetrain


@pytest.mark.parametrize(("op", "rpm"), [("drive-3", 2190.0), ("coast-3", 1500.0)])
def test_drivetrain_hb_against_the_simulator(op, rpm):
    # compact-fwd at the drive-3 isolator-mode crossing with order 2 (2190 rpm, the Campbell
    # diagram's flag) and at coast-3: HB (H = 16, order-2 excitation of the engine model at that
    # speed and load, structural damping as the simulator's) against the compiled simulator
    # under the same prescribed torque (mean + order 2) after 1 s of transient. Engine and hub
    # speed fluctuation within 3 % (measured 0.9-1.2 %: the simulator's free gears rattle, HB
    # holds them on their drag flank); both points stable (by the monodromy, the default), as
    # the time domain settles on them.
    from torsionkit.nonlinear.harmonic.drivetrain import RPM
    from torsionkit.nonlinear.verification import verify_point
    from torsionkit.toolkit import read_model

    check = verify_point(
        read_model("compact-fwd"),
        op,
        rpm * RPM,
        2.0,
        dofs=("engine", "hub"),
        duration=1.5,
        fit_start=1.0,
    )
    assert check.stable
    np.testing.assert_allclose(check.hb_amplitude, check.td_amplitude, rtol=0.03)


@pytest.mark.parametrize(("torque", "rpm"), [(60.0, 2190.0), (-25.0, 1973.0)])
def test_multi_order_hb_against_the_simulator_with_its_own_engine(torque, rpm):
    # The Campbell flags of compact-fwd in 3rd gear: drive-3 (60 N·m) at 2190 rpm and coast-3
    # (engine braking with the fuel cut) at 1973 rpm, both the isolator mode with order 2. The
    # simulator runs its own crank-angle resolved engine (fired at the request for 60 N·m, or
    # motored) on a dyno that holds the speed; the HB (H = 32) is excited by all orders of the
    # engine model's harmonics at the run's mean speed and torque. Dominant orders (at least a
    # quarter of the largest) within 3 % (measured: order 2 within 0.5 %, drive's order 4
    # within 0.9 %). Coast's order 4 is a twelfth of its order 2; the run's per-cycle values of
    # it range over 12 % (free-gear rattle, the variable inertia's coupling of order 2), so it
    # is held to 10 % (measured 3-6 %). With the fired closed-throttle engine's harmonics
    # instead of the motored ones, coast's order 2 would be 9 % low and its order 4 half.
    from torsionkit.nonlinear.harmonic.drivetrain import RPM
    from torsionkit.nonlinear.verification import verify_with_engine
    from torsionkit.toolkit import read_model

    check = verify_with_engine(read_model("compact-fwd"), 3, rpm * RPM, torque)
    assert check.fuel_cut == (torque < 0)
    assert check.stable
    assert check.speed == pytest.approx(rpm * RPM, rel=2e-3)  # the dyno holds the speed
    largest = check.td_amplitude.max(axis=1, keepdims=True)
    dominant = check.td_amplitude >= 0.25 * largest
    assert dominant[:, 0].all()  # order 2 everywhere
    assert np.abs(check.difference[dominant]).max() < 0.03
    assert np.abs(check.difference[~dominant]).max(initial=0.0) < 0.10
    assert (check.td_spread[:, 0] < 0.03).all()  # a steady state: order 2 steady per cycle


def test_drivetrain_hb_small_excitation_is_the_linear_order_response():
    # Without isolator hysteresis and at 1e-3 of the engine's excitation nothing leaves its
    # operating state: the harmonic balance is the linear order response of the linearized
    # drivetrain, order by order (to the Newton tolerance, 1e-8 relative).
    import dataclasses

    from torsionkit.linear.linearization import LinearBuilder
    from torsionkit.linear.orders import engine_harmonics, order_response
    from torsionkit.nonlinear.engine.excitation import TorqueHarmonics
    from torsionkit.nonlinear.harmonic.drivetrain import RPM, DrivetrainHB
    from torsionkit.toolkit import read_model
    from torsionkit.toolkit.operating_points import BUNDLED_POINTS

    model = read_model("compact-fwd")
    iso = model.component("isolator")
    smooth = dataclasses.replace(
        iso, stages=tuple(dataclasses.replace(s, hysteresis=0.0) for s in iso.stages)
    )
    model = dataclasses.replace(
        model, components=tuple(smooth if c.name == "isolator" else c for c in model.components)
    )
    point = BUNDLED_POINTS["drive-3"]
    full = engine_harmonics(model, engine_torque=point.engine_torque)

    def small(speed):
        h = full(speed)
        return TorqueHarmonics(h.orders, 1e-3 * h.coefficients, h.mean, h.phases)

    hb = DrivetrainHB(model, point, harmonics=12, excitation=small)
    # (speeds on the 50 rpm grid where HB takes the engine's excitation: between the nodes it
    # interpolates linearly, about 1e-4 off the engine model)
    speeds = np.array([1500.0, 2200.0, 3000.0]) * RPM
    result = hb.solve_at(speeds, stability=False)
    for k, speed in enumerate(speeds):
        state = hb.solver.solve(dataclasses.replace(point, engine_speed=speed))
        lin = LinearBuilder(hb.dt).build(state)
        linear = order_response(lin, small, np.array([speed]), ["hub", "isolator"], hb.orders)
        for order in hb.orders:
            np.testing.assert_allclose(
                result.dof_speed("hub", order)[k], linear.amplitude("hub", order)[0], rtol=1e-6
            )
            np.testing.assert_allclose(
                result.element_torque("isolator", order)[k],
                linear.amplitude("isolator", order)[0],
                rtol=1e-6,
            )


def test_hb_result_plots(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    from torsionkit.nonlinear.harmonic.drivetrain import RPM, DrivetrainHB
    from torsionkit.toolkit import read_model
    from torsionkit.toolkit.operating_points import BUNDLED_POINTS

    hb = DrivetrainHB(read_model("compact-fwd"), BUNDLED_POINTS["coast-3"], harmonics=8)
    result = hb.sweep(1400 * RPM, 1600 * RPM, points=10, stability=False)
    ax = result.plot("response", name="isolator", orders=[2.0, 4.0])
    np.testing.assert_allclose(
        ax.get_lines()[0].get_ydata(), result.element_torque("isolator", 2.0)
    )
    ax = result.plot("contact")
    assert {line.get_label() for line in ax.get_lines()} == {"gear3.mesh", "final_drive"}
    ax.figure.savefig(tmp_path / "contact.png")
    assert (tmp_path / "contact.png").stat().st_size > 1000


def test_cli_hb_json(tmp_path):
    import json
    import subprocess
    import sys

    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "torsionkit",
            "hb",
            "compact-fwd",
            "--op",
            "coast-3",
            "--rpm",
            "1400:1600",
            "--harmonics",
            "8",
            "--points",
            "10",
            "--json",
            "-o",
            str(tmp_path / "hb.csv"),
        ],
        capture_output=True,
        text=True,
        check=False,
        timeout=600,
    )
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    points = data["points"]
    assert len(points) >= 5
    assert points[0]["rpm"] == pytest.approx(1400.0)
    assert points[-1]["rpm"] >= 1600.0
    assert all(isinstance(p["stable"], bool) for p in points)
    assert data["stability_method"] == "monodromy"
    assert set(points[0]["amplitudes"]) >= {"isolator", "gear3.mesh", "final_drive"}
    assert points[0]["amplitudes"]["isolator"]["2"] > 0
    assert (tmp_path / "hb.csv").read_text().startswith("rpm,stable,")
    bad = subprocess.run(
        [sys.executable, "-m", "torsionkit", "hb", "compact-fwd", "--op", "coast-3", "--rpm", "x"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert bad.returncode == 2
    assert "--rpm" in bad.stderr
    assert "Traceback" not in bad.stderr


CLI_HB = ["-m", "torsionkit", "hb", "compact-fwd", "--op", "coast-3", "--rpm", "1400:1600"]
CLI_HB += ["--harmonics", "8", "--points", "10", "--json"]


def test_cli_hb_stability_method():
    # --stability-method hill: the same points and stability decisions as the monodromy's
    # (docs/harmonic-balance.md: both stable on this sweep), the method named in the JSON.
    import json
    import subprocess
    import sys

    runs = {}
    for method in ("monodromy", "hill"):
        out = subprocess.run(
            [sys.executable, *CLI_HB, "--stability-method", method],
            capture_output=True,
            text=True,
            check=False,
            timeout=600,
        )
        assert out.returncode == 0, out.stderr
        runs[method] = json.loads(out.stdout)
        assert runs[method]["stability_method"] == method
    mono, hill = ([p["stable"] for p in runs[m]["points"]] for m in ("monodromy", "hill"))
    assert hill == mono
    assert all(isinstance(s, bool) for s in hill)


def test_cli_hb_verify_at(tmp_path):
    import json
    import subprocess
    import sys

    def run(*extra):
        return subprocess.run(
            [sys.executable, "-m", "torsionkit", "hb", "compact-fwd", *extra],
            capture_output=True,
            text=True,
            check=False,
            timeout=600,
        )

    out = run("--op", "drive-3", "--rpm", "2100:2300", "--points", "5", "--verify-at", "2190")
    assert out.returncode == 0, out.stderr
    assert "verified against the simulator with its own engine at 2190 rpm" in out.stdout
    out = run(
        "--op", "drive-3", "--rpm", "2100:2300", "--points", "5", "--verify-at", "2190", "--json"
    )
    data = json.loads(out.stdout)
    (check,) = data["verification"]
    assert check["fuel_cut"] is False
    order2 = [r for r in check["rows"] if r["order"] == 2.0]
    assert order2
    assert all(abs(r["difference"]) < 0.03 for r in order2)  # as the API test above
    # coast-3's −25 N·m is engine braking, which the fuel cut gives only above 1200 rpm
    bad = run("--op", "coast-3", "--rpm", "900:1100", "--points", "5", "--verify-at", "1000")
    assert bad.returncode == 2
    assert "fuel cut" in bad.stderr
    assert "Traceback" not in bad.stderr


def test_drivetrain_unstable_branch_is_left_by_the_time_domain():
    # A drivetrain branch that the stability marks unstable, checked in the time domain.
    # compact-fwd at coast-3 without isolator hysteresis, under 8 times the engine's order-2
    # torque: the isolator swings ±2.9 deg about its −5 deg coast deflection, across the coast
    # knee (−3.5 deg) to near the stop (−8 deg), and Hill's method finds a Neimark-Sacker
    # bifurcation pair (1831 and 2051 rpm; between them |μ| up to 1.035 at ±74 deg); at 1940 rpm
    # the monodromy (the default) finds the pair at |μ| = 1.03502 (Hill 1.03517). The
    # free-gear drag is raised to 5 N·m so that the free gears stay on their flanks in the
    # simulator, as the HB holds them. Started on the HB orbit with its speeds 1 % off, the
    # simulator:
    # - at 1940 rpm (unstable) leaves the orbit: the distance grows more than twentyfold, at
    #   the rate ln|μ|/T within 15 % (measured 1.14 against 1.11 1/s by the monodromy, 1.12 by
    #   Hill; 1.05 with a 0.1 % start; Hill's rate moves by 0.4 % from 2 to 8 stability
    #   harmonics and H = 16 to 24);
    # - at 1700 and 2400 rpm (stable) stays on it, the distance at the start's level. (From
    #   rest, at 2400 rpm, it settles on another attractor: the stable orbit is not the only
    #   one there.)
    from torsionkit.linear.orders import engine_harmonics
    from torsionkit.nonlinear.engine.excitation import TorqueHarmonics
    from torsionkit.nonlinear.harmonic.drivetrain import RPM, DrivetrainHB
    from torsionkit.nonlinear.harmonic.stability import bifurcation_kind
    from torsionkit.nonlinear.verification import orbit_departure
    from torsionkit.studies.overrides import apply_overrides
    from torsionkit.toolkit.operating_points import BUNDLED_POINTS

    overrides = {f"isolator.stage[{i}].hysteresis": 0.0 for i in (1, 2, 3)}
    overrides["gearbox.free_gear_drag_coulomb"] = "5 N*m"
    model = apply_overrides("compact-fwd", overrides)
    point = BUNDLED_POINTS["coast-3"]
    engine = engine_harmonics(model, engine_torque=point.engine_torque)

    class Strong:
        def __call__(self, speed):
            h = engine(speed)
            return TorqueHarmonics(h.orders, 8.0 * h.coefficients, h.mean, h.phases)

    hb = DrivetrainHB(
        model, point, harmonics=16, orders=(2.0,), excitation=Strong(), structural="viscous"
    )
    unstable = orbit_departure(hb.solve_at([1940 * RPM]))
    assert unstable.stable is False
    assert bifurcation_kind(np.array([unstable.multiplier])) == "Neimark-Sacker"
    assert unstable.departed
    assert unstable.growth_td == pytest.approx(unstable.growth_hill, rel=0.15)
    for rpm in (1700.0, 2400.0):
        stable = orbit_departure(hb.solve_at([rpm * RPM]))
        assert stable.stable is True
        assert not stable.departed
        assert stable.distance[-10:].mean() < stable.distance[:10].max()


def test_worn_damper_jump_and_its_unstable_middle_branch_in_the_time_domain():
    # The modified isolator with a worn damper (no friction hysteresis, no viscous damping) at
    # coast-3 under the engine's own order-2 torque: its coast deflection (−4.1 deg) lies 0.6 deg
    # past the coast knee (−3.5 deg), and near the isolator mode the swing crosses it. The HB
    # (H = 16) bends over: two turning points, near 2030 and 2071 rpm, and between them three
    # coexisting solutions. At 2050 rpm each is started in the simulator (on its orbit, speeds
    # 1 % off, under the same torque):
    # - the lower and the upper branch, stable (by the monodromy, the default), hold: the
    #   distance from the orbit (the start's transient rising to the simulator's free-gear
    #   rattle, about 0.02 deg, which the HB leaves out) does not grow: over the run's second
    #   half its fitted growth rate is below a tenth of the rate at which the middle branch
    #   departs;
    # - the middle branch, unstable (a real multiplier, 1.288 by the monodromy, 1.280 by Hill),
    #   is left at the rate ln|μ|/T within 15 % (measured 8.65 against 8.65 1/s by the
    #   monodromy, 8.44 by Hill), and the motion settles on the upper branch's isolator swing
    #   within 3 % (measured 1.29 vs 1.31 deg).
    from torsionkit.nonlinear.harmonic.drivetrain import RPM, DrivetrainHB
    from torsionkit.nonlinear.verification import orbit_departure
    from torsionkit.studies.overrides import apply_overrides
    from torsionkit.toolkit.operating_points import BUNDLED_POINTS

    overrides = {f"isolator.stage[{i}].hysteresis": 0.0 for i in (1, 2, 3)}
    overrides["isolator.damping"] = 0.0
    model = apply_overrides("compact-fwd-modified", overrides)
    hb = DrivetrainHB(
        model, BUNDLED_POINTS["coast-3"], harmonics=16, orders=(2.0,), structural="viscous"
    )
    result = hb.sweep(1950 * RPM, 2150 * RPM, points=60)
    jumps = sorted(j / RPM for j in result.jump_speeds)
    assert len(jumps) == 2
    assert jumps[0] == pytest.approx(2030, abs=10)
    assert jumps[1] == pytest.approx(2071, abs=10)
    rpm = result.speeds / RPM
    near = [k for k in range(len(rpm) - 1) if (rpm[k] - 2050) * (rpm[k + 1] - 2050) <= 0]
    assert len(near) == 3  # lower, middle, upper
    points = [k if abs(rpm[k] - 2050) < abs(rpm[k + 1] - 2050) else k + 1 for k in near]
    swing = result.element_angle("isolator", 2.0)
    lower, middle, upper = (orbit_departure(result, k, duration=4.0) for k in points)
    assert lower.stable
    assert upper.stable
    assert middle.stable is False
    for branch in (lower, upper):
        assert not branch.departed
        late = branch.time >= branch.time[len(branch.time) // 2]
        rate = np.polyfit(branch.time[late], np.log(branch.distance[late]), 1)[0]
        assert rate < 0.1 * middle.growth_hill
    assert middle.departed
    assert middle.multiplier.real > 1  # a fold: the multiplier real and above 1
    assert abs(middle.multiplier.imag) < 1e-9
    assert middle.growth_td == pytest.approx(middle.growth_hill, rel=0.15)
    assert middle.settled == pytest.approx(swing[points[2]], rel=0.03)


def test_free_gear_contact_margin_tells_rattle_from_a_closed_flank_in_the_time_domain():
    # The HB holds each free gear on the flank its drag closes. Its contact margin (the least
    # τ/τ_op over the period) says whether that holds: below 0 the flank would have to pull and
    # the gear rattles. With the reference vehicle's 0.010 N·m drag it is far below 0 at every speed
    # (compact-fwd's free gears rattle wherever the engine fires). With 0.3 N·m, at drive-3
    # under order 2, gear 2's margin is −0.22 at 1100 rpm and +0.63 at 2400 rpm. The simulator
    # under the same torque: at 1100 rpm gear 2 rattles (40 mW, impacts at 0.58 rad/s); at
    # 2400 rpm only a micro-bouncing on the closed flank is left, at the mesh's kilohertz contact
    # mode beyond the HB's harmonics (0.06 mW, 0.03 rad/s; gear 1 at margin +0.11 and +0.73
    # likewise). Held: rattle index above 1 mW where the margin is below −0.1, below 0.1 mW
    # where it is above +0.1 (measured 40 and 0.03-0.07 mW).
    import dataclasses

    from torsionkit.nonlinear.harmonic.drivetrain import RPM, DrivetrainHB
    from torsionkit.nonlinear.timedomain.lowering import lower, static_coordinates
    from torsionkit.nonlinear.timedomain.rattle import rattle_metrics
    from torsionkit.nonlinear.verification import _run_single_order
    from torsionkit.studies.overrides import apply_overrides
    from torsionkit.toolkit import read_model
    from torsionkit.toolkit.operating_points import BUNDLED_POINTS

    point = BUNDLED_POINTS["drive-3"]
    sheet = DrivetrainHB(read_model("compact-fwd"), point, harmonics=16, orders=(2.0,))
    at_sheet = sheet.solve_at(np.array([1100.0, 2400.0]) * RPM, stability=False)
    assert at_sheet.free_gear_meshes == ["gear1.mesh", "gear2.mesh", "gear4.mesh", "gear5.mesh"]
    for name in at_sheet.free_gear_meshes:
        assert (at_sheet.free_gear_margin(name) < -0.5).all()

    model = apply_overrides("compact-fwd", {"gearbox.free_gear_drag_coulomb": "0.3 N*m"})
    hb = DrivetrainHB(model, point, harmonics=16, orders=(2.0,), structural="viscous")
    for rpm in (1100.0, 2400.0):
        solved = hb.solve_at([rpm * RPM], stability=False)
        state = hb.solver.solve(dataclasses.replace(point, engine_speed=rpm * RPM))
        q0, v0 = static_coordinates(lower(hb.dt), state)
        run = _run_single_order(hb, rpm * RPM, 2.0, q0, v0, 1.5)
        for name in ("gear1.mesh", "gear2.mesh"):
            margin = float(solved.free_gear_margin(name)[0])
            index = rattle_metrics(run, name, 1.5).rattle_index(0.5, 1.5)
            assert abs(margin) > 0.1  # the cases are clear of the threshold
            if margin < 0:
                assert index > 1e-3, (rpm, name, margin, index)
            else:
                assert index < 1e-4, (rpm, name, margin, index)
    assert float(hb.solve_at([1100.0 * RPM], stability=False).free_gear_margin("gear2.mesh")[0]) < 0


def test_continuation_reports_a_stall_and_goes_on_past_it():
    # compact-fwd in 3rd at a light coast load (−1 N·m, the isolator in its coast pre-damper)
    # with H = 32: the corrector stops converging at 1012.7 rpm. The sweep says where, with the
    # residuals and what was tried (smaller steps, more AFT samples), restarts by the forcing
    # homotopy further on (twice as far after each failed start) and reaches the end; the
    # interval without a solution is recorded as a gap.
    from torsionkit.nonlinear.harmonic.drivetrain import RPM, DrivetrainHB
    from torsionkit.toolkit import read_model
    from torsionkit.toolkit.operating_points import operating_point

    point = operating_point("gear=3,rpm=1500,torque=-1")
    hb = DrivetrainHB(read_model("compact-fwd"), point, harmonics=32)
    result = hb.sweep(990 * RPM, 1250 * RPM, points=10, stability=False)
    assert result.speeds.max() >= 1250 * RPM  # past the stall to the end
    (gap,) = result.gaps
    assert gap[0] / RPM == pytest.approx(1012.7, abs=0.5)
    assert gap[1] > gap[0]
    inside = (result.speeds > gap[0] + 1e-9) & (result.speeds < gap[1] - 1e-9)
    assert not inside.any()
    text = " ".join(result.branch.failures)
    assert "continuation stopped at 1012.7 rpm" in text
    assert "relative residual" in text
    assert "samples" in text  # what was tried
    residuals = [s.residual for s in result.branch.solutions[1:]]
    assert max(residuals) < 1e-6  # every kept point converged
