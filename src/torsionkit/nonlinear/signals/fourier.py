"""Fourier analysis in crank angle (the paper's on-the-fly Fourier block).

a_k, b_k = (2/Θ)∫ x·cos(kθ), x·sin(kθ) dθ over windows of crank angle Θ (one revolution for
integer orders, two for half orders), integrated in **angle**, not time, so that a speed sweep
does not bias the result. Amplitudes are 0-peak; the phase is that of x = A·cos(kθ + φ).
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


def window_for(order: float) -> float:
    """Crank-angle window for an order: 2π for integer orders, 4π for half orders. [rad]"""
    return 2 * math.pi if float(order).is_integer() else 4 * math.pi


def angle_fourier(theta: ArrayLike, signal: ArrayLike, order: float) -> OrderWindows:
    """Order ``order`` of ``signal`` over consecutive whole windows of crank angle.

    Parameters
    ----------
    theta : array_like
        Monotonically increasing crank angle of the samples. [rad]
    signal : array_like
        The signal at those angles.
    order : float
        Engine order (multiples of 0.5). [-]
    """
    theta = np.asarray(theta, float)
    x = np.asarray(signal, float)
    if theta.size != x.size or theta.size < 4:
        raise ValueError("theta and signal must have the same length (at least 4 samples)")
    if np.any(np.diff(theta) <= 0):
        raise ValueError("crank angle must increase monotonically")
    span = window_for(order)
    first = math.ceil(theta[0] / span - 1e-9) * span
    count = int((theta[-1] - first) // span + 1e-9)
    starts, amps, phases, means = [], [], [], []
    for w in range(count):
        a0 = first + w * span
        grid = np.linspace(a0, a0 + span, 2049)
        values = np.interp(grid, theta, x)
        c = np.trapezoid(values * np.cos(order * grid), grid) * 2 / span
        s = np.trapezoid(values * np.sin(order * grid), grid) * 2 / span
        starts.append(a0)
        amps.append(math.hypot(c, s))
        phases.append(math.atan2(-s, c))
        means.append(np.trapezoid(values, grid) / span)
    return OrderWindows(order, np.array(starts), np.array(amps), np.array(phases), np.array(means))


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
    """

    def __init__(self, rows: dict[str, NDArray], crank_row: NDArray, orders):
        self.names = list(rows)
        self.rows = np.array([rows[n] for n in self.names]).reshape(len(rows), -1)
        self.crank_row = np.asarray(crank_row, float)
        self.orders = [float(k) for k in orders]
        self.spans = sorted({window_for(k) for k in self.orders})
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
        slope = (x1 - x0) / width[:, None]
        # Each segment's share of the window integrals, then their sums per window: the windows
        # are runs of consecutive segments (the crank angle increases in a run).
        mean = 0.5 * (x0 + x1) * width[:, None]
        terms = []
        for j, k in enumerate(self.orders):
            if window_for(k) != span:
                continue
            angle = k * th
            cos, sin = np.cos(angle), np.sin(angle)
            ca, cb = kept(cos[:-1])[:, None], kept(cos[1:])[:, None]
            sa, sb = kept(sin[:-1])[:, None], kept(sin[1:])[:, None]
            c = (x1 * sb - x0 * sa) / k + slope * (cb - ca) / k**2
            s = -(x1 * cb - x0 * ca) / k + slope * (sb - sa) / k**2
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
        """Completed windows per (signal, order); the first and the open last window dropped."""
        out = {}
        for j, k in enumerate(self.orders):
            span = window_for(k)
            rows = self.done[span][1:]  # the first window started mid-way
            start = np.array([r[0] for r in rows])
            t0 = np.array([r[1] for r in rows])
            t1 = np.array([r[2] for r in rows])
            for i, name in enumerate(self.names):
                c = np.array([r[3][i, j, 0] for r in rows]) * 2 / span
                s = np.array([r[3][i, j, 1] for r in rows]) * 2 / span
                out[(name, k)] = TrackedOrder(
                    name,
                    k,
                    start,
                    0.5 * (t0 + t1),
                    span / np.maximum(t1 - t0, 1e-300) if rows else np.zeros(0),
                    np.hypot(c, s),
                    np.arctan2(-s, c),
                    np.array([r[4][i] for r in rows]) / span,
                )
        return out
