"""Element laws with their local derivatives, vectorized for the AFT of harmonic balance.

Each function returns (τ, ∂τ/∂δ, ∂τ/∂δ̇) on arrays of relative angle δ [rad] and rate δ̇ [rad/s].
Piecewise-linear laws are exact (no smoothing); their derivative is the slope of the piece each
sample lies on. Dry friction is regularized as F·tanh(δ̇/ε), as in the simulator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import NDArray

from torsionkit.toolkit.laws import IsolatorTable
from torsionkit.toolkit.topology import ContactLaw, DragLaw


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


@njit(cache=True, inline="always")
def _contact_point(x, rate, k, c, half):
    """(τ, ∂τ/∂δ, ∂τ/∂δ̇) of the MSL contact at one sample; ``half`` = lash/2."""
    if x > half:
        spring = k * (x - half)
        damper = c * rate
        if spring + damper > 0.0:
            if damper > spring:
                return 2.0 * spring, 2.0 * k, 0.0
            return spring + damper, k, c
    elif x < -half:
        spring = k * (x + half)
        damper = c * rate
        if spring + damper < 0.0:
            if damper < spring:
                return 2.0 * spring, 2.0 * k, 0.0
            return spring + damper, k, c
    return 0.0, 0.0, 0.0


@njit(cache=True)
def _contact(d, rate, k, c, lash, tau, d_delta, d_rate):
    half = 0.5 * lash
    for i in range(d.size):
        tau[i], d_delta[i], d_rate[i] = _contact_point(d[i], rate[i], k, c, half)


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


@njit(cache=True, inline="always")
def _isolator_point(x, rate, k, ed, ec, hyst, n, stop_d, stop_c, stop_k, damping, eps):
    """(τ, ∂τ/∂δ, ∂τ/∂δ̇) of the isolator at one sample, over its first ``n`` stages."""
    elastic = 0.0
    tangent = 0.0
    friction = 0.0
    for s in range(n):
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
    th = math.tanh(rate / eps)
    return (
        elastic + damping * rate + friction * th,
        tangent,
        damping + friction * (1.0 - th * th) / eps,
    )


@njit(cache=True)
def _isolator(d, rate, k, ed, ec, hyst, stop_d, stop_c, stop_k, damping, eps, tau, kt, dr):
    for i in range(d.size):
        tau[i], kt[i], dr[i] = _isolator_point(
            d[i], rate[i], k, ed, ec, hyst, k.size, stop_d, stop_c, stop_k, damping, eps
        )


def drag(rate: NDArray, coulomb: float, viscous: float, eps: float):
    """Coulomb (regularized) plus viscous drag; compiled. ∂τ/∂δ is zero."""
    r, _, out = _flat(rate, rate)
    _drag(r, float(coulomb), float(viscous), float(eps), *out)
    return _shaped(out, rate)


@njit(cache=True, inline="always")
def _drag_point(rate, coulomb, viscous, eps):
    """(τ, ∂τ/∂δ, ∂τ/∂δ̇) of the drag F·tanh(δ̇/ε) + c_v·δ̇ at one sample."""
    th = math.tanh(rate / eps)
    return coulomb * th + viscous * rate, 0.0, coulomb * (1.0 - th * th) / eps + viscous


@njit(cache=True)
def _drag(rate, coulomb, viscous, eps, tau, d_delta, d_rate):
    for i in range(rate.size):
        tau[i], d_delta[i], d_rate[i] = _drag_point(rate[i], coulomb, viscous, eps)


ISOLATOR, CONTACT, DRAG = 0, 1, 2  # kinds of PackedLaws


@dataclass(frozen=True, eq=False)
class PackedLaws:
    """The laws of m elements packed for one compiled evaluation of their HB residuals.

    Parameters
    ----------
    kinds : ndarray of int
        Per element ISOLATOR, CONTACT or DRAG.
    scalars : ndarray
        (m, 5) per element: contact (k [N·m/rad], c [N·m·s/rad], lash [rad]); isolator
        (stop_drive [rad], stop_coast [rad], stop_stiffness [N·m/rad], damping [N·m·s/rad],
        ε [rad/s]); drag (Coulomb [N·m], viscous [N·m·s/rad], ε [rad/s]).
    stages : ndarray
        (m, S, 4) per isolator stage: stiffness [N·m/rad], drive and coast engagement [rad]
        (NaN: absent), hysteresis [N·m]; padded.
    counts : ndarray of int
        Stages per element.
    """

    kinds: NDArray
    scalars: NDArray
    stages: NDArray
    counts: NDArray

    @classmethod
    def of(cls, laws, eps: float) -> PackedLaws:
        """Pack ``laws`` (IsolatorTable, ContactLaw or DragLaw); ε of the friction [rad/s]."""
        m = len(laws)
        size = max([len(law.stiffness) for law in laws if isinstance(law, IsolatorTable)] + [1])
        kinds = np.zeros(m, np.int64)
        scalars = np.zeros((m, 5))
        stages = np.zeros((m, size, 4))
        stages[:, :, 1:3] = np.nan
        counts = np.zeros(m, np.int64)
        for i, law in enumerate(laws):
            if isinstance(law, IsolatorTable):
                kinds[i] = ISOLATOR
                n = len(law.stiffness)
                counts[i] = n
                stages[i, :n] = np.column_stack(
                    [law.stiffness, law.engage_drive, law.engage_coast, law.hysteresis]
                )
                scalars[i] = (
                    law.stop_drive,
                    law.stop_coast,
                    law.stop_stiffness,
                    law.damping,
                    eps,
                )
            elif isinstance(law, ContactLaw):
                kinds[i] = CONTACT
                scalars[i, :3] = (law.stiffness, law.damping, law.lash)
            elif isinstance(law, DragLaw):
                kinds[i] = DRAG
                scalars[i, :3] = (law.coulomb, law.viscous, eps)
            else:
                raise TypeError(f"no packed law for {type(law).__name__}")
        return cls(kinds, scalars, stages, counts)

    def residual(self, x: NDArray, v: NDArray, op: NDArray, active: NDArray):
        """Residual laws r = τ(δ_op + x, δ̇_op + v) − τ_op − k_t·x − c_t·v and their slopes.

        ``x``, ``v`` (m, N) [rad, rad/s]; ``op`` (m, 5): δ_op [rad], δ̇_op [rad/s], τ_op [N·m],
        k_t [N·m/rad], c_t [N·m·s/rad]; rows where ``active`` is False are left unset.
        Returns (r, ∂r/∂x, ∂r/∂v), each (m, N).
        """
        f = np.empty_like(x)
        dfx = np.empty_like(x)
        dfv = np.empty_like(x)
        _residuals(
            x, v, self.kinds, self.scalars, self.stages, self.counts, op, active, f, dfx, dfv
        )
        return f, dfx, dfv


@njit(cache=True, nogil=True)
def _residuals(x, v, kinds, scalars, stages, counts, op, active, f, dfx, dfv):
    for i in range(x.shape[0]):
        if not active[i]:
            continue
        d0, r0, t0, kt, ct = op[i, 0], op[i, 1], op[i, 2], op[i, 3], op[i, 4]
        a, b, c, e, g = scalars[i, 0], scalars[i, 1], scalars[i, 2], scalars[i, 3], scalars[i, 4]
        kind = kinds[i]
        k, ed, ec, hyst = stages[i, :, 0], stages[i, :, 1], stages[i, :, 2], stages[i, :, 3]
        for n in range(x.shape[1]):
            d = d0 + x[i, n]
            r = r0 + v[i, n]
            if kind == CONTACT:
                tau, dd, dr = _contact_point(d, r, a, b, 0.5 * c)
            elif kind == ISOLATOR:
                tau, dd, dr = _isolator_point(d, r, k, ed, ec, hyst, counts[i], a, b, c, e, g)
            else:
                tau, dd, dr = _drag_point(r, a, b, c)
            f[i, n] = tau - t0 - kt * x[i, n] - ct * v[i, n]
            dfx[i, n] = dd - kt
            dfv[i, n] = dr - ct
