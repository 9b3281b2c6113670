"""Friction clutch or synchronizer cone: the torque it transmits while slipping.

Slipping, the element transmits its capacity times the dynamic-friction ratio at the slip
speed, in the slip direction. Stuck, it is a constraint whose torque the simulator solves for
(stick-slip with events); this law gives the slipping torque only.

Packed row: ``[capacity, mode, direction, torque, n, (slip speed, ratio) × MAX_TABLE, lock]``:
static capacity [N·m] (may be ∞: a dog engaged), mode (1 stuck, 0 slipping), slip direction
(±1, 0 while free), transmitted torque [N·m] (written by the simulator), table length, the table
(slip speed [rad/s], dynamic over static friction [-]), lock on sticking (1: a synchronizer
whose dog teeth engage once synchronized).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import NDArray

from torsionkit.errors import ConfigurationError
from torsionkit.toolkit.jit import njit
from torsionkit.toolkit.laws.kinds import N_PARAMS, LawKind

CAPACITY, MODE, DIRECTION, TORQUE, TABLE_LENGTH, TABLE = 0, 1, 2, 3, 4, 5
MAX_TABLE = 7
LOCK = TABLE + 2 * MAX_TABLE


@njit(cache=True, inline="always")
def point(delta, rate, p):
    """Return (τ, ∂τ/∂δ, ∂τ/∂δ̇) of the slipping element: capacity · ratio(|δ̇|) · direction.

    Parameters
    ----------
    delta : float
        Relative angle (unused). [rad]
    rate : float
        Slip speed. [rad/s]
    p : ndarray
        Packed row (see the module docstring).
    """
    cap = p[CAPACITY]
    if cap <= 0.0 or p[DIRECTION] == 0.0:
        return 0.0, 0.0, 0.0
    nt = int(p[TABLE_LENGTH])
    ratio = 1.0
    slope = 0.0
    if nt > 1:
        speed = abs(rate)
        ratio = p[TABLE + 2 * nt - 1]
        if speed <= p[TABLE]:
            ratio = p[TABLE + 1]
        else:
            for k in range(nt - 1):
                x0 = p[TABLE + 2 * k]
                x1 = p[TABLE + 2 * k + 2]
                if speed <= x1:
                    y0 = p[TABLE + 2 * k + 1]
                    y1 = p[TABLE + 2 * k + 3]
                    ratio = y0 + (y1 - y0) * (speed - x0) / (x1 - x0)
                    slope = (y1 - y0) / (x1 - x0) * (1.0 if rate > 0.0 else -1.0)
                    break
    elif nt == 1:
        ratio = p[TABLE + 1]
    return cap * ratio * p[DIRECTION], 0.0, cap * slope * p[DIRECTION]


@dataclass(frozen=True)
class FrictionLaw:
    """Parameters of a friction clutch or synchronizer cone (stick-slip in the simulator).

    Parameters
    ----------
    capacity : float
        Static torque capacity at full engagement. [N·m]
    slip_speed : tuple of float
        Slip speeds of the dynamic-friction table (increasing, from 0). [rad/s]
    friction_ratio : tuple of float
        Dynamic over static friction at each slip speed. [-]
    """

    kind: ClassVar[LawKind] = LawKind.FRICTION

    capacity: float
    slip_speed: tuple[float, ...] = (0.0,)
    friction_ratio: tuple[float, ...] = (1.0,)

    def parameters(self) -> dict:
        """Return the parameters as plain data, the SI unit in each key."""
        return {
            "capacity_Nm": self.capacity,
            "slip_speed_rad_per_s": list(self.slip_speed),
            "friction_ratio": list(self.friction_ratio),
        }

    def pack(self, eps: float = 0.0) -> NDArray:
        """Return the packed row, stuck and without direction (``eps`` [rad/s] is unused)."""
        if len(self.slip_speed) > MAX_TABLE:
            raise ConfigurationError(f"at most {MAX_TABLE} points in its friction table")
        row = np.zeros(N_PARAMS)
        row[CAPACITY], row[MODE], row[DIRECTION] = self.capacity, 1.0, 0.0
        row[TABLE_LENGTH] = len(self.slip_speed)
        for k, (w, r) in enumerate(zip(self.slip_speed, self.friction_ratio, strict=True)):
            row[TABLE + 2 * k : TABLE + 2 * k + 2] = (w, r)
        return row
