"""Compiled core of the drivetrain simulator (numba, ``cache=True``).

The right-hand side and the adaptive Dormand-Prince 5(4) integrator with contact events.

Conventions: float64 arrays, no Python objects. The state is y = [q (n), v (n), m_cyl (c),
T_cyl (c)]: reduced coordinates and speeds, then each cylinder's mass and temperature. Element
tables (see :mod:`torsionkit.nonlinear.timedomain.lowering`): the law kind per row (linear rows
are folded into the constant K and C matrices and do not appear), reduced coupling rows ``g``
and packed parameter rows; every element torque comes from
:func:`~torsionkit.toolkit.laws.point.law_point`. Dry friction (clutches, synchronizers, drags,
the isolator's stage friction) is exact stick-slip: rows of kind FRICTION or HYSTERESIS are
switched between slipping (their law's torque) and stuck (a constraint whose torque is solved
for); a lowering with regularized friction has none of them.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from torsionkit.nonlinear.engine._kernels import (
    M_OSC,
    _between,
    cylinder_rhs,
    cylinder_volume,
)
from torsionkit.nonlinear.engine._kernels import N_PARAMS as ENGINE_PARAMS
from torsionkit.toolkit.jit import njit
from torsionkit.toolkit.laws import contact, friction, hysteresis
from torsionkit.toolkit.laws.cardan import lead
from torsionkit.toolkit.laws.friction_sign import regularized_sign
from torsionkit.toolkit.laws.point import CONTACT, FRICTION, HYSTERESIS, law_point

V_EPS = 1e-2
"""A regularization speed of dry friction when the simulator is asked to regularize it (drags,
isolator hysteresis); by default it is exact stick-slip. [rad/s]"""
# Friction (clutch, synchronizer) rows: the slots the integrator switches (see the friction law).
F_CAP, F_MODE, F_DIR, F_TORQUE = (
    friction.CAPACITY,
    friction.MODE,
    friction.DIRECTION,
    friction.TORQUE,
)
F_LOCK = friction.LOCK
LASH = contact.LASH
# Run statuses of :func:`integrate` (their meaning: timedomain.status.RunStatus).
END, CRANK_TARGET, BUFFER_FULL, DIVERGED, STEP_UNDERFLOW = 0, 1, 2, -1, -2


class Plant(NamedTuple):
    """The lowered drivetrain as the kernels read it (``params`` is updated in place).

    ``n`` reduced coordinates; ``minv`` the inverse rigid mass matrix [1/(kg·m²)];
    ``stiffness``, ``damping`` the folded linear K [N·m/rad] and C [N·m·s/rad]; per nonlinear
    element its ``kinds`` (LawKind), reduced ``coupling`` row and packed ``params`` row; ``road``
    [mass, rolling radius, rolling resistance, ½ρ·CdA, grade, g] and ``road_row`` (the vehicle
    coordinate's row); ``engine_row`` b, the crank angle's row relative to the block.

    The rest is derived by :func:`plant` and is what the right-hand side loops over: the
    coupling rows as ``nnz`` entries per row at ``cols`` with ``vals``; K and C on their common
    sparsity pattern (``lin_i``, ``lin_j``, ``lin_k``, ``lin_c``) and M⁻¹ on its own (``m_i``,
    ``m_j``, ``m_v``); ``minv_b`` = M⁻¹·b and ``b_minv_b`` = bᵀ·M⁻¹·b; per element
    ``minv_g`` = M⁻¹·g and ``b_minv_g`` = bᵀ·M⁻¹·g.

    A flexible crankshaft has ``throw_rows`` B, one row per cylinder: the angle of the cylinder's
    throw relative to the block (no rows for a rigid crank, whose cylinders all act on b). Each
    cylinder's gas and oscillating-mass torques then act on its own row, and the mass matrix is
    M(θ) = M + Σ_c J_c(θ_c)·B_cᵀ·B_c, solved by the Woodbury identity with ``minv_throw`` = M⁻¹·Bᵀ
    and ``throw_s`` = B·M⁻¹·Bᵀ; ``throw_inertia`` holds the J_c of the last evaluation and
    ``throw_work`` (cylinders × (cylinders + 2)) the factors of its I + D·S (see
    :func:`_factor_throws`), the pivot rows and a work column.

    Shafts with Cardan joints have ``joint_rows`` (the rows of the absolute angles of the two
    inertias each joins) and ``joint_params`` [k, c, t_up, ψ_up, t_down, ψ_down] (see
    :func:`_joint_forces`).
    """

    n: int
    minv: np.ndarray
    stiffness: np.ndarray
    damping: np.ndarray
    kinds: np.ndarray
    coupling: np.ndarray
    params: np.ndarray
    road: np.ndarray
    road_row: np.ndarray
    engine_row: np.ndarray
    nnz: np.ndarray
    cols: np.ndarray
    vals: np.ndarray
    lin_i: np.ndarray
    lin_j: np.ndarray
    lin_k: np.ndarray
    lin_c: np.ndarray
    m_i: np.ndarray
    m_j: np.ndarray
    m_v: np.ndarray
    minv_b: np.ndarray
    b_minv_b: float
    minv_g: np.ndarray
    b_minv_g: np.ndarray
    throw_rows: np.ndarray
    minv_throw: np.ndarray
    throw_s: np.ndarray
    throw_inertia: np.ndarray
    throw_work: np.ndarray
    joint_rows: np.ndarray
    joint_params: np.ndarray


def plant(
    n,
    minv,
    stiffness,
    damping,
    kinds,
    coupling,
    params,
    road,
    road_row,
    engine_row,
    throws=None,
    joints=None,
):
    """Return the :class:`Plant` of these arrays, with its sparse and precomputed parts.

    ``throws``: the throw rows of a flexible crankshaft (cylinders × n), None for a rigid one.
    ``joints``: (rows (shafts × 2 × n), params (shafts × 6)) of the shafts with Cardan joints,
    None for none.
    """
    minv = np.ascontiguousarray(minv, dtype=float)
    coupling = np.ascontiguousarray(coupling, dtype=float).reshape(len(kinds), n)
    engine_row = np.ascontiguousarray(engine_row, dtype=float)
    nnz = np.count_nonzero(coupling, axis=1).astype(np.int64)
    width = max(int(nnz.max()) if nnz.size else 0, 1)
    cols = np.zeros((len(kinds), width), dtype=np.int64)
    vals = np.zeros((len(kinds), width))
    for e, row in enumerate(coupling):
        (where,) = np.nonzero(row)
        cols[e, : where.size] = where
        vals[e, : where.size] = row[where]
    lin_i, lin_j = np.nonzero((np.asarray(stiffness) != 0) | (np.asarray(damping) != 0))
    m_i, m_j = np.nonzero(minv)
    minv_b = minv @ engine_row
    minv_g = np.ascontiguousarray(coupling @ minv.T)
    rows = np.zeros((0, n)) if throws is None else np.asarray(throws, dtype=float).reshape(-1, n)
    rows = np.ascontiguousarray(rows)
    minv_throw = np.ascontiguousarray(minv @ rows.T)
    return Plant(
        n,
        minv,
        stiffness,
        damping,
        np.asarray(kinds, dtype=np.int64),
        coupling,
        params,
        road,
        road_row,
        engine_row,
        nnz,
        cols,
        vals,
        lin_i.astype(np.int64),
        lin_j.astype(np.int64),
        np.asarray(stiffness, float)[lin_i, lin_j],
        np.asarray(damping, float)[lin_i, lin_j],
        m_i.astype(np.int64),
        m_j.astype(np.int64),
        minv[m_i, m_j],
        minv_b,
        float(engine_row @ minv_b),
        minv_g,
        minv_g @ engine_row,
        rows,
        minv_throw,
        np.ascontiguousarray(rows @ minv_throw),
        np.zeros(rows.shape[0]),
        np.zeros((rows.shape[0], rows.shape[0] + 2)),
        *_joint_arrays(n, joints),
    )


def _joint_arrays(n, joints):
    """Return the Cardan shafts' rows and parameters as contiguous float arrays (empty for none)."""
    if joints is None:
        return np.zeros((0, 2, n)), np.zeros((0, 6))
    rows, params = joints
    rows = np.ascontiguousarray(rows, dtype=float).reshape(-1, 2, n)
    return rows, np.ascontiguousarray(params, dtype=float).reshape(rows.shape[0], 6)


class KernelEngine(NamedTuple):
    """The engine as the kernels read it (arrays are updated in place by the integrator).

    ``params`` is the engine kernels' parameter array, ``controls`` [p_im, afr, start, duration,
    firing] per cylinder, ``latch`` [fuel, p_ivc, V_ivc, T_ivc] per cylinder, ``residual`` the
    residual mass per cylinder [kg], ``demand`` the controller's current controls, ``mask`` 0 for a
    cylinder that never fires, ``friction_speed``/``friction_torque`` the friction table [rad/s],
    [N·m], ``extra_torque`` the accessory pair torque [N·m], ``theta0`` the crank angle at q = 0
    [rad], ``ivc``/``evc`` the valve-closing angles [rad], ``gas_scaling`` the factor on each
    cylinder's gas torque (cylinder-to-cylinder variation; empty: all 1).
    """

    params: np.ndarray
    phases: np.ndarray
    controls: np.ndarray
    latch: np.ndarray
    residual: np.ndarray
    demand: np.ndarray
    mask: np.ndarray
    friction_speed: np.ndarray
    friction_torque: np.ndarray
    extra_torque: float
    theta0: float
    ivc: float
    evc: float
    gas_scaling: np.ndarray = np.zeros(0)

    @classmethod
    def none(cls) -> KernelEngine:
        """No engine (drivetrains under a prescribed torque)."""
        empty = np.zeros(0)
        return cls(
            np.zeros(ENGINE_PARAMS),
            empty,
            np.zeros((0, 5)),
            np.zeros((0, 4)),
            empty,
            np.zeros(5),
            empty,
            np.array([0.0, 1e9]),
            np.array([0.0, 0.0]),
            0.0,
            0.0,
            0.0,
            0.0,
            empty,
        )


_NO_ORDERS = np.zeros(0)


class Prescribed(NamedTuple):
    """A prescribed torque on the reduced coordinates: its unit generalized force ``vector``.

    The torque is mean + amplitude·cos(ωt + φ) with ``terms`` [mean [N·m], amplitude [N·m],
    ω [rad/s], φ [rad]], plus an order spectrum in the angle θ = ``angle0`` + ``angle_row``·q
    (a torque source's DOF relative to the housing [rad]): Σ_k a_k·cos(k_k·θ) − b_k·sin(k_k·θ)
    with ``orders`` k_k [-], ``cosine`` a_k and ``sine`` b_k [N·m] (the real and imaginary parts
    of the complex coefficients C_k of Re Σ C_k·e^{ikθ}); no orders by default. A measured
    torque vs time adds to them: times ``table_time`` [s] and torques ``table_torque`` [N·m],
    linear between, held outside (none by default).
    """

    vector: np.ndarray
    terms: np.ndarray
    angle_row: np.ndarray = _NO_ORDERS
    angle0: float = 0.0
    orders: np.ndarray = _NO_ORDERS
    cosine: np.ndarray = _NO_ORDERS
    sine: np.ndarray = _NO_ORDERS
    table_time: np.ndarray = _NO_ORDERS
    table_torque: np.ndarray = _NO_ORDERS


@njit(cache=True, inline="always")
def order_torque(prescribed, t, q):
    """Return the order-spectrum and measured torque of ``prescribed`` at ``t``, ``q``. [N·m]"""
    measured = 0.0
    if prescribed.table_time.size > 0:
        measured = np.interp(t, prescribed.table_time, prescribed.table_torque)
    orders = prescribed.orders
    if orders.size == 0:
        return measured
    theta = prescribed.angle0
    row = prescribed.angle_row
    for j in range(q.size):
        theta += row[j] * q[j]
    total = 0.0
    for k in range(orders.size):
        phase = orders[k] * theta
        total += prescribed.cosine[k] * math.cos(phase) - prescribed.sine[k] * math.sin(phase)
    return measured + total


class Settings(NamedTuple):
    """Integrator settings.

    Relative tolerance of speeds and of the cylinder gas states, absolute tolerance of angles
    [rad] and speeds [rad/s], longest step [s].
    """

    rtol: float
    rtol_cylinder: float
    atol_angle: float
    atol_speed: float
    max_step: float


class Records(NamedTuple):
    """Buffers the integrator records into.

    Per accepted step ``time`` [s], ``state`` [q, v], ``crank`` speed [rad/s] and the torque
    [N·m] of each element of ``friction_rows`` (int64 element indices); ``events`` rows
    [t, element, kind, δ̇, δ̈, τ]; ``counters`` [records, events, steps, rejected, redone] (redone:
    steps redone with their size cut to land on an event; the fifth entry is optional).
    """

    time: np.ndarray
    state: np.ndarray
    crank: np.ndarray
    friction: np.ndarray
    friction_rows: np.ndarray
    events: np.ndarray
    counters: np.ndarray


# A stuck friction element is an exact constraint g·v̇ = −β·g·v (β damps the drift of the tiny
# relative speed left by the integrator). [1/s]
STICK_BETA = 100.0
# Scratch layout: 11 cylinder slots, the oscillating inertia, then three work vectors of n.
S_JOSC = 11
S_WORK = 12


@njit(cache=True, inline="always")
def _sherman_morrison(plant, extra_inertia):
    """Return the factor s of M(θ)⁻¹·x = M⁻¹·x − M⁻¹·b·s·(bᵀ·M⁻¹·x), M(θ) = M + J_osc·b·bᵀ."""
    return extra_inertia / (1.0 + extra_inertia * plant.b_minv_b)


@njit(cache=True)
def _mass_solve(plant, extra_inertia, x, out):
    """Set out = M(θ)⁻¹·x, M(θ) = M_base + J_osc·b·bᵀ (Sherman-Morrison on the sparse M_base⁻¹)."""
    n = x.size
    for i in range(n):
        out[i] = 0.0
    m_i, m_j, m_v = plant.m_i, plant.m_j, plant.m_v
    for k in range(m_v.size):
        out[m_i[k]] += m_v[k] * x[m_j[k]]
    if extra_inertia > 0.0:
        b = plant.engine_row
        ea = 0.0
        for i in range(n):
            ea += b[i] * out[i]
        shift = _sherman_morrison(plant, extra_inertia) * ea
        for i in range(n):
            out[i] -= plant.minv_b[i] * shift


@njit(cache=True)
def _factor_throws(plant):
    """Factor I + D·S of the last evaluation's throw inertias D = diag(J_c) into ``throw_work``.

    Once per evaluation: every solve with M(θ) in it (:func:`_mass_solve_throws`) reuses it.
    """
    jc, work = plant.throw_inertia, plant.throw_work
    nc = jc.size
    lu = work[:, :nc]
    for c in range(nc):
        for d in range(nc):
            lu[c, d] = jc[c] * plant.throw_s[c, d]
        lu[c, c] += 1.0
    if not _factor_small(lu, work[:, nc]):  # not finite: no correction (the run diverges)
        for c in range(nc):
            for d in range(nc):
                lu[c, d] = 1.0 if c == d else 0.0
            work[c, nc] = c


@njit(cache=True)
def _mass_solve_throws(plant, x, out):
    """Set out = M(θ)⁻¹·x, M(θ) = M_base + Σ_c J_c·B_cᵀ·B_c (Woodbury on the sparse M_base⁻¹).

    M(θ)⁻¹ = M⁻¹ − M⁻¹·Bᵀ·(I + D·S)⁻¹·D·B·M⁻¹ with D = diag(J_c) and S = B·M⁻¹·Bᵀ: no inverse
    of D, so a throw at its dead centre (J_c = 0) needs no special case. I + D·S is the one
    factored by :func:`_factor_throws` for the present J_c.
    """
    n = x.size
    for i in range(n):
        out[i] = 0.0
    m_i, m_j, m_v = plant.m_i, plant.m_j, plant.m_v
    for k in range(m_v.size):
        out[m_i[k]] += m_v[k] * x[m_j[k]]
    rows, jc, work = plant.throw_rows, plant.throw_inertia, plant.throw_work
    nc = jc.size
    z = work[:, nc + 1]
    for c in range(nc):
        acc = 0.0
        for i in range(n):
            acc += rows[c, i] * out[i]
        z[c] = jc[c] * acc
    _solve_factored(work[:, :nc], work[:, nc], z)
    for c in range(nc):
        for i in range(n):
            out[i] -= plant.minv_throw[i, c] * z[c]


@njit(cache=True)
def _factor_small(a, pivot):
    """Factor ``a`` in place (Gaussian elimination, partial pivoting); False when not finite.

    ``pivot[c]`` receives the row swapped with row c, or −1 where column c has no pivot left
    (below 1e-12 of the largest diagonal entry): that unknown is redundant, as two stuck friction
    elements on one coupling are; :func:`_solve_factored` sets it to zero and drops its
    equation, dependent on the others, so the others carry the torque. Multipliers are kept
    below the diagonal.
    """
    m = pivot.size
    scale = 0.0
    for c in range(m):
        scale = max(scale, abs(a[c, c]))
    if not (scale > 0.0 and math.isfinite(scale)):
        return False
    for c in range(m):
        piv = c
        for r in range(c + 1, m):
            if abs(a[r, c]) > abs(a[piv, c]):
                piv = r
        if not abs(a[piv, c]) > 1e-12 * scale:
            for k in range(m):
                a[c, k] = 0.0
            a[c, c] = 1.0
            pivot[c] = -1.0
            continue
        pivot[c] = piv
        if piv != c:
            for k in range(m):
                a[c, k], a[piv, k] = a[piv, k], a[c, k]
        for r in range(c + 1, m):
            f = a[r, c] / a[c, c]
            for k in range(c + 1, m):
                a[r, k] -= f * a[c, k]
            a[r, c] = f
    return True


@njit(cache=True)
def _solve_factored(a, pivot, b):
    """Solve a·x = b in place (b becomes x) with the factors of :func:`_factor_small`."""
    m = b.size
    for c in range(m):
        piv = int(pivot[c])
        if piv > c:
            b[c], b[piv] = b[piv], b[c]
    for c in range(m):
        if pivot[c] < 0.0:
            b[c] = 0.0
            continue
        for r in range(c + 1, m):
            b[r] -= a[r, c] * b[c]
    for c in range(m - 1, -1, -1):
        acc = b[c]
        for k in range(c + 1, m):
            acc -= a[c, k] * b[k]
        b[c] = acc / a[c, c]


@njit(cache=True)
def _solve_small(a, b, pivot):
    """Solve a·x = b in place (b becomes x, ``a`` its factors, ``pivot`` their pivot rows).

    False when not finite; a redundant unknown is set to zero (see :func:`_factor_small`).
    """
    if not _factor_small(a, pivot):
        return False
    _solve_factored(a, pivot, b)
    return True


@njit(cache=True, inline="always")
def _dot_row(plant, e, x):
    """Return g_e · x over the row's non-zero entries."""
    acc = 0.0
    for k in range(plant.nnz[e]):
        acc += plant.vals[e, k] * x[plant.cols[e, k]]
    return acc


@njit(cache=True)
def _constrained(plant, extra_inertia, m, v, a, beta, work):
    """Impose the m stuck friction elements on accelerations ``a``; return their torques.

    The stuck rows are ``work[:m]`` (as floats). Solves (G·M⁻¹·Gᵀ)·λ = G·a + β·G·v and sets
    a ← a − M⁻¹·Gᵀ·λ, so that G·a = −β·G·v. The torques λ (a view into ``work``, of at least
    m·(n + m + 3) entries) are NaN when the system is not finite; of redundant stuck elements
    (parallel on one coupling) the first carries the torque.
    """
    n = a.size
    stuck = work[:m]
    bcols = work[m : m + m * n].reshape((m, n))
    smat = work[m + m * n : m + m * n + m * m].reshape((m, m))
    lam = work[m + m * n + m * m : 2 * m + m * n + m * m]
    pivot = work[2 * m + m * n + m * m : 3 * m + m * n + m * m]
    scale = _sherman_morrison(plant, extra_inertia) if extra_inertia > 0.0 else 0.0
    for k in range(m):
        e = int(stuck[k])
        if plant.throw_inertia.size > 0:
            _mass_solve_throws(plant, plant.coupling[e], bcols[k])
            continue
        shift = scale * plant.b_minv_g[e]
        for j in range(n):
            bcols[k, j] = plant.minv_g[e, j] - plant.minv_b[j] * shift
    for r in range(m):
        e = int(stuck[r])
        lam[r] = _dot_row(plant, e, a) + beta * _dot_row(plant, e, v)
        for k in range(m):
            smat[r, k] = _dot_row(plant, e, bcols[k])
    if not _solve_small(smat, lam, pivot):
        lam[:] = np.nan
        return lam
    for k in range(m):
        for j in range(n):
            a[j] -= bcols[k, j] * lam[k]
    return lam


@njit(cache=True, inline="always")
def stick_slip(kind):
    """Return True for a law the integrator switches between stuck and slipping."""
    return kind in (FRICTION, HYSTERESIS)


@njit(cache=True)
def scratch_size(n, n_elements):
    """Length of the integrator's scratch for ``n`` coordinates and ``n_elements`` rows."""
    return S_WORK + 3 * n + n_elements * (n + n_elements + 3)


@njit(cache=True)
def _stuck_rows(kinds, ep, work):
    """Write the rows of the stuck stick-slip elements into ``work`` (as floats); return m."""
    m = 0
    for e in range(kinds.size):
        if stick_slip(kinds[e]) and ep[e, F_MODE] > 0.5:
            work[m] = e
            m += 1
    return m


@njit(cache=True)
def _joint_forces(rows, jp, q, v, f):
    """Add to ``f`` what the Cardan joints add to their shafts' folded spring-dampers.

    A shaft of stiffness k and damping c with joints of t = tan²(β/2) and phase ψ at its ends
    acts on σ = φ_u − φ_d, each end φ = θ + s(θ − ψ) leading the absolute angle θ of the inertia
    it joins (:func:`~torsionkit.toolkit.laws.cardan.lead`). Its torque τ = k·σ + c·σ̇ acts as
    −τ·(1 + s′_u) on θ_u and +τ·(1 + s′_d) on θ_d; K and C already hold k·δ + c·δ̇ on δ = θ_u − θ_d,
    so this adds −Δτ on δ, Δτ = k·(s_u − s_d) + c·(s′_u·θ̇_u − s′_d·θ̇_d), and −τ·(s′_u − s′_d)
    on the two angles.
    """
    n = q.size
    for m in range(jp.shape[0]):
        th_u, th_d, w_u, w_d = 0.0, 0.0, 0.0, 0.0
        for j in range(n):
            th_u += rows[m, 0, j] * q[j]
            th_d += rows[m, 1, j] * q[j]
            w_u += rows[m, 0, j] * v[j]
            w_d += rows[m, 1, j] * v[j]
        s_u, ds_u = lead(th_u - jp[m, 3], jp[m, 2])
        s_d, ds_d = lead(th_d - jp[m, 5], jp[m, 4])
        k, c = jp[m, 0], jp[m, 1]
        extra = k * (s_u - s_d) + c * (ds_u * w_u - ds_d * w_d)
        tau = k * (th_u - th_d) + c * (w_u - w_d) + extra
        for j in range(n):
            r_u, r_d = rows[m, 0, j], rows[m, 1, j]
            f[j] -= extra * (r_u - r_d) + tau * (ds_u * r_u - ds_d * r_d)


@njit(cache=True)
def rhs(t, y, plant, engine, prescribed, out, scratch):
    """Time derivative of the state ``y`` into ``out``; returns the crank speed.

    ``plant.engine_row`` is the reduced row of the crank angle relative to the block (zero
    without an engine); ``engine.theta0`` its value at q = 0. ``engine.extra_torque`` is the
    constant engine-pair torque (accessories and any external request torque, negative = load).
    """
    n = plant.n
    kinds, ep = plant.kinds, plant.params
    road, road_row, engine_row = plant.road, plant.road_row, plant.engine_row
    eng_p, phases, controls, latch = engine.params, engine.phases, engine.controls, engine.latch
    fric_w, fric_t = engine.friction_speed, engine.friction_torque
    extra_torque, theta0 = engine.extra_torque, engine.theta0
    forcing_vec, forcing = prescribed.vector, prescribed.terms
    q = y[:n]
    v = y[n : 2 * n]
    n_el = kinds.size
    # Workspace: past the cylinder slots of ``scratch`` when the caller made room (the integrator
    # does), else fresh arrays.
    if scratch.size >= scratch_size(n, n_el):
        f = scratch[S_WORK : S_WORK + n]
        a = scratch[S_WORK + n : S_WORK + 2 * n]
        work = scratch[S_WORK + 3 * n :]
    else:
        f = np.zeros(n)
        a = np.zeros(n)
        work = np.zeros(n_el * (n + n_el + 3))
    # Linear elements folded into matrices (on their sparsity pattern), the prescribed forcing.
    drive = forcing[0] + forcing[1] * math.cos(forcing[2] * t + forcing[3])
    drive += order_torque(prescribed, t, q)
    for i in range(n):
        f[i] = forcing_vec[i] * drive
    lin_i, lin_j, lin_k, lin_c = plant.lin_i, plant.lin_j, plant.lin_k, plant.lin_c
    for k in range(lin_k.size):
        f[lin_i[k]] -= lin_k[k] * q[lin_j[k]] + lin_c[k] * v[lin_j[k]]
    # Nonlinear elements; stuck friction elements are constraints, imposed after the mass solve.
    n_stuck = 0
    for e in range(n_el):
        slips = stick_slip(kinds[e])
        if slips and ep[e, F_MODE] > 0.5:
            n_stuck += 1
            continue
        delta = 0.0
        rate = 0.0
        for k in range(plant.nnz[e]):
            j = plant.cols[e, k]
            delta += plant.vals[e, k] * q[j]
            rate += plant.vals[e, k] * v[j]
        tau = law_point(kinds[e], delta, rate, ep[e])[0]
        if slips:
            ep[e, F_TORQUE] = tau
        for k in range(plant.nnz[e]):
            f[plant.cols[e, k]] -= plant.vals[e, k] * tau
    _joint_forces(plant.joint_rows, plant.joint_params, q, v, f)
    # Road load on the vehicle coordinate.
    if road[0] > 0.0:
        w = 0.0
        for j in range(n):
            w += road_row[j] * v[j]
        speed = w * road[1]
        load = (
            road[0]
            * road[5]
            * (road[2] * math.cos(road[4]) * regularized_sign(speed, 0.01)[0] + math.sin(road[4]))
            + road[3] * speed * abs(speed)
        ) * road[1]
        for j in range(n):
            f[j] -= road_row[j] * load
    # Engine: gas, oscillating inertia, friction and accessories as a crank-block torque pair.
    ncyl = phases.size
    omega = 0.0
    extra_inertia = 0.0
    if ncyl > 0:
        theta = theta0
        for j in range(n):
            theta += engine_row[j] * q[j]
            omega += engine_row[j] * v[j]
        torque = extra_torque - np.interp(omega, fric_w, fric_t)
        throws = plant.throw_rows
        flexible = throws.shape[0] == ncyl
        for c in range(ncyl):
            theta_c, omega_c = theta, omega
            if flexible:  # the cylinder's own throw
                theta_c, omega_c = theta0, 0.0
                for j in range(n):
                    theta_c += throws[c, j] * q[j]
                    omega_c += throws[c, j] * v[j]
            phi = (theta_c - phases[c]) % (4.0 * math.pi)
            cylinder_rhs(
                phi,
                y[2 * n + c],
                y[2 * n + ncyl + c],
                max(abs(omega_c), 1e-3),
                eng_p,
                controls[c],
                latch[c],
                scratch,
            )
            out[2 * n + c] = scratch[0] * omega_c  # d/dt = ω·d/dφ
            out[2 * n + ncyl + c] = scratch[1] * omega_c
            gas = (scratch[2] - eng_p[31]) * eng_p[5] * scratch[9]
            if engine.gas_scaling.size == ncyl:
                gas *= engine.gas_scaling[c]
            inertial = eng_p[M_OSC] * scratch[9] * scratch[10] * omega_c * omega_c
            j_c = eng_p[M_OSC] * scratch[9] * scratch[9]
            if flexible:
                plant.throw_inertia[c] = j_c
                for j in range(n):
                    f[j] += throws[c, j] * (gas - inertial)
            else:
                torque += gas
                torque -= inertial
                extra_inertia += j_c
        for j in range(n):
            f[j] += engine_row[j] * torque
    # Accelerations: M(θ) = M_base + J_osc(θ)·b·bᵀ, solved by Sherman-Morrison on M_base⁻¹.
    if scratch.size > S_JOSC:
        scratch[S_JOSC] = extra_inertia
    if plant.throw_inertia.size > 0 and ncyl > 0:
        _factor_throws(plant)
        _mass_solve_throws(plant, f, a)
    else:
        _mass_solve(plant, extra_inertia, f, a)
    if n_stuck > 0:
        _stuck_rows(kinds, ep, work)
        lam = _constrained(plant, extra_inertia, n_stuck, v, a, STICK_BETA, work)
        for k in range(n_stuck):
            ep[int(work[k]), F_TORQUE] = lam[k]
    for i in range(n):
        out[i] = v[i]
        out[n + i] = a[i]
    return omega


@njit(cache=True)
def _project_stuck(plant, extra_inertia, y):
    """Remove the relative speed of every stuck friction element.

    A momentum-conserving plastic impulse, v ← v − M⁻¹·Gᵀ·μ with G·v = 0 after it.
    """
    n = plant.n
    n_el = plant.kinds.size
    work = np.zeros(n_el * (n + n_el + 3))
    m = _stuck_rows(plant.kinds, plant.params, work)
    if m == 0:
        return
    v = y[n : 2 * n].copy()
    _constrained(plant, extra_inertia, m, np.zeros(n), v, 0.0, work)
    for j in range(n):
        y[n + j] = v[j]


@njit(cache=True)
def _friction_update(t, y, plant, fresh, extra_inertia, dy, ev, counters):
    """Switch friction elements between stuck and slipping at the state ``y`` (derivative ``dy``).

    Stuck → slipping when the transmitted torque exceeds the capacity (direction: its sign);
    slipping → stuck when the slip speed has reached zero (its relative speed is then removed);
    an element released or freed in this pass (``fresh`` = 1) does not stick again in it. An
    isolator's stage friction takes its capacity F(δ) at the present angle; where no stage with
    friction is engaged (F = 0) its direction follows the relative speed. Records events
    [t, element, +2 stick / −2 slip, δ̇, δ̈, τ]. Returns the number of switches, or −1 when the
    event buffer is full.
    """
    n, kinds, g, ep = plant.n, plant.kinds, plant.coupling, plant.params
    changed = 0
    for e in range(kinds.size):
        if not stick_slip(kinds[e]):
            continue
        rate = 0.0
        accel = 0.0
        for j in range(n):
            rate += g[e, j] * y[n + j]
            accel += g[e, j] * dy[n + j]
        staged = kinds[e] == HYSTERESIS
        if staged:
            delta = 0.0
            for j in range(n):
                delta += g[e, j] * y[j]
            ep[e, F_CAP] = hysteresis.capacity(delta, ep[e])
        cap = ep[e, F_CAP]
        kind = 0.0
        if ep[e, F_MODE] > 0.5:
            lam = ep[e, F_TORQUE]
            if cap <= 0.0 or abs(lam) > cap:
                ep[e, F_MODE] = 0.0
                ep[e, F_DIR] = 0.0 if cap <= 0.0 else (1.0 if lam > 0.0 else -1.0)
                fresh[e] = 1
                kind = -2.0
        elif cap <= 0.0:
            # free: a clutch has no direction until a capacity is applied again; an isolator's
            # friction follows its relative speed
            ep[e, F_DIR] = (1.0 if rate > 0.0 else (-1.0 if rate < 0.0 else 0.0)) if staged else 0.0
        elif fresh[e] == 0:
            if ep[e, F_DIR] == 0.0 and rate != 0.0:
                ep[e, F_DIR] = 1.0 if rate > 0.0 else -1.0  # capacity applied while slipping
                changed += 1
            elif ep[e, F_DIR] * rate <= 0.0:
                ep[e, F_MODE] = 1.0
                if not staged and ep[e, F_LOCK] > 0.5:
                    ep[e, F_CAP] = math.inf
                _project_stuck(plant, extra_inertia, y)
                kind = 2.0
        if kind != 0.0:
            changed += 1
            ne = counters[1]
            if ne >= ev.shape[0]:
                return -1
            ev[ne, 0] = t
            ev[ne, 1] = e
            ev[ne, 2] = kind
            ev[ne, 3] = rate
            ev[ne, 4] = accel
            ev[ne, 5] = ep[e, F_TORQUE]
            counters[1] += 1
    return changed


# Step-size control (Hairer, Nørsett & Wanner, Solving ODEs I, §II.4, as in DOPRI5): the
# proportional-integral controller h_new = h·0.9·err^-(0.2 − 0.75β)·err_old^β, β = 0.04, growth
# within [0.2, 5], and no growth right after a rejection.
SAFETY = 0.9
CONTROL_BETA = 0.04
CONTROL_I = 0.2 - 0.75 * CONTROL_BETA


@njit(cache=True, inline="always")
def _growth(err, err_old):
    """Factor of the next step after an accepted step of scaled error ``err`` (≤ 1)."""
    return min(5.0, max(0.2, SAFETY * max(err, 1e-10) ** -CONTROL_I * err_old**CONTROL_BETA))


# Dormand-Prince 5(4) tableau.
_C = np.array([0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0, 1.0])
_A = np.array(
    [
        [0, 0, 0, 0, 0, 0],
        [1 / 5, 0, 0, 0, 0, 0],
        [3 / 40, 9 / 40, 0, 0, 0, 0],
        [44 / 45, -56 / 15, 32 / 9, 0, 0, 0],
        [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729, 0, 0],
        [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656, 0],
        [35 / 384, 0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84],
    ]
)
_B5 = np.array([35 / 384, 0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84, 0])
_B4 = np.array([5179 / 57600, 0, 7571 / 16695, 393 / 640, -92097 / 339200, 187 / 2100, 1 / 40])


@njit(cache=True)
def _hermite(y0, d0, y1, d1, h, s):
    """Cubic Hermite interpolation at fraction s of a step h.

    Powers as products: compiled and plain Python then round alike (``**`` does not).
    """
    s2 = s * s
    s3 = s2 * s
    h00 = 2 * s3 - 3 * s2 + 1
    h10 = s3 - 2 * s2 + s
    h01 = -2 * s3 + 3 * s2
    h11 = s3 - s2
    return h00 * y0 + h10 * h * d0 + h01 * y1 + h11 * h * d1


@njit(cache=True)
def dormand_prince_step(
    t, y, h, k, plant, engine, prescribed, settings, scratch, tmp, y_new, y_err
):
    """One Dormand-Prince 5(4) step of size ``h`` from (t, y), ``k[0]`` = f(t, y) given.

    Fills the stages ``k[1:]``, the fifth-order solution ``y_new`` and its error estimate
    ``y_err``; returns the error norm scaled by the tolerances (≤ 1: accepted). The last stage is
    f(t + h, y_new) (first same as last).
    """
    size = y.size
    n = plant.n
    for s in range(1, 7):
        for i in range(size):
            acc = y[i]
            for r in range(s):
                acc += h * _A[s, r] * k[r, i]
            tmp[i] = acc
        rhs(t + _C[s] * h, tmp, plant, engine, prescribed, k[s], scratch)
    err = 0.0
    for i in range(size):
        y5 = y[i]
        y4 = y[i]
        for r in range(7):
            y5 += h * _B5[r] * k[r, i]
            y4 += h * _B4[r] * k[r, i]
        y_new[i] = y5
        y_err[i] = y5 - y4
        if i < n:
            sc = settings.atol_angle
        elif i < 2 * n:
            sc = settings.atol_speed + settings.rtol * max(abs(y[i]), abs(y5))
        else:
            sc = settings.rtol_cylinder * max(abs(y[i]), abs(y5)) + 1e-300
        err += (y_err[i] / sc) ** 2
    return math.sqrt(err / size)


@njit(cache=True)
def integrate(t, y, t_end, theta_end, plant, engine, prescribed, settings, h, rec):
    """Integrate from t to ``t_end`` or until the crank angle reaches ``theta_end``.

    Adaptive Dormand-Prince 5(4) (:func:`dormand_prince_step`); the angle error is controlled
    absolutely (``settings.atol_angle`` [rad]), speeds relatively (``settings.rtol``) and the
    cylinder gas states with their own ``settings.rtol_cylinder``. Contact entries and exits are
    located on a cubic Hermite interpolant of the step, and the step is redone with its size cut
    to land just past them. Each cylinder latches its fuel and the controller's ``demand`` at
    intake valve closing. Records every accepted step into ``rec`` (``rec.friction``: the torque
    of each friction element) and every event into ``rec.events`` rows [t, element, kind, δ̇, δ̈,
    τ]: kind +1 contact entry, −1 exit, +2 friction sticks, −2 slips. A friction element's
    breakaway (transmitted torque reaching the capacity) and sticking (slip speed reaching zero)
    are located like contact events; its mode is switched at the state just past them.
    ``rec.counters`` = [records, events, steps, rejected, redone] is updated in place.

    Returns (status, t, h): status ``END`` reached t_end, ``CRANK_TARGET`` reached theta_end,
    ``BUFFER_FULL`` a buffer is full, ``DIVERGED`` the state became non-finite or non-physical,
    ``STEP_UNDERFLOW`` the step size underflowed.
    """
    size = y.size
    n = plant.n
    kinds, g, ep = plant.kinds, plant.coupling, plant.params
    engine_row = plant.engine_row
    eng_p, phases, controls, latch = engine.params, engine.phases, engine.controls, engine.latch
    residual, demand, mask = engine.residual, engine.demand, engine.mask
    theta0, ivc, evc = engine.theta0, engine.ivc, engine.evc
    h_max = settings.max_step
    rec_t, rec_y, rec_w, rec_f = rec.time, rec.state, rec.crank, rec.friction
    fric = rec.friction_rows
    ev, counters = rec.events, rec.counters

    ncyl = phases.size
    k = np.zeros((7, size))
    scratch = np.zeros(scratch_size(n, kinds.size))

    def f(tt, yy, out):
        return rhs(tt, yy, plant, engine, prescribed, out, scratch)

    y_new = np.zeros(size)
    y_err = np.zeros(size)
    tmp = np.zeros(size)
    n_el = kinds.size
    inside = np.zeros(n_el, dtype=np.int64)
    for e in range(n_el):
        if kinds[e] == CONTACT:
            delta = 0.0
            for j in range(n):
                delta += g[e, j] * y[j]
            inside[e] = 1 if contact.in_reach(delta, ep[e, LASH]) else 0
    f(t, y, k[0])
    released = np.zeros(n_el, dtype=np.int64)
    nf = 0
    for e in range(n_el):
        if stick_slip(kinds[e]):
            nf += 1
    for _ in range(2 * n_el + 1):
        if nf == 0:
            break
        switched = _friction_update(t, y, plant, released, scratch[S_JOSC], k[0], ev, counters)
        if switched < 0:
            return BUFFER_FULL, t, h
        if switched == 0:
            break
        f(t, y, k[0])
    lam0 = np.zeros(n_el)
    for e in range(n_el):
        lam0[e] = ep[e, F_TORQUE]
    retry = False
    h_resume = 0.0  # after landing on an event, the step the cut step's error test allowed
    err_old = 1e-4  # the last accepted step's error (the controller's memory)
    rejected = False
    while True:
        if t_end - t <= 1e-13 * max(1.0, abs(t)):  # reached, but for the rounding of t + h
            return END, t, h
        h = min(h, h_max, t_end - t)
        if h < 1e-14:
            return STEP_UNDERFLOW, t, h
        err = dormand_prince_step(
            t, y, h, k, plant, engine, prescribed, settings, scratch, tmp, y_new, y_err
        )
        if not math.isfinite(err):
            return DIVERGED, t, h
        if err > 1.0:
            counters[3] += 1
            h *= max(0.2, SAFETY * err**-CONTROL_I)
            retry = False  # the shorter step no longer reaches the crossing
            rejected = True
            continue
        # Accepted by the error test. A contact boundary or the crank-angle target crossed inside
        # the step is located on the Hermite interpolant, and the step is redone with its size cut
        # to land just past the first crossing: the state at the event is then a Dormand-Prince
        # solution, not an interpolation.
        cut = 1.0
        for e in range(n_el):
            if kinds[e] != CONTACT:
                continue
            d1 = 0.0
            for j in range(n):
                d1 += g[e, j] * y_new[j]
            now = 1 if contact.in_reach(d1, ep[e, LASH]) else 0
            if now != inside[e]:
                d0 = 0.0
                r0 = 0.0
                r1 = 0.0
                for j in range(n):
                    d0 += g[e, j] * y[j]
                    r0 += g[e, j] * y[n + j]
                    r1 += g[e, j] * y_new[n + j]
                lash = ep[e, LASH]
                lo, hi = 0.0, 1.0
                for _ in range(60):
                    mid = 0.5 * (lo + hi)
                    dm = _hermite(d0, r0, d1, r1, h, mid)
                    if (1 if contact.in_reach(dm, lash) else 0) == inside[e]:
                        lo = mid
                    else:
                        hi = mid
                cut = min(cut, hi)
        for e in range(n_el):
            cap = ep[e, F_CAP]
            if not stick_slip(kinds[e]) or (kinds[e] == FRICTION and cap <= 0.0):
                continue
            if ep[e, F_MODE] > 0.5:
                lam1 = ep[e, F_TORQUE]  # the last stage is evaluated at the step's end
                if abs(lam1) > cap:
                    target = cap if lam1 > 0.0 else -cap
                    den = lam1 - lam0[e]
                    frac = (target - lam0[e]) / den if den != 0.0 else 1.0
                    cut = min(cut, min(max(frac, 0.0), 1.0))
            elif ep[e, F_DIR] != 0.0:
                d = ep[e, F_DIR]
                r0 = 0.0
                r1 = 0.0
                a0 = 0.0
                a1 = 0.0
                for j in range(n):
                    r0 += d * g[e, j] * y[n + j]
                    r1 += d * g[e, j] * y_new[n + j]
                    a0 += d * g[e, j] * k[0, n + j]
                    a1 += d * g[e, j] * k[6, n + j]
                if r0 > 0.0 >= r1:
                    lo, hi = 0.0, 1.0
                    for _ in range(60):
                        mid = 0.5 * (lo + hi)
                        if _hermite(r0, a0, r1, a1, h, mid) > 0.0:
                            lo = mid
                        else:
                            hi = mid
                    cut = min(cut, hi)
        if ncyl > 0 and theta_end == theta_end:
            th0 = theta0
            th1 = theta0
            w0 = 0.0
            w1 = 0.0
            for j in range(n):
                th0 += engine_row[j] * y[j]
                th1 += engine_row[j] * y_new[j]
                w0 += engine_row[j] * y[n + j]
                w1 += engine_row[j] * y_new[n + j]
            if th0 < theta_end <= th1:
                lo, hi = 0.0, 1.0
                for _ in range(60):
                    mid = 0.5 * (lo + hi)
                    if _hermite(th0, w0, th1, w1, h, mid) < theta_end:
                        lo = mid
                    else:
                        hi = mid
                cut = min(cut, hi)
        if cut < 1.0 - 1e-9 and not retry:
            # Land just past the crossing: a relative margin, and a floor of 1e-11 s so that a
            # crossing found at the very start of a step is still passed. The step after it
            # resumes at what the uncut step's error allowed.
            h_resume = h * _growth(err, err_old)
            h = max(cut * h * (1.0 + 1e-7), 1e-11)
            retry = True
            if counters.size > 4:
                counters[4] += 1
            continue
        landed = retry
        retry = False
        h_used = h
        # Cylinder valve events latch fuel and controls (end-of-step state); the last stage is
        # the derivative at the step's end (first same as last) unless they changed.
        stale = False
        if ncyl > 0:
            th0 = theta0
            th1 = theta0
            for j in range(n):
                th0 += engine_row[j] * y[j]
                th1 += engine_row[j] * y_new[j]
            throws = plant.throw_rows
            for c in range(ncyl):
                if throws.shape[0] == ncyl:  # a flexible crank: the cylinder's own throw
                    th0 = theta0
                    th1 = theta0
                    for j in range(n):
                        th0 += throws[c, j] * y[j]
                        th1 += throws[c, j] * y_new[j]
                a = (th0 - phases[c]) % (4.0 * math.pi)
                b = (th1 - phases[c]) % (4.0 * math.pi)
                if _between(a, b, evc):
                    residual[c] = y_new[2 * n + c]
                if _between(a, b, ivc):
                    m_c = y_new[2 * n + c]
                    t_c = y_new[2 * n + ncyl + c]
                    fresh = max(m_c - residual[c], 0.0)
                    afr = demand[1]
                    latch[c, 0] = fresh / afr if eng_p[33] > 0.5 else fresh / (afr + 1.0)
                    vol = cylinder_volume(b, eng_p)
                    latch[c, 1] = m_c * 287.0 * t_c / vol
                    latch[c, 2] = vol
                    latch[c, 3] = t_c
                    controls[c, 1] = demand[1]
                    controls[c, 2] = demand[2]
                    controls[c, 3] = demand[3]
                    controls[c, 4] = demand[4] * mask[c]
                    stale = True
            for c in range(ncyl):
                if controls[c, 0] != demand[0]:
                    controls[c, 0] = demand[0]
                    stale = True
        for i in range(size):
            y[i] = y_new[i]
            if not math.isfinite(y[i]):
                return DIVERGED, t, h
        for c in range(ncyl):
            if not (y[2 * n + c] > 0.0 and y[2 * n + ncyl + c] > 0.0):
                return DIVERGED, t, h
        t += h_used
        counters[2] += 1
        if stale:
            omega = f(t, y, k[0])
        else:
            omega = 0.0
            if ncyl > 0:
                for j in range(n):
                    omega += engine_row[j] * y[n + j]
            for i in range(size):
                k[0, i] = k[6, i]
        if nf > 0:
            for e in range(n_el):
                released[e] = 0
            for _ in range(2 * n_el + 1):
                switched = _friction_update(
                    t, y, plant, released, scratch[S_JOSC], k[0], ev, counters
                )
                if switched < 0:
                    return BUFFER_FULL, t, h
                if switched == 0:
                    break
                omega = f(t, y, k[0])
            for e in range(n_el):
                lam0[e] = ep[e, F_TORQUE]
        r = counters[0]
        if r < rec_t.size:
            rec_t[r] = t
            for i in range(2 * n):
                rec_y[r, i] = y[i]
            rec_w[r] = omega
            counters[0] += 1
            for k_f in range(fric.size):
                rec_f[r, k_f] = ep[fric[k_f], F_TORQUE]
        for e in range(n_el):
            if kinds[e] != CONTACT:
                continue
            delta = 0.0
            for j in range(n):
                delta += g[e, j] * y[j]
            now = 1 if contact.in_reach(delta, ep[e, LASH]) else 0
            if now == inside[e]:
                continue
            inside[e] = now
            ne = counters[1]
            if ne >= ev.shape[0]:
                return BUFFER_FULL, t, h
            rate = 0.0
            accel = 0.0
            for j in range(n):
                rate += g[e, j] * y[n + j]
                accel += g[e, j] * k[0, n + j]
            ev[ne, 0] = t
            ev[ne, 1] = e
            ev[ne, 2] = 1.0 if now == 1 else -1.0
            ev[ne, 3] = rate
            ev[ne, 4] = accel
            ev[ne, 5] = law_point(CONTACT, delta, rate, ep[e])[0]
            counters[1] += 1
        crank_hit = False
        if ncyl > 0 and theta_end == theta_end:
            th = theta0
            for j in range(n):
                th += engine_row[j] * y[j]
            crank_hit = th >= theta_end
        if crank_hit:
            return CRANK_TARGET, t, h
        if counters[0] >= rec_t.size:
            return BUFFER_FULL, t, h
        grown = h * _growth(err, err_old)
        h = min(grown, h) if rejected else grown
        if landed:
            h = max(h, h_resume)
        err_old = max(err, 1e-4)
        rejected = False
