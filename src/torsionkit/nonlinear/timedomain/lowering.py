"""Lower an assembled drivetrain into the flat arrays of the compiled simulator.

Linear elements (shafts, half shafts, mounts, compliant tyres) and DOF damping to ground are
folded into constant K and C matrices; contacts (backlash, gear meshes), isolators and drags form
the nonlinear element table. Dry friction is exact stick-slip by default: an isolator becomes two
rows on its coupling, its elastic-viscous law and its stages' friction
(:class:`~torsionkit.toolkit.laws.IsolatorHysteresis`); a drag becomes a friction element of its
Coulomb torque, its viscous part folded into C. With a regularization speed ε each dry friction
is F·tanh(δ̇/ε) in its law's one row instead. The mass matrix holds the rigid inertias only; the
engine's oscillating inertia J_osc(θ) = Σ m·x′² is added exactly at every evaluation (rank one on
a rigid crankshaft; on a flexible one, each cylinder's m·x′² on its own throw: rank one per
throw, and inertias said to include the cycle-mean oscillating inertia have it taken out first).
The initial state is the quasi-static state of the first instant: element deflections and mean
speeds. A law that depends on its carrier's speed (a dual-mass flywheel's arc-spring friction)
is lowered with the friction slot of its rows rewritten by :func:`set_carrier_speeds` as the
speeds change (the simulator does it once per firing interval); a slip tyre's rows likewise
take the vehicle's current rolling speed, the speed its slip is referred to. A shaft with
Cardan joints keeps its spring-damper in K and C; the joints' kinematic lead and its torques are
added exactly from the joint tables
(:func:`~torsionkit.nonlinear.timedomain._kernels._joint_forces`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from torsionkit.errors import ConfigurationError
from torsionkit.nonlinear.engine.crank import mean_oscillating_inertia
from torsionkit.toolkit.assembly import Drivetrain
from torsionkit.toolkit.components import GRAVITY, Vehicle
from torsionkit.toolkit.engine_spec import Engine
from torsionkit.toolkit.joints import cardan_shafts
from torsionkit.toolkit.laws import (
    N_PARAMS,
    DualMassTable,
    FrictionLaw,
    IsolatorHysteresis,
    LawKind,
    LinearLaw,
    PendulumLaw,
    TyreSlipLaw,
)
from torsionkit.toolkit.laws.dual_mass import LOOP_WIDTH
from torsionkit.toolkit.laws.slip import ROLLING, rolling_speed


@dataclass(frozen=True, eq=False)
class LoweredDrivetrain:
    """A drivetrain as the compiled simulator's arrays.

    Parameters
    ----------
    drivetrain : Drivetrain
        The source.
    minv : ndarray
        Inverse of the rigid mass matrix (reduced). [1/(kg·m²)]
    stiffness, damping : ndarray
        Constant linear stiffness and damping (reduced). [N·m/rad], [N·m·s/rad]
    kinds : ndarray
        Kind of each nonlinear element (CONTACT, ISOLATOR, DRAG, FRICTION).
    coupling : ndarray
        Reduced coupling row of each nonlinear element.
    params : ndarray
        Parameter row of each nonlinear element.
    names : tuple of str
        Names of the nonlinear elements (an element lowered to two rows appears twice).
    origins : tuple of LawKind
        The kind of each row's source element law (an isolator's friction row: ISOLATOR).
    road, road_row : ndarray
        Road-load parameters [mass, rolling radius, rolling resistance, ½ρ·CdA, grade, g] and the
        vehicle coordinate's row (zeros without a vehicle).
    engine_row : ndarray
        Reduced row of the crank angle relative to the block (zeros without an engine); on a
        flexible crankshaft the mean of the throws' angles.
    throw_rows : ndarray or None
        Flexible crankshaft: the reduced row of each cylinder's throw angle relative to the
        block (cylinders × n); None for a rigid crankshaft.
    friction_regularization : float, optional
        None: exact stick-slip dry friction; else its regularization speed ε. [rad/s]
    joint_rows : ndarray or None
        Shafts with Cardan joints: the reduced rows of the absolute angles of the two inertias
        each joins (shafts × 2 × n); None without joints.
    joint_params : ndarray or None
        Per such shaft [k [N·m/rad], c [N·m·s/rad], tan²(β_up/2), ψ_up [rad], tan²(β_down/2),
        ψ_down [rad]].
    """

    drivetrain: Drivetrain
    minv: NDArray
    stiffness: NDArray
    damping: NDArray
    kinds: NDArray
    coupling: NDArray
    params: NDArray
    names: tuple[str, ...]
    origins: tuple[LawKind, ...]
    road: NDArray
    road_row: NDArray
    engine_row: NDArray
    friction_regularization: float | None = None
    throw_rows: NDArray | None = None
    joint_rows: NDArray | None = None
    joint_params: NDArray | None = None

    @property
    def n(self) -> int:
        """Number of reduced coordinates."""
        return self.minv.shape[0]

    def names_of(self, kind: LawKind) -> tuple[str, ...]:
        """Names of the nonlinear elements whose law is of ``kind``, in element order."""
        return tuple(n for n, k in zip(self.names, self.kinds, strict=True) if k == kind)

    @property
    def friction_rows(self) -> tuple[int, ...]:
        """Rows of the friction elements (clutches, synchronizers), in element order."""
        return tuple(
            k
            for k, (kind, origin) in enumerate(zip(self.kinds, self.origins, strict=True))
            if kind == LawKind.FRICTION and origin == LawKind.FRICTION
        )

    @property
    def friction_names(self) -> tuple[str, ...]:
        """Names of the friction elements (clutches, synchronizers), in element order."""
        return tuple(self.names[k] for k in self.friction_rows)

    @property
    def stick_slip_rows(self) -> tuple[int, ...]:
        """Rows the simulator switches between stuck and slipping (every exact dry friction)."""
        slip = (LawKind.FRICTION, LawKind.HYSTERESIS)
        return tuple(k for k, kind in enumerate(self.kinds) if kind in slip)

    def element_row(self, name: str) -> int:
        """Row of element ``name``: its elastic (first) row when it has two."""
        return self.names.index(name)


def lower(
    dt: Drivetrain,
    structural_frequency: float = 2 * math.pi * 100.0,
    friction_regularization: float | None = None,
) -> LoweredDrivetrain:
    """Lower ``dt`` into the simulator's arrays.

    Parameters
    ----------
    dt : Drivetrain
        The assembled drivetrain.
    structural_frequency : float
        Structural damping becomes viscous η·k/ω at this frequency. [rad/s]
    friction_regularization : float, optional
        None (default): exact stick-slip of every dry friction (drags, isolator hysteresis);
        else ε of the regularized friction F·tanh(δ̇/ε) instead. [rad/s]
    """
    exact = friction_regularization is None
    if not exact and not friction_regularization > 0:
        raise ConfigurationError("friction_regularization must be > 0 rad/s")
    if dt.massless:
        raise ConfigurationError(
            f"the simulator needs inertia on every coordinate; massless: {', '.join(dt.massless)}"
        )
    n = len(dt.coordinates)
    t = dt.transform
    mass = dt.mass_matrix
    minv = np.linalg.inv(mass)
    stiffness = np.zeros((n, n))
    damping = t.T @ (np.array([d.damping_to_ground for d in dt.dofs])[:, None] * t)
    kinds, rows, params, names, origins = [], [], [], [], []
    for e in dt.elements:
        g = dt.reduced_coupling(e)
        law = e.law
        if isinstance(law, PendulumLaw):
            raise ConfigurationError(
                f"pendulum absorber {e.component!r}: the simulator does not model pendulum "
                "absorbers (their law is linearized about the carrier's speed); analyse the "
                "model with modes, campbell, orders --linear or hb"
            )
        if isinstance(law, LinearLaw):
            stiffness += law.stiffness * np.outer(g, g)
            c = law.damping + law.loss_factor * law.stiffness / structural_frequency
            damping += c * np.outer(g, g)
            continue
        parts = [law]
        rubs = isinstance(law, DualMassTable) and (
            law.base_friction > 0 or law.centrifugal_friction > 0
        )
        if exact and law.kind == LawKind.ISOLATOR and (np.any(law.hysteresis > 0) or rubs):
            parts.append(IsolatorHysteresis(law))
        elif exact and law.kind == LawKind.DRAG:
            damping += law.viscous * np.outer(g, g)  # the viscous part is linear
            parts = [FrictionLaw(law.coulomb)] if law.coulomb > 0 else []
        for part in parts:
            try:
                row = part.pack(math.inf if exact else friction_regularization)
            except ConfigurationError as err:
                what = "isolator" if law.kind == LawKind.ISOLATOR else "friction element"
                raise ConfigurationError(f"{what} {e.name!r}: {err} in the simulator") from None
            kinds.append(int(part.kind))
            rows.append(g)
            params.append(row)
            names.append(e.name)
            origins.append(law.kind)
    road = np.zeros(6)
    road_row = np.zeros(n)
    if dt.vehicle is not None:
        v = next(c for c in dt.model.components if isinstance(c, Vehicle))
        road[:] = (
            v.mass,
            v.rolling_radius,
            v.rolling_resistance,
            0.5 * v.air_density * v.drag_area,
            v.grade,
            GRAVITY,
        )
        road_row = t[dt.dof_index(dt.vehicle)].copy()
    engine_row = t.T @ dt.engine_input() if dt.engine_dofs else np.zeros(n)
    throw_rows = None
    if dt.engine_dofs and len(set(dt.engine_dofs)) > 1:
        throw_rows = np.array([t.T @ dt.engine_input(c) for c in range(1, len(dt.engine_dofs) + 1)])
        included = _included_oscillating_inertia(dt)
        if included > 0.0:
            mass = mass - included * (throw_rows.T @ throw_rows)
            light = [
                node
                for node in dict.fromkeys(dt.engine_dofs)
                if dt.inertias[dt.dof_index(node)] <= included * dt.engine_dofs.count(node)
            ]
            if light:
                raise ConfigurationError(
                    f"engine: oscillating_inertia_included = true, but the inertia of "
                    f"{', '.join(repr(x) for x in light)} is not above the cycle-mean oscillating "
                    f"inertia it would include ({included:.4g} kg·m² per cylinder)"
                )
            minv = np.linalg.inv(mass)
    return LoweredDrivetrain(
        drivetrain=dt,
        minv=minv,
        stiffness=stiffness,
        damping=damping,
        kinds=np.array(kinds, dtype=np.int64),
        coupling=np.array(rows).reshape(len(rows), n),
        params=np.array(params).reshape(len(params), N_PARAMS),
        names=tuple(names),
        origins=tuple(origins),
        road=road,
        road_row=road_row,
        engine_row=engine_row,
        friction_regularization=None if exact else float(friction_regularization),
        throw_rows=throw_rows,
        **_joint_tables(dt),
    )


def _joint_tables(dt: Drivetrain) -> dict:
    """Return the rows and parameters of the shafts with Cardan joints (none: no tables)."""
    shafts = cardan_shafts(dt)
    if not shafts:
        return {}
    t = dt.transform
    rows = np.array(
        [[t[dt.dof_index(s.upstream)], t[dt.dof_index(s.downstream)]] for s in shafts], float
    )
    params = np.array(
        [
            [s.stiffness, s.damping, s.leads[0], s.phases[0], s.leads[1], s.phases[1]]
            for s in shafts
        ],
        float,
    )
    return {"joint_rows": rows, "joint_params": params}


def _included_oscillating_inertia(dt: Drivetrain) -> float:
    """Cycle-mean oscillating inertia per throw already held in the DOF inertias. [kg·m²]

    Zero unless the engine says ``oscillating_inertia_included``; the simulator adds the exact
    m·x′(θ)² of each throw itself.
    """
    e = next((c for c in dt.model.components if isinstance(c, Engine)), None)
    if e is None or not e.oscillating_inertia_included:
        return 0.0
    return mean_oscillating_inertia(e.oscillating_mass, e.crank_radius, e.rod_ratio)


def set_carrier_speeds(lowered: LoweredDrivetrain, params: NDArray, v: NDArray) -> None:
    """Write into ``params`` the friction of the speed-dependent laws at the speeds ``v``.

    Parameters
    ----------
    lowered : LoweredDrivetrain
        The drivetrain.
    params : ndarray
        Its parameter rows (a run's copy), changed in place.
    v : ndarray
        Reduced speeds. [rad/s]
    """
    dt = lowered.drivetrain
    for k, name in enumerate(lowered.names):
        e = dt.element(name)
        if isinstance(e.law, DualMassTable):
            speed = float(dt.transform[dt.dof_index(e.upstream)] @ v)
            params[k, LOOP_WIDTH] = 2.0 * float(e.law.friction(speed))
        elif isinstance(e.law, TyreSlipLaw):  # the slip s = (ω_w − v/r_w)/(v/r_w)
            speed = float(dt.transform[dt.dof_index(e.downstream)] @ v)
            params[k, ROLLING] = rolling_speed(speed, e.law.rolling_radius)


def static_coordinates(lowered: LoweredDrivetrain, state) -> tuple[NDArray, NDArray]:
    """Return the initial q and v of an operating state: element deflections, mean speeds.

    A stick-slip drivetrain takes the state of the locked configuration it was solved in (every
    physical DOF's angle and speed), which holds its stuck clutches and synchronizers closed.
    """
    dt = lowered.drivetrain
    if dt.slip and not state.drivetrain.slip:
        src = state.drivetrain
        q_src, v_src = static_coordinates(lower(src), state)
        x = src.transform @ q_src
        xd = src.transform @ v_src
        order = [src.dof_index(name) for name in dt.dof_names]
        q = np.linalg.lstsq(dt.transform, x[order], rcond=None)[0]
        v = np.linalg.lstsq(dt.transform, xd[order], rcond=None)[0]
        return q, v
    rows, targets = [], []
    for e in dt.elements:
        if e.kind == "drag":
            continue
        rows.append(dt.reduced_coupling(e))
        targets.append(state.element(e.name).deflection)
    q = np.linalg.lstsq(np.array(rows), np.array(targets), rcond=None)[0] if rows else None
    if q is None:
        q = np.zeros(lowered.n)
    v = np.array([state.speeds[dt.dof_index(c)] for c in dt.coordinates])
    return q, _with_tyre_slip(dt, state, v)


def _with_tyre_slip(dt: Drivetrain, state, v: NDArray) -> NDArray:
    """Return the speeds ``v`` with each slip tyre's steady slip at the operating state.

    The drivetrain keeps its speeds; the vehicle rolls slower by the slip speed of the tyre
    carrying the largest torque (a driven wheel), and every other slip-tyre wheel turns at the
    vehicle's rolling speed plus its own steady slip speed.
    """
    tyres = [e for e in dt.elements if isinstance(e.law, TyreSlipLaw)]
    if not tyres:
        return v
    states = [state.element(e.name) for e in tyres]
    lead = max(range(len(tyres)), key=lambda i: abs(states[i].torque))
    x = dt.transform @ v
    vehicle = dt.dof_index(tyres[lead].downstream)
    rolling = rolling_speed(x[vehicle], tyres[lead].law.rolling_radius)
    x[vehicle] -= states[lead].slip * rolling
    for e, s in zip(tyres, states, strict=True):
        if abs(s.torque) < abs(states[lead].torque) * (1.0 - 1e-9):
            x[dt.dof_index(e.upstream)] = x[vehicle] + s.slip * rolling
    return np.linalg.lstsq(dt.transform, x, rcond=None)[0]
