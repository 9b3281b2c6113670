"""Linear spring-damper law τ = k·δ + c·δ̇ (shafts, half shafts, mounts, compliant tyres).

Packed row: ``[k, c]`` (stiffness [N·m/rad], damping [N·m·s/rad]).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from torsionkit.toolkit.jit import njit
from torsionkit.toolkit.laws.kinds import N_PARAMS, LawKind

STIFFNESS, DAMPING = 0, 1


@njit(cache=True, inline="always")
def point(delta, rate, p):
    """Return (τ, ∂τ/∂δ, ∂τ/∂δ̇) of the spring-damper at one state. [N·m], [N·m/rad], [N·m·s/rad]

    Parameters
    ----------
    delta : float
        Relative angle. [rad]
    rate : float
        Relative speed. [rad/s]
    p : ndarray
        Packed row ``[k, c]``.
    """
    return p[STIFFNESS] * delta + p[DAMPING] * rate, p[STIFFNESS], p[DAMPING]


@dataclass(frozen=True)
class LinearLaw:
    """Parameters of a linear spring-damper law.

    Parameters
    ----------
    stiffness : float
        Stiffness. [N·m/rad]
    damping : float
        Viscous damping. [N·m·s/rad]
    loss_factor : float
        Structural damping loss factor (frequency domain; the simulator takes it as viscous at
        a stated frequency). [-]
    """

    kind: ClassVar[LawKind] = LawKind.LINEAR

    stiffness: float
    damping: float = 0.0
    loss_factor: float = 0.0

    def pack(self, eps: float = 0.0) -> NDArray:
        """Return the packed parameter row (``eps`` [rad/s] is unused: no dry friction)."""
        row = np.zeros(N_PARAMS)
        row[STIFFNESS], row[DAMPING] = self.stiffness, self.damping
        return row

    def parameters(self) -> dict:
        """Return the parameters as plain data, the SI unit in each key."""
        return {
            "stiffness_Nm_per_rad": self.stiffness,
            "damping_Nms_per_rad": self.damping,
            "loss_factor": self.loss_factor,
        }

    def deflection(self, torque: ArrayLike) -> NDArray:
        """Return the quasi-static deflection carrying ``torque`` [N·m]. [rad]

        A law without stiffness (a viscous coupling) has no static deflection (it carries a
        steady torque by a steady slip): taken as zero.
        """
        if self.stiffness == 0.0:
            return np.zeros_like(np.asarray(torque, float))
        return np.asarray(torque, float) / self.stiffness

    def state(self, deflection: float, torque: float) -> str:
        """Return the quasi-static state's label: ``linear``."""
        return "linear"
