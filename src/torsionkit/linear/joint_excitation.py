"""The Cardan joints' kinematic excitation of a linear model, per order of the engine speed.

About the steady motion, each inertia a shaft with joints joins turns at its mean speed Ω_s
(the same at both ends: the joints' mean ratio is 1), so that the angle of an end joint's lead
s(θ − ψ) = Σ aₙ·sin 2n(θ − ψ), aₙ = tⁿ/n (:mod:`torsionkit.toolkit.laws.cardan`), runs at the
engine orders 2n·Ω_s/Ω. Kept to first order in the leads (the shaft's tangent stays k, c; the
terms in both the lead and the vibration are left out), the shaft adds the generalized forces

    F = −(e_u − e_d)·[k·(S_u − S_d) + c·Ω_s·(S′_u − S′_d)] − τ₀·(S′_u·e_u − S′_d·e_d)

at each such order, S and S′ the complex amplitudes of the leads and of their slopes s′ and τ₀
the shaft's mean torque: the kinematic displacement on the spring and the mean torque through
the fluctuating speed ratio. Angles are referred to the crank angle θ_e: each inertia turns at
θ = (Ω_s/Ω)·θ_e + θ₀, θ₀ its static angle at crank angle zero (the simulator's start: every
coordinate at its static deflection, :func:`static_angles`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from torsionkit.errors import ConfigurationError
from torsionkit.toolkit.joints import CardanShaft, cardan_shafts
from torsionkit.toolkit.laws.cardan import lead_harmonics


@dataclass(frozen=True, eq=False)
class JointExcitation:
    """The joints' generalized forces at their engine orders, at one engine speed.

    Parameters
    ----------
    orders : ndarray
        Engine orders 2n·Ω_s/Ω of the leads' harmonics, one per shaft and harmonic. [-]
    forces : ndarray
        Complex generalized force over the linear model's kept coordinates, shape
        (orders, n). [N·m]
    leads : dict
        Shaft element name → complex amplitude of its kinematic lead S_u − S_d at each order
        (zero at the other shafts' orders). [rad]
    """

    orders: NDArray
    forces: NDArray
    leads: dict


def joint_excitation(
    lin,
    engine_speed: float,
    dof_speeds: NDArray,
    shaft_torques: dict,
    harmonics: int = 2,
    dof_angles: NDArray | None = None,
) -> JointExcitation:
    """Return the Cardan joints' forces on ``lin`` at ``engine_speed``.

    Parameters
    ----------
    lin : LinearModel
        The linear model (its kept coordinates and physical rows).
    engine_speed : float
        The engine (reference) speed the orders are counted in. [rad/s]
    dof_speeds : ndarray
        Mean speed of every physical DOF at that engine speed. [rad/s]
    shaft_torques : dict
        Mean torque of each shaft with joints, by element name. [N·m]
    harmonics : int
        Harmonics 2n of the shaft speed kept per joint, n = 1 … ``harmonics``. [-]
    dof_angles : ndarray, optional
        Angle θ₀ of every physical DOF at crank angle zero; default zero. [rad]
    """
    dt = lin.drivetrain
    orders, forces, leads = [], [], {}
    shafts = cardan_shafts(dt)
    angles = np.zeros(len(dt.dofs)) if dof_angles is None else np.asarray(dof_angles, float)
    for shaft in shafts:
        for n in range(1, harmonics + 1):
            order, force, lead = _shaft_order(
                lin, shaft, n, engine_speed, dof_speeds, shaft_torques, angles
            )
            orders.append(order)
            forces.append(force)
            leads.setdefault(shaft.element, []).append((len(orders) - 1, lead))
    table = {}
    for name, entries in leads.items():
        row = np.zeros(len(orders), complex)
        for k, value in entries:
            row[k] = value
        table[name] = row
    n_kept = len(lin.coordinates)
    return JointExcitation(
        np.array(orders, float),
        np.array(forces, complex).reshape(len(orders), n_kept),
        table,
    )


def _shaft_order(lin, shaft: CardanShaft, n, engine_speed, dof_speeds, shaft_torques, angles):
    dt = lin.drivetrain
    i_u, i_d = dt.dof_index(shaft.upstream), dt.dof_index(shaft.downstream)
    speed = float(dof_speeds[i_u])
    ratio = speed / engine_speed
    sign = 1.0 if ratio >= 0.0 else -1.0
    lead, slope = [], []
    ends = zip(shaft.working_angles, shaft.phases, (angles[i_u], angles[i_d]), strict=True)
    for angle, phase, start in ends:
        a = lead_harmonics(angle, n)[-1] if angle > 0.0 else 0.0
        # sin 2n(θ − ψ) with θ = r·θ_e + θ₀: Re(−i·e^{2in(θ₀ − ψ)}·e^{2inrθ_e}) for r > 0
        turn = np.exp(2j * n * (start - phase))
        lead.append(-1j * a * turn)
        slope.append(2 * n * a * turn)
    if sign < 0.0:  # turning backwards: the order 2n·|r| of the conjugate
        lead, slope = [np.conj(x) for x in lead], [np.conj(x) for x in slope]
    f = np.zeros(len(dt.dofs), complex)
    on_spring = shaft.stiffness * (lead[0] - lead[1]) + shaft.damping * speed * (
        slope[0] - slope[1]
    )
    f[i_u] -= on_spring
    f[i_d] += on_spring
    torque = float(shaft_torques[shaft.element])
    f[i_u] -= torque * slope[0]
    f[i_d] += torque * slope[1]
    return 2 * n * abs(ratio), lin.physical.T @ f, lead[0] - lead[1]


def state_excitation(lin, state, engine_speed: float, harmonics: int = 2) -> JointExcitation:
    """Return :func:`joint_excitation` at an operating state, its speeds scaled to ``engine_speed``.

    Parameters
    ----------
    lin : LinearModel
        The linear model.
    state : OperatingState or None
        The operating state giving the speed ratios and the shafts' mean torques.
    engine_speed : float
        Engine speed. [rad/s]
    harmonics : int
        Harmonics 2n of the shaft speed kept per joint. [-]
    """
    if state is None:
        raise ConfigurationError(
            "the Cardan joints' excitation needs an operating point (their shafts' speed and "
            "mean torque)"
        )
    speeds = np.asarray(state.speeds, float) * (engine_speed / state.point.engine_speed)
    torques = {s.element: state.element(s.element).torque for s in cardan_shafts(lin.drivetrain)}
    dt = state.drivetrain
    deflections = np.array([state.element(e.name).deflection for e in dt.elements])
    ratios = np.asarray(state.speeds, float) / state.point.engine_speed
    angles = static_angles(dt, deflections, ratios)
    return joint_excitation(lin, engine_speed, speeds, torques, harmonics, angles)


def static_angles(dt, deflections: NDArray, ratios: NDArray) -> NDArray:
    """Return each physical DOF's angle θ₀ at crank angle zero in a static state. [rad]

    The coordinates at the elements' static deflections (least squares over the couplings, as
    the simulator starts), less each DOF's speed ratio times the crank angle there.

    Parameters
    ----------
    dt : Drivetrain
        The assembled drivetrain.
    deflections : ndarray
        Static relative angle of every element, in element order (drags left out). [rad]
    ratios : ndarray
        Speed of each physical DOF per engine speed. [-]
    """
    keep = [k for k, e in enumerate(dt.elements) if e.kind != "drag"]
    if not keep:
        return np.zeros(len(dt.dofs))
    rows = np.array([dt.reduced_coupling(dt.elements[k]) for k in keep])
    q = np.linalg.lstsq(rows, np.asarray(deflections, float)[keep], rcond=None)[0]
    crank = float((dt.transform.T @ dt.engine_input()) @ q) if dt.engine_dofs else 0.0
    return dt.transform @ q - np.asarray(ratios, float) * crank


__all__ = ["JointExcitation", "joint_excitation", "state_excitation", "static_angles"]
