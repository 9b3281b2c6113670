"""Compiled core of the monodromy of a linear periodic system (numba, ``cache=True``).

The system, in the modal coordinates ξ of its constant part (eigenvalues λ):

    ξ' = Λ·ξ + B̃·u,   u_a = Σ_o [route_o = a]·g_o(t)·y_o,   y = Re(C̃·ξ) (see below),

r_o output channels y_o (an element's coordinate or rate), each fed back with the periodic gain
g_o(t) (the law derivative's departure from its constant part) into the torque u of its
element ``route_o``. The state is real: of each complex-conjugate pair of modes only the one
of positive imaginary part is propagated (the other is its conjugate), so that
y_o = Σ_n w_n·Re(C̃_on·ξ_n) with w_n = 2 for a pair and 1 for a real mode, and the torques are
real. The columns of the propagated matrix are the modal coordinates of the n_s unit states.

The gains are known at N uniform samples of the period (the AFT's), each held over its
sample's interval. The period is cut into blocks of samples (:func:`plan`): a run of samples
where every gain is zero is one exact step ξ ← e^{Λh}·ξ; elsewhere blocks of at most
``longest`` samples over which each gain is a straight line within ``tol`` of its samples, and
short enough that the fastest rate the gains impose times the block's duration is at most
``reach``: down to single samples (a sample's constant gain), and a single sample in equal
substeps where one is not short enough. Over a block the torques are taken as the polynomial
through their values at the two Gauss-Legendre nodes c₁, c₂ of the block (exponential
collocation):

    ξ(t) = e^{Λt}·ξ₀ + Σ_j Q_j(t)·B̃·u_j,   Q_j(t) = ∫₀ᵗ e^{Λ(t−σ)}·ℓ_j(σ/h) dσ,
    u_i = g(c_i·h)·y(c_i·h),

ℓ_j the Lagrange polynomials of the nodes, Q_j from φ₁(z) = (e^z − 1)/z and
φ₂(z) = (e^z − 1 − z)/z². The constant part is exact at any step (stiff modes included); the
coupling is of fourth order in the block's duration where the gains are smooth.

Conventions: complex128 modal matrices, float64 gains and rates, int64 indices; no Python
objects.
"""

from __future__ import annotations

import math

import numpy as np

from torsionkit.toolkit.jit import njit

C1 = 0.5 - math.sqrt(3.0) / 6.0  # Gauss-Legendre nodes on [0, 1]
C2 = 0.5 + math.sqrt(3.0) / 6.0
SERIES = 0.5  # |z| below which φ₁, φ₂ are summed as their Taylor series


@njit(cache=True, nogil=True)
def _phi12(z):
    """φ₁(z) = (e^z − 1)/z and φ₂(z) = (e^z − 1 − z)/z² of a complex z."""
    if abs(z) < SERIES:
        p1 = 0j
        p2 = 0j
        term1 = 1.0 + 0j  # z^k/(k+1)!
        term2 = 0.5 + 0j  # z^k/(k+2)!
        for k in range(18):
            p1 += term1
            p2 += term2
            term1 = term1 * z / (k + 2)
            term2 = term2 * z / (k + 3)
        return p1, p2
    e = np.exp(z)
    p1 = (e - 1.0) / z
    return p1, (p1 - 1.0) / z


@njit(cache=True, nogil=True)
def prepare(mass, damping, stiffness, g, a, b, zero_tol):
    """Return the state matrix of the constant part and the departures' channels.

    ``mass``, ``damping``, ``stiffness`` (n, n); ``g`` (m, n) the couplings;
    ``a``, ``b`` (m, N): the law derivatives by the coordinate [N·m/rad] and the rate
    [N·m·s/rad]. The constant part of ``a`` is its median, that of ``b`` its minimum. A
    channel acts where its departure exceeds 1e-12 of the derivative's scale; a departure
    below ``zero_tol`` of the channel's largest is zero. Returns (1 if a derivative or the
    state matrix is not finite else 0, state (2n, 2n), g, G·M⁻¹ (m, n), gains (ro, N),
    element (ro,), coordinate (ro,) bool, rate (N,) [1/s]: √(|Δa|·κ) of the coordinate
    departures, κ = G·M⁻¹·Gᵀ, zero (N,) bool, scale (ro,)).
    """
    m, n = a.shape
    dofs = mass.shape[0]
    minv = np.linalg.inv(mass)
    gm = g @ minv
    base_a = np.empty(m)
    base_b = np.empty(m)
    on = np.zeros(2 * m, np.bool_)
    bad = 0
    for e in range(m):
        for k in range(n):
            if not (np.isfinite(a[e, k]) and np.isfinite(b[e, k])):
                bad = 1
        if bad:
            break
        base_a[e] = np.median(a[e])
        base_b[e] = b[e].min()
        stiff = 0.0
        damp = 0.0
        for i in range(dofs):
            for j in range(dofs):
                stiff += g[e, i] * stiffness[i, j] * g[e, j]
                damp += g[e, i] * damping[i, j] * g[e, j]
        top_a, top_b, dev_a, dev_b = 0.0, 0.0, 0.0, 0.0
        for k in range(n):
            top_a = max(top_a, abs(a[e, k]))
            top_b = max(top_b, abs(b[e, k]))
            dev_a = max(dev_a, abs(a[e, k] - base_a[e]))
            dev_b = max(dev_b, b[e, k] - base_b[e])
        on[e] = dev_a > 1e-12 * (top_a + abs(stiff))
        on[m + e] = dev_b > 1e-12 * (top_b + abs(damp))
    state = np.zeros((2 * dofs, 2 * dofs))
    if bad:
        on[:] = False
    else:
        k_base = stiffness.copy()
        c_base = damping.copy()
        for e in range(m):
            for i in range(dofs):
                for j in range(dofs):
                    k_base[i, j] += g[e, i] * base_a[e] * g[e, j]
                    c_base[i, j] += g[e, i] * base_b[e] * g[e, j]
        mk = minv @ k_base
        mc = minv @ c_base
        for i in range(dofs):
            state[i, dofs + i] = 1.0
            for j in range(dofs):
                state[dofs + i, j] = -mk[i, j]
                state[dofs + i, dofs + j] = -mc[i, j]
                if not (np.isfinite(mk[i, j]) and np.isfinite(mc[i, j])):
                    bad = 1
    ro = 0
    for c in range(2 * m):
        ro += on[c]
    gains = np.empty((ro, n))
    element = np.empty(ro, np.int64)
    coordinate = np.empty(ro, np.bool_)
    scale = np.zeros(ro)
    rate = np.zeros(n)
    o = 0
    for c in range(2 * m):
        if not on[c]:
            continue
        e = c % m
        element[o] = e
        coordinate[o] = c < m
        kappa = 0.0
        for i in range(dofs):
            kappa += gm[e, i] * g[e, i]
        for k in range(n):
            v = a[e, k] - base_a[e] if c < m else b[e, k] - base_b[e]
            gains[o, k] = v
            scale[o] = max(scale[o], abs(v))
            if c < m:
                rate[k] = max(rate[k], math.sqrt(abs(v) * kappa))
        o += 1
    zero = np.ones(n, np.bool_)
    for o in range(ro):
        for k in range(n):
            if abs(gains[o, k]) > zero_tol * scale[o]:
                zero[k] = False
    return bad, state, g, gm, element, coordinate, gains, rate, zero, scale


@njit(cache=True, nogil=True)
def _accepts(gains, rate, k0, k1, dt, tol, scale, reach):
    """Whether samples k0…k1 make one block: short enough, every gain a straight line."""
    n = k1 - k0 + 1
    if n == 1:
        return True
    top = 0.0
    for k in range(k0, k1 + 1):
        top = max(top, rate[k])
    if top * n * dt > reach:
        return False
    mid = 0.5 * (n - 1)
    tt = 0.0
    for k in range(n):
        tt += (k - mid) ** 2
    for o in range(gains.shape[0]):
        mean = 0.0
        slope = 0.0
        for k in range(n):
            g = gains[o, k0 + k]
            mean += g
            slope += g * (k - mid)
        mean /= n
        slope /= tt
        for k in range(n):
            if abs(gains[o, k0 + k] - mean - slope * (k - mid)) > tol * scale[o]:
                return False
    return True


@njit(cache=True, nogil=True)
def plan(gains, rate, zero, dt, longest, tol, scale, reach):
    """Cut the N samples into blocks: rows (first sample, last sample, substeps).

    Substeps 0 mark a run where every gain is zero (``zero`` (N,)). ``rate`` (N,) is the
    fastest rate the gains impose at each sample [1/s], ``dt`` a sample's duration [s];
    ``longest`` the most samples of a block where the gains act, ``tol`` the straight-line
    tolerance relative to each gain's ``scale``, ``reach`` the most rate × duration of a block
    or substep.
    """
    n = gains.shape[1]
    out = np.empty((n, 3), np.int64)
    count = 0
    stack = np.empty((64, 2), np.int64)
    k = 0
    while k < n:
        k1 = k
        if zero[k]:
            while k1 + 1 < n and zero[k1 + 1]:
                k1 += 1
            out[count, 0], out[count, 1], out[count, 2] = k, k1, 0
            count += 1
            k = k1 + 1
            continue
        while k1 + 1 < n and not zero[k1 + 1] and k1 + 1 - k < longest:
            k1 += 1
        # Halve the stretch k…k1 until each part is a block.
        stack[0, 0], stack[0, 1] = k, k1
        top = 1
        while top > 0:
            top -= 1
            a, b = stack[top, 0], stack[top, 1]
            if _accepts(gains, rate, a, b, dt, tol, scale, reach):
                out[count, 0], out[count, 1] = a, b
                out[count, 2] = max(1, math.ceil(rate[a] * dt / reach)) if a == b else 1
                count += 1
            else:
                m = (a + b) // 2
                stack[top, 0], stack[top, 1] = m + 1, b  # the later half after the earlier
                stack[top + 1, 0], stack[top + 1, 1] = a, m
                top += 2
        k = k1 + 1
    return out[:count]


@njit(cache=True, nogil=True)
def _line(gains, o, k0, k1, theta):
    """Return the straight line fitted to gain o over samples k0…k1 at θ ∈ [0, 1] of the block."""
    n = k1 - k0 + 1
    mean = 0.0
    for k in range(n):
        mean += gains[o, k0 + k]
    mean /= n
    if n == 1:
        return mean
    mid = 0.5 * (n - 1)
    slope = 0.0
    tt = 0.0
    for k in range(n):
        slope += gains[o, k0 + k] * (k - mid)
        tt += (k - mid) ** 2
    slope /= tt
    return mean + slope * (theta * n - 0.5 - mid)


@njit(cache=True, nogil=True)
def _step(lam, weight, bt, ct, h, e_end, qb, wc, kk):
    """Fill the coefficients of a step of duration ``h`` [s].

    e^{Λh}, Q_j(h)·B̃, the node rows w·C̃·e^{Λ c_i h} and the collocation's
    Re(w·C̃·Q_j(c_i h)·B̃) (outputs × inputs, per node i and polynomial j).
    """
    nk = lam.size
    ri = bt.shape[1]
    ro = ct.shape[0]
    nodes = (C1, C2)
    # ℓ_j(θ) = α_j + β_j·θ through the nodes
    alpha = (-C2 / (C1 - C2), -C1 / (C2 - C1))
    beta = (1.0 / (C1 - C2), 1.0 / (C2 - C1))
    for i in range(2):
        for j in range(2):
            for o in range(ro):
                for bb in range(ri):
                    kk[i, j, o, bb] = 0.0
    for n in range(nk):
        e_end[n] = np.exp(lam[n] * h)
        p1, p2 = _phi12(lam[n] * h)
        for j in range(2):
            qj = alpha[j] * h * p1 + beta[j] * h * p2
            for bb in range(ri):
                qb[n, j * ri + bb] = qj * bt[n, bb]
        for i in range(2):
            t = nodes[i] * h
            zz = lam[n] * t
            en = np.exp(zz)
            p1, p2 = _phi12(zz)
            for o in range(ro):
                wo = weight[n] * ct[o, n]
                wc[i, o, n] = wo * en
                for j in range(2):
                    q = alpha[j] * t * p1 + beta[j] / h * t * t * p2
                    for bb in range(ri):
                        kk[i, j, o, bb] += (wo * q * bt[n, bb]).real


@njit(cache=True, nogil=True)
def propagate(lam, weight, z, bt, ct, route, gains, blocks, dt):
    """Propagate the modal states ``z`` (nk, ns) over the blocks; 1 on a singular step, else 0.

    ``lam`` (nk,) the propagated modes' eigenvalues [1/s] and ``weight`` (nk,) their weights
    (2 for a pair, 1 for a real mode); ``bt`` (nk, ri) and ``ct`` (ro, nk) the modal input and
    output matrices; ``route`` (ro,) each output's input; ``gains`` (ro, N) the gains' samples;
    ``blocks`` from :func:`plan`; ``dt`` a sample's duration [s]. A step's coefficients are
    formed once per duration (most blocks share a few).
    """
    nk, ns = z.shape
    ri = bt.shape[1]
    ro = ct.shape[0]
    size = 2 * ri
    n_samples = gains.shape[1]
    # One slot per distinct step duration: n samples in one step (key n), or one sample in
    # s substeps (key N + s).
    most = 1
    for b in range(blocks.shape[0]):
        most = max(most, blocks[b, 2])
    slot = np.full(n_samples + most + 1, -1, np.int64)
    count = 0
    for b in range(blocks.shape[0]):
        if blocks[b, 2] == 0:
            continue
        key = blocks[b, 1] - blocks[b, 0] + 1 if blocks[b, 2] == 1 else n_samples + blocks[b, 2]
        if slot[key] < 0:
            slot[key] = count
            count += 1
    e_end = np.empty((count, nk), np.complex128)
    qb = np.empty((count, nk, size), np.complex128)  # Q_j(h)·B̃: column j·ri + b
    wc = np.empty((count, 2, ro, nk), np.complex128)  # w_n·C̃_on·e^{λ_n c_i h}
    kk = np.empty((count, 2, 2, ro, ri))
    done = np.zeros(count, np.bool_)
    g = np.empty((2, ro))
    s = np.empty((size, size))
    s0 = np.empty((size, size))
    u = np.empty((size, ns))
    zr = np.empty((nk, ns))  # z held as its real and imaginary parts
    zi = np.empty((nk, ns))
    for n in range(nk):
        for c in range(ns):
            zr[n, c] = z[n, c].real
            zi[n, c] = z[n, c].imag
    for b in range(blocks.shape[0]):
        k0, k1, steps = blocks[b, 0], blocks[b, 1], blocks[b, 2]
        if steps == 0:
            h = (k1 - k0 + 1) * dt
            for n in range(nk):
                en = np.exp(lam[n] * h)
                er, ei = en.real, en.imag
                for c in range(ns):
                    a_r, a_i = zr[n, c], zi[n, c]
                    zr[n, c] = er * a_r - ei * a_i
                    zi[n, c] = er * a_i + ei * a_r
            continue
        q = slot[k1 - k0 + 1 if steps == 1 else n_samples + steps]
        if not done[q]:
            h = (k1 - k0 + 1) * dt / steps
            _step(lam, weight, bt, ct, h, e_end[q], qb[q], wc[q], kk[q])
            done[q] = True
        for o in range(ro):
            g[0, o] = _line(gains, o, k0, k1, C1)
            g[1, o] = _line(gains, o, k0, k1, C2)
        # Collocation: u_i − g_i·Σ_j Re(w·C̃·Q_j(c_i h)·B̃)·u_j = g_i·Re(w·C̃·e^{Λ c_i h}·ξ₀).
        for r in range(size):
            for c in range(size):
                s0[r, c] = 1.0 if r == c else 0.0
        for i in range(2):
            for o in range(ro):
                a = i * ri + route[o]
                for j in range(2):
                    for bb in range(ri):
                        s0[a, j * ri + bb] -= g[i, o] * kk[q, i, j, o, bb]
        for _ in range(steps):
            for r in range(size):
                for c in range(ns):
                    u[r, c] = 0.0
                for c in range(size):
                    s[r, c] = s0[r, c]
            for i in range(2):
                for o in range(ro):
                    gi = g[i, o]
                    if gi == 0.0:
                        continue
                    r = i * ri + route[o]
                    for n in range(nk):
                        w = gi * wc[q, i, o, n]
                        wr, wi = w.real, -w.imag
                        for c in range(ns):
                            u[r, c] += wr * zr[n, c] + wi * zi[n, c]
            if not _solve(s, u):
                return 1
            # ξ(h) = e^{Λh}·ξ₀ + Σ_j Q_j(h)·B̃·u_j
            for n in range(nk):
                er, ei = e_end[q, n].real, e_end[q, n].imag
                for c in range(ns):
                    a_r, a_i = zr[n, c], zi[n, c]
                    zr[n, c] = er * a_r - ei * a_i
                    zi[n, c] = er * a_i + ei * a_r
                for r in range(size):
                    qr, qi = qb[q, n, r].real, qb[q, n, r].imag
                    for c in range(ns):
                        zr[n, c] += qr * u[r, c]
                        zi[n, c] += qi * u[r, c]
    for n in range(nk):
        for c in range(ns):
            z[n, c] = complex(zr[n, c], zi[n, c])
    return 0


@njit(cache=True, nogil=True)
def finish(
    wr,
    wi,
    vr,
    g,
    gm,
    element,
    coordinate,
    gains,
    rate,
    zero,
    scale,
    dt,
    longest,
    tol,
    reach,
    max_condition,
):
    """Return (code, condition, monodromy (ns, ns) in the physical states).

    ``wr``, ``wi``, ``vr``: the constant part's eigenvalues [1/s] and right eigenvectors as
    LAPACK's dgeev returns them (a complex pair in two columns, the real and the imaginary
    part of the first); the rest from :func:`prepare`; ``dt`` a sample's duration [s];
    ``longest``, ``tol``, ``reach`` as in :func:`plan`. The condition is that of the
    eigenvectors in the 1-norm (the monodromy is not formed beyond ``max_condition``); code 1
    is a singular collocation step, 2 a monodromy that is not finite.
    """
    ns = wr.size
    lam = np.empty(ns, np.complex128)
    vec = np.empty((ns, ns), np.complex128)
    j = 0
    while j < ns:
        if wi[j] == 0.0 or j == ns - 1:
            lam[j] = wr[j]
            for r in range(ns):
                vec[r, j] = vr[r, j]
            j += 1
        else:
            lam[j] = complex(wr[j], wi[j])
            lam[j + 1] = complex(wr[j + 1], wi[j + 1])
            for r in range(ns):
                vec[r, j] = complex(vr[r, j], vr[r, j + 1])
                vec[r, j + 1] = complex(vr[r, j], -vr[r, j + 1])
            j += 2
    inv_vec = np.linalg.inv(vec)
    ns = lam.size
    mono = np.zeros((ns, ns))
    n1 = 0.0
    n2 = 0.0
    for c in range(ns):
        s1 = 0.0
        s2 = 0.0
        for r in range(ns):
            s1 += abs(vec[r, c])
            s2 += abs(inv_vec[r, c])
        n1 = max(n1, s1)
        n2 = max(n2, s2)
    condition = n1 * n2
    if not condition <= max_condition:
        return 0, condition, mono
    ns = lam.size
    n = ns // 2
    ro = element.size
    # the inputs: the elements with a channel, in order
    used = np.zeros(g.shape[0], np.bool_)
    for o in range(ro):
        used[element[o]] = True
    index = np.full(g.shape[0], -1, np.int64)
    ri = 0
    for e in range(g.shape[0]):
        if used[e]:
            index[e] = ri
            ri += 1
    route = np.empty(ro, np.int64)
    for o in range(ro):
        route[o] = index[element[o]]
    # Of each conjugate pair of modes the one of positive imaginary part (the other its
    # conjugate).
    nk = 0
    for i in range(ns):
        nk += lam[i].imag >= 0
    keep = np.empty(nk, np.int64)
    weight = np.empty(nk)
    j = 0
    for i in range(ns):
        if lam[i].imag >= 0:
            keep[j] = i
            weight[j] = 2.0 if lam[i].imag > 0 else 1.0
            j += 1
    z = np.empty((nk, ns), np.complex128)
    bt = np.zeros((nk, ri), np.complex128)
    ct = np.zeros((ro, nk), np.complex128)
    lk = np.empty(nk, np.complex128)
    for j in range(nk):
        i = keep[j]
        lk[j] = lam[i]
        for c in range(ns):
            z[j, c] = inv_vec[i, c]
        for e in range(g.shape[0]):
            if index[e] < 0:
                continue
            acc = 0j
            for q in range(n):
                acc -= inv_vec[i, n + q] * gm[e, q]  # inputs: −M⁻¹·Gᵀ on the rates
            bt[j, index[e]] = acc
        for o in range(ro):
            off = 0 if coordinate[o] else n
            acc = 0j
            for q in range(n):
                acc += g[element[o], q] * vec[off + q, i]
            ct[o, j] = acc
    blocks = plan(gains, rate, zero, dt, longest, tol, scale, reach)
    if propagate(lk, weight, z, bt, ct, route, gains, blocks, dt):
        return 1, condition, mono
    for j in range(nk):
        i = keep[j]
        for r in range(ns):
            v = weight[j] * vec[r, i]
            for c in range(ns):
                mono[r, c] += (v * z[j, c]).real
    for r in range(ns):
        for c in range(ns):
            if not np.isfinite(mono[r, c]):
                return 2, condition, mono
    return 0, condition, mono


@njit(cache=True, nogil=True)
def _solve(a, rhs):
    """Solve a·X = rhs in place (rhs ← X) by Gaussian elimination with partial pivoting."""
    n = a.shape[0]
    for col in range(n):
        p = col
        best = abs(a[col, col])
        for r in range(col + 1, n):
            if abs(a[r, col]) > best:
                best = abs(a[r, col])
                p = r
        if best == 0.0 or not np.isfinite(best):
            return False
        if p != col:
            for c in range(n):
                a[col, c], a[p, c] = a[p, c], a[col, c]
            for c in range(rhs.shape[1]):
                rhs[col, c], rhs[p, c] = rhs[p, c], rhs[col, c]
        piv = a[col, col]
        for r in range(col + 1, n):
            f = a[r, col] / piv
            if f == 0.0:
                continue
            for c in range(col, n):
                a[r, c] -= f * a[col, c]
            for c in range(rhs.shape[1]):
                rhs[r, c] -= f * rhs[col, c]
    for col in range(n - 1, -1, -1):
        piv = a[col, col]
        for c in range(rhs.shape[1]):
            acc = rhs[col, c]
            for k in range(col + 1, n):
                acc -= a[col, k] * rhs[k, c]
            rhs[col, c] = acc / piv
    return True
