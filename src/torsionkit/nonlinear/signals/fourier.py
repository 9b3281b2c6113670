"""Fourier analysis in crank angle (the paper's on-the-fly Fourier block).

a_k, b_k = (2/Θ)∫ x·cos(kθ), x·sin(kθ) dθ over windows of crank angle Θ (one revolution for
integer orders, two for half orders), integrated in **angle**, not time, so that a speed sweep
does not bias the result. Amplitudes are 0-peak; the phase is that of x = A·cos(kθ + φ).

**The mean's trend.** During a run-up the signal's mean (the mean speed, a mean torque) rises
within each window. A ramp s·u (u = θ − window middle) projects onto the sine of every order:
b_k gains −2s/k, a false order component (at 200 rpm/s and 1000 rpm, order 2 of the engine speed
gains 1.9 rpm). Every per-window analysis here therefore removes the mean's trend first: the
trend is the polynomial whose averages over the neighbouring windows are their means
(:func:`mean_trend`: degree 4 from five windows; for one-revolution windows degree 5 from six
means of two consecutive revolutions, which the half orders do not touch), and its projection
onto cos kθ and sin kθ, integrated by the same rule as the signal's, is subtracted
(:func:`trend_projections`, :func:`remove_trend`). Window means over whole windows are
orthogonal to every order the window resolves (all integer orders over one revolution, all
multiples of 0.5 over two), so orders that are not tracked do not enter the trend; a per-window
least-squares fit of mean, slope and the tracked orders only would let an untracked order j
leak into the slope and from there into order k by 6·B_j/(π²·j·k) of its sine amplitude B_j.
What is left is the trend's higher derivatives, and an amplitude that changes within the window
(a resonance passed quickly).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray


@dataclass(frozen=True)
class OrderWindows:
    """Order amplitude and phase per crank-angle window.

    Parameters
    ----------
    order : float
        Engine order. [-]
    start : ndarray
        Crank angle at each window's start. [rad]
    amplitude : ndarray
        0-peak amplitude per window (unit of the signal).
    phase : ndarray
        Phase φ of A·cos(kθ + φ) per window. [rad]
    mean : ndarray
        Window mean of the signal (e.g. the window mean speed).
    """

    order: float
    start: NDArray
    amplitude: NDArray
    phase: NDArray
    mean: NDArray


def window_for(order: float, cycle: bool = False) -> float:
    """Crank-angle window for an order: 2π for integer orders, 4π for half orders. [rad]

    ``cycle``: 4π (a four-stroke engine's cycle) for every order, orthogonal to every multiple
    of order 0.5, so that half orders (cylinder-to-cylinder differences) do not leak into the
    integer orders, at half the time resolution.
    """
    return 4 * math.pi if cycle or not float(order).is_integer() else 2 * math.pi


#: Windows whose means define the trend at each window: a polynomial of degree one less.
TREND_WINDOWS = 5

#: Pairs of consecutive windows whose means define the trend of one-revolution windows.
TREND_PAIRS = 6

#: Highest power of a trend polynomial within a window.
TREND_DEGREE = max(TREND_WINDOWS, TREND_PAIRS) - 1


def mean_trend(start: ArrayLike, mean: ArrayLike, span: float, pairs: bool = False) -> NDArray:
    """Polynomial trend of the signal's mean around each window's middle, from the window means.

    Within window w the trend is ``Σ_n p_wn·uⁿ`` (u = θ − window middle): the polynomial whose
    averages over the windows nearest to w (w in the middle where it can be) are their means,
    so exact for a trend of its degree: :data:`TREND_WINDOWS` windows (degree 4). With ``pairs``
    the averages are those of two consecutive windows, :data:`TREND_PAIRS` of them (degree 5):
    a window of one revolution is not orthogonal to the half orders, two are. A run of fewer
    consecutive windows takes a polynomial of lower degree; a lone window (or pair) a constant.

    Parameters
    ----------
    start : array_like
        Crank angle at each window's start, increasing; consecutive windows are ``span`` apart.
        [rad]
    mean : array_like
        Window mean of the signal (unit of the signal).
    span : float
        Window angle Θ. [rad]
    pairs : bool
        Fit the means of pairs of consecutive windows.

    Returns
    -------
    ndarray
        Coefficients p_wn, windows × (TREND_DEGREE + 1) [unit/radⁿ].
    """
    start = np.asarray(start, float)
    m = np.asarray(mean, float)
    coef = np.zeros((m.size, TREND_DEGREE + 1))
    coef[:, 0] = m
    if m.size == 0:
        return coef
    breaks = np.flatnonzero(np.abs(np.diff(start) - span) > 1e-9 * span) + 1
    for run in np.split(np.arange(m.size), breaks):
        if pairs and run.size > 1:  # centred between their windows, two spans wide
            values, shift, half = 0.5 * (m[run[:-1]] + m[run[1:]]), 0.5, 1.0
            size = min(TREND_PAIRS, values.size)
        else:
            values, shift, half = m[run], 0.0, 0.5
            size = min(TREND_WINDOWS, values.size)
        powers = np.arange(size)
        scale = span ** powers.astype(float)
        w = np.arange(run.size)
        first = np.clip(w - size // 2, 0, values.size - size)  # the stencil's first average
        for offset in np.unique(first - w):
            centre = offset + shift + powers  # the averages' middles, in spans from w's middle
            # averages of uⁿ (u in spans) over [c − h, c + h]: ((c + h)ⁿ⁺¹ − (c − h)ⁿ⁺¹)/(2h(n + 1))
            hi = (centre[:, None] + half) ** (powers + 1)
            lo = (centre[:, None] - half) ** (powers + 1)
            weights = np.linalg.inv((hi - lo) / (2 * half * (powers + 1)))
            sel = w[first - w == offset]
            coef[run[sel], :size] = values[first[sel, None] + powers] @ weights.T / scale
    return coef


def trend_projections(start: ArrayLike, span: float, order: float) -> NDArray:
    """Projections (2/Θ)∫ uⁿ·{cos kθ, sin kθ} dθ over whole windows, exact. [radⁿ]

    u = θ − window middle, n = 0 … :data:`TREND_DEGREE`. Returns an array windows × (degree + 1)
    × 2 (cosine, sine).
    """
    a = np.asarray(start, float)
    half = 0.5 * span
    k = float(order)
    out = np.zeros((a.size, TREND_DEGREE + 1, 2))
    for theta, u, sign in ((a + span, half, 1.0), (a, -half, -1.0)):
        # ∫ uⁿ e^{ikθ} dθ by parts: e^{ikθ} Σ_j (−1)^j n!/(n−j)! u^{n−j} / (ik)^{j+1}
        e = np.exp(1j * k * theta)
        for n in range(TREND_DEGREE + 1):
            total = np.zeros(a.size, complex)
            factor = 1.0
            for j in range(n + 1):
                total += (-1) ** j * factor * u ** (n - j) / (1j * k) ** (j + 1)
                factor *= n - j
            value = e * total
            out[:, n, 0] += sign * value.real
            out[:, n, 1] += sign * value.imag
    return out * (2 / span)


def remove_trend(
    a: NDArray, b: NDArray, trend: NDArray, projections: NDArray
) -> tuple[NDArray, NDArray]:
    """Cosine and sine coefficients with the trend's projections subtracted (see module doc).

    ``trend`` from :func:`mean_trend`, ``projections`` (windows × powers × 2) of the powers of
    u onto cos kθ and sin kθ by the rule that gave ``a`` and ``b``.
    """
    n = min(trend.shape[1], projections.shape[1])
    return (
        a - np.sum(trend[:, :n] * projections[:, :n, 0], axis=1),
        b - np.sum(trend[:, :n] * projections[:, :n, 1], axis=1),
    )


def angle_fourier(
    theta: ArrayLike, signal: ArrayLike, order: float, cycle: bool = False
) -> OrderWindows:
    """Order ``order`` of ``signal`` over consecutive whole windows of crank angle.

    The signal is taken linear in crank angle between samples and integrated exactly, as by
    :class:`OrderTracker` (the two agree to round-off on the same samples); the mean's trend is
    removed per window (see the module docstring).

    Parameters
    ----------
    theta : array_like
        Monotonically increasing crank angle of the samples. [rad]
    signal : array_like
        The signal at those angles.
    order : float
        Engine order (multiples of 0.5). [-]
    cycle : bool
        Windows of an engine cycle (4π) for every order (see :func:`window_for`).
    """
    theta = np.asarray(theta, float)
    x = np.asarray(signal, float)
    if theta.size != x.size or theta.size < 4:
        raise ValueError("theta and signal must have the same length (at least 4 samples)")
    if np.any(np.diff(theta) <= 0):
        raise ValueError("crank angle must increase monotonically")
    span = window_for(order, cycle)
    first = math.ceil(theta[0] / span - 1e-9) * span
    count = max(int((theta[-1] - first) // span + 1e-9), 0)
    starts = first + span * np.arange(count)
    if count == 0:
        empty = np.zeros(0)
        return OrderWindows(order, starts, empty, empty, empty)
    # the linear interpolant between the samples, split at the window bounds, integrated
    # exactly (as the on-the-fly OrderTracker integrates it)
    bounds = first + span * np.arange(count + 1)
    inner = theta[(theta > bounds[0]) & (theta < bounds[-1])]
    th = np.unique(np.concatenate([bounds, inner]))  # a sample on a bound: one point
    xx = np.interp(th, theta, x)
    a, b, xa, xb = th[:-1], th[1:], xx[:-1], xx[1:]
    window = np.minimum(((0.5 * (a + b) - first) // span).astype(np.int64), count - 1)
    c, s = _linear_segment_integrals(a, b, xa, xb, order)
    total = np.bincount(window, 0.5 * (xa + xb) * (b - a), minlength=count)
    c = np.bincount(window, c, minlength=count) * 2 / span
    s = np.bincount(window, s, minlength=count) * 2 / span
    means = total / span
    trend = mean_trend(starts, means, span, span < 4 * math.pi)
    c, s = remove_trend(c, s, trend, trend_projections(starts, span, order))
    return OrderWindows(order, starts, np.hypot(c, s), np.arctan2(-s, c), means)


def _linear_segment_integrals(a, b, xa, xb, k: float):
    """∫ x·cos kθ and ∫ x·sin kθ over [a, b] for x linear from xa to xb (exact)."""
    m = (xb - xa) / (b - a)
    ca, cb, sa, sb = np.cos(k * a), np.cos(k * b), np.sin(k * a), np.sin(k * b)
    c = (xb * sb - xa * sa) / k + m * (cb - ca) / k**2
    s = -(xb * cb - xa * ca) / k + m * (sb - sa) / k**2
    return c, s


@dataclass(frozen=True)
class TrackedOrder:
    """Order amplitude and phase of one signal per crank-angle window, computed during a run.

    Parameters
    ----------
    signal : str
        The tracked signal (a DOF's speed [rad/s] or an element's relative angle [rad]).
    order : float
        Engine order. [-]
    start : ndarray
        Crank angle at each window's start. [rad]
    time : ndarray
        Time at each window's middle. [s]
    speed : ndarray
        Mean crank speed over each window (window angle over its duration). [rad/s]
    amplitude : ndarray
        0-peak amplitude per window (unit of the signal).
    phase : ndarray
        Phase φ of A·cos(kθ + φ) per window. [rad]
    mean : ndarray
        Window mean of the signal.
    """

    signal: str
    order: float
    start: NDArray
    time: NDArray
    speed: NDArray
    amplitude: NDArray
    phase: NDArray
    mean: NDArray


class OrderTracker:
    """On-the-fly Fourier analysis of signals over crank-angle windows, fed chunk by chunk.

    Each signal is linear in the state (a row ``r`` over y: x = r·y). Between two recorded steps
    the signal is taken linear in crank angle and its products with cos kθ and sin kθ are
    integrated exactly; a window boundary inside a segment splits it. Completed windows are kept;
    nothing of the time history needs to be stored.

    Parameters
    ----------
    rows : dict
        Signal name → row over the state vector.
    crank_row : ndarray
        Row of the crank angle over the state vector (angle relative to the block). [rad/rad]
    orders : sequence of float
        Orders to track for every signal (multiples of 0.5). [-]
    cycle : bool
        Windows of an engine cycle (4π) for every order (see :func:`window_for`).
    """

    def __init__(self, rows: dict[str, NDArray], crank_row: NDArray, orders, cycle: bool = False):
        self.cycle = bool(cycle)
        self.names = list(rows)
        self.rows = np.array([rows[n] for n in self.names]).reshape(len(rows), -1)
        self.crank_row = np.asarray(crank_row, float)
        self.orders = [float(k) for k in orders]
        self.spans = sorted({window_for(k, self.cycle) for k in self.orders})
        self.last: tuple[float, float, NDArray] | None = None
        # per span: current window index, its start time, accumulators per (signal, order)
        self.state = {
            span: {
                "index": None,
                "t0": 0.0,
                "acc": np.zeros((len(self.names), len(self.orders), 3)),
                "mean": np.zeros(len(self.names)),
            }
            for span in self.spans
        }
        self.done: dict[float, list] = {span: [] for span in self.spans}

    def feed(self, time: NDArray, states: NDArray) -> None:
        """Add recorded steps: ``time`` [s] and the state rows ``states`` (steps × len(y))."""
        if time.size == 0:
            return
        theta = states[:, : self.crank_row.size] @ self.crank_row
        x = states[:, : self.rows.shape[1]] @ self.rows.T
        if self.last is not None:
            t_prev, th_prev, x_prev = self.last
            time = np.concatenate([[t_prev], time])
            theta = np.concatenate([[th_prev], theta])
            x = np.vstack([x_prev, x])
        self.last = (float(time[-1]), float(theta[-1]), x[-1].copy())
        if time.size < 2:
            return
        for span in self.spans:
            self._segments(span, time, theta, x)

    def _segments(self, span, time, theta, x) -> None:
        st = self.state[span]
        # Split at window boundaries inside the chunk (crank angle increases in a run).
        first = math.floor(theta[0] / span) + 1
        last = math.floor(theta[-1] / span)
        bounds = np.arange(first, last + 1) * span
        if bounds.size:
            # keep the steps' order; a boundary equal to a sample is harmless (zero segment)
            th = np.concatenate([theta, bounds])
            order = np.argsort(th, kind="stable")
            th = th[order]
            tt = np.interp(th, theta, time)
            xx = np.column_stack([np.interp(th, theta, x[:, j]) for j in range(x.shape[1])])
        else:
            th, tt, xx = theta, time, x
        width = th[1:] - th[:-1]
        keep = width > 0
        if keep.all():

            def kept(values):
                return values

        else:

            def kept(values):
                return values[keep]

        a, b, x0, x1 = kept(th[:-1]), kept(th[1:]), kept(xx[:-1]), kept(xx[1:])
        t_a, width = kept(tt[:-1]), kept(width)
        index = np.floor((0.5 * (a + b)) / span).astype(np.int64)
        # Each segment's share of the window integrals, then their sums per window: the windows
        # are runs of consecutive segments (the crank angle increases in a run).
        mean = 0.5 * (x0 + x1) * width[:, None]
        terms = []
        for j, k in enumerate(self.orders):
            if window_for(k, self.cycle) != span:
                continue
            c, s = _linear_segment_integrals(a[:, None], b[:, None], x0, x1, k)
            terms.append((j, c, s))
        steps = np.diff(index)
        if np.any(steps < 0):  # the angle went back: windows as sets of segments
            runs = [np.flatnonzero(index == w) for w in np.unique(index)]
        else:
            cuts = [0, *(np.flatnonzero(steps) + 1).tolist(), index.size]
            runs = [slice(lo, hi) for lo, hi in itertools.pairwise(cuts) if hi > lo]
        for run in runs:
            w = int(index[run][0])
            start_time = float(t_a[run][0])
            if st["index"] is None:
                st["index"], st["t0"] = w, start_time
            if w != st["index"]:
                self._close(span, tt_end=start_time)
                st["index"], st["t0"] = w, start_time
            st["mean"] += np.sum(mean[run], axis=0)
            for j, c, s in terms:
                st["acc"][:, j, 0] += c[run].sum(axis=0)
                st["acc"][:, j, 1] += s[run].sum(axis=0)

    def _close(self, span, tt_end: float) -> None:
        st = self.state[span]
        self.done[span].append(
            (st["index"] * span, st["t0"], tt_end, st["acc"].copy(), st["mean"].copy())
        )
        st["acc"][:] = 0.0
        st["mean"][:] = 0.0

    def result(self) -> dict[tuple[str, float], TrackedOrder]:
        """Completed windows per (signal, order); the first and the open last window dropped.

        The mean's trend is removed per window (see the module docstring).
        """
        out = {}
        for j, k in enumerate(self.orders):
            span = window_for(k, self.cycle)
            rows = self.done[span][1:]  # the first window started mid-way
            start = np.array([r[0] for r in rows], float)
            t0 = np.array([r[1] for r in rows])
            t1 = np.array([r[2] for r in rows])
            ramps = trend_projections(start, span, k)
            for i, name in enumerate(self.names):
                c = np.array([r[3][i, j, 0] for r in rows]) * 2 / span
                s = np.array([r[3][i, j, 1] for r in rows]) * 2 / span
                mean = np.array([r[4][i] for r in rows]) / span
                c, s = remove_trend(c, s, mean_trend(start, mean, span, span < 4 * math.pi), ramps)
                out[(name, k)] = TrackedOrder(
                    name,
                    k,
                    start,
                    0.5 * (t0 + t1),
                    span / np.maximum(t1 - t0, 1e-300) if rows else np.zeros(0),
                    np.hypot(c, s),
                    np.arctan2(-s, c),
                    mean,
                )
        return out
