"""Losses of stability along a harmonic balance branch: located and named.

Between two points of a branch whose stability differs, the loss is a fold where the branch
turns between them (dp/ds changes sign: a real multiplier through +1 at the turning point,
recorded by the continuation), else the parameter where the leading multiplier's modulus
crosses 1 is located by regula falsi on |μ| − 1 with a Newton solve at each trial parameter
(:func:`~torsionkit.nonlinear.harmonic.solve.locate`), and named from that multiplier there
(:func:`~torsionkit.nonlinear.harmonic.stability.bifurcation_kind`): period doubling (through
−1) or Neimark-Sacker (a complex pair through the unit circle), or a branch point (+1 without
a turn). Folds are located on the branch's tangent (:func:`locate_fold`). From a period
doubling the period-2 branch is started (:func:`period_two_start`) on the base frequency ω/2
(:func:`doubled_problem`) and continued like any other (:func:`period_two_branch`).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from torsionkit.errors import ConfigurationError, NumericalError
from torsionkit.nonlinear.harmonic.basis import basis as fourier_basis
from torsionkit.nonlinear.harmonic.solve import (
    Branch,
    HarmonicProblem,
    Solution,
    continuation,
    locate,
    second_order,
)
from torsionkit.nonlinear.harmonic.stability import bifurcation_kind


@dataclass(frozen=True)
class Bifurcation:
    """A loss (or gain) of stability on a branch.

    Parameters
    ----------
    kind : str
        ``fold``, ``period doubling``, ``Neimark-Sacker`` (or ``fold`` for a real multiplier
        through +1 without a turn: a branch point).
    p : float
        The parameter where it is located (a fold: the turning point, :func:`locate_fold`; the
        continuation's interpolated one where that does not converge).
    multiplier : complex
        The leading multiplier there (a fold: the one nearest +1; NaN where not refined). [-]
    test : float
        |μ| − 1 of that multiplier at the located solution (NaN for a fold not refined). [-]
    solution : Solution or None
        The located solution (None for a fold not refined).
    note : str
        Why a fold was not refined (the locating solver's error), else empty.
    """

    kind: str
    p: float
    multiplier: complex
    test: float
    solution: Solution | None
    note: str = ""


def stability_losses(problem, branch: Branch, stability, tol: float = 1e-10) -> list[Bifurcation]:
    """Every change of stability along ``branch``, located and named.

    ``stability(problem, basis, solution) -> (stable, multipliers)``, the one the branch was
    continued with (its points' ``stable`` set). ``tol``: the located |μ| − 1, or the
    bracket's width relative to p, at which regula falsi stops. [-]
    """
    out = []
    sols = branch.solutions
    h = branch.basis.harmonics

    def leading(s):
        _, mu = stability(problem, fourier_basis(h, s.samples), s)
        return complex(mu[int(np.argmax(np.abs(mu)))])

    for a, b in itertools.pairwise(sols):
        if a.stable is None or b.stable is None or a.stable == b.stable:
            continue
        lo, hi = sorted((a.p, b.p))
        fold = [f for f in branch.folds if lo <= f <= hi]
        if fold:
            try:
                sol = locate_fold(problem, fourier_basis(h, max(a.samples, b.samples)), a, b)
            except NumericalError as exc:  # not refined: the continuation's interpolated turn
                note = f"not refined (the continuation's interpolated turn): {exc}"
                out.append(Bifurcation("fold", fold[0], complex(np.nan), np.nan, None, note))
                continue
            sol.set_stability(stability(problem, fourier_basis(h, sol.samples), sol))
            mu = sol.multipliers
            z = complex(mu[int(np.argmin(np.abs(mu - 1.0)))])
            out.append(Bifurcation("fold", sol.p, z, abs(z) - 1.0, sol))
            continue
        used = fourier_basis(h, max(a.samples, b.samples))
        sol = locate(problem, used, a, b, lambda s: abs(leading(s)) - 1.0, tol)
        sol.set_stability(stability(problem, fourier_basis(h, sol.samples), sol))
        mu = sol.multipliers
        z = complex(mu[int(np.argmax(np.abs(mu)))])
        out.append(Bifurcation(bifurcation_kind(mu), sol.p, z, abs(z) - 1.0, sol))
    return out


def locate_fold(
    problem, basis, a: Solution, b: Solution, tol: float = 1e-10, max_iter: int = 40
) -> Solution:
    """Locate the turning point of the branch between its points ``a`` and ``b``.

    In the scaled variables z = ((U − U_a)/‖U_a‖, (p − p_a)/|p_a|) the branch near the turn is
    a graph over the tangent d of whichever of a and b turns more (the smaller p component of
    its unit tangent, the null vector of [dR/dU, dR/dp]): the point at σ solves R = 0 with
    d·z = σ (Newton on the bordered system). The test function is the p component of the
    branch's unit tangent there, oriented along d: it changes sign at the turn. Regula falsi
    (Illinois) on σ until it is zero to ``tol`` or the bracket in σ is ``tol`` of its length.
    Raises NumericalError where a and b do not bracket a turn (as at a corner of a sampled
    piecewise-linear law, where the tangent flips at every sample crossing) or a Newton solve
    fails.
    """
    ya, yb = np.ravel(a.y), np.ravel(b.y)
    sy = max(float(np.linalg.norm(ya)), 1e-300)
    sp = max(abs(a.p), 1e-300)
    zb = np.append((yb - ya) / sy, (b.p - a.p) / sp)
    scale = max(float(np.linalg.norm(problem.external_force(basis, a.p)[0])), 1e-300)

    def tangent(y, p):
        _, jac, drdp = problem.residual(basis, y, p)
        t = np.linalg.svd(np.column_stack([jac * sy, drdp * sp]))[2][-1]
        return t if t @ zb >= 0 else -t

    ta, tb = tangent(ya, a.p), tangent(yb, b.p)
    d = ta if abs(ta[-1]) <= abs(tb[-1]) else tb
    length = float(d @ zb)

    def point(sigma, z):
        for _ in range(30):
            r, jac, drdp = problem.residual(basis, ya + z[:-1] * sy, a.p + z[-1] * sp)
            g = float(d @ z) - sigma
            full = np.block([[jac * sy, drdp[:, None] * sp], [d[None, :]]])
            if np.linalg.norm(r) <= 1e-10 * scale and abs(g) <= 1e-12 * abs(length):
                rhs = np.zeros(z.size)
                rhs[-1] = 1.0
                t = np.linalg.solve(full, rhs)
                return z, float(t[-1] / np.linalg.norm(t))
            z = z + np.linalg.solve(full, -np.append(r, g))
        raise NumericalError(
            f"fold between p = {a.p:.6g} and {b.p:.6g}: Newton on the chord did not converge "
            f"at σ = {sigma:.3g}"
        )

    z_lo, f_lo = point(0.0, np.zeros_like(zb))
    z_hi, f_hi = point(length, zb)
    lo, hi = 0.0, length
    if length <= 0 or f_lo * f_hi > 0:
        raise NumericalError(
            f"fold between p = {a.p:.6g} and {b.p:.6g}: the branch does not turn between them"
        )
    side, z = 0, z_lo
    for _ in range(max_iter):
        s = f_lo / (f_lo - f_hi)
        sigma = lo + s * (hi - lo)
        z, f = point(sigma, z_lo + s * (z_hi - z_lo))
        if abs(f) <= tol or hi - lo <= tol * length:  # (p is flat in σ at the turn)
            break
        if f * f_lo > 0:
            lo, z_lo, f_lo = sigma, z, f
            if side == -1:
                f_hi *= 0.5
            side = -1
        else:
            hi, z_hi, f_hi = sigma, z, f
            if side == 1:
                f_lo *= 0.5
            side = 1
    p = float(a.p + z[-1] * sp)
    y = ya + z[:-1] * sy
    r = problem.residual(basis, y, p, False)
    w, _ = problem.omega(p)
    return Solution(
        p, w, y.reshape(problem.m, basis.size), float(np.linalg.norm(r)) / scale, 0, basis.samples
    )


def doubled_problem(problem: HarmonicProblem, p: float) -> HarmonicProblem:
    """Return the problem on the base frequency ω/2: its period-2 orbits as periodic ones.

    For problems with constant mass, damping and stiffness (K = Re Z(0) at ``p``); the forcing's
    harmonic k becomes harmonic 2k, the laws and the force directions are the same.
    """
    if problem.mass is None or problem.damping is None:
        raise ConfigurationError("the period-2 problem needs constant mass and damping")
    if problem.phased:
        raise ConfigurationError("the period-2 problem of a phased law is not formed")
    stiffness = np.real(np.atleast_2d(problem.stiffness(p, 0)[0]))

    def half(q):
        w, dw = problem.omega(q)
        return 0.5 * w, 0.5 * dw

    def forcing(q, b):
        f, df = problem.forcing(q, fourier_basis(b.harmonics // 2, b.samples))
        return period_two_coefficients(np.asarray(f), b.size), period_two_coefficients(
            np.asarray(df), b.size
        )

    return HarmonicProblem(
        problem.m,
        second_order(problem.mass, problem.damping, stiffness, half),
        problem.law,
        forcing,
        half,
        law_at=problem.law_at,
        directions=problem.directions,
    )


def period_two_coefficients(c: NDArray, size: int) -> NDArray:
    """Coefficients (m, 2H+1) of harmonics k of ω as harmonics 2k of ω/2, shape (m, ``size``)."""
    c = np.atleast_2d(c)
    h = (c.shape[1] - 1) // 2
    out = np.zeros((c.shape[0], size))
    out[:, 0] = c[:, 0]
    out[:, 3 : 4 * h + 1 : 4] = c[:, 1::2]
    out[:, 4 : 4 * h + 1 : 4] = c[:, 2::2]
    return out


def period_two_start(problem: HarmonicProblem, solution: Solution, samples: int, size=1e-2):
    """Return the first point of the period-2 branch from the period doubling ``solution``.

    ``solution`` a located period doubling of H harmonics; the period-2 problem on 2H
    harmonics of ω/2 at ``samples`` samples. At the period doubling the period-1 orbit, as a
    period-2 one, has a null vector of the Jacobian in the odd harmonics (the doubling's
    Floquet mode, ω/2 apart). The first point is solved with its component along that
    vector held at ``size`` × the orbit's coefficient norm and the parameter free (Newton on
    the bordered system). Returns (period-2 problem, its basis, coefficients (m, 4H+1), p).
    Raises NumericalError where Newton does not converge.
    """
    h = 2 * ((solution.y.shape[1] - 1) // 2)
    b2 = fourier_basis(h, samples)
    two = doubled_problem(problem, solution.p)
    y1 = period_two_coefficients(solution.y, b2.size).ravel()
    _, jac, _ = two.residual(b2, y1, solution.p)
    k = np.arange(b2.size)
    odd = np.tile(((k + 1) // 2) % 2 == 1, problem.m)  # the odd harmonics of ω/2
    _, _, vt = np.linalg.svd(jac[np.ix_(odd, odd)])
    v = np.zeros(y1.size)
    v[odd] = vt[-1]
    eps = size * float(np.linalg.norm(y1))
    y, p = y1 + eps * v, solution.p
    scale = max(float(np.linalg.norm(two.external_force(b2, p)[0])), 1e-300)
    for _ in range(30):
        r, jac, drdp = two.residual(b2, y, p)
        g = float(v @ (y - y1)) - eps
        if np.linalg.norm(r) <= 1e-10 * scale and abs(g) <= 1e-12 * max(eps, 1.0):
            return two, b2, y.reshape(problem.m, b2.size), p
        full = np.block([[jac, drdp[:, None]], [v[None, :], np.zeros((1, 1))]])
        step = np.linalg.solve(full, -np.append(r, g))
        y, p = y + step[:-1], p + step[-1]
    raise NumericalError(
        f"period-2 branch at p = {p:.6g}: the bordered Newton did not converge (residual "
        f"{np.linalg.norm(r) / scale:.1e})"
    )


def period_two_branch(
    problem: HarmonicProblem,
    solution: Solution,
    samples: int,
    p_end: float,
    step: float,
    size: float = 1e-2,
    **options,
):
    """Continue the period-2 branch from the period doubling ``solution`` towards ``p_end``.

    Started by :func:`period_two_start` (``samples``, ``size``) and continued by
    :func:`~torsionkit.nonlinear.harmonic.solve.continuation` on the base frequency ω/2 (its
    ``options``: ``max_points``, ``aft_tol``, ``stability`` …; ``step`` its initial step).
    Returns (period-2 problem, Branch): the branch's coefficients (m, 4H+1) are harmonics of
    ω/2, its parameter that of ``problem``.
    """
    two, b2, y2, p2 = period_two_start(problem, solution, samples, size)
    return two, continuation(two, b2, y2, p2, p_end, step, **options)
