"""Element laws with their local derivatives, vectorized for the AFT of harmonic balance.

Each function returns (τ, ∂τ/∂δ, ∂τ/∂δ̇) on arrays of relative angle δ [rad] and rate δ̇ [rad/s].
Piecewise-linear laws are exact (no smoothing); their derivative is the slope of the piece each
sample lies on. Dry friction is regularized as F·tanh(δ̇/ε), as in the simulator.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from torsionkit.toolkit.laws import IsolatorTable


def contact(delta: NDArray, rate: NDArray, k: float, c: float, lash: float):
    """MSL ElastoBacklash contact: spring on the penetration, damping capped, push only."""
    half = 0.5 * lash
    pos = delta > half
    neg = delta < -half
    spring = np.where(pos, k * (delta - half), np.where(neg, k * (delta + half), 0.0))
    damper = c * rate
    total = spring + damper
    # Positive side: τ = spring + min(spring, damper) while spring + damper > 0.
    pos_on = pos & (total > 0.0)
    neg_on = neg & (total < 0.0)
    capped_pos = pos_on & (damper > spring)
    capped_neg = neg_on & (damper < spring)
    tau = np.where(pos_on, spring + np.minimum(spring, damper), 0.0)
    tau = np.where(neg_on, spring + np.maximum(spring, damper), tau)
    on = pos_on | neg_on
    capped = capped_pos | capped_neg
    d_delta = np.where(on, np.where(capped, 2.0 * k, k), 0.0)
    d_rate = np.where(on & ~capped, c, 0.0)
    return tau, d_delta, d_rate


def isolator(delta: NDArray, rate: NDArray, table: IsolatorTable, eps: float):
    """Isolator: engaged stages, stops, viscous damping, regularized friction hysteresis."""
    d = np.asarray(delta, float)
    dd = d[..., None]
    with np.errstate(invalid="ignore"):
        drive = ~np.isnan(table.engage_drive) & (dd > table.engage_drive) & (dd > 0.0)
        coast = ~np.isnan(table.engage_coast) & (dd < table.engage_coast) & (dd < 0.0)
    at_zero = (dd == 0.0) & (table.engage_drive == 0.0) & (table.engage_coast == 0.0)
    engaged = drive | coast | at_zero
    engage = np.where(drive, table.engage_drive, np.where(coast, table.engage_coast, 0.0))
    stiffness = np.where(drive | coast, table.stiffness, 0.0)
    tau_el = (stiffness * (dd - engage)).sum(axis=-1)
    beyond_d = d > table.stop_drive
    beyond_c = d < table.stop_coast
    tau_el += table.stop_stiffness * (
        np.where(beyond_d, d - table.stop_drive, 0.0)
        + np.where(beyond_c, d - table.stop_coast, 0.0)
    )
    k_t = (engaged * table.stiffness).sum(axis=-1) + np.where(
        beyond_d | beyond_c, table.stop_stiffness, 0.0
    )
    friction = 0.5 * (engaged * table.hysteresis).sum(axis=-1)
    th = np.tanh(rate / eps)
    tau = tau_el + table.damping * rate + friction * th
    d_rate = table.damping + friction * (1.0 - th * th) / eps
    return tau, k_t, d_rate


def drag(rate: NDArray, coulomb: float, viscous: float, eps: float):
    """Coulomb (regularized) plus viscous drag."""
    th = np.tanh(rate / eps)
    return (
        coulomb * th + viscous * rate,
        np.zeros_like(rate),
        coulomb * (1.0 - th * th) / eps + viscous,
    )
