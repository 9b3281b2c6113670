"""Linear models of a drivetrain at an operating point: M, C, K, named inputs and outputs.

Coordinates are the drivetrain's independent coordinates; results map back to the physical DOFs
through the transformation T. Coordinates without inertia are condensed statically (Guyan, exact
when they carry no damping). The engine DOF carries the cycle-mean oscillating inertia.
Hysteresis (dry friction) does not enter; structural damping (loss factor) enters the frequency
response exactly as complex stiffness and the state-space model as viscous damping η·k/ω_ref.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import eigh

from torsionkit.errors import ConfigurationError, NumericalError
from torsionkit.nonlinear.engine.crank import mean_oscillating_inertia
from torsionkit.toolkit.assembly import Drivetrain, assemble
from torsionkit.toolkit.components import ModelDamping, Vehicle
from torsionkit.toolkit.display import Summary, listing, shows_summary
from torsionkit.toolkit.model import VehicleModel
from torsionkit.toolkit.operating_points import OperatingState, solve_operating_point

if TYPE_CHECKING:
    import control


@shows_summary
@dataclass(frozen=True, eq=False)
class LinearModel:
    """Second-order linear model M q̈ + C q̇ + K q = B u in independent coordinates.

    Parameters
    ----------
    drivetrain : Drivetrain
        The assembled drivetrain (names, transformation).
    state : OperatingState or None
        The operating point it belongs to (None for a model without one).
    mass, damping, stiffness : ndarray
        Reduced matrices. [kg·m²], [N·m·s/rad], [N·m/rad]
    structural : ndarray
        Structural damping matrix Σ η_e k_e g_eᵀ g_e, entering as i·structural. [N·m/rad]
    coordinates : tuple of str
        Names of the kept coordinates (after condensation).
    condensation : ndarray
        q_full = condensation · q_kept. [rad/rad]
    tangents : dict
        Element name → (stiffness [N·m/rad], damping [N·m·s/rad], loss factor [-]).
    reference_frequency : float
        Frequency at which structural damping becomes viscous in the state space. [rad/s]
    """

    drivetrain: Drivetrain
    state: OperatingState | None
    mass: NDArray
    damping: NDArray
    stiffness: NDArray
    structural: NDArray
    coordinates: tuple[str, ...]
    condensation: NDArray
    tangents: dict
    reference_frequency: float = 2 * np.pi * 100.0

    def overview(self) -> Summary:
        """Return the model, gear and operating point and the size of the linear system."""
        dt = self.drivetrain
        rows = [
            ("operating point", where(self)),
            ("coordinates", f"{len(self.coordinates)} ({listing(self.coordinates, 4)})"),
            ("mounts", dt.mounts),
        ]
        return Summary(f"Linear model of {dt.model.name}", rows)

    @cached_property
    def physical(self) -> NDArray:
        """Physical DOF angles per kept coordinate, T·condensation. [rad/rad]"""
        return self.drivetrain.transform @ self.condensation

    @property
    def dof_names(self) -> tuple[str, ...]:
        """Names of the physical DOFs."""
        return self.drivetrain.dof_names

    def input_vector(self, name: str) -> NDArray:
        """Generalized force over kept coordinates of a unit input ``name``.

        ``engine``: the engine torque with its housing reaction; ``engine.cyl<j>``: cylinder j's
        torque alone (on its crank node for a flexible crankshaft); ``road``: a torque on the
        vehicle DOF; an element name: a torque pair that winds the element up (+ on its upstream
        side); a DOF name: a torque on that DOF against the ground.
        """
        dt = self.drivetrain
        if name == "engine":
            f = dt.engine_input()
        elif name.startswith("engine.cyl") and name[len("engine.cyl") :].isdigit():
            cylinder = int(name[len("engine.cyl") :])
            if not 1 <= cylinder <= len(dt.engine_dofs):
                raise ConfigurationError(
                    f"no cylinder {cylinder}: the engine has {len(dt.engine_dofs)}"
                )
            f = dt.engine_input(cylinder)
        elif name == "road":
            if dt.vehicle is None:
                raise ConfigurationError("the model has no vehicle: no 'road' input")
            f = np.zeros(len(dt.dofs))
            f[dt.dof_index(dt.vehicle)] = 1.0
        elif name in dt.dof_names:
            f = np.zeros(len(dt.dofs))
            f[dt.dof_index(name)] = 1.0
        elif name in {e.name for e in dt.elements}:
            f = dt.element(name).coupling.copy()
        else:
            raise ConfigurationError(
                f"unknown input {name!r}: use 'engine', 'road', a DOF or an element name"
            )
        return self.physical.T @ f

    def output_row(self, name: str) -> tuple[NDArray, str, str | None]:
        """Row over kept coordinates, quantity and element of an output ``<name>[.<quantity>]``.

        Quantities: for a DOF ``angle`` [rad], ``speed`` [rad/s] (default), ``acceleration``
        [rad/s²]; for an element ``torque`` [N·m] (default) or ``angle`` (relative angle) [rad].
        """
        dt = self.drivetrain
        elements = {e.name for e in dt.elements}
        base, _, suffix = name.rpartition(".")
        for target, quantity in ((name, ""), (base, suffix)):
            if target in dt.dof_names and quantity in ("", "angle", "speed", "acceleration"):
                return self.physical[dt.dof_index(target)], quantity or "speed", None
            if target in elements and quantity in ("", "torque", "angle"):
                row = dt.element(target).coupling @ self.physical
                return row, quantity or "torque", target
        raise ConfigurationError(
            f"unknown output {name!r}: use a DOF name (.angle/.speed/.acceleration) or an element "
            "name (.torque/.angle)"
        )

    def element_tangent(self, name: str) -> tuple[float, float, float]:
        """Tangent stiffness [N·m/rad], damping [N·m·s/rad], loss factor [-] of element ``name``."""
        return self.tangents[name]

    def to_statespace(self, inputs: list[str], outputs: list[str]) -> control.StateSpace:
        """Return a labelled python-control state space with states (angle, speed) per coordinate.

        Structural damping becomes viscous η·k/ω_ref at ``reference_frequency``. python-control
        forbids ``.`` in signal names, so labels write it as ``:`` (``gear3:free:angle``).
        """
        n = len(self.coordinates)
        m_inv_k = np.linalg.solve(self.mass, self.stiffness)
        c_total = self.damping + self.structural / self.reference_frequency
        m_inv_c = np.linalg.solve(self.mass, c_total)
        a = np.block([[np.zeros((n, n)), np.eye(n)], [-m_inv_k, -m_inv_c]])
        b_full = np.column_stack([self.input_vector(u) for u in inputs])
        b = np.vstack([np.zeros((n, len(inputs))), np.linalg.solve(self.mass, b_full)])
        c_rows, d_rows = [], []
        zeros = np.zeros(n)
        for y in outputs:
            row, quantity, element = self.output_row(y)
            d_row = np.zeros(len(inputs))
            if quantity == "angle":
                c_row = np.concatenate([row, zeros])
            elif quantity == "speed":
                c_row = np.concatenate([zeros, row])
            elif quantity == "acceleration":
                c_row, d_row = row @ a[n:], row @ b[n:]
            else:  # element torque
                k_e, c_e, eta = self.element_tangent(element)
                c_row = np.concatenate(
                    [k_e * row, (c_e + eta * k_e / self.reference_frequency) * row]
                )
            c_rows.append(c_row)
            d_rows.append(d_row)
        states = [f"{c}.angle" for c in self.coordinates] + [f"{c}.speed" for c in self.coordinates]
        # deferred: python-control loads matplotlib and scipy.signal (3 s); only this needs it
        import control

        return control.ss(
            a,
            b,
            np.array(c_rows),
            np.array(d_rows),
            states=[_label(x) for x in states],
            inputs=[_label(x) for x in inputs],
            outputs=[_label(x) for x in outputs],
        )


def where(lin: LinearModel) -> str:
    """Return the operating point of a linear model as a line of text."""
    dt = lin.drivetrain
    if lin.state is None:
        return f"gear {dt.gear}"
    p = lin.state.point
    return f"{p.name}: gear {dt.gear}, {p.engine_speed * 30 / np.pi:.0f} rpm"


def _label(name: str) -> str:
    return name.replace(".", ":")


def linearize(
    model: VehicleModel,
    point,
    *,
    mounts: str | None = None,
    modal_damping: float | None = None,
) -> LinearModel:
    """Linearize ``model`` at an operating point (a name, a spec string or an OperatingPoint).

    Parameters
    ----------
    model : VehicleModel
        The model.
    point : str or OperatingPoint or None
        The operating point; None for a model without engine and gearbox (static deflection zero).
    mounts : {"fixed", "flexible"}, optional
        Override the mounting.
    modal_damping : float, optional
        Classical modal damping of this ratio on every flexible mode (C = M Φ diag(2ζω) Φᵀ M,
        mass-normalized Φ), added to the model's damping like its ``[damping] modal_ratio``. [-]
    """
    if point is None:
        return LinearBuilder(assemble(model, None, mounts)).build(None, modal_damping)
    state = solve_operating_point(model, point, mounts)
    return LinearBuilder(state.drivetrain).build(state, modal_damping)


class LinearBuilder:
    """Builds linear models of one assembled drivetrain at any of its operating states.

    The element outer products g·gᵀ, the mass matrix (with the engine's oscillating inertia) and
    the constant damping are computed once; :meth:`stiffness` assembles K for many states in one
    batched product.

    Parameters
    ----------
    drivetrain : Drivetrain
        The assembled drivetrain.
    """

    def __init__(self, drivetrain: Drivetrain):
        dt = drivetrain
        self.drivetrain = dt
        self.names = [e.name for e in dt.elements]
        g = np.array([dt.reduced_coupling(e) for e in dt.elements]).reshape(
            len(dt.elements), len(dt.coordinates)
        )
        self.outer = np.einsum("ei,ej->eij", g, g)
        self.loss = np.array([getattr(e.law, "loss_factor", 0.0) for e in dt.elements])
        t = dt.transform
        j = dt.inertias.copy()
        cg = np.array([d.damping_to_ground for d in dt.dofs])
        engine = dt.model.engine
        if engine is not None:
            if not engine.oscillating_inertia_included:
                osc = mean_oscillating_inertia(
                    engine.oscillating_mass, engine.crank_radius, engine.rod_ratio
                )
                for node in dt.engine_dofs:
                    j[dt.dof_index(node)] += osc
            if engine.friction_damping:
                cg[dt.dof_index(dt.engine_dofs[0])] += engine.friction_damping
        self.mass = t.T @ (j[:, None] * t)
        self.ground_damping = t.T @ (cg[:, None] * t)
        self.vehicle = next((c for c in dt.model.components if isinstance(c, Vehicle)), None)
        if dt.vehicle is not None:
            row = t[dt.dof_index(dt.vehicle)]
            self.vehicle_outer = np.outer(row, row)

    def tangents(self, state: OperatingState | None) -> tuple[NDArray, NDArray]:
        """Tangent stiffness [N·m/rad] and damping [N·m·s/rad] of every element at ``state``."""
        table = _tangents(self.drivetrain, state)
        k = np.array([table[n][0] for n in self.names])
        c = np.array([table[n][1] for n in self.names])
        return k, c

    def stiffness(self, k: NDArray) -> NDArray:
        """K for tangent stiffnesses ``k`` of shape (..., elements). [N·m/rad]"""
        return np.einsum("...e,eij->...ij", k, self.outer)

    def damping(self, c: NDArray, vehicle_speed: NDArray | float = 0.0) -> NDArray:
        """C for element dampings ``c`` (..., elements) and vehicle speed [m/s]. [N·m·s/rad]"""
        out = np.einsum("...e,eij->...ij", c, self.outer) + self.ground_damping
        if self.vehicle is not None:
            v = self.vehicle
            aero = v.air_density * v.drag_area * np.abs(vehicle_speed) * v.rolling_radius**2
            out = out + np.asarray(aero)[..., None, None] * self.vehicle_outer
        return out

    def build(
        self, state: OperatingState | None, modal_damping: float | None = None
    ) -> LinearModel:
        """Return the linear model at ``state`` (None: no operating point, linear elements only)."""
        dt = self.drivetrain
        table = _tangents(dt, state)
        k_e = np.array([table[n][0] for n in self.names])
        c_e = np.array([table[n][1] for n in self.names])
        speed = 0.0
        if state is not None and dt.vehicle is not None:
            speed = state.speed(dt.vehicle) * self.vehicle.rolling_radius
        k = self.stiffness(k_e)
        c = self.damping(c_e, speed)
        h = self.stiffness(k_e * self.loss)
        m, c, k, h, kept, cond = _condense(dt, self.mass, c, k, h)
        c = c + added_damping(m, k, dt.model.damping)
        if modal_damping is not None:
            c = c + _modal_damping(m, k, lambda count: (modal_damping,) * count)
        return LinearModel(dt, state, m, c, k, h, kept, cond, table)


def _tangents(
    dt: Drivetrain, state: OperatingState | None
) -> dict[str, tuple[float, float, float]]:
    out = {}
    for e in dt.elements:
        law = e.law
        eta = getattr(law, "loss_factor", 0.0)
        if state is not None:
            s = state.element(e.name)
            out[e.name] = (s.stiffness, s.damping, eta)
        elif e.kind in ("spring", "mount", "tyre"):
            out[e.name] = (law.stiffness, law.damping, eta)
        elif e.kind == "drag":
            out[e.name] = (0.0, law.viscous, 0.0)
        else:
            raise ConfigurationError(
                f"element {e.name!r} ({e.kind}) needs an operating point to be linearized"
            )
    return out


def _condense(dt, m, c, k, h):
    n = m.shape[0]
    diag = np.diag(m)
    scale = max(float(diag.max(initial=0.0)), 1.0)
    zero = [i for i in range(n) if diag[i] <= 1e-12 * scale]
    keep = [i for i in range(n) if i not in zero]
    cond = np.eye(n)[:, keep]
    if zero:
        if np.abs(c[np.ix_(zero, zero)]).max() > 0 or np.abs(c[np.ix_(zero, keep)]).max() > 0:
            names = ", ".join(dt.coordinates[i] for i in zero)
            raise NumericalError(
                f"massless coordinates {names} carry damping: static condensation would not be "
                "exact; give them a small inertia"
            )
        k00 = k[np.ix_(zero, zero)]
        if np.linalg.matrix_rank(k00) < len(zero):
            names = ", ".join(dt.coordinates[i] for i in zero)
            raise NumericalError(f"massless coordinates {names} have no stiffness to condense on")
        cond[zero] = -np.linalg.solve(k00, k[np.ix_(zero, keep)])
    kept = tuple(dt.coordinates[i] for i in keep)
    return (cond.T @ m @ cond, cond.T @ c @ cond, cond.T @ k @ cond, cond.T @ h @ cond, kept, cond)


def added_damping(m: NDArray, k: NDArray, damping: ModelDamping | None) -> NDArray:
    """Modal plus Rayleigh damping of a model's ``[damping]`` on (M, K). [N·m·s/rad]

    Added to the explicit dampers' C: M·Φ·diag(2ζ_r·ω_r)·Φᵀ·M over the flexible undamped modes
    (mass-normalized Φ, rigid-body modes undamped) plus α·M + β·K.
    """
    if damping is None:
        return np.zeros_like(m)
    out = damping.rayleigh_mass * m + damping.rayleigh_stiffness * k
    if damping.modal_ratio:
        out = out + _modal_damping(m, k, damping.ratios)
    return out


def flexible_mode_ratios(damping: ModelDamping | None, omega: NDArray) -> NDArray:
    """Damping ratio that a model's ``[damping]`` adds to each mode of frequency ``omega``. [-]

    ``omega`` [rad/s] (..., modes); ζ_r + α/(2ω_r) + β·ω_r/2 for a flexible mode, the r-th by
    increasing frequency along the last axis, and 0 for a rigid-body mode (ω = 0).
    """
    omega = np.asarray(omega, float)
    if damping is None:
        return np.zeros_like(omega)
    flexible = omega > 0.0
    rank = np.argsort(np.argsort(np.where(flexible, omega, -1.0), axis=-1), axis=-1)
    rank = rank - (~flexible).sum(axis=-1, keepdims=True)
    ratios = np.array(damping.ratios(max(omega.shape[-1], 1)))
    modal = np.where(flexible, ratios[np.clip(rank, 0, None)], 0.0) if damping.modal_ratio else 0.0
    safe = np.where(flexible, omega, 1.0)
    rayleigh = damping.rayleigh_mass / (2.0 * safe) + damping.rayleigh_stiffness * safe / 2.0
    return np.where(flexible, modal + rayleigh, 0.0)


def _modal_damping(m, k, ratios):
    """M·Φ·diag(2ζ_r·ω_r)·Φᵀ·M with ``ratios(count)`` the ζ of the flexible modes by frequency."""
    w2, phi = eigh(k, m)
    w = np.sqrt(np.clip(w2, 0.0, None))
    rigid = w < 1e-6 * max(w.max(), 1.0)
    zeta = np.zeros(w.size)
    zeta[~rigid] = ratios(int((~rigid).sum()))
    gains = np.where(rigid, 0.0, 2.0 * zeta * w)
    return m @ phi @ np.diag(gains) @ phi.T @ m
