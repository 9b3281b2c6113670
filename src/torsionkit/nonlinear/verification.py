"""Time-domain verification of a flagged resonance: harmonic balance against the simulator.

At a flagged (operating point, engine speed, order) the drivetrain is solved twice under the
same prescribed engine torque, its mean plus the one order at that speed and load:

- by harmonic balance (``structural="viscous"``, the simulator's damping model), with its
  Floquet stability (the monodromy, :meth:`DrivetrainHB.floquet`);
- by the compiled simulator from the quasi-static state, after a transient, the order's
  amplitude fitted by least squares (mean, trend, cos, sin) over the last part of the run.

Agreement within a few percent confirms the periodic solution the screen relies on; a stable HB
point the time domain does not settle on, or a large difference, is reported as such.

:func:`verify_with_engine` goes one step further: the simulator runs its own crank-angle
resolved engine (fired at a fixed request, or motored under the fuel cut) with the speed held
on a dyno, against the HB excited by all orders of the engine model's harmonics.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from torsionkit.errors import ConfigurationError
from torsionkit.nonlinear.engine.controller import maps_for
from torsionkit.nonlinear.harmonic.basis import aft
from torsionkit.nonlinear.harmonic.drivetrain import DrivetrainHB
from torsionkit.nonlinear.harmonic.free_gears import BLOCK, free_gear_rattle
from torsionkit.nonlinear.timedomain.lowering import lower, static_coordinates
from torsionkit.nonlinear.timedomain.maneuvers import Maneuver
from torsionkit.nonlinear.timedomain.rattle import rattle_metrics
from torsionkit.nonlinear.timedomain.simulation import run_free, simulate
from torsionkit.toolkit.operating_points import OperatingPoint, operating_point

RPM = math.pi / 30

TOLERANCE = 0.03
"""Largest relative difference of the HB from the simulator that confirms a point. [-]"""


@dataclass(frozen=True)
class Verification:
    """HB and time domain at one flagged point.

    Parameters
    ----------
    op : str
        Operating point.
    speed : float
        Engine speed. [rad/s]
    order : float
        Engine order. [-]
    dofs : tuple of str
        DOFs compared.
    hb_amplitude : ndarray
        0-peak speed fluctuation by harmonic balance per DOF. [rad/s]
    td_amplitude : ndarray
        0-peak speed fluctuation fitted to the simulation per DOF. [rad/s]
    stable : bool or None
        Floquet stability of the HB point.
    time : ndarray
        Time of the simulated trace (thinned). [s]
    trace : ndarray
        Speed of the last DOF over ``time``. [rad/s]
    fit_start : float
        Start of the fitted interval. [s]
    """

    op: str
    speed: float
    order: float
    dofs: tuple[str, ...]
    hb_amplitude: NDArray
    td_amplitude: NDArray
    stable: bool | None
    time: NDArray
    trace: NDArray
    fit_start: float

    @property
    def difference(self) -> NDArray:
        """Relative difference HB/time domain − 1 per DOF. [-]"""
        return self.hb_amplitude / self.td_amplitude - 1.0

    def confirmed(self, tolerance: float | None = None) -> NDArray:
        """Per DOF: the HB is within ``tolerance`` of the simulator and not unstable.

        Parameters
        ----------
        tolerance : float, optional
            Largest relative difference (default :data:`TOLERANCE`). [-]
        """
        tol = TOLERANCE if tolerance is None else tolerance
        return (np.abs(self.difference) <= tol) & (self.stable is not False)


def _run_single_order(hb, speed: float, order: float, q0: NDArray, v0: NDArray, duration: float):
    """Simulate ``hb``'s drivetrain under the torque its HB sees: the mean plus one order.

    Dry friction is regularized as in the HB (its ε): the run solves the HB's own model.
    """
    h = hb.excitation(speed)
    c = h.total()[int(np.flatnonzero(np.isclose(h.orders, order))[0])]
    return run_free(
        lower(hb.dt, friction_regularization=hb.eps),
        q0,
        v0,
        duration,
        hb.dt.transform.T @ hb.dt.engine_input(),
        (hb.point.engine_torque, abs(c), order * speed, math.atan2(c.imag, c.real)),
    )


def fit_amplitude(time: NDArray, signal: NDArray, omega: float, start: float) -> float:
    """0-peak amplitude at ``omega`` [rad/s] of ``signal`` after ``start`` [s] (least squares)."""
    keep = time > start
    t = np.linspace(time[keep][0], time[keep][-1], 20_000)
    s = np.interp(t, time[keep], signal[keep])
    a = np.column_stack([np.ones_like(t), t - t[0], np.cos(omega * t), np.sin(omega * t)])
    c = np.linalg.lstsq(a, s, rcond=None)[0]
    return math.hypot(c[2], c[3])


def verify_point(
    model,
    op: str,
    speed: float,
    order: float,
    dofs: tuple[str, ...] = ("engine", "hub", "input_shaft"),
    harmonics: int = 16,
    duration: float = 1.2,
    fit_start: float = 0.8,
    *,
    mounts: str | None = None,
) -> Verification:
    """Verify the HB periodic solution at (``op``, ``speed`` [rad/s], ``order``) in time.

    Parameters
    ----------
    model : VehicleModel
        The model.
    op : str
        Operating point (its gear and mean torque hold).
    speed : float
        Engine speed. [rad/s]
    order : float
        Engine order of the excitation. [-]
    dofs : tuple of str
        DOFs whose speed fluctuation is compared.
    harmonics : int
        HB harmonics of the order's base frequency. [-]
    duration, fit_start : float
        Simulated time and start of the fitted interval. [s]
    mounts : {"fixed", "flexible"}, optional
        Override the point's mounting (default: the point's, else the model's); the run
        simulates the HB's drivetrain, so both share it.
    """
    point = operating_point(op).with_mounts(mounts)
    hb = DrivetrainHB(model, point, harmonics=harmonics, orders=(order,), structural="viscous")
    dofs = tuple(d for d in dofs if d in hb.dt.dof_names)
    solved = hb.solve_at([speed])
    state = hb.solver.solve(dataclasses.replace(point, engine_speed=speed))
    q0, v0 = static_coordinates(lower(hb.dt), state)
    omega = order * speed
    run = _run_single_order(hb, speed, order, q0, v0, duration)
    td = np.array([fit_amplitude(run.time, run.dof_speed(d), omega, fit_start) for d in dofs])
    ours = np.array([solved.dof_speed(d, order)[0] for d in dofs])
    step = max(1, run.time.size // 3000)
    return Verification(
        op,
        speed,
        order,
        dofs,
        ours,
        td,
        solved.stable[0],
        run.time[::step],
        run.dof_speed(dofs[-1])[::step],
        fit_start,
    )


@dataclass(frozen=True)
class EngineVerification:
    """Multi-order HB against the simulator with its own crank-angle resolved engine.

    Parameters
    ----------
    gear : int
        Gear. [-]
    speed : float
        Mean engine speed over the analysed window of the run (the HB is solved there). [rad/s]
    engine_torque : float
        Mean brake torque of the HB operating point: the request's, or the motored engine's
        under fuel cut. [N·m]
    fuel_cut : bool
        Engine braking with the fuel cut (motored cylinders) rather than fired.
    request : float
        Torque request of the run. [-]
    dofs : tuple of str
        DOFs compared.
    orders : tuple of float
        Orders compared. [-]
    hb_amplitude, td_amplitude : ndarray
        0-peak speed fluctuation per DOF and order (shape dofs × orders), by HB and from the
        run's crank-angle Fourier over the window. [rad/s]
    td_spread : ndarray
        Range of the run's per-cycle amplitudes over the window, relative to their mean. [-]
    stable : bool or None
        Floquet stability of the HB point.
    rattle : tuple of RattleCheck
        Free-gear rattle, HB (shooting on its shaft motion) against the run (empty when not
        asked).
    """

    gear: int
    speed: float
    engine_torque: float
    fuel_cut: bool
    request: float
    dofs: tuple[str, ...]
    orders: tuple[float, ...]
    hb_amplitude: NDArray
    td_amplitude: NDArray
    td_spread: NDArray
    stable: bool | None
    rattle: tuple = ()

    @property
    def difference(self) -> NDArray:
        """Relative difference HB/time domain − 1 per DOF and order. [-]"""
        return self.hb_amplitude / self.td_amplitude - 1.0

    def to_dict(self) -> dict:
        """JSON-ready comparison (SI; speeds also in rpm)."""
        rows = []
        for i, d in enumerate(self.dofs):
            for j, k in enumerate(self.orders):
                rows.append(
                    {
                        "dof": d,
                        "order": k,
                        "hb_rad_s": float(self.hb_amplitude[i, j]),
                        "td_rad_s": float(self.td_amplitude[i, j]),
                        "difference": float(self.difference[i, j]),
                        "td_spread": float(self.td_spread[i, j]),
                    }
                )
        return {
            "gear": self.gear,
            "rpm": self.speed / RPM,
            "engine_torque_nm": self.engine_torque,
            "fuel_cut": self.fuel_cut,
            "request": self.request,
            "stable": self.stable,
            "rows": rows,
            "rattle": [r.to_dict() for r in self.rattle],
        }


@dataclass(frozen=True)
class RattleCheck:
    """One free gear's rattle index by the HB's shooting against the simulator's run.

    Parameters
    ----------
    mesh : str
        The free gear's mesh.
    coupling : str
        ``one-way`` or ``two-way``
        (:func:`torsionkit.nonlinear.harmonic.free_gears.free_gear_rattle`).
    regime : str
        The HB side's regime (``on flank``, ``periodic``, ``irregular``).
    hb, hb_error : float
        Rattle index by the HB and the standard error of its mean (0 for an orbit). [W]
    td, td_error : float
        Rattle index of the run over the window and the standard error of its mean (from
        its 5-base-period blocks). [W]
    """

    mesh: str
    coupling: str
    regime: str
    hb: float
    hb_error: float
    td: float
    td_error: float

    @property
    def difference(self) -> float:
        """HB / simulator − 1 (0 when neither rattles). [-]"""
        if self.td == 0.0:
            return 0.0 if self.hb == 0.0 else math.inf
        return self.hb / self.td - 1.0

    def to_dict(self) -> dict:
        """JSON-ready."""
        return {
            "mesh": self.mesh,
            "coupling": self.coupling,
            "regime": self.regime,
            "hb_w": self.hb,
            "hb_error_w": self.hb_error,
            "td_w": self.td,
            "td_error_w": self.td_error,
            "difference": self.difference if math.isfinite(self.difference) else None,
        }


def _rattle_checks(run, hb_result, coupling: str, duration: float, window: float, sample: int):
    """Free-gear rattle of the HB point against the run's last ``window`` [s]."""
    rattle = free_gear_rattle(hb_result, coupling=coupling, sample=sample, precision=0.0)
    period = 2 * math.pi / float(rattle.omegas[0])
    block = BLOCK * period
    starts = duration - window + block * np.arange(int(window / block))
    out = []
    for mesh in rattle.meshes:
        metrics = rattle_metrics(run, mesh, duration)
        blocks = np.array([metrics.rattle_index(a, a + block) for a in starts])
        td = metrics.rattle_index(duration - window, duration)
        td_error = (
            float(np.std(blocks, ddof=1) / math.sqrt(len(blocks))) if len(blocks) > 1 else 0.0
        )
        orbit = rattle.orbits[mesh][0]
        out.append(
            RattleCheck(
                mesh, coupling, orbit.regime, orbit.rattle_index, orbit.rattle_error, td, td_error
            )
        )
    return tuple(out)


def held_speed_model(model, inertia: float = 1.0e5):
    """Return ``model`` on a dyno: its first wheel's inertia raised to ``inertia`` [kg·m²].

    The engine speed then stays put over a run (a flywheel of the dyno's size), without the
    road load that a heavier vehicle mass would bring. Torsional modes above the driveline's
    first one are unchanged: the vehicle is already their ground.
    """
    vehicle = next((c for c in model.components if c.type == "vehicle"), None)
    if vehicle is None or not vehicle.wheels:
        raise ConfigurationError(f"model {model.name!r} has no vehicle with wheels to hold")
    wheel = vehicle.wheels[0]
    components = tuple(
        dataclasses.replace(c, inertia=inertia) if c.name == wheel else c for c in model.components
    )
    return dataclasses.replace(model, components=components)


def verify_with_engine(
    model,
    gear: int,
    speed: float,
    engine_torque: float,
    *,
    dofs: tuple[str, ...] = ("engine", "hub", "input_shaft"),
    orders: tuple[float, ...] = (2.0, 4.0),
    harmonics: int = 32,
    duration: float = 2.0,
    window: float = 0.8,
    maps=None,
    rattle: str | None = None,
    rattle_sample: int = 100,
    mounts: str | None = None,
) -> EngineVerification:
    """Verify the multi-order HB at (``gear``, ``speed`` [rad/s]) against the full simulator.

    The model is put on a dyno (:func:`held_speed_model`) so that the speed holds. The
    simulator runs its own crank-angle resolved engine from the quasi-static state at a fixed
    request: the one that gives ``engine_torque`` [N·m], or, below the fired engine's
    closed-throttle torque, request zero with the fuel cut (engine braking; the speed must be
    above the fuel-cut speed). After a transient of ``duration − window`` [s], the orders'
    per-cycle amplitudes over the last ``window`` [s] are averaged. The harmonic balance is
    solved at the window's mean speed under the engine model's harmonics of all orders, at the
    same mean torque, with the simulator's viscous structural damping.

    ``rattle`` (``"two-way"`` or ``"one-way"``): also compare the free gears' rattle index by
    shooting on the HB's shaft motion (``rattle_sample`` base periods averaged where it is
    irregular) with the run's over the window.

    ``mounts`` (``"fixed"`` or ``"flexible"``; default the model's): the housing mounting of
    both the run and the harmonic balance.
    """
    if model.engine is None or model.engine.valves is None:
        raise ConfigurationError("verify_with_engine needs a thermodynamic engine")
    if not 0 < window < duration:
        raise ConfigurationError(f"need 0 < window < duration (got {window}, {duration} s)")
    held = held_speed_model(model)
    maps = maps or maps_for(held.engine)
    fuel_cut = maps.braking(speed, engine_torque)
    if fuel_cut:
        if speed <= held.engine.control.fuel_cut_above:
            raise ConfigurationError(
                f"{engine_torque:.1f} N·m at {speed / RPM:.0f} rpm is engine braking with the fuel "
                f"cut, which acts only above {held.engine.control.fuel_cut_above / RPM:.0f} rpm"
            )
        request = 0.0
    else:
        request = maps.request_for(speed, engine_torque)
    man = Maneuver(
        "held speed",
        gear,
        speed,
        duration,
        (0.0,),
        (request,),
        idle_target=held.engine.control.idle_speed_in_gear,
        description="a fixed request on a dyno",
    )
    run = simulate(
        held, man, maps=maps, order_signals=tuple(dofs), orders=tuple(orders), mounts=mounts
    )
    if fuel_cut and run.firing.max() > 0:
        raise ConfigurationError(
            f"the run left the fuel cut (the speed fell below "
            f"{held.engine.control.fuel_resume_below / RPM:.0f} rpm)"
        )
    td = np.zeros((len(dofs), len(orders)))
    spread = np.zeros_like(td)
    for i, d in enumerate(dofs):
        for j, k in enumerate(orders):
            tracked = run.orders[(d, float(k))]
            late = tracked.time > duration - window
            if late.sum() < 3:
                raise ConfigurationError(f"the window of {window} s holds fewer than 3 cycles")
            td[i, j] = float(np.mean(tracked.amplitude[late]))
            spread[i, j] = float(np.ptp(tracked.amplitude[late]) / td[i, j])
    first = run.orders[(dofs[0], float(orders[0]))]
    mean_speed = float(np.mean(first.mean[first.time > duration - window]))
    torque = maps.motored(mean_speed) if fuel_cut else maps.torque(mean_speed, request)
    point = OperatingPoint("held speed", gear, mean_speed, torque)
    hb = DrivetrainHB(held, point, harmonics=harmonics, structural="viscous", mounts=mounts)
    solved = hb.solve_at([mean_speed])
    ours = np.array([[solved.dof_speed(d, k)[0] for k in orders] for d in dofs])
    checks = ()
    if rattle is not None:
        checks = _rattle_checks(run, solved, rattle, duration, window, rattle_sample)
    return EngineVerification(
        gear,
        mean_speed,
        torque,
        fuel_cut,
        request,
        tuple(dofs),
        tuple(float(k) for k in orders),
        ours,
        td,
        spread,
        solved.stable[0],
        checks,
    )


@dataclass(frozen=True)
class OrbitDeparture:
    """The simulator started on an HB periodic orbit: does it stay on it?

    Parameters
    ----------
    speed : float
        Engine speed. [rad/s]
    stable : bool or None
        Floquet stability of the HB point (its sweep's or ``solve_at``'s stability method).
    multiplier : complex
        The point's Floquet multiplier of largest modulus.
    growth_hill : float
        ln|μ| over the base period: the growth rate of a perturbation by the multiplier (the
        name from Hill's method, which gave it before the monodromy). [1/s]
    growth_td : float or None
        The growth rate of the distance from the orbit in the time domain: its envelope (the
        maximum over each beat at the multiplier's angle) fitted where it has grown out of the
        start's level and before it saturates; None when it does not grow. [1/s]
    time : ndarray
        Start of each base period of the run. [s]
    distance : ndarray
        RMS over each base period of the element's angle minus the HB orbit's. [rad]
    element : str
        The element whose angle is compared.
    settled : float
        0-peak amplitude of the element's angle at the excitation order over the last quarter
        of the run (where the motion went). [rad]
    """

    speed: float
    stable: bool | None
    multiplier: complex
    growth_hill: float
    growth_td: float | None
    time: NDArray
    distance: NDArray
    element: str
    settled: float

    @property
    def departed(self) -> bool:
        """True when the distance from the orbit grew tenfold from its first two periods."""
        return bool(self.distance.max() > 10 * self.distance[:2].mean())


def orbit_departure(
    result,
    point: int = 0,
    *,
    duration: float = 5.0,
    perturbation: float = 0.01,
    element: str = "isolator",
) -> OrbitDeparture:
    """Start the simulator on point ``point`` of an HB result and follow it.

    ``result`` is an :class:`~torsionkit.nonlinear.harmonic.drivetrain.HBResult` of a single-order
    harmonic balance: a sweep (any point of it, e.g. the middle branch between two folds) or
    ``hb.solve_at([speed])``. The initial state is the HB solution at the base period's start
    (the operating state plus the recovered harmonics of every coordinate), its speeds scaled
    by 1 + ``perturbation``. The simulator runs under the same prescribed torque. On a stable
    orbit the distance from it stays at the start's level; on an unstable one it grows at
    about the rate ln|μ|/T of its largest multiplier until the motion leaves for another
    attractor.
    """
    hb = result.hb
    if len(hb.orders) != 1:
        raise ConfigurationError("orbit_departure needs a single-order harmonic balance")
    if element not in hb.names:
        raise ConfigurationError(f"{element!r} is not among the HB's elements {hb.names}")
    sol, b, s, xs, delta, _ = result._point(point)
    if sol.stable is None or np.size(sol.multipliers) == 0:
        raise ConfigurationError("orbit_departure needs the point's Floquet stability")
    speed = float(sol.p)
    r, _, _, _ = aft(b, hb.residual_law(sol.p), sol.y, sol.omega, jacobian=False)
    mean = np.real(s.flex0 @ (s.force[0] - s.g.T @ r[:, 0]))
    j = np.arange(hb.harmonics + 1)[:, None]
    x_start = mean + np.real(xs.sum(axis=0))
    v_start = np.real((1j * j * sol.omega * xs).sum(axis=0))
    state = hb.solver.solve(dataclasses.replace(hb.point, engine_speed=speed))
    q0, v0 = static_coordinates(lower(hb.dt), state)
    cond = s.lin.condensation
    run = _run_single_order(
        hb,
        speed,
        float(hb.orders[0]),
        q0 + cond @ x_start,
        v0 + cond @ v_start * (1.0 + perturbation),
        duration,
    )
    period = 2 * math.pi / sol.omega
    orbit = delta[hb.names.index(element)]
    phase = np.arange(orbit.size) / orbit.size * period
    error = run.element_angle(element) - np.interp(
        np.mod(run.time, period), phase, orbit, period=period
    )
    count = int(run.time[-1] / period)
    starts = np.arange(count) * period
    which = np.minimum((run.time / period).astype(int), count)
    distance = np.sqrt(
        np.bincount(which, error**2, minlength=count + 1)[:count]
        / np.maximum(np.bincount(which, minlength=count + 1)[:count], 1)
    )
    mu = np.asarray(sol.multipliers)
    top = complex(mu[int(np.argmax(np.abs(mu)))])
    level = distance[:2].mean()
    growth_td = None
    if distance.max() > 10 * level:
        # A complex multiplier makes the distance beat at its angle: the envelope is then the
        # maximum over one beat (2π/|arg μ| periods), fitted where it has grown out of the
        # start's level and before it saturates.
        angle = abs(float(np.angle(top)))
        beat = 1 if angle < 1e-6 else min(math.ceil(2 * math.pi / angle), max(1, count // 10))
        n = count // beat
        envelope = distance[: n * beat].reshape(n, beat).max(axis=1)
        times = starts[: n * beat].reshape(n, beat)[:, 0]
        grown = (envelope > 4 * level) & (envelope < 0.3 * envelope.max())
        if grown.sum() >= 4:
            growth_td = float(np.polyfit(times[grown], np.log(envelope[grown]), 1)[0])
    order = float(hb.orders[0])
    settled = fit_amplitude(run.time, run.element_angle(element), order * speed, 0.75 * duration)
    return OrbitDeparture(
        speed,
        sol.stable,
        top,
        math.log(abs(top)) / period,
        growth_td,
        starts,
        distance,
        element,
        settled,
    )
