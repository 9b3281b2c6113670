"""Torque laws of the drivetrain elements: pure functions over arrays, and their tangents.

Each law gives the torque an element transmits as a function of its relative angle δ
(upstream − downstream, referred to the upstream shaft) [rad] and relative speed δ̇ [rad/s]. The
torque is positive when it resists a positive δ, i.e. it acts as −τ on the upstream side. The
tangents are the exact local slopes used by linearization; tests hold them to finite differences.
Hysteresis (dry friction) has no tangent: it does not enter the linear model.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from torsionkit.toolkit.components import Isolator


def linear_torque(delta: ArrayLike, rate: ArrayLike, stiffness: float, damping: float) -> NDArray:
    """Torque of a linear spring-damper, k·δ + c·δ̇. [N·m].

    Parameters
    ----------
    delta : array_like
        Relative angle. [rad]
    rate : array_like
        Relative speed. [rad/s]
    stiffness : float
        Stiffness. [N·m/rad]
    damping : float
        Viscous damping. [N·m·s/rad]
    """
    return stiffness * np.asarray(delta, float) + damping * np.asarray(rate, float)


def contact_torque(
    delta: ArrayLike, rate: ArrayLike, stiffness: float, damping: float, lash: float
) -> NDArray:
    """Torque of a backlash contact with MSL ``ElastoBacklash`` semantics. [N·m].

    No torque inside the gap |δ| ≤ lash/2. In contact the spring acts on the penetration; the
    damping torque is capped by the spring torque so that the torque is continuous at first contact,
    and the contact can only push, never pull.

    Parameters
    ----------
    delta : array_like
        Relative angle. [rad]
    rate : array_like
        Relative speed. [rad/s]
    stiffness : float
        Contact stiffness. [N·m/rad]
    damping : float
        Contact damping. [N·m·s/rad]
    lash : float
        Total free play; the gap is ± lash/2. [rad]
    """
    delta = np.asarray(delta, float)
    rate = np.asarray(rate, float)
    half = 0.5 * lash
    spring = np.where(
        delta > half,
        stiffness * (delta - half),
        np.where(delta < -half, stiffness * (delta + half), 0),
    )
    damper = damping * rate
    positive = np.where(spring + damper <= 0.0, 0.0, spring + np.minimum(spring, damper))
    negative = np.where(spring + damper >= 0.0, 0.0, spring + np.maximum(spring, damper))
    return np.where(delta > half, positive, np.where(delta < -half, negative, 0.0))


def contact_tangent(delta: ArrayLike, stiffness: float, damping: float, lash: float):
    """Tangent stiffness and damping of a contact at rest (δ̇ = 0) at ``delta``.

    Returns
    -------
    (k, c) : tuple of ndarray
        ``(stiffness, damping)`` in contact, ``(0, 0)`` inside the gap. [N·m/rad], [N·m·s/rad]
    """
    delta = np.asarray(delta, float)
    closed = np.abs(delta) > 0.5 * lash
    return np.where(closed, stiffness, 0.0), np.where(closed, damping, 0.0)


@dataclass(frozen=True)
class IsolatorTable:
    """An isolator lowered to arrays: stage stiffness and engagement angles (NaN: absent).

    Parameters
    ----------
    stiffness : ndarray
        Stage stiffnesses. [N·m/rad]
    engage_drive, engage_coast : ndarray
        Engagement angles per stage, NaN where the stage does not act on that side. [rad]
    hysteresis : ndarray
        Loop width per stage. [N·m]
    stop_drive, stop_coast : float
        Stop angles. [rad]
    stop_stiffness : float
        Stop stiffness. [N·m/rad]
    damping : float
        Viscous damping. [N·m·s/rad]
    """

    stiffness: NDArray
    engage_drive: NDArray
    engage_coast: NDArray
    hysteresis: NDArray
    stop_drive: float
    stop_coast: float
    stop_stiffness: float
    damping: float

    @classmethod
    def from_component(cls, isolator: Isolator) -> IsolatorTable:
        """Lower an :class:`~torsionkit.toolkit.components.Isolator` to arrays."""

        def angles(side: str) -> NDArray:
            values = [getattr(s, side) for s in isolator.stages]
            return np.array([np.nan if v is None else v for v in values], float)

        return cls(
            stiffness=np.array([s.stiffness for s in isolator.stages], float),
            engage_drive=angles("engage_drive"),
            engage_coast=angles("engage_coast"),
            hysteresis=np.array([s.hysteresis for s in isolator.stages], float),
            stop_drive=isolator.stop_drive,
            stop_coast=isolator.stop_coast,
            stop_stiffness=isolator.stop_stiffness,
            damping=isolator.damping,
        )

    def engaged(self, delta: ArrayLike) -> NDArray:
        """Boolean array (..., stages): which stages are engaged at ``delta`` [rad]"""
        d = np.asarray(delta, float)[..., None]
        with np.errstate(invalid="ignore"):
            drive = ~np.isnan(self.engage_drive) & (d > self.engage_drive) & (d > 0.0)
            coast = ~np.isnan(self.engage_coast) & (d < self.engage_coast) & (d < 0.0)
            at_zero = (d == 0.0) & (self.engage_drive == 0.0) & (self.engage_coast == 0.0)
        return drive | coast | at_zero

    def elastic_torque(self, delta: ArrayLike) -> NDArray:
        """Elastic (hysteresis-free) torque at ``delta``: engaged stages plus stops. [N·m]"""
        d = np.asarray(delta, float)
        dd = d[..., None]
        with np.errstate(invalid="ignore"):
            drive = np.where(
                ~np.isnan(self.engage_drive) & (dd > self.engage_drive),
                self.stiffness * (dd - self.engage_drive),
                0.0,
            )
            coast = np.where(
                ~np.isnan(self.engage_coast) & (dd < self.engage_coast),
                self.stiffness * (dd - self.engage_coast),
                0.0,
            )
        drive = np.where(dd > 0.0, drive, 0.0)
        coast = np.where(dd < 0.0, coast, 0.0)
        stops = self.stop_stiffness * (
            np.maximum(d - self.stop_drive, 0.0) + np.minimum(d - self.stop_coast, 0.0)
        )
        return (drive + coast).sum(axis=-1) + stops

    def tangent_stiffness(self, delta: ArrayLike) -> NDArray:
        """Local slope of the elastic torque: engaged stiffnesses plus stops. [N·m/rad]"""
        d = np.asarray(delta, float)
        k = (self.engaged(d) * self.stiffness).sum(axis=-1)
        beyond = (d > self.stop_drive) | (d < self.stop_coast)
        return k + np.where(beyond, self.stop_stiffness, 0.0)

    def breakpoints(self) -> NDArray:
        """Angles where the elastic law changes slope (0, engagements, stops), sorted. [rad]"""
        angles = [0.0, self.stop_drive, self.stop_coast]
        angles += [a for a in self.engage_drive if not np.isnan(a)]
        angles += [a for a in self.engage_coast if not np.isnan(a)]
        return np.unique(np.array(angles, float))

    def elastic_angle(self, torque: ArrayLike) -> NDArray:
        """Inverse of :meth:`elastic_torque`: the angle at which it equals ``torque``. [rad]

        Exact for the piecewise-linear law: interpolation between its breakpoints, and the stop
        slope beyond the stops. Inside a flat stretch (no stage engaged) it returns its middle.
        """
        torque = np.asarray(torque, float)
        angles = self.breakpoints()
        levels = self.elastic_torque(angles)
        if np.any(np.diff(levels) < 0):  # pragma: no cover - stiffnesses are validated > 0
            raise ValueError("the isolator law is not monotone")
        flat = np.diff(levels) <= 0
        if np.any(flat):
            keep = np.concatenate([[True], ~flat])
            mids = 0.5 * (angles[:-1] + angles[1:])
            angles = np.where(np.concatenate([[False], flat]), np.concatenate([[0], mids]), angles)
            angles, levels = angles[keep], levels[keep]
        inside = np.interp(torque, levels, angles)
        slope_hi = self.tangent_stiffness(self.stop_drive + 1e-9)
        slope_lo = self.tangent_stiffness(self.stop_coast - 1e-9)
        above = angles[-1] + (torque - levels[-1]) / slope_hi
        below = angles[0] + (torque - levels[0]) / slope_lo
        return np.where(torque > levels[-1], above, np.where(torque < levels[0], below, inside))

    def friction_torque(self, delta: ArrayLike) -> NDArray:
        """Dry-friction torque magnitude: half the engaged stages' loop widths. [N·m]"""
        return 0.5 * (self.engaged(delta) * self.hysteresis).sum(axis=-1)

    def torque(self, delta: ArrayLike, rate: ArrayLike) -> NDArray:
        """Torque with viscous damping and sliding friction sign(δ̇)·friction (δ̇ ≠ 0). [N·m].

        At δ̇ = 0 the friction torque is undetermined (stick); this law returns the elastic and
        viscous parts only there. The simulator resolves stick-slip with its own state.
        """
        rate = np.asarray(rate, float)
        return (
            self.elastic_torque(delta)
            + self.damping * rate
            + np.sign(rate) * self.friction_torque(delta)
        )


def drag_torque(rate: ArrayLike, coulomb: float, viscous: float) -> NDArray:
    """Coulomb plus viscous drag torque, sign(δ̇)·T_c + c·δ̇. [N·m].

    Parameters
    ----------
    rate : array_like
        Relative speed. [rad/s]
    coulomb : float
        Coulomb torque magnitude. [N·m]
    viscous : float
        Viscous coefficient. [N·m·s/rad]
    """
    rate = np.asarray(rate, float)
    return np.sign(rate) * coulomb + viscous * rate
