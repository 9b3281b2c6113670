"""Computed order tracking of measured (or simulated) signals, in crank angle.

Orders are the per-window crank-angle Fourier of the simulator's on-the-fly analysis
(:mod:`torsionkit.nonlinear.signals.fourier`): windows of one revolution for integer orders and
two for half orders, A·cos(kθ + φ) with 0-peak A, each window reported at its mean crank speed
(window angle over its duration), as :class:`~torsionkit.nonlinear.signals.fourier.TrackedOrder`.
Measured and simulated signals go through :func:`order_cut` alike, so they compare like with like.

Angular resampling of a signal sampled uniformly in time:

1. the crank angle θ(t) comes from a reference (encoder edges, a crank-angle channel, or the
   integrated engine speed);
2. the signal is interpolated (cubic) onto a uniform angle grid dense enough that its sample rate
   is at least the time sampling rate at every speed of the run: nothing aliases here;
3. an anti-aliasing FIR low-pass in the angle domain (Kaiser, flat within 1e-5 up to
   0.4 × ``samples_per_rev`` orders, 100 dB down from 0.6 ×) decimates to ``samples_per_rev``
   with ``scipy.signal.resample_poly``: nothing folds onto the orders that are kept;
4. the per-window Fourier on the uniform grid is a rectangle rule, exact for the band-limited
   result; the mean's trend is removed per window (:mod:`torsionkit.nonlinear.signals.fourier`),
   in order cuts and waterfalls alike.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache
from typing import Literal

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import CubicSpline
from scipy.signal import firwin, kaiserord, resample_poly

from torsionkit.errors import NumericalError
from torsionkit.nonlinear.signals.fourier import (
    TREND_DEGREE,
    TrackedOrder,
    mean_trend,
    remove_trend,
    window_for,
)

Convention = Literal["peak", "peak-peak", "rms"]

_POWERS = np.arange(TREND_DEGREE + 1)

#: Factor from a 0-peak amplitude to each convention.
FROM_PEAK: dict[str, float] = {"peak": 1.0, "peak-peak": 2.0, "rms": 1 / math.sqrt(2.0)}


@dataclass(frozen=True)
class AngleSignal:
    """A signal on a uniform crank-angle grid.

    Parameters
    ----------
    name : str
        Signal name.
    theta : ndarray
        Crank angle, uniform, starting on a whole revolution. [rad]
    time : ndarray
        Time at each angle. [s]
    values : ndarray
        The signal (unit of the signal).
    samples_per_rev : int
        Grid points per revolution. [-]
    """

    name: str
    theta: NDArray
    time: NDArray
    values: NDArray
    samples_per_rev: int


#: Most points of an angle grid (2**25: 268 MB per array of float64).
MAX_GRID_POINTS = 2**25


def angle_grid(
    theta_of_time,
    time_of_theta,
    t_start: float,
    t_end: float,
    samples_per_rev: int,
    name: str = "order tracking",
) -> tuple[NDArray, NDArray]:
    """Uniform crank-angle grid over whole revolutions within [t_start, t_end].

    Returns the angles [rad] and their times [s] (from the inverse map ``time_of_theta``).
    ``name`` (the signal) begins the messages of the :class:`NumericalError` raised when the
    record holds no whole revolution or its grid would exceed :data:`MAX_GRID_POINTS`.
    """
    a0, a1 = float(theta_of_time(t_start)), float(theta_of_time(t_end))
    if not (math.isfinite(a0) and math.isfinite(a1)):
        raise NumericalError(
            f"{name}: the crank angle is not known at t = {t_start:.6g} s to {t_end:.6g} s "
            f"(got {a0:.6g} rad to {a1:.6g} rad)"
        )
    rev = 2 * math.pi
    first = math.ceil(a0 / rev - 1e-12) * rev
    revs = math.floor((a1 - first) / rev + 1e-12)
    if revs < 1:
        raise NumericalError(
            f"{name}: order tracking needs at least one whole revolution (the record spans "
            f"{(a1 - a0) / rev:.3g})"
        )
    _check_grid_size(name, revs, samples_per_rev)
    theta = first + np.arange(revs * samples_per_rev + 1) * (rev / samples_per_rev)
    return theta, np.asarray(time_of_theta(theta), float)


def _check_grid_size(name: str, revs: float, samples_per_rev: int) -> None:
    if revs * samples_per_rev > MAX_GRID_POINTS:
        raise NumericalError(
            f"{name}: {revs:.4g} revolutions at {samples_per_rev} samples per revolution exceed "
            f"{MAX_GRID_POINTS} angle samples (a crank speed far below the rest of the record, "
            "or one implausibly high?)"
        )


@cache
def _anti_alias(factor: int) -> NDArray:
    """Kaiser FIR for decimation by ``factor``: flat to 0.8, 100 dB down from 1.2 × new Nyquist.

    Orders up to 0.4 × samples per revolution pass within 1e-5; everything that would fold onto
    them is attenuated by 100 dB.
    """
    numtaps, beta = kaiserord(100.0, 0.4 / factor)
    numtaps |= 1  # odd: zero phase after the centred polyphase filter
    return firwin(numtaps, 1.0 / factor, window=("kaiser", beta))


def resample_to_angle(
    name: str,
    time: ArrayLike,
    values: ArrayLike,
    theta_of_time,
    time_of_theta,
    samples_per_rev: int = 256,
) -> AngleSignal:
    """Resample a uniformly time-sampled signal onto a uniform crank-angle grid, anti-aliased.

    Parameters
    ----------
    name : str
        Signal name.
    time : array_like
        Sample times, uniform: a step over twice the median (a gap) or not increasing raises
        :class:`~torsionkit.errors.NumericalError`. [s]
    values : array_like
        The signal, finite.
    theta_of_time, time_of_theta : callable
        Crank angle at a time [rad] and its inverse [s].
    samples_per_rev : int
        Samples per revolution of the result; orders up to 0.4·samples_per_rev pass the
        anti-aliasing filter. [-]
    """
    t = np.asarray(time, float)
    x = np.asarray(values, float)
    if t.shape != x.shape or t.ndim != 1:
        raise NumericalError(f"{name}: {x.shape} values at {t.shape} times")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(x))):
        i = int(np.flatnonzero(~(np.isfinite(t) & np.isfinite(x)))[0])
        raise NumericalError(f"{name}: not finite at sample {i} (t = {t[i]:.6g} s: {x[i]:.6g})")
    theta_t = np.asarray(theta_of_time(t), float) if t.size else t
    ok = np.isfinite(theta_t)
    covered = int(ok.sum())
    if t.size < 8:
        raise NumericalError(f"{name}: {t.size} samples; order tracking needs at least 8")
    if covered < 8:
        where = f"t = {t[ok][0]:.6g} s to {t[ok][-1]:.6g} s" if covered else "none"
        raise NumericalError(
            f"{name}: the crank-angle reference does not cover the signal: it covers {where} "
            f"({covered} of its {t.size} samples, t = {t[0]:.6g} s to {t[-1]:.6g} s); order "
            "tracking needs at least 8 samples"
        )
    t, x, theta_t = t[ok], x[ok], theta_t[ok]
    steps = np.diff(t)
    dt = float(np.median(steps))
    gaps = np.flatnonzero(~(steps > 0) | (steps > 2 * dt))
    if gaps.size:
        i = int(gaps[0]) + 1
        raise NumericalError(
            f"{name}: not sampled uniformly in time: the step to sample {i} (t = {t[i]:.6g} s) "
            f"is {steps[i - 1]:.6g} s, the median step {dt:.6g} s"
        )
    speed_min = float(np.min(np.diff(theta_t)) / dt)
    if not speed_min > 0:
        raise NumericalError(f"{name}: the crank angle does not increase (engine stopped?)")
    rev = 2 * math.pi
    with np.errstate(over="ignore", divide="ignore"):
        per_rev = rev / (speed_min * dt)  # time samples per revolution at the lowest speed
    if not per_rev <= MAX_GRID_POINTS:
        raise NumericalError(
            f"{name}: the crank speed falls to {speed_min * 30 / math.pi:.3g} rpm: "
            f"{per_rev:.3g} time "
            f"samples per revolution there, more than {MAX_GRID_POINTS}"
        )
    dense = max(samples_per_rev, int(2 ** math.ceil(math.log2(per_rev))))
    factor = max(1, dense // samples_per_rev)
    dense = factor * samples_per_rev
    theta, grid_time = angle_grid(
        lambda tt: np.interp(tt, t, theta_t), time_of_theta, t[0], t[-1], dense, name
    )
    upsampled = CubicSpline(t, x)(grid_time)
    if factor > 1:
        values_out = resample_poly(upsampled, 1, factor, window=_anti_alias(factor), padtype="line")
        theta, grid_time = theta[::factor], grid_time[::factor]
        values_out = values_out[: theta.size]
    else:
        values_out = upsampled
    # the filter's start-up and run-out: drop one revolution at each end
    cut = samples_per_rev if theta.size > 4 * samples_per_rev else 0
    end = theta.size - cut
    return AngleSignal(
        name, theta[cut:end], grid_time[cut:end], values_out[cut:end], samples_per_rev
    )


def interpolate_to_angle(
    name: str,
    theta_samples: ArrayLike,
    values: ArrayLike,
    time_of_theta,
    samples_per_rev: int = 64,
) -> AngleSignal:
    """Put a signal given at (non-uniform) crank angles onto a uniform grid by cubic interpolation.

    For edge-timed speeds, whose pitch average is the only band limit (no further anti-aliasing
    is possible from edges alone).
    """
    th = np.asarray(theta_samples, float)
    x = np.asarray(values, float)
    if th.shape != x.shape or th.ndim != 1 or th.size < 4:
        raise NumericalError(f"{name}: {x.size} values at {th.size} crank angles (at least 4)")
    if not (np.all(np.isfinite(th)) and np.all(np.isfinite(x))):
        i = int(np.flatnonzero(~(np.isfinite(th) & np.isfinite(x)))[0])
        raise NumericalError(f"{name}: not finite at sample {i} ({th[i]:.6g} rad: {x[i]:.6g})")
    if np.any(np.diff(th) <= 0):
        i = int(np.flatnonzero(np.diff(th) <= 0)[0]) + 1
        raise NumericalError(f"{name}: the crank angle does not increase at sample {i}")
    rev = 2 * math.pi
    first = math.ceil(th[0] / rev - 1e-12) * rev
    revs = math.floor((th[-1] - first) / rev + 1e-12)
    if revs < 1:
        raise NumericalError(f"{name}: less than one whole revolution of samples")
    _check_grid_size(name, revs, samples_per_rev)
    theta = first + np.arange(revs * samples_per_rev + 1) * (rev / samples_per_rev)
    return AngleSignal(
        name,
        theta,
        np.asarray(time_of_theta(theta), float),
        CubicSpline(th, x)(theta),
        samples_per_rev,
    )


def cycle_orders(
    signal: AngleSignal, orders: tuple[float, ...], cycle: bool = False
) -> dict[float, TrackedOrder]:
    """Per-window crank-angle Fourier of ``signal`` at each of ``orders`` (0-peak, A·cos(kθ+φ)).

    Windows are one revolution (integer orders) or two (half orders, and every order with
    ``cycle``: see :func:`~torsionkit.nonlinear.signals.fourier.window_for`), from the grid's
    first whole revolution; each is reported at its middle time and mean crank speed. The mean's
    trend is removed per window (:mod:`torsionkit.nonlinear.signals.fourier`).
    """
    out = {}
    spr = signal.samples_per_rev
    for order in orders:
        if not (math.isfinite(order) and order > 0):
            raise ValueError(f"orders must be positive and finite (got {order!r})")
        span = window_for(order, cycle)
        per = round(spr * span / (2 * math.pi))
        count = (signal.theta.size - 1) // per
        if count < 1:
            raise NumericalError(f"{signal.name}: no whole window for order {order:g}")
        n = count * per
        theta = signal.theta[:n].reshape(count, per)
        x = signal.values[:n].reshape(count, per)
        cos, sin = np.cos(order * theta), np.sin(order * theta)
        a = 2.0 / per * np.sum(x * cos, axis=1)
        b = 2.0 / per * np.sum(x * sin, axis=1)
        # the trend's projections by the same (rectangle) rule as the signal's
        # (the grid is uniform: u = θ − window middle is the same in every window)
        u = (np.arange(per) * (span / per) - 0.5 * span)[:, None] ** _POWERS
        ramps = np.stack([cos @ u, sin @ u], axis=-1) * (2.0 / per)
        # window means by the trapezoid rule over the closed window: exact for a polynomial
        # trend of degree ≤ 1 plus a band-limited periodic part (the rectangle rule errs by
        # half a sample of the trend's slope)
        ends = signal.values[per : n + 1 : per]
        mean = x.mean(axis=1) + 0.5 * (ends - x[:, 0]) / per
        trend = mean_trend(theta[:, 0], mean, span, pairs=span < 4 * math.pi)
        a, b = remove_trend(a, b, trend, ramps)
        t_start = signal.time[0:n:per]
        t_end = signal.time[per : n + 1 : per]
        out[order] = TrackedOrder(
            signal=signal.name,
            order=float(order),
            start=theta[:, 0].copy(),
            time=0.5 * (t_start + t_end),
            speed=span / (t_end - t_start),
            amplitude=np.hypot(a, b),
            phase=np.arctan2(-b, a),
            mean=mean,
        )
    return out


@dataclass(frozen=True)
class OrderCut:
    """Order amplitude vs crank speed, averaged in speed bins.

    Parameters
    ----------
    signal : str
        The signal.
    order : float
        Engine order. [-]
    speed : ndarray
        Bin centres of crank speed. [rad/s]
    amplitude : ndarray
        Mean amplitude per bin, in ``convention``.
    count : ndarray
        Windows per bin. [-]
    convention : str
        ``peak`` (0-peak), ``peak-peak`` or ``rms``.
    unit : str
        Unit of the amplitude (SI).
    """

    signal: str
    order: float
    speed: NDArray
    amplitude: NDArray
    count: NDArray
    convention: str = "peak"
    unit: str = ""

    def plot(self, ax=None):
        """Draw the cut over engine speed (``validation_plots.order_cut``); return the axis."""
        # deferred: the figures load matplotlib; the analysis needs none of it
        from torsionkit.reports.validation_plots import order_cut

        return order_cut(self, ax=ax)

    def to_dataframe(self) -> pd.DataFrame:
        """Return the cut as a table: speed_rpm, speed_rad_s, amplitude, count."""
        return pd.DataFrame(
            {
                "signal": self.signal,
                "order": self.order,
                "speed_rpm": self.speed * 30 / math.pi,
                "speed_rad_s": self.speed,
                "amplitude": self.amplitude,
                "count": self.count,
            }
        )

    def peak(self) -> tuple[float, float]:
        """Speed [rad/s] and amplitude of the highest bin."""
        k = int(np.argmax(self.amplitude))
        return float(self.speed[k]), float(self.amplitude[k])


def order_cut(
    tracked: TrackedOrder,
    bin_width: float = 25 * math.pi / 30,
    convention: Convention = "peak",
    unit: str = "",
    edges: NDArray | None = None,
) -> OrderCut:
    """Average a tracked order's window amplitudes in bins of crank speed.

    Parameters
    ----------
    tracked : TrackedOrder
        Window amplitudes (0-peak) and speeds.
    bin_width : float
        Width of the speed bins (default 25 rpm). [rad/s]
    convention : {"peak", "peak-peak", "rms"}
        Amplitude convention of the result.
    unit : str
        Unit of the signal, for labels.
    edges : ndarray, optional
        Bin edges to use instead (for comparing two cuts bin by bin). [rad/s]
    """
    if convention not in FROM_PEAK:
        raise ValueError(f"convention must be one of {list(FROM_PEAK)} (got {convention!r})")
    speed = tracked.speed
    if edges is None:
        lo = math.floor(speed.min() / bin_width) * bin_width
        hi = math.ceil(speed.max() / bin_width) * bin_width + 1e-9
        edges = np.arange(lo, hi + bin_width, bin_width)
    which = np.digitize(speed, edges) - 1
    centres, means, counts = [], [], []
    for k in range(len(edges) - 1):
        sel = which == k
        if sel.any():
            centres.append(0.5 * (edges[k] + edges[k + 1]))
            means.append(tracked.amplitude[sel].mean())
            counts.append(int(sel.sum()))
    return OrderCut(
        tracked.signal,
        tracked.order,
        np.array(centres),
        np.array(means) * FROM_PEAK[convention],
        np.array(counts),
        convention,
        unit,
    )


def trend_curve(signal: AngleSignal, span: float = 4 * math.pi) -> NDArray:
    """Return the mean's trend at every sample of ``signal`` (unit of the signal).

    Window means over ``span`` (default two revolutions: orthogonal to every multiple of order
    0.5) give the trend polynomial of each window (``fourier.mean_trend``); the samples after
    the last whole window take the last window's polynomial.
    """
    spr = signal.samples_per_rev
    per = round(spr * span / (2 * math.pi))
    count = (signal.values.size - 1) // per
    if count < 1:
        return np.full(signal.values.size, float(np.mean(signal.values)))
    n = count * per
    x = signal.values[:n].reshape(count, per)
    mean = x.mean(axis=1) + 0.5 * (signal.values[per : n + 1 : per] - x[:, 0]) / per
    coef = mean_trend(signal.theta[:n:per], mean, span)
    u = np.arange(signal.values.size - (count - 1) * per) * (span / per) - 0.5 * span
    powers = u[None, :] ** _POWERS[:, None]
    trend = (coef[:-1] @ powers[:, :per]).ravel()
    return np.concatenate([trend, coef[-1] @ powers])


@dataclass(frozen=True)
class OrderMap:
    """Order spectra vs crank speed (a waterfall / rpm-order map).

    Parameters
    ----------
    signal : str
        The signal.
    orders : ndarray
        Order axis (resolution 1/revolutions per block). [-]
    speed : ndarray
        Mean crank speed of each block. [rad/s]
    time : ndarray
        Middle time of each block. [s]
    amplitude : ndarray
        Amplitude (speed × order), Hann window, amplitude-corrected, in ``convention``.
    convention : str
        Amplitude convention.
    """

    signal: str
    orders: NDArray
    speed: NDArray
    time: NDArray
    amplitude: NDArray
    convention: str = "peak"

    def to_xarray(self):
        """Return the map as an ``xarray.DataArray`` over (block, order), ``speed`` per block."""
        # deferred: xarray loads only for this export
        import xarray as xr

        return xr.DataArray(
            self.amplitude,
            dims=("block", "order"),
            coords={
                "block": np.arange(self.speed.size),
                "speed": ("block", self.speed, {"units": "rad/s"}),
                "rpm": ("block", self.speed * 30 / np.pi, {"units": "rpm"}),
                "time": ("block", self.time, {"units": "s"}),
                "order": self.orders,
            },
            name=self.signal,
            attrs={"convention": self.convention},
        )

    def plot(self, ax=None, unit: str = "", scale: float = 1.0):
        """Draw the rpm-order map (:func:`~torsionkit.reports.validation_plots.order_map_plot`).

        ``unit`` labels the colour bar, ``scale`` multiplies the amplitudes (e.g. 30/π for rpm).
        """
        # deferred: the figures load matplotlib; the analysis needs none of it
        from torsionkit.reports.validation_plots import order_map_plot

        return order_map_plot(self, ax=ax, unit=unit, scale=scale)


def order_map(
    signal: AngleSignal,
    revolutions: int = 8,
    overlap: float = 0.5,
    convention: Convention = "peak",
    max_order: float | None = None,
) -> OrderMap:
    """Order spectra of blocks of ``revolutions`` crank revolutions (Hann window).

    Parameters
    ----------
    signal : AngleSignal
        The signal on a uniform crank-angle grid.
    revolutions : int
        Revolutions per block; order resolution 1/revolutions. [-]
    overlap : float
        Block overlap, 0 ≤ overlap < 1. [-]
    convention : {"peak", "peak-peak", "rms"}
        Amplitude convention.
    max_order : float, optional
        Highest order kept (default: 0.4 × samples per revolution). [-]

    The mean's trend (:func:`trend_curve`) is subtracted before the blocks are windowed, as the
    order cuts remove it per window: a ramp under the Hann window leaks into the low orders.
    """
    spr = signal.samples_per_rev
    n = revolutions * spr
    hop = max(1, round(n * (1 - overlap)))
    starts = np.arange(0, signal.values.size - n, hop)
    if starts.size == 0:
        raise NumericalError(f"{signal.name}: shorter than one block of {revolutions} revolutions")
    window = np.hanning(n + 1)[:-1]
    values = signal.values - trend_curve(signal)
    blocks = np.stack([values[s : s + n] for s in starts])
    blocks = blocks - blocks.mean(axis=1, keepdims=True)
    spectrum = np.abs(np.fft.rfft(blocks * window, axis=1)) * 2 / window.sum()
    orders = np.arange(spectrum.shape[1]) / revolutions
    top = 0.4 * spr if max_order is None else max_order
    keep = orders <= top
    t0 = signal.time[starts]
    t1 = signal.time[starts + n]
    return OrderMap(
        signal.name,
        orders[keep],
        2 * math.pi * revolutions / (t1 - t0),
        0.5 * (t0 + t1),
        spectrum[:, keep] * FROM_PEAK[convention],
        convention,
    )
