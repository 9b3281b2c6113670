"""The compiled simulator's tangent at a static state, by central differences, for the tests."""

from __future__ import annotations

import math

import numpy as np

from torsionkit.nonlinear.timedomain import _kernels as sk
from torsionkit.nonlinear.timedomain.lowering import lower, static_coordinates
from torsionkit.nonlinear.timedomain.simulation import plant_of

STEP = 1e-9
"""Central-difference step in each coordinate and its speed. [rad, rad/s]"""


def kernel_tangent(state):
    """Stiffness and damping [N·m/rad, N·m·s/rad] of the simulator's right-hand side at ``state``.

    The drivetrain of the operating state ``state`` lowered with its drags' dry friction left
    out (``friction_regularization=inf``), differenced by :data:`STEP` about the state's static
    coordinates: −∂(M·q̈)/∂q and −∂(M·q̈)/∂q̇, in the lowered coordinates.
    """
    dt = state.drivetrain
    low = lower(dt, friction_regularization=math.inf)
    q0, v0 = static_coordinates(low, state)
    n = low.n

    def force(q, v):
        out = np.zeros(2 * n)
        sk.rhs(
            0.0,
            np.concatenate([q, v]),
            plant_of(low),
            sk.KernelEngine.none(),
            sk.Prescribed(np.zeros(n), np.zeros(4)),
            out,
            np.zeros(11),
        )
        return dt.mass_matrix @ out[n:]  # generalized force

    k_num, c_num = np.zeros((n, n)), np.zeros((n, n))
    for j in range(n):
        dq = np.zeros(n)
        dq[j] = STEP
        k_num[:, j] = -(force(q0 + dq, v0) - force(q0 - dq, v0)) / (2 * STEP)
        c_num[:, j] = -(force(q0, v0 + dq) - force(q0, v0 - dq)) / (2 * STEP)
    return k_num, c_num
