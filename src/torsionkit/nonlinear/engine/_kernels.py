"""Compiled kernels of the crank-angle resolved engine (numba, ``cache=True``).

Conventions: float64 scalars and arrays only, no Python objects. Angles in rad; a cylinder's
local angle φ ∈ [0, 4π) has firing TDC at 0 and gas-exchange TDC at 2π; around firing TDC the
combustion angle φ_c = φ − 4π for φ ≥ 2π is used so that compression and expansion are
contiguous. The same functions run as plain Python under ``NUMBA_DISABLE_JIT=1`` (tests do this);
``.py_func`` of each is its pure-Python twin.

Engine parameters are packed in one array ``P`` with the indices below; per-cylinder controls in
``U = [p_im, afr, theta_start, burn_duration, firing]``. Gas: ideal, R = 287 J/(kg·K), cp linear
in T: cp = CP0 + CP1·T (air and burned gas alike: the single-zone simplification, stated).
"""

from __future__ import annotations

import math

import numpy as np

from torsionkit.toolkit.jit import njit

R_GAS = 287.0
CP0 = 950.0
CP1 = 0.2

# Indices into the parameter array P.
BORE, CRANK, ROD, OFFSET, VC, AREA = 0, 1, 2, 3, 4, 5
IV_N, IV_D, IV_L, IV_OPEN, IV_DUR = 6, 7, 8, 9, 10
EV_N, EV_D, EV_L, EV_OPEN, EV_DUR = 11, 12, 13, 14, 15
CD, T_IM, P_EM, T_EM, T_WALL = 16, 17, 18, 19, 20
C1, C1_GE, C2, LHV, ETA_C = 21, 22, 23, 24, 25
W_A, W_M, PRE_FRAC, PRE_M, PRE_RATIO = 26, 27, 28, 29, 30
P_CC, M_OSC, DIESEL, WOSCHNI_K, N_PARAMS = 31, 32, 33, 34, 35

# Indices into a per-cylinder control vector U.
U_PIM, U_AFR, U_START, U_DUR, U_FIRE, N_CONTROLS = 0, 1, 2, 3, 4, 5

FOUR_PI = 4.0 * math.pi
TWO_PI = 2.0 * math.pi


@njit(cache=True)
def piston_travel(theta, r, rod, offset):
    """Piston travel from TDC with pin offset e. [m]"""
    top = math.sqrt((rod + r) ** 2 - offset**2)
    u = r * math.sin(theta) - offset
    return top - (r * math.cos(theta) + math.sqrt(rod * rod - u * u))


@njit(cache=True)
def piston_lever(theta, r, rod, offset):
    """dx/dθ with pin offset. [m/rad]"""
    u = r * math.sin(theta) - offset
    s = math.sqrt(rod * rod - u * u)
    return r * math.sin(theta) + u * r * math.cos(theta) / s


@njit(cache=True)
def piston_lever_derivative(theta, r, rod, offset):
    """d²x/dθ² with pin offset. [m/rad²]"""
    u = r * math.sin(theta) - offset
    du = r * math.cos(theta)
    ddu = -r * math.sin(theta)
    s = math.sqrt(rod * rod - u * u)
    return r * math.cos(theta) + (du * du + u * ddu) / s + u * u * du * du / s**3


@njit(cache=True)
def cp_gas(t):
    """Specific heat at constant pressure. [J/(kg·K)]"""
    return CP0 + CP1 * t


@njit(cache=True)
def enthalpy(t):
    """Specific enthalpy, ∫cp dT from 0 K. [J/kg]"""
    return CP0 * t + 0.5 * CP1 * t * t


@njit(cache=True)
def internal_energy(t):
    """Specific internal energy, h − R·T. [J/kg]"""
    return enthalpy(t) - R_GAS * t


@njit(cache=True)
def gamma_gas(t):
    """Ratio of specific heats at temperature t [K]. [-]"""
    cp = cp_gas(t)
    return cp / (cp - R_GAS)


@njit(cache=True)
def flow_function(pr, gamma):
    """Compressible orifice flow function Ψ(p_down/p_up), choked below the critical ratio. [-]"""
    critical = (2.0 / (gamma + 1.0)) ** (gamma / (gamma - 1.0))
    if pr <= critical:
        return math.sqrt(gamma) * (2.0 / (gamma + 1.0)) ** ((gamma + 1.0) / (2.0 * (gamma - 1.0)))
    if pr >= 1.0:
        return 0.0
    term = pr ** (2.0 / gamma) - pr ** ((gamma + 1.0) / gamma)
    return math.sqrt(max(2.0 * gamma / (gamma - 1.0) * term, 0.0))


@njit(cache=True)
def orifice_flow(area, p_up, t_up, p_down):
    """Mass flow through an orifice of effective area [m²] from upstream to downstream. [kg/s]"""
    if area <= 0.0 or p_up <= 0.0:
        return 0.0
    return area * p_up / math.sqrt(R_GAS * t_up) * flow_function(p_down / p_up, gamma_gas(t_up))


@njit(cache=True)
def valve_lift(phi, opening, duration, max_lift):
    """Valve lift, a sin² profile over the open window (wrapped in the 720° cycle). [m]"""
    s = (phi - opening) % FOUR_PI
    if s >= duration:
        return 0.0
    return max_lift * math.sin(math.pi * s / duration) ** 2


@njit(cache=True)
def valve_area(lift, diameter, count, cd):
    """Effective area: C_D × curtain area π·d·L, capped at the port area π·d²/4, × count. [m²]"""
    return cd * count * min(math.pi * diameter * lift, 0.25 * math.pi * diameter * diameter)


@njit(cache=True)
def woschni_coefficient(bore, p, t, w):
    """Woschni heat-transfer coefficient, p in Pa converted to kPa. [W/(m²·K)]"""
    # One exponential of a sum of logarithms: the same value as the product of powers.
    return 3.26 * math.exp(
        -0.2 * math.log(bore) + 0.8 * math.log(p / 1000.0 * w) - 0.55 * math.log(t)
    )


@njit(cache=True)
def wiebe(phi_c, start, duration, a, m):
    """Burnt fraction and its angle derivative, x_b = 1 − exp(−a·((φ−φ_s)/Δφ)^(m+1))."""
    if phi_c <= start:
        return 0.0, 0.0
    y = (phi_c - start) / duration
    ym = y**m
    e = math.exp(-a * ym * y)
    return 1.0 - e, a * (m + 1.0) / duration * ym * e


@njit(cache=True)
def burn_rate(phi_c, P, start, duration):
    """Return the burnt fraction and its rate (single SI Wiebe, or diesel double Wiebe)."""
    if P[DIESEL] < 0.5 or P[PRE_FRAC] <= 0.0:
        return wiebe(phi_c, start, duration, P[W_A], P[W_M])
    beta = P[PRE_FRAC]
    x1, d1 = wiebe(phi_c, start, P[PRE_RATIO] * duration, P[W_A], P[PRE_M])
    x2, d2 = wiebe(phi_c, start, duration, P[W_A], P[W_M])
    return beta * x1 + (1.0 - beta) * x2, beta * d1 + (1.0 - beta) * d2


@njit(cache=True)
def cylinder_volume(phi, P):
    """Cylinder volume at local angle φ. [m³]"""
    return P[VC] + P[AREA] * piston_travel(phi, P[CRANK], P[ROD], P[OFFSET])


@njit(cache=True)
def combustion_angle(phi):
    """Local angle mapped to (−2π, 2π] around firing TDC. [rad]"""
    return phi - FOUR_PI if phi > TWO_PI else phi


@njit(cache=True)
def cylinder_rhs(phi, m, t, omega, P, U, latch, out):
    """Angle derivatives of one cylinder's mass and temperature; writes flows into ``out``.

    Parameters: φ local angle [rad], m mass [kg], t temperature [K], ω crank speed [rad/s],
    P engine parameters, U this cylinder's controls, latch = [fuel mass, p_ivc, V_ivc, T_ivc]
    of the current cycle. ``out`` receives [dm/dφ, dT/dφ, p, V, dV/dφ, heat-release rate dQ/dφ,
    wall heat dQw/dφ, intake flow, exhaust flow, x′, x″].
    """
    # Crank kinematics once (sin and cos shared): travel, lever x′ and its derivative x″.
    r, rod, e = P[CRANK], P[ROD], P[OFFSET]
    sn, cs = math.sin(phi), math.cos(phi)
    u = r * sn - e
    root = math.sqrt(rod * rod - u * u)
    lever = r * sn + u * r * cs / root
    out[9] = lever
    out[10] = r * cs + (r * r * cs * cs - u * r * sn) / root + u * u * r * r * cs * cs / root**3
    v = P[VC] + P[AREA] * (math.sqrt((rod + r) ** 2 - e * e) - (r * cs + root))
    dv = P[AREA] * lever
    p = m * R_GAS * t / v
    # Valves: signed flows into the cylinder [kg/s] and the enthalpy they carry [W].
    lift_i = valve_lift(phi, P[IV_OPEN], P[IV_DUR], P[IV_L])
    lift_e = valve_lift(phi, P[EV_OPEN], P[EV_DUR], P[EV_L])
    a_i = valve_area(lift_i, P[IV_D], P[IV_N], P[CD])
    a_e = valve_area(lift_e, P[EV_D], P[EV_N], P[CD])
    p_im = U[U_PIM]
    h_cyl = enthalpy(t)
    if p_im >= p:
        mi = orifice_flow(a_i, p_im, P[T_IM], p)
        hi = mi * enthalpy(P[T_IM])
    else:
        mi = -orifice_flow(a_i, p, t, p_im)
        hi = mi * h_cyl
    if P[P_EM] >= p:
        me = orifice_flow(a_e, P[P_EM], P[T_EM], p)
        he = me * enthalpy(P[T_EM])
    else:
        me = -orifice_flow(a_e, p, t, P[P_EM])
        he = me * h_cyl
    # Combustion.
    phi_c = combustion_angle(phi)
    xb, dxb = 0.0, 0.0
    if U[U_FIRE] > 0.5:
        xb, dxb = burn_rate(phi_c, P, U[U_START], U[U_DUR])
    dq = P[ETA_C] * latch[0] * P[LHV] * dxb  # [J/rad]
    # Woschni: gas exchange while a valve is open, motored pressure from IVC on.
    mean_piston_speed = 2.0 * P[CRANK] * omega / math.pi * 2.0
    gas_exchange = lift_i > 0.0 or lift_e > 0.0
    c1 = P[C1_GE] if gas_exchange else P[C1]
    w = c1 * mean_piston_speed
    if not gas_exchange and latch[1] > 0.0 and 0.0 < xb < 1.0:
        p_motored = latch[1] * (latch[2] / v) ** 1.32
        vd = P[AREA] * 2.0 * P[CRANK]
        w += P[C2] * vd * latch[3] / (latch[1] * latch[2]) * max(p - p_motored, 0.0)
    # Woschni with the bore factor 3.26·B^-0.2 precomputed (P[WOSCHNI_K]); p in kPa.
    h_w = P[WOSCHNI_K] * math.exp(0.8 * math.log(p / 1000.0 * max(w, 1e-3)) - 0.55 * math.log(t))
    area_w = 2.0 * P[AREA] + math.pi * P[BORE] * v / P[AREA]
    dqw = h_w * area_w * (t - P[T_WALL]) / omega  # [J/rad]
    # Mass and energy, per radian: d(m u)/dφ = dQ − dQw − p dV/dφ + (H_in − H_out)/ω.
    dm = (mi + me) / omega
    cv = cp_gas(t) - R_GAS
    dt_ = (dq - dqw - p * dv + (hi + he) / omega - internal_energy(t) * dm) / (m * cv)
    out[0] = dm
    out[1] = dt_
    out[2] = p
    out[3] = v
    out[4] = dv
    out[5] = dq
    out[6] = dqw
    out[7] = mi
    out[8] = me


@njit(cache=True)
def _between(a, b, event):
    """Tell whether the local angle passed ``event`` going from a to b (wrapping at 4π)."""
    if b >= a:
        return a < event <= b
    return event > a or event <= b


@njit(cache=True)
def run_cycles(P, U, omega, step, cycles, m0, t0):
    """Integrate one cylinder over ``cycles`` cycles at constant speed (RK4 in angle).

    Returns the last cycle's traces sampled at each step: angle, pressure, temperature, mass,
    heat-release rate, and the per-cycle record [fuel mass, trapped mass, residual mass].
    """
    n = int(FOUR_PI / step + 0.5)
    h = FOUR_PI / n
    traces = np.zeros((6, n))
    record = np.zeros(3)
    latch = np.zeros(4)
    k1 = np.zeros(11)
    k2 = np.zeros(11)
    k3 = np.zeros(11)
    k4 = np.zeros(11)
    m, t = m0, t0
    ivc = (P[IV_OPEN] + P[IV_DUR]) % FOUR_PI
    evc = (P[EV_OPEN] + P[EV_DUR]) % FOUR_PI
    residual = 0.0
    afr = U[U_AFR]
    for c in range(cycles):
        for i in range(n):
            phi = i * h
            cylinder_rhs(phi, m, t, omega, P, U, latch, k1)
            if c == cycles - 1:
                traces[0, i] = phi
                traces[1, i] = k1[2]
                traces[2, i] = t
                traces[3, i] = m
                traces[4, i] = k1[5]
                traces[5, i] = k1[6]
            cylinder_rhs(
                phi + 0.5 * h, m + 0.5 * h * k1[0], t + 0.5 * h * k1[1], omega, P, U, latch, k2
            )
            cylinder_rhs(
                phi + 0.5 * h, m + 0.5 * h * k2[0], t + 0.5 * h * k2[1], omega, P, U, latch, k3
            )
            cylinder_rhs(phi + h, m + h * k3[0], t + h * k3[1], omega, P, U, latch, k4)
            m += h / 6.0 * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0])
            t += h / 6.0 * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1])
            if not (m > 0.0 and t > 0.0 and math.isfinite(m) and math.isfinite(t)):
                record[0] = -1.0
                record[1] = phi
                return traces, record
            phi_next = (phi + h) % FOUR_PI
            if _between(phi, phi_next, evc):
                residual = m
            if _between(phi, phi_next, ivc):
                fresh = max(m - residual, 0.0)
                if P[DIESEL] > 0.5:
                    latch[0] = fresh / afr
                else:
                    latch[0] = fresh / (afr + 1.0)
                v = cylinder_volume(phi_next, P)
                latch[1] = m * R_GAS * t / v
                latch[2] = v
                latch[3] = t
                if c == cycles - 1 or c == cycles - 2:
                    record[0] = latch[0]
                    record[1] = m
                    record[2] = residual
    return traces, record


@njit(cache=True)
def engine_rhs(
    theta, omega, m, t, P, phases, U, latch, inertia0, load, fric_w, fric_t, dy, scratch
):
    """Compute the crank-angle derivatives of [ω, m_1..n, T_1..n] of a rigid-crank engine.

    J(θ)·ω·dω/dθ = Σ T_gas − Σ m x′ x″ ω² − T_friction(ω) − load, J = J₀ + Σ m x′².
    Returns the gas torque and the inertia torque. ``dy`` receives the derivatives.
    """
    n = phases.size
    gas = 0.0
    inertia_torque = 0.0
    inertia = inertia0
    for j in range(n):
        phi = (theta - phases[j]) % FOUR_PI
        cylinder_rhs(phi, m[j], t[j], omega, P, U[j], latch[j], scratch)
        dy[1 + j] = scratch[0]
        dy[1 + n + j] = scratch[1]
        lever = scratch[9]
        gas += (scratch[2] - P[P_CC]) * P[AREA] * lever
        inertia_torque -= P[M_OSC] * lever * scratch[10] * omega**2
        inertia += P[M_OSC] * lever * lever
    friction = np.interp(omega, fric_w, fric_t)
    dy[0] = (gas + inertia_torque - friction - load) / (inertia * omega)
    return gas, inertia_torque


@njit(cache=True)
def engine_segment(
    theta0,
    y,
    P,
    phases,
    U,
    latch,
    residual,
    demand,
    mask,
    inertia0,
    load,
    fric_w,
    fric_t,
    span,
    step,
    out,
):
    """Integrate a rigid-crank engine over ``span`` of crank angle from θ₀ (RK4, fixed step).

    ``y`` = [ω, m_1..n, T_1..n] is updated in place. ``demand`` holds the controller's current
    [p_im, afr, start, duration, firing]; the manifold pressure acts at once, the rest is latched
    into each cylinder's ``U`` row at its intake valve closing (``mask`` 0 makes a cylinder
    misfire). ``out`` rows receive per step: θ, time increment, ω, gas torque, inertia torque.
    Returns the number of steps, or −(step index + 1) if the state left the physical range.
    """
    n = phases.size
    steps = int(span / step + 0.5)
    h = span / steps
    size = 1 + 2 * n
    k1 = np.zeros(size)
    k2 = np.zeros(size)
    k3 = np.zeros(size)
    k4 = np.zeros(size)
    tmp = np.zeros(size)
    scratch = np.zeros(11)
    ivc = (P[IV_OPEN] + P[IV_DUR]) % FOUR_PI
    evc = (P[EV_OPEN] + P[EV_DUR]) % FOUR_PI
    for j in range(n):
        U[j, U_PIM] = demand[U_PIM]
    theta = theta0

    def f(th, state, dy):
        # the engine's right-hand side at crank angle ``th`` (one place for its argument list)
        return engine_rhs(
            th,
            state[0],
            state[1 : 1 + n],
            state[1 + n :],
            P,
            phases,
            U,
            latch,
            inertia0,
            load,
            fric_w,
            fric_t,
            dy,
            scratch,
        )

    for i in range(steps):
        gas, inert = f(theta, y, k1)
        for q in range(size):
            tmp[q] = y[q] + 0.5 * h * k1[q]
        f(theta + 0.5 * h, tmp, k2)
        for q in range(size):
            tmp[q] = y[q] + 0.5 * h * k2[q]
        f(theta + 0.5 * h, tmp, k3)
        for q in range(size):
            tmp[q] = y[q] + h * k3[q]
        f(theta + h, tmp, k4)
        omega_old = y[0]
        for q in range(size):
            y[q] += h / 6.0 * (k1[q] + 2.0 * k2[q] + 2.0 * k3[q] + k4[q])
        out[0, i] = theta
        out[1, i] = h / omega_old
        out[2, i] = omega_old
        out[3, i] = gas
        out[4, i] = inert
        if not (y[0] > 0.0 and math.isfinite(y[0])):
            return -(i + 1)
        for j in range(n):
            if not (y[1 + j] > 0.0 and y[1 + n + j] > 0.0):
                return -(i + 1)
            a = (theta - phases[j]) % FOUR_PI
            b = (theta + h - phases[j]) % FOUR_PI
            if _between(a, b, evc):
                residual[j] = y[1 + j]
            if _between(a, b, ivc):
                m_j = y[1 + j]
                t_j = y[1 + n + j]
                fresh = max(m_j - residual[j], 0.0)
                afr = demand[U_AFR]
                latch[j, 0] = fresh / afr if P[DIESEL] > 0.5 else fresh / (afr + 1.0)
                v = cylinder_volume(b, P)
                latch[j, 1] = m_j * R_GAS * t_j / v
                latch[j, 2] = v
                latch[j, 3] = t_j
                U[j, U_AFR] = demand[U_AFR]
                U[j, U_START] = demand[U_START]
                U[j, U_DUR] = demand[U_DUR]
                U[j, U_FIRE] = demand[U_FIRE] * mask[j]
        theta += h
    return steps
