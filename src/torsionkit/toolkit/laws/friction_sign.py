"""The regularized sign of dry friction, shared by every law with Coulomb friction."""

from __future__ import annotations

import math

from torsionkit.toolkit.jit import njit


@njit(cache=True, inline="always")
def regularized_sign(rate, eps):
    """Return (s, ds/dδ̇): s = tanh(δ̇/ε), the smoothed sign of the relative speed.

    ``eps`` = 0 gives the exact sign (slope 0); ``eps`` = ∞ gives s = 0 (dry friction left
    out, as in a linear model).

    Parameters
    ----------
    rate : float
        Relative speed δ̇. [rad/s]
    eps : float
        Regularization speed ε. [rad/s]
    """
    if eps > 0.0:
        th = math.tanh(rate / eps)
        return th, (1.0 - th * th) / eps
    if rate > 0.0:
        return 1.0, 0.0
    if rate < 0.0:
        return -1.0, 0.0
    return 0.0, 0.0
