"""Stop contact of isolators and dual-mass flywheels, found in a periodic solution or a run.

An element with stops (an :class:`~torsionkit.toolkit.laws.isolator.IsolatorTable`, and the
dual-mass flywheel's table derived from it) is at its drive stop while its relative angle
δ > ``stop_drive`` and at its coast stop while δ < ``stop_coast``; there the stop stiffness
carries the torque. Beyond a stop the law is stiff, so a design that reaches it transmits
impacts and the harmonic balance's jumps and unstable points often start there.

- In a harmonic-balance sweep each point's δ(t) is known at the equally spaced instants of the
  period at which the laws are evaluated: the fraction of the period at a stop is the share of
  those instants beyond it (:func:`period_fractions`).
- In a simulated run an impact is an entry into a stop between two accepted steps, its time
  interpolated linearly (:func:`entries`); each contact's largest elastic torque is its peak.

The functions read the results; they change nothing and run no analysis.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from torsionkit.toolkit.laws.isolator import IsolatorTable

RPM = np.pi / 30


def period_fractions(delta: ArrayLike, stop_drive: float, stop_coast: float) -> tuple:
    """Return the fractions of the period beyond the drive and the coast stop.

    Parameters
    ----------
    delta : array_like
        Relative angle at equally spaced instants of one period, samples on the last axis.
        [rad]
    stop_drive, stop_coast : float
        Stop angles (drive > 0 > coast). [rad]

    Returns
    -------
    drive, coast : ndarray
        Share of the instants with δ > ``stop_drive`` and with δ < ``stop_coast``. [-]
    """
    d = np.asarray(delta, float)
    return np.mean(d > stop_drive, axis=-1), np.mean(d < stop_coast, axis=-1)


def entries(time: ArrayLike, delta: ArrayLike, stop_drive: float, stop_coast: float) -> tuple:
    """Return each entry into a stop of a sampled relative angle and the contact it starts.

    Parameters
    ----------
    time : array_like
        Sample times, increasing. [s]
    delta : array_like
        Relative angle at those times. [rad]
    stop_drive, stop_coast : float
        Stop angles (drive > 0 > coast). [rad]

    Returns
    -------
    times : ndarray
        Entry times, interpolated linearly between the last sample inside and the first beyond
        (the first sample's time when the record starts at a stop). [s]
    sides : ndarray
        +1 for the drive stop, −1 for the coast stop. [-]
    spans : list of slice
        The samples of each contact (from its first sample beyond the stop to its last).
    """
    t = np.asarray(time, float)
    d = np.asarray(delta, float)
    times, sides, spans = [], [], []
    for side, beyond, stop in ((1, d > stop_drive, stop_drive), (-1, d < stop_coast, stop_coast)):
        if not beyond.any():
            continue
        for a, b in zip(*_spans(beyond), strict=True):
            if a == 0:
                times.append(float(t[0]))
            else:
                w = (stop - d[a - 1]) / (d[a] - d[a - 1])
                times.append(float(t[a - 1] + w * (t[a] - t[a - 1])))
            sides.append(side)
            spans.append(slice(int(a), int(b)))
    order = np.argsort(times, kind="stable")
    return (
        np.array(times, float)[order],
        np.array(sides, int)[order],
        [spans[k] for k in order],
    )


def _spans(mask: NDArray) -> tuple[NDArray, NDArray]:
    """First and one-past-last index of each run of consecutive samples where ``mask`` holds."""
    edges = np.diff(np.concatenate([[0], np.asarray(mask).astype(np.int8), [0]]))
    return np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)


def _runs(rpm: NDArray, mask: NDArray) -> list[list[float]]:
    """Speed runs [[first, last], …] [rpm] of consecutive points where ``mask`` holds."""
    return [[float(rpm[a]), float(rpm[b - 1])] for a, b in zip(*_spans(mask), strict=True)]


@dataclass(frozen=True)
class StopFractions:
    """Stop contact of one element along a harmonic-balance sweep.

    Parameters
    ----------
    element : str
        The element with stops.
    stop_drive, stop_coast : float
        Its stop angles. [rad]
    speeds : ndarray
        Engine speed per point (arclength order). [rad/s]
    drive, coast : ndarray
        Fraction of each point's period beyond the drive and the coast stop. [-]
    peak_torque : ndarray
        Per point the largest elastic torque magnitude while at a stop (0 where none). [N·m]
    """

    element: str
    stop_drive: float
    stop_coast: float
    speeds: NDArray
    drive: NDArray
    coast: NDArray
    peak_torque: NDArray

    @property
    def fraction(self) -> NDArray:
        """Fraction of each point's period at either stop. [-]"""
        return self.drive + self.coast

    @property
    def reached(self) -> bool:
        """True when some point of the sweep spends part of its period at a stop."""
        return bool((self.fraction > 0).any())

    def to_dict(self) -> dict:
        """JSON-ready: stop angles [deg], the speed runs at each stop [rpm], the largest values."""
        rpm = self.speeds / RPM
        return {
            "stop_drive_deg": float(np.degrees(self.stop_drive)),
            "stop_coast_deg": float(np.degrees(self.stop_coast)),
            "reached": self.reached,
            "points_at_stop": int((self.fraction > 0).sum()),
            "points": int(self.fraction.size),
            "drive_rpm": _runs(rpm, self.drive > 0),
            "coast_rpm": _runs(rpm, self.coast > 0),
            "max_fraction": float(self.fraction.max(initial=0.0)),
            "max_fraction_rpm": float(rpm[np.argmax(self.fraction)]) if self.reached else None,
            "max_torque_nm": float(self.peak_torque.max(initial=0.0)),
            "fraction_per_point": [float(x) for x in self.fraction],
        }


@dataclass(frozen=True)
class StopImpacts:
    """Stop impacts of one element in a simulated run.

    Parameters
    ----------
    element : str
        The element with stops.
    stop_drive, stop_coast : float
        Its stop angles. [rad]
    times : ndarray
        Time of each entry into a stop. [s]
    sides : ndarray
        +1 drive stop, −1 coast stop, per impact. [-]
    peak_torque : ndarray
        Largest elastic torque magnitude of each contact. [N·m]
    duration : float
        Time spent at the stops in all, by the accepted steps. [s]
    """

    element: str
    stop_drive: float
    stop_coast: float
    times: NDArray
    sides: NDArray
    peak_torque: NDArray
    duration: float

    @property
    def count(self) -> int:
        """Number of impacts."""
        return int(self.times.size)

    @property
    def reached(self) -> bool:
        """True when the run reaches a stop."""
        return self.count > 0

    def to_dict(self, limit: int = 50) -> dict:
        """JSON-ready: impacts per stop, the first ``limit`` times [s], the largest torque."""
        return {
            "stop_drive_deg": float(np.degrees(self.stop_drive)),
            "stop_coast_deg": float(np.degrees(self.stop_coast)),
            "reached": self.reached,
            "impacts": self.count,
            "drive_impacts": int((self.sides > 0).sum()),
            "coast_impacts": int((self.sides < 0).sum()),
            "times_s": [float(x) for x in self.times[:limit]],
            "max_torque_nm": float(self.peak_torque.max(initial=0.0)),
            "time_at_stop_s": float(self.duration),
        }


def _with_stops(elements) -> list:
    return [e for e in elements if isinstance(e.law, IsolatorTable)]


def hb_stops(result) -> dict[str, StopFractions]:
    """Stop contact of every element with stops along a harmonic-balance sweep.

    Parameters
    ----------
    result : HBResult
        The sweep (read only; each point's δ(t) at the AFT instants of its period).

    Returns
    -------
    dict
        Element name → :class:`StopFractions`, in element order.
    """
    hb = result.hb
    out = {}
    for e in _with_stops(hb.elements):
        i = hb.names.index(e.name)
        law = e.law
        drive, coast, peak = [], [], []
        for k in range(len(result.branch.solutions)):
            delta = result._point(k)[4][i]
            d, c = period_fractions(delta, law.stop_drive, law.stop_coast)
            drive.append(float(d))
            coast.append(float(c))
            beyond = (delta > law.stop_drive) | (delta < law.stop_coast)
            torque = np.abs(law.elastic_torque(delta[beyond])) if beyond.any() else np.zeros(1)
            peak.append(float(torque.max()))
        out[e.name] = StopFractions(
            e.name,
            float(law.stop_drive),
            float(law.stop_coast),
            np.asarray(result.speeds, float),
            np.array(drive),
            np.array(coast),
            np.array(peak),
        )
    return out


def simulation_stops(result) -> dict[str, StopImpacts]:
    """Stop impacts of every element with stops in a simulated run.

    Parameters
    ----------
    result : SimulationResult
        The run (read only; the relative angle at each accepted step).

    Returns
    -------
    dict
        Element name → :class:`StopImpacts`, in element order.
    """
    dt = result.lowered.drivetrain
    t = np.asarray(result.time, float)
    out = {}
    for e in _with_stops(dt.elements):
        law = e.law
        delta = result.element_angle(e.name)
        times, sides, spans = entries(t, delta, law.stop_drive, law.stop_coast)
        peak = np.array([float(np.abs(law.elastic_torque(delta[s])).max()) for s in spans])
        beyond = (delta > law.stop_drive) | (delta < law.stop_coast)
        steps = np.diff(t, append=t[-1]) if t.size else t
        out[e.name] = StopImpacts(
            e.name,
            float(law.stop_drive),
            float(law.stop_coast),
            times,
            sides,
            peak,
            float(steps[beyond].sum()),
        )
    return out


def stop_lines(stops: dict) -> list[str]:
    """One line of text per element: where it reaches its stops, or that it does not.

    ``stops``: from :func:`hb_stops` or :func:`simulation_stops`.
    """
    lines = []
    for name, s in stops.items():
        if isinstance(s, StopFractions):
            d = s.to_dict()
            if not s.reached:
                lines.append(f"{name}: stops not reached")
                continue
            where = [
                f"{side} stop at {', '.join(_span(r) for r in d[f'{side}_rpm'])} rpm"
                for side in ("drive", "coast")
                if d[f"{side}_rpm"]
            ]
            lines.append(
                f"{name}: AT ITS STOPS: {'; '.join(where)} (up to {d['max_fraction']:.0%} of "
                f"the period at {d['max_fraction_rpm']:.0f} rpm, {d['max_torque_nm']:.0f} N·m "
                "at the stop)"
            )
        else:
            if not s.reached:
                lines.append(f"{name}: stops not reached")
                continue
            d = s.to_dict()
            first = ", ".join(f"{x:.3f}" for x in d["times_s"][:3])
            lines.append(
                f"{name}: STOP IMPACTS: {d['impacts']} ({d['drive_impacts']} drive, "
                f"{d['coast_impacts']} coast), first at {first} s, up to "
                f"{d['max_torque_nm']:.0f} N·m at the stop"
            )
    return lines


def _span(run: list[float]) -> str:
    a, b = run
    return f"{a:.0f}" if abs(b - a) < 0.5 else f"{min(a, b):.0f}-{max(a, b):.0f}"
