"""One compiled entry to every element law: the law of a kind at one state of its element.

:func:`law_point` is what the simulator's right-hand side, the harmonic balance's AFT and, through
:func:`evaluate`, the static solver and the linearization call: each law's formula is written once,
in its own module.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from torsionkit.toolkit.jit import njit
from torsionkit.toolkit.laws import contact, drag, friction, hysteresis, isolator, linear, slip
from torsionkit.toolkit.laws.kinds import LawKind
from torsionkit.toolkit.laws.rows import packed

LINEAR = int(LawKind.LINEAR)
CONTACT = int(LawKind.CONTACT)
ISOLATOR = int(LawKind.ISOLATOR)
DRAG = int(LawKind.DRAG)
FRICTION = int(LawKind.FRICTION)
HYSTERESIS = int(LawKind.HYSTERESIS)
SLIP = int(LawKind.SLIP)


@njit(cache=True, inline="always")
def law_point(kind, delta, rate, p):
    """Return (τ, ∂τ/∂δ, ∂τ/∂δ̇) of the law ``kind`` with packed row ``p`` at one state.

    Parameters
    ----------
    kind : int
        A :class:`~torsionkit.toolkit.laws.kinds.LawKind` value.
    delta : float
        Relative angle of the element. [rad]
    rate : float
        Relative speed of the element. [rad/s]
    p : ndarray
        The law's packed parameter row.

    Returns
    -------
    tuple of float
        Torque [N·m], its slopes in δ [N·m/rad] and in δ̇ [N·m·s/rad].
    """
    if kind == CONTACT:
        return contact.point(delta, rate, p)
    if kind == ISOLATOR:
        return isolator.point(delta, rate, p)
    if kind == DRAG:
        return drag.point(delta, rate, p)
    if kind == FRICTION:
        return friction.point(delta, rate, p)
    if kind == LINEAR:
        return linear.point(delta, rate, p)
    if kind == HYSTERESIS:
        return hysteresis.point(delta, rate, p)
    if kind == SLIP:
        return slip.point(delta, rate, p)
    return math.nan, math.nan, math.nan


@njit(cache=True)
def _many(kind, p, delta, rate, out):
    for i in range(delta.size):
        out[0, i], out[1, i], out[2, i] = law_point(kind, delta[i], rate[i], p)


def evaluate(
    law, delta: ArrayLike, rate: ArrayLike, eps: float = 0.0
) -> tuple[NDArray, NDArray, NDArray]:
    """Return (τ, ∂τ/∂δ, ∂τ/∂δ̇) of ``law`` at arrays of states (broadcast together).

    Parameters
    ----------
    law : LinearLaw, ContactLaw, IsolatorTable, DragLaw, FrictionLaw or IsolatorHysteresis
        The element's law.
    delta : array_like
        Relative angle. [rad]
    rate : array_like
        Relative speed. [rad/s]
    eps : float
        Regularization speed of dry friction (0: the exact sign; ∞: left out). [rad/s]
    """
    d, r = np.asarray(delta, float), np.asarray(rate, float)
    if d.shape != r.shape:
        if r.ndim == 0:
            r = np.full(d.shape, float(r))
        elif d.ndim == 0:
            d = np.full(r.shape, float(d))
        else:
            shape = np.broadcast_shapes(d.shape, r.shape)
            d, r = np.broadcast_to(d, shape).copy(), np.broadcast_to(r, shape).copy()
    shape = d.shape
    out = np.empty((3, d.size))
    _many(int(law.kind), packed(law, eps), np.ascontiguousarray(d).ravel(), r.ravel(), out)
    return out[0].reshape(shape), out[1].reshape(shape), out[2].reshape(shape)


def tangent(law, deflection: ArrayLike) -> tuple[NDArray, NDArray]:
    """Return the tangent (stiffness, damping) of ``law`` at rest at ``deflection`` [rad].

    The slopes at δ̇ = 0 with dry friction left out (it has no tangent: it does not enter a
    linear model). [N·m/rad], [N·m·s/rad]
    """
    _, k, c = evaluate(law, deflection, 0.0, eps=math.inf)
    return k, c
