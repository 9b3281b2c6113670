"""Operating points and the quasi-static state of the drivetrain at each.

An operating point names the gear, the mean engine speed and torque and the mounting. Its state is
found in three steps:

1. **Mean speeds.** Every elastic element is taken as rigid; the remaining kinematic groups turn at
   the engine speed (the group holding the engine) or at the vehicle speed (a separate group, in
   neutral), the housing and ground at rest.
2. **Loads.** Engine torque with its housing reaction, drag at the relative speeds (Coulomb with
   the sign of the slip, plus viscous), road load at the vehicle speed. Each kinematic group takes
   the quasi-static (uniform) acceleration its net load gives; d'Alembert forces balance it.
3. **Element torques and deflections.** The element torques follow from equilibrium (the bundled
   drivetrains are statically determinate); each nonlinear element's deflection comes from
   inverting its law: which isolator stages are engaged, which flank of each contact is closed or
   whether it is in lash (no preload: decoupled, drag-coupled only).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import null_space, qr

from torsionkit.errors import ConfigurationError, NumericalError
from torsionkit.toolkit.assembly import Drivetrain, assemble
from torsionkit.toolkit.components import Vehicle
from torsionkit.toolkit.laws import IsolatorTable, drag_torque
from torsionkit.toolkit.model import VehicleModel
from torsionkit.toolkit.topology import ContactLaw, DragLaw, LinearLaw
from torsionkit.toolkit.units import to_si

GRAVITY = 9.80665
"""Standard gravity. [m/s²]"""

ELASTIC_KINDS = ("spring", "isolator", "contact", "mesh", "mount", "tyre")


@dataclass(frozen=True)
class OperatingPoint:
    """Where a drivetrain is linearized.

    Parameters
    ----------
    name : str
        Name of the operating point.
    gear : int, "neutral" or None
        Selected gear (None: the model's).
    engine_speed : float
        Mean engine speed. [rad/s]
    engine_torque : float or None
        Mean brake torque of the engine; None balances the drag so that nothing accelerates. [N·m]
    vehicle_speed : float
        Vehicle speed when the vehicle is not driven through the gearbox (neutral). [m/s]
    mounts : {"fixed", "flexible"} or None
        Housing mounting (None: the model's).
    notes : str
        What the point represents.
    """

    name: str
    gear: int | str | None
    engine_speed: float
    engine_torque: float | None = None
    vehicle_speed: float = 0.0
    mounts: str | None = None
    notes: str = ""

    def with_mounts(self, mounts: str | None) -> OperatingPoint:
        """Return a copy with ``mounts`` (unchanged if None)."""
        if mounts is None:
            return self
        return OperatingPoint(
            self.name,
            self.gear,
            self.engine_speed,
            self.engine_torque,
            self.vehicle_speed,
            mounts,
            self.notes,
        )


RPM = np.pi / 30.0

#: The operating points of the reference vehicle sheet.
BUNDLED_POINTS: dict[str, OperatingPoint] = {
    p.name: p
    for p in (
        OperatingPoint(
            "idle-neutral",
            "neutral",
            800 * RPM,
            None,
            notes="vehicle at rest, engine torque balances the drag",
        ),
        OperatingPoint("drive-3", 3, 2000 * RPM, 60.0, notes="loaded flanks closed"),
        OperatingPoint("coast-3", 3, 1500 * RPM, -25.0, notes="overrun, coast flanks closed"),
    )
}


def operating_point(spec: str | OperatingPoint) -> OperatingPoint:
    """Return a bundled operating point by name, or parse ``"gear=3,rpm=2000,torque=60"``.

    Keys of the string form: ``gear``, ``rpm`` (or ``speed`` with a unit), ``torque`` [N·m, or with
    a unit; ``balance`` balances the drag], ``vehicle_speed`` [m/s], ``mounts``.
    """
    if isinstance(spec, OperatingPoint):
        return spec
    if spec in BUNDLED_POINTS:
        return BUNDLED_POINTS[spec]
    if "=" not in spec:
        raise ConfigurationError(
            f"unknown operating point {spec!r}; bundled: {', '.join(BUNDLED_POINTS)}, "
            "or give 'gear=3,rpm=2000,torque=60'"
        )
    values: dict[str, str] = {}
    for part in spec.split(","):
        key, _, value = part.partition("=")
        values[key.strip()] = value.strip()
    known = {"gear", "rpm", "speed", "torque", "vehicle_speed", "mounts"}
    unknown = set(values) - known
    if unknown:
        raise ConfigurationError(f"operating point {spec!r}: unknown keys {sorted(unknown)}")
    try:
        speed = (
            float(values["rpm"]) * RPM
            if "rpm" in values
            else to_si(values.get("speed", ""), "angular speed")
        )
        torque_text = values.get("torque", "balance")
        torque = None if torque_text == "balance" else to_si(torque_text, "torque")
        vehicle_speed = to_si(values.get("vehicle_speed", "0"), "velocity")
    except (ValueError, KeyError) as exc:
        raise ConfigurationError(f"operating point {spec!r}: {exc}") from None
    gear = values.get("gear")
    return OperatingPoint(spec, gear, speed, torque, vehicle_speed, values.get("mounts"))


@dataclass(frozen=True)
class ElementState:
    """The quasi-static state of one element at an operating point.

    Parameters
    ----------
    name : str
        Element name.
    kind : str
        Element kind.
    torque : float
        Transmitted torque, positive when it resists a positive relative angle. [N·m]
    deflection : float
        Static relative angle. [rad]
    stiffness : float
        Tangent stiffness. [N·m/rad]
    damping : float
        Tangent viscous damping. [N·m·s/rad]
    state : str
        ``linear``; for contacts ``drive flank``, ``coast flank`` or ``in lash``; for isolators the
        engaged stages, e.g. ``stages 1+2``; for drags ``slipping`` or ``no slip``.
    """

    name: str
    kind: str
    torque: float
    deflection: float
    stiffness: float
    damping: float
    state: str


@dataclass(frozen=True, eq=False)
class OperatingState:
    """A drivetrain at an operating point: mean speeds, loads, element states.

    Parameters
    ----------
    drivetrain : Drivetrain
        The assembled drivetrain.
    point : OperatingPoint
        The operating point.
    speeds : ndarray
        Mean speed of each physical DOF in its drive sense. [rad/s]
    engine_torque : float
        Mean engine brake torque used (computed when the point balances the drag). [N·m]
    acceleration : dict
        Quasi-static acceleration of each kinematic group, by the name of its first DOF. [rad/s²]
    elements : tuple of ElementState
        State of every element.
    """

    drivetrain: Drivetrain
    point: OperatingPoint
    speeds: NDArray
    engine_torque: float
    acceleration: dict
    elements: tuple[ElementState, ...] = field(default_factory=tuple)

    def element(self, name: str) -> ElementState:
        """Return the state of element ``name``."""
        for e in self.elements:
            if e.name == name:
                return e
        raise ConfigurationError(f"no element named {name!r}")

    def speed(self, dof: str) -> float:
        """Mean speed of DOF ``dof``. [rad/s]"""
        return float(self.speeds[self.drivetrain.dof_index(dof)])


def solve_operating_point(
    model: VehicleModel, point: str | OperatingPoint, mounts: str | None = None
) -> OperatingState:
    """Assemble ``model`` at ``point`` and solve its quasi-static state (see the module docs)."""
    point = operating_point(point).with_mounts(mounts)
    if not point.engine_speed > 0.0:
        raise ConfigurationError(f"operating point {point.name!r}: engine speed must be > 0")
    dt = assemble(model, point.gear, point.mounts)
    _check_speed_range(dt, point)
    elastic = [e for e in dt.elements if e.kind in ELASTIC_KINDS]
    g = np.array([dt.reduced_coupling(e) for e in elastic]).reshape(len(elastic), -1)
    modes = _group_modes(g, len(dt.coordinates))
    speeds_q = _mean_speeds(dt, modes, point)
    speeds = dt.transform @ speeds_q
    loads, engine_torque = _loads(dt, speeds, point, modes)
    m = dt.mass_matrix
    accelerations = {}
    effective = loads.copy()
    for psi in modes:
        inertia = psi @ m @ psi
        if inertia <= 0.0:
            continue
        alpha = (psi @ loads) / inertia
        effective -= m @ psi * alpha
        first = dt.coordinates[int(np.flatnonzero(psi)[0])]
        accelerations[first] = float(alpha)
    torques = _element_torques(dt, g, effective, elastic)
    states = [_element_state(dt, e, t) for e, t in zip(elastic, torques, strict=True)]
    states += [_drag_state(dt, e, speeds) for e in dt.elements if e.kind == "drag"]
    return OperatingState(dt, point, speeds, engine_torque, accelerations, tuple(states))


def _check_speed_range(dt: Drivetrain, point: OperatingPoint) -> None:
    engine = dt.model.engine
    if engine is not None and engine.control is not None:
        low = 0.5 * engine.control.idle_speed
        if point.engine_speed < low:
            raise ConfigurationError(
                f"operating point {point.name!r}: engine speed {point.engine_speed / RPM:.0f} rpm "
                f"is below half the idle speed ({low / RPM:.0f} rpm)"
            )
    if engine is not None and engine.friction is not None:
        top = 1.25 * max(engine.friction.speed)
        if point.engine_speed > top:
            raise ConfigurationError(
                f"operating point {point.name!r}: engine speed {point.engine_speed / RPM:.0f} rpm "
                f"exceeds the engine's range ({top / RPM:.0f} rpm)"
            )


def _group_modes(g: NDArray, n: int) -> list[NDArray]:
    """Rigid-body (kinematic group) modes: motions that deform no elastic element."""
    basis = null_space(g) if g.size else np.eye(n)
    if basis.shape[1] == 0:
        return []
    # Rotate the basis so that each vector is one kinematic group (disjoint supports).
    _, _, piv = qr(basis.T, pivoting=True)
    reduced = np.linalg.solve(basis.T[:, piv[: basis.shape[1]]], basis.T)
    reduced[np.abs(reduced) < 1e-12] = 0.0
    return [row / row[np.flatnonzero(row)[0]] for row in reduced]


def _mean_speeds(dt: Drivetrain, modes: list[NDArray], point: OperatingPoint) -> NDArray:
    speeds = np.zeros(len(dt.coordinates))
    engine = dt.engine_dofs[0] if dt.engine_dofs else dt.coordinates[0]
    engine_row = dt.transform[dt.dof_index(engine)]
    vehicle = dt.vehicle
    rolling = None
    if vehicle is not None:
        v_comp = next(c for c in dt.model.components if isinstance(c, Vehicle))
        rolling = point.vehicle_speed / v_comp.rolling_radius
    for psi in modes:
        at_engine = engine_row @ psi
        if abs(at_engine) > 1e-12:
            speeds += psi * (point.engine_speed / at_engine)
        elif vehicle is not None:
            at_vehicle = dt.transform[dt.dof_index(vehicle)] @ psi
            if abs(at_vehicle) > 1e-12:
                speeds += psi * (rolling / at_vehicle)
    return speeds


def _loads(dt: Drivetrain, speeds: NDArray, point: OperatingPoint, modes) -> tuple[NDArray, float]:
    t = dt.transform
    f = np.zeros(len(dt.dofs))
    for e in dt.elements:
        if e.kind == "drag":
            rate = e.coupling @ speeds
            f -= e.coupling * float(drag_torque(rate, e.law.coulomb, e.law.viscous))
    for i, d in enumerate(dt.dofs):
        f[i] -= d.damping_to_ground * speeds[i]
    if dt.vehicle is not None:
        f[dt.dof_index(dt.vehicle)] -= _road_torque(dt, speeds[dt.dof_index(dt.vehicle)])
    q_loads = t.T @ f
    unit = t.T @ dt.engine_input() if dt.engine_dofs else np.zeros(len(dt.coordinates))
    torque = point.engine_torque
    if torque is None:
        engine_modes = [psi for psi in modes if abs(psi @ unit) > 1e-12]
        if len(engine_modes) != 1:
            raise NumericalError(
                "cannot balance the drag: the engine is not in one kinematic group"
            )
        psi = engine_modes[0]
        torque = -float(psi @ q_loads) / float(psi @ unit)
    return q_loads + unit * torque, float(torque)


def _road_torque(dt: Drivetrain, wheel_speed: float) -> float:
    v = next(c for c in dt.model.components if isinstance(c, Vehicle))
    speed = wheel_speed * v.rolling_radius
    rolling = v.mass * GRAVITY * v.rolling_resistance * np.cos(v.grade) * np.sign(speed)
    grade = v.mass * GRAVITY * np.sin(v.grade)
    aero = 0.5 * v.air_density * v.drag_area * speed * abs(speed)
    return float((rolling + grade + aero) * v.rolling_radius)


def _element_torques(dt, g: NDArray, effective: NDArray, elastic) -> NDArray:
    """Solve equilibrium Σ −g_e·τ_e + f = 0 for the element torques."""
    if not elastic:
        return np.zeros(0)
    b = g.T  # generalized force of unit element torques is −g
    torques, *_ = np.linalg.lstsq(b, effective, rcond=None)
    residual = b @ torques - effective
    scale = max(float(np.abs(effective).max()), 1.0)
    if np.abs(residual).max() > 1e-8 * scale:
        raise NumericalError(
            "quasi-static equilibrium has no exact solution: "
            f"residual {np.abs(residual).max():.3g} N·m at the loads given"
        )
    rank = np.linalg.matrix_rank(b)
    if rank < len(elastic):
        raise NumericalError(
            "the elastic network is statically indeterminate (parallel load paths); "
            "its static deflection needs a nonlinear stiffness solve, which is not available yet"
        )
    return torques


def _element_state(dt: Drivetrain, e, torque: float) -> ElementState:
    law = e.law
    tol = 1e-9
    if isinstance(law, LinearLaw):
        deflection = torque / law.stiffness
        return ElementState(
            e.name, e.kind, torque, deflection, law.stiffness, law.damping, "linear"
        )
    if isinstance(law, ContactLaw):
        half = 0.5 * law.lash
        if torque > tol:
            return ElementState(
                e.name,
                e.kind,
                torque,
                half + torque / law.stiffness,
                law.stiffness,
                law.damping,
                "drive flank",
            )
        if torque < -tol:
            return ElementState(
                e.name,
                e.kind,
                torque,
                -half + torque / law.stiffness,
                law.stiffness,
                law.damping,
                "coast flank",
            )
        return ElementState(e.name, e.kind, 0.0, 0.0, 0.0, 0.0, "in lash")
    if isinstance(law, IsolatorTable):
        deflection = _invert_isolator(law, torque, e.name)
        engaged = np.flatnonzero(law.engaged(deflection)) + 1
        beyond = deflection > law.stop_drive or deflection < law.stop_coast
        state = "stages " + "+".join(map(str, engaged)) + (" + stop" if beyond else "")
        return ElementState(
            e.name,
            e.kind,
            torque,
            deflection,
            float(law.tangent_stiffness(deflection)),
            law.damping,
            state,
        )
    raise ConfigurationError(f"element {e.name!r}: no static law for kind {e.kind!r}")


def _invert_isolator(law: IsolatorTable, torque: float, name: str) -> float:
    """Angle at which the elastic torque equals ``torque`` (the law is strictly increasing)."""
    lo, hi = law.stop_coast, law.stop_drive
    if torque > law.elastic_torque(hi) or torque < law.elastic_torque(lo):
        limit = law.elastic_torque(hi if torque > 0 else lo)
        raise ConfigurationError(
            f"element {name!r}: static torque {torque:.4g} N·m is beyond the isolator stop "
            f"(the stop is reached at {float(limit):.4g} N·m)"
        )
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if law.elastic_torque(mid) < torque:
            lo = mid
        else:
            hi = mid
        if hi - lo < 1e-15:
            break
    return 0.5 * (lo + hi)


def _drag_state(dt: Drivetrain, e, speeds: NDArray) -> ElementState:
    law: DragLaw = e.law
    rate = float(e.coupling @ speeds)
    torque = float(drag_torque(rate, law.coulomb, law.viscous))
    state = "slipping" if abs(rate) > 1e-9 else "no slip"
    return ElementState(e.name, e.kind, torque, 0.0, 0.0, law.viscous, state)
