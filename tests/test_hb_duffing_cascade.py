"""A period-doubling cascade of the twin-well Duffing oscillator, followed by harmonic balance.

x'' + δ·x' − x + x³ = γ·cos(Ωt) with δ = 0.25, γ = 0.3: the parameters of Holmes (1979, Phil.
Trans. R. Soc. A 292, "A nonlinear oscillator with a strange attractor") and Guckenheimer &
Holmes (1983, Nonlinear Oscillations, §2.2), whose orbit is chaotic at Ω = 1. Lowering Ω from
2 the orbit in the right-hand well doubles its period, and the period-2 orbit doubles again:
the first two steps of the cascade into that chaos. Each located by the harmonic balance
(Hill's method on the solution's own basis: the law is smooth, the multipliers spectrally
exact) and checked against the time domain (DOP853 at rtol 1e-11: shooting to 1e-10, the
monodromy by central differences of step 1e-6, precise to ~1e-8).
"""

import functools
import math
import re
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from torsionkit.nonlinear.harmonic.basis import FourierBasis
from torsionkit.nonlinear.harmonic.bifurcation import period_two_branch, stability_losses
from torsionkit.nonlinear.harmonic.examples import twin_well_duffing
from torsionkit.nonlinear.harmonic.solve import continuation
from torsionkit.nonlinear.harmonic.stability import hill_stability, monodromy_multipliers

DELTA, GAMMA, H = 0.25, 0.3, 15


def _rhs(t, q, w):
    x, v = q
    return [v, GAMMA * math.cos(w * t) - DELTA * v + x - x**3]


def _flow(q, w, periods):
    span = (0.0, 2 * math.pi / w * periods)
    return solve_ivp(_rhs, span, q, args=(w,), method="DOP853", rtol=1e-11, atol=1e-13).y[:, -1]


def _shoot(q, w, periods):
    """Return the periodic orbit's state and multipliers over ``periods`` periods at Ω = ``w``.

    Newton on P(q) − q (P the flow over the periods, its Jacobian by central differences of
    step 1e-6) to |P(q) − q| < 1e-10; the multipliers the Jacobian's eigenvalues there.
    """

    def jacobian(q):
        cols = [
            (_flow(q + 1e-6 * e, w, periods) - _flow(q - 1e-6 * e, w, periods)) / 2e-6
            for e in np.eye(2)
        ]
        return np.column_stack(cols)

    q = np.asarray(q, float)
    for _ in range(20):
        r = _flow(q, w, periods) - q
        if np.abs(r).max() < 1e-10:
            break
        q = q - np.linalg.solve(jacobian(q) - np.eye(2), r)
    assert np.abs(_flow(q, w, periods) - q).max() < 1e-10
    mu = np.linalg.eigvals(jacobian(q))
    return q, mu[np.argsort(-np.abs(mu))]


def _state(b, y, omega):
    """State (x, ẋ) at τ = 0 of coefficients ``y`` (1, 2H+1) on base frequency ``omega``."""
    return np.array([b.to_time(y)[0, 0], omega * b.to_time(y @ b.derivative.T)[0, 0]])


@pytest.fixture(scope="module")
def cascade():
    problem = twin_well_duffing(DELTA, GAMMA)
    b = FourierBasis(H, 128)
    start = np.zeros((1, b.size))
    start[0, 0] = 1.0  # the right-hand well
    hill = functools.partial(hill_stability, harmonics=H, samples=0)
    branch = continuation(problem, b, start, 2.0, 1.2, 0.02, stability=hill, aft_tol=None)
    first = stability_losses(problem, branch, hill)
    hill2 = functools.partial(hill_stability, harmonics=2 * H, samples=0)
    two, branch2 = period_two_branch(
        problem, first[0].solution, 256, 1.2, 0.02, stability=hill2, aft_tol=None
    )
    return problem, branch, first, two, branch2, stability_losses(two, branch2, hill2)


def _crossing_checked(located, periods):
    """Check the time domain's orbit at Ω ± 1e-3 of ``located`` in and out of the unit circle.

    Its leading multiplier inside the unit circle 1e-3 to one side of the located parameter
    and real below −1 to the other: the true period doubling within 1e-3 in frequency.
    """
    s = located.solution
    b = FourierBasis(H * periods, 128 * periods)
    q0 = _state(b, s.y, s.omega)
    sides = [_shoot(q0, located.p + d, periods)[1] for d in (-1e-3, 1e-3)]
    inside, outside = sorted(sides, key=lambda mu: abs(mu[0]))
    assert abs(inside[0]) < 1 < abs(outside[0])
    assert outside[0].imag == 0
    assert outside[0].real < -1


def test_the_first_period_doubling_named_and_located(cascade):
    # The period-1 branch from Ω = 2 down to 1.2 (18 points) loses stability once: a period
    # doubling (a multiplier through −1), located by regula falsi on |μ| − 1 to 1e-10 at
    # Ω = 1.31766 (no fold on the way). Against shooting on the true flow it lies within 1e-3
    # in frequency (by a script, the shooting's own crossing of −1 measured 8e-11 from it);
    # Hill's multipliers there equal the time domain's monodromy (central differences of
    # DOP853 runs, precise to ~1e-8) within 1e-6 (measured 1.0e-9).
    _, branch, losses, _, _, _ = cascade
    assert not branch.folds
    assert [x.kind for x in losses] == ["period doubling"]
    pd = losses[0]
    assert pd.p == pytest.approx(1.31766, abs=1e-5)
    assert abs(pd.test) <= 1e-9
    _crossing_checked(pd, 1)
    s = pd.solution
    q0 = _state(FourierBasis(H, 128), s.y, s.omega)
    mono = monodromy_multipliers(lambda t, q: _rhs(t, q, s.omega), q0, 2 * math.pi / s.omega)
    np.testing.assert_allclose(np.sort(mono.real), np.sort(pd.solution.multipliers.real), atol=1e-6)


def test_the_period_two_branch_against_time_integration(cascade):
    # The period-2 branch from the doubling (30 harmonics of Ω/2, 256 samples): between the
    # two doublings, where it is the stable orbit, at every point the peak-to-peak of x within
    # 1 % of the time domain's period-2 orbit (shooting over two forcing periods from the HB
    # state; measured within 1.6e-4, the peaks sampled at 256 and 4001 points), and the orbit
    # truly of period 2 (its state after one forcing period 1 % of the swing or more from its
    # start; measured 4 % next to the doubling to 34 %).
    _, _, _, _, branch2, losses2 = cascade
    b2 = branch2.basis
    p_pd2 = losses2[0].p
    inside = [s for s in branch2.solutions if p_pd2 < s.p < 1.3176]
    assert len(inside) >= 2
    assert all(s.stable for s in inside)
    for s in inside:
        q, _ = _shoot(_state(b2, s.y, s.omega), s.p, 2)
        t = np.linspace(0.0, 4 * math.pi / s.p, 4001)
        td = solve_ivp(
            _rhs, (0.0, t[-1]), q, args=(s.p,), method="DOP853", rtol=1e-11, atol=1e-13, t_eval=t
        )
        swing = np.ptp(b2.to_time(s.y[0]))
        assert np.ptp(td.y[0]) == pytest.approx(swing, rel=1e-2)
        assert np.abs(_flow(q, s.p, 1) - q).max() > 0.01 * swing


def test_the_period_two_orbit_doubles_again(cascade):
    # The period-2 branch's own stability (Hill's on its 30 harmonics of Ω/2) is lost at a
    # second period doubling (to period 4), at Ω = 1.27353, 0.044 below the first: the next
    # step of the cascade. Against shooting over two forcing periods it lies within 1e-3 (by
    # a script, the shooting's own crossing measured 5e-11 from it).
    losses2 = cascade[5]
    assert losses2[0].kind == "period doubling"
    assert losses2[0].p == pytest.approx(1.27353, abs=1e-5)
    assert abs(losses2[0].test) <= 1e-9
    _crossing_checked(losses2[0], 2)


DOCS = Path(__file__).parents[1] / "docs" / "harmonic-balance.md"


def test_the_documented_cascade_prints_what_the_docs_say(capsys):
    # docs/harmonic-balance.md, "A period-doubling cascade": its code block run as it is
    # prints the text block after it.
    text = DOCS.read_text(encoding="utf-8")
    part = text[text.index("### A period-doubling cascade") :]
    code = re.search(r"```python\n(.*?)```", part, re.S).group(1)
    shown = re.search(r"```text\n(.*?)```", part, re.S).group(1)
    exec(compile(code, str(DOCS), "exec"), {"__name__": "docs_example"})
    assert capsys.readouterr().out == shown
