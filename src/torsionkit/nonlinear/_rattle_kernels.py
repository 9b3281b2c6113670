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

Flight (|δ| ≤ lash/2, no mesh torque) with the drag saturated (|ρ| > 20·ε, where tanh(ρ/ε) is
±1 to the last bit) is linear with constant coefficients in u = δ̇ − ṗ:

    u̇ = −λ·u − c₀ − β·ṙ(t),   λ = B·c_v·κ + G,   β = B·c_v,   c₀ = B·(F·sign ρ + c_v·ρ₀) + G·w₀,

so it is solved in closed form: with z the periodic solution of ż + λ·z = ṙ and Z its integral
(zero-mean), w = u + β·z obeys ẇ = −λ·w − c₀ and

    u(t) = w₀·e^{−λΔ} − c₀·Δ·φ₁(λΔ) − β·z(t),
    δ(t) = δ₀ + p(t) − p(t₀) + w₀·Δ·φ₁(λΔ) − c₀·Δ²·φ₂(λΔ) − β·(Z(t) − Z(t₀)),

φ₁(x) = (1 − e^{−x})/x, φ₂(x) = (x − 1 + e^{−x})/x², Δ = t − t₀. The flight is sampled every
``P_H_FLIGHT`` for a flank crossing (at a sample, or between two by the cubic through their δ
and δ̇: a grazing flight), which is then located on the closed form itself; no step error
accumulates in flight. Where the drag is not saturated, flight is integrated like contact.

Conventions: float64 arrays, no Python objects. The forcing table holds one base period at
``N`` uniform samples, columns [p̈, ṗ, ṙ, p, z, Z] (``T_*``), interpolated linearly
(periodic). Parameter row: see the ``P_*`` indices. In a flank's reach (|δ| > lash/2), and in
flight with the drag unsaturated, fixed-step classical Runge-Kutta, the step ``P_H_CONTACT``
in reach and ``P_H_FLIGHT`` in flight; each crossing of a flank is located on the step's cubic
Hermite interpolant and the step redone to land just past it (regula falsi on the steps
themselves if the interpolant misses), as the simulator does, so that an impact's speed is an
integrated state, not an interpolation. A step that starts in flight is taken without the mesh
(its stages may reach past a flank, where the contact's stiffness would act over a step far
longer than its contact mode allows). Statistics row: see the ``S_*`` indices.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from torsionkit.nonlinear._sim_kernels import contact_torque

P_A, P_B, P_KAPPA, P_K, P_C, P_LASH, P_COULOMB, P_VISCOUS, P_EPS, P_RHO0 = range(10)
P_GROUND, P_W0, P_H_CONTACT, P_H_FLIGHT, P_LAMBDA = 10, 11, 12, 13, 14
N_PARAMS = 15
T_PDD, T_PD, T_RD, T_P, T_Z, T_ZI = range(6)
N_COLUMNS = 6
SATURATED = 20.0  # |ρ|/ε beyond which tanh(ρ/ε) is ±1 in float64 (1 − tanh(20) = 8e-18)
S_IMPACTS, S_SPEED2, S_MAX_SPEED, S_CONTACT_TIME, S_STEPS = range(5)
N_STATS = 5
# The simulator's contact law itself, compiled inline here (one law, two call sites).
_contact = njit(cache=True, inline="always")(contact_torque.py_func)
_PHI1 = tuple(1.0 / math.factorial(k + 1) for k in range(10))
_PHI2 = tuple(1.0 / math.factorial(k + 2) for k in range(10))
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
def _land_past(t, d, v, lo, hi, out, par, table, period, work, inside):
    """Return a step in (lo, hi] whose Runge-Kutta end is just past the flank (|δ| = lash/2).

    ``lo`` ends on the step's side and ``hi`` past it. The step lo·(1 + m) is tried for margins
    m = 1e-8, 1e-7 … 1e-3 (the crossing is near lo, located on the Hermite interpolant), then
    hi itself; ``out`` holds the end state of the step returned.
    """
    half = 0.5 * par[P_LASH]
    flight = inside == 0
    m = 1e-8
    while m < 2e-3:
        x = lo * (1.0 + m) + 1e-12
        if x >= hi:
            break
        _rk4(t, d, v, x, par, table, period, work, out, flight)
        if (1 if abs(out[0]) > half else 0) != inside:
            return x
        m *= 10.0
    _rk4(t, d, v, hi, par, table, period, work, out, flight)
    return hi


@njit(cache=True, inline="always")
def phi(x):
    """(φ₁, φ₂)(x) = ((1 − e^{−x})/x, (x − 1 + e^{−x})/x²) for x ≥ 0, series below 0.1."""
    if x < 0.1:
        # Horner on Σ (−x)^k/(k+1)! and Σ (−x)^k/(k+2)!, k ≤ 9: the rest is below 1e-17.
        p1 = _PHI1[9]
        p2 = _PHI2[9]
        for k in range(8, -1, -1):
            p1 = _PHI1[k] - x * p1
            p2 = _PHI2[k] - x * p2
        return p1, p2
    em = math.expm1(-x)
    return -em / x, (x + em) / (x * x)


@njit(cache=True, inline="always")
def _flight_columns(table, period, t, out):
    """Interpolate out = [p, p′, Z, Z′, ṙ] at t.

    p and Z are the cubic Hermite interpolants of the table's p and Z with its ṗ and z as their
    node derivatives (so that δ and δ̇ of the closed-form flight are one C¹ function), ṙ linear.
    """
    n = table.shape[0]
    u = t / period
    x = (u - math.floor(u)) * n
    i = int(x)
    if i >= n:
        i = n - 1
    s = x - i
    j = i + 1 if i + 1 < n else 0
    dt = period / n
    s2 = s * s
    s3 = s2 * s
    h00 = 2 * s3 - 3 * s2 + 1
    h10 = s3 - 2 * s2 + s
    h01 = 3 * s2 - 2 * s3
    h11 = s3 - s2
    g0 = (6 * s2 - 6 * s) / dt  # d h00/dt = −d h01/dt
    g10 = 3 * s2 - 4 * s + 1
    g11 = 3 * s2 - 2 * s
    pi, pj, di, dj = table[i, T_P], table[j, T_P], table[i, T_PD], table[j, T_PD]
    out[0] = h00 * pi + h01 * pj + dt * (h10 * di + h11 * dj)
    out[1] = g0 * (pi - pj) + g10 * di + g11 * dj
    pi, pj, di, dj = table[i, T_ZI], table[j, T_ZI], table[i, T_Z], table[j, T_Z]
    out[2] = h00 * pi + h01 * pj + dt * (h10 * di + h11 * dj)
    out[3] = g0 * (pi - pj) + g10 * di + g11 * dj
    out[4] = (1.0 - s) * table[i, T_RD] + s * table[j, T_RD]


@njit(cache=True)
def _flight_state(s, t0, anchor, par, table, period, col, state):
    """Closed-form flight state at time s from ``anchor`` into state [δ, δ̇, ρ]."""
    lam = par[P_LAMBDA]
    dt = s - t0
    p1, p2 = phi(lam * dt)
    _flight_columns(table, period, s, col)
    w = anchor[1] * math.exp(-lam * dt) - anchor[2] * dt * p1
    u = w - anchor[3] * col[3]
    state[0] = (
        anchor[0]
        + col[0]
        - anchor[4]
        + anchor[1] * dt * p1
        - anchor[2] * dt * dt * p2
        - anchor[3] * (col[2] - anchor[5])
    )
    state[1] = col[1] + u
    state[2] = par[P_RHO0] + par[P_KAPPA] * u + col[4]


@njit(cache=True)
def _graze(d0, v0, d1, v1, h, half):
    """Return where in a step its cubic through δ, δ̇ at both ends reaches furthest past ±lash/2.

    The fraction of the step, or −1 if the cubic stays inside.
    """
    # δ(s) = a·s³ + b·s² + c·s + d0 on s ∈ [0, 1] (Hermite form).
    c = h * v0
    a = 2.0 * d0 + c - 2.0 * d1 + h * v1
    b = -3.0 * d0 - 2.0 * c + 3.0 * d1 - h * v1
    best, at = half, -1.0
    # Roots of 3a·s² + 2b·s + c = 0.
    if abs(a) < 1e-300:
        roots = (-c / (2.0 * b) if abs(b) > 1e-300 else -1.0, -1.0)
    else:
        disc = b * b - 3.0 * a * c
        if disc < 0.0:
            return -1.0
        q = math.sqrt(disc)
        roots = ((-b - q) / (3.0 * a), (-b + q) / (3.0 * a))
    for r in roots:
        if 0.0 < r < 1.0:
            dm = ((a * r + b) * r + c) * r + d0
            if abs(dm) > best:
                best, at = abs(dm), r
    return at


@njit(cache=True)
def _locate(lo, d_lo, hi, t0, anchor, par, table, period, col, state, h):
    """Return the time just past the flank crossing in (lo, hi] of the closed-form flight.

    At lo the flight is inside (δ = ``d_lo``), at hi past the flank. Newton on
    g(t) = |δ(t)| − lash/2 with g′ = sign(δ)·δ̇ from the closed form, kept in the bracket
    (bisection where a step leaves it), to 1e-10 of the flight step; the time returned is past
    the flank, and ``state`` holds the flight state there.
    """
    half = 0.5 * par[P_LASH]
    tol = 1e-10 * h
    _flight_state(hi, t0, anchor, par, table, period, col, state)
    g_lo = abs(d_lo) - half
    g_hi = abs(state[0]) - half
    x = lo + (hi - lo) * (-g_lo) / (g_hi - g_lo)
    g = 0.0
    for _ in range(60):
        _flight_state(x, t0, anchor, par, table, period, col, state)
        g = abs(state[0]) - half
        if g > 0.0:
            hi = x
        else:
            lo = x
        slope = state[1] if state[0] > 0.0 else -state[1]
        nxt = x - g / slope if slope != 0.0 else 0.5 * (lo + hi)
        if not (lo < nxt < hi):
            nxt = 0.5 * (lo + hi)
        if hi - lo <= tol or abs(nxt - x) <= tol:
            break
        x = nxt
    if g > 0.0:
        return x
    # Converged from inside: step out by growing margins, the bracket's far end at the latest.
    m = tol
    while x + m < hi:
        _flight_state(x + m, t0, anchor, par, table, period, col, state)
        if abs(state[0]) > half:
            return x + m
        m *= 10.0
    _flight_state(hi, t0, anchor, par, table, period, col, state)
    return hi


@njit(cache=True)
def _flight(t, d, v, t_end, par, table, period, col, state, anchor):
    """Fly in closed form from (t, δ, δ̇) to a flank, to t_end, or until the drag unsaturates.

    Returns (status, t, δ, δ̇, samples): status 1 crossed (landed just past the flank), 0
    reached t_end, 2 the drag is unsaturated after the returned time (integrate it).
    """
    half = 0.5 * par[P_LASH]
    h = par[P_H_FLIGHT]
    _flight_columns(table, period, t, col)
    rho = par[P_RHO0] + par[P_KAPPA] * (v - col[1]) + col[4]
    if abs(rho) <= SATURATED * par[P_EPS]:
        return 2, t, d, v, 0
    sigma = 1.0 if rho > 0.0 else -1.0
    beta = par[P_B] * par[P_VISCOUS]
    anchor[0] = d
    anchor[3] = beta
    anchor[2] = (
        par[P_B] * (par[P_COULOMB] * sigma + par[P_VISCOUS] * par[P_RHO0])
        + par[P_GROUND] * par[P_W0]
    )
    anchor[1] = v - col[1] + beta * col[3]
    anchor[4] = col[0]
    anchor[5] = col[2]
    t0 = t
    n = 0
    while t < t_end - 1e-15:
        s = min(t + h, t_end)
        _flight_state(s, t0, anchor, par, table, period, col, state)
        d1, v1, rho1 = state[0], state[1], state[2]
        n += 1
        if abs(rho1) <= SATURATED * par[P_EPS] or rho1 * sigma < 0.0:
            return 2, t, d, v, n
        crossed = abs(d1) > half
        hit = s
        if not crossed:
            r = _graze(d, v, d1, v1, s - t, half)
            if r > 0.0:
                hit = t + r * (s - t)
                _flight_state(hit, t0, anchor, par, table, period, col, state)
                crossed = abs(state[0]) > half
        if crossed:
            hi = _locate(t, d, hit, t0, anchor, par, table, period, col, state, h)
            return 1, hi, state[0], state[1], n
        t, d, v = s, d1, v1
    return 0, t, d, v, n


@njit(cache=True)
def flow(y, t0, duration, period, table, par, stats, bins):
    """Integrate the state ``y`` = [δ, δ̇] in place from t0 over ``duration`` [s].

    Accumulates into ``stats``: impacts (entries into a flank's reach), Σ δ̇² at impact
    [rad²/s²], the largest |δ̇| at impact [rad/s], time in reach [s], steps; and into ``bins``
    (empty: not) the mesh torque's integral over each of ``bins.size`` equal parts of the base
    period (trapezoidal per step, to the part holding the step's middle) [N·m·s]. Returns 0,
    −1 when the state is no longer finite, or −2 when the steps collapse (more than four times
    the steps of a whole flow in reach, plus a million for crossings: a motion the table holds
    with a jump, e.g. a record read past its end).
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
    col = np.empty(5)
    state = np.empty(3)
    anchor = np.empty(6)
    closed = True
    cap = 4.0 * duration / min(par[P_H_CONTACT], par[P_H_FLIGHT]) + 1e6
    count = 0.0
    while t < t_end - 1e-15:
        count += 1.0
        if count > cap:
            y[0], y[1] = d, v
            return -2
        if inside == 0 and closed:
            status, t, d, v, n = _flight(t, d, v, t_end, par, table, period, col, state, anchor)
            stats[S_STEPS] += n
            if status == 1:
                inside = 1
                stats[S_IMPACTS] += 1.0
                stats[S_SPEED2] += v * v
                if abs(v) > stats[S_MAX_SPEED]:
                    stats[S_MAX_SPEED] = abs(v)
                tau0 = contact_torque(d, v, par[P_K], par[P_C], par[P_LASH])
            elif status == 2:
                closed = False  # the drag is unsaturated: a Runge-Kutta step
            if not (math.isfinite(d) and math.isfinite(v)):
                y[0], y[1] = d, v
                return -1
            continue
        closed = True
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
                    # The interpolant was a little off: widen the margin on Runge-Kutta steps.
                    hc = _land_past(t, d, v, hc, h, out, par, table, period, work, inside)
                    if hc >= h:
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
