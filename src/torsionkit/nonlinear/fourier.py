"""Fourier analysis in crank angle (the paper's on-the-fly Fourier block, PHYSICS.md §6).

a_k, b_k = (2/Θ)∫ x·cos(kθ), x·sin(kθ) dθ over windows of crank angle Θ (one revolution for
integer orders, two for half orders), integrated in **angle**, not time, so that a speed sweep
does not bias the result. Amplitudes are 0-peak; the phase is that of x = A·cos(kθ + φ).
"""

from __future__ import annotations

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
