"""Shaft angle and speed from the pulses of a toothed wheel (encoder or tacho).

The sensor voltage passes a Schmitt trigger (a threshold with hysteresis, so noise near the
threshold gives no false edges); each rising edge is timed where the signal crosses the threshold,
interpolated linearly between the two samples around it (sub-sample timing, far finer than the
sampling interval). A missing-tooth gap (e.g. 60-2) is recognized by its longer interval and gives
the angle reference; its interval counts ``missing + 1`` pitches.

Speed from edges is Δθ/Δt per interval, i.e. the time average over the interval, assigned to its
middle. As a function of angle this is a moving average over one pitch: order k is attenuated by
sinc(k·Δθ/2) = sin(kπ/z)/(kπ/z) on a wheel of z pitches (order 2 on 60 teeth: -0.016 dB), which
:func:`pitch_attenuation` gives for correction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import PchipInterpolator

from torsionkit.errors import NumericalError


@dataclass(frozen=True)
class ToothedWheel:
    """A toothed wheel and its sensor.

    Parameters
    ----------
    teeth : int
        Tooth positions per revolution, the missing ones included (60 for a 60-2 wheel). [-]
    missing : int
        Missing teeth in the reference gap (0: no gap, the first edge is the reference). [-]
    offset : float
        Shaft angle of the first edge after the gap (or of the first edge). [rad]
    threshold : float
        Trigger level of the sensor signal. [V]
    hysteresis : float
        Total hysteresis band around the threshold. [V]
    """

    teeth: int
    missing: int = 0
    offset: float = 0.0
    threshold: float = 2.5
    hysteresis: float = 1.0

    def __post_init__(self):
        if self.teeth < 2 or self.missing < 0 or self.missing >= self.teeth - 1:
            raise ValueError(
                "a wheel needs teeth ≥ 2 and 0 ≤ missing < teeth - 1 "
                f"(got teeth {self.teeth}, missing {self.missing})"
            )
        for name in ("offset", "threshold", "hysteresis"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"{name} must be finite (got {getattr(self, name)})")
        if self.hysteresis < 0:
            raise ValueError(f"hysteresis must be ≥ 0 V (got {self.hysteresis})")

    @property
    def pitch(self) -> float:
        """Angle between two tooth positions. [rad]"""
        return 2 * math.pi / self.teeth


def edge_times(time: ArrayLike, signal: ArrayLike, threshold: float, hysteresis: float) -> NDArray:
    """Return the times of the rising edges of ``signal`` through a Schmitt trigger. [s]

    The trigger switches high above ``threshold + hysteresis/2`` and low below
    ``threshold - hysteresis/2``; each low→high switch is timed at the last crossing of
    ``threshold`` before it, interpolated linearly between the two samples around it.

    Parameters
    ----------
    time : array_like
        Sample times, increasing. [s]
    signal : array_like
        Sensor signal. [V]
    threshold : float
        Trigger level. [V]
    hysteresis : float
        Total band of the trigger. [V]
    """
    t = np.asarray(time, float)
    x = np.asarray(signal, float)
    high, low = threshold + 0.5 * hysteresis, threshold - 0.5 * hysteresis
    above, below = x > high, x < low
    index = np.where(above | below, np.arange(x.size), -1)
    last = np.maximum.accumulate(index)
    # before the first sample outside the band the state is unknown: taken high, so that the
    # first edge needs the signal to have been low first
    state = np.where(last >= 0, above[np.maximum(last, 0)], True)
    switch = np.flatnonzero(~state[:-1] & state[1:]) + 1  # first sample in the high state
    cross = np.flatnonzero((x[:-1] < threshold) & (x[1:] >= threshold))
    k = np.searchsorted(cross, switch, side="right") - 1
    keep = k >= 0
    j = cross[k[keep]]
    frac = (threshold - x[j]) / (x[j + 1] - x[j])
    return t[j] + frac * (t[j + 1] - t[j])


@dataclass(frozen=True)
class ShaftAngle:
    """Shaft angle at the edges of its wheel.

    Parameters
    ----------
    time : ndarray
        Edge times. [s]
    angle : ndarray
        Unwrapped shaft angle at each edge, the wheel's offset included. [rad]
    wheel : ToothedWheel
        The wheel.
    """

    time: NDArray
    angle: NDArray
    wheel: ToothedWheel

    def speed(self) -> tuple[NDArray, NDArray, NDArray]:
        """Interval speeds Δθ/Δt: (middle times [s], middle angles [rad], speeds [rad/s])."""
        dt = np.diff(self.time)
        da = np.diff(self.angle)
        return (
            0.5 * (self.time[1:] + self.time[:-1]),
            0.5 * (self.angle[1:] + self.angle[:-1]),
            da / dt,
        )

    def angle_at(self, time: ArrayLike) -> NDArray:
        """Shaft angle at ``time``, monotone cubic (PCHIP) between the edges. [rad]"""
        return PchipInterpolator(self.time, self.angle, extrapolate=False)(time)

    def time_at(self, angle: ArrayLike) -> NDArray:
        """Time at which the shaft reaches ``angle``, monotone cubic between the edges. [s]"""
        return PchipInterpolator(self.angle, self.time, extrapolate=False)(angle)


def wheel_angle(edges: ArrayLike, wheel: ToothedWheel, name: str = "encoder") -> ShaftAngle:
    """Unwrapped shaft angle at each edge of ``wheel``.

    With a gap, the edges before the first gap are dropped and the first edge after it is at the
    wheel's offset; every gap must come after ``teeth - missing`` edges (else the signal lost or
    gained edges, and a :class:`~torsionkit.errors.NumericalError` says where).

    Parameters
    ----------
    edges : array_like
        Edge times. [s]
    wheel : ToothedWheel
        The wheel.
    name : str
        Channel name for messages.
    """
    t = np.asarray(edges, float)
    if t.size < 4:
        raise NumericalError(f"{name}: only {t.size} edges found; check threshold and hysteresis")
    dt = np.diff(t)
    if wheel.missing == 0:
        pitches = np.ones_like(dt)
        start = 0
    else:
        # interval ratio to the neighbours' median: 1 on a tooth, missing + 1 at the gap
        pad = np.pad(dt, 2, mode="edge")
        neighbours = np.median(np.stack([pad[0:-4], pad[1:-3], pad[3:-1], pad[4:]]), axis=0)
        ratio = dt / neighbours
        gap = ratio > 1 + 0.5 * wheel.missing + 0.25
        gaps = np.flatnonzero(gap)
        if gaps.size == 0:
            raise NumericalError(
                f"{name}: no missing-tooth gap found (wheel {wheel.teeth}-{wheel.missing}); "
                f"largest interval ratio {ratio.max():.3g}"
            )
        expected = wheel.teeth - wheel.missing
        between = np.diff(gaps)
        wrong = np.flatnonzero(between != expected)
        if wrong.size:
            k = gaps[wrong[0]]
            raise NumericalError(
                f"{name}: {between[wrong[0]]} edges between the gaps at t = {t[k]:.6g} s and "
                f"{t[gaps[wrong[0] + 1]]:.6g} s, expected {expected} (lost or extra edges)"
            )
        pitches = np.where(gap, wheel.missing + 1, 1.0)
        start = gaps[0] + 1
    angle = wheel.offset + wheel.pitch * np.concatenate([[0.0], np.cumsum(pitches[start:])])
    return ShaftAngle(t[start:], angle, wheel)


def pitch_attenuation(order: float, wheel: ToothedWheel) -> float:
    """Attenuation of order ``order`` by the pitch average of edge speeds: sinc(kΔθ/2). [-]"""
    half = 0.5 * order * wheel.pitch
    return math.sin(half) / half if half else 1.0


def wheel_signal(
    angle: ArrayLike,
    wheel: ToothedWheel,
    high: float = 5.0,
    low: float = 0.0,
    duty: float = 0.5,
    ramp: float = 0.1,
) -> NDArray:
    """Sensor voltage of ``wheel`` at shaft angles ``angle`` [rad]: ``high`` on a tooth. [V]

    A tooth spans ``duty`` of its pitch, centred on its rise: the voltage ramps linearly from
    ``low`` to ``high`` over ``ramp`` of a pitch, crossing the middle at the tooth position, and
    back down ``duty`` of a pitch later (a sensor's finite edge steepness). The ``missing`` tooth
    positions before the reference (at ``offset``) are missing.
    """
    phase = (np.asarray(angle, float) - wheel.offset) / wheel.pitch + 0.5 * ramp
    tooth = np.floor(phase)
    index = np.mod(tooth, wheel.teeth)
    frac = phase - tooth  # rise over [0, ramp], fall over [duty, duty + ramp]
    rise = np.clip(frac / ramp, 0.0, 1.0) if ramp > 0 else (frac >= 0).astype(float)
    fall = np.clip((frac - duty) / ramp, 0.0, 1.0) if ramp > 0 else (frac >= duty).astype(float)
    level = np.where(index < wheel.teeth - wheel.missing, rise - fall, 0.0)
    return low + (high - low) * level
