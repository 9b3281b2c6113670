"""Element laws with their local derivatives, vectorized for the AFT of harmonic balance.

Each function returns (τ, ∂τ/∂δ, ∂τ/∂δ̇) on arrays of relative angle δ [rad] and rate δ̇ [rad/s].
Piecewise-linear laws are exact (no smoothing); their derivative is the slope of the piece each
sample lies on. Dry friction is regularized as F·tanh(δ̇/ε), as in the simulator.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from torsionkit.toolkit.laws import IsolatorTable


def _flat(delta, rate):
    """Return flat float64 δ and δ̇ (δ̇ broadcast to δ's shape) and three outputs for a law."""
    d = np.ascontiguousarray(delta, dtype=float).ravel()
    r = np.ascontiguousarray(np.broadcast_to(rate, np.shape(delta)), dtype=float).ravel()
    return d, r, (np.empty(d.size), np.empty(d.size), np.empty(d.size))


def _shaped(out, delta):
    """Return the law's (τ, ∂τ/∂δ, ∂τ/∂δ̇) in δ's shape."""
    shape = np.shape(delta)
    return tuple(o.reshape(shape) for o in out)


def contact(delta: NDArray, rate: NDArray, k: float, c: float, lash: float):
    """MSL ElastoBacklash contact: spring on the penetration, damping capped, push only.

    Beyond ±lash/2 the torque is spring + min(spring, damper) on the positive side (spring +
    max on the negative), zero once spring + damper no longer pushes; compiled.
    """
    d, r, out = _flat(delta, rate)
    _contact(d, r, float(k), float(c), float(lash), *out)
    return _shaped(out, delta)


@njit(cache=True)
def _contact(d, rate, k, c, lash, tau, d_delta, d_rate):
    half = 0.5 * lash
    for i in range(d.size):
        x = d[i]
        tau[i] = d_delta[i] = d_rate[i] = 0.0
        if x > half:
            spring = k * (x - half)
            damper = c * rate[i]
            if spring + damper > 0.0:
                if damper > spring:
                    tau[i], d_delta[i] = 2.0 * spring, 2.0 * k
                else:
                    tau[i], d_delta[i], d_rate[i] = spring + damper, k, c
        elif x < -half:
            spring = k * (x + half)
            damper = c * rate[i]
            if spring + damper < 0.0:
                if damper < spring:
                    tau[i], d_delta[i] = 2.0 * spring, 2.0 * k
                else:
                    tau[i], d_delta[i], d_rate[i] = spring + damper, k, c


def isolator(delta: NDArray, rate: NDArray, table: IsolatorTable, eps: float):
    """Isolator: engaged stages, stops, viscous damping, regularized friction hysteresis.

    A stage engages on the drive side beyond its positive engagement angle and on the coast
    side beyond its negative one (NaN: not on that side); a stage engaging at 0 on both sides
    is engaged at δ = 0 too. Its friction F/2·tanh(δ̇/ε) acts while it is engaged; the stops
    add their stiffness beyond their angles. Compiled (the AFT evaluates it at every sample of
    every Newton iteration).
    """
    d, r, out = _flat(delta, rate)
    _isolator(
        d,
        r,
        np.asarray(table.stiffness, float),
        np.asarray(table.engage_drive, float),
        np.asarray(table.engage_coast, float),
        np.asarray(table.hysteresis, float),
        float(table.stop_drive),
        float(table.stop_coast),
        float(table.stop_stiffness),
        float(table.damping),
        float(eps),
        *out,
    )
    return _shaped(out, delta)


@njit(cache=True)
def _isolator(d, rate, k, ed, ec, hyst, stop_d, stop_c, stop_k, damping, eps, tau, kt, dr):
    for i in range(d.size):
        x = d[i]
        elastic = 0.0
        tangent = 0.0
        friction = 0.0
        for s in range(k.size):
            drive = (not math.isnan(ed[s])) and x > ed[s] and x > 0.0
            coast = (not math.isnan(ec[s])) and x < ec[s] and x < 0.0
            if drive:
                elastic += k[s] * (x - ed[s])
            elif coast:
                elastic += k[s] * (x - ec[s])
            if drive or coast or (x == 0.0 and ed[s] == 0.0 and ec[s] == 0.0):
                tangent += k[s]
                friction += 0.5 * hyst[s]
        if x > stop_d:
            elastic += stop_k * (x - stop_d)
            tangent += stop_k
        elif x < stop_c:
            elastic += stop_k * (x - stop_c)
            tangent += stop_k
        th = math.tanh(rate[i] / eps)
        tau[i] = elastic + damping * rate[i] + friction * th
        kt[i] = tangent
        dr[i] = damping + friction * (1.0 - th * th) / eps


def drag(rate: NDArray, coulomb: float, viscous: float, eps: float):
    """Coulomb (regularized) plus viscous drag."""
    th = np.tanh(rate / eps)
    return (
        coulomb * th + viscous * rate,
        np.zeros_like(rate),
        coulomb * (1.0 - th * th) / eps + viscous,
    )
