"""Hill's method on a contact problem with two negative real multipliers; laws of any form.

Hill's multipliers (``stability.hill_floquet``: one exponent per family of replicas) against the
exact monodromy of the same orbit's linearization (its law derivative a(t) ∈ {0, k_c} is
piecewise constant: the product of the exact exponentials between its switch times, located on
the Fourier series to 1e-15 rad), and laws on force directions and with full derivative blocks
against finite differences, a second formulation and a closed form.
"""

import functools
import itertools
import math
import re
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm
from scipy.optimize import brentq, linear_sum_assignment

from torsionkit.errors import ConfigurationError
from torsionkit.nonlinear.harmonic.basis import FourierBasis, basis
from torsionkit.nonlinear.harmonic.bifurcation import (
    period_two_branch,
    period_two_start,
    stability_losses,
)
from torsionkit.nonlinear.harmonic.examples import contact_two_dof, linear_start
from torsionkit.nonlinear.harmonic.solve import (
    HarmonicProblem,
    Solution,
    continuation,
    frequency_parameter,
    newton,
    second_order,
)
from torsionkit.nonlinear.harmonic.stability import (
    bifurcation_kind,
    hill_selection,
    hill_stability,
    monodromy_stability,
)

CONTACT, GAP, FORCE, DAMPING = 20.0, 0.5, 0.2, 0.01
STIFFNESS = np.array([[2.0, -1.0], [-1.0, 2.0]])


def _exact_multipliers(c: np.ndarray, omega: float) -> np.ndarray:
    """Monodromy of the orbit's linearization: a(t) = k_c where x2(t) > g, else 0."""
    h = (c.size - 1) // 2
    k = np.arange(1, h + 1)

    def x2(t):
        return c[0] + np.sum(c[1::2] * np.cos(k * t) + c[2::2] * np.sin(k * t)) - GAP

    grid = np.linspace(0.0, 2 * math.pi, 4097)
    vals = c[0] - GAP + np.cos(np.outer(grid, k)) @ c[1::2] + np.sin(np.outer(grid, k)) @ c[2::2]
    cuts = [
        brentq(x2, grid[j], grid[j + 1], xtol=1e-15)
        for j in range(4096)
        if vals[j] * vals[j + 1] < 0
    ]
    cuts = [0.0, *cuts, 2 * math.pi]
    damping = DAMPING * (STIFFNESS + np.eye(2))
    phi = np.eye(4)
    for a0, a1 in itertools.pairwise(cuts):
        stiff = STIFFNESS.copy()
        stiff[1, 1] += CONTACT * (x2(0.5 * (a0 + a1)) > 0)
        a = np.zeros((4, 4))
        a[:2, 2:] = np.eye(2)
        a[2:, :2], a[2:, 2:] = -stiff, -damping
        phi = expm(a * (a1 - a0) / omega) @ phi
    return np.linalg.eigvals(phi)


@pytest.fixture(scope="module")
def contact_branch():
    problem = contact_two_dof(CONTACT, GAP, FORCE, DAMPING)
    b = FourierBasis(21, 1024)
    y0 = linear_start(problem, 0.5, b.size)
    return problem, continuation(problem, b, y0, 0.5, 1.5, 0.02)


def test_two_negative_real_multipliers_at_the_peak(contact_branch):
    # At the amplitude peak of x2 (past the resonance's upper fold, on the unstable part) the
    # orbit has two negative real multipliers (measured: exact −1.2917, −0.6546) and a complex
    # pair 0.9391 ± 0.0116i about to meet on the real axis. Hill's gives each negative one
    # once, as a real number, within 1e-3 of the exact (measured 1.9e-5; the pair 3.1e-4), and
    # names the loss period doubling.
    problem, branch = contact_branch
    amp = [np.ptp(basis(21, s.samples).to_time(s.y[1])) for s in branch.solutions]
    peak = branch.solutions[int(np.argmax(amp))]
    used = basis(21, peak.samples)
    ref = _exact_multipliers(peak.y[1], peak.omega)
    sel = hill_selection(problem, used, peak)
    negative = np.sort(sel.multipliers[sel.multipliers.real < 0].real)
    assert negative.size == 2
    assert np.all(sel.multipliers[sel.multipliers.real < 0].imag == 0.0)
    np.testing.assert_allclose(negative, np.sort(ref[ref.real < 0].real), atol=1e-3)
    assert bifurcation_kind(sel.multipliers) == "period doubling"
    assert bifurcation_kind(ref) == "period doubling"
    assert bifurcation_kind(monodromy_stability(problem, used, peak)[1]) == "period doubling"


def _deviation(mu, ref):
    """Largest |μ − μ_ref| over the one-to-one assignment of least total distance."""
    cost = np.abs(np.asarray(mu)[:, None] - np.asarray(ref)[None, :])
    rows, cols = linear_sum_assignment(cost)
    return float(cost[rows, cols].max())


def _segments(branch):
    """Index ranges of the contact chain's branch between its two turning points.

    Up to the upper fold (Ω = 1.288), the middle part back down to the lower fold (1.107),
    and on from it: the first point below 1.15 after the peak is on the middle part.
    """
    p = branch.p
    j = int(np.flatnonzero((p < 1.15) & (np.arange(p.size) > np.argmax(p > 1.28)))[0])
    k1 = int(np.argmax(p[:j]))
    k2 = j + int(np.argmin(p[j:]))
    return [range(0, k1 + 1), range(k1, k2 + 1), range(k2, p.size)]


def _sweep(problem, branch):
    """Solve the branch at Ω every 0.04 of each part between the turning points.

    And every 2.5e-4 over Ω 1.2850-1.2860 of the first part (a complex pair meets on the real
    axis there). Each by Newton at that Ω (the nearest continuation point's samples, fixed) from the
    nearest continuation point of its part; within 0.002 of a turning point none.
    """
    out = []
    for part, idx in enumerate(_segments(branch)):
        sols = [branch.solutions[i] for i in idx]
        p = np.array([s.p for s in sols])
        grid = np.arange(np.ceil(p.min() / 0.04) * 0.04, p.max(), 0.04)
        if part == 0:
            grid = np.concatenate([grid, np.arange(1.2850, 1.28601, 2.5e-4)])
        for w in grid:
            if (part > 0 and w < p.min() + 0.002) or (part < 2 and w > p.max() - 0.002):
                continue
            near = sols[int(np.argmin(np.abs(p - w)))]
            used = basis(21, near.samples)
            y, res, _ = newton(problem, used, near.y, w)
            assert np.linalg.norm(y - near.y.ravel()) < 0.05 * np.linalg.norm(near.y)  # its part
            out.append(Solution(w, w, y.reshape(2, used.size), res, 0, near.samples))
    return out


def test_hill_against_the_exact_monodromy_along_the_sweep(contact_branch):
    # Every point of a sweep of Ω 0.5-1.5 through both folds (every 0.04 of each part
    # between them, and every 2.5e-4 where a complex pair meets on the real axis: complex
    # pairs, two negative reals, a real pair above 1): Hill's multipliers (the defaults: 3H =
    # 63 stability harmonics, 126 where two multipliers are within 0.02 of each other, the
    # law derivative at 2^18 samples with its jumps located) against the exact monodromy of
    # the same orbit's linearization, paired one to one: within 1e-3. Hill's error there:
    # the truncation of the eigenvectors, whose harmonics decay slowly at the contact's
    # jumps (the jumps' placement, O(1/N) unlocated, is O(1/N²) located), an error ε of the
    # characteristic polynomial that moves two multipliers by about ε over their distance
    # (√ε where they meet). Measured by a script at every point of the continuation in
    # contact (834 of its 903 points; the others are linear, Hill's exact to 1e-12): at most
    # 3.5e-4 (next to the meeting at Ω = 1.2855; 1.3e-4 on 126 harmonics where the pair is
    # 0.007 apart, 9e-4 on 63). Unlocated, on 63 harmonics, the error was 4.5e-3 at
    # Ω = 1.28546 (the pair 0.008 apart; Hill's gave two reals for a complex pair). This
    # sweep's 40 points: at most 2.9e-4.
    problem, branch = contact_branch
    sweep = _sweep(problem, branch)
    kinds, closest = set(), []
    for s in sweep:
        ref = _exact_multipliers(s.y[1], s.omega)
        mu = hill_selection(problem, basis(21, s.samples), s).multipliers
        assert _deviation(mu, ref) <= 1e-3
        gaps = np.abs(ref[:, None] - ref[None, :]) + np.eye(4)
        if gaps.min() > 0.05:
            for sel in (lambda z: z.imag == 0, lambda z: (z.imag == 0) & (z.real < 0)):
                assert sel(mu).sum() == sel(ref).sum()
        kinds.add(int(((ref.imag == 0) & (ref.real < 0)).sum()))
        closest.append(gaps.min())
    assert kinds >= {0, 2}
    assert min(closest) < 0.01  # the meeting of the pair is in the sweep


# ---------------------------------------------------------------- laws of any form
# Two unit masses each on a unit spring to ground, a coupling element between them:
# f(g, ġ) = k·g + γ·g³ + β·ġ·|ġ| on g = x1 − x2, the first mass forced.
COUPLING = 0.5
MASS2, DAMP2 = np.eye(2), 0.02 * np.eye(2)


def _coupled(k, gamma, beta, full=False):
    def element(g, gd):
        return (
            k * g + gamma * g**3 + beta * gd * np.abs(gd),
            k + 3 * gamma * g**2,
            2 * beta * np.abs(gd),
        )

    if full:  # the same element as two channels x1, x2 with full derivative blocks

        def law(x, v):
            f, dg, dgd = element(x[0] - x[1], v[0] - v[1])
            dfx = np.array([[dg, -dg], [-dg, dg]])
            dfv = np.array([[dgd, -dgd], [-dgd, dgd]])
            return np.array([f, -f]), dfx, dfv

        directions = None
    else:
        law = element
        directions = np.array([[1.0, -1.0]])

    def forcing(p, b):
        f = np.zeros((2, b.size))
        f[0, 1] = 0.3
        return f, np.zeros_like(f)

    return HarmonicProblem(
        2,
        second_order(MASS2, DAMP2, np.eye(2)),
        law,
        forcing,
        frequency_parameter,
        directions=directions,
    )


def test_coupled_law_jacobian_against_finite_differences():
    # At coefficients with all harmonics present, Ω = 1.3: dR/dU and dR/dp of the law on
    # x1 − x2 (a cubic spring and a quadratic damper) against central differences of the
    # residual (step 1e-6: truncation ~1e-12, round-off ~1e-10 of the entries): within 1e-7
    # of the largest entry. The coupled element fills the off-diagonal blocks (zero for a
    # per-coordinate law). The same element as two channels with full derivative blocks
    # gives the same residual and Jacobian to round-off.
    b = FourierBasis(5, 64)
    rng = np.random.default_rng(3)
    y = rng.normal(scale=0.3, size=2 * b.size)
    problem = _coupled(COUPLING, 2.0, 0.4)
    r, jac, drdp = problem.residual(b, y, 1.3)
    fd = np.empty_like(jac)
    for j in range(y.size):
        e = np.zeros_like(y)
        e[j] = 1e-6
        fd[:, j] = (
            problem.residual(b, y + e, 1.3, False) - problem.residual(b, y - e, 1.3, False)
        ) / 2e-6
    scale = np.abs(jac).max()
    np.testing.assert_allclose(jac, fd, atol=1e-7 * scale)
    fdp = (
        problem.residual(b, y, 1.3 + 1e-6, False) - problem.residual(b, y, 1.3 - 1e-6, False)
    ) / 2e-6
    np.testing.assert_allclose(drdp, fdp, atol=1e-7 * np.abs(drdp).max())
    assert np.abs(jac[: b.size, b.size :]).max() > 0.1 * scale
    full = _coupled(COUPLING, 2.0, 0.4, full=True)
    r2, jac2, drdp2 = full.residual(b, y, 1.3)
    np.testing.assert_allclose(r2, r, atol=1e-13)
    np.testing.assert_allclose(jac2, jac, atol=1e-12 * scale)
    np.testing.assert_allclose(drdp2, drdp, atol=1e-12 * np.abs(drdp).max())


def test_linear_coupling_law_is_the_closed_form_response():
    # k·(x1 − x2) as a law equals that spring in K: X = (K + k·[[1, −1], [−1, 1]] − Ω²M +
    # iΩC)⁻¹·F, solved to Newton's 1e-12 (relative): held to 1e-10.
    b = FourierBasis(3, 32)
    problem = _coupled(COUPLING, 0.0, 0.0)
    w = 1.1
    y, _, _ = newton(problem, b, np.zeros(2 * b.size), w, tol=1e-12)
    k = np.eye(2) + COUPLING * np.array([[1.0, -1.0], [-1.0, 1.0]])
    x = np.linalg.solve(k - w * w * MASS2 + 1j * w * DAMP2, [0.3, 0.0])
    u = y.reshape(2, b.size)
    np.testing.assert_allclose(u[:, 1] - 1j * u[:, 2], x, atol=1e-10)
    np.testing.assert_allclose(u[:, 3:], 0.0, atol=1e-10)


def test_coupled_law_stability_by_hill_and_the_monodromy():
    # The cubic coupling (γ = 1, no damper term) along Ω 0.3-2.2, H = 7: at every 50th point
    # the characteristic polynomial of Hill's multipliers equals that of the monodromy's on the
    # element's direction (the law derivative held at 1024 samples; Hill's eigenvectors
    # truncated at H = 7): measured within 7.8e-5, held to 2e-4.
    problem = _coupled(COUPLING, 1.0, 0.0)
    b = FourierBasis(7, 64)
    y0 = linear_start(problem, 0.3, b.size)
    branch = continuation(problem, b, y0, 0.3, 2.2, 0.02)
    assert branch.p[-1] == pytest.approx(2.2)
    for s in branch.solutions[::50]:
        hill = hill_selection(problem, b, s).multipliers
        mono = monodromy_stability(problem, b, s)[1]
        np.testing.assert_allclose(np.poly(hill), np.poly(mono), atol=2e-4)


def test_the_structure_is_given_once():
    # mass and damping come from second_order; given again they must be the same
    structure = second_order(MASS2, DAMP2, np.eye(2))
    args = (lambda x, v: (x, 1 + 0 * x, 0 * v), None, frequency_parameter)
    p = HarmonicProblem(2, structure, *args)
    np.testing.assert_array_equal(p.mass, MASS2)
    np.testing.assert_array_equal(p.damping, DAMP2)
    HarmonicProblem(2, structure, *args, mass=MASS2.copy())
    with pytest.raises(ConfigurationError, match="damping given differs"):
        HarmonicProblem(2, structure, *args, damping=2 * DAMP2)
    with pytest.raises(ConfigurationError, match="directions must have 2 columns"):
        HarmonicProblem(2, structure, *args, directions=np.ones((1, 3)))


# ---------------------------------------------------------------- samples


def test_the_sample_cap_is_honoured_and_reported():
    # The contact chain's kinks make the AFT check ask for more samples near the peak: with
    # max_samples = 2048 no point exceeds it and the points held at the cap are listed; in the
    # fixed-N mode (aft_tol=None) every point has the initial N and none is capped.
    problem = contact_two_dof(CONTACT, GAP, FORCE, DAMPING)
    b = FourierBasis(21, 1024)
    y0 = linear_start(problem, 0.5, b.size)
    capped = continuation(problem, b, y0, 0.5, 1.5, 0.02, max_samples=2048)
    assert max(s.samples for s in capped.solutions) == 2048
    assert capped.capped
    assert set(capped.capped) <= {s.p for s in capped.solutions if s.samples == 2048}
    assert capped.p[-1] == pytest.approx(1.5)
    fixed = continuation(problem, b, y0, 0.5, 1.5, 0.02, aft_tol=None)
    assert {s.samples for s in fixed.solutions} == {1024}
    assert not fixed.capped
    assert fixed.p[-1] == pytest.approx(1.5)
    # every step not accepted as predicted is recorded with where and why
    assert all(f.startswith(("p = ", "stopped")) for f in capped.failures + fixed.failures)
    with pytest.raises(ConfigurationError, match="exceed max_samples"):
        continuation(problem, FourierBasis(21, 4096), y0, 0.5, 1.5, 0.02, max_samples=2048)


# ---------------------------------------------------------------- the documented example

DOCS = Path(__file__).parents[1] / "docs" / "harmonic-balance.md"


def test_the_documented_example_prints_what_the_docs_say(capsys):
    # docs/harmonic-balance.md, "A problem of your own": its code block run as it is prints
    # the text block after it, line for line.
    text = DOCS.read_text(encoding="utf-8")
    part = text[text.index("## A problem of your own") :]
    code = re.search(r"```python\n(.*?)```", part, re.S).group(1)
    shown = re.search(r"```text\n(.*?)```", part, re.S).group(1)
    exec(compile(code, str(DOCS), "exec"), {"__name__": "docs_example"})
    assert capsys.readouterr().out == shown


# ---------------------------------------------------------------- bifurcations


def _contact_rhs(t, q, w):
    x, v = q[:2], q[2:]
    f = np.array([FORCE * math.cos(w * t), 0.0]) - DAMPING * (STIFFNESS + np.eye(2)) @ v
    f -= STIFFNESS @ x
    f[1] -= CONTACT * max(x[1] - GAP, 0.0)
    return np.concatenate([v, f])


def _flow(q, w, periods=1):
    span = (0, 2 * math.pi / w * periods)
    end = solve_ivp(_contact_rhs, span, q, args=(w,), method="DOP853", rtol=1e-11, atol=1e-13)
    return end.y[:, -1]


def _shoot(q, w, periods=1, tol=1e-10):
    """Periodic orbit of the contact chain at Ω = ``w`` over ``periods`` forcing periods.

    Newton on P(q) − q from ``q`` (P the flow, Jacobian by central differences) to
    |P(q) − q| < ``tol``; its state.
    """
    for _ in range(30):
        r = _flow(q, w, periods) - q
        if np.abs(r).max() < tol:
            break
        cols = [
            (_flow(q + 1e-6 * e, w, periods) - _flow(q - 1e-6 * e, w, periods)) / 2e-6
            for e in np.eye(4)
        ]
        q = q - np.linalg.solve(np.column_stack(cols) - np.eye(4), r)
    assert np.abs(_flow(q, w, periods) - q).max() < tol
    return q


def _shooting_multipliers(q, w):
    """Periodic orbit of the contact chain at Ω = ``w`` by shooting from ``q``; its multipliers.

    Newton on P(q) − q, P the flow over a period (DOP853, rtol 1e-11, atol 1e-13), its
    Jacobian by central differences (step 1e-6: precision ~1e-8), to |P(q) − q| < 1e-10.
    """

    def jacobian(q):
        cols = [(_flow(q + 1e-6 * e, w) - _flow(q - 1e-6 * e, w)) / 2e-6 for e in np.eye(4)]
        return np.column_stack(cols)

    for _ in range(8):
        r = _flow(q, w) - q
        if np.abs(r).max() < 1e-10:
            break
        q = q - np.linalg.solve(jacobian(q) - np.eye(4), r)
    assert np.abs(_flow(q, w) - q).max() < 1e-10
    mu = np.linalg.eigvals(jacobian(q))
    return mu[np.argsort(-np.abs(mu))]


# Hill's on the solution's own 21 harmonics and samples (not 3H and 2^18), the jumps as the
# AFT samples them (the linearization of the HB's own Jacobian): along a whole branch the
# stability decisions and the located crossings only, each checked against shooting below.
# (With the jumps located on these 21 harmonics the first Neimark-Sacker point moves by more
# than 1e-3: the truncation at H = 21 is then uncompensated.)
FAST_HILL = functools.partial(hill_stability, harmonics=21, samples=0, locate_jumps=False)


@pytest.fixture(scope="module")
def located():
    problem = contact_two_dof(CONTACT, GAP, FORCE, DAMPING)
    b = FourierBasis(21, 1024)
    y0 = linear_start(problem, 0.5, b.size)
    branch = continuation(problem, b, y0, 0.5, 1.5, 0.02, stability=FAST_HILL)
    return problem, branch, stability_losses(problem, branch, FAST_HILL)


def test_bifurcations_located_and_named_against_time_domain_shooting(located):
    # The contact chain's branch (H = 21, Hill's stability at every point) changes stability
    # at two Neimark-Sacker points (a window of instability near Ω = 1), a period doubling
    # and the lower fold. Each located (regula falsi on |μ| − 1 to 1e-10) and named; the true
    # system's orbit by time-domain shooting has its leading multiplier inside the unit circle
    # 1e-3 before and outside 1e-3 after each located point (or the reverse): the bifurcation
    # within 1e-3 in frequency (by a script: the shooting's own crossings measured 9.8e-5,
    # 2.0e-5 and 5.7e-6 from these). Unstable side: a complex pair for Neimark-Sacker, a real
    # multiplier below −1 for the period doubling.
    _, branch, losses = located
    kinds = [x.kind for x in losses]
    assert kinds == ["Neimark-Sacker", "Neimark-Sacker", "period doubling", "fold"]
    assert losses[3].p == pytest.approx(branch.folds[1], abs=1e-3)
    for x in losses[:3]:
        assert abs(x.test) <= 1e-9
        s = x.solution
        used = basis(21, s.samples)
        rates = s.omega * used.to_time(s.y @ used.derivative.T)
        q0 = np.concatenate([used.to_time(s.y)[:, 0], rates[:, 0]])
        below, above = (_shooting_multipliers(q0, x.p + d) for d in (-1e-3, 1e-3))
        inside, outside = sorted((below, above), key=lambda mu: abs(mu[0]))
        assert abs(inside[0]) < 1 < abs(outside[0])
        if x.kind == "period doubling":
            assert outside[0].imag == 0
            assert outside[0].real < -1
        else:
            assert outside[0].imag != 0


def _state(s):
    """Return the state (x, ẋ) at τ = 0 of a solution of the contact chain."""
    used = basis(21, s.samples)
    rates = s.omega * used.to_time(s.y @ used.derivative.T)
    return np.concatenate([used.to_time(s.y)[:, 0], rates[:, 0]])


def test_fold_located_against_time_domain_shooting(located):
    # The lower fold of the contact chain (the stable upper branch meets the unstable middle
    # one), located by regula falsi on the tangent's p component along the chord between its
    # neighbours (to 1e-10), named a fold, its Jacobian singular. The
    # true system's fold by shooting: the two periodic orbits (from the neighbours' HB states)
    # at Ω_f + δ, δ = 1e-3 and 2e-3, are d(δ) apart; near a fold d² grows linearly with the
    # distance from it, which the two values extrapolate to the shooting's fold: within 1e-3
    # in frequency of the located one (measured 5.4e-4, the HB truncation at H = 21; the
    # continuation's interpolated turn was 2.4e-4 from the located one).
    problem, branch, losses = located
    fold = losses[3]
    assert fold.kind == "fold"
    assert fold.solution.residual <= 1e-9
    _, jac, _ = problem.residual(basis(21, fold.solution.samples), fold.solution.y.ravel(), fold.p)
    sv = np.linalg.svd(jac, compute_uv=False)
    assert sv[-1] <= 1e-5 * sv[0]  # the HB Jacobian singular at the turn (measured 7.9e-7)
    sols = branch.solutions
    pp = branch.p
    turns = [j for j in range(1, len(pp) - 1) if pp[j - 1] > pp[j] < pp[j + 1]]
    k = min(turns, key=lambda j: abs(pp[j] - fold.p))  # the point where the branch turns
    a, b = sols[k - 3], sols[k + 3]
    assert min(a.p, b.p) > fold.p  # both sides of the turn, orbits above Ω_f
    dist = []
    for delta in (1e-3, 2e-3):
        w = fold.p + delta
        dist.append(np.linalg.norm(_shoot(_state(a), w) - _shoot(_state(b), w)))
    assert dist[0] > 1e-3  # two distinct orbits
    slope = (dist[1] ** 2 - dist[0] ** 2) / 1e-3
    shooting_fold = fold.p + 1e-3 - dist[0] ** 2 / slope
    assert abs(shooting_fold - fold.p) <= 1e-3


def test_period_two_branch_from_the_period_doubling_against_time_integration(located):
    # From the located period doubling (Ω = 1.2542) the period-2 orbits on 42 harmonics of
    # Ω/2 (8192 samples), at two sizes of the doubling mode (odd harmonics 1 % and 3 % of the
    # orbit's norm, the parameter free): each against the time domain's period-2 orbit at its
    # Ω (shooting over two forcing periods from the HB state, to 1e-5: so near the doubling the
    # period-2 map has a multiplier near 1 and the differenced Jacobian stalls Newton at
    # ~1e-6, a thousandth of the 1 % held): the peak-to-peak of x2 within
    # 1 %, the odd harmonics real (the orbit's
    # state after one forcing period differs from the start by 1 % of its swing or more;
    # measured 2.2 % and 6 %). Swings measured 2.91432 against 2.91169 (0.09 %) at the
    # smaller size; at 6 % (not held here) the HB's is 1.1 % above the time domain's.
    problem, _, losses = located
    pd = next(x for x in losses if x.kind == "period doubling")
    for size in (0.01, 0.03):
        _, b2, y2, p2 = period_two_start(problem, pd.solution, 8192, size)
        swing, td_swing, departure = _period_two_against_time_domain(b2, y2, p2)
        assert td_swing == pytest.approx(swing, rel=1e-2)
        assert departure > 0.01 * swing


def _period_two_against_time_domain(b2, y2, p2):
    """Return a period-2 HB orbit's swing of x2, the time domain's, its one-period departure.

    The time domain's period-2 orbit at Ω = ``p2`` by shooting over two forcing periods from
    the HB state at τ = 0 (to 1e-5), its x2 sampled at 4001 points over the two periods.
    """
    x = b2.to_time(y2)
    rates = 0.5 * p2 * b2.to_time(y2 @ b2.derivative.T)
    q = _shoot(np.concatenate([x[:, 0], rates[:, 0]]), p2, periods=2, tol=1e-5)
    t = np.linspace(0.0, 4 * math.pi / p2, 4001)
    td = solve_ivp(
        _contact_rhs, (0.0, t[-1]), q, args=(p2,), method="DOP853", rtol=1e-11, atol=1e-13, t_eval=t
    )
    return np.ptp(x[1]), np.ptp(td.y[1]), np.abs(_flow(q, p2) - q).max()


def test_period_two_branch_continued_against_time_integration(located):
    # The period-2 branch continued from the period doubling (Ω/2 base, 42 harmonics, 8192
    # samples, fixed N) for 40 points towards higher Ω: the doubling mode grows along it, and
    # at its 20th and 40th points the peak-to-peak of x2 agrees with the time domain's
    # period-2 orbit within 1 % (measured by a script along 2000 points: the branch turns
    # back near Ω = 1.2551 and 1.2572, a closed loop of period-2 orbits).
    problem, _, losses = located
    pd = next(x for x in losses if x.kind == "period doubling")
    _, branch = period_two_branch(
        problem, pd.solution, 8192, pd.p + 0.05, 0.02, max_points=40, aft_tol=None
    )
    assert len(branch.solutions) == 40
    b2 = branch.basis
    odd = [np.linalg.norm(s.y[:, 1::4]) + np.linalg.norm(s.y[:, 2::4]) for s in branch.solutions]
    assert odd[-1] > 1.2 * odd[0]
    for s in (branch.solutions[19], branch.solutions[-1]):
        swing, td_swing, departure = _period_two_against_time_domain(b2, s.y, s.p)
        assert td_swing == pytest.approx(swing, rel=1e-2)
        assert departure > 0.01 * swing
