"""Multi-stage clutch isolator: engaged stages, stops, viscous damping, dry-friction hysteresis.

A stage engages on the drive side beyond its positive engagement angle and on the coast side
beyond its negative one (NaN: not on that side); a stage engaging at 0 on both sides is engaged at
δ = 0 too. While engaged it adds its stiffness on the angle past its engagement and its dry
friction, half its loop width, F/2·sign(δ̇) (regularized as tanh(δ̇/ε)). Beyond the stop angles
the stop stiffness adds.

Packed row: ``[c, stop_drive, stop_coast, k_stop, n, (k, engage_drive, engage_coast, h) × 4, ε]``:
viscous damping [N·m·s/rad], stop angles [rad], stop stiffness [N·m/rad], the number of stages,
per stage stiffness [N·m/rad], engagement angles [rad] and loop width [N·m], and the
regularization speed [rad/s] (0: the exact sign; ∞: friction left out, as in a linear model).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from torsionkit.errors import ConfigurationError
from torsionkit.toolkit.components import Isolator
from torsionkit.toolkit.jit import njit
from torsionkit.toolkit.laws.friction_sign import regularized_sign
from torsionkit.toolkit.laws.kinds import N_PARAMS, LawKind
from torsionkit.toolkit.laws.rows import packed

DAMPING, STOP_DRIVE, STOP_COAST, STOP_STIFFNESS, STAGES, STAGE = 0, 1, 2, 3, 4, 5
MAX_STAGES = 4
EPS = STAGE + 4 * MAX_STAGES


@njit(cache=True, inline="always")
def stage_engaged(delta, p, s):
    """Return (engaged, side): whether stage ``s`` acts at ``delta`` [rad], side +1 drive, −1 coast.

    Side 0 with ``engaged``: a stage engaging at 0 on both sides, at δ = 0.
    """
    base = STAGE + 4 * s
    ed, ec = p[base + 1], p[base + 2]
    if delta > 0.0 and not math.isnan(ed) and delta > ed:
        return True, 1
    if delta < 0.0 and not math.isnan(ec) and delta < ec:
        return True, -1
    if delta == 0.0 and ed == 0.0 and ec == 0.0:
        return True, 0
    return False, 0


@njit(cache=True, inline="always")
def stage_friction(delta, p):
    """Return the dry friction of the stages engaged at ``delta`` [rad]: half their loop widths.

    Reads the stage block only, so that it serves any row with the isolator's stage slots. [N·m]
    """
    friction = 0.0
    for s in range(int(p[STAGES])):
        if stage_engaged(delta, p, s)[0]:
            friction += 0.5 * p[STAGE + 4 * s + 3]
    return friction


@njit(cache=True, inline="always")
def parts(delta, rate, p):
    """Return (elastic + viscous torque, tangent stiffness, friction magnitude) at one state.

    The elastic torque of the engaged stages and the stops plus c·δ̇ [N·m], their slope
    [N·m/rad], and the dry friction of the engaged stages, half their loop widths [N·m].
    """
    torque = p[DAMPING] * rate
    tangent = 0.0
    for s in range(int(p[STAGES])):
        engaged, side = stage_engaged(delta, p, s)
        if engaged:
            base = STAGE + 4 * s
            if side > 0:
                torque += p[base] * (delta - p[base + 1])
            elif side < 0:
                torque += p[base] * (delta - p[base + 2])
            tangent += p[base]
    if delta > p[STOP_DRIVE]:
        torque += p[STOP_STIFFNESS] * (delta - p[STOP_DRIVE])
        tangent += p[STOP_STIFFNESS]
    elif delta < p[STOP_COAST]:
        torque += p[STOP_STIFFNESS] * (delta - p[STOP_COAST])
        tangent += p[STOP_STIFFNESS]
    return torque, tangent, stage_friction(delta, p)


@njit(cache=True, inline="always")
def point(delta, rate, p):
    """Return (τ, ∂τ/∂δ, ∂τ/∂δ̇) of the isolator whose packed row is ``p``.

    Parameters
    ----------
    delta : float
        Relative angle. [rad]
    rate : float
        Relative speed. [rad/s]
    p : ndarray
        Packed row (see the module docstring).
    """
    torque, tangent, friction = parts(delta, rate, p)
    s, ds = regularized_sign(rate, p[EPS])
    return torque + friction * s, tangent, p[DAMPING] + friction * ds


@njit(cache=True)
def _parts_many(delta, p, elastic, tangent, friction, engaged):
    for i in range(delta.size):
        elastic[i], tangent[i], friction[i] = parts(delta[i], 0.0, p)
        for s in range(int(p[STAGES])):
            engaged[i, s] = stage_engaged(delta[i], p, s)[0]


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

    kind: ClassVar[LawKind] = LawKind.ISOLATOR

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

    def parameters(self) -> dict:
        """Return the parameters as plain data, the SI unit in each key (None: no such angle)."""
        return {
            "stage_stiffness_Nm_per_rad": self.stiffness.tolist(),
            "engage_drive_rad": [None if np.isnan(v) else float(v) for v in self.engage_drive],
            "engage_coast_rad": [None if np.isnan(v) else float(v) for v in self.engage_coast],
            "hysteresis_Nm": self.hysteresis.tolist(),
            "stop_drive_rad": self.stop_drive,
            "stop_coast_rad": self.stop_coast,
            "stop_stiffness_Nm_per_rad": self.stop_stiffness,
            "damping_Nms_per_rad": self.damping,
        }

    def pack(self, eps: float = 0.0) -> NDArray:
        """Return the packed parameter row with regularization speed ``eps`` [rad/s]."""
        n = self.stiffness.size
        if n > MAX_STAGES:
            raise ConfigurationError(f"at most {MAX_STAGES} stages")
        row = np.zeros(N_PARAMS)
        row[DAMPING] = self.damping
        row[STOP_DRIVE], row[STOP_COAST] = self.stop_drive, self.stop_coast
        row[STOP_STIFFNESS] = self.stop_stiffness
        row[STAGES] = n
        for s in range(n):
            row[STAGE + 4 * s : STAGE + 4 * s + 4] = (
                self.stiffness[s],
                self.engage_drive[s],
                self.engage_coast[s],
                self.hysteresis[s],
            )
        row[EPS] = eps
        return row

    def _static(self, delta: ArrayLike):
        d = np.asarray(delta, float)
        flat = np.ascontiguousarray(d).ravel()
        out = [np.empty(flat.size) for _ in range(3)]
        engaged = np.zeros((flat.size, self.stiffness.size), dtype=np.bool_)
        _parts_many(flat, packed(self, math.inf), *out, engaged)
        shape = d.shape
        return (*(o.reshape(shape) for o in out), engaged.reshape((*shape, self.stiffness.size)))

    def engaged(self, delta: ArrayLike) -> NDArray:
        """Boolean array (..., stages): which stages are engaged at ``delta`` [rad]"""
        return self._static(delta)[3]

    def elastic_torque(self, delta: ArrayLike) -> NDArray:
        """Elastic (hysteresis-free) torque at ``delta``: engaged stages plus stops. [N·m]"""
        return self._static(delta)[0]

    def tangent_stiffness(self, delta: ArrayLike) -> NDArray:
        """Local slope of the elastic torque: engaged stiffnesses plus stops. [N·m/rad]"""
        return self._static(delta)[1]

    def friction_torque(self, delta: ArrayLike) -> NDArray:
        """Dry-friction torque magnitude: half the engaged stages' loop widths. [N·m]"""
        return self._static(delta)[2]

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

    def deflection(self, torque: ArrayLike) -> NDArray:
        """Return the quasi-static deflection carrying ``torque`` [N·m]. [rad]

        Raises
        ------
        BeyondStopError
            When a torque exceeds what the law carries at its stops.
        """
        tau = np.asarray(torque, float)
        low, high = self.elastic_torque(np.array([self.stop_coast, self.stop_drive]))
        bad = (tau < low) | (tau > high)
        if np.any(bad):
            k = int(np.flatnonzero(np.atleast_1d(bad))[0])
            value = float(np.atleast_1d(tau)[k])
            raise BeyondStopError(k, value, float(high if value > 0 else low))
        return self.elastic_angle(tau)

    def state(self, deflection: float, torque: float) -> str:
        """Return the engaged stages at ``deflection`` [rad], e.g. ``stages 1+2``."""
        engaged = np.flatnonzero(self.engaged(deflection)) + 1
        return "stages " + "+".join(map(str, engaged))


class BeyondStopError(ValueError):
    """A static torque beyond what an isolator carries at its stops.

    Parameters
    ----------
    index : int
        Position of the first such torque in the array asked for.
    torque : float
        That torque. [N·m]
    limit : float
        The torque at the stop on its side. [N·m]
    """

    def __init__(self, index: int, torque: float, limit: float):
        super().__init__(f"static torque {torque:.4g} N·m is beyond the isolator stop")
        self.index, self.torque, self.limit = index, torque, limit
