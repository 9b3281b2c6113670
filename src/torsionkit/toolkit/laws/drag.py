"""Coulomb plus viscous drag τ = T_c·sign(δ̇) + c_v·δ̇, the sign regularized as tanh(δ̇/ε).

Packed row: ``[T_c, c_v, ε]`` (Coulomb torque [N·m], viscous coefficient [N·m·s/rad],
regularization speed [rad/s]; ε = 0 is the exact sign, see
:func:`~torsionkit.toolkit.laws.friction_sign.regularized_sign`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import NDArray

from torsionkit.toolkit.jit import njit
from torsionkit.toolkit.laws.friction_sign import regularized_sign
from torsionkit.toolkit.laws.kinds import N_PARAMS, LawKind

COULOMB, VISCOUS, EPS = 0, 1, 2


@njit(cache=True, inline="always")
def torque(rate, coulomb, viscous, eps):
    """Return (τ, ∂τ/∂δ, ∂τ/∂δ̇) of the drag at relative speed ``rate``.

    Parameters
    ----------
    rate : float
        Relative speed. [rad/s]
    coulomb : float
        Coulomb torque magnitude. [N·m]
    viscous : float
        Viscous coefficient. [N·m·s/rad]
    eps : float
        Regularization speed ε of the sign. [rad/s]
    """
    s, ds = regularized_sign(rate, eps)
    return coulomb * s + viscous * rate, 0.0, coulomb * ds + viscous


@njit(cache=True, inline="always")
def point(delta, rate, p):
    """Return (τ, ∂τ/∂δ, ∂τ/∂δ̇) of the drag whose packed row is ``p`` (see :func:`torque`)."""
    return torque(rate, p[COULOMB], p[VISCOUS], p[EPS])


@dataclass(frozen=True)
class DragLaw:
    """Parameters of Coulomb plus viscous drag.

    Parameters
    ----------
    coulomb : float
        Coulomb torque magnitude. [N·m]
    viscous : float
        Viscous coefficient. [N·m·s/rad]
    """

    kind: ClassVar[LawKind] = LawKind.DRAG

    coulomb: float
    viscous: float

    def pack(self, eps: float = 0.0) -> NDArray:
        """Return the packed parameter row with regularization speed ``eps`` [rad/s]."""
        row = np.zeros(N_PARAMS)
        row[COULOMB], row[VISCOUS], row[EPS] = self.coulomb, self.viscous, eps
        return row

    def parameters(self) -> dict:
        """Return the parameters as plain data, the SI unit in each key."""
        return {"coulomb_Nm": self.coulomb, "viscous_Nms_per_rad": self.viscous}

    def state(self, slip: float) -> str:
        """Return ``slipping`` or ``no slip`` for a quasi-static relative speed ``slip`` [rad/s]."""
        return "slipping" if abs(slip) > 1e-9 else "no slip"
