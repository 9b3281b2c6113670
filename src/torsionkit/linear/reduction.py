"""Model reduction that keeps the rigid-body behaviour: modal and balanced truncation.

python-control's ``balred``/``hsvd`` need a stable system; a drivetrain has a rigid-body mode
(a pole at zero, or a slow real pole from the road load), so they fail or silently keep it.
Here the slow part (poles with |λ| below a threshold) is split off exactly by an ordered real
Schur form and a Sylvester decoupling; only the remaining stable part is balanced and truncated,
by the square-root method. The frequency-response error over the band of interest is reported.
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np
from numpy.typing import NDArray
from scipy.linalg import cholesky, eigh, schur, solve_continuous_lyapunov, solve_sylvester, svd

from torsionkit.errors import NumericalError
from torsionkit.linear.linearization import LinearModel
from torsionkit.linear.modal import modal_analysis


@dataclass(frozen=True, eq=False)
class ReducedModel:
    """A reduced state-space model and how well it matches the full one.

    Parameters
    ----------
    system : control.StateSpace
        The reduced model (inputs and outputs labelled as the full one).
    method : str
        ``modal`` or ``balanced``.
    states : int
        Number of states kept.
    rigid_states : int
        States of the slow (rigid-body) part, kept exactly.
    hankel_singular_values : ndarray or None
        Of the stable part (balanced truncation), descending.
    band : tuple of float
        Band of interest. [Hz]
    max_relative_error : float
        max over the band of ‖H − H_r‖/‖H‖ (largest singular value). [-]
    """

    system: control.StateSpace
    method: str
    states: int
    rigid_states: int
    hankel_singular_values: NDArray | None
    band: tuple[float, float]
    max_relative_error: float


def modal_truncation(
    lin: LinearModel,
    inputs: list[str],
    outputs: list[str],
    modes: int,
    band: tuple[float, float] = (1.0, 1000.0),
) -> ReducedModel:
    """Keep the rigid-body modes and the ``modes`` lowest flexible modes (second-order form)."""
    w2, phi = eigh(lin.stiffness, lin.mass)
    flexible = modal_analysis(lin).modes
    rigid = sum(m.rigid_body for m in flexible)
    keep = rigid + modes
    if keep > len(w2):
        raise NumericalError(f"only {len(w2) - rigid} flexible modes exist (asked {modes})")
    basis = phi[:, :keep]
    reduced = LinearModel(
        drivetrain=lin.drivetrain,
        state=lin.state,
        mass=basis.T @ lin.mass @ basis,
        damping=basis.T @ lin.damping @ basis,
        stiffness=basis.T @ lin.stiffness @ basis,
        structural=basis.T @ lin.structural @ basis,
        coordinates=tuple(f"mode{k + 1}" for k in range(keep)),
        condensation=lin.condensation @ basis,
        tangents=lin.tangents,
        reference_frequency=lin.reference_frequency,
    )
    system = reduced.to_statespace(inputs, outputs)
    error = _band_error(lin.to_statespace(inputs, outputs), system, band)
    return ReducedModel(system, "modal", 2 * keep, 2 * rigid, None, band, error)


def balanced_truncation(
    lin: LinearModel,
    inputs: list[str],
    outputs: list[str],
    order: int,
    band: tuple[float, float] = (1.0, 1000.0),
    slow: float = 0.05,
) -> ReducedModel:
    """Balanced truncation to ``order`` states in all, the slow part kept exactly.

    Parameters
    ----------
    lin : LinearModel
        The full model.
    inputs, outputs : list of str
        Input and output names (as for :meth:`LinearModel.to_statespace`).
    order : int
        States of the reduced model, slow part included.
    band : tuple of float
        Band of interest for the reported error. [Hz]
    slow : float
        Poles with |λ| below 2π·slow are the slow (rigid-body) part. [Hz]
    """
    full = lin.to_statespace(inputs, outputs)
    a, b, c, d = (np.asarray(x) for x in (full.A, full.B, full.C, full.D))
    threshold = 2 * np.pi * slow
    t, z, n_slow = schur(a, output="real", sort=lambda re, im: np.hypot(re, im) < threshold)
    if order < n_slow:
        raise NumericalError(f"order {order} is below the {n_slow} slow states that must be kept")
    t11, t12, t22 = t[:n_slow, :n_slow], t[:n_slow, n_slow:], t[n_slow:, n_slow:]
    # Decouple: with X solving T11·X − X·T22 = −T12, [[I, X], [0, I]] block-diagonalizes T.
    x = solve_sylvester(t11, -t22, -t12) if n_slow else np.zeros((0, len(a)))
    bz, cz = z.T @ b, c @ z
    # New coordinates ξ = W⁻¹·Zᵀ·x with W⁻¹ = [[I, −X], [0, I]].
    b1 = bz[:n_slow] - x @ bz[n_slow:]
    b2 = bz[n_slow:]
    c1 = cz[:, :n_slow]
    c2 = cz[:, n_slow:] + c1 @ x
    if np.max(np.linalg.eigvals(t22).real, initial=-1.0) >= 0:
        raise NumericalError("the fast part is not stable: check the damping of the model")
    p = solve_continuous_lyapunov(t22, -b2 @ b2.T)
    q = solve_continuous_lyapunov(t22.T, -c2.T @ c2)
    lp = _psd_cholesky(p)
    lq = _psd_cholesky(q)
    try:
        u, s, vt = svd(lq.T @ lp)
    except np.linalg.LinAlgError as exc:
        raise NumericalError(f"balancing SVD failed: {exc}") from None
    keep = order - n_slow
    meaningful = int(np.count_nonzero(s > 1e-10 * s[0])) if s.size else 0
    if keep > meaningful:
        raise NumericalError(
            f"order {order} asks for states that are numerically unobservable or uncontrollable: "
            f"the largest meaningful order is {n_slow + meaningful} ({n_slow} slow + {meaningful} "
            "balanced states)"
        )
    sr = s[:keep] ** -0.5
    left = (lq @ u[:, :keep]) * sr
    right = (lp @ vt[:keep].T) * sr
    ar = np.block(
        [[t11, np.zeros((n_slow, keep))], [np.zeros((keep, n_slow)), left.T @ t22 @ right]]
    )
    br = np.vstack([b1, left.T @ b2])
    cr = np.hstack([c1, c2 @ right])
    system = control.ss(
        ar,
        br,
        cr,
        d,
        inputs=full.input_labels,
        outputs=full.output_labels,
        states=[f"slow{k + 1}" for k in range(n_slow)] + [f"balanced{k + 1}" for k in range(keep)],
    )
    error = _band_error(full, system, band)
    return ReducedModel(system, "balanced", order, n_slow, s, band, error)


def _psd_cholesky(m: NDArray) -> NDArray:
    m = 0.5 * (m + m.T)
    try:
        return cholesky(m, lower=True)
    except np.linalg.LinAlgError:
        w, v = np.linalg.eigh(m)
        return v * np.sqrt(np.clip(w, 0.0, None))


def _band_error(full, reduced, band: tuple[float, float], points: int = 400) -> float:
    f = np.geomspace(band[0], band[1], points)
    h = np.asarray(control.frequency_response(full, 2 * np.pi * f).complex)
    hr = np.asarray(control.frequency_response(reduced, 2 * np.pi * f).complex)
    h = h.reshape(full.noutputs, full.ninputs, len(f))
    hr = hr.reshape(full.noutputs, full.ninputs, len(f))
    errors = []
    for k in range(len(f)):
        norm = np.linalg.norm(h[:, :, k], 2)
        errors.append(np.linalg.norm(h[:, :, k] - hr[:, :, k], 2) / max(norm, 1e-300))
    return float(max(errors))
