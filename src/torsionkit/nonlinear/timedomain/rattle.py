"""Rattle metrics of backlash elements from the simulator's located impacts.

Per backlash element and 0.02 s window (the paper's instrumented backlash): collisions per second,
and per collision the mean relative angular speed and relative angular acceleration at impact.
The paper also averages the contact power ω_rel·τ right after impact; with the MSL ElastoBacklash
continuity cap the contact torque is exactly zero at the instant of first contact, so that metric
is zero when impacts are located exactly. In its place the impact kinetic energy
½·J_eq·ω_rel² is reported (J_eq: the contact's own two-inertia equivalent inertia, referred to the
upstream side), the quantity Crowther et al. found to set impact severity; its rate per window
is ``impact_power_w``. The rattle index of a maneuver phase is the mean impact power over the
phase [W].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from torsionkit.toolkit.laws import LawKind

WINDOW = 0.02
"""Metric window of the paper's instrumented backlash. [s]"""


@dataclass(frozen=True, eq=False)
class RattleMetrics:
    """Rattle metrics of one backlash element over one run.

    Parameters
    ----------
    element : str
        Element name.
    impact_times : ndarray
        Time of every impact (contact entry). [s]
    impact_speed : ndarray
        Relative angular speed at each impact (absolute value). [rad/s]
    impact_acceleration : ndarray
        Relative angular acceleration at each impact (absolute value). [rad/s²]
    impact_energy : ndarray
        Kinetic energy of each impact, ½·J_eq·ω_rel². [J]
    equivalent_inertia : float
        J_eq of the contact. [kg·m²]
    windows : pandas.DataFrame
        Per 0.02 s window: ``window_start_s``, ``collisions_per_s``, ``mean_rel_speed_rad_s``,
        ``mean_rel_accel_rad_s2``, ``impact_power_w``.
    """

    element: str
    impact_times: NDArray
    impact_speed: NDArray
    impact_acceleration: NDArray
    impact_energy: NDArray
    equivalent_inertia: float
    windows: pd.DataFrame

    @property
    def impacts(self) -> int:
        """Number of impacts."""
        return int(self.impact_times.size)

    def plot(self, ax=None):
        """Draw the per-window impact power (:func:`torsionkit.reports.simulation_plots.rattle`)."""
        from torsionkit.reports import simulation_plots

        return simulation_plots.rattle(self, ax=ax)

    def rattle_index(self, start: float, end: float) -> float:
        """Mean impact power over [start, end). [W]"""
        if end <= start:
            return 0.0
        sel = (self.impact_times >= start) & (self.impact_times < end)
        return float(self.impact_energy[sel].sum() / (end - start))

    def speed_histogram(self, bins: int = 20) -> tuple[NDArray, NDArray]:
        """Impact speed distribution: counts and bin edges [rad/s]."""
        if self.impacts == 0:
            return np.zeros(bins, int), np.linspace(0, 1, bins + 1)
        return np.histogram(self.impact_speed, bins=bins)


def contact_inertia(dt, name: str) -> float:
    """Two-inertia equivalent inertia of contact ``name``, referred to its upstream side."""
    e = dt.element(name)
    j_up = dt.effective_inertia(e.upstream) if e.upstream in dt.dof_names else 0.0
    j_down = dt.effective_inertia(e.downstream) if e.downstream in dt.dof_names else 0.0
    j_down /= e.ratio**2
    return j_up * j_down / (j_up + j_down) if j_up and j_down else 0.0


def rattle_metrics(result, element: str, duration: float | None = None) -> RattleMetrics:
    """Compute the rattle metrics of ``element`` from a simulation result."""
    rows = result.impacts(element)
    times, speed, accel = rows[:, 0], np.abs(rows[:, 1]), np.abs(rows[:, 2])
    j_eq = contact_inertia(result.lowered.drivetrain, element)
    energy = 0.5 * j_eq * speed**2
    end = duration if duration is not None else (result.time[-1] if result.time.size else 0.0)
    count = max(int(np.ceil(end / WINDOW - 1e-9)), 1)
    index = np.minimum((times / WINDOW).astype(int), count - 1)
    n = np.bincount(index, minlength=count)

    def mean(values):
        sums = np.bincount(index, weights=values, minlength=count)
        return np.divide(sums, n, out=np.zeros(count), where=n > 0)

    windows = pd.DataFrame(
        {
            "element": element,
            "window_start_s": np.arange(count) * WINDOW,
            "collisions_per_s": n / WINDOW,
            "mean_rel_speed_rad_s": mean(speed),
            "mean_rel_accel_rad_s2": mean(accel),
            "impact_power_w": np.bincount(index, weights=energy, minlength=count) / WINDOW,
        }
    )
    return RattleMetrics(element, times, speed, accel, energy, j_eq, windows)


def rattle_summary(result, maneuver) -> dict:
    """Rattle metrics of every backlash and mesh of a run: impacts, rattle index per phase.

    Parameters
    ----------
    result : SimulationResult
        The run.
    maneuver : Maneuver
        Its maneuver (for the phases).

    Returns
    -------
    dict
        Element name → ``impacts``, ``duration_s`` [s], ``rattle_index`` [W],
        ``rattle_index_by_phase`` [W], ``mean_impact_speed_rad_s`` [rad/s],
        ``equivalent_inertia_kgm2`` [kg·m²].
    """
    contacts = list(result.lowered.names_of(LawKind.CONTACT))
    duration = float(result.time[-1]) if result.time.size else 0.0
    phases = [(label, start) for label, start in maneuver.phases if start < duration]
    phases = [*phases, ("end", duration)]
    out = {}
    for name in contacts:
        m = rattle_metrics(result, name, duration)
        out[name] = {
            "impacts": m.impacts,
            "duration_s": duration,
            "rattle_index": m.rattle_index(0.0, duration),
            "rattle_index_by_phase": {
                label: m.rattle_index(start, phases[k + 1][1])
                for k, (label, start) in enumerate(phases[:-1])
            },
            "mean_impact_speed_rad_s": float(np.mean(m.impact_speed)) if m.impacts else 0.0,
            "equivalent_inertia_kgm2": m.equivalent_inertia,
        }
    return out
