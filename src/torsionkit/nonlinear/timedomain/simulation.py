"""The time-domain simulator: a drivetrain with its engine, controller and maneuver.

:func:`run_free` integrates a lowered drivetrain under a prescribed harmonic torque (models
without an engine, test cases). :func:`simulate` runs the full vehicle: the quasi-static state of
the first instant as initial condition, the compiled integrator over one firing interval at a
time, and between intervals the controller (maneuver request or idle speed control, fuel cut).
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from torsionkit.errors import ConfigurationError, NumericalError
from torsionkit.nonlinear.engine import _kernels as ek
from torsionkit.nonlinear.engine.controller import maps_for
from torsionkit.nonlinear.engine.model import EngineModel
from torsionkit.nonlinear.signals.fourier import OrderTracker, TrackedOrder, angle_fourier
from torsionkit.nonlinear.timedomain import _kernels as sk
from torsionkit.nonlinear.timedomain.initial_state import (
    first_instant,
    maneuver_control_unit,
    periodic_start,
)
from torsionkit.nonlinear.timedomain.lowering import (
    LoweredDrivetrain,
    lower,
    set_carrier_speeds,
    static_coordinates,
)
from torsionkit.nonlinear.timedomain.maneuvers import check_gears
from torsionkit.nonlinear.timedomain.maneuvers import maneuver as get_maneuver
from torsionkit.nonlinear.timedomain.status import RunStatus
from torsionkit.toolkit.assembly import assemble
from torsionkit.toolkit.display import Summary, shows_summary
from torsionkit.toolkit.laws import LawKind, evaluate
from torsionkit.toolkit.modelfile import model_from_dict, model_to_dict
from torsionkit.toolkit.operating_points import OperatingPoint, StaticSolver
from torsionkit.toolkit.outputs import atomic_folder

RPM = math.pi / 30.0
RAMP_STEP = 1e-3
"""Longest time between two settings of a friction capacity along a clutch ramp. [s]"""


@dataclass(frozen=True)
class Tolerances:
    """Integrator tolerances.

    The defaults are set for the rattle metrics, to be judged over an ensemble of runs (their
    spread); the convergence order and the event comparison against DOP853 are checked at
    tighter settings.

    Parameters
    ----------
    rtol : float
        Relative tolerance of speeds and cylinder states. [-]
    atol_angle : float
        Absolute tolerance of angles (angles grow without bound, so no relative part). [rad]
    atol_speed : float
        Absolute tolerance of speeds. [rad/s]
    max_step : float
        Largest step. [s]
    rtol_cylinder : float
        Relative tolerance of the cylinder gas states (mass, temperature): their cycle is resolved
        at steps near 1° of crank (the engine model's own step, IMEP within 0.01 %). [-]
    """

    rtol: float = 1e-5
    atol_angle: float = 1e-8
    atol_speed: float = 1e-5
    max_step: float = 2e-4
    rtol_cylinder: float = 1e-4


@shows_summary
@dataclass(frozen=True, eq=False)
class SimulationResult:
    """Time histories and events of one run.

    Parameters
    ----------
    lowered : LoweredDrivetrain
        The simulated drivetrain.
    time : ndarray
        Time of each accepted step. [s]
    coordinates : ndarray
        Reduced coordinates per step, shape (steps, n). [rad]
    speeds : ndarray
        Reduced speeds per step, shape (steps, n). [rad/s]
    crank_speed : ndarray
        Crank speed relative to the block per step (zeros without an engine). [rad/s]
    events : ndarray
        Contact events [t, element index, +1 entry / −1 exit, δ̇, δ̈, τ].
    steps, rejected_steps : int
        Accepted and rejected integrator steps.
    wall_time : float
        Wall time of the integration. [s]
    status : str
        How the run ended.
    request : ndarray
        Torque request per step (empty without an engine). [-]
    friction_torque : ndarray
        Torque of each friction element (clutch, synchronizers) per step, shape (steps,
        friction elements), in the order of ``lowered.friction_names``. [N·m]
    gear : ndarray
        Selected gear per step (0: neutral; empty without a maneuver). [-]
    firing : ndarray
        1 while the cylinders are fueled, 0 during fuel cut, per step (empty without an engine).
    orders : dict
        (signal, order) → :class:`~torsionkit.nonlinear.signals.fourier.TrackedOrder`: the
        on-the-fly
        Fourier analysis over crank-angle windows computed during the run.
    """

    def overview(self) -> Summary:
        """Return the run's span, steps, status and events."""
        t = self.time
        contacts = int(np.sum(self.events[:, 2] == 1)) if self.events.size else 0
        rows = [
            ("time", f"{t[0]:.4g} … {t[-1]:.4g} s" if t.size else "no steps"),
            ("steps", f"{self.steps} accepted, {self.rejected_steps} rejected"),
            ("status", self.status),
            ("coordinates", str(self.coordinates.shape[1] if self.coordinates.ndim == 2 else 0)),
            ("contact entries", str(contacts)),
            ("wall time", f"{self.wall_time:.3g} s"),
        ]
        return Summary(f"Simulation of {self.lowered.drivetrain.model.name}", rows)

    def plot(self, kind: str = "speeds", ax=None, **options):
        """Draw the result with :mod:`torsionkit.reports.simulation_plots` and return the axis.

        ``kind``: ``speeds`` (options ``dofs``), ``orders`` (``signal``, ``order``, ``versus`` =
        "time" or "speed") or ``friction``.
        """
        from torsionkit.reports import simulation_plots

        drawers = {
            "speeds": simulation_plots.speeds,
            "orders": simulation_plots.orders,
            "friction": simulation_plots.friction,
        }
        if kind not in drawers:
            raise ConfigurationError(f"unknown plot {kind!r}; choose from {', '.join(drawers)}")
        return drawers[kind](self, ax=ax, **options)

    def orders_table(self) -> pd.DataFrame:
        """Return the tracked orders as one table (a row per signal, order and window)."""
        frames = [
            pd.DataFrame(
                {
                    "signal": tr.signal,
                    "order": tr.order,
                    "window_start_rad": tr.start,
                    "time_s": tr.time,
                    "crank_speed_rad_s": tr.speed,
                    "amplitude": tr.amplitude,
                    "phase_rad": tr.phase,
                    "mean": tr.mean,
                }
            )
            for tr in self.orders.values()
        ]
        columns = ["signal", "order", "window_start_rad", "time_s", "crank_speed_rad_s"]
        return (
            pd.concat(frames, ignore_index=True)
            if frames
            else pd.DataFrame(columns=[*columns, "amplitude", "phase_rad", "mean"])
        )

    lowered: LoweredDrivetrain
    time: NDArray
    coordinates: NDArray
    speeds: NDArray
    crank_speed: NDArray
    events: NDArray
    steps: int
    rejected_steps: int
    wall_time: float
    status: str
    request: NDArray = field(default_factory=lambda: np.zeros(0))
    friction_torque: NDArray = field(default_factory=lambda: np.zeros((0, 0)))
    gear: NDArray = field(default_factory=lambda: np.zeros(0))
    orders: dict = field(default_factory=dict)
    firing: NDArray = field(default_factory=lambda: np.zeros(0))

    def dof_angle(self, name: str) -> NDArray:
        """Angle of physical DOF ``name`` vs time. [rad]"""
        dt = self.lowered.drivetrain
        return self.coordinates @ dt.transform[dt.dof_index(name)]

    def dof_speed(self, name: str) -> NDArray:
        """Speed of physical DOF ``name`` vs time. [rad/s]"""
        dt = self.lowered.drivetrain
        return self.speeds @ dt.transform[dt.dof_index(name)]

    def housing_relative_speed(self, name: str) -> NDArray:
        """Speed of DOF ``name`` relative to the housing (a housing-mounted sensor's). [rad/s]"""
        return self.speeds @ self.lowered.drivetrain.housing_relative_row(name)

    def housing_relative_angle(self, name: str) -> NDArray:
        """Angle of DOF ``name`` relative to the housing. [rad]"""
        return self.coordinates @ self.lowered.drivetrain.housing_relative_row(name)

    def element_angle(self, name: str) -> NDArray:
        """Relative angle of element ``name`` vs time. [rad]"""
        return self.coordinates @ self.lowered.drivetrain.reduced_coupling(name)

    def crank_angle(self) -> NDArray:
        """Crank angle relative to the block vs time (the engine's order reference). [rad]"""
        return self.coordinates @ self.lowered.engine_row

    def order_windows(self, dof: str, order: float):
        """Order ``order`` of DOF ``dof``'s speed over crank-angle windows (see ``fourier``).

        Integrated in crank angle over whole windows (one revolution for integer orders, two for
        half orders); amplitudes 0-peak [rad/s], with each window's mean speed of ``dof``.
        """
        theta = self.crank_angle()
        keep = np.concatenate([[True], np.diff(theta) > 0])
        return angle_fourier(theta[keep], self.dof_speed(dof)[keep], order)

    def to_dataframe(self) -> pd.DataFrame:
        """Return the steps as a table: time, crank speed, request, q_* [rad], v_* [rad/s]."""
        names = self.lowered.drivetrain.coordinates
        data = {"time_s": self.time, "crank_speed_rad_s": self.crank_speed}
        if self.request.size == self.time.size:
            data["request"] = self.request
        if self.gear.size == self.time.size:
            data["gear"] = self.gear
        if self.firing.size == self.time.size:
            data["firing"] = self.firing
        if self.friction_torque.shape[0] == self.time.size:
            for k, name in enumerate(self.lowered.friction_names):
                data[f"torque_{name}"] = self.friction_torque[:, k]
        for k, name in enumerate(names):
            data[f"q_{name}"] = self.coordinates[:, k]
        for k, name in enumerate(names):
            data[f"v_{name}"] = self.speeds[:, k]
        return pd.DataFrame(data)

    def to_dict(self) -> dict:
        """Return a JSON-ready summary of the run.

        Model, gear, mounts, simulated duration [s], accepted and rejected steps, status, and
        per nonlinear element its contact entries (events +1) and friction switches (±2).
        """
        dt = self.lowered.drivetrain
        kinds = self.events[:, 2] if self.events.size else np.zeros(0)
        index = self.events[:, 1] if self.events.size else np.zeros(0)
        return {
            "model": dt.model.name,
            "gear": dt.gear,
            "mounts": dt.mounts,
            "duration_s": float(self.time[-1]) if self.time.size else 0.0,
            "steps": self.steps,
            "rejected_steps": self.rejected_steps,
            "status": self.status,
            "events": {
                name: {
                    "contact_entries": int(np.sum(mine & (kinds == 1))),
                    "friction_switches": int(np.sum(mine & (np.abs(kinds) == 2))),
                }
                for name in dict.fromkeys(self.lowered.names)
                for mine in [np.isin(index, self._rows(name))]
            },
        }

    def save(self, folder: str | Path) -> Path:
        """Write the result to ``folder`` atomically (Parquet steps and events, JSON model)."""
        target = Path(folder)
        dt = self.lowered.drivetrain
        meta = {
            "format": "torsionkit.simulation/1",
            "model": model_to_dict(dt.model),
            "gear": dt.gear,
            "mounts": dt.mounts,
            "slip": dt.slip,
            "friction_regularization": self.lowered.friction_regularization,
            "steps": self.steps,
            "rejected_steps": self.rejected_steps,
            "wall_time_s": self.wall_time,
            "status": self.status,
            "elements": list(self.lowered.names),
        }
        with atomic_folder(target) as scratch:
            (scratch / "result.json").write_text(json.dumps(meta, indent=1), encoding="utf-8")
            self.to_dataframe().to_parquet(scratch / "steps.parquet", index=False)
            pd.DataFrame(
                self.events,
                columns=[
                    "time_s",
                    "element",
                    "kind",
                    "rate_rad_s",
                    "acceleration_rad_s2",
                    "torque_nm",
                ],
            ).to_parquet(scratch / "events.parquet", index=False)
            self.orders_table().to_parquet(scratch / "orders.parquet", index=False)
        return target

    @classmethod
    def load(cls, folder: str | Path) -> SimulationResult:
        """Read a result written by :meth:`save` (the model is rebuilt from the stored copy)."""
        folder = Path(folder)
        meta = json.loads((folder / "result.json").read_text(encoding="utf-8"))
        model = model_from_dict(meta["model"], source=str(folder / "result.json"))
        low = lower(
            assemble(model, meta["gear"], meta["mounts"], slip=meta.get("slip", False)),
            friction_regularization=meta.get("friction_regularization"),
        )
        steps = pd.read_parquet(folder / "steps.parquet")
        events = pd.read_parquet(folder / "events.parquet").to_numpy()
        names = low.drivetrain.coordinates
        return cls(
            lowered=low,
            time=steps["time_s"].to_numpy(),
            coordinates=steps[[f"q_{n}" for n in names]].to_numpy(),
            speeds=steps[[f"v_{n}" for n in names]].to_numpy(),
            crank_speed=steps["crank_speed_rad_s"].to_numpy(),
            events=events.reshape(-1, 6),
            steps=int(meta["steps"]),
            rejected_steps=int(meta["rejected_steps"]),
            wall_time=float(meta["wall_time_s"]),
            status=meta["status"],
            request=steps["request"].to_numpy() if "request" in steps else np.zeros(0),
            friction_torque=steps[[f"torque_{n}" for n in low.friction_names]].to_numpy(),
            gear=steps["gear"].to_numpy() if "gear" in steps else np.zeros(0),
            firing=steps["firing"].to_numpy() if "firing" in steps else np.zeros(0),
            orders=_orders_from_table(pd.read_parquet(folder / "orders.parquet"))
            if (folder / "orders.parquet").exists()
            else {},
        )

    def impacts(self, element: str) -> NDArray:
        """Contact entries of ``element``: rows [t, δ̇, δ̈, τ]."""
        rows = self.events[(self.events[:, 1] == self._rows(element)[0]) & (self.events[:, 2] == 1)]
        return rows[:, [0, 3, 4, 5]]

    def friction_events(self, element: str) -> NDArray:
        """Stick (+2) and slip (−2) events of friction element ``element``: rows [t, kind, τ]."""
        mine = np.isin(self.events[:, 1], self._rows(element))
        rows = self.events[mine & (np.abs(self.events[:, 2]) == 2)]
        return rows[:, [0, 2, 5]]

    def _rows(self, element: str) -> list[int]:
        rows = [k for k, name in enumerate(self.lowered.names) if name == element]
        if not rows:
            known = ", ".join(dict.fromkeys(self.lowered.names))
            raise ConfigurationError(f"no nonlinear element {element!r}; there are {known}")
        return rows


def _orders_from_table(table: pd.DataFrame) -> dict:

    out = {}
    for (signal, order), g in table.groupby(["signal", "order"], sort=False):
        out[(signal, float(order))] = TrackedOrder(
            signal,
            float(order),
            g["window_start_rad"].to_numpy(),
            g["time_s"].to_numpy(),
            g["crank_speed_rad_s"].to_numpy(),
            g["amplitude"].to_numpy(),
            g["phase_rad"].to_numpy(),
            g["mean"].to_numpy(),
        )
    return out


class _Run:
    """Record buffers of the compiled integrator, and the chunks collected from them."""

    def __init__(self, lowered: LoweredDrivetrain, size: int, events: int = 200_000):
        n = lowered.n
        self.lowered = lowered
        self.rec_t = np.zeros(size)
        self.rec_y = np.zeros((size, 2 * n))
        self.rec_w = np.zeros(size)
        self.rec_f = np.zeros((size, len(lowered.friction_names)))
        self.params = lowered.params.copy()  # friction modes and capacities change in a run
        self.ev = np.zeros((events, 6))
        self.counters = np.zeros(5, dtype=np.int64)
        self.plant = plant_of(lowered, self.params)
        self.records = sk.Records(
            self.rec_t,
            self.rec_y,
            self.rec_w,
            self.rec_f,
            np.array(lowered.friction_rows, dtype=np.int64),
            self.ev,
            self.counters,
        )
        self.chunks: list[tuple] = []
        self.tracker = None  # an OrderTracker fed with every chunk, if set
        self.steps = self.rejected = self.redone = 0
        self.started = time.perf_counter()

    def integrate(
        self,
        t,
        y,
        t_end,
        theta_end,
        engine: sk.KernelEngine,
        forcing_vector,
        forcing,
        tol: Tolerances,
        h,
        request: float = math.nan,
        gear: float = math.nan,
        firing: float = math.nan,
        prescribed: sk.Prescribed | None = None,
    ):
        """Run the compiled integrator once from ``t`` and keep what it recorded.

        ``prescribed``, when given, is the prescribed torque in place of ``forcing_vector`` and
        ``forcing`` (a torque source's order spectrum).
        """
        self.counters[:] = 0
        if prescribed is None:
            prescribed = sk.Prescribed(
                np.asarray(forcing_vector, float), np.asarray(forcing, float)
            )
        status, t, h = sk.integrate(
            t,
            y,
            t_end,
            theta_end,
            self.plant,
            engine,
            prescribed,
            sk.Settings(tol.rtol, tol.rtol_cylinder, tol.atol_angle, tol.atol_speed, tol.max_step),
            h,
            self.records,
        )
        r, ne = int(self.counters[0]), int(self.counters[1])
        self.chunks.append(
            (
                self.rec_t[:r].copy(),
                self.rec_y[:r].copy(),
                self.rec_w[:r].copy(),
                self.ev[:ne].copy(),
                np.full(r, request),
                self.rec_f[:r].copy(),
                np.full(r, gear),
                np.full(r, firing),
            )
        )
        if self.tracker is not None:
            self.tracker.feed(self.rec_t[:r], self.rec_y[:r])
        self.steps += int(self.counters[2])
        self.rejected += int(self.counters[3])
        self.redone += int(self.counters[4])
        return status, t, h

    def result(self, status: int, t: float, with_request: bool) -> SimulationResult:
        """Check the final status and assemble the result."""
        wall = time.perf_counter() - self.started
        _check(status, t, self.lowered, self.rec_y, self.counters)
        n = self.lowered.n
        times, states, crank, events, requests, friction, gears, firing = (
            list(x) for x in zip(*self.chunks, strict=True)
        )
        y_all = np.concatenate(states)
        return SimulationResult(
            self.lowered,
            np.concatenate(times),
            y_all[:, :n],
            y_all[:, n:],
            np.concatenate(crank),
            np.concatenate(events),
            self.steps,
            self.rejected,
            wall,
            RunStatus(max(status, 0)).message,
            np.concatenate(requests) if with_request else np.zeros(0),
            np.concatenate(friction),
            np.concatenate(gears) if with_request else np.zeros(0),
            self.tracker.result() if self.tracker is not None else {},
            np.concatenate(firing) if with_request else np.zeros(0),
        )


def plant_of(lowered: LoweredDrivetrain, params: NDArray | None = None) -> sk.Plant:
    """Return the kernels' view of ``lowered``, with its own parameter rows ``params``.

    Without an engine the crank row is zero (the prescribed-torque runs).
    """
    return sk.plant(
        lowered.n,
        lowered.minv,
        lowered.stiffness,
        lowered.damping,
        lowered.kinds,
        lowered.coupling,
        lowered.params if params is None else params,
        lowered.road,
        lowered.road_row,
        lowered.engine_row,
        lowered.throw_rows,
        None if lowered.joint_rows is None else (lowered.joint_rows, lowered.joint_params),
    )


def run_free(
    lowered: LoweredDrivetrain,
    q0: NDArray,
    v0: NDArray,
    duration: float,
    forcing_vector: NDArray | None = None,
    forcing: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0),
    tolerances: Tolerances = Tolerances(),
) -> SimulationResult:
    """Integrate a drivetrain without engine under the torque (mean + amplitude·cos(ωt + φ))·vector.

    A speed-dependent friction (a dual-mass flywheel's) is held at the initial speeds ``v0``.

    Parameters
    ----------
    lowered : LoweredDrivetrain
        The drivetrain.
    q0, v0 : ndarray
        Initial reduced coordinates [rad] and speeds [rad/s].
    duration : float
        Simulated time. [s]
    forcing_vector : ndarray, optional
        Generalized force of the unit torque over the reduced coordinates.
    forcing : tuple
        (mean [N·m], amplitude [N·m], angular frequency [rad/s], phase [rad]).
    tolerances : Tolerances
        Integrator tolerances.
    """
    n = lowered.n
    y = np.concatenate([q0, v0]).astype(float)
    vec = np.zeros(n) if forcing_vector is None else np.asarray(forcing_vector, float)
    run = _Run(lowered, min(int(duration / tolerances.max_step * 1.2) + 1000, 2_000_000))
    set_carrier_speeds(lowered, run.params, v0)
    _start_dry_friction(lowered, run.params, v0, lowered.stick_slip_rows)
    engine = sk.KernelEngine.none()
    t, h = 0.0, 1e-5
    while True:  # a full record buffer is emptied and the run goes on
        status, t, h = run.integrate(
            t, y, duration, math.nan, engine, vec, np.asarray(forcing, float), tolerances, h
        )
        if status != RunStatus.BUFFER_FULL:
            return run.result(status, t, with_request=False)


def _start_dry_friction(lowered: LoweredDrivetrain, params: NDArray, v0: NDArray, rows) -> None:
    """Start the dry friction of ``rows`` stuck where its two sides turn together, else slipping."""
    for k in rows:
        rate = float(lowered.coupling[k] @ v0)
        params[k, sk.F_MODE] = 1.0 if rate == 0.0 else 0.0
        params[k, sk.F_DIR] = float(np.sign(rate))


def _check(status, t, lowered, rec_y, counters) -> None:
    if RunStatus(status).ok:
        return
    r = int(counters[0])
    culprit = ""
    if r > 0:
        culprit = _culprit(lowered, rec_y[r - 1, : lowered.n], rec_y[r - 1, lowered.n :])
    raise NumericalError(
        f"simulation stopped at t = {t:.6f} s{culprit}: {RunStatus(status).message}"
    )


def _stiffness_scale(law) -> float:
    """Return the largest stiffness a law can present. [N·m/rad]"""
    if law.kind == LawKind.ISOLATOR:
        return float(np.sum(law.stiffness) + law.stop_stiffness)
    return float(getattr(law, "stiffness", 0.0))


def _culprit(lowered: LoweredDrivetrain, q: NDArray, v: NDArray) -> str:
    """Name the suspects of a failed run, as a parenthesis for its message.

    The stiffest element for its inertia, with its own frequency √(k·g·M⁻¹·gᵀ)/2π (a stiffness
    out of proportion makes the integrator unstable), and the element carrying the largest
    torque in the last recorded state (q, v).
    """
    dt = lowered.drivetrain
    stiffest, top = None, -1.0
    loaded, worst = None, -1.0
    for e in dt.elements:
        if e.law.kind == LawKind.FRICTION:
            continue
        g = dt.reduced_coupling(e)
        own = math.sqrt(max(_stiffness_scale(e.law) * float(g @ lowered.minv @ g), 0.0))
        if own / (2 * math.pi) > top:
            stiffest, top = e.name, own / (2 * math.pi)
        tau = abs(float(evaluate(e.law, float(g @ q), float(g @ v))[0]))
        if not math.isfinite(tau):
            tau = math.inf
        if tau > worst:
            loaded, worst = e.name, tau
    parts = []
    if stiffest is not None:
        parts.append(f"stiffest for its inertia: {stiffest!r}, its own frequency {top:.3g} Hz")
    if loaded is not None:
        parts.append(f"largest torque: {loaded!r}, {worst:.3g} N·m")
    return f" ({'; '.join(parts)})" if parts else ""


def _order_tracker(
    low: LoweredDrivetrain, signals, orders, cylinders: int, cycle_windows: bool = False
):
    """Return the on-the-fly Fourier analysis of ``signals`` at ``orders`` (see simulate)."""
    dt = low.drivetrain
    n = low.n
    if signals is None:
        after = [e.downstream for e in dt.elements if e.kind == "isolator"]
        signals = ("crank", *after[:1])
    if orders is None:
        orders = (cylinders / 2, float(cylinders))
    bad = [k for k in orders if not (k > 0 and float(2 * k).is_integer())]
    if bad:
        raise ConfigurationError(f"orders must be positive multiples of 0.5; got {bad}")
    rows = {}
    for name in signals:
        row = np.zeros(2 * n)
        if name == "crank":
            row[n:] = low.engine_row
        elif name.endswith("@housing") and name.removesuffix("@housing") in dt.dof_names:
            row[n:] = dt.housing_relative_row(name.removesuffix("@housing"))
        elif name in dt.dof_names:
            row[n:] = dt.transform[dt.dof_index(name)]
        elif name in {e.name for e in dt.elements}:
            row[:n] = dt.reduced_coupling(name)
        else:
            raise ConfigurationError(
                f"no signal {name!r} to track: give 'crank', a DOF ({', '.join(dt.dof_names)}; "
                "its speed, or with '@housing' relative to the housing) "
                f"or an element ({', '.join(e.name for e in dt.elements)})"
            )
        rows[name] = row
    crank = np.zeros(2 * n)
    crank[:n] = low.engine_row
    return OrderTracker(rows, crank, orders, cycle_windows)


class _FrictionSchedule:
    """Capacities of the clutch and synchronizers along a maneuver (stick-slip topology).

    The clutch holds up to its capacity times the engagement. The synchronizer of the selected
    gear synchronizes with its cone capacity; once its gear is synchronized (stuck), the dog
    teeth hold it (infinite capacity). The synchronizers of the other gears are free.
    """

    def __init__(self, lowered: LoweredDrivetrain, man):
        self.man = man
        self.rows: list[tuple[int, str, int | None, float]] = []
        for k in lowered.friction_rows:
            name = lowered.names[k]
            e = lowered.drivetrain.element(name)
            capacity = float(lowered.params[k, sk.F_CAP])
            if e.kind == "friction" and name.endswith(".sync"):
                number = int(name.removeprefix("gear").removesuffix(".sync"))
                self.rows.append((k, "sync", number, capacity))
            else:
                self.rows.append((k, "clutch", None, capacity))
        for start, gear in zip(man.gear_times, man.gear_values, strict=True):
            for _k, role, number, capacity in self.rows:
                if role == "sync" and number == gear and capacity <= 0.0 and start > 0.0:
                    raise ConfigurationError(
                        f"maneuver {man.name!r} shifts into gear {gear} at {start} s, but the "
                        "gearbox has no synchronizer_capacity"
                    )

    def next_update(self, t: float) -> float:
        """Return the time after ``t`` [s] at which the capacities are to be set again. [s]

        The next gear or clutch breakpoint, and every ``RAMP_STEP`` along a clutch ramp, so that
        the capacity follows the ramp within that time.
        """
        times = self.man.clutch_times
        values = self.man.clutch_values
        later = [x for x in (*self.man.gear_times, *times) if x > t + RAMP_STEP * 1e-6]
        for k in range(len(times) - 1):
            if times[k] <= t < times[k + 1] and values[k] != values[k + 1]:
                later.append(t + RAMP_STEP)
        return min(later, default=math.inf)

    def initial(self, params: NDArray) -> None:
        """Set the modes of the first instant: clutch clamped, the maneuver's gear engaged."""
        for k, role, number, _capacity in self.rows:
            engaged = role == "clutch" or number == self.man.gear
            params[k, sk.F_MODE] = 1.0 if engaged else 0.0
            params[k, sk.F_DIR] = 0.0
        self.update(params, 0.0)

    def update(self, params: NDArray, t: float) -> float:
        """Set the capacities at time ``t`` [s]; return the selected gear (0 for neutral)."""
        gear = self.man.gear_at(t)
        for k, role, number, capacity in self.rows:
            if role == "clutch":
                params[k, sk.F_CAP] = capacity * self.man.clutch_at(t)
                continue
            params[k, sk.F_LOCK] = 1.0 if number == gear else 0.0
            if number != gear:
                params[k, sk.F_CAP] = 0.0
            elif params[k, sk.F_MODE] > 0.5:
                params[k, sk.F_CAP] = math.inf  # synchronized: the dog teeth are engaged
            else:
                params[k, sk.F_CAP] = capacity
        return 0.0 if gear == "neutral" else float(gear)


def simulate(
    model,
    maneuver,
    *,
    mounts: str | None = None,
    tolerances: Tolerances = Tolerances(),
    maps=None,
    progress=None,
    friction_regularization: float | None = None,
    slip: bool = False,
    order_signals: tuple[str, ...] | None = None,
    orders: tuple[float, ...] | None = None,
    cycle_windows: bool = False,
    base_dir: Path | None = None,
) -> SimulationResult:
    """Simulate ``model`` (with its engine and controller) through a maneuver.

    A model without an engine but with a torque source runs under the source's torque instead
    (:func:`~torsionkit.nonlinear.timedomain.source_run.simulate_source`).

    The run starts in equilibrium: the quasi-static state of its first instant under the torque
    of the control unit's first decision, with the firing's periodic response laid on it
    (:mod:`~torsionkit.nonlinear.timedomain.initial_state`); the controller acts once per
    firing interval on the segment-mean crank speed: the maneuver's request table, or idle speed
    control when it asks for none (or asks for zero once fuel has resumed), fuel cut on overrun.

    Parameters
    ----------
    model : VehicleModel
        A model with a thermodynamic engine and a gearbox.
    maneuver : str or Maneuver
        A bundled maneuver name or a :class:`~torsionkit.nonlinear.timedomain.maneuvers.Maneuver`.
    mounts : {"fixed", "flexible"}, optional
        Housing mounting.
    tolerances : Tolerances
        Integrator tolerances.
    maps : ControllerMaps, optional
        Controller maps (default: built once and cached).
    progress : callable, optional
        Called with the simulated time after each firing interval.
    friction_regularization : float, optional
        None (default): every dry friction (isolator hysteresis, drags) is exact stick-slip;
        else ε of the regularized friction F·tanh(δ̇/ε) instead. [rad/s]
    slip : bool
        Model the clutch and synchronizers as stick-slip friction elements even when the
        maneuver neither shifts nor declutches (always so when it does).
    order_signals : tuple of str, optional
        Signals for the on-the-fly Fourier analysis: DOF names (their speed), element names
        (their relative angle) or ``crank`` (crank speed relative to the block); default: the
        engine and the DOF after the isolator.
    orders : tuple of float, optional
        Orders to track (default: the firing order and its double).
    cycle_windows : bool
        Track every order over windows of an engine cycle (two revolutions), so that half
        orders do not leak into the integer orders (see
        :func:`~torsionkit.nonlinear.signals.fourier.window_for`).
    base_dir : pathlib.Path, optional
        The model file's folder, where a torque source's ``torque_file`` is read from.
    """
    man = get_maneuver(maneuver)
    check_gears(man, model)
    engine = model.engine
    if engine is None and model.torque_source is not None:
        # deferred: the torque-source run builds on this module's run machinery (an import cycle)
        from torsionkit.nonlinear.timedomain.source_run import simulate_source

        return simulate_source(
            model,
            man,
            mounts=mounts,
            tolerances=tolerances,
            progress=progress,
            friction_regularization=friction_regularization,
            slip=slip,
            order_signals=order_signals,
            orders=orders,
            cycle_windows=cycle_windows,
            base_dir=base_dir,
        )
    if engine is None or engine.valves is None:
        raise ConfigurationError(
            "simulate needs a model whose engine has a thermodynamic model, or a model without "
            "an engine driven by a torque source"
        )
    maps = maps or maps_for(engine)
    emodel = EngineModel(engine)
    locked = assemble(model, man.gear, mounts)
    dt = assemble(model, man.gear, mounts, slip=True) if (slip or man.shifts) else locked
    low = lower(dt, friction_regularization=friction_regularization)
    n = low.n
    frictions = _FrictionSchedule(low, man)
    # Quasi-static first instant, under the torque of the control unit's first decision.
    ecu = maneuver_control_unit(engine, maps, man)
    first = first_instant(engine, maps, man, ecu)
    point = OperatingPoint(man.name, man.gear, man.initial_speed, first.torque, man.vehicle_speed)
    state = StaticSolver(locked).solve(point)
    q0, v0 = static_coordinates(low, state)
    ncyl = engine.cylinders
    phases = np.array(engine.phases, float)
    theta = float(low.engine_row @ q0)
    harmonics = emodel.steady_state(man.initial_speed, first.control).harmonics
    dq, dv = periodic_start(state, low, harmonics, man.initial_speed, theta)
    q0, v0 = q0 + dq, v0 + dv
    theta = float(low.engine_row @ q0)
    mass, temperature, latch, residual, controls = emodel.initial_cylinders(
        first.control, man.initial_speed, theta
    )
    y = np.concatenate([q0, v0, mass, temperature])
    ivc = (emodel.params[ek.IV_OPEN] + emodel.params[ek.IV_DUR]) % (4 * math.pi)
    evc = (emodel.params[ek.EV_OPEN] + emodel.params[ek.EV_DUR]) % (4 * math.pi)
    kernel = sk.KernelEngine(
        emodel.params,
        phases,
        controls,
        latch,
        residual,
        np.zeros(5),
        np.ones(ncyl),
        np.array(engine.friction.speed, float),
        np.array(engine.friction.torque, float),
        0.0,
        0.0,
        ivc,
        evc,
        np.array(engine.gas_scaling, float),
    )
    driver = ecu.driver
    span = 4 * math.pi / ncyl
    run = _Run(low, 400_000)
    run.tracker = _order_tracker(low, order_signals, orders, ncyl, cycle_windows)
    frictions.initial(run.params)
    set_carrier_speeds(low, run.params, v0)
    clutches = set(low.friction_rows)
    _start_dry_friction(low, run.params, v0, [k for k in low.stick_slip_rows if k not in clutches])
    no_forcing = (np.zeros(n), np.zeros(4))
    t, h = 0.0, 1e-5
    measured = float(man.initial_speed)
    interval = span / measured
    theta_target = theta + span
    status = 0
    while t < man.duration:
        vehicle = None
        if driver is not None:
            driver.target = man.vehicle_target(t)
            vehicle = float(y[n : 2 * n] @ low.road_row) * low.road[1]
        target = man.speed_target(t)
        if target is not None:
            ecu.set_idle_target(target)
        # Idle speed control when the driver asks for nothing, or for zero once fuel is back on.
        u, fuel, demand = ecu.step(measured, interval, man.request(t), vehicle_speed=vehicle)
        acc = engine.accessories
        ac_on = man.air_conditioning_on_at is not None and t >= man.air_conditioning_on_at
        segment = kernel._replace(
            demand=demand,
            extra_torque=-(acc.alternator + (acc.air_conditioning if ac_on else 0.0)),
        )
        t_start = t
        set_carrier_speeds(low, run.params, y[n : 2 * n])
        while True:  # one firing interval, in pieces where the friction capacities change
            gear = frictions.update(run.params, t)
            t_stop = min(man.duration, frictions.next_update(t))
            status, t, h = run.integrate(
                t,
                y,
                t_stop,
                theta_target,
                segment,
                *no_forcing,
                tolerances,
                h,
                request=u,
                gear=gear,
                firing=float(fuel),
            )
            if status == RunStatus.BUFFER_FULL:  # the chunk is kept; the interval goes on
                continue
            if status != RunStatus.END or t_stop >= man.duration:
                break
        if not RunStatus(status).ok or status == RunStatus.END:
            break
        if status == RunStatus.CRANK_TARGET:
            interval = t - t_start
            measured = span / interval if interval > 0 else measured
            theta_target += span
        if progress is not None:
            progress(t)
        if man.stop_speed is not None and measured >= man.stop_speed:
            break
    return run.result(status, t, with_request=True)


def python_rhs(
    lowered: LoweredDrivetrain,
    forcing_vector: NDArray | None = None,
    forcing: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0),
):
    """Return the simulator's right-hand side as f(t, y), for scipy ``solve_ivp`` and others.

    Drivetrain without engine under the prescribed torque of :func:`run_free`; y = [q, v]. An
    integrator without the stick-slip state machine needs a lowering with regularized dry
    friction (``lower(..., friction_regularization=ε)``); stick-slip rows stay in their
    initial mode.
    """
    n = lowered.n
    vec = np.zeros(n) if forcing_vector is None else np.asarray(forcing_vector, float)
    drive = np.asarray(forcing, float)
    none = sk.KernelEngine.none()
    out = np.zeros(2 * n)
    scratch = np.zeros(sk.scratch_size(n, len(lowered.kinds)))
    params = lowered.params.copy()

    plant = plant_of(lowered, params)
    prescribed = sk.Prescribed(vec, drive)

    def f(t, y):
        sk.rhs(t, y, plant, none, prescribed, out, scratch)
        return out.copy()

    return f
