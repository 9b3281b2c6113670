"""Compiled core of the free-gear rattle orbits (numba, ``cache=True``).

One free gear, its mesh coordinate δ (the mesh's relative angle, referred to its upstream side)
and rate δ̇ as the state, driven by the prescribed motion of the shafts it meshes with and turns
on (a periodic table). The equation, with the shafts' motion known:

    δ̈ = −A·τ_mesh(δ, δ̇) − B·τ_drag(ρ) − G·(w₀ + δ̇ − ṗ(t)) + p̈(t),
    ρ = ρ₀ + κ·(δ̇ − ṗ(t)) + ṙ(t),

τ_mesh the simulator's contact law (:func:`torsionkit.nonlinear._sim_kernels.contact_torque`),
τ_drag = F·tanh(ρ/ε) + c_v·ρ the drag on the gear's speed ρ relative to its shaft, p(t) the part
of δ the other shaft contributes and r(t) the part of ρ its own shaft contributes (fluctuations),
G the gear's own damping to ground over its inertia and w₀ its mean speed times its mesh
coefficient.

Conventions: float64 arrays, no Python objects. The forcing table holds one base period at
``N`` uniform samples, columns [p̈, ṗ, ṙ], interpolated linearly (periodic). Parameter row:
see the ``P_*`` indices. Fixed-step classical Runge-Kutta, the step ``P_H_CONTACT`` while the
mesh is inside its flanks' reach (|δ| > lash/2) and ``P_H_FLIGHT`` otherwise; each crossing of a
flank (|δ| = lash/2) is located on the step's cubic Hermite interpolant and the step redone to
land just past it, as the simulator does, so that an impact's speed is a Runge-Kutta state, not
an interpolation. A step that starts in flight is taken without the mesh (its stages may reach
past a flank, where the contact's stiffness would act over a step far longer than its contact
mode allows). Statistics row: see the ``S_*`` indices.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from torsionkit.nonlinear._sim_kernels import contact_torque

P_A, P_B, P_KAPPA, P_K, P_C, P_LASH, P_COULOMB, P_VISCOUS, P_EPS, P_RHO0 = range(10)
P_GROUND, P_W0, P_H_CONTACT, P_H_FLIGHT = 10, 11, 12, 13
N_PARAMS = 14
S_IMPACTS, S_SPEED2, S_MAX_SPEED, S_CONTACT_TIME, S_STEPS = range(5)
N_STATS = 5
# The simulator's contact law itself, compiled inline here (one law, two call sites).
_contact = njit(cache=True, inline="always")(contact_torque.py_func)
MIN_STEP = 1e-12  # [s] shortest step cut at a crossing (time still advances in float64)


@njit(cache=True, inline="always")
def _forcing(table, period, t, out):
    n = table.shape[0]
    u = t / period
    x = (u - math.floor(u)) * n
    i = int(x)
    if i >= n:
        i = n - 1
    s = x - i
    j = i + 1 if i + 1 < n else 0
    out[0] = (1.0 - s) * table[i, 0] + s * table[j, 0]
    out[1] = (1.0 - s) * table[i, 1] + s * table[j, 1]
    out[2] = (1.0 - s) * table[i, 2] + s * table[j, 2]


@njit(cache=True, inline="always")
def acceleration(t, d, v, par, table, period, work, flight):
    """δ̈ at time t [s] for δ [rad], δ̇ [rad/s]; the mesh left out in ``flight``. [rad/s²]"""
    _forcing(table, period, t, work)
    tau_m = 0.0 if flight else _contact(d, v, par[P_K], par[P_C], par[P_LASH])
    rho = par[P_RHO0] + par[P_KAPPA] * (v - work[1]) + work[2]
    tau_d = par[P_COULOMB] * math.tanh(rho / par[P_EPS]) + par[P_VISCOUS] * rho
    ground = par[P_GROUND] * (par[P_W0] + v - work[1])
    return -par[P_A] * tau_m - par[P_B] * tau_d - ground + work[0]


@njit(cache=True, inline="always")
def _rk4(t, d, v, h, par, table, period, work, out, flight):
    k1d = v
    k1v = acceleration(t, d, v, par, table, period, work, flight)
    k2d = v + 0.5 * h * k1v
    k2v = acceleration(t + 0.5 * h, d + 0.5 * h * k1d, k2d, par, table, period, work, flight)
    k3d = v + 0.5 * h * k2v
    k3v = acceleration(t + 0.5 * h, d + 0.5 * h * k2d, k3d, par, table, period, work, flight)
    k4d = v + h * k3v
    k4v = acceleration(t + h, d + h * k3d, k4d, par, table, period, work, flight)
    out[0] = d + h * (k1d + 2 * k2d + 2 * k3d + k4d) / 6.0
    out[1] = v + h * (k1v + 2 * k2v + 2 * k3v + k4v) / 6.0
    out[2] = k1v


@njit(cache=True)
def _hermite(y0, d0, y1, d1, h, s):
    s2 = s * s
    s3 = s2 * s
    return (
        (2 * s3 - 3 * s2 + 1) * y0
        + (s3 - 2 * s2 + s) * h * d0
        + (-2 * s3 + 3 * s2) * y1
        + (s3 - s2) * h * d1
    )


@njit(cache=True)
def flow(y, t0, duration, period, table, par, stats, bins):
    """Integrate the state ``y`` = [δ, δ̇] in place from t0 over ``duration`` [s].

    Accumulates into ``stats``: impacts (entries into a flank's reach), Σ δ̇² at impact
    [rad²/s²], the largest |δ̇| at impact [rad/s], time in reach [s], steps; and into ``bins``
    (empty: not) the mesh torque's integral over each of ``bins.size`` equal parts of the base
    period (trapezoidal per step, to the part holding the step's middle) [N·m·s]. Returns 0, or
    −1 when the state is no longer finite.
    """
    work = np.empty(3)
    out = np.empty(3)
    half = 0.5 * par[P_LASH]
    t = t0
    t_end = t0 + duration
    d, v = y[0], y[1]
    inside = 1 if abs(d) > half else 0
    nb = bins.size
    tau0 = contact_torque(d, v, par[P_K], par[P_C], par[P_LASH])
    while t < t_end - 1e-15:
        h = par[P_H_CONTACT] if inside == 1 else par[P_H_FLIGHT]
        h = min(h, t_end - t)
        _rk4(t, d, v, h, par, table, period, work, out, inside == 0)
        d1, v1 = out[0], out[1]
        now = 1 if abs(d1) > half else 0
        if now != inside:
            # Locate the crossing on the Hermite interpolant; redo the step to just past it.
            lo, hi = 0.0, 1.0
            for _ in range(50):
                mid = 0.5 * (lo + hi)
                dm = _hermite(d, v, d1, v1, h, mid)
                if (1 if abs(dm) > half else 0) == inside:
                    lo = mid
                else:
                    hi = mid
            if hi < 1.0:
                full_d, full_v = d1, v1
                hc = max(h * min(hi * (1.0 + 1e-9) + 1e-12, 1.0), MIN_STEP)
                _rk4(t, d, v, hc, par, table, period, work, out, inside == 0)
                if (1 if abs(out[0]) > half else 0) == inside:
                    # The interpolant was off: bisect on Runge-Kutta steps themselves.
                    lo, hi = hc / h, 1.0
                    for _ in range(40):
                        mid = 0.5 * (lo + hi)
                        _rk4(t, d, v, mid * h, par, table, period, work, out, inside == 0)
                        if (1 if abs(out[0]) > half else 0) == inside:
                            lo = mid
                        else:
                            hi = mid
                    hc = max(hi * h, MIN_STEP)
                    if hi < 1.0:
                        _rk4(t, d, v, hc, par, table, period, work, out, inside == 0)
                    else:
                        out[0], out[1] = full_d, full_v
                d1, v1 = out[0], out[1]
                h = hc
            now = 1 if abs(d1) > half else 0
        if inside == 1:
            stats[S_CONTACT_TIME] += h
        if now == 1 and inside == 0:
            stats[S_IMPACTS] += 1.0
            stats[S_SPEED2] += v1 * v1
            if abs(v1) > stats[S_MAX_SPEED]:
                stats[S_MAX_SPEED] = abs(v1)
        if nb > 0:
            tau1 = contact_torque(d1, v1, par[P_K], par[P_C], par[P_LASH])
            if tau0 != 0.0 or tau1 != 0.0:
                b = int(((t + 0.5 * h) / period) % 1.0 * nb)
                bins[min(b, nb - 1)] += 0.5 * (tau0 + tau1) * h
            tau0 = tau1
        inside = now
        t += h
        d, v = d1, v1
        stats[S_STEPS] += 1.0
        if not (math.isfinite(d) and math.isfinite(v)):
            y[0], y[1] = d, v
            return -1
    y[0], y[1] = d, v
    return 0
