"""Losses of stability along a harmonic balance branch: located and named.

Between two points of a branch whose stability differs, the loss is a fold where the branch
turns between them (dp/ds changes sign: a real multiplier through +1 at the turning point,
recorded by the continuation), else the parameter where the leading multiplier's modulus
crosses 1 is located by regula falsi on |μ| − 1 with a Newton solve at each trial parameter
(:func:`~torsionkit.nonlinear.harmonic.solve.locate`), and named from that multiplier there
(:func:`~torsionkit.nonlinear.harmonic.stability.bifurcation_kind`): period doubling (through
−1) or Neimark-Sacker (a complex pair through the unit circle), or a branch point (+1 without
a turn).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from torsionkit.nonlinear.harmonic.basis import basis as fourier_basis
from torsionkit.nonlinear.harmonic.solve import Branch, Solution, locate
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
        The parameter where it is located (a fold: interpolated by the continuation).
    multiplier : complex
        The leading multiplier there (a fold: NaN, not evaluated at the turning point). [-]
    test : float
        |μ| − 1 of that multiplier at the located solution (a fold: NaN). [-]
    solution : Solution or None
        The located solution (None for a fold).
    """

    kind: str
    p: float
    multiplier: complex
    test: float
    solution: Solution | None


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
            out.append(Bifurcation("fold", fold[0], complex(np.nan), np.nan, None))
            continue
        used = fourier_basis(h, max(a.samples, b.samples))
        sol = locate(problem, used, a, b, lambda s: abs(leading(s)) - 1.0, tol)
        _, mu = stability(problem, fourier_basis(h, sol.samples), sol)
        sol.stable, sol.multipliers = bool(np.all(np.abs(mu) <= 1 + 1e-6)), mu
        z = complex(mu[int(np.argmax(np.abs(mu)))])
        out.append(Bifurcation(bifurcation_kind(mu), sol.p, z, abs(z) - 1.0, sol))
    return out
