"""Operating points and the quasi-static state of the drivetrain at each.

An operating point names the gear, the mean engine speed and torque and the mounting. Its state is
found in three steps:

1. **Mean speeds.** Every elastic element is taken as rigid; the remaining kinematic groups turn at
   the engine speed (the group holding the engine) or at the vehicle speed (a separate group, in
   neutral), the housing and ground at rest.
2. **Loads.** Engine torque with its housing reaction, drag at the relative speeds (Coulomb with
   the sign of the slip, plus viscous), road load at the vehicle speed. Each kinematic group takes
   the quasi-static (uniform) acceleration its net load gives; d'Alembert forces balance it.
3. **Element torques and deflections.** The element torques follow from equilibrium; each
   nonlinear element's deflection comes from inverting its law: which isolator stages are
   engaged, which flank of each contact is closed or whether it is in lash (no preload:
   decoupled, drag-coupled only). Where elements form parallel load paths (a locked
   differential's two half shafts between the case and the road), equilibrium leaves
   self-equilibrated torque states N·z free (N spans the null space of the equilibrium operator
   gᵀ); compatibility fixes them (the force method): the deflections δ(τ) must be those of a
   motion, Nᵀ·δ(τ_p + N·z) = 0. With linear elements in the loops this is one linear solve,
   z = −(Nᵀ·F·N)⁻¹·Nᵀ·F·τ_p with F the diagonal of the flexibilities 1/k, exact. With nonlinear
   elements in a loop it is solved by Newton's method on z with the tangent flexibilities; a loop
   it does not converge on is refused, naming its elements.
4. **Limited-slip differentials.** Each is first taken as locked (its friction holds the side
   gears together); the torques its locks transmit to the side gears, T_left and T_right, are
   constraint forces, found from the equilibrium of the physical DOFs (R ᵀ·λ balances what the
   elements, loads and d'Alembert forces leave). If |T_left − T_right| stays within the friction
   capacity C = T_preload + (b − 1)/(b + 1)·|T_left + T_right|, the state stands: the
   differential is locked, and so is its linearization. Otherwise the side gears slip: the
   differential is assembled open and the friction torque holds the difference at C (its sign
   the locked state's), a self-equilibrated pair on the side gears; the linearization is the
   open differential's. Sweeps over speed (:meth:`StaticSolver.sweep`) keep the drivetrain they
   were given.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import null_space, qr

from torsionkit.errors import ConfigurationError, NumericalError
from torsionkit.toolkit.assembly import Drivetrain, assemble
from torsionkit.toolkit.components import GRAVITY, Differential, Vehicle
from torsionkit.toolkit.display import Summary, shows_summary
from torsionkit.toolkit.laws import (
    BeyondStopError,
    ContactLaw,
    LinearLaw,
    TyreSlipLaw,
    at_speed,
    evaluate,
    speed_dependent,
    tangent,
)
from torsionkit.toolkit.model import VehicleModel
from torsionkit.toolkit.units import to_si

ELASTIC_KINDS = ("spring", "isolator", "contact", "mesh", "mount", "tyre", "slip", "absorber")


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

#: The operating points of the reference vehicle.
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
        engaged stages, e.g. ``stages 1+2``; for drags ``slipping`` or ``no slip``; for slip
        tyres ``slipping``.
    slip : float
        Steady longitudinal slip s = (ω_w·r_w − v)/v of a slip tyre (0 for other elements). [-]
    """

    name: str
    kind: str
    torque: float
    deflection: float
    stiffness: float
    damping: float
    state: str
    slip: float = 0.0


@shows_summary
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
    constraint_forces : dict
        Generalized force of each eliminated constraint's multiplier λ, by constraint name:
        the torque the constraint puts on DOF i is coefficients_i·λ. [N·m]
    differentials : dict
        State of each limited-slip differential, by name (``locked`` or ``slipping``, with the
        side-torque difference and the capacity).
    """

    drivetrain: Drivetrain
    point: OperatingPoint
    speeds: NDArray
    engine_torque: float
    acceleration: dict
    elements: tuple[ElementState, ...] = field(default_factory=tuple)
    constraint_forces: dict = field(default_factory=dict)
    differentials: dict = field(default_factory=dict)

    def overview(self) -> Summary:
        """Return the point, the engine speed and torque, and the element states."""
        p = self.point
        rows = [
            ("point", f"{p.name}: gear {p.gear}"),
            ("engine speed", f"{p.engine_speed * 30 / math.pi:.0f} rpm"),
            ("engine torque", f"{self.engine_torque:.4g} N·m"),
            ("elements", str(len(self.elements))),
            *((f"differential {name}", text) for name, text in self.differentials.items()),
            *(
                (f"slip of {e.name}", f"{100 * e.slip:.3g} % ({e.torque:.4g} N·m)")
                for e in self.elements
                if e.kind == "slip"
            ),
        ]
        return Summary(f"Operating state of {self.drivetrain.model.name}", rows)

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
    """Assemble ``model`` at ``point`` and solve its quasi-static state (see the module docs).

    Limited-slip differentials are locked or slipping as their friction capacity decides at
    ``point`` (step 4 of the module docs); the state's drivetrain is assembled accordingly.
    """
    point = operating_point(point).with_mounts(mounts)
    state = StaticSolver(assemble(model, point.gear, point.mounts)).solve(point)
    limited = [d for d in model.of_type(Differential) if d.kind == "limited_slip"]
    if not limited:
        return state
    states: dict[str, str] = {}
    slipping: dict[str, float] = {}
    for d in limited:
        t_left, t_right = _side_torques(state, d)
        difference = t_left - t_right
        capacity = d.capacity(t_left + t_right)
        scale = max(abs(t_left) + abs(t_right), 1.0)
        if abs(difference) <= capacity + 1e-12 * scale:
            states[d.name] = (
                f"locked (side torques {t_left:.4g} and {t_right:.4g} N·m, difference "
                f"{abs(difference):.4g} of capacity {capacity:.4g} N·m)"
            )
        else:
            slipping[d.name] = math.copysign(capacity, difference)
            states[d.name] = (
                f"slipping (difference held at the capacity {capacity:.4g} N·m; locked it "
                f"would need {abs(difference):.4g} N·m)"
            )
    if slipping:
        dt = assemble(model, point.gear, point.mounts, slipping=frozenset(slipping))
        extra = np.zeros(len(dt.dofs))
        for d in limited:
            if d.name in slipping:
                # T_left − T_right = s·C: the friction pair s·C/2 on the left side gear, −s·C/2
                # on the right one (both turn in the case's sense).
                extra[dt.dof_index(d.left)] += 0.5 * slipping[d.name]
                extra[dt.dof_index(d.right)] -= 0.5 * slipping[d.name]
        state = StaticSolver(dt).solve(point, extra=extra)
    return dataclasses.replace(state, differentials=states)


def operating_drivetrain(model: VehicleModel, point: str | OperatingPoint) -> Drivetrain:
    """Return ``model`` assembled for ``point``: limited-slip differentials as the point has them.

    Without a limited-slip differential this is ``assemble(model, point.gear, point.mounts)``;
    with one, the drivetrain of :func:`solve_operating_point` (each locked or slipping open).
    """
    point = operating_point(point)
    if not any(d.kind == "limited_slip" for d in model.of_type(Differential)):
        return assemble(model, point.gear, point.mounts)
    return solve_operating_point(model, point).drivetrain


def _side_torques(state: OperatingState, d: Differential) -> tuple[float, float]:
    """Torques a locked differential's locks transmit to its side gears. [N·m]"""
    dt = state.drivetrain
    out = []
    for side in (d.left, d.right):
        c = next(c for c in dt.constraints if c.name == f"{d.name}.{side}")
        out.append(float(c.coefficients[dt.dof_index(side)] * state.constraint_forces[c.name]))
    return out[0], out[1]


class StaticSolver:
    """Quasi-static solver of one assembled drivetrain, reusable across operating points.

    What depends only on the topology (kinematic groups, the equilibrium operator and its
    pseudo-inverse, the unit engine input) is computed once; :meth:`solve` then costs a few small
    matrix products per operating point.

    Parameters
    ----------
    drivetrain : Drivetrain
        The assembled drivetrain (one gear and mounting).
    source_mean : bool
        Without an engine, take the torque source's ``mean_torque`` where a point gives no
        torque (False: balance the loads, as a speed controller's feed-forward does).
    """

    def __init__(self, drivetrain: Drivetrain, source_mean: bool = True):
        dt = drivetrain
        n = len(dt.coordinates)
        self.drivetrain = dt
        self.elastic = [e for e in dt.elements if e.kind in ELASTIC_KINDS]
        self.drags = [e for e in dt.elements if e.kind == "drag"]
        self.g = np.array([dt.reduced_coupling(e) for e in self.elastic]).reshape(-1, n)
        self.modes = _group_modes(self.g, n)
        self.unit_speeds = _unit_speeds(dt, self.modes)
        self.drag_coupling = np.array([e.coupling for e in self.drags]).reshape(-1, len(dt.dofs))
        self.elastic_coupling = np.array([e.coupling for e in self.elastic]).reshape(
            -1, len(dt.dofs)
        )
        self._constraint_rows = np.array([c.coefficients for c in dt.constraints]).reshape(
            -1, len(dt.dofs)
        )
        self.ground_damping = np.array([d.damping_to_ground for d in dt.dofs])
        self.unit_engine = dt.transform.T @ dt.engine_input() if dt.engine_dofs else np.zeros(n)
        source = dt.model.torque_source if dt.model.engine is None and source_mean else None
        self.source_torque = source.mean_torque if source is not None else None
        self.vehicle = next((c for c in dt.model.components if isinstance(c, Vehicle)), None)
        self._operator = self.g.T  # generalized force of unit element torques is −g
        self._rank = np.linalg.matrix_rank(self._operator) if self.elastic else 0
        self._pinv = np.linalg.pinv(self._operator) if self.elastic else np.zeros((0, n))
        self._self_stress = _self_stress(self._operator)
        self._loop = [
            e
            for e, row in zip(self.elastic, self._self_stress, strict=True)
            if np.abs(row).max(initial=0.0) > 0.0
        ]
        self._compatibility = _linear_compatibility(self.elastic, self._self_stress)

    def solve(self, point: OperatingPoint, extra: NDArray | None = None) -> OperatingState:
        """Quasi-static state at ``point`` (its gear and mounts must be this drivetrain's).

        ``extra`` is a further load on the physical DOFs (a slipping differential's friction
        pair). [N·m]
        """
        sweep = self.sweep(
            np.array([point.engine_speed]),
            point.engine_torque,
            point.vehicle_speed,
            name=point.name,
            extra=extra,
        )
        dt = self.drivetrain
        states = []
        for k, e in enumerate(dt.elements):
            states.append(
                ElementState(
                    e.name,
                    e.kind,
                    float(sweep.torque[0, k]),
                    float(sweep.deflection[0, k]),
                    float(sweep.stiffness[0, k]),
                    float(sweep.damping[0, k]),
                    _state_label(e, sweep, k),
                    _tyre_slip(e, sweep, k),
                )
            )
        accelerations = {name: float(a[0]) for name, a in sweep.acceleration.items()}
        forces = {c.name: float(sweep.constraint_force[0, k]) for k, c in enumerate(dt.constraints)}
        return OperatingState(
            dt,
            point,
            sweep.speeds[0],
            float(sweep.engine_torque[0]),
            accelerations,
            tuple(states),
            forces,
        )

    def sweep(
        self,
        engine_speed: NDArray,
        engine_torque: float | None,
        vehicle_speed: float = 0.0,
        name: str = "sweep",
        extra: NDArray | None = None,
    ) -> StaticSweep:
        """Quasi-static states at many engine speeds [rad/s] with one torque [N·m] (None: balance).

        Without an engine the speeds and the torque are the torque source's (None: its
        ``mean_torque``, or the balance when it states none).

        All speeds are solved together; the result holds, per speed and element (in the
        drivetrain's element order), the torque, deflection and tangent stiffness and damping.
        ``extra`` is a further load on the physical DOFs, the same at every speed. [N·m]
        """
        dt = self.drivetrain
        if engine_torque is None:  # a torque source's own mean torque, if it states one
            engine_torque = self.source_torque
        w = np.atleast_1d(np.asarray(engine_speed, float))
        for speed in w:
            if not speed > 0.0:
                raise ConfigurationError(f"operating point {name!r}: engine speed must be > 0")
            _check_speed_range(dt, OperatingPoint(name, dt.gear, float(speed), engine_torque))
        rolling = 0.0
        if self.vehicle is not None:
            rolling = vehicle_speed / self.vehicle.rolling_radius
        speeds_q = np.zeros((w.size, len(dt.coordinates)))
        for psi, (per_engine, per_vehicle) in zip(self.modes, self.unit_speeds, strict=True):
            speeds_q += np.outer(w * per_engine + rolling * per_vehicle, psi)
        speeds = speeds_q @ dt.transform.T
        rates = speeds @ self.drag_coupling.T
        drags = np.zeros((w.size, len(self.drags)))
        for j, e in enumerate(self.drags):
            drags[:, j] = evaluate(e.law, 0.0, rates[:, j])[0]  # the exact sign: ε = 0
        f = -self.ground_damping * speeds - drags @ self.drag_coupling
        if extra is not None:
            f = f + np.asarray(extra, float)
        if self.vehicle is not None:
            i = dt.dof_index(dt.vehicle)
            f[:, i] -= _road_torque(self.vehicle, speeds[:, i])
        q_loads = f @ dt.transform
        if engine_torque is None:
            engine_modes = [psi for psi in self.modes if abs(psi @ self.unit_engine) > 1e-12]
            if len(engine_modes) != 1:
                raise NumericalError(
                    "cannot balance the drag: the engine is not in exactly one kinematic group"
                )
            psi = engine_modes[0]
            torque = -(q_loads @ psi) / float(psi @ self.unit_engine)
        else:
            torque = np.full(w.size, float(engine_torque))
        loads = q_loads + np.outer(torque, self.unit_engine)
        m = dt.mass_matrix
        effective = loads.copy()
        accelerations = {}
        motion = np.zeros_like(loads)  # accelerations of the coordinates [rad/s²]
        for psi in self.modes:
            inertia = psi @ m @ psi
            if inertia <= 0.0:
                continue
            alpha = (loads @ psi) / inertia
            effective -= np.outer(alpha, m @ psi)
            motion += np.outer(alpha, psi)
            accelerations[dt.coordinates[int(np.flatnonzero(psi)[0])]] = alpha
        elastic_torque = self._element_torques(effective)
        physical = f + np.outer(torque, dt.engine_input() if dt.engine_dofs else 0.0)
        physical -= dt.inertias * (motion @ dt.transform.T)
        physical -= elastic_torque @ self.elastic_coupling
        constraint_force = self._constraint_forces(physical)
        n_el = len(dt.elements)
        torque_all = np.zeros((w.size, n_el))
        deflection = np.zeros((w.size, n_el))
        stiffness = np.zeros((w.size, n_el))
        damping = np.zeros((w.size, n_el))
        index = {e.name: k for k, e in enumerate(dt.elements)}
        for j, e in enumerate(self.elastic):
            k = index[e.name]
            tau = elastic_torque[:, j]
            torque_all[:, k] = tau
            if speed_dependent(e.law):  # its law at the mean speed of its upstream DOF
                carrier = speeds[:, dt.dof_index(e.upstream)]
                for s in range(w.size):
                    at = dataclasses.replace(e, law=at_speed(e.law, float(carrier[s])))
                    state = _tangent(at, tau[s : s + 1], w[s : s + 1])
                    deflection[s, k], stiffness[s, k], damping[s, k] = (x[0] for x in state)
            else:
                deflection[:, k], stiffness[:, k], damping[:, k] = _tangent(e, tau, w)
        for j, e in enumerate(self.drags):
            k = index[e.name]
            torque_all[:, k] = drags[:, j]
            damping[:, k] = tangent(e.law, 0.0)[1]
        return StaticSweep(
            dt,
            w,
            speeds,
            torque,
            accelerations,
            torque_all,
            deflection,
            stiffness,
            damping,
            rates,
            constraint_force,
        )

    def _constraint_forces(self, residual: NDArray) -> NDArray:
        """Multipliers λ with Rᵀ·λ + residual = 0 on the physical DOFs (rows: speeds).

        The residual is what the loads, the d'Alembert forces and the elements leave on each
        physical DOF; the constraints carry it. Redundant constraints share by least squares.
        """
        rows = self._constraint_rows
        if rows.shape[0] == 0:
            return np.zeros((residual.shape[0], 0))
        return np.linalg.lstsq(rows.T, -residual.T, rcond=None)[0].T

    def _element_torques(self, effective: NDArray) -> NDArray:
        """Solve equilibrium Σ −g_e·τ_e + f = 0 for the element torques (rows: speeds).

        A particular solution from the pseudo-inverse, plus the self-equilibrated states that make
        the deflections compatible where the network has parallel load paths.
        """
        if not self.elastic:
            return np.zeros((effective.shape[0], 0))
        torques = effective @ self._pinv.T
        residual = torques @ self._operator.T - effective
        scale = max(float(np.abs(effective).max()), 1.0)
        if np.abs(residual).max() > 1e-8 * scale:
            raise NumericalError(
                "quasi-static equilibrium has no exact solution: "
                f"residual {np.abs(residual).max():.3g} N·m at the loads given"
            )
        if self._self_stress.shape[1] == 0:
            return torques
        if self._compatibility is not None:
            return torques @ self._compatibility
        return np.array([self._compatible(row) for row in torques]).reshape(torques.shape)

    def _compatible(self, torques: NDArray) -> NDArray:
        """Self-stress amplitudes z making nonlinear loops compatible: Nᵀ·δ(τ_p + N·z) = 0.

        One loop: the mismatch is monotone in z (every law's deflection rises with its torque),
        so its root is bracketed and found by Brent's method, also where it is a jump (a contact
        that rests in its lash: no torque, any angle within the lash). Several loops: Newton's
        method with the tangent flexibilities.
        """
        nullspace = self._self_stress
        scale = max(float(np.abs(torques).max()), 1.0)
        if nullspace.shape[1] == 1:
            z = self._bracketed_root(torques, nullspace[:, 0], scale)
            if z is not None:
                return torques + nullspace[:, 0] * z
        else:
            z = np.zeros(nullspace.shape[1])
            for _ in range(_NEWTON_ITERATIONS):
                tau = torques + nullspace @ z
                delta, flexibility = _deflections(self.elastic, tau)
                jacobian = nullspace.T @ (flexibility[:, None] * nullspace)
                try:
                    step = np.linalg.solve(jacobian, -(nullspace.T @ delta))
                except np.linalg.LinAlgError:
                    break
                if not np.all(np.isfinite(step)):
                    break
                z = z + step
                if np.abs(nullspace @ step).max() <= 1e-12 * scale:
                    return torques + nullspace @ z
        names = ", ".join(repr(e.name) for e in self._loop)
        raise NumericalError(
            "the elastic network is statically indeterminate (parallel load paths through "
            f"{names}) and its nonlinear compatibility does not converge: the deflections of "
            "these elements cannot be made those of one motion at the loads given"
        )

    def _bracketed_root(self, torques: NDArray, mode: NDArray, scale: float) -> float | None:
        """Root z of the one loop's monotone mismatch mode · δ(τ_p + mode·z), or None."""

        def mismatch(z: float) -> float:
            return float(mode @ _deflections(self.elastic, torques + mode * z)[0])

        low, high = -scale, scale
        for _ in range(80):
            if mismatch(low) <= 0.0 <= mismatch(high):
                break
            low, high = 2.0 * low, 2.0 * high
        else:
            return None
        # deferred: scipy.optimize (a few tenths of a second) loads only where a loop is closed
        from scipy.optimize import brentq

        z = brentq(mismatch, low, high, xtol=1e-13 * scale, rtol=4.0 * np.finfo(float).eps)
        # A contact resting in its lash carries no torque: where the root is its jump, put it
        # exactly there (the bracket resolves it only to within the tolerance).
        for j, e in enumerate(self.elastic):
            if isinstance(e.law, ContactLaw) and mode[j] != 0.0:
                at_jump = -torques[j] / mode[j]
                if abs(at_jump - z) <= 1e-9 * scale:
                    z = at_jump
        return z


_NEWTON_ITERATIONS = 60


def _self_stress(operator: NDArray) -> NDArray:
    """Self-equilibrated element torque states: an orthonormal basis of the null space of gᵀ."""
    m = operator.shape[1]
    if m == 0:
        return np.zeros((0, 0))
    basis = null_space(operator)
    basis[np.abs(basis) < 1e-12] = 0.0
    return basis


def _linear_compatibility(elastic, nullspace: NDArray) -> NDArray | None:
    """Return the map τ_p ↦ τ (rows) making linear loops compatible, I − F·N·(Nᵀ·F·N)⁻¹·Nᵀ.

    None when a nonlinear element takes part in a loop (its compatibility needs iteration).
    """
    if nullspace.shape[1] == 0:
        return np.eye(len(elastic))
    flexibility = np.zeros(len(elastic))
    for j, (e, row) in enumerate(zip(elastic, nullspace, strict=True)):
        if np.abs(row).max(initial=0.0) == 0.0:
            continue
        if not isinstance(e.law, LinearLaw):
            return None
        flexibility[j] = 1.0 / e.law.stiffness
    fn = flexibility[:, None] * nullspace
    return np.eye(len(elastic)) - fn @ np.linalg.solve(nullspace.T @ fn, nullspace.T)


def _deflections(elastic, tau: NDArray) -> tuple[NDArray, NDArray]:
    """Return static deflections [rad] and tangent flexibilities [rad/(N·m)] at torques."""
    delta = np.zeros(len(elastic))
    flexibility = np.zeros(len(elastic))
    for j, e in enumerate(elastic):
        try:
            delta[j] = float(e.law.deflection(tau[j]))
        except BeyondStopError:
            delta[j] = math.copysign(math.inf, tau[j])
            continue
        stiffness = float(tangent(e.law, delta[j])[0])
        flexibility[j] = 1.0 / stiffness if stiffness > 0.0 else 1.0 / _SOFTEST
    return delta, flexibility


_SOFTEST = 1e-6
"""Tangent stiffness taken for an element with none (a contact in lash) in Newton. [N·m/rad]"""


@dataclass(frozen=True, eq=False)
class StaticSweep:
    """Quasi-static states of one drivetrain at many engine speeds.

    Parameters
    ----------
    drivetrain : Drivetrain
        The drivetrain.
    engine_speed : ndarray
        Engine speeds, shape (S,). [rad/s]
    speeds : ndarray
        Mean speed of every physical DOF, shape (S, dofs). [rad/s]
    engine_torque : ndarray
        Engine brake torque per speed. [N·m]
    acceleration : dict
        Quasi-static acceleration per kinematic group, arrays over speed. [rad/s²]
    torque, deflection, stiffness, damping : ndarray
        Per speed and element (drivetrain element order): transmitted torque [N·m], static
        relative angle [rad], tangent stiffness [N·m/rad], tangent damping [N·m·s/rad].
    slip : ndarray
        Relative speed of each drag element, shape (S, drags). [rad/s]
    constraint_force : ndarray
        Multiplier λ of each eliminated constraint, shape (S, constraints): the constraint puts
        coefficients_i·λ on physical DOF i. [N·m]
    """

    drivetrain: Drivetrain
    engine_speed: NDArray
    speeds: NDArray
    engine_torque: NDArray
    acceleration: dict
    torque: NDArray
    deflection: NDArray
    stiffness: NDArray
    damping: NDArray
    slip: NDArray
    constraint_force: NDArray | None = None

    def vehicle_speed(self) -> NDArray:
        """Vehicle speed per engine speed (0 without a vehicle). [m/s]"""
        dt = self.drivetrain
        if dt.vehicle is None:
            return np.zeros(self.engine_speed.size)
        v = next(c for c in dt.model.components if isinstance(c, Vehicle))
        return self.speeds[:, dt.dof_index(dt.vehicle)] * v.rolling_radius


def _tangent(e, tau: NDArray, speeds: NDArray):
    """Deflection, tangent stiffness and damping of an elastic element for torques ``tau``.

    A slip tyre has no deflection: it carries its torque by its steady slip speed, and its
    tangent is the slope of its curve there (a damper, C_x·r_w²/v at small slip).
    """
    if isinstance(e.law, TyreSlipLaw):
        rates = np.array([_slip_speed(e, t, w) for t, w in zip(tau, speeds, strict=True)])
        _, stiffness, damping = evaluate(e.law, np.zeros_like(rates), rates)
        return np.zeros_like(rates), stiffness, damping
    try:
        deflection = e.law.deflection(tau)
    except BeyondStopError as err:
        raise ConfigurationError(
            f"element {e.name!r}: static torque {err.torque:.4g} N·m at "
            f"{speeds[err.index] / RPM:.0f} rpm is beyond the isolator stop (the stop is reached "
            f"at {err.limit:.4g} N·m)"
        ) from None
    stiffness, damping = tangent(e.law, deflection)
    return deflection, stiffness, damping


def _slip_speed(e, torque: float, speed: float) -> float:
    """Steady slip speed of slip tyre ``e`` carrying ``torque`` [N·m] at engine ``speed``."""
    try:
        return e.law.slip_speed(float(torque))
    except ConfigurationError as err:
        raise ConfigurationError(f"element {e.name!r} at {speed / RPM:.0f} rpm: {err}") from None


def _slipping_law(e, sweep: StaticSweep):
    """Return slip tyre ``e``'s law referred to its wheel's speed at the sweep's first speed."""
    return at_speed(e.law, float(sweep.speeds[0, sweep.drivetrain.dof_index(e.upstream)]))


def _tyre_slip(e, sweep: StaticSweep, k: int) -> float:
    """Steady longitudinal slip of slip tyre ``e`` (0 for another element). [-]"""
    if not isinstance(e.law, TyreSlipLaw):
        return 0.0
    law = _slipping_law(e, sweep)
    rate = _slip_speed(dataclasses.replace(e, law=law), sweep.torque[0, k], sweep.engine_speed[0])
    return rate / law.rolling_speed


def _state_label(e, sweep: StaticSweep, k: int) -> str:
    if e.kind == "drag":
        j = [d.name for d in sweep.drivetrain.elements if d.kind == "drag"].index(e.name)
        return e.law.state(sweep.slip[0, j])
    if isinstance(e.law, TyreSlipLaw):
        law = _slipping_law(e, sweep)
        return law.state(_tyre_slip(e, sweep, k) * law.rolling_speed)
    return e.law.state(sweep.deflection[0, k], sweep.torque[0, k])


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


def _unit_speeds(dt: Drivetrain, modes: list[NDArray]) -> list[tuple[float, float]]:
    """Per kinematic group: its scale per unit engine speed and per unit wheel speed."""
    engine = dt.engine_dofs[0] if dt.engine_dofs else dt.coordinates[0]
    engine_row = dt.transform[dt.dof_index(engine)]
    vehicle_row = dt.transform[dt.dof_index(dt.vehicle)] if dt.vehicle is not None else None
    out = []
    for psi in modes:
        at_engine = engine_row @ psi
        if abs(at_engine) > 1e-12:
            out.append((1.0 / at_engine, 0.0))
            continue
        at_vehicle = vehicle_row @ psi if vehicle_row is not None else 0.0
        out.append((0.0, 1.0 / at_vehicle if abs(at_vehicle) > 1e-12 else 0.0))
    return out


def _road_torque(v: Vehicle, wheel_speed):
    """Road-load torque at the wheels for wheel speed(s) [rad/s]. [N·m]"""
    speed = np.asarray(wheel_speed, float) * v.rolling_radius
    rolling = v.mass * GRAVITY * v.rolling_resistance * np.cos(v.grade) * np.sign(speed)
    grade = v.mass * GRAVITY * np.sin(v.grade)
    aero = 0.5 * v.air_density * v.drag_area * speed * np.abs(speed)
    return (rolling + grade + aero) * v.rolling_radius
