"""Compiled core of the free-gear rattle orbits (numba, ``cache=True``).

One free gear, its mesh coordinate δ (the mesh's relative angle, referred to its upstream side)
and rate δ̇ as the state, driven by the prescribed motion of the shafts it meshes with and turns
on (a periodic table). The equation, with the shafts' motion known:

    δ̈ = −A·τ_mesh(δ, δ̇) − B·τ_drag(ρ) − G·(w₀ + δ̇ − ṗ(t)) + p̈(t),
    ρ = ρ₀ + κ·(δ̇ − ṗ(t)) + ṙ(t),

τ_mesh the contact law (:func:`torsionkit.toolkit.laws.contact.torque`), τ_drag = F·tanh(ρ/ε) +
c_v·ρ the drag law (:func:`torsionkit.toolkit.laws.drag.torque`) on the gear's speed ρ relative
to its shaft, p(t) the part of δ the other shaft contributes and r(t) the part of ρ its own
shaft contributes (fluctuations), G the gear's own damping to ground over its inertia and w₀ its
mean speed times its mesh coefficient.

With the drag saturated (|ρ| > 20·ε, where tanh(ρ/ε) is ±1 to the last bit) each mode of the
contact law is linear with constant coefficients, and is solved in closed form:

- flight (|δ| ≤ lash/2) and released (in reach, the law's spring plus damper no longer
  pushing): no mesh torque; u = δ̇ − ṗ obeys

      u̇ = −λ·u − c₀ − β·ṙ(t),   λ = B·c_v·κ + G,   β = B·c_v,   c₀ = B·(F·sign ρ + c_v·ρ₀) + G·w₀,

  and with z the periodic solution of ż + λ·z = ṙ and Z its integral, w = u + β·z obeys
  ẇ = −λ·w − c₀:

      u(t) = w₀·e^{−λΔ} − c₀·Δ·φ₁(λΔ) − β·z(t),
      δ(t) = δ₀ + p(t) − p(t₀) + w₀·Δ·φ₁(λΔ) − c₀·Δ²·φ₂(λΔ) − β·(Z(t) − Z(t₀)),

  φ₁(x) = (1 − e^{−x})/x, φ₂(x) = (x − 1 + e^{−x})/x², Δ = t − t₀;
- soft contact (τ = k·x + c·ẋ, x = side·δ − lash/2 the penetration) and stiff contact
  (τ = 2k·x while the law caps its damper at its spring, just after an impact): see
  :func:`_fill`; the mode's periodic solution P is tabulated (exact per harmonic) and its
  free oscillation propagated by e^{MΔ}.

Each piece is sampled (``P_H_FLIGHT`` in flight, longer where a bound of the motion shows that
no switch can fall within the sample, :func:`_flight_step`; ``P_H_SAMPLE`` otherwise; with a
cubic check between flight samples for a grazing flight) only to detect the next mode switch,
which is then located by bracketed Newton on the closed form itself; no step error
accumulates. Where
the drag is not saturated (and throughout with ``P_RUNGE_KUTTA`` = 1, the second method the
tests compare with), fixed-step classical Runge-Kutta: the step ``P_H_CONTACT`` in reach and
``P_H_FLIGHT`` in flight, each crossing of a flank located on the step's cubic Hermite
interpolant and the step redone to land just past it, as the simulator does (a step that
starts in flight is taken without the mesh: its stages may reach past a flank, where the
contact's stiffness would act over a step far longer than its contact mode allows).

Conventions: float64 arrays, no Python objects. The forcing table holds one base period at
``N`` uniform samples, columns ``T_*`` [p̈, ṗ, ṙ, p, z, Z, then P, Ṗ, Q = ∫P of the soft and
of the stiff contact], read periodically: linearly, p, Z, P and Q by cubic Hermite with their
derivative columns. Parameter row: the ``P_*`` indices. Statistics row: the ``S_*`` indices.
"""

from __future__ import annotations

import math

import numpy as np

from torsionkit.toolkit.jit import njit
from torsionkit.toolkit.laws import contact, drag

P_A, P_B, P_KAPPA, P_K, P_C, P_LASH, P_COULOMB, P_VISCOUS, P_EPS, P_RHO0 = range(10)
P_GROUND, P_W0, P_H_CONTACT, P_H_FLIGHT, P_LAMBDA, P_H_SAMPLE = 10, 11, 12, 13, 14, 15
P_RUNGE_KUTTA = 16  # 1: Runge-Kutta throughout (the second method, for checks), 0: closed form
P_W2_SOFT, P_ALPHA_SOFT, P_W2_STIFF, P_ALPHA_STIFF = 17, 18, 19, 20  # the contact modes' ω², α
# Bounds of the shaft motion over the table, |ṗ| [rad/s], |ṙ| [rad/s], |r̈| [rad/s²], and the
# longest flight sample in units of P_H_FLIGHT (0: every flight sample P_H_FLIGHT); see
# :func:`_flight_step`.
P_PD_MAX, P_RD_MAX, P_RDD_MAX, P_LONG = 21, 22, 23, 24
N_PARAMS = 25
T_PDD, T_PD, T_RD, T_P, T_Z, T_ZI = range(6)
T_SOFT, T_STIFF = 6, 9  # each: P, Ṗ, Q of the contact mode's periodic solution
N_COLUMNS = 12
# the contact law's modes (ordered: see _fill)
FLIGHT, RELEASED, SOFT, STIFF = contact.GAP, contact.RELEASED, contact.SOFT, contact.STIFF
E_REACH, E_PEN, E_GRIP, E_CAP = range(4)  # their boundaries (see _event)
A_MODE, A_SIDE, A_T0 = 0, 1, 2  # a segment's anchor: mode, side, start time, then
A_D0, A_W0, A_C0, A_BETA, A_P0, A_ZI0 = 3, 4, 5, 6, 7, 8  # flight and released
A_W2, A_ALPHA, A_XC, A_BASE, A_EX, A_EV = 3, 4, 5, 6, 7, 8  # soft and stiff contact
N_ANCHOR = 9
SATURATED = 20.0  # |ρ|/ε beyond which tanh(ρ/ε) is ±1 in float64 (1 − tanh(20) = 8e-18)
S_IMPACTS, S_SPEED2, S_MAX_SPEED, S_CONTACT_TIME, S_STEPS = range(5)
N_STATS = 5
_PHI1 = tuple(1.0 / math.factorial(k + 1) for k in range(10))
_PHI2 = tuple(1.0 / math.factorial(k + 2) for k in range(10))
BOUND = 1e100  # [rad/s] a mesh rate beyond it has diverged (NaN fails the test too)
MIN_STEP = 1e-12  # [s] shortest step cut at a crossing (time still advances in float64)


@njit(cache=True, inline="always")
def _mesh(d, v, par):
    """Return the mesh torque by the element's contact law. [N·m]"""
    return contact.torque(d, v, par[P_K], par[P_C], par[P_LASH])[0]


@njit(cache=True, inline="always")
def _forcing(table, period, t, out):
    """Interpolate the table's p̈, ṗ, ṙ at t into out[0:3] (the Runge-Kutta path)."""
    i, j, s, _ = _cell(table, period, t)
    out[0] = _lin(table, i, j, s, T_PDD)
    out[1] = _lin(table, i, j, s, T_PD)
    out[2] = _lin(table, i, j, s, T_RD)


@njit(cache=True, inline="always")
def acceleration(t, d, v, par, table, period, work, flight):
    """δ̈ at time t [s] for δ [rad], δ̇ [rad/s]; the mesh left out in ``flight``. [rad/s²]"""
    _forcing(table, period, t, work)
    tau_m = 0.0 if flight else _mesh(d, v, par)
    rho = par[P_RHO0] + par[P_KAPPA] * (v - work[1]) + work[2]
    tau_d = drag.torque(rho, par[P_COULOMB], par[P_VISCOUS], par[P_EPS])[0]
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
        if (1 if _reach(out[0], half) else 0) != inside:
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
def _cell(table, period, t):
    """Return (i, j, s, dt): the table's cell holding t, its fraction s in it, its width [s]."""
    n = table.shape[0]
    u = t / period
    x = (u - math.floor(u)) * n
    i = int(x)
    if i >= n:
        i = n - 1
    return i, (i + 1 if i + 1 < n else 0), x - i, period / n


@njit(cache=True, inline="always")
def _herm(table, i, j, s, dt, c, dc):
    """Value and time derivative at s of the cubic Hermite of column c, node slopes column dc."""
    s2 = s * s
    s3 = s2 * s
    yi, yj, di, dj = table[i, c], table[j, c], table[i, dc], table[j, dc]
    value = (2 * s3 - 3 * s2 + 1) * yi + (3 * s2 - 2 * s3) * yj
    value += dt * ((s3 - 2 * s2 + s) * di + (s3 - s2) * dj)
    slope = (6 * s2 - 6 * s) / dt * (yi - yj) + (3 * s2 - 4 * s + 1) * di + (3 * s2 - 2 * s) * dj
    return value, slope


@njit(cache=True, inline="always")
def _lin(table, i, j, s, c):
    return (1.0 - s) * table[i, c] + s * table[j, c]


@njit(cache=True, inline="always")
def _reach(d, half):
    """Return whether δ is beyond the free play (the contact law's ``in_reach``)."""
    return contact.in_reach(d, 2.0 * half)


@njit(cache=True, inline="always")
def _mode(d, v, k, c, half):
    """Return (mode, side) of the contact law at δ, δ̇; ``half`` = lash/2.

    The law's own pieces: :func:`torsionkit.toolkit.laws.contact.mode`.
    """
    return contact.mode(d, v, k, c, 2.0 * half)


@njit(cache=True, inline="always")
def _modes(par):
    """Return ((ω², α) soft, (ω², α) stiff) of the contact modes (see ``_fill``).

    Given in the parameter row by the caller, from the same coefficients as the table's
    periodic solutions P of the modes
    (:func:`torsionkit.nonlinear.harmonic.free_gears.contact_modes`).
    """
    return (par[P_W2_SOFT], par[P_ALPHA_SOFT]), (par[P_W2_STIFF], par[P_ALPHA_STIFF])


@njit(cache=True, inline="always")
def _anchor(t, d, v, mode, side, sigma, par, table, period, anc):
    """Set the segment ``anc`` of ``mode`` starting at (t, δ, δ̇); see :func:`_state`."""
    beta = par[P_B] * par[P_VISCOUS]
    c0 = par[P_B] * (par[P_COULOMB] * sigma + par[P_VISCOUS] * par[P_RHO0])
    c0 += par[P_GROUND] * par[P_W0]
    anc[A_MODE] = mode
    anc[A_SIDE] = side
    anc[A_T0] = t
    i, j, s, dt = _cell(table, period, t)
    if mode <= RELEASED:  # no mesh torque
        p, pd = _herm(table, i, j, s, dt, T_P, T_PD)
        zi, z = _herm(table, i, j, s, dt, T_ZI, T_Z)
        anc[A_D0] = d
        anc[A_W0] = v - pd + beta * z
        anc[A_C0] = c0
        anc[A_BETA] = beta
        anc[A_P0] = p
        anc[A_ZI0] = zi
        return
    (w_soft, a_soft), (w_stiff, a_stiff) = _modes(par)
    if mode == SOFT:
        w2, alpha, base = w_soft, a_soft, T_SOFT
    else:
        w2, alpha, base = w_stiff, a_stiff, T_STIFF
    pp, ppd = _herm(table, i, j, s, dt, base, base + 1)
    xc = -c0 / w2
    anc[A_W2] = w2
    anc[A_ALPHA] = alpha
    anc[A_XC] = xc
    anc[A_BASE] = base
    anc[A_EX] = side * d - 0.5 * par[P_LASH] - side * (pp + xc)
    anc[A_EV] = side * v - side * ppd


@njit(cache=True, inline="always")
def _propagator(w2, alpha, dt):
    """Return e^{M·dt} of M = [[0, 1], [−ω², −2α]] as (m11, m12, m21, m22)."""
    q = w2 - alpha * alpha
    if q > 0.0:
        wd = math.sqrt(q)
        cs, sn = math.cos(wd * dt), math.sin(wd * dt) / wd
    elif q < 0.0:
        wd = math.sqrt(-q)
        cs, sn = math.cosh(wd * dt), math.sinh(wd * dt) / wd
    else:
        cs, sn = 1.0, dt
    e = math.exp(-alpha * dt)
    return e * (cs + alpha * sn), e * sn, -e * w2 * sn, e * (cs - alpha * sn)


@njit(cache=True, inline="always")
def _fill(t, anc, par, table, period, out, xh, vh):
    """Closed-form state at t of the segment ``anc`` into out = [δ, δ̇, ρ, x_h, v_h, Q, δ̈].

    Flight and released (no mesh torque): the flight's closed form (module docstring).
    Soft (τ = k·x + c·ẋ) and stiff (τ = 2k·x, the law's damper capped at its spring) contact,
    x = side·δ − lash/2 the penetration: ẍ + 2α·ẋ + ω²·x = side·(f(t) − c₀),
    f = p̈ + λ·ṗ − β·ṙ, solved as x = side·(P(t) − c₀/ω²) + x_h with P the table's periodic
    solution for the mode and (x_h, v_h) = e^{MΔ}·(x_h, v_h)(t₀) the free part, given here;
    Q = ∫P. δ̈ from the equation itself.
    """
    i, j, s, dt = _cell(table, period, t)
    mode = anc[A_MODE]
    side = anc[A_SIDE]
    delta_t = t - anc[A_T0]
    rd = _lin(table, i, j, s, T_RD)
    pdd = _lin(table, i, j, s, T_PDD)
    if mode <= RELEASED:  # no mesh torque
        lam = par[P_LAMBDA]
        p1, p2 = phi(lam * delta_t)
        p, pd = _herm(table, i, j, s, dt, T_P, T_PD)
        zi, z = _herm(table, i, j, s, dt, T_ZI, T_Z)
        w = anc[A_W0] * math.exp(-lam * delta_t) - anc[A_C0] * delta_t * p1
        u = w - anc[A_BETA] * z
        out[0] = (
            anc[A_D0]
            + p
            - anc[A_P0]
            + anc[A_W0] * delta_t * p1
            - anc[A_C0] * delta_t * delta_t * p2
            - anc[A_BETA] * (zi - anc[A_ZI0])
        )
        out[1] = pd + u
        out[2] = par[P_RHO0] + par[P_KAPPA] * u + rd
        out[3] = u  # (flight: u = δ̇ − ṗ in the free part's slot, for _flight_step)
        out[6] = pdd - lam * u - anc[A_C0] - anc[A_BETA] * rd
        return
    base = int(anc[A_BASE])
    pp, ppd = _herm(table, i, j, s, dt, base, base + 1)
    qq, _ = _herm(table, i, j, s, dt, base + 2, base)
    w2, alpha = anc[A_W2], anc[A_ALPHA]
    x = side * (pp + anc[A_XC]) + xh
    xd = side * ppd + vh
    pd = _lin(table, i, j, s, T_PD)
    lam = par[P_LAMBDA]
    force = pdd + lam * pd - par[P_B] * par[P_VISCOUS] * rd
    out[0] = side * (x + 0.5 * par[P_LASH])
    out[1] = side * xd
    out[2] = par[P_RHO0] + par[P_KAPPA] * (out[1] - pd) + rd
    out[3] = xh
    out[4] = vh
    out[5] = qq
    out[6] = side * (side * (force + anc[A_XC] * w2) - w2 * x - 2.0 * alpha * xd)


@njit(cache=True, inline="always")
def _state(t, anc, par, table, period, out):
    """Closed-form state at t of the segment ``anc`` (see :func:`_fill`)."""
    xh, vh = 0.0, 0.0
    if anc[A_MODE] >= SOFT:
        m11, m12, m21, m22 = _propagator(anc[A_W2], anc[A_ALPHA], t - anc[A_T0])
        xh = m11 * anc[A_EX] + m12 * anc[A_EV]
        vh = m21 * anc[A_EX] + m22 * anc[A_EV]
    _fill(t, anc, par, table, period, out, xh, vh)


@njit(cache=True, inline="always")
def _event(which, st, side, k, c, half):
    """Return (g, ġ) of event function ``which`` at the state st = [δ, δ̇, …, δ̈] (index 6).

    E_REACH: |δ| − lash/2; E_PEN: the penetration x = side·δ − lash/2; E_GRIP: k·x + c·ẋ, the
    law's spring plus damper; E_CAP: c·ẋ − k·x.
    """
    d, v, acc = st[0], st[1], st[6]
    if which == E_REACH:
        return abs(d) - half, (v if d >= 0.0 else -v)
    x = side * d - half
    if which == E_PEN:
        return x, side * v
    if which == E_GRIP:
        return k * x + c * side * v, side * (k * v + c * acc)
    return c * side * v - k * x, side * (c * acc - k * v)


@njit(cache=True, inline="always")
def _left(mode, which, g):
    """Whether event function ``which`` at value g has left ``mode``."""
    if which == E_REACH:
        return g > 0.0
    if which == E_PEN:
        return g <= 0.0
    if which == E_GRIP:
        return g > 0.0 if mode == RELEASED else g <= 0.0
    return g > 0.0 if mode == SOFT else g <= 0.0


@njit(cache=True, inline="always")
def _locate(lo, hi, st_lo, st_hi, anc, par, table, period, tmp, tol):
    """Return the first time in (lo, hi] at which the segment leaves its mode, to ``tol``.

    At lo the segment is in its mode (state ``st_lo``), at hi not (``st_hi``). Each event
    function of the mode that has left it at hi is located by Newton (its rate from the closed
    form and the equation), kept in its bracket by bisection; the earliest is returned, a time
    at which the mode has been left (the bracket's far end if a step past the root does not).
    """
    k, c, half = par[P_K], par[P_C], 0.5 * par[P_LASH]
    mode = int(anc[A_MODE])
    side = anc[A_SIDE]
    best = hi
    first = E_REACH if mode == FLIGHT else E_PEN
    last = E_REACH if mode == FLIGHT else (E_GRIP if mode == RELEASED else E_CAP)
    for which in range(first, last + 1):
        if mode == STIFF and which == E_GRIP:
            continue
        g_b, _ = _event(which, st_hi, side, k, c, half)
        if not _left(mode, which, g_b):
            continue
        a, b = lo, min(hi, best)
        g_a, _ = _event(which, st_lo, side, k, c, half)
        x = a + (b - a) * g_a / (g_a - g_b) if g_a != g_b else 0.5 * (a + b)
        for _ in range(100):
            if not (a < x < b):
                x = 0.5 * (a + b)
            _state(x, anc, par, table, period, tmp)
            g, rate = _event(which, tmp, side, k, c, half)
            left = _left(mode, which, g)
            if left:
                b = x
            else:
                a = x
            if b - a <= tol:
                break
            step = -g / rate if rate != 0.0 else 0.0
            if abs(step) <= tol:
                if left:
                    break  # the root is within the tolerance before x = b
                # Not past a root: a point where g touches zero without crossing (e.g. the
                # exit the segment started at), or one just before the root: step past it by
                # the tolerance, else bisect.
                x = x + tol if x + tol < b else 0.5 * (a + b)
                _state(x, anc, par, table, period, tmp)
                g, rate = _event(which, tmp, side, k, c, half)
                if _left(mode, which, g):
                    b = x
                    break
                a = x
                x = 0.5 * (a + b)
            else:
                x = x + step
        if b < best:
            best = b
    return best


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


@njit(cache=True, inline="always")
def _deposit(bins, period, a, b, impulse):
    """Spread ``impulse`` [N·m·s] over the bins [a, b] covers, in proportion to the overlap."""
    nb = bins.size
    width = period / nb
    length = (b - a) / width
    if length <= 0.0:
        return
    rate = impulse / length
    x = (a / period - math.floor(a / period)) * nb
    rest = length
    while rest > 0.0:
        i = int(x)
        if i >= nb:
            x -= nb
            i = int(x)
        take = min(i + 1.0 - x, rest)
        bins[i] += rate * take
        x += take
        rest -= take


@njit(cache=True, inline="always")
def _flight_step(st, anc, par, half, sat):
    """Return the next flight sample: P_H_FLIGHT, longer where no switch can fall within it.

    In flight u = δ̇ − ṗ obeys u̇ = −λ·u − c₀ − β·ṙ, so over Δ, |u| ≤ |u₀| + (|c₀| + β·R)·Δ
    and |δ − δ₀| ≤ (V + |u₀|)·Δ + ½·(|c₀| + β·R)·Δ² (V, R, R' the bounds of |ṗ|, |ṙ|, |r̈|):
    no flank is reached while that stays below lash/2 − |δ₀|; and |ρ − ρ₀| ≤ κ·(λ·U + |c₀| +
    β·R)·Δ + R'·Δ, U the bound of |u|: the drag stays saturated while |ρ₀| minus that exceeds
    20·ε. The sample is the shorter of the two (nine tenths of the first), at most P_LONG
    flight samples and at least one.
    """
    h = par[P_H_FLIGHT]
    longest = par[P_LONG] * h
    if longest <= h:
        return h
    c0 = abs(anc[A_C0])
    drive = c0 + abs(anc[A_BETA]) * par[P_RD_MAX]
    u0 = abs(st[3])
    room = half - abs(st[0])
    b = par[P_PD_MAX] + u0
    reach = 2.0 * room / (b + math.sqrt(b * b + 2.0 * drive * room))
    rate = abs(par[P_KAPPA]) * (par[P_LAMBDA] * (u0 + drive * longest) + drive) + par[P_RDD_MAX]
    margin = abs(st[2]) - sat
    step = min(0.9 * reach, longest)
    if rate > 0.0:
        step = min(step, margin / rate)
    return max(step, h)


@njit(cache=True)
def _exact(t, d, v, t_end, par, table, period, stats, bins, anc, st, sb, tmp, cap, steps):
    """Integrate in closed form, segment by segment, to t_end or until the drag unsaturates.

    ``steps``: e^{M·h} of the soft and the stiff mode over one sample h (flattened, 8).
    Returns (status, t, δ, δ̇): status 0 at t_end, 2 the drag is unsaturated after t (take a
    Runge-Kutta step), −2 the segments collapsed (more than ``cap``).
    """
    k, c, half = par[P_K], par[P_C], 0.5 * par[P_LASH]
    sat = SATURATED * par[P_EPS]
    i, j, s, _ = _cell(table, period, t)
    rho = par[P_RHO0] + par[P_KAPPA] * (v - _lin(table, i, j, s, T_PD))
    rho += _lin(table, i, j, s, T_RD)
    if abs(rho) <= sat:
        return 2, t, d, v
    sigma = 1.0 if rho > 0.0 else -1.0
    mode, side = _mode(d, v, k, c, half)
    _anchor(t, d, v, mode, side, sigma, par, table, period, anc)
    _state(t, anc, par, table, period, st)
    st[0], st[1] = d, v
    nb = bins.size
    count = 0
    while t < t_end - 1e-15:
        count += 1
        if count > cap:
            return -2, t, st[0], st[1]
        h = _flight_step(st, anc, par, half, sat) if mode == FLIGHT else par[P_H_SAMPLE]
        b = t + h
        if b >= t_end:
            b = t_end
            _state(b, anc, par, table, period, sb)
        elif mode >= SOFT:
            # A full sample: the free part by the sample's propagator.
            r = 0 if mode == SOFT else 4
            xh = steps[r] * st[3] + steps[r + 1] * st[4]
            vh = steps[r + 2] * st[3] + steps[r + 3] * st[4]
            _fill(b, anc, par, table, period, sb, xh, vh)
        else:
            _state(b, anc, par, table, period, sb)
        if abs(sb[2]) <= sat or sb[2] * sigma < 0.0:
            return 2, t, st[0], st[1]
        switched = _mode(sb[0], sb[1], k, c, half)[0] != mode
        if not switched and mode == FLIGHT:
            r = _graze(st[0], st[1], sb[0], sb[1], b - t, half)
            if r > 0.0:
                _state(t + r * (b - t), anc, par, table, period, tmp)
                if _reach(tmp[0], half):
                    b = t + r * (b - t)
                    for q in range(7):
                        sb[q] = tmp[q]
                    switched = True
        if switched:
            b = _locate(t, b, st, sb, anc, par, table, period, tmp, 1e-10 * h)
            _state(b, anc, par, table, period, sb)
        if not (abs(sb[0]) < 10.0 * par[P_LASH] + 1.0 and abs(sb[1]) < BOUND):
            return -1, b, sb[0], sb[1]
        stats[S_STEPS] += 1.0
        if mode != FLIGHT:
            stats[S_CONTACT_TIME] += b - t
        if nb > 0 and mode >= SOFT:
            # ∫x dt: the periodic part side·(Q + x_c·t) and the free part M⁻¹·Δ(x_h, v_h).
            w2, alpha = anc[A_W2], anc[A_ALPHA]
            x_a = side * st[0] - half
            x_b = side * sb[0] - half
            integral = side * (sb[5] - st[5] + anc[A_XC] * (b - t))
            integral -= (2.0 * alpha * (sb[3] - st[3]) + (sb[4] - st[4])) / w2
            if mode == SOFT:
                impulse = side * (k * integral + c * (x_b - x_a))
            else:
                impulse = side * 2.0 * k * integral
            _deposit(bins, period, t, b, impulse)
        t = b
        for q in range(7):
            st[q] = sb[q]
        if switched:
            new, new_side = _mode(st[0], st[1], k, c, half)
            if new == mode:
                continue  # located on the boundary itself: the next sample decides
            if mode == FLIGHT:
                stats[S_IMPACTS] += 1.0
                stats[S_SPEED2] += st[1] * st[1]
                if abs(st[1]) > stats[S_MAX_SPEED]:
                    stats[S_MAX_SPEED] = abs(st[1])
            mode, side = new, new_side
            d0, v0 = st[0], st[1]
            _anchor(t, d0, v0, mode, side, sigma, par, table, period, anc)
            _state(t, anc, par, table, period, st)
            st[0], st[1] = d0, v0
    return 0, t, st[0], st[1]


@njit(cache=True, nogil=True)
def flow(y, t0, duration, period, table, par, stats, bins):
    """Integrate the state ``y`` = [δ, δ̇] in place from t0 over ``duration`` [s].

    Accumulates into ``stats``: impacts (entries into a flank's reach), Σ δ̇² at impact
    [rad²/s²], the largest |δ̇| at impact [rad/s], time in reach [s], steps; and into ``bins``
    (empty: not) the mesh torque's integral over each of ``bins.size`` equal parts of the base
    period (exact per closed-form piece, spread over the parts it covers; trapezoidal per
    Runge-Kutta step, to the part holding its middle) [N·m·s]. Returns 0,
    −1 when the state is no longer finite or has left the mesh (|δ| beyond ten lashes plus
    1 rad, or |δ̇| beyond ``BOUND``), −3 when a step is not positive, or −2 when the
    steps collapse (more than four times
    the steps of a whole flow in reach, plus a million for crossings: a motion the table holds
    with a jump, e.g. a record read past its end).
    """
    if not (par[P_H_CONTACT] > 0.0 and par[P_H_FLIGHT] > 0.0 and par[P_H_SAMPLE] > 0.0):
        return -3
    work = np.empty(3)
    out = np.empty(3)
    half = 0.5 * par[P_LASH]
    t = t0
    t_end = t0 + duration
    d, v = y[0], y[1]
    inside = 1 if _reach(d, half) else 0
    nb = bins.size
    tau0 = _mesh(d, v, par)
    # The free oscillation over one sample, per contact mode: once per flow (the Runge-Kutta
    # fallback re-enters the closed form after every step).
    (w_soft, a_soft), (w_stiff, a_stiff) = _modes(par)
    steps = np.empty(8)
    steps[0], steps[1], steps[2], steps[3] = _propagator(w_soft, a_soft, par[P_H_SAMPLE])
    steps[4], steps[5], steps[6], steps[7] = _propagator(w_stiff, a_stiff, par[P_H_SAMPLE])
    anc = np.empty(N_ANCHOR)
    st = np.empty(7)
    sb = np.empty(7)
    tmp = np.empty(7)
    exact = par[P_RUNGE_KUTTA] == 0.0
    closed = exact
    cap = 4.0 * duration / min(par[P_H_CONTACT], par[P_H_FLIGHT], par[P_H_SAMPLE]) + 1e6
    count = 0.0
    while t < t_end - 1e-15:
        count += 1.0
        if count > cap:
            y[0], y[1] = d, v
            return -2
        if closed:
            status, t, d, v = _exact(
                t, d, v, t_end, par, table, period, stats, bins, anc, st, sb, tmp, cap, steps
            )
            if status < 0:
                y[0], y[1] = d, v
                return status
            if status == 2:
                closed = False  # the drag is unsaturated: a Runge-Kutta step
            inside = 1 if _reach(d, half) else 0
            tau0 = _mesh(d, v, par)
            continue
        closed = exact
        h = par[P_H_CONTACT] if inside == 1 else par[P_H_FLIGHT]
        h = min(h, t_end - t)
        _rk4(t, d, v, h, par, table, period, work, out, inside == 0)
        d1, v1 = out[0], out[1]
        now = 1 if _reach(d1, half) else 0
        if now != inside:
            # Locate the crossing on the Hermite interpolant; redo the step to just past it.
            lo, hi = 0.0, 1.0
            for _ in range(50):
                mid = 0.5 * (lo + hi)
                dm = _hermite(d, v, d1, v1, h, mid)
                if (1 if _reach(dm, half) else 0) == inside:
                    lo = mid
                else:
                    hi = mid
            if hi < 1.0:
                full_d, full_v = d1, v1
                hc = max(h * min(hi * (1.0 + 1e-9) + 1e-12, 1.0), MIN_STEP)
                _rk4(t, d, v, hc, par, table, period, work, out, inside == 0)
                if (1 if _reach(out[0], half) else 0) == inside:
                    # The interpolant was a little off: widen the margin on Runge-Kutta steps.
                    hc = _land_past(t, d, v, hc, h, out, par, table, period, work, inside)
                    if hc >= h:
                        out[0], out[1] = full_d, full_v
                d1, v1 = out[0], out[1]
                h = hc
            now = 1 if _reach(d1, half) else 0
        if inside == 1:
            stats[S_CONTACT_TIME] += h
        if now == 1 and inside == 0:
            stats[S_IMPACTS] += 1.0
            stats[S_SPEED2] += v1 * v1
            if abs(v1) > stats[S_MAX_SPEED]:
                stats[S_MAX_SPEED] = abs(v1)
        if nb > 0:
            tau1 = _mesh(d1, v1, par)
            if tau0 != 0.0 or tau1 != 0.0:
                b = int(((t + 0.5 * h) / period) % 1.0 * nb)
                bins[min(b, nb - 1)] += 0.5 * (tau0 + tau1) * h
            tau0 = tau1
        inside = now
        t += h
        d, v = d1, v1
        stats[S_STEPS] += 1.0
        if not (abs(d) < 10.0 * par[P_LASH] + 1.0 and abs(v) < BOUND):
            y[0], y[1] = d, v
            return -1
    y[0], y[1] = d, v
    return 0


@njit(cache=True)
def linear_response(phi_m, gamma0, gamma1, force):
    """Return the states [x, ẋ] at the samples of x_{i+1} = Φ·x_i + Γ₀·f_i + Γ₁·(f_{i+1} − f_i).

    From rest at the first sample: a linear system's exact response to a forcing linear between
    its samples (Φ, Γ₀, Γ₁ of the first-order hold).
    """
    n = force.size
    out = np.zeros((n, 2))
    for i in range(n - 1):
        df = force[i + 1] - force[i]
        for r in range(2):
            out[i + 1, r] = (
                phi_m[r, 0] * out[i, 0]
                + phi_m[r, 1] * out[i, 1]
                + gamma0[r] * force[i]
                + gamma1[r] * df
            )
    return out
