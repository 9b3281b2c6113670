"""The dry friction of an isolator's engaged stages as a stick-slip element.

An isolator's hysteresis is dry friction in parallel with its springs: while the isolator
slips it adds F(δ)·sign(δ̇), F(δ) the sum of half the loop widths of the stages engaged at δ;
while it sticks it transmits whatever torque up to F(δ) holds its two sides together. The
simulator models that exactly, with the friction elements' state machine (see
:mod:`~torsionkit.toolkit.laws.friction`): it lowers an isolator to its elastic-viscous law
(:class:`~torsionkit.toolkit.laws.isolator.IsolatorTable` with the friction left out) and this
element on the same coupling. The law gives the slipping torque F(δ)·direction.

Packed row: ``[capacity, mode, direction, torque, n, (k, engage_drive, engage_coast, h) × 4]``:
the capacity F(δ) at the last mode update [N·m], mode (1 stuck, 0 slipping), slip direction
(±1, 0 before the first update), transmitted torque [N·m] (the first four slots as the friction
law's, written by the simulator), the number of stages and the isolator's stage block (stage
stiffness [N·m/rad], engagement angles [rad], loop width [N·m]) in the isolator row's slots.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import NDArray

from torsionkit.toolkit.jit import njit
from torsionkit.toolkit.laws import isolator
from torsionkit.toolkit.laws.friction import CAPACITY, DIRECTION, MODE, TORQUE
from torsionkit.toolkit.laws.kinds import N_PARAMS, LawKind

__all__ = ["CAPACITY", "DIRECTION", "MODE", "TORQUE", "IsolatorHysteresis", "capacity", "point"]


@njit(cache=True, inline="always")
def capacity(delta, p):
    """Return F(δ): half the loop widths of the stages engaged at ``delta`` [rad]. [N·m]"""
    return isolator.stage_friction(delta, p)


@njit(cache=True, inline="always")
def point(delta, rate, p):
    """Return (τ, ∂τ/∂δ, ∂τ/∂δ̇) of the slipping element: F(δ) · direction.

    Parameters
    ----------
    delta : float
        Relative angle. [rad]
    rate : float
        Relative speed (the direction is the simulator's slot, not its sign). [rad/s]
    p : ndarray
        Packed row (see the module docstring).
    """
    return capacity(delta, p) * p[DIRECTION], 0.0, 0.0


@dataclass(frozen=True)
class IsolatorHysteresis:
    """The dry friction of an isolator's stages, for the simulator's exact stick-slip.

    Parameters
    ----------
    table : IsolatorTable
        The isolator whose stages' loop widths and engagement angles this element carries.
    """

    kind: ClassVar[LawKind] = LawKind.HYSTERESIS

    table: isolator.IsolatorTable

    def parameters(self) -> dict:
        """Return the parameters as plain data, the SI unit in each key."""
        return {"hysteresis_Nm": self.table.hysteresis.tolist()}

    def pack(self, eps: float = 0.0) -> NDArray:
        """Return the packed row, stuck and without direction (``eps`` [rad/s] is unused)."""
        row = np.zeros(N_PARAMS)
        block = self.table.pack(0.0)
        row[isolator.STAGES : isolator.EPS] = block[isolator.STAGES : isolator.EPS]
        row[MODE], row[DIRECTION] = 1.0, 0.0
        row[CAPACITY] = capacity(0.0, row)
        return row
