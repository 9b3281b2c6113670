"""A harmonic balance sweep at given engine speeds: the continuation's branch on a speed grid.

The arclength continuation places its points where the branch needs them: closer where the
response grows fast or bends (turning points), so a sweep asked for about N points returns more.
:func:`on_grid` gives the branch at exactly the speeds asked for instead: each speed is solved
by Newton at that speed, started from the branch between its two neighbouring points, once on
every stretch of the branch that crosses it (between turning points a speed has a solution per
branch). The continuation's own points beyond the grid are its refinement points.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from torsionkit.errors import NumericalError
from torsionkit.nonlinear.harmonic.basis import basis
from torsionkit.nonlinear.harmonic.drivetrain import RPM, HBResult
from torsionkit.nonlinear.harmonic.solve import Branch, solve
from torsionkit.toolkit.wording import speeds_in_rpm


@dataclass(frozen=True)
class GridSweep:
    """A sweep on a speed grid and what the continuation added.

    Parameters
    ----------
    result : HBResult
        The branch at the grid's speeds (every crossing of each speed, in arclength order).
    speeds : ndarray
        The grid. [rad/s]
    refinement_points : int
        Points the continuation solved besides those on the grid (where the branch bends or the
        response changes fast). [-]
    missed : list of float
        Grid speeds without a solution (in a gap of the sweep, or Newton failed there). [rad/s]
    """

    result: HBResult
    speeds: NDArray
    refinement_points: int
    missed: list[float]


def on_grid(
    sweep: HBResult,
    speeds,
    *,
    stability: bool = True,
    stability_method: str = "monodromy",
    tol: float = 1e-8,
    aft_tol: float = 1e-5,
) -> GridSweep:
    """Return the sweep's branch at ``speeds`` [rad/s] (each crossing), see the module docstring.

    Parameters
    ----------
    sweep : HBResult
        A continuation sweep (:meth:`DrivetrainHB.sweep`) over the grid's range.
    speeds : array_like
        Engine speeds. [rad/s]
    stability : bool
        The Floquet multipliers of every grid point, by ``stability_method`` (see
        :meth:`DrivetrainHB.floquet`).
    tol, aft_tol : float
        Newton tolerance and the AFT doubling criterion, relative to the forcing. [-]
    """
    hb = sweep.hb
    problem = hb.problem()
    grid = np.sort(np.asarray(speeds, dtype=float))
    branch = sweep.branch
    solutions = branch.solutions
    found = []
    hit = np.zeros(len(grid), dtype=bool)
    failures = list(branch.failures)
    for k, (a, b) in enumerate(itertools.pairwise(solutions)):
        lo, hi = sorted((a.p, b.p))
        if any(lo <= g0 and g1 <= hi for g0, g1 in sweep.gaps):
            continue  # the two points lie on either side of a gap
        last = k == len(solutions) - 2
        inside = (grid >= lo) & ((grid < hi) | (last & (grid <= hi)))
        if k == 0:
            inside |= grid == a.p
        for j in np.flatnonzero(inside):
            speed = float(grid[j])
            s = (speed - a.p) / (b.p - a.p) if b.p != a.p else 0.0
            samples = max(a.samples, b.samples)
            try:
                sol, bas = solve(
                    problem,
                    basis(hb.harmonics, samples),
                    a.y + s * (b.y - a.y),
                    speed,
                    tol,
                    aft_tol,
                )
            except NumericalError as exc:
                (why,) = speeds_in_rpm([str(exc)])
                failures.append(f"{speed / RPM:.1f} rpm (on the grid): {why}")
                continue
            if stability:
                sol.set_stability(hb.floquet(sol, bas, stability_method, 4, problem))
            found.append(sol)
            hit[j] = True
    if not found:
        raise NumericalError(
            f"harmonic balance: no solution at any of the {len(grid)} speeds "
            f"{grid[0] / RPM:.0f}-{grid[-1] / RPM:.0f} rpm"
        )
    samples = max(s.samples for s in found)
    on = Branch(found, basis(hb.harmonics, samples), list(branch.folds), failures)
    result = HBResult(hb, on, gaps=sweep.gaps)
    extra = max(len(solutions) - len(found), 0)
    return GridSweep(result, grid, extra, [float(g) for g in grid[~hit]])
