"""Run a study: every analysis the study asks for, per variant, into one labelled result.

The orchestration reads like the block diagram of the toolkit:

    model → operating points → modes, Campbell (flagged crossings), FRF, linear order response
          → harmonic balance per order over speed (stability, jumps)
          → time-domain maneuvers (rattle metrics), engine torque and harmonics
          → validation against test data → targets → verdict

Simulations, the slow part, run in a process pool (``workers``); the rest runs meanwhile in the
calling process. The results are frozen result objects that carry every derived quantity a
report shows (targets and their comparison across variants, the flagged crossings' assessment by
harmonic balance, the free gears lifting off, the orbit checks' bifurcation kinds, the
isolator's path on its torsion curve); reports only read them.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pandas as pd

from torsionkit.datasets.bundled_tests import resolve_test_data
from torsionkit.datasets.readers import read_test_data
from torsionkit.nonlinear.engine.excitation import read_pressure_trace
from torsionkit.nonlinear.stops import hb_stops, simulation_stops
from torsionkit.nonlinear.timedomain.maneuvers import maneuver as get_maneuver
from torsionkit.nonlinear.timedomain.rattle import rattle_summary
from torsionkit.nonlinear.verification import TOLERANCE as VERIFICATION_TOLERANCE
from torsionkit.nonlinear.verification import orbit_departure, verify_point
from torsionkit.nonlinear.warmup import compiling, ensure_compiled, wait_for
from torsionkit.studies.study import (
    Study,
    Target,
    Variant,
    load_variant,
    resolve,
    target_elements,
)
from torsionkit.studies.workers import process_pool
from torsionkit.toolkit.assembly import assemble
from torsionkit.toolkit.describe import drivetrain_summary
from torsionkit.toolkit.display import Summary, listing, shows_summary
from torsionkit.toolkit.laws import DualMassTable, IsolatorTable
from torsionkit.toolkit.modelfile import resolve_model_path
from torsionkit.toolkit.operating_points import operating_point, solve_operating_point

RPM = math.pi / 30


@dataclass(frozen=True)
class TargetResult:
    """A target evaluated on one variant.

    Parameters
    ----------
    target : Target
        The target.
    value : float
        The metric's value (SI).
    limit : float
        Its maximum (SI).
    where : str
        Where the value was taken (speed, phase).
    passed : bool
        ``value ≤ limit``.
    spread : tuple of float, optional
        Smallest and largest value over the runs of a maneuver ensemble (SI); None for one run
        or a non-simulated metric.
    """

    target: Target
    value: float
    limit: float
    where: str
    passed: bool
    spread: tuple[float, float] | None = None

    def to_dict(self) -> dict:
        """JSON-ready: name, metric, value and limit (SI), where, verdict, spread (SI), margin."""
        return {
            "name": self.target.name,
            "metric": self.target.metric,
            "value_si": self.value,
            "limit_si": self.limit,
            "where": self.where,
            "passed": self.passed,
            "spread_si": list(self.spread) if self.spread else None,
            "margin": self.margin,
        }

    @property
    def margin(self) -> float | None:
        """How far the value lies above (> 0) or below (< 0) the limit, relative to it. [-]"""
        return self.value / self.limit - 1.0 if self.limit else None


@dataclass(frozen=True)
class FlaggedHB:
    """Harmonic balance in a speed window around flagged crossings of one operating point.

    Parameters
    ----------
    op : str
        Operating point.
    low, high : float
        The window. [rad/s]
    points : tuple
        (speed [rad/s], order, why) of the flagged crossings inside it.
    result : HBResult
        The sweep, excited by all engine orders.
    lifting : tuple of str
        Free-gear meshes whose contact margin drops below 0 somewhere in the window: there the
        drag flank would have to pull, the gear rattles and the HB does not hold for it.
    """

    op: str
    low: float
    high: float
    points: tuple
    result: object
    lifting: tuple[str, ...] = ()

    @property
    def label(self) -> str:
        """The window as ``<op> <low>-<high> rpm``."""
        return f"{self.op} {self.low / RPM:.0f}-{self.high / RPM:.0f} rpm"


@dataclass(frozen=True)
class OrbitCheck:
    """A run of Hill-unstable points of a sweep, checked by the simulator started on its orbit.

    Parameters
    ----------
    op : str
        Operating point of the sweep.
    low, high : float
        Lowest and highest speed of the run. [rad/s]
    departure : OrbitDeparture or None
        The simulator started on the unstable orbit of a single-order HB of the first excited
        order over the run; None: that HB found no unstable point there.
    kind : str or None
        The loss of stability that the multiplier of largest modulus names (``fold``,
        ``period doubling``, ``Neimark-Sacker``); None without a departure.
    """

    op: str
    low: float
    high: float
    departure: object = None
    kind: str | None = None


@dataclass(frozen=True)
class IsolatorTrajectory:
    """An isolator's path on its elastic torsion curve through a simulated maneuver.

    Parameters
    ----------
    element : str
        The isolator.
    maneuver : str
        The maneuver simulated.
    angle : numpy.ndarray
        The isolator's deflection at each output step. [rad]
    torque : numpy.ndarray
        Its elastic (hysteresis-free) torque at that deflection. [N·m]
    """

    element: str
    maneuver: str
    angle: np.ndarray
    torque: np.ndarray


@dataclass(frozen=True)
class VariantResult:
    """Everything computed for one variant (absent analyses stay empty).

    Parameters
    ----------
    variant : Variant
        The variant.
    model : VehicleModel
        Its model.
    summary : dict
        Drivetrain summary in the model's default gear (DOFs, elements, parameters in SI).
    excited_orders : tuple of float
        Orders a healthy engine of this model excites, firing order first. [-]
    operating : dict
        Operating point name → OperatingState.
    modes : dict
        Operating point name → ModalResult.
    campbell : CampbellResult or None
        Campbell diagram over the study's speed range.
    flagged : pandas.DataFrame
        Flagged Campbell crossings with the reason for each.
    frf : dict
        Operating point → (FrequencyResponse, transmissibility engine → input shaft).
    orders : dict
        Operating point → OrderResponse.
    engine : object or None
        Engine steady state at the study's engine speed and load (torque trace, harmonics).
    hb : dict
        Operating point → HBResult.
    hb_lifting : dict
        Operating point → free-gear meshes whose contact margin drops below 0 somewhere along
        that sweep (they rattle there; the HB does not hold for them).
    hb_rattle : dict
        Operating point → FreeGearRattle along that sweep (where the study asks for it).
    hb_flagged : tuple of FlaggedHB
        Harmonic balance around the flagged crossings.
    flag_assessment : tuple of dict
        Each flagged crossing with the linear and HB peaks in its window (see
        :func:`flag_assessment`: speeds in [rad/s] and [rpm] as the keys say).
    verifications : tuple
        :class:`~torsionkit.nonlinear.verification.Verification` of each flagged crossing, and
        of each harmonic-balance jump and unstable branch.
    hb_checks : tuple
        (op, speed [rad/s], order, why) of the jumps and unstable branches verified.
    orbit_checks : tuple of OrbitCheck
        Each run of Hill-unstable points, started on its orbit in the simulator.
    simulations : dict
        Maneuver name → SimulationResult.
    rattle : dict
        Maneuver name → element → rattle summary (impacts, rattle index per phase), the mean
        over the maneuver's ensemble, with ``runs`` and the ``rattle_index_min``/``_max``.
    ensembles : dict
        Maneuver name → the rattle summary of every run of its ensemble.
    isolator_trajectory : IsolatorTrajectory or None
        The isolator on its elastic curve through the first simulated maneuver.
    validations : tuple
        ValidationResult per validation entry of this variant.
    targets : tuple of TargetResult
        Targets evaluated.
    hb_stops : dict
        Sweep label (the operating point, or the flagged window) → element with stops →
        :class:`~torsionkit.nonlinear.stops.StopFractions` along that sweep.
    stop_impacts : dict
        Maneuver name → element with stops → :class:`~torsionkit.nonlinear.stops.StopImpacts`
        in the maneuver's first run.
    timings : dict
        Wall time per analysis. [s]
    """

    variant: Variant
    model: object
    summary: dict = field(default_factory=dict)
    excited_orders: tuple[float, ...] = ()
    operating: dict = field(default_factory=dict)
    modes: dict = field(default_factory=dict)
    campbell: object = None
    flagged: pd.DataFrame = field(default_factory=pd.DataFrame)
    frf: dict = field(default_factory=dict)
    orders: dict = field(default_factory=dict)
    engine: object = None
    hb: dict = field(default_factory=dict)
    hb_lifting: dict = field(default_factory=dict)
    hb_rattle: dict = field(default_factory=dict)
    hb_flagged: tuple[FlaggedHB, ...] = ()
    flag_assessment: tuple[dict, ...] = ()
    verifications: tuple = ()
    hb_checks: tuple = ()
    orbit_checks: tuple[OrbitCheck, ...] = ()
    simulations: dict = field(default_factory=dict)
    rattle: dict = field(default_factory=dict)
    ensembles: dict = field(default_factory=dict)
    isolator_trajectory: IsolatorTrajectory | None = None
    validations: tuple = ()
    targets: tuple[TargetResult, ...] = ()
    hb_stops: dict = field(default_factory=dict)
    stop_impacts: dict = field(default_factory=dict)
    timings: dict = field(default_factory=dict)

    @property
    def passed(self) -> bool:
        """True when every target of this variant is met."""
        return all(t.passed for t in self.targets)

    def stop_findings(self) -> list[dict]:
        """Every sweep and run in which an element reaches its stops (a finding of the screen).

        Each: ``analysis`` (``harmonic balance`` or ``simulation``), ``where`` (the sweep's
        label or the maneuver), ``element`` and the summary of
        :meth:`~torsionkit.nonlinear.stops.StopFractions.to_dict` or
        :meth:`~torsionkit.nonlinear.stops.StopImpacts.to_dict` (angles [deg], speeds [rpm],
        torques [N·m], times [s]).
        """
        out = []
        for analysis, table in (
            ("harmonic balance", self.hb_stops),
            ("simulation", self.stop_impacts),
        ):
            for where, elements in table.items():
                for name, stops in elements.items():
                    if stops.reached:
                        summary = stops.to_dict()
                        summary.pop("fraction_per_point", None)
                        out.append(
                            {"analysis": analysis, "where": where, "element": name, **summary}
                        )
        return out

    def to_dict(self) -> dict:
        """JSON-ready verdict: targets, flagged crossings, validations and verifications.

        Also the flagged crossings' HB assessment, the operating points and the engine's brake
        torque and IMEP. Speeds in [rpm] and SI values as the keys say; the free gears' rattle
        by HB per operating point is :meth:`FreeGearRattle.summary` (rattle index in [W]).
        """
        return {
            "name": self.variant.name,
            "model": self.model.name,
            "passed": self.passed,
            "targets": [t.to_dict() for t in self.targets],
            "flagged": [
                {
                    "gear": str(r.gear),
                    "condition": r.condition,
                    "order": float(r.order),
                    "rpm": float(r.rpm),
                    "frequency_hz": float(r.frequency_hz),
                    "why": r.why,
                }
                for r in self.flagged.itertuples()
            ],
            "flagged_harmonic_balance": [dict(a) for a in self.flag_assessment],
            "stop_contact": {
                "reached": self.stop_findings(),
                "harmonic_balance": {
                    where: {n: s.to_dict() for n, s in elements.items()}
                    for where, elements in self.hb_stops.items()
                },
                "simulations": {
                    where: {n: s.to_dict() for n, s in elements.items()}
                    for where, elements in self.stop_impacts.items()
                },
            },
            "free_gear_rattle_by_hb": {op: fr.summary() for op, fr in self.hb_rattle.items()},
            "validations": [
                {
                    "test": Path(val.test).name,
                    "passed": val.passed,
                    "metrics": len(val.metrics),
                    "metrics_passed": sum(bool(m.passed) for m in val.metrics),
                    "notes": list(val.notes),
                }
                for val in self.validations
            ],
            "verifications": [
                {
                    "op": ver.op,
                    "rpm": float(ver.speed / RPM),
                    "order": float(ver.order),
                    "dof": dof,
                    "hb_rad_s": float(ver.hb_amplitude[k]),
                    "td_rad_s": float(ver.td_amplitude[k]),
                    "difference": float(ver.difference[k]),
                    "stable": None if ver.stable is None else bool(ver.stable),
                    "confirmed": bool(ver.confirmed()[k]),
                }
                for ver in self.verifications
                for k, dof in enumerate(ver.dofs)
            ],
            "operating_points": {
                name: {
                    "gear": str(state.point.gear),
                    "rpm": float(state.point.engine_speed / RPM),
                    "engine_torque_nm": float(state.engine_torque),
                }
                for name, state in self.operating.items()
            },
            "engine": None
            if self.engine is None
            else {
                "brake_torque_nm": float(self.engine.brake_torque),
                "mean_imep_pa": float(self.engine.mean_imep),
            },
        }


@shows_summary
@dataclass(frozen=True)
class StudyResult:
    """The result of :func:`run_study`.

    Parameters
    ----------
    study : Study
        The study.
    folder : Path
        The study file's folder.
    variants : tuple of VariantResult
        Per variant.
    wall_time : float
        Total wall time. [s]
    comparison : tuple of dict
        Each target's value per variant (SI) and its change against the first variant [-]
        (see :func:`compare_targets`); empty for one variant.
    """

    study: Study
    folder: Path
    variants: tuple[VariantResult, ...]
    wall_time: float = 0.0
    comparison: tuple[dict, ...] = ()

    def overview(self) -> Summary:
        """Return the verdict per variant and target."""
        rows = [("verdict", "all targets met" if self.passed else "targets missed")]
        for v in self.variants:
            missed = [t.target.name for t in v.targets if not t.passed]
            rows.append(
                (
                    v.variant.name,
                    f"{len(v.targets) - len(missed)} of {len(v.targets)} targets met"
                    + (f" (missed: {listing(missed, 3)})" if missed else ""),
                )
            )
        stops = [
            f"{v.variant.name} {f['element']} ({f['analysis']}, {f['where']})"
            for v in self.variants
            for f in v.stop_findings()
        ]
        if stops:
            rows.append(("stop contact", listing(stops, 3)))
        rows.append(("wall time", f"{self.wall_time:.3g} s"))
        return Summary(f"Study {self.study.name}", rows, self.to_dataframe())

    @property
    def passed(self) -> bool:
        """True when every variant meets every target."""
        return all(v.passed for v in self.variants)

    def to_dataframe(self) -> pd.DataFrame:
        """One row per variant and target: the metric, its value and limit (SI), pass/fail."""
        rows = [
            {
                "variant": v.variant.name,
                "target": t.target.name,
                "metric": t.target.metric,
                "value_si": t.value,
                "limit_si": t.limit,
                "where": t.where,
                "passed": t.passed,
            }
            for v in self.variants
            for t in v.targets
        ]
        columns = ["variant", "target", "metric", "value_si", "limit_si", "where", "passed"]
        return pd.DataFrame(rows, columns=columns)

    def to_dict(self) -> dict:
        """JSON-ready summary: verdict per variant and target, flagged list, design comparison.

        ``settings`` holds what the report's prose quotes: the study and the verification
        tolerance.
        """
        return {
            "study": self.study.name,
            "passed": self.passed,
            "variants": [v.to_dict() for v in self.variants],
            "comparison": [dict(c) for c in self.comparison],
            "settings": {
                "verification_tolerance": VERIFICATION_TOLERANCE,
                "study": self.study.model_dump(mode="json"),
            },
        }


def _timed(timings: dict, key: str):
    class _T:
        def __enter__(self):
            self.t = time.perf_counter()

        def __exit__(self, *exc):
            timings[key] = timings.get(key, 0.0) + time.perf_counter() - self.t

    return _T()


def _job_model(variant: Variant, folder: Path) -> tuple:
    """How a worker reads a variant's model: (reference, overrides, name)."""
    return (resolve(variant.model, folder), dict(variant.overrides), variant.name)


def _simulate_job(model_ref: tuple, maneuver_ref: str, duration, mounts, start=None, track=()):
    """Worker: simulate one variant through one maneuver (top level: picklable).

    ``track``: (signals, orders) followed by the run's order tracking besides its default ones
    (the engine and the DOF after the isolator at the firing order and its double), for a
    validation that compares this run.
    """
    # deferred: the simulator's kernels are numba-compiled
    from torsionkit.nonlinear.timedomain.simulation import simulate

    wait_for("simulator")  # a warm-up compiling the kernels: theirs, once for all
    man = get_maneuver(maneuver_ref)
    if duration is not None:
        man = dataclasses.replace(man, duration=min(duration, man.duration))
    if start is not None:
        man = dataclasses.replace(man, initial_speed=start)
    model = load_variant(*model_ref)
    signals = orders = None
    if track:
        signals, orders = _tracked(model, man.gear, mounts, *track)
    t0 = time.perf_counter()
    result = simulate(model, man, mounts=mounts, order_signals=signals, orders=orders)
    return result, rattle_summary(result, man), time.perf_counter() - t0


def _tracked(model, gear, mounts, signals, orders) -> tuple[tuple, tuple]:
    """Return the simulator's default order signals and orders, then ``signals``, ``orders``."""
    after = [e.downstream for e in assemble(model, gear, mounts).elements if e.kind == "isolator"]
    base = ("crank", *after[:1])
    cylinders = model.engine.cylinders if model.engine is not None else 0
    firing = (cylinders / 2, float(cylinders)) if cylinders else ()
    return (
        tuple(dict.fromkeys((*base, *signals))),
        tuple(dict.fromkeys((*firing, *(float(k) for k in orders)))),
    )


def _validation_plan(study: Study, folder: Path) -> list[tuple]:
    """(spec, test data, maneuver or None) per validation entry, in the study's order.

    The maneuver names the study maneuver whose first run a validation against a time history
    compares: the test's maneuver, run in full from its own start (the settings the validation
    simulates with itself); None: the validation simulates, if at all, for itself.
    """
    # deferred: validation loads scipy.signal and scipy.integrate (seconds), for test data only
    from torsionkit.datasets.validation import time_history_maneuver

    plan = []
    for spec in study.validation:
        data = read_test_data(resolve_test_data(resolve(spec.test, folder)))
        chosen = None
        if data.kind == "time-history" and data.metadata.get("maneuver"):
            ref = time_history_maneuver(data)
            for m in study.maneuver:
                full = m.duration is None or m.duration >= get_maneuver(ref).duration
                if resolve(m.name, folder) == ref and not m.start_speeds and full:
                    chosen = m.name
                    break
        plan.append((spec, data, chosen))
    return plan


def _reused_runs(plan: list[tuple]) -> dict[tuple[str, str], tuple]:
    """(variant, maneuver) → (signals, orders) its first run tracks for the plan's validations."""
    # deferred: validation loads scipy.signal and scipy.integrate (seconds), for test data only
    from torsionkit.datasets.validation import time_history_signals

    runs: dict[tuple[str, str], tuple] = {}
    for spec, data, chosen in plan:
        if chosen is None:
            continue
        signals, orders = runs.get((spec.variant, chosen), ((), ()))
        runs[(spec.variant, chosen)] = (
            tuple(dict.fromkeys((*signals, *time_history_signals(data)))),
            tuple(dict.fromkeys((*orders, *(float(k) for k in spec.orders or (2.0, 4.0))))),
        )
    return runs


def _needs_rattle(job: tuple) -> bool:
    """Return whether a job (function, arguments) follows the free gears' rattle."""
    fn, args = job
    return fn is _hb_job and len(args) > 8 and args[8] != "off"


def _hb_job(
    model_ref: tuple,
    op: str,
    mounts: str | None,
    harmonics: int,
    points: int,
    stability: bool,
    lo,
    hi,
    rattle: str = "off",
    rattle_periods: int = 60,
    rattle_precision: float = 0.03,
):
    """Worker: one harmonic-balance sweep of one variant (top level: picklable).

    ``mounts`` overrides the point's mounting (None: the point's, else the model's). Returns
    the sweep, its wall time and the free gears lifting off along it (see
    :func:`free_gears_lifting`), and with ``rattle`` (a coupling) the free gears' rattle along
    it and its wall time: ``(result, wall, lifting, (rattle_result, rattle_wall))``.
    """
    # deferred: the harmonic balance's laws are numba-compiled
    from torsionkit.nonlinear.harmonic.drivetrain import DrivetrainHB
    from torsionkit.nonlinear.harmonic.free_gears import free_gear_rattle

    wait_for("harmonic")
    t0 = time.perf_counter()
    hb = DrivetrainHB(
        load_variant(*model_ref), operating_point(op), harmonics=harmonics, mounts=mounts
    )
    result = hb.sweep(lo, hi, points=points, stability=stability)
    wall = time.perf_counter() - t0
    lifting = free_gears_lifting(result)
    if rattle == "off":
        return result, wall, lifting, None
    wait_for("rattle")
    free = free_gear_rattle(
        result, coupling=rattle, sample=rattle_periods, precision=rattle_precision
    )
    return result, wall, lifting, (free, free.wall_time)


def free_gears_lifting(hb_result) -> tuple[str, ...]:
    """Free-gear meshes of a sweep whose contact margin drops below 0 at some point. [-]

    There the drag flank would have to pull: the gear lifts off and rattles, and the harmonic
    balance's treatment of it does not hold (the simulator's rattle metrics apply).
    """
    return tuple(n for n in hb_result.free_gear_meshes if (hb_result.free_gear_margin(n) < 0).any())


def _orbit_job(model_ref: tuple, op: str, order: float, low: float, high: float):
    """Worker: start the simulator on the unstable orbit of a single-order HB in [low, high].

    Returns ``(OrbitCheck, wall time [s])``.
    """
    # deferred: the harmonic balance's laws are numba-compiled
    from torsionkit.nonlinear.harmonic.drivetrain import DrivetrainHB
    from torsionkit.nonlinear.harmonic.stability import bifurcation_kind

    wait_for("harmonic", "simulator")
    t0 = time.perf_counter()
    hb = DrivetrainHB(
        load_variant(*model_ref),
        operating_point(op),
        harmonics=16,
        orders=(order,),
        structural="viscous",
    )
    result = hb.sweep(0.97 * low, 1.03 * high, points=40)
    unstable = [k for k, s in enumerate(result.stable) if s is False]
    if not unstable:
        return OrbitCheck(op, low, high), time.perf_counter() - t0
    middle = 0.5 * (low + high)
    k = min(unstable, key=lambda i: abs(result.speeds[i] - middle))
    departure = orbit_departure(result, k, duration=3.0)
    kind = bifurcation_kind(np.array([departure.multiplier]))
    return OrbitCheck(op, low, high, departure, kind), time.perf_counter() - t0


def _verify_job(model_ref: tuple, op: str, speed: float, order: float, mounts: str | None = None):
    """Worker: time-domain verification of one flagged point (top level: picklable).

    ``mounts`` overrides the point's mounting (None: the point's, else the model's).
    """
    wait_for("harmonic", "simulator")
    t0 = time.perf_counter()
    model = load_variant(*model_ref)
    return verify_point(model, op, speed, order, mounts=mounts), time.perf_counter() - t0


def flagged_points(study: Study, flagged: pd.DataFrame) -> list[tuple[str, float, float]]:
    """(operating point, speed [rad/s], order) to verify per flagged crossing.

    A crossing in gear g under drive (coast) is verified at the study's operating point in gear
    g with positive (negative) engine torque; crossings without one are not verified.
    """
    out = []
    for r in flagged.itertuples():
        for name in study.operating_points:
            point = operating_point(name)
            sign = 1 if r.condition == "drive" else -1
            if str(point.gear) == str(r.gear) and point.engine_torque * sign > 0:
                key = (name, float(r.rpm) * RPM, float(r.order))
                if key not in out:
                    out.append(key)
                break
    return out


def flag_windows(
    points: list[tuple[str, float, float, str]], window: float, lo: float, hi: float
) -> list[tuple[str, float, float, tuple]]:
    """Speed windows for harmonic balance around flagged points, merged per operating point.

    Parameters
    ----------
    points : list
        (op, speed [rad/s], order, why) of the flagged crossings.
    window : float
        Half width of each window as a fraction of its speed. [-]
    lo, hi : float
        The study's speed range; windows are clipped to it. [rad/s]

    Returns
    -------
    list of (op, low, high, ((speed, order, why), ...)), by operating point then speed.
    """
    out = []
    for op in dict.fromkeys(p[0] for p in points):
        mine = sorted((p for p in points if p[0] == op), key=lambda p: p[1])
        merged: list[list] = []
        for _, speed, order, why in mine:
            a, b = max(lo, speed * (1 - window)), min(hi, speed * (1 + window))
            if merged and a <= merged[-1][1]:
                merged[-1][1] = max(merged[-1][1], b)
                merged[-1][2].append((speed, order, why))
            else:
                merged.append([a, b, [(speed, order, why)]])
        out.extend((op, a, b, tuple(inside)) for a, b, inside in merged)
    return out


def flag_assessment(r: VariantResult, dof: str = "input_shaft") -> list[dict]:
    """Each flagged crossing once the nonlinearities are in: linear and HB peaks in its window.

    The linear peak is the order response at the crossing's operating point; the HB peak is
    the same order of the window's harmonic balance (all orders exciting, isolator knees and
    hysteresis, loaded contacts). ``ratio`` is HB over linear (0-peak speed of ``dof``);
    ``hb_peak_at_edge`` says the HB response has no peak inside the window (the resonance is
    detuned out of it or damped away, e.g. an isolator held by its friction).

    Parameters
    ----------
    r : VariantResult
        The variant, read for its ``hb_flagged`` windows and linear ``orders``.
    dof : str
        The DOF whose speed is compared.

    Returns
    -------
    list of dict
        Per flagged crossing: ``op``, ``order`` [-], ``rpm`` (the crossing) [rpm], ``why``,
        ``window_rpm`` (low, high) [rpm], ``dof``, ``hb_peak_rad_s`` [rad/s], ``hb_peak_rpm``
        [rpm], ``hb_peak_at_edge``, ``linear_peak_rad_s`` [rad/s], ``ratio`` [-],
        ``unstable_points`` in the window and ``jumps_rpm`` of its sweep [rpm]; a peak not
        found is None.
    """
    out = []
    for w in r.hb_flagged:
        speeds = np.asarray(w.result.speeds)
        inside = (speeds >= w.low * (1 - 1e-9)) & (speeds <= w.high * (1 + 1e-9))
        stable = [s for s, x in zip(w.result.stable, inside, strict=True) if x and s is not None]
        for speed, order, why in w.points:
            row = {
                "op": w.op,
                "order": float(order),
                "rpm": speed / RPM,
                "why": why,
                "window_rpm": [w.low / RPM, w.high / RPM],
                "dof": dof,
                "hb_peak_rad_s": None,
                "hb_peak_rpm": None,
                "hb_peak_at_edge": None,
                "linear_peak_rad_s": None,
                "ratio": None,
                "unstable_points": sum(1 for x in stable if not x),
                "jumps_rpm": [j / RPM for j in w.result.jump_speeds],
            }
            if inside.any():
                amp = np.asarray(w.result.dof_speed(dof, order))[inside]
                k = int(np.nanargmax(amp))
                row["hb_peak_rad_s"] = float(amp[k])
                row["hb_peak_rpm"] = float(speeds[inside][k] / RPM)
                row["hb_peak_at_edge"] = k in (0, amp.size - 1)  # no resonance peak inside
            response = r.orders.get(w.op)
            if response is not None and dof in response.outputs:
                lin_speeds = np.asarray(response.speeds)
                lin_inside = (lin_speeds >= w.low) & (lin_speeds <= w.high)
                if lin_inside.any():
                    lin = np.asarray(response.amplitude(dof, order))[lin_inside]
                    row["linear_peak_rad_s"] = float(np.nanmax(lin))
            if row["hb_peak_rad_s"] is not None and row["linear_peak_rad_s"]:
                row["ratio"] = row["hb_peak_rad_s"] / row["linear_peak_rad_s"]
            out.append(row)
    return out


def ensemble_rattle(members: list[dict]) -> dict:
    """Mean rattle summary over the runs of an ensemble, with the spread of the rattle index."""
    out = {}
    for element in members[0]:
        rows = [m[element] for m in members if element in m]
        phases = rows[0]["rattle_index_by_phase"]
        index = [r["rattle_index"] for r in rows]
        out[element] = {
            "runs": len(rows),
            "impacts": float(np.mean([r["impacts"] for r in rows])),
            "duration_s": float(np.mean([r["duration_s"] for r in rows])),
            "rattle_index": float(np.mean(index)),
            "rattle_index_min": float(np.min(index)),
            "rattle_index_max": float(np.max(index)),
            "rattle_index_by_phase": {
                p: float(np.mean([r["rattle_index_by_phase"].get(p, 0.0) for r in rows]))
                for p in phases
            },
            "mean_impact_speed_rad_s": float(np.mean([r["mean_impact_speed_rad_s"] for r in rows])),
            "equivalent_inertia_kgm2": rows[0]["equivalent_inertia_kgm2"],
        }
    return out


def hb_points(hb_results: dict, order: float, spacing: float = 50 * RPM) -> list:
    """Return (op, speed [rad/s], order, why) to verify in time for harmonic-balance sweeps.

    Every jump (turning point) and the first point of every run of unstable points; points
    closer than ``spacing`` [rad/s] to one already listed are skipped.
    """
    out = []
    for op, hb in hb_results.items():
        speeds = np.asarray(hb.speeds)
        stable = [s is not False for s in hb.stable]
        candidates = [(float(j), "jump (turning point)") for j in hb.jump_speeds]
        for k, ok in enumerate(stable):
            if not ok and (k == 0 or stable[k - 1]):
                candidates.append((float(speeds[k]), "unstable branch (Hill)"))
        for speed, why in candidates:
            if all(abs(speed - s) >= spacing for o, s, _, _ in out if o == op):
                out.append((op, speed, order, why))
    return out


def unstable_runs(hb_result) -> list[tuple[float, float]]:
    """(lowest, highest speed) [rad/s] of each run of Hill-unstable points of a sweep."""
    speeds = np.asarray(hb_result.speeds)
    runs, current = [], []
    for speed, stable in zip(speeds, hb_result.stable, strict=True):
        if stable is False:
            current.append(float(speed))
        elif current:
            runs.append((min(current), max(current)))
            current = []
    if current:
        runs.append((min(current), max(current)))
    return runs


def excited_orders(model, top: float = 12.0) -> np.ndarray:
    """Orders a healthy engine excites: multiples of half the cylinder count. [-]"""
    cylinders = model.engine.cylinders if model.engine is not None else 2
    step = cylinders / 2
    return np.arange(step, top + 1e-9, step)


def isolator_trajectory(model, simulations: dict) -> IsolatorTrajectory | None:
    """Follow the model's first isolator or dual-mass flywheel on its elastic curve.

    Parameters
    ----------
    model : VehicleModel
        The model simulated.
    simulations : dict
        Maneuver name → SimulationResult, in the study's order.

    Returns
    -------
    IsolatorTrajectory or None
        None without an isolator or a simulation.
    """
    kinds = {"isolator": IsolatorTable, "dual_mass_flywheel": DualMassTable}
    iso = next((c for c in model.components if getattr(c, "type", "") in kinds), None)
    if iso is None or not simulations:
        return None
    maneuver, sim = next(iter(simulations.items()))
    angle = np.asarray(sim.element_angle(iso.name))
    torque = kinds[iso.type].from_component(iso).elastic_torque(angle)
    return IsolatorTrajectory(iso.name, maneuver, angle, torque)


def flag_crossings(model, crossings: pd.DataFrame, lo: float, hi: float, threshold: float):
    """Return the Campbell crossings to verify: excited orders amplifying ≥ ``threshold``.

    Only crossings from engine speed ``lo`` to ``hi`` [rad/s] count.
    """
    if crossings is None or crossings.empty:
        return pd.DataFrame()
    orders = excited_orders(model)
    table = crossings.copy()
    inside = (table["rpm"] * RPM >= lo) & (table["rpm"] * RPM <= hi)
    excited = table["order"].apply(lambda k: bool(np.any(np.isclose(orders, k))))
    strong = table["amplification"].fillna(0.0) >= threshold
    flagged = table[inside & excited & strong].copy()
    flagged["why"] = [
        f"order {r.order:g} meets mode {int(r.mode)} ({r.label}, {r.frequency_hz:.1f} Hz, "
        f"ζ = {r.damping_ratio:.3f}) at {r.rpm:.0f} rpm in gear {r.gear} {r.condition}; "
        f"amplification {r.amplification:.1f} at {r.amplification_dof} ≥ {threshold:g}"
        for r in flagged.itertuples()
    ]
    return flagged.reset_index(drop=True)


def _order_output(output: str) -> str:
    """Order-response output of a target's ``<name>.<quantity>``."""
    name, _, quantity = output.rpartition(".")
    return name if quantity in ("speed", "torque") else output


def evaluate_target(target: Target, result: VariantResult, folder: Path) -> TargetResult:
    """Evaluate ``target`` on a variant's results (computing a linear order response if needed)."""
    limit = target.limit()
    if target.metric == "order_amplitude":
        name = _order_output(target.output)
        if target.analysis == "harmonic_balance":
            hb = result.hb.get(target.op)
            if hb is None:
                raise ValueError(f"target {target.name!r}: no harmonic balance at {target.op}")
            quantity = target.output.rpartition(".")[2]
            amp = (
                hb.dof_speed(name, target.order)
                if quantity == "speed"
                else hb.element_torque(name, target.order)
            )
            speeds = hb.speeds
        else:
            response = result.orders.get(target.op)
            if response is None or name not in response.outputs:
                raise ValueError(f"target {target.name!r}: no order response at {target.op}")
            amp = response.amplitude(name, target.order)
            speeds = response.speeds
        k = int(np.nanargmax(amp))
        value = float(amp[k])
        where = f"{speeds[k] / RPM:.0f} rpm ({target.op}, {target.analysis})"
    else:
        elements = result.rattle.get(target.maneuver, {})
        value, where = _simulated_metric(target, elements)
        members = result.ensembles.get(target.maneuver, [])
        if len(members) > 1:
            each = [_simulated_metric(target, m)[0] for m in members]
            return TargetResult(target, value, limit, where, value <= limit, (min(each), max(each)))
    return TargetResult(target, value, limit, where, value <= limit)


def compare_targets(variants: list) -> list[dict]:
    """Each target's value per variant and its change against the first variant.

    For a target taken on a maneuver ensemble, ``separated`` tells whether the ranges over the
    runs of the first variant and the other do not overlap (a change larger than the run-to-run
    scatter); None without ensembles. ``single_run`` is True for a simulated target that some
    variant took from one run: its change has no spread to be judged against.

    Returns
    -------
    list of dict
        Per target: ``target``, ``baseline`` (the first variant's name), ``single_run`` and
        ``variants``, each with ``name``, ``value_si`` (SI), ``spread_si`` (SI, or None),
        ``change`` against the baseline [-] and ``separated``; empty for fewer than two
        variants.
    """
    if len(variants) < 2:
        return []
    base = variants[0]
    out = []
    for k, t in enumerate(base.targets):
        simulated = t.target.maneuver is not None
        row = {
            "target": t.target.name,
            "baseline": base.variant.name,
            "single_run": simulated and any(v.targets[k].spread is None for v in variants),
            "variants": [],
        }
        for v in variants:
            other = v.targets[k]
            separated = None
            if v is not base and t.spread is not None and other.spread is not None:
                separated = other.spread[1] < t.spread[0] or other.spread[0] > t.spread[1]
            row["variants"].append(
                {
                    "name": v.variant.name,
                    "value_si": other.value,
                    "spread_si": list(other.spread) if other.spread else None,
                    "change": (other.value / t.value - 1.0) if t.value else None,
                    "separated": separated,
                }
            )
        out.append(row)
    return out


def _simulated_metric(target: Target, elements: dict) -> tuple[float, str]:
    """Evaluate a rattle or impact-rate target on one rattle summary (a run or a mean)."""
    names = target_elements(target.element, list(elements))
    if not names:
        raise ValueError(f"target {target.name!r}: no simulation of {target.maneuver}")
    runs = elements[names[0]].get("runs", 1)
    ensemble = f", mean of {runs} runs" if runs > 1 else ""
    if target.metric == "impacts_per_second":
        value = sum(elements[n]["impacts"] / elements[n]["duration_s"] for n in names)
        where = f"{target.maneuver}, whole run{ensemble}"
    elif target.phase is not None:
        phases = [elements[n]["rattle_index_by_phase"] for n in names]
        if target.phase not in phases[0]:  # a shortened run (--fast) ends before it
            value = 0.0
            where = f"{target.maneuver}: phase '{target.phase}' not reached in this run"
        else:
            value = sum(p[target.phase] for p in phases)
            where = f"{target.maneuver}, phase '{target.phase}'{ensemble}"
    else:
        worst = {
            n: max(elements[n]["rattle_index_by_phase"].items(), key=lambda kv: kv[1])
            for n in names
        }
        value = sum(v for _, v in worst.values())
        phases = sorted({p for p, _ in worst.values()})
        where = f"{target.maneuver}, worst phase ({', '.join(phases)}){ensemble}"
    if len(names) > 1:
        where += f"; sum over {len(names)} elements ({target.element})"
    return value, where


def run_study(study: Study, folder: Path, workers: int = 2, progress=None) -> StudyResult:
    """Run every analysis of ``study`` for every variant (see the module docstring).

    Parameters
    ----------
    study : Study
        The study (from :func:`~torsionkit.studies.study.read_study`).
    folder : Path
        Folder of the study file (relative references).
    workers : int
        Processes for the simulations (1: in this process). [-]
    progress : callable, optional
        Called with a short text as each analysis finishes.
    """
    say = progress or (lambda text: None)
    start = time.perf_counter()
    if workers > 1 and (study.harmonic_balance or study.maneuver):  # jobs for a process pool
        ensure_compiled(say, wait=False)  # kernels not yet compiled: once, for all processes
        wait_for("base")  # the laws' and the engine's, which checking the variants calls
    results = []
    for v in study.variant:
        ref = resolve(v.model, folder)
        results.append(_draft(v, load_variant(ref, v.overrides, v.name)))
    lo, hi = study.speed_range
    plan = _validation_plan(study, folder)
    reused = _reused_runs(plan)  # the maneuver jobs' runs that validations compare
    jobs: dict[tuple, tuple] = {}
    for r in results:  # the slow analyses, longest first, as jobs
        ref = _job_model(r.variant, folder)
        for h in study.harmonic_balance:
            args = (
                ref,
                h.op,
                study.mounts,
                h.harmonics,
                h.points,
                h.stability,
                lo,
                hi,
                h.free_gear_rattle,
                h.rattle_periods,
                h.rattle_precision,
            )
            jobs[(r.variant.name, "hb", h.op)] = (_hb_job, args)
        for m in study.maneuver:
            for k, initial in enumerate(m.start_speeds or (None,)):
                args = (ref, resolve(m.name, folder), m.duration, study.mounts, initial)
                if k == 0 and (r.variant.name, m.name) in reused:
                    args += (reused[(r.variant.name, m.name)],)
                jobs[(r.variant.name, "simulate", (m.name, k))] = (_simulate_job, args)
    pool = process_pool(workers, say) if workers > 1 and jobs else None
    queue = list(jobs)  # results are taken in the jobs' order, whatever the order they run in
    if pool and compiling("rattle"):  # sweeps with free-gear rattle last: no worker waits long
        queue.sort(key=lambda key: _needs_rattle(jobs[key]))
    harmonics: dict = {}  # variants of one engine share its harmonics per speed and torque
    try:
        futures = {key: pool.submit(jobs[key][0], *jobs[key][1]) for key in queue} if pool else {}
        for r in results:
            base = resolve_model_path(resolve(r.variant.model, folder)).parent
            _linear(study, r, base, say, harmonics)
            _engine(study, r, folder, say)
            ref = _job_model(r.variant, folder)
            fhb = study.flagged_harmonic_balance
            if fhb.enabled:
                for op, a, b, inside in flag_windows(
                    _flag_reasons(study, r.flagged), fhb.window, lo, hi
                ):
                    key = (r.variant.name, "hb-flag", (op, a, b, inside))
                    args = (ref, op, study.mounts, fhb.harmonics, fhb.points, fhb.stability, a, b)
                    jobs[key] = (_hb_job, args)
                    if pool:
                        futures[key] = pool.submit(_hb_job, *args)
            if study.verify_flagged:
                for op, speed, order in flagged_points(study, r.flagged):
                    key = (r.variant.name, "verify", (op, speed, order))
                    args = (ref, op, speed, order, study.mounts)
                    jobs[key] = (_verify_job, args)
                    if pool:
                        futures[key] = pool.submit(_verify_job, *args)
        for r in results:  # while the workers run: those that need no maneuver job's run
            _validations(study, plan, r, folder, say)
        for key, (fn, args) in jobs.items():
            name, what, which = key
            r = next(x for x in results if x.variant.name == name)
            out = futures[key].result() if pool else fn(*args)
            if what == "hb":
                r.hb[which], wall, r.hb_lifting[which], rattle = out
                r.timings[f"harmonic balance {which}"] = wall
                if rattle is not None:
                    r.hb_rattle[which], r.timings[f"free-gear rattle by HB {which}"] = rattle
                if study.verify_flagged:  # jumps and unstable branches: verified in time too
                    _verify_hb(r, which, r.hb[which], folder, pool, study.mounts)
            elif what == "hb-flag":
                op, a, b, inside = which
                hb_result, wall, lifting, _ = out
                r.hb_flagged.append(FlaggedHB(op, a, b, inside, hb_result, lifting))
                key_t = "harmonic balance at flagged crossings"
                r.timings[key_t] = r.timings.get(key_t, 0.0) + wall
                if study.verify_flagged:
                    _verify_hb(r, op, hb_result, folder, pool, study.mounts)
            elif what == "verify":
                verification, wall = out
                r.verifications.append(verification)
                r.timings["time-domain verification"] = (
                    r.timings.get("time-domain verification", 0.0) + wall
                )
            else:
                name_m, member = which
                sim, rattle, wall = out
                if member == 0:
                    r.simulations[name_m] = sim
                    if (name, name_m) in reused:
                        _validations(study, plan, r, folder, say, (name_m, sim))
                r.ensembles.setdefault(name_m, []).append(rattle)
                r.timings[f"simulate {name_m}"] = r.timings.get(f"simulate {name_m}", 0.0) + wall
            if what == "verify":
                label = f"{which[0]} {which[1] / RPM:.0f} rpm order {which[2]:g}"
            elif what == "hb-flag":
                label = f"{which[0]} {which[1] / RPM:.0f}-{which[2] / RPM:.0f} rpm"
            elif what == "simulate":
                label = f"{which[0]} (run {which[1] + 1})"
            else:
                label = which
            say(f"{name}: {what} {label} in {wall:.1f} s")
    finally:
        if pool is not None:
            pool.shutdown()
    variants = tuple(_finished(study, r, folder) for r in results)
    return StudyResult(
        study, folder, variants, time.perf_counter() - start, tuple(compare_targets(variants))
    )


def _draft(variant: Variant, model) -> SimpleNamespace:
    """Start a variant's results: the fields of VariantResult, sequences as lists to fill."""
    draft = SimpleNamespace(variant=variant, model=model)
    for f in dataclasses.fields(VariantResult):
        if f.name in ("variant", "model"):
            continue
        value = f.default_factory() if f.default_factory is not dataclasses.MISSING else f.default
        setattr(draft, f.name, list(value) if isinstance(value, tuple) else value)
    draft.excited_orders = tuple(float(k) for k in excited_orders(model))
    return draft


def _finished(study: Study, draft: SimpleNamespace, folder: Path) -> VariantResult:
    """Freeze a variant's results once its analyses are in; add ensembles, targets, flags."""
    draft.rattle = {name: ensemble_rattle(members) for name, members in draft.ensembles.items()}
    draft.isolator_trajectory = isolator_trajectory(draft.model, draft.simulations)
    draft.hb_stops = {op: hb_stops(hb) for op, hb in draft.hb.items()}
    for w in draft.hb_flagged:
        draft.hb_stops[w.label] = hb_stops(w.result)
    draft.stop_impacts = {name: simulation_stops(sim) for name, sim in draft.simulations.items()}
    result = VariantResult(
        **{k: tuple(v) if isinstance(v, list) else v for k, v in vars(draft).items()}
    )
    return dataclasses.replace(
        result,
        targets=tuple(evaluate_target(t, result, folder) for t in study.target),
        flag_assessment=tuple(flag_assessment(result)),
    )


def _validations(
    study: Study, plan: list, r: SimpleNamespace, folder: Path, say, run: tuple | None = None
) -> None:
    """Validate a variant against the study's test data (in this process, while jobs run).

    Without ``run``: the validations of ``plan`` that compare no maneuver job's run. With
    ``run`` (maneuver name, SimulationResult): those comparing that run. ``r.validations`` keeps
    the study's order of the variant's validation entries.
    """
    # deferred: validation loads scipy.signal and scipy.integrate (seconds), for test data only
    from torsionkit.datasets.validation import Tolerances, validate

    wait_for("simulator")
    mine = [(spec, data, chosen) for spec, data, chosen in plan if spec.variant == r.variant.name]
    if len(r.validations) < len(mine):
        r.validations[:] = [None] * len(mine)
    for i, (spec, data, chosen) in enumerate(mine):
        if chosen != (run[0] if run else None):
            continue
        with _timed(r.timings, "validation"):
            tol = Tolerances.parse([f"{k}={v}" for k, v in spec.tolerances.items()])
            ref = resolve(r.variant.model, folder)
            r.validations[i] = validate(
                r.model,
                data,
                orders=spec.orders,
                tolerances=tol,
                mounts=study.mounts,
                model_folder=resolve_model_path(ref).parent,
                simulation=run[1] if run else None,
            )
        say(f"{r.variant.name}: validated against {spec.test}")


def _flag_reasons(study: Study, flagged: pd.DataFrame) -> list[tuple[str, float, float, str]]:
    """(op, speed [rad/s], order, why) of the flagged crossings with an operating point."""
    whys = {}
    for row in flagged.itertuples():  # keyed as flagged_points keys them
        whys.setdefault((float(row.order), float(row.rpm) * RPM), row.why)
    return [
        (op, speed, order, whys.get((order, speed), "flagged crossing"))
        for op, speed, order in flagged_points(study, flagged)
    ]


def _verify_hb(
    r: SimpleNamespace, op: str, hb_result, folder: Path, pool, mounts: str | None = None
) -> None:
    """Verify the jumps and unstable branches of one HB sweep in the time domain (on ``mounts``)."""
    ref = _job_model(r.variant, folder)
    order = r.excited_orders[0]
    todo = []
    for point, speed, k, why in hb_points({op: hb_result}, order):
        if any(c[0] == point and abs(c[1] - speed) < 1e-6 for c in r.hb_checks):
            continue  # the same jump found by a listed and a flagged sweep
        r.hb_checks.append((point, speed, k, why))
        args = (ref, point, speed, k, mounts)
        todo.append(pool.submit(_verify_job, *args) if pool else args)
    orbits = []
    for low, high in unstable_runs(hb_result):
        if any(c.op == op and abs(c.low - low) < 1e-6 for c in r.orbit_checks):
            continue
        args = (ref, op, order, low, high)
        orbits.append(pool.submit(_orbit_job, *args) if pool else args)
    for job in todo:  # submitted together, collected in order
        verification, seconds = job.result() if pool else _verify_job(*job)
        r.verifications.append(verification)
        key = "time-domain verification"
        r.timings[key] = r.timings.get(key, 0.0) + seconds
    for job in orbits:
        check, seconds = job.result() if pool else _orbit_job(*job)
        r.orbit_checks.append(check)
        key = "time-domain verification"
        r.timings[key] = r.timings.get(key, 0.0) + seconds


@dataclass(frozen=True)
class _SharedHarmonics:
    """Speed → engine torque harmonics of ``of``, each speed computed once.

    Variants that differ only downstream of the engine excite their order responses with the
    same harmonics: the engine model's steady state per speed, most of a response's time.
    """

    of: object
    done: dict = field(default_factory=dict, compare=False)

    def __call__(self, speed: float):
        key = float(speed)
        if key not in self.done:
            self.done[key] = self.of(speed)
        return self.done[key]


def _linear(
    study: Study, r: SimpleNamespace, folder: Path, say, harmonics: dict | None = None
) -> None:
    """Run the linear analyses of one variant; ``harmonics`` keeps the engines' harmonics."""
    # deferred: the linear analyses load python-control and matplotlib (seconds at import)
    from torsionkit.linear import linearize, modal_analysis
    from torsionkit.linear.campbell_diagram import campbell
    from torsionkit.linear.frequency import frequency_response, transmissibility
    from torsionkit.linear.orders import engine_harmonics, order_response
    from torsionkit.linear.sweep import linear_sweep

    wait_for("base")  # the laws' and the engine's kernels
    model = r.model
    lo, hi = study.speed_range
    speeds = np.linspace(lo, hi, study.speed_points)
    with _timed(r.timings, "model summary"):
        r.summary = drivetrain_summary(assemble(model, None, study.mounts))
    with _timed(r.timings, "operating points and modes"):
        for name in study.operating_points:
            r.operating[name] = solve_operating_point(model, name, study.mounts)
            r.modes[name] = modal_analysis(linearize(model, name, mounts=study.mounts))
    with _timed(r.timings, "Campbell"):
        # a model without a gearbox has one branch, its engine and shafts as they are
        gears = list(study.campbell_gears) if model.gearbox is not None else None
        r.campbell = campbell(model, speeds, gears=gears, mounts=study.mounts)
        r.flagged = flag_crossings(model, r.campbell.crossings, lo, hi, study.flag_amplification)
    f = np.geomspace(1.0, 300.0, 600)
    for name in study.operating_points:
        point = operating_point(name)
        if point.gear == "neutral" or point.gear is None:
            continue
        with _timed(r.timings, "FRF"):
            lin = linearize(model, name, mounts=study.mounts)
            frf = frequency_response(lin, ["engine"], ["input_shaft.speed", "engine.speed"], f)
            trans = transmissibility(lin, "engine", "input_shaft", f)
            r.frf[name] = (frf, trans)
        with _timed(r.timings, "linear order response"):
            key = (model.engine, str(folder), point.engine_torque)
            shared = None if harmonics is None else harmonics.get(key)
            if shared is None:
                of = engine_harmonics(model, folder, None, point.engine_torque, 0.5)
                shared = _SharedHarmonics(of)
                if harmonics is not None:
                    harmonics[key] = shared
            sweep = linear_sweep(model, point.gear, point.engine_torque, speeds, study.mounts)
            outputs = [
                o for o in ("engine", "hub", "input_shaft") if o in sweep.reference.dof_names
            ]
            isolators = [
                e.name for e in sweep.reference.drivetrain.elements if e.kind == "isolator"
            ]
            r.orders[name] = order_response(sweep, shared, None, outputs + isolators)
    say(f"{r.variant.name}: linear analyses done")


def _engine(study: Study, r: SimpleNamespace, folder: Path, say) -> None:
    engine = r.model.engine
    if engine is None:
        return
    # deferred: the engine model's kernels are numba-compiled
    from torsionkit.nonlinear.engine.controller import maps_for
    from torsionkit.nonlinear.engine.model import EngineModel, steady_state_from_trace

    wait_for("base")  # the engine's kernels
    with _timed(r.timings, "engine"):
        if engine.valves is not None:
            maps = maps_for(engine)
            control = maps.control(study.engine_speed, study.engine_load)
            r.engine = EngineModel(engine).steady_state(
                study.engine_speed, [control] * engine.cylinders
            )
        else:
            base = resolve_model_path(resolve(r.variant.model, folder)).parent
            r.engine = steady_state_from_trace(
                engine, read_pressure_trace(engine, base), study.engine_speed
            )
    say(f"{r.variant.name}: engine at {study.engine_speed / RPM:.0f} rpm")
