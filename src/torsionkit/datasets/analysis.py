"""Order analysis of a measured time history: speeds from pulse channels, orders in crank angle.

The crank-angle reference is, in this order of preference: the ``engine_encoder`` channel (its
edges), a ``crank_angle`` channel, or the integrated ``engine_speed``. Each pulse channel
``<dof>_encoder`` / ``<dof>_tacho`` becomes the speed ``<dof>_speed`` (edge-timed; its wheel from
the metadata keys ``<channel>_teeth``, ``_missing``, ``_offset``, ``_threshold``,
``_hysteresis``). Time-sampled channels are resampled to crank angle with anti-aliasing, edge-timed
speeds interpolated in crank angle and corrected for their pitch average (see
:mod:`torsionkit.nonlinear.signals.encoder`).
"""

from __future__ import annotations

import math
from contextlib import contextmanager
from dataclasses import dataclass, field, replace

import numpy as np
import pandas as pd
from numpy.typing import NDArray
from scipy.integrate import cumulative_trapezoid

from torsionkit.datasets.testdata import TestData
from torsionkit.errors import ConfigurationError, DataError, NumericalError, Problem, UnitError
from torsionkit.nonlinear.signals.encoder import (
    ShaftAngle,
    ToothedWheel,
    edge_times,
    pitch_attenuation,
    wheel_angle,
)
from torsionkit.nonlinear.signals.fourier import TrackedOrder
from torsionkit.nonlinear.signals.order_tracking import (
    AngleSignal,
    Convention,
    OrderCut,
    cycle_orders,
    interpolate_to_angle,
    order_cut,
    resample_to_angle,
)
from torsionkit.toolkit import units

_PULSES = ("_encoder", "_tacho")


def wheel_from_metadata(data: TestData, channel: str) -> ToothedWheel:
    """Return the wheel of pulse channel ``channel`` from the metadata (``<channel>_teeth``...)."""
    meta = data.metadata

    def get(key: str, kind: str | None, default):
        text = meta.get(f"{channel}_{key}")
        if text is None:
            if default is None:
                raise DataError(
                    data.source,
                    [Problem(f"metadata '{channel}_{key}'", f"needed to read channel {channel!r}")],
                )
            return default
        try:
            return int(text) if kind is None else units.to_si(text, kind)
        except (ValueError, UnitError) as exc:
            why = "a whole number" if kind is None else str(exc)
            raise DataError(
                data.source, [Problem(f"metadata '{channel}_{key}'", why, text)]
            ) from None

    teeth, missing = get("teeth", None, None), get("missing", None, 0)
    offset = get("offset", "angle", 0.0)
    threshold, hysteresis = get("threshold", "voltage", 2.5), get("hysteresis", "voltage", 1.0)
    limits = (
        ("teeth", teeth >= 2, "at least 2 (the missing ones included)"),
        ("missing", 0 <= missing < teeth - 1, "from 0 to teeth - 2"),
        ("hysteresis", hysteresis >= 0, "≥ 0 V"),
    )
    for key, ok, why in limits:
        if not ok:
            raise DataError(
                data.source,
                [Problem(f"metadata '{channel}_{key}'", why, meta.get(f"{channel}_{key}"))],
            )
    return ToothedWheel(teeth, missing, offset, threshold, hysteresis)


@dataclass(frozen=True)
class MeasuredOrders:
    """Orders of the signals of a measurement, per crank-angle window.

    Parameters
    ----------
    tracked : dict
        (signal, order) → :class:`~torsionkit.nonlinear.signals.fourier.TrackedOrder` (0-peak).
    reference : str
        Where the crank angle came from.
    speeds : dict
        Speed signals derived from pulse channels: name → (time [s], speed [rad/s]).
    units : dict
        SI unit of each analysed signal.
    notes : list of str
        What was assumed or corrected.
    """

    tracked: dict[tuple[str, float], TrackedOrder]
    reference: str
    speeds: dict[str, tuple[NDArray, NDArray]] = field(default_factory=dict)
    units: dict[str, str] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    def cuts(
        self, bin_width: float = 25 * math.pi / 30, convention: Convention = "peak"
    ) -> list[OrderCut]:
        """Order cuts vs crank speed of every tracked (signal, order), in ``convention``."""
        return [
            order_cut(tr, bin_width, convention, self.units.get(sig, ""))
            for (sig, _), tr in self.tracked.items()
        ]

    def to_dataframe(self) -> pd.DataFrame:
        """Return every window as a row: signal, order, time_s, speed_rpm, amplitude, phase_rad."""
        rows = []
        for (sig, order), tr in self.tracked.items():
            rows.append(
                pd.DataFrame(
                    {
                        "signal": sig,
                        "order": order,
                        "time_s": tr.time,
                        "speed_rpm": tr.speed * 30 / math.pi,
                        "amplitude": tr.amplitude,
                        "phase_rad": tr.phase,
                        "mean": tr.mean,
                    }
                )
            )
        return pd.concat(rows, ignore_index=True) if rows else pd.DataFrame()


def _reference(data: TestData) -> tuple[object, object, str, list[str]]:
    """Crank angle θ(t) and its inverse t(θ), the reference's name and notes."""
    cols = set(data.table.columns)
    t = data["time"]
    if "engine_encoder" in cols:
        wheel = wheel_from_metadata(data, "engine_encoder")
        shaft = _shaft(data, "engine_encoder", wheel)
        notes = []
        if shaft.wheel.missing:
            notes.append(
                "crank angle from the engine encoder's gap: the phase in the two-revolution "
                "cycle is not known "
                "(half-order phases refer to an arbitrary revolution)"
            )
        return shaft.angle_at, shaft.time_at, "engine_encoder", notes
    if "crank_angle" in cols:
        theta = data["crank_angle"]
        return (*_monotone_maps(t, theta, "crank_angle", data.source), "crank_angle", [])
    if "engine_speed" in cols:
        theta = cumulative_trapezoid(data["engine_speed"], t, initial=0.0)
        notes = ["crank angle integrated from engine_speed (phases refer to its first sample)"]
        return (*_monotone_maps(t, theta, "engine_speed", data.source), "engine_speed", notes)
    raise DataError(
        data.source,
        [
            Problem(
                "columns",
                "order analysis needs a crank-angle reference: an 'engine_encoder', "
                "'crank_angle' or 'engine_speed' channel",
                list(data.table.columns),
            )
        ],
    )


def _monotone_maps(t, theta, name, source):
    step = np.diff(theta)
    if np.any(step <= 0):
        i = int(np.flatnonzero(step <= 0)[0]) + 1
        why = "the crank angle does not increase there"
        if name == "engine_speed":
            why = "the crank angle integrated from the speed does not increase there (speed ≤ 0)"
        raise DataError(source, [Problem(f"column {name!r} sample {i}", why)])

    def theta_of(tt):
        return np.interp(tt, t, theta, left=np.nan, right=np.nan)

    def time_of(aa):
        return np.interp(aa, theta, t, left=np.nan, right=np.nan)

    return theta_of, time_of


def _shaft(data: TestData, channel: str, wheel: ToothedWheel) -> ShaftAngle:
    edges = edge_times(data["time"], data[channel], wheel.threshold, wheel.hysteresis)
    with _as_data_error(data.source, channel):
        return wheel_angle(edges, wheel, name=channel)


@contextmanager
def _as_data_error(source: str, channel: str, reference: str | None = None):
    """Turn a :class:`NumericalError` of channel ``channel`` into a DataError naming the file."""
    try:
        yield
    except NumericalError as exc:
        why = str(exc).removeprefix(f"{channel}: ")
        if reference is not None and reference != channel:
            why += f" (crank angle from {reference})"
        raise DataError(source, [Problem(f"channel {channel!r}", why)]) from None


def measured_orders(
    data: TestData,
    orders: tuple[float, ...] = (2.0, 4.0),
    signals: tuple[str, ...] | None = None,
    samples_per_rev: int = 128,
    cycle_windows: bool = False,
) -> MeasuredOrders:
    """Track ``orders`` of the speeds and other channels of a time history, in crank angle.

    Parameters
    ----------
    data : TestData
        A time history.
    orders : tuple of float
        Engine orders (multiples of 0.5). [-]
    signals : tuple of str, optional
        Signals to analyse (default: every speed, including those from pulse channels, and every
        torque, angle and acceleration channel); an extra channel only when named here.
    samples_per_rev : int
        Angular samples per revolution after resampling; orders up to 0.4 times this pass. [-]
    cycle_windows : bool
        Windows of an engine cycle (two revolutions) for every order: the half orders of
        cylinder-to-cylinder differences then do not leak into the integer orders, at half the
        time resolution (:func:`~torsionkit.nonlinear.signals.fourier.window_for`).
    """
    if data.kind != "time-history":
        raise DataError(
            data.source, [Problem("", f"order analysis needs a time history, not {data.kind}")]
        )
    bad = [k for k in orders if not (math.isfinite(k) and k > 0 and float(2 * k).is_integer())]
    if bad or not orders:
        raise ConfigurationError(f"orders: positive multiples of 0.5 (got {list(orders)})")
    theta_of, time_of, reference, notes = _reference(data)
    t = data["time"]
    angle_signals: dict[str, AngleSignal] = {}
    speeds: dict[str, tuple[NDArray, NDArray]] = {}
    sig_units: dict[str, str] = {}
    corrections: dict[str, float] = {}
    for column in data.channels:
        if column.endswith(_PULSES):
            dof = column.rsplit("_", 1)[0]
            name = f"{dof}_speed"
            if signals is not None and name not in signals:
                continue
            wheel = wheel_from_metadata(data, column)
            shaft = _shaft(data, column, wheel)
            t_mid, _, speed = shaft.speed()
            speeds[name] = (t_mid, speed)
            theta_mid = theta_of(t_mid)
            ok = np.isfinite(theta_mid)
            with _as_data_error(data.source, column, reference):
                if ok.sum() < 4:
                    raise NumericalError(
                        f"{ok.sum()} edge intervals (of {ok.size}) within the crank-angle "
                        "reference; its speed needs at least 4"
                    )
                angle_signals[name] = interpolate_to_angle(
                    column, theta_mid[ok], speed[ok], time_of, max(64, _pow2(4 * max(orders)))
                )
            angle_signals[name] = replace(angle_signals[name], name=name)
            ratio = float(np.mean(speed[ok]) / np.mean(np.diff(theta_mid[ok]) / np.diff(t_mid[ok])))
            corrections[name] = ratio
            sig_units[name] = "rad/s"
            notes.append(
                f"{name}: from {column} edges ({wheel.teeth}-{wheel.missing} wheel), "
                f"pitch average corrected (shaft/crank speed ratio {ratio:.4g})"
            )
    named_extras = [
        c
        for c in (signals or ())
        if c in data.extra.columns and data.extra_units.get(c) is not None
    ]
    sig_units.update({c: data.extra_units[c] or "" for c in named_extras})
    for column in [*data.channels, *named_extras]:
        if column.endswith(_PULSES) or column == "crank_angle":
            continue
        if signals is not None and column not in signals:
            continue
        if column not in sig_units and data.units.get(column) is None:
            continue
        if column in angle_signals:
            notes.append(f"{column}: the channel is ignored; its pulse channel's speed is used")
            continue
        with _as_data_error(data.source, column, reference):
            angle_signals[column] = resample_to_angle(
                column, t, data[column], theta_of, time_of, samples_per_rev
            )
        sig_units[column] = sig_units.get(column) or data.units.get(column) or ""
    if signals is not None:
        missing = [s for s in signals if s not in angle_signals]
        if missing:
            raise DataError(
                data.source,
                [Problem("signals", f"no such signal in the file: {missing}", list(angle_signals))],
            )
    tracked: dict[tuple[str, float], TrackedOrder] = {}
    for name, sig in angle_signals.items():
        channel = _pulse_channel(data, name) if name in corrections else name
        with _as_data_error(data.source, channel, reference):
            per_order = cycle_orders(sig, tuple(orders), cycle_windows)
        for order, tr in per_order.items():
            if name in corrections:
                wheel = wheel_from_metadata(data, _pulse_channel(data, name))
                gain = pitch_attenuation(order / corrections[name], wheel)
                tr = TrackedOrder(
                    tr.signal,
                    tr.order,
                    tr.start,
                    tr.time,
                    tr.speed,
                    tr.amplitude / gain,
                    tr.phase,
                    tr.mean,
                )
            tracked[(name, float(order))] = tr
    return MeasuredOrders(tracked, reference, speeds, sig_units, [*data.notes, *notes])


def _pulse_channel(data: TestData, speed_name: str) -> str:
    dof = speed_name.removesuffix("_speed")
    for suffix in _PULSES:
        if f"{dof}{suffix}" in data.table.columns:
            return f"{dof}{suffix}"
    raise KeyError(speed_name)  # pragma: no cover - only called for pulse-derived speeds


def _pow2(x: float) -> int:
    return int(2 ** math.ceil(math.log2(max(x, 2))))
