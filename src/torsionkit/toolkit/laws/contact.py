"""Backlash contact with MSL ``ElastoBacklash`` semantics (backlash elements, gear meshes).

No torque inside the gap |δ| ≤ lash/2. In contact the spring acts on the penetration; the damping
torque is capped by the spring torque, so that the torque is continuous at first contact, and the
contact can only push, never pull.

Packed row: ``[k, c, lash]`` (stiffness [N·m/rad], damping [N·m·s/rad], total free play [rad]).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from torsionkit.toolkit.jit import njit
from torsionkit.toolkit.laws.kinds import N_PARAMS, LawKind

STIFFNESS, DAMPING, LASH = 0, 1, 2
GAP, RELEASED, SOFT, STIFF = 0, 1, 2, 3
"""The pieces of the law (see :func:`mode`)."""
CLOSED = 1e-9
"""A static torque beyond this closes a flank. [N·m]"""


@njit(cache=True, inline="always")
def in_reach(delta, lash):
    """Return whether the relative angle ``delta`` [rad] is beyond the free play ± ``lash``/2."""
    return abs(delta) > 0.5 * lash


@njit(cache=True, inline="always")
def mode(delta, rate, k, c, lash):
    """Return (mode, side): which piece of the contact law acts at one state.

    ``GAP`` inside the free play (side: the flank it faces, +1 for δ ≥ 0); beyond it on side
    ±1, ``RELEASED`` where spring plus damper no longer push, ``STIFF`` where the damper torque
    is capped by the spring's (τ = 2·spring), else ``SOFT`` (τ = spring + damper).

    Parameters
    ----------
    delta : float
        Relative angle. [rad]
    rate : float
        Relative speed. [rad/s]
    k : float
        Contact stiffness. [N·m/rad]
    c : float
        Contact damping. [N·m·s/rad]
    lash : float
        Total free play; the gap is ± lash/2. [rad]
    """
    half = 0.5 * lash
    if delta > half:
        x, w, side = delta - half, rate, 1.0
    elif delta < -half:
        x, w, side = -delta - half, -rate, -1.0
    else:
        return GAP, 1.0 if delta >= 0.0 else -1.0
    spring = k * x
    damper = c * w
    if spring + damper <= 0.0:
        return RELEASED, side
    if damper > spring:
        return STIFF, side
    return SOFT, side


@njit(cache=True, inline="always")
def torque(delta, rate, k, c, lash):
    """Return (τ, ∂τ/∂δ, ∂τ/∂δ̇) of the contact at one state. [N·m], [N·m/rad], [N·m·s/rad]

    Parameters as :func:`mode`.
    """
    piece, side = mode(delta, rate, k, c, lash)
    if piece >= SOFT:  # SOFT or STIFF: pressed
        spring = k * (delta - side * (0.5 * lash))
        if piece == STIFF:
            return spring + spring, 2.0 * k, 0.0
        return spring + c * rate, k, c
    return 0.0, 0.0, 0.0


@njit(cache=True, inline="always")
def point(delta, rate, p):
    """Return (τ, ∂τ/∂δ, ∂τ/∂δ̇) of the contact whose packed row is ``p`` (see :func:`torque`)."""
    return torque(delta, rate, p[STIFFNESS], p[DAMPING], p[LASH])


@dataclass(frozen=True)
class ContactLaw:
    """Parameters of a backlash contact in the element's angle coordinate.

    Parameters
    ----------
    stiffness : float
        Contact stiffness. [N·m/rad]
    damping : float
        Contact damping, resolved from ``damping_ratio`` by the assembly when set. [N·m·s/rad]
    lash : float
        Total free play. [rad]
    damping_ratio : float or None
        Damping ratio on the contact's own two-inertia mode, if the damping derives from it. [-]
    """

    kind: ClassVar[LawKind] = LawKind.CONTACT

    stiffness: float
    damping: float
    lash: float
    damping_ratio: float | None = None

    def pack(self, eps: float = 0.0) -> NDArray:
        """Return the packed parameter row (``eps`` [rad/s] is unused: no dry friction)."""
        row = np.zeros(N_PARAMS)
        row[STIFFNESS], row[DAMPING], row[LASH] = self.stiffness, self.damping, self.lash
        return row

    def parameters(self) -> dict:
        """Return the parameters as plain data, the SI unit in each key."""
        return {
            "stiffness_Nm_per_rad": self.stiffness,
            "damping_Nms_per_rad": self.damping,
            "lash_rad": self.lash,
        }

    def in_reach(self, delta: ArrayLike) -> NDArray:
        """Return where the relative angle ``delta`` [rad] is beyond the free play."""
        return np.abs(np.asarray(delta, float)) > 0.5 * self.lash

    def deflection(self, torque: ArrayLike) -> NDArray:
        """Return the quasi-static deflection carrying ``torque`` [N·m]. [rad]

        A torque beyond :data:`CLOSED` closes the flank on its side; else the contact rests in
        the middle of its lash.
        """
        tau = np.asarray(torque, float)
        closed = np.abs(tau) > CLOSED
        return np.where(closed, np.sign(tau) * 0.5 * self.lash + tau / self.stiffness, 0.0)

    def state(self, deflection: float, torque: float) -> str:
        """Return ``drive flank``, ``coast flank`` or ``in lash`` for a static ``torque`` [N·m]."""
        if abs(torque) <= CLOSED:
            return "in lash"
        return "drive flank" if torque > 0 else "coast flank"
