"""The element laws of a harmonic-balance problem, packed for one compiled AFT evaluation.

Each element's law is its own compiled point function
(:func:`~torsionkit.toolkit.laws.point.law_point`); this module only packs m elements' rows
and evaluates their residual laws at every sample in one call. Piecewise-linear laws are exact
(no smoothing); dry friction is regularized as F·tanh(δ̇/ε) (the simulator's option; its
default is exact stick-slip).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from torsionkit.toolkit.jit import njit
from torsionkit.toolkit.laws import N_PARAMS, law_point


@dataclass(frozen=True, eq=False)
class PackedLaws:
    """The laws of m elements packed for one compiled evaluation of their HB residuals.

    Parameters
    ----------
    kinds : ndarray of int
        Per element its :class:`~torsionkit.toolkit.laws.kinds.LawKind` value.
    rows : ndarray
        (m, N_PARAMS) the packed parameter rows (see each law's module).
    """

    kinds: NDArray
    rows: NDArray

    @classmethod
    def of(cls, laws, eps: float) -> PackedLaws:
        """Pack ``laws`` (any element laws); ε of the regularized dry friction [rad/s]."""
        kinds = np.array([int(law.kind) for law in laws], np.int64)
        rows = np.array([law.pack(eps) for law in laws], float).reshape(len(laws), N_PARAMS)
        return cls(kinds, rows)

    def residual(self, x: NDArray, v: NDArray, op: NDArray, active: NDArray):
        """Residual laws r = τ(δ_op + x, δ̇_op + v) − τ_op − k_t·x − c_t·v and their slopes.

        ``x``, ``v`` (m, N) [rad, rad/s]; ``op`` (m, 5): δ_op [rad], δ̇_op [rad/s], τ_op [N·m],
        k_t [N·m/rad], c_t [N·m·s/rad]; rows where ``active`` is False are left unset.
        Returns (r, ∂r/∂x, ∂r/∂v), each (m, N).
        """
        f = np.empty_like(x)
        dfx = np.empty_like(x)
        dfv = np.empty_like(x)
        _residuals(x, v, self.kinds, self.rows, op, active, f, dfx, dfv)
        return f, dfx, dfv


@njit(cache=True, nogil=True)
def _residuals(x, v, kinds, rows, op, active, f, dfx, dfv):
    for i in range(x.shape[0]):
        if not active[i]:
            continue
        d0, r0, t0, kt, ct = op[i, 0], op[i, 1], op[i, 2], op[i, 3], op[i, 4]
        kind = kinds[i]
        p = rows[i]
        for n in range(x.shape[1]):
            tau, dd, dr = law_point(kind, d0 + x[i, n], r0 + v[i, n], p)
            f[i, n] = tau - t0 - kt * x[i, n] - ct * v[i, n]
            dfx[i, n] = dd - kt
            dfv[i, n] = dr - ct
