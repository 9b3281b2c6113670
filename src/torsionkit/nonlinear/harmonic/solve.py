"""Harmonic balance problems, Newton's method and pseudo-arclength continuation.

A problem has m coordinates u with a linear dynamic stiffness Z(kω) per harmonic (complex m × m;
from M, C, K or from a condensed linear structure), element-wise nonlinear laws f(u, u̇) and a
forcing; its residual in real Fourier coefficients is R(U, ω) = Z·U + F_nl(U) − F_ext(ω). The
parameter of the continuation is a scalar p (the base frequency, or the engine speed of which the
base frequency and the forcing are functions).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import lapack

from torsionkit.errors import ConfigurationError, NumericalError, TorsionkitError
from torsionkit.nonlinear.harmonic.basis import FourierBasis, aft

# The corrector holds p fixed where the unit tangent's p component (scaled) is at least this
# (the branch within 60° of the p axis), else it corrects on the arclength hyperplane.
STEEP = 0.5
# A chord iteration that reduces the residual by less than this factor is followed by a Newton
# step (the Jacobian renewed at the iterate).
CHORD_CONTRACTION = 0.25
# Problems of at most this many unknowns are corrected by Newton (the last point's factors for
# the first step only): their Jacobian and its factors cost about what a residual does.
CHORD_SIZE = 64
# Corrections in at most this many iterations grow the next step; more than HARD_CORRECTION
# reject the step (it may have jumped to another branch).
EASY_CORRECTION = 5
HARD_CORRECTION = 10
# The last step is cut to end at p_end where the tangent's p component is at least this.
END_SLOPE = 0.05
# Points after a stall that doubled the samples before they may be halved again.
HOLD_SAMPLES = 10
_getrf, _getrs = lapack.dgetrf, lapack.dgetrs


@dataclass
class HarmonicProblem:
    """A harmonic balance problem in m coordinates u(t).

    The equations of motion and the residual's sign convention: the laws are restoring forces
    on the left-hand side with the linear structure,

        M·ü + C·u̇ + K·u + Gᵀ·f(G·u, G·u̇) = f_ext(t),

    and in real Fourier coefficients (:class:`~torsionkit.nonlinear.harmonic.basis.FourierBasis`)
    the residual is R(U, p) = Z·U + F_nl(U) − F_ext(p): Z(kω) the dynamic stiffness of each
    harmonic (K − (kω)²·M + i·kω·C for a second-order structure), F_nl the coefficients of
    Gᵀ·f by the AFT. A solution has R = 0.

    Parameters
    ----------
    m : int
        Number of coordinates.
    stiffness : callable
        ``stiffness(p, k) -> (Z, dZ/dp)``: complex m × m dynamic stiffness of harmonic k ≥ 0 at
        parameter p, and its derivative. :class:`second_order` (constant M, C, K) also gives
        the mass and damping the stability needs: they are then not given again.
    law : callable
        ``law(x, v) -> (f, df/dx, df/dv)`` on the q force channels x = G·u, v = G·u̇ sampled
        over the period, arrays (q, N) [the coordinates' units, per second for v]; f (q, N)
        the channels' forces. The derivatives are (q, N) where channel a's force depends on
        channel a alone, or full blocks (q, q, N), ∂f_a/∂x_b, where it depends on several.
        With ``phased`` the law is ``law(x, v, tau)``: also of the phase τ = ωt of the samples
        (N,) [rad], uniform over [0, 2π) (explicitly time-dependent terms: a parametric
        stiffness, a force of the phase).
    forcing : callable
        ``forcing(p, basis) -> (F, dF/dp)``: coefficients (m, 2H+1) of the external force.
    omega : callable
        ``omega(p) -> (ω, dω/dp)``: base angular frequency at parameter p [rad/s].
    mass, damping : ndarray, optional
        M and C when Z(s) = K + s·C + s²·M with constant matrices (enables the stability by the
        monodromy and by Hill's method); taken from a :class:`second_order` stiffness when not
        given, and checked against it when given (a ConfigurationError if they differ).
    law_at : callable, optional
        ``law_at(p) -> law`` when the laws depend on the parameter (replaces ``law``).
    stiffness_all : callable, optional
        ``stiffness_all(p) -> (Z, dZ/dp)`` of all harmonics 0…H at once, shape (H+1, m, m).
    directions : ndarray, optional
        G (q, m): each force channel as a combination of the coordinates (a law on x1 − x2:
        the row [1, −1]); its force acts on the coordinates through Gᵀ. Default the identity
        (q = m: channel e is coordinate e).
    phased : bool
        Whether the law takes the samples' phase τ as a third argument (default False).
    """

    m: int
    stiffness: object
    law: object
    forcing: object
    omega: object
    mass: NDArray | None = None
    damping: NDArray | None = None
    law_at: object = None
    stiffness_all: object = None
    directions: NDArray | None = None
    phased: bool = False
    _memo: dict = field(default_factory=dict, repr=False)
    _derivatives: tuple | None = field(default=None, repr=False)  # of the last Jacobian
    _jacobian: tuple | None = field(default=None, repr=False)  # the last Jacobian, with its R

    def __post_init__(self):
        if isinstance(self.stiffness, second_order):
            for name in ("mass", "damping"):
                own = getattr(self.stiffness, name)
                given = getattr(self, name)
                if given is None:
                    setattr(self, name, own)
                elif np.shape(given) != own.shape or not np.allclose(
                    np.atleast_2d(given), own, rtol=1e-12, atol=0.0
                ):
                    raise ConfigurationError(
                        f"HarmonicProblem: the {name} given differs from the second-order "
                        f"stiffness's (give it once, in second_order)"
                    )
        if self.directions is not None:
            g = np.atleast_2d(np.asarray(self.directions, float))
            if g.shape[1] != self.m:
                raise ConfigurationError(
                    f"HarmonicProblem: directions must have {self.m} columns (got {g.shape})"
                )
            self.directions = g

    def _cached(self, key, make):
        """Memoize per-parameter quantities (the corrector revisits each p several times)."""
        if key not in self._memo:
            if len(self._memo) > 64:
                self._memo.clear()
            self._memo[key] = make()
        return self._memo[key]

    def law_for(self, p: float):
        """Return the nonlinear law at parameter ``p``."""
        law = self.law if self.law_at is None else self.law_at(p)
        return functools.partial(_with_phase, law) if self.phased else law

    def linear_operator(self, basis: FourierBasis, p: float) -> tuple[NDArray, NDArray]:
        """Real-coefficient matrices of Z and dZ/dp, shape (m·(2H+1),)·2, index e·(2H+1) + j."""
        return self._cached(("Z", basis.harmonics, p), lambda: self._linear_operator(basis, p))

    def external_force(self, basis: FourierBasis, p: float) -> tuple[NDArray, NDArray]:
        """Return the forcing coefficients and their p-derivative at ``p`` (memoized)."""
        return self._cached(("F", basis.harmonics, p), lambda: self.forcing(p, basis))

    def _linear_operator(self, basis: FourierBasis, p: float) -> tuple[NDArray, NDArray]:
        size, m, h = basis.size, self.m, basis.harmonics
        if self.stiffness_all is not None or hasattr(self.stiffness, "all"):
            if self.stiffness_all is not None:
                z, dz = self.stiffness_all(p)
            else:
                z, dz = self.stiffness.all(p, h)
            z, dz = np.asarray(z)[: h + 1], np.asarray(dz)[: h + 1]
        else:
            pairs = [self.stiffness(p, k) for k in range(h + 1)]
            z = np.array([np.atleast_2d(a) for a, _ in pairs]).reshape(h + 1, m, m)
            dz = np.array([np.atleast_2d(b) for _, b in pairs]).reshape(h + 1, m, m)
        out = []
        where = _operator_places(m, h)
        for mat in (z, dz):
            re, im = mat[1:].real.ravel(), mat[1:].imag.ravel()
            big = np.zeros(m * size * m * size)
            big[where] = np.concatenate([mat[0].real.ravel(), re, im, -im, re])
            out.append(big.reshape(m * size, m * size))
        return out[0], out[1]

    def derivatives_at(self, basis: FourierBasis, y: NDArray, p: float):
        """Return the last Jacobian's law derivatives (∂f/∂x, ∂f/∂v), (m, N) each, if at ``y``.

        None unless the last Jacobian was formed at exactly these coefficients, parameter and
        samples (the stability of a continuation point reuses its last Jacobian's samples).
        """
        last = self._derivatives
        if last is None or last[0] != basis.samples or last[1] != p:
            return None
        if not np.array_equal(last[2], np.ravel(y)):
            return None
        return last[3], last[4]

    def residual(self, basis: FourierBasis, y: NDArray, p: float, jacobian: bool = True):
        """Residual R (flat), and if asked dR/dU and dR/dp, at coefficients y (flat) and p.

        The last Jacobian is kept: asked again at the same coefficients, parameter and basis
        (a corrector's converged iterate, then the point's linearization), it is not formed
        again (copies are returned).
        """
        if jacobian:
            last = self._jacobian
            if (
                last is not None
                and last[0] == (basis.harmonics, basis.samples, p)
                and np.array_equal(last[1], y)
            ):
                return last[2].copy(), last[3].copy(), last[4].copy()
            out = self._residual(basis, y, p, True)
            self._jacobian = ((basis.harmonics, basis.samples, p), np.array(y), *out)
            return out[0].copy(), out[1].copy(), out[2].copy()
        return self._residual(basis, y, p, False)

    def _residual(self, basis: FourierBasis, y: NDArray, p: float, jacobian: bool):
        size = basis.size
        u = y.reshape(self.m, size)
        w, dw = self.omega(p)
        z, dz = self.linear_operator(basis, p)
        fext, dfext = self.external_force(basis, p)
        if not jacobian:
            fnl = self.nonlinear_force(basis, u, w, p)
            return z @ y + fnl.ravel() - np.asarray(fext).ravel()
        fnl, jnl, rate = self._nonlinear(basis, u, w, p)
        r = z @ y + fnl.ravel() - np.asarray(fext).ravel()
        jac = z + jnl
        dr_dp = dz @ y - np.asarray(dfext).ravel()
        if rate is not None:
            dr_dp += dw * (rate @ (u @ basis.derivative.T).ravel())
        return r, jac, dr_dp

    def nonlinear_force(self, basis: FourierBasis, u: NDArray, w: float, p: float) -> NDArray:
        """Coefficients (m, 2H+1) of Gᵀ·f at coefficients ``u`` (m, 2H+1), ω = ``w`` [rad/s]."""
        g = self.directions
        forces, _, _, _ = aft(basis, self.law_for(p), u if g is None else g @ u, w, False)
        return forces if g is None else g.T @ forces

    def rate_jacobian(self, basis: FourierBasis, u: NDArray, p: float) -> NDArray:
        """∂F_nl/∂U̇: the Jacobian of the nonlinear force's coefficients by those of the rates.

        (m·(2H+1))², index e·(2H+1) + j; F_nl's Jacobian by U is its part through x plus this
        times ω·D. [force / (coordinate/s)]
        """
        w, _ = self.omega(p)
        rate = self._nonlinear(basis, np.atleast_2d(u), w, p, memo=False)[2]
        return np.zeros((u.size, u.size)) if rate is None else rate

    def _nonlinear(self, basis: FourierBasis, u: NDArray, w: float, p: float, memo=True):
        """F_nl (m, 2H+1), dF_nl/dU and ∂F_nl/∂U̇ (None: no rate dependence), flat squares."""
        size, m = basis.size, self.m
        g = self.directions
        law = self.law_for(p)
        seen = []

        def watched(x, v):
            out = law(x, v)
            seen.append(out)
            return out

        xq = u if g is None else g @ u
        q = xq.shape[0]
        forces, jx, jv, _ = _aft_blocks(basis, watched, xq, w)
        _, dfx, dfv = seen[0]
        if memo:
            self._derivatives = (basis.samples, p, u.ravel().copy(), np.array(dfx), np.array(dfv))
        d = basis.derivative
        if g is None and jx.ndim == 3:  # per coordinate: the blocks on the diagonal
            jac = np.zeros((m * size, m * size))
            rate = None if jv is None else np.zeros_like(jac)
            for e in range(m):
                sl = slice(e * size, (e + 1) * size)
                if jv is not None:
                    jac[sl, sl] = jx[e] + w * jv[e] @ d
                    rate[sl, sl] = jv[e]
                else:  # no rate dependence: the same sums without their zero terms
                    jac[sl, sl] = jx[e]
            return forces, jac, rate
        jq = _block_matrix(jx, q, size)
        rq = None if jv is None else _block_matrix(jv, q, size)
        if rq is not None:
            jq = jq + w * rq @ np.kron(np.eye(q), d)
        if g is None:
            return forces, jq, rq
        gk = np.kron(g, np.eye(size))
        return g.T @ forces, gk.T @ jq @ gk, None if rq is None else gk.T @ rq @ gk


def _with_phase(law, x: NDArray, v: NDArray):
    """Evaluate a phased law at samples (q, N): its phase τ_n = 2π·n/N the third argument."""
    n = np.shape(x)[-1]
    return law(x, v, 2 * math.pi * np.arange(n) / n)


def _aft_blocks(basis: FourierBasis, law, x: NDArray, w: float):
    """Evaluate channel laws by AFT, with per-channel (q, N) or full (q, q, N) derivatives.

    Returns the forces (q, 2H+1) and the Jacobian blocks through x and v: (q, 2H+1, 2H+1) per
    channel or (q, q, 2H+1, 2H+1) full; the v blocks None where the law has no rate term.
    """
    d = basis.derivative
    q = x.shape[0]
    both = basis.to_time(np.concatenate([x, x @ d.T]))
    f, dfx, dfv = law(both[:q], w * both[q:])
    dfx, dfv = np.asarray(dfx, float), np.asarray(dfv, float)
    if dfx.shape not in ((q, basis.samples), (q, q, basis.samples)) or dfv.shape != dfx.shape:
        raise ConfigurationError(
            f"law derivatives must be ({q}, N) or ({q}, {q}, N) alike (got {dfx.shape} and "
            f"{dfv.shape})"
        )
    forces = basis.from_time(f)
    jx = basis.multiplication(dfx)
    jv = basis.multiplication(dfv) if np.any(dfv) else None
    return forces, jx, jv, None


def _block_matrix(blocks: NDArray, q: int, size: int) -> NDArray:
    """(q·size)² matrix of per-channel blocks (q, size, size) or full blocks (q, q, size, size)."""
    if blocks.ndim == 3:
        out = np.zeros((q * size, q * size))
        for a in range(q):
            out[a * size : (a + 1) * size, a * size : (a + 1) * size] = blocks[a]
        return out
    return blocks.transpose(0, 2, 1, 3).reshape(q * size, q * size)


@functools.lru_cache(maxsize=32)
def _operator_places(m: int, h: int) -> NDArray:
    """Flat places in the real operator (m·(2H+1))² of Re Z_0, Re Z_j, Im Z_j, −Im Z_j, Re Z_j.

    In that order, each over (j, e, f) in C order: the cos-cos, cos-sin, sin-cos and sin-sin
    entries of harmonic j between coordinates e and f.
    """
    size = 2 * h + 1
    e, f = np.meshgrid(np.arange(m), np.arange(m), indexing="ij")
    k = np.arange(h)[:, None, None]
    ia, ib = 2 * k + 1, 2 * k + 2

    def place(row, col):
        return (((e * size + row) * m + f) * size + col).ravel()

    zero = np.zeros((1, 1, 1), int)
    return np.concatenate(
        [place(zero, zero), place(ia, ia), place(ia, ib), place(ib, ia), place(ib, ib)]
    )


@dataclass
class Solution:
    """One harmonic balance solution.

    Parameters
    ----------
    p : float
        Continuation parameter.
    omega : float
        Base angular frequency. [rad/s]
    y : ndarray
        Coefficients, shape (m, 2H+1).
    residual : float
        Final residual norm (relative to the forcing's).
    iterations : int
        Newton iterations.
    samples : int
        AFT samples per period used.
    stable : bool or None
        Stability (None: not computed).
    multipliers : ndarray
        Floquet multipliers (empty: not computed).
    stability_method : str
        The method that gave the multipliers (``"hill"``, ``"monodromy"``; empty: not computed
        or not said); ``stability_fallback``: why Hill's selection was set aside for the
        monodromy (empty where it was not).
    """

    p: float
    omega: float
    y: NDArray
    residual: float
    iterations: int
    samples: int
    stable: bool | None = None
    multipliers: NDArray = field(default_factory=lambda: np.zeros(0, complex))
    stability_method: str = ""
    stability_fallback: str = ""

    def set_stability(self, result) -> None:
        """Hold a stability result ``(stable, multipliers)`` at this point.

        With the method and the fallback where the result says them (a
        :class:`~torsionkit.nonlinear.harmonic.stability.Stability`); else they are empty.
        """
        stable, mu = result
        self.stable, self.multipliers = bool(stable), np.asarray(mu)
        self.stability_method = getattr(result, "method", "")
        self.stability_fallback = getattr(result, "fallback", "")


def newton(
    problem: HarmonicProblem,
    basis: FourierBasis,
    y0: NDArray,
    p: float,
    tol: float = 1e-9,
    max_iter: int = 40,
) -> tuple[NDArray, float, int]:
    """Solve R(y, p) = 0 for y at fixed p; damped Newton with backtracking on ‖R‖.

    Returns (y, relative residual, iterations); raises NumericalError when it does not converge.
    """
    scale = _force_scale(problem, basis, p)
    y = np.array(y0, float).ravel()
    r, jac, _ = problem.residual(basis, y, p)
    norm = _norm(r)
    for it in range(1, max_iter + 1):
        if norm <= tol * scale:
            return y, norm / scale, it - 1
        try:
            step = np.linalg.solve(jac, -r)
        except np.linalg.LinAlgError:
            raise NumericalError(
                f"harmonic balance at p = {p:.6g}: singular Jacobian (residual {norm / scale:.1e})"
            ) from None
        alpha = 1.0
        while alpha > 1e-4:
            trial = y + alpha * step
            r_new = problem.residual(basis, trial, p, jacobian=False)
            if _norm(r_new) < (1 - 1e-4 * alpha) * norm or alpha < 2e-4:
                break
            alpha *= 0.5
        y = trial
        r, jac, _ = problem.residual(basis, y, p)
        norm = _norm(r)
    if norm <= tol * scale:
        return y, norm / scale, max_iter
    raise NumericalError(
        f"harmonic balance at p = {p:.6g}: Newton did not converge in {max_iter} iterations "
        f"(relative residual {norm / scale:.1e}; tried damped steps down to 1e-4)"
    )


def _force_scale(problem: HarmonicProblem, basis: FourierBasis, p: float) -> float:
    def scale():
        f, _ = problem.external_force(basis, p)
        return max(float(np.linalg.norm(f)), 1e-300)

    return problem._cached(("|F|", basis.harmonics, p), scale)


def aft_converged(
    problem: HarmonicProblem, basis: FourierBasis, y: NDArray, p: float, tol: float
) -> bool:
    """Whether doubling the AFT samples leaves the residual of ``y`` within ``tol`` (relative)."""
    r = problem.residual(basis.doubled(), y, p, jacobian=False)
    return bool(_norm(r) <= tol * _force_scale(problem, basis, p))


def solve(
    problem: HarmonicProblem,
    basis: FourierBasis,
    y0: NDArray,
    p: float,
    tol: float = 1e-9,
    aft_tol: float | None = 1e-6,
    max_samples: int = 1 << 15,
) -> tuple[Solution, FourierBasis]:
    """Newton at fixed p, doubling the AFT samples until doubling no longer changes the result.

    ``aft_tol`` None holds the basis's samples (no AFT check). Raises NumericalError where the
    check asks for more than ``max_samples``. Returns the solution and the basis it was
    accepted with.
    """
    y, res, it = newton(problem, basis, y0, p, tol)
    while aft_tol is not None and not aft_converged(problem, basis, y, p, aft_tol):
        if basis.samples * 2 > max_samples:
            raise NumericalError(
                f"harmonic balance at p = {p:.6g}: the AFT does not converge up to "
                f"{max_samples} samples per period"
            )
        basis = basis.doubled()
        y, res, it2 = newton(problem, basis, y, p, tol)
        it += it2
    w, _ = problem.omega(p)
    return Solution(p, w, y.reshape(problem.m, basis.size), res, it, basis.samples), basis


@dataclass
class Branch:
    """A continuation branch: solutions in order of arclength, with what happened on the way.

    Parameters
    ----------
    solutions : list of Solution
        Converged points.
    basis : FourierBasis
        The basis of the last point (samples may have grown along the branch).
    folds : list of float
        Parameter values at turning points (sign change of dp/ds), interpolated.
    failures : list of str
        Every step not accepted as predicted, where and why: corrector failures, steps
        rejected (a hard correction, a point far from its prediction, a tangent turned) and
        retried smaller, stalls retried with more samples, and where the continuation stopped.
    capped : list of float
        Parameters of the points accepted at the ``max_samples`` cap although the AFT check
        asked for more samples (their residual at twice the samples exceeds ``aft_tol``).
    """

    solutions: list[Solution]
    basis: FourierBasis
    folds: list[float] = field(default_factory=list)
    failures: list[str] = field(default_factory=list)
    capped: list[float] = field(default_factory=list)

    @property
    def p(self) -> NDArray:
        """Continuation parameter per point."""
        return np.array([s.p for s in self.solutions])

    def coefficients(self) -> NDArray:
        """Coefficients per point, shape (points, m, 2H+1)."""
        return np.array([s.y for s in self.solutions])

    def stability_methods(self) -> str:
        """Which method gave the multipliers, e.g. ``"hill (fallback: monodromy at 3 points)"``."""
        return stability_summary(self.solutions)


def stability_summary(solutions) -> str:
    """Return the methods that gave the solutions' multipliers in a phrase (empty: none said)."""
    methods = [s.stability_method for s in solutions if s.stability_method]
    fallbacks = sum(1 for s in solutions if s.stability_fallback)
    if not methods:
        return ""
    if fallbacks:
        return f"hill (fallback: monodromy at {fallbacks} point{'s' * (fallbacks != 1)})"
    return methods[0]


def continuation(
    problem: HarmonicProblem,
    basis: FourierBasis,
    y0: NDArray,
    p0: float,
    p_end: float,
    step: float,
    *,
    max_points: int = 2000,
    min_step: float | None = None,
    max_step: float | None = None,
    tol: float = 1e-9,
    aft_tol: float | None = 1e-6,
    p_scale: float | None = None,
    y_scale: float | None = None,
    stability=None,
    callback=None,
    max_samples: int = 1 << 14,
) -> Branch:
    """Pseudo-arclength continuation from (y0, p0) towards p_end; passes turning points.

    The first point is solved by Newton at p0. Each step predicts along the tangent of
    [dR/dy, dR/dp] (unit length in the scaled variables (y, p/p_scale)), to second order with
    the curvature from the last two tangents, and corrects at the predicted p where the branch
    runs within 60° of the p axis, else (near turning points) on the hyperplane orthogonal to
    the tangent. The corrector is a chord method on the last point's factors, with a Newton step
    whenever an iteration reduces the residual by less than :data:`CHORD_CONTRACTION` (Newton
    throughout for problems of at most :data:`CHORD_SIZE` unknowns). The step grows after easy
    corrections and is halved after hard or failed ones; the last one ends at p_end. A failed
    corrector or a rejected step is recorded (``Branch.failures``) and the step is retried
    smaller; below ``min_step`` the continuation stops with that failure recorded.

    The AFT samples N: a point is accepted when doubling N changes its residual by at most
    ``aft_tol`` (relative to the forcing's norm); N is doubled where a point needs it, never
    beyond ``max_samples`` (a point the check would take further is accepted at the cap and its
    parameter recorded in ``Branch.capped``), and halved again where the branch no longer needs
    it (not below the initial basis's). ``aft_tol=None`` is the fixed-N mode: every point at the
    initial basis's N, no check.

    Parameters
    ----------
    step : float
        Initial arclength step, in units of the scaled variables.
    p_scale : float, optional
        Scale of p in the arclength (default |p_end − p0|).
    y_scale : float, optional
        Scale of the coefficients in the arclength (default the norm of the first solution).
    stability : callable, optional
        ``stability(problem, basis, solution) -> (stable, multipliers)`` evaluated per point.
    callback : callable, optional
        Called with each accepted Solution.
    max_samples : int
        Most AFT samples per period (doubled on stalls and by the AFT check), a hard cap.
    """
    direction = 1.0 if p_end >= p0 else -1.0
    floor = basis.samples  # the samples the branch may come back down to
    if basis.samples > max_samples:
        raise ConfigurationError(
            f"continuation: the basis's {basis.samples} samples exceed max_samples {max_samples}"
        )
    first, basis = solve(problem, basis, y0, p0, tol, aft_tol, max_samples)
    y = first.y.ravel()
    scale_y = y_scale or max(float(np.linalg.norm(y)), 1e-12)
    p_scale = p_scale or abs(p_end - p0) / 1.0
    min_step = min_step or step * 1e-4
    max_step = max_step or step * 5
    branch = Branch([first], basis)
    _finish(problem, branch.basis, first, stability, callback)
    scales = (scale_y, p_scale)
    frame = _Frame.at(problem, branch.basis, y, p0, scales, None, direction)
    p = p0
    h = step
    bend = None
    hold = 0  # points to go before it may (after a stall that doubled them)
    last_turn = 0.0  # the tangent's turn at the last step rejected for it [rad]
    while len(branch.solutions) < max_points:
        if (p - p_end) * direction >= 0:
            break
        z0 = np.append(y / scale_y, p / p_scale)
        run = h
        t_p = frame.tangent[-1]
        if abs(t_p) >= END_SLOPE and (p + h * t_p * p_scale - p_end) * direction > 0:
            run = (p_end - p) / p_scale / t_p  # the last step ends at p_end
        zp = z0 + run * frame.tangent
        if bend is not None:
            zp += 0.5 * run * run * bend  # second order: the curvature from the last two tangents
        if run < h:
            zp[-1] = p_end / p_scale
            ok, z, it, why = _end(problem, branch.basis, zp, frame, scales, tol)
        else:
            ok, z, it, why = _correct(problem, branch.basis, zp, frame, scales, tol)
        more = aft_tol is not None and 2 * branch.basis.samples <= max_samples
        if not ok and why.startswith("stalled") and more:
            # Newton stalls at a small residual when the samples resolve a kink or a sharp
            # friction transition too coarsely: retry the step with twice the samples.
            branch.failures.append(
                f"p = {zp[-1] * p_scale:.6g}, step {h:.2e}: {why}; retried with "
                f"{2 * branch.basis.samples} samples"
            )
            branch.basis = branch.basis.doubled()
            bend = None
            hold = HOLD_SAMPLES
            frame = _Frame.at(problem, branch.basis, y, p, scales, frame.tangent, direction)
            continue
        if not ok:
            branch.failures.append(f"p = {zp[-1] * p_scale:.6g}, step {h:.2e}: {why}")
            h *= 0.5
            if h < min_step:
                branch.failures.append(f"stopped: step below {min_step:.1e} at p = {p:.6g}")
                break
            continue
        y_new, p_new = z[:-1] * scale_y, (p_end if run < h else z[-1] * p_scale)
        new = _Frame.at(problem, branch.basis, y_new, p_new, scales, frame.tangent, direction)
        # Reject steps that cut a corner: a hard correction, a corrected point far from the
        # prediction or a tangent turned by more than 20° (the branch may have been switched).
        # A turn that does not shrink with the step (by less than a third on halving) is a
        # corner of the branch itself, as the sampled AFT has where a sample crosses a kink of
        # a law: it is passed, not cut ever smaller.
        far = _norm(z - zp) > 0.5 * h
        turn = math.acos(max(-1.0, min(1.0, float(new.tangent @ frame.tangent))))
        turned = turn > math.radians(20.0)
        corner = turned and not far and it <= HARD_CORRECTION and 0 < last_turn < 1.5 * turn
        if (it > HARD_CORRECTION or far or turned) and h > min_step and not corner:
            why = (
                f"a hard correction ({it} iterations)"
                if it > HARD_CORRECTION
                else "the point far from its prediction"
                if far
                else f"the tangent turned by {math.degrees(turn):.0f}°"
            )
            branch.failures.append(f"p = {p_new:.6g}, step {h:.2e}: rejected, {why}; halved")
            last_turn = turn if turned else 0.0
            h *= 0.5
            continue
        if corner:
            branch.failures.append(
                f"p = {p_new:.6g}, step {h:.2e}: the tangent turned by {math.degrees(turn):.0f}° "
                "at half the step too: a corner of the branch, passed"
            )
        last_turn = 0.0
        basis_now = branch.basis
        if aft_tol is not None and not aft_converged(problem, basis_now, y_new, p_new, aft_tol):
            try:
                while not aft_converged(problem, basis_now, y_new, p_new, aft_tol):
                    if 2 * basis_now.samples > max_samples:
                        branch.capped.append(p_new)
                        break
                    basis_now = basis_now.doubled()
                    y_new, _, _ = newton(problem, basis_now, y_new, p_new, tol)
            except NumericalError as exc:
                # Not solved with the samples the AFT check asks for: the step is retried
                # smaller with them.
                branch.failures.append(
                    f"p = {p_new:.6g}, step {h:.2e}: with {basis_now.samples} AFT samples: {exc}"
                )
                branch.basis = basis_now
                hold = HOLD_SAMPLES
                bend = None
                frame = _Frame.at(problem, basis_now, y, p, scales, frame.tangent, direction)
                h *= 0.5
                if h < min_step:
                    branch.failures.append(f"stopped: step below {min_step:.1e} at p = {p:.6g}")
                    break
                continue
            new = _Frame.at(problem, basis_now, y_new, p_new, scales, frame.tangent, direction)
        branch.basis = basis_now
        hold -= 1
        if aft_tol is not None and basis_now.samples > floor and hold <= 0:
            # Fewer samples where the branch no longer needs them: the next point at half the
            # samples when they too reproduce this one's residual within half the criterion.
            half = basis_now.halved()
            r_half = problem.residual(half, y_new, p_new, jacobian=False)
            if _norm(r_half) <= 0.5 * aft_tol * _force_scale(problem, half, p_new):
                branch.basis = half
        if new.tangent[-1] * frame.tangent[-1] < 0:  # dp/ds changed sign: a turning point
            fold = _interpolate_fold(p, p_new, frame.tangent[-1], new.tangent[-1])
            # Near a sharp turn dp/ds hovers about zero and may flip back and forth; two flips
            # at the same parameter (1e-4 relative) cancel, an odd number is one turning point.
            if branch.folds and abs(fold - branch.folds[-1]) <= 1e-4 * max(abs(fold), 1e-12):
                branch.folds.pop()
            else:
                branch.folds.append(fold)
        w, _ = problem.omega(p_new)
        res = new.residual / _force_scale(problem, basis_now, p_new)
        sol = Solution(
            p_new, w, y_new.reshape(problem.m, basis_now.size), res, it, basis_now.samples
        )
        _finish(problem, basis_now, sol, stability, callback)
        branch.solutions.append(sol)
        arc = _norm(z - z0)
        bend = (new.tangent - frame.tangent) / arc if arc > 0 else None
        y, p, frame = y_new, p_new, new
        if run < h:
            break  # the step that ended at p_end
        h = min(h * 1.5, max_step) if it <= EASY_CORRECTION else h
    return branch


def _finish(problem, basis, sol, stability, callback) -> None:
    if stability is not None:
        sol.set_stability(stability(problem, basis, sol))
    if callback is not None:
        callback(sol)


def _interpolate_fold(p0, p1, t0, t1) -> float:
    s = t0 / (t0 - t1)
    return float(p0 + s * (p1 - p0))


@dataclass
class _Frame:
    """The linearization at an accepted point: its unit tangent and the corrector's matrix.

    ``fixed``: the corrector holds p at its prediction and ``lu`` factors J = dR/dy; else ``lu``
    factors the bordered matrix [[J·s_y, dR/dp·s_p], [tangent]] of the scaled variables.
    """

    tangent: NDArray
    fixed: bool
    lu: tuple
    residual: float  # ‖R‖ at the point

    @classmethod
    def at(cls, problem, basis, y, p, scales, previous, direction) -> _Frame:
        """Linearize at (y, p): the tangent oriented along ``previous`` (or ``direction``)."""
        scale_y, p_scale = scales
        r, jac, drdp = problem.residual(basis, y, p)
        tangent, lu = None, None
        if previous is None or abs(previous[-1]) >= STEEP:
            # Along p: t ∝ [−J⁻¹·dR/dp·s_p/s_y, 1], from the factors the corrector uses.
            lu = _factor(jac)
            if lu is not None:
                w = _lu_solve(lu, drdp) * (p_scale / scale_y)
                if np.all(np.isfinite(w)):
                    tangent = np.append(-w, 1.0)
        if tangent is None:
            # Null vector of [J, dR/dp] in scaled variables with the previous tangent's row.
            guess = previous if previous is not None else np.append(np.zeros(len(y)), direction)
            full = _bordered(jac, drdp, scales, guess)
            rhs = np.zeros(full.shape[0])
            rhs[-1] = 1.0
            try:
                tangent = np.linalg.solve(full, rhs)
            except np.linalg.LinAlgError:
                tangent = np.linalg.lstsq(full, rhs, rcond=None)[0]
        tangent /= _norm(tangent)
        reference = previous if previous is not None else np.append(np.zeros(len(y)), direction)
        if tangent @ reference < 0:
            tangent = -tangent
        fixed = abs(tangent[-1]) >= STEEP and lu is not None
        if not fixed:
            lu = _factor(_bordered(jac, drdp, scales, tangent))
        return cls(tangent, fixed, lu, _norm(r))


def _bordered(jac: NDArray, drdp: NDArray, scales, row: NDArray) -> NDArray:
    """Return [[J·s_y, dR/dp·s_p], [row]]: the Jacobian of the scaled variables, bordered."""
    scale_y, p_scale = scales
    n = jac.shape[0]
    out = np.empty((n + 1, n + 1))
    np.multiply(jac, scale_y, out=out[:n, :n])
    np.multiply(drdp, p_scale, out=out[:n, n])
    out[n] = row
    return out


def _factor(matrix: NDArray):
    """Return the LU factors of ``matrix`` (LAPACK's getrf), or None where it is singular."""
    lu, piv, info = _getrf(matrix)
    if info != 0:  # > 0: an exactly zero pivot
        return None
    return (lu, piv) if np.all(np.isfinite(lu)) and np.all(np.diag(lu) != 0) else None


def _norm(v: NDArray) -> float:
    """‖v‖ of a 1-D real vector: √(v·v), as numpy's norm forms it."""
    return math.sqrt(v @ v)


def _lu_solve(lu, b: NDArray) -> NDArray:
    """Solve with the factors of :func:`_factor` (LAPACK's getrs)."""
    x, info = _getrs(lu[0], lu[1], b)
    if info != 0:
        raise ValueError(f"illegal value in argument {-info} of getrs")
    return x


def _end(problem, basis, zp, frame: _Frame, scales, tol):
    """Correct the last step's prediction ``zp`` at p_end itself (p held there).

    On the frame's factors where they are the Jacobian's, else by Newton at p_end.
    """
    if frame.fixed:
        return _correct(problem, basis, zp, frame, scales, tol)
    scale_y, p_scale = scales
    try:
        y, _, it = newton(problem, basis, zp[:-1] * scale_y, zp[-1] * p_scale, tol, max_iter=15)
    except TorsionkitError as exc:  # NumericalError, or the parameter left the domain
        return False, zp, 15, f"corrector did not converge at the end of the range: {exc}"
    return True, np.append(y / scale_y, zp[-1]), it, ""


def _correct(problem, basis, zp, frame: _Frame, scales, tol, max_iter=15):
    """Correct the prediction ``zp`` (scaled) onto the branch.

    On the frame's constraint (p fixed, or the hyperplane through ``zp`` orthogonal to the
    tangent), by chord iterations on the frame's factors, renewed at the iterate (a Newton step)
    whenever an iteration reduces the residual by less than :data:`CHORD_CONTRACTION`.

    Returns (converged, z, iterations, why not).
    """
    scale_y, p_scale = scales
    z = zp.copy()
    lu, fixed = frame.lu, frame.fixed
    if lu is None:
        return False, z, 0, "singular Jacobian at the last point"
    force = _force_scale(problem, basis, zp[-1] * p_scale)
    previous = math.inf
    rel = math.inf
    newton_only = zp.size <= CHORD_SIZE  # small: a Jacobian costs about what a residual does
    for it in range(max_iter + 1):
        y, p = z[:-1] * scale_y, z[-1] * p_scale
        newton_step = newton_only and it > 0
        try:
            if newton_step:
                r, jac, drdp = problem.residual(basis, y, p)
            else:
                r = problem.residual(basis, y, p, jacobian=False)
        except TorsionkitError as exc:  # the parameter left the model's domain
            return False, z, it, f"the corrector left the domain: {exc}"
        norm = _norm(r)
        g = 0.0 if fixed else float(frame.tangent @ (z - zp))
        rel = norm / force
        if norm <= tol * force and abs(g) < 1e-10:
            return True, z, it, ""
        if it == max_iter:
            break
        if newton_step or norm > CHORD_CONTRACTION * previous:
            # A Newton step, on the Jacobian at this iterate (after a slow contraction).
            if not newton_step:
                r, jac, drdp = problem.residual(basis, y, p)
            lu = _factor(jac if fixed else _bordered(jac, drdp, scales, frame.tangent))
            if lu is None:
                return False, z, it, "singular " + ("Jacobian" if fixed else "augmented Jacobian")
        previous = norm
        if fixed:
            z[:-1] -= _lu_solve(lu, r) / scale_y
        else:
            z -= _lu_solve(lu, np.append(r, g))
        if not np.all(np.isfinite(z)):
            return False, z, it, "the corrector diverged (non-finite state)"
    kind = "stalled" if rel < 1e-3 else "corrector did not converge"
    return False, z, max_iter, f"{kind} in {max_iter} iterations (relative residual {rel:.1e})"


class second_order:  # noqa: N801 - used as a function
    """``stiffness(p, k)`` of Z(kω) = K − (kω)²·M + i·kω·C, with ω = omega(p) (default ω = p).

    Also ``all(p, H)``: every harmonic 0…H at once, shape (H+1, m, m).
    """

    def __init__(self, mass, damping, stiffness, omega=None):
        self.mass, self.damping, self.stiffness = (
            np.atleast_2d(np.asarray(a, float)) for a in (mass, damping, stiffness)
        )
        self.omega = omega or frequency_parameter

    def __call__(self, p, k):
        """Return Z and dZ/dp of harmonic ``k`` at ``p``."""
        z, dz = self.all(p, k)
        return z[k], dz[k]

    def all(self, p, harmonics):
        """Return Z and dZ/dp of harmonics 0…``harmonics`` at ``p``, shape (H+1, m, m)."""
        base, dbase = self.omega(p)
        k = np.arange(harmonics + 1)[:, None, None]
        w = k * base
        z = self.stiffness - w * w * self.mass + 1j * w * self.damping
        dz = (-2 * w * self.mass + 1j * self.damping) * k * dbase
        return z, dz


def frequency_parameter(p: float) -> tuple[float, float]:
    """``omega(p)`` for problems whose parameter is the base frequency itself."""
    return p, 1.0


def locate(problem, basis: FourierBasis, a: Solution, b: Solution, fn, tol: float = 1e-9):
    """Locate the parameter between solutions ``a`` and ``b`` where ``fn(solution)`` is zero.

    Secant (regula falsi, Illinois) on p with a Newton solve at each trial parameter started from
    the linear interpolation of the neighbours. ``fn`` has opposite signs at ``a`` and ``b``.
    Returns the located Solution.
    """
    fa, fb = fn(a), fn(b)
    if fa * fb > 0:
        raise ValueError("fn has the same sign at both ends")
    lo, hi = a, b
    side = 0
    best = a if abs(fa) < abs(fb) else b
    for _ in range(60):
        s = fa / (fa - fb)
        p = lo.p + s * (hi.p - lo.p)
        y0 = lo.y + s * (hi.y - lo.y)
        sol, _ = solve(problem, basis, y0, p)
        f = fn(sol)
        best = sol
        if abs(f) <= tol or abs(hi.p - lo.p) <= tol * max(1.0, abs(p)):
            return sol
        if f * fa > 0:
            lo, fa = sol, f
            if side == -1:
                fb *= 0.5
            side = -1
        else:
            hi, fb = sol, f
            if side == 1:
                fa *= 0.5
            side = 1
    return best


def forcing_homotopy(problem: HarmonicProblem, p0: float) -> HarmonicProblem:
    """Return the problem at fixed ``p0`` with its forcing scaled by a new parameter s.

    Continuing s from near 0 (where the response is that of the linear structure at its
    operating point) to 1 reaches the forced solution at p0 through contact losses and turning
    points, where Newton from the linear guess alone would not converge.
    """
    w0 = problem.omega(p0)[0]

    def stiffness(s, k):
        z, _ = problem.stiffness(p0, k)
        return z, np.zeros_like(z)

    def forcing(s, b):
        f, _ = problem.forcing(p0, b)
        return s * f, f

    law = problem.law_for(p0)
    return HarmonicProblem(
        problem.m,
        stiffness,
        law,
        forcing,
        lambda s: (w0, 0.0),
        mass=problem.mass,
        damping=problem.damping,
        directions=problem.directions,
    )
