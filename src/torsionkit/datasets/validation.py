"""Validation of a model against test data: metrics per signal and order, pass/fail, overlays.

What is compared depends on the kind of test data (docs/test-data.md):

``time-history``
    The model is simulated through the maneuver the file names (metadata ``maneuver``: a bundled
    name or a maneuver file beside the test file). Measured speeds (from pulse channels or
    speed channels) and the model's speeds relative to the housing go through the same
    crank-angle Fourier; compared are the window-mean speeds over time and the order cuts vs
    speed.
``order-cut``
    The model's linear order response at the file's operating point (metadata ``op``; none for a
    bare crankshaft) to the engine's torque harmonics, at the test's speeds.
``torsion-curve``
    The model's isolator law (metadata ``element``, default the first isolator): elastic torque
    plus the engaged stages' friction on loading, minus it on unloading.
``frf``
    The model's linear FRF ``output``/``input`` at the operating point ``op``.

Order-cut metrics per signal and order: the RMS over common speed bins of the amplitude ratio in
dB, the peak-speed error and the relative peak-amplitude error. Each metric has a tolerance the
user states (:class:`Tolerances`); the verdict is pass only when every metric passes.
"""

from __future__ import annotations

import math
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from torsionkit.datasets.analysis import measured_orders
from torsionkit.datasets.registry import BUNDLED
from torsionkit.datasets.testdata import TestData
from torsionkit.errors import ConfigurationError, DataError, Problem, UnitError
from torsionkit.nonlinear.signals.order_tracking import OrderCut, order_cut
from torsionkit.nonlinear.timedomain.maneuvers import BUNDLED_MANEUVERS
from torsionkit.toolkit import units
from torsionkit.toolkit.display import Summary, shows_summary
from torsionkit.toolkit.laws import IsolatorTable
from torsionkit.toolkit.modelfile import read_model, resolve_model_path
from torsionkit.toolkit.operating_points import operating_point

RPM = math.pi / 30


@dataclass(frozen=True)
class Tolerances:
    """Pass/fail limits of the validation metrics.

    Parameters
    ----------
    amplitude_db : float
        RMS over speed of the order amplitude ratio model/test. [dB]
    peak_speed : float
        Speed of an order cut's peak, model vs test. [rad/s]
    peak_amplitude : float
        Relative error of an order cut's peak amplitude. [-]
    mean_speed : float
        RMS error of the window-mean speed over time, relative to the test's mean. [-]
    torque_rms : float
        RMS torque error of a torsion curve per branch. [N·m]
    frf_db : float
        RMS over frequency of the FRF magnitude ratio. [dB]
    resonance : float
        Relative error of the FRF's peak frequency. [-]
    """

    amplitude_db: float = 2.0
    peak_speed: float = 100 * RPM
    peak_amplitude: float = 0.2
    mean_speed: float = 0.02
    torque_rms: float = 1.0
    frf_db: float = 3.0
    resonance: float = 0.03

    _KINDS = {  # noqa: RUF012 - a class constant, not a field
        "amplitude_db": "dimensionless",
        "peak_speed": "angular speed",
        "peak_amplitude": "dimensionless",
        "mean_speed": "dimensionless",
        "torque_rms": "torque",
        "frf_db": "dimensionless",
        "resonance": "dimensionless",
    }

    def __post_init__(self):
        for f in fields(self):
            value = getattr(self, f.name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ConfigurationError(
                    f"tolerance {f.name}: must be a positive finite number (got {value!r})"
                )

    @classmethod
    def parse(cls, items: list[str] | None) -> Tolerances:
        """Build from ``KEY=VALUE`` strings (``peak_speed=50 rpm``, ``amplitude_db=3``).

        Every tolerance is positive and finite; a key given twice is refused.
        """
        values = {}
        known = [f.name for f in fields(cls)]
        for item in items or []:
            key, sep, text = item.partition("=")
            key = key.strip()
            if not sep or key not in known:
                raise ConfigurationError(
                    f"tolerance {item!r}: use KEY=VALUE with KEY one of {', '.join(known)}"
                )
            if key in values:
                raise ConfigurationError(f"tolerance {item!r}: {key} is given twice")
            try:
                value = units.to_si(text.strip(), cls._KINDS[key])
            except UnitError as exc:
                raise ConfigurationError(f"tolerance {item!r}: {exc}") from None
            if not value > 0:
                raise ConfigurationError(
                    f"tolerance {item!r}: must be positive (got {text.strip()!r})"
                )
            values[key] = value
        return cls(**values)


@dataclass(frozen=True)
class Metric:
    """One validation metric.

    Parameters
    ----------
    item : str
        What is compared (``input_shaft_speed order 2``).
    metric : str
        Which metric (``amplitude_db``, ``peak_speed``, ...).
    value : float
        Its value, in ``unit``.
    unit : str
        Display unit.
    tolerance : float
        Its limit, in ``unit``.
    passed : bool
        Whether ``|value| ≤ tolerance``.
    """

    item: str
    metric: str
    value: float
    unit: str
    tolerance: float
    passed: bool

    def text(self) -> str:
        """Return the value against its tolerance and the verdict, as a line of text."""
        verdict = "pass" if self.passed else "FAIL"
        return f"{self.value:.4g} {self.unit} (tolerance {self.tolerance:.4g}): {verdict}"


@dataclass(frozen=True)
class Overlay:
    """A test and model curve on a common abscissa, for the overlay plots.

    Parameters
    ----------
    name : str
        Title (``engine_speed order 2``).
    x_test, y_test : ndarray
        The test's curve.
    x_model, y_model : ndarray
        The model's curve.
    x_label, y_label : str
        Axis labels with display units.
    x_scale, y_scale : float
        Factors from SI to the display units of the labels.
    log : bool
        Logarithmic ordinate.
    """

    name: str
    x_test: NDArray
    y_test: NDArray
    x_model: NDArray
    y_model: NDArray
    x_label: str
    y_label: str
    x_scale: float = 1.0
    y_scale: float = 1.0
    log: bool = False


@shows_summary
@dataclass(frozen=True)
class ValidationResult:
    """Metrics, verdict and overlays of one model against one test file.

    Parameters
    ----------
    model : str
        Model name.
    test : str
        Test file.
    kind : str
        Kind of the test data.
    metrics : list of Metric
        Every metric with its tolerance.
    overlays : list of Overlay
        Curves for the plots.
    notes : list of str
        What was assumed (sensor mounting, synthetic data, corrections).
    """

    model: str
    test: str
    kind: str
    metrics: list[Metric]
    overlays: list[Overlay] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    def overview(self) -> Summary:
        """Return the model and test, and each metric with its value and limit."""
        rows = [("model", self.model), ("test", f"{self.test} ({self.kind})")]
        rows += [(f"{m.item}: {m.metric}", m.text()) for m in self.metrics]
        return Summary("Validation", rows)

    @property
    def passed(self) -> bool:
        """True when every metric is within its tolerance."""
        return all(m.passed for m in self.metrics)

    def to_dataframe(self) -> pd.DataFrame:
        """Return the metrics table."""
        return pd.DataFrame([asdict(m) for m in self.metrics])

    def to_dict(self) -> dict:
        """Return a JSON-ready summary (metrics, verdict, notes)."""
        return {
            "model": self.model,
            "test": self.test,
            "kind": self.kind,
            "passed": self.passed,
            "metrics": [asdict(m) for m in self.metrics],
            "notes": self.notes,
        }

    def plot(self, **options):
        """Overlay plots of test and model (see :mod:`torsionkit.reports.validation_plots`)."""
        from torsionkit.reports.validation_plots import validation_plot

        return validation_plot(self, **options)


# ----------------------------------------------------------------------------------- metrics
def compare_cuts(
    test: OrderCut, model: OrderCut, tol: Tolerances, item: str, source: str | None = None
) -> list[Metric]:
    """Metrics of two order cuts on the same speed bins (only the bins both have count).

    A :class:`DataError` (of ``source``, the test file, when given) says when they share fewer
    than two bins or no bin where both amplitudes are positive.
    """
    where, prefix = (source, f"{item} > ") if source else (item, "")
    key_t = np.round(test.speed, 6)
    key_m = np.round(model.speed, 6)
    common = np.intersect1d(key_t, key_m)
    if common.size < 2:
        raise DataError(
            where, [Problem(f"{prefix}speed", "test and model share fewer than two speed bins")]
        )
    at = test.amplitude[np.isin(key_t, common)]
    am = model.amplitude[np.isin(key_m, common)]
    speed = test.speed[np.isin(key_t, common)]
    with np.errstate(divide="ignore", invalid="ignore"):
        db = 20 * np.log10(am / at)
    db = db[np.isfinite(db)]
    if db.size == 0:
        raise DataError(
            where,
            [
                Problem(
                    f"{prefix}amplitude",
                    "no common speed bin where both the test's and the model's amplitude are "
                    "positive: no ratio in dB",
                )
            ],
        )
    rms_db = float(np.sqrt(np.mean(db**2)))
    kt, km = int(np.argmax(at)), int(np.argmax(am))
    dspeed = float(speed[km] - speed[kt])
    dpeak = float(am[km] / at[kt] - 1.0)
    return [
        Metric(item, "amplitude_db", rms_db, "dB", tol.amplitude_db, rms_db <= tol.amplitude_db),
        Metric(
            item,
            "peak_speed",
            dspeed / RPM,
            "rpm",
            tol.peak_speed / RPM,
            abs(dspeed) <= tol.peak_speed,
        ),
        Metric(
            item,
            "peak_amplitude",
            dpeak,
            "-",
            tol.peak_amplitude,
            abs(dpeak) <= tol.peak_amplitude,
        ),
    ]


def speed_bins(*speeds: NDArray, width: float = 25 * RPM) -> NDArray:
    """Return common bin edges, multiples of ``width`` [rad/s], covering all ``speeds`` [rad/s]."""
    lo = min(float(np.min(s)) for s in speeds)
    hi = max(float(np.max(s)) for s in speeds)
    return np.arange(math.floor(lo / width), math.ceil(hi / width) + 1) * width


def _model_signal(name: str) -> str:
    """Return the simulator signal of a measured speed: the crank, or a DOF to the housing."""
    dof = name.removesuffix("_speed")
    return "crank" if dof == "engine" else f"{dof}@housing"


def _resolve_maneuver(data: TestData):
    name = data.metadata.get("maneuver")
    if not name:
        raise DataError(
            data.source,
            [Problem("metadata 'maneuver'", "a time history needs the maneuver it was run in")],
        )
    if name in BUNDLED_MANEUVERS:
        return name
    path = Path(data.source).parent / name
    if path.suffix == ".toml" and path.is_file():
        return str(path)
    raise DataError(
        data.source,
        [
            Problem(
                "metadata 'maneuver'",
                f"neither a bundled maneuver ({', '.join(BUNDLED_MANEUVERS)}) nor a .toml file "
                "beside the test file",
                name,
            )
        ],
    )


def time_history_maneuver(data: TestData) -> str:
    """Return the maneuver a time history was run in: a bundled name or a maneuver file's path."""
    return _resolve_maneuver(data)


def time_history_signals(data: TestData) -> tuple[str, ...]:
    """Return the simulator signals a time history's speeds are compared with, sorted by channel.

    A pulse channel (``<dof>_encoder``, ``<dof>_tacho``) or a speed channel (``<dof>_speed``)
    gives ``<dof>@housing`` (``crank`` for the engine): what :func:`validate_time_history`
    tracks in the simulation, so that a run made beforehand with these signals can serve it.
    """
    names = set()
    for column in data.channels:
        for suffix in ("_encoder", "_tacho", "_speed"):
            if column.endswith(suffix):
                names.add(f"{column.removesuffix(suffix)}_speed")
    return tuple(_model_signal(s) for s in sorted(names))


def validate_time_history(
    model,
    data: TestData,
    orders=None,
    tol: Tolerances = Tolerances(),
    mounts=None,
    progress=None,
    cycle_windows: bool = False,
    simulation=None,
) -> ValidationResult:
    """Simulate the test's maneuver and compare mean speeds and order cuts (see module doc).

    ``cycle_windows``: both the test and the simulation tracked over engine cycles (see
    :func:`~torsionkit.datasets.analysis.measured_orders`).

    ``simulation``: a SimulationResult of ``model`` through the test's maneuver (on ``mounts``,
    with ``cycle_windows`` as given here) that tracked the signals of
    :func:`time_history_signals` at ``orders``; it is used instead of simulating again.
    """
    orders = tuple(float(k) for k in (orders or (2.0, 4.0)))
    measured = measured_orders(data, orders, cycle_windows=cycle_windows)
    speed_signals = sorted({s for (s, _) in measured.tracked if s.endswith("_speed")})
    if not speed_signals:
        raise DataError(data.source, [Problem("channels", "no speed or pulse channel to compare")])
    dofs = {s: _model_signal(s) for s in speed_signals}
    if simulation is None:
        # deferred: the simulator loads numba kernels; the other kinds of test data need none
        from torsionkit.nonlinear.timedomain.simulation import simulate

        result = simulate(
            model,
            _resolve_maneuver(data),
            mounts=mounts,
            order_signals=tuple(dofs.values()),
            orders=orders,
            progress=progress,
            cycle_windows=cycle_windows,
        )
    else:
        result = simulation
        missing = [
            f"{s}:{k:g}" for s in dofs.values() for k in orders if (s, k) not in result.orders
        ]
        if missing:
            raise ConfigurationError(
                f"validation against {data.source}: the given simulation tracked no "
                f"{', '.join(missing)} (signal:order); it tracked "
                f"{', '.join(f'{s}:{k:g}' for s, k in result.orders) or 'nothing'}"
            )
    metrics, overlays = [], []
    notes = list(measured.notes)
    notes.append(
        "model speeds are relative to the housing (block- and housing-mounted sensors); "
        "the engine's is the crank's relative to the block"
    )
    if data.synthetic:
        notes.append("the test data are synthetic (generated by the simulator), not measured")
    for signal in speed_signals:
        sim = dofs[signal]
        first = measured.tracked[(signal, orders[0])]
        model_first = result.orders[(sim, orders[0])]
        model_mean = np.interp(first.time, model_first.time, model_first.mean)
        inside = (first.time >= model_first.time[0]) & (first.time <= model_first.time[-1])
        if not inside.any():
            raise DataError(
                data.source,
                [
                    Problem(
                        "column 'time'",
                        f"the test's windows (t = {first.time[0]:.6g} s to {first.time[-1]:.6g} s)"
                        f" lie outside the simulated maneuver (t = {model_first.time[0]:.6g} s to "
                        f"{model_first.time[-1]:.6g} s)",
                    )
                ],
            )
        err = model_mean[inside] - first.mean[inside]
        rel = float(np.sqrt(np.mean(err**2)) / np.mean(np.abs(first.mean[inside])))
        metrics.append(
            Metric(f"{signal} mean", "mean_speed", rel, "-", tol.mean_speed, rel <= tol.mean_speed)
        )
        overlays.append(
            Overlay(
                f"{signal}: window-mean speed",
                first.time,
                first.mean,
                model_first.time,
                model_first.mean,
                "time [s]",
                "speed [rpm]",
                1.0,
                1 / RPM,
            )
        )
        for order in orders:
            tracked, simulated = measured.tracked[(signal, order)], result.orders[(sim, order)]
            edges = speed_bins(tracked.speed, simulated.speed)
            test_cut = order_cut(tracked, edges=edges, unit="rad/s")
            model_cut = order_cut(simulated, edges=edges, unit="rad/s")
            item = f"{signal} order {order:g}"
            metrics += compare_cuts(test_cut, model_cut, tol, item, data.source)
            overlays.append(
                Overlay(
                    item + " (0-peak)",
                    test_cut.speed,
                    test_cut.amplitude,
                    model_cut.speed,
                    model_cut.amplitude,
                    "engine speed [rpm]",
                    "amplitude [rpm]",
                    1 / RPM,
                    1 / RPM,
                )
            )
    return ValidationResult(model.name, data.source, data.kind, metrics, overlays, notes)


def validate_order_cut(
    model, data: TestData, tol: Tolerances = Tolerances(), model_folder: Path | None = None
) -> ValidationResult:
    """Compare a test order cut with the model's linear order response (see module doc)."""
    # deferred: torsionkit.linear loads python-control and matplotlib; other test data need none
    from torsionkit.linear import linearize
    from torsionkit.linear.orders import engine_harmonics, order_response
    from torsionkit.linear.sweep import linear_sweep

    signal = data.metadata.get("signal") or str(data["signal"][0])
    output = _output_name(signal, data)
    speed = data["speed"]
    order = data["order"]
    op = data.metadata.get("op")
    with _metadata_error(data, "op"):
        base = operating_point(op) if op else None
    harmonics = engine_harmonics(
        model, model_folder or Path("."), None, base.engine_torque if base else None, 0.5
    )
    with _metadata_error(data, "op"):
        if base is None:
            linear = linearize(model, None)
        else:
            linear = linear_sweep(model, base.gear, base.engine_torque, speed, base.mounts)
    with _metadata_error(data, "signal"):
        response = order_response(linear, harmonics, speed if base is None else None, [output])
    metrics, overlays = [], []
    unit = data.units.get("amplitude") or ""
    for k in np.unique(order[np.isfinite(order)]).tolist() + (
        ["sum"] if np.isnan(order).any() else []
    ):
        sel = np.isnan(order) if k == "sum" else order == k
        model_amp = (
            response.order_sum(output) if k == "sum" else response.amplitude(output, float(k))
        )
        model_amp = np.interp(speed[sel], response.speeds, model_amp)
        label = "sum of orders" if k == "sum" else f"order {k:g}"
        test_cut = OrderCut(
            signal, math.nan, speed[sel], data["amplitude"][sel], np.ones(sel.sum())
        )
        model_cut = OrderCut(signal, math.nan, speed[sel], model_amp, np.ones(sel.sum()))
        metrics += compare_cuts(test_cut, model_cut, tol, f"{signal} {label}", data.source)
        overlays.append(
            Overlay(
                f"{signal} {label} (0-peak)",
                speed[sel],
                data["amplitude"][sel],
                speed[sel],
                model_amp,
                "engine speed [rpm]",
                f"amplitude [{unit}]",
                1 / RPM,
                1.0,
            )
        )
    notes = [f"model: linear order response at {op or 'no operating point (bare crankshaft)'}"]
    return ValidationResult(model.name, data.source, data.kind, metrics, overlays, notes)


@contextmanager
def _metadata_error(data: TestData, *keys: str):
    """Turn a ConfigurationError caused by the metadata ``keys`` into a DataError of the file."""
    try:
        yield
    except ConfigurationError as exc:
        field = " / ".join(f"metadata {k!r}" for k in keys)
        value = data.metadata.get(keys[0]) if len(keys) == 1 else None
        raise DataError(data.source, [Problem(field, str(exc), value)]) from None


def _output_name(signal: str, data: TestData) -> str:
    for suffix, quantity in (("_torque", "torque"), ("_speed", "speed"), ("_angle", "angle")):
        if signal.endswith(suffix):
            return f"{signal.removesuffix(suffix)}.{quantity}"
    raise DataError(
        data.source,
        [Problem("metadata 'signal'", "end it in _torque, _speed or _angle", signal)],
    )


def validate_torsion_curve(
    model, data: TestData, tol: Tolerances = Tolerances()
) -> ValidationResult:
    """Compare a measured torsion curve with the model's isolator law (see module doc)."""
    name = data.metadata.get("element")
    isolators = [c for c in model.components if getattr(c, "type", "") == "isolator"]
    chosen = [c for c in isolators if name in (None, c.name)]
    if not chosen:
        raise DataError(
            data.source,
            [Problem("metadata 'element'", "no such isolator in the model", name)],
        )
    table = IsolatorTable.from_component(chosen[0])
    angle, torque, branch = data["angle"], data["torque"], data["branch"]
    overlays_notes: list[str] = []
    sign = np.where(branch == "loading", 1.0, -1.0)
    predicted = table.elastic_torque(angle) + sign * table.friction_torque(angle)
    metrics, overlays = [], []
    for which in ("loading", "unloading"):
        sel = branch == which
        if not sel.any():
            continue
        err = predicted[sel] - torque[sel]
        rms = float(np.sqrt(np.mean(err**2)))
        worst = int(np.argmax(np.abs(err)))
        metrics.append(
            Metric(
                f"{chosen[0].name} {which}",
                "torque_rms",
                rms,
                "N·m",
                tol.torque_rms,
                rms <= tol.torque_rms,
            )
        )
        where = math.degrees(angle[sel][worst])
        overlays_notes.append(f"{which}: largest error {err[worst]:+.3g} N·m at {where:.3g} deg")
    order = np.arange(angle.size)
    overlays.append(
        Overlay(
            f"{chosen[0].name} torsion curve",
            angle[order],
            torque[order],
            angle[order],
            predicted[order],
            "angle [deg]",
            "torque [N·m]",
            180 / math.pi,
            1.0,
        )
    )
    notes = [
        "model: quasi-static isolator law, elastic ± half the engaged stages' loop widths",
        *overlays_notes,
    ]
    return ValidationResult(model.name, data.source, data.kind, metrics, overlays, notes)


def validate_frf(model, data: TestData, tol: Tolerances = Tolerances()) -> ValidationResult:
    """Compare a measured FRF with the model's linear FRF at the operating point ``op``."""
    # deferred: torsionkit.linear loads python-control and matplotlib; other test data need none
    from torsionkit.linear import linearize
    from torsionkit.linear.frequency import frequency_response

    op = data.metadata.get("op")
    with _metadata_error(data, "op"):
        lin = linearize(model, op)
    with _metadata_error(data, "input", "output"):
        frf = frequency_response(
            lin, [data.metadata["input"]], [data.metadata["output"]], data["frequency"]
        )
    model_h = frf.response[0, 0]
    test_h = data["response"]
    with np.errstate(divide="ignore", invalid="ignore"):
        db = 20 * np.log10(np.abs(model_h) / np.abs(test_h))
    if not np.all(np.isfinite(db)):
        i = int(np.flatnonzero(~np.isfinite(db))[0])
        who = "test's" if not np.abs(test_h[i]) > 0 else "model's"
        raise DataError(
            data.source,
            [
                Problem(
                    f"column 'frequency' sample {i}",
                    f"the {who} FRF is zero at {data['frequency'][i]:.6g} Hz: no ratio in dB",
                )
            ],
        )
    rms = float(np.sqrt(np.mean(db**2)))
    f = data["frequency"]
    df = float(f[np.argmax(np.abs(model_h))] / f[np.argmax(np.abs(test_h))] - 1.0)
    item = f"{data.metadata['output']}/{data.metadata['input']}"
    metrics = [
        Metric(item, "frf_db", rms, "dB", tol.frf_db, rms <= tol.frf_db),
        Metric(item, "resonance", df, "-", tol.resonance, abs(df) <= tol.resonance),
    ]
    overlays = [
        Overlay(
            item,
            f,
            np.abs(test_h),
            f,
            np.abs(model_h),
            "frequency [Hz]",
            f"|H| [{frf.units[0]}]",
            1.0,
            1.0,
            log=True,
        )
    ]
    return ValidationResult(model.name, data.source, data.kind, metrics, overlays, [f"op {op}"])


def validate(
    model,
    data: TestData,
    *,
    orders=None,
    tolerances: Tolerances = Tolerances(),
    mounts: str | None = None,
    model_folder: Path | None = None,
    progress=None,
    cycle_windows: bool = False,
    simulation=None,
) -> ValidationResult:
    """Validate ``model`` against ``data`` (any kind; see the module docstring).

    Parameters
    ----------
    model : VehicleModel or str
        The model, or a model file / bundled name.
    data : TestData
        The test data.
    orders : tuple of float, optional
        Engine orders compared for time histories (default 2 and 4). [-]
    tolerances : Tolerances
        Pass/fail limits.
    mounts : {"fixed", "flexible"}, optional
        Housing mounting of the simulation.
    model_folder : Path, optional
        Folder of the model file (for its pressure trace; found for bundled models).
    progress : callable, optional
        Passed to the simulator.
    cycle_windows : bool
        Time histories: track the orders of test and model over engine cycles (two
        revolutions), so that half orders do not leak into the integer orders.
    simulation : SimulationResult, optional
        Time histories: a run of ``model`` through the test's maneuver to compare instead of
        simulating again (see :func:`validate_time_history`).
    """
    if isinstance(model, str | Path):
        model_folder = model_folder or resolve_model_path(model).parent
        model = read_model(model)
    elif model_folder is None and model.name in BUNDLED:
        model_folder = BUNDLED[model.name].file.parent
    if data.kind == "time-history":
        return validate_time_history(
            model, data, orders, tolerances, mounts, progress, cycle_windows, simulation
        )
    if data.kind == "order-cut":
        return validate_order_cut(model, data, tolerances, model_folder)
    if data.kind == "torsion-curve":
        return validate_torsion_curve(model, data, tolerances)
    return validate_frf(model, data, tolerances)
