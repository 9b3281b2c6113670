"""Longitudinal tyre slip, Pacejka's magic formula, as a torque on the wheel against the road.

The element joins a wheel (upstream) to the vehicle's rolling DOF (downstream, the vehicle's
x/r_w); its relative speed δ̇ = ω_wheel − v/r_w gives the longitudinal slip κ = δ̇/ω_v with ω_v
= v/r_w the rolling speed at the operating point. The tyre's force is

    F(κ) = D·sin(C·atan(B·κ − E·(B·κ − atan(B·κ)))),   B = C_κ/(C·D),

so that dF/dκ at zero slip is B·C·D = C_κ, the linear slip stiffness, and the torque on the
wheel is τ = r_w·F. Its slope in δ̇ at zero slip, r_w·C_κ/ω_v = C_κ·r_w²/v, is the viscous
coupling a linear slip stiffness gives the linear analysis.

Packed row: ``[C_κ, D, C, E, r_w, ω_v]`` (slip stiffness [N], peak force [N], shape factor [-],
curvature factor [-], rolling radius [m], rolling speed [rad/s]).

Linearized at an operating point of steady slip κ₀ the element is a viscous damper: with
κ = δ̇/ω_v, ∂τ/∂δ̇ = r_w·F′(κ₀)/ω_v, which at small slip (F′ = C_κ) is C_κ·r_w/ω_v = C_κ·r_w²/v
per wheel in wheel-rotation coordinates; it has no stiffness (the torque does not depend on δ).
The rolling speed is the law's parameter, referred to the operating point's (or, in the
simulator, the vehicle's current) speed and held at least at :data:`LOW_SPEED`/r_w so that the
slip stays finite at standstill (the slip law's regularization: below it the tyre is a viscous
coupling C_κ·r_w²/LOW_SPEED). The steady slip carrying a torque τ is the root of r_w·F(κ) = τ
(:meth:`TyreSlipLaw.slip_speed`), F = C_κ·κ for small slip.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from torsionkit.errors import ConfigurationError
from torsionkit.toolkit.jit import njit
from torsionkit.toolkit.laws.kinds import N_PARAMS, LawKind

SLIP_STIFFNESS, PEAK, SHAPE, CURVATURE, RADIUS, ROLLING = 0, 1, 2, 3, 4, 5

LOW_SPEED = 1.0
"""Vehicle speed below which the slip is referred to this speed instead (regularization). [m/s]"""


def rolling_speed(speed: float, rolling_radius: float) -> float:
    """Return the rolling speed [rad/s] the slip is referred to at a speed ``speed`` [rad/s].

    ``|speed|``, held at least at :data:`LOW_SPEED`/r_w (``rolling_radius`` [m]).
    """
    return max(abs(float(speed)), LOW_SPEED / rolling_radius)


@njit(cache=True, inline="always")
def point(delta, rate, p):
    """Return (τ, ∂τ/∂δ, ∂τ/∂δ̇) of the slipping tyre whose packed row is ``p``.

    Parameters
    ----------
    delta : float
        Relative angle (the tyre's torque does not depend on it). [rad]
    rate : float
        Slip speed ω_wheel − v/r_w. [rad/s]
    p : ndarray
        Packed row ``[C_κ, D, C, E, r_w, ω_v]``.
    """
    c_k, d, c, e, r, w = p[SLIP_STIFFNESS], p[PEAK], p[SHAPE], p[CURVATURE], p[RADIUS], p[ROLLING]
    b = c_k / (c * d)
    x = b * rate / w
    phi = x - e * (x - math.atan(x))
    dphi = 1.0 - e * (1.0 - 1.0 / (1.0 + x * x))
    angle = c * math.atan(phi)
    force = d * math.sin(angle)
    slope = d * math.cos(angle) * c / (1.0 + phi * phi) * dphi * b / w
    return r * force, 0.0, r * slope


@dataclass(frozen=True)
class TyreSlipLaw:
    """Parameters of a tyre's longitudinal slip law (the magic formula).

    Parameters
    ----------
    slip_stiffness : float
        Longitudinal slip stiffness C_κ = dF/dκ at zero slip (> 0). [N]
    peak_force : float
        Peak longitudinal force D = μ·F_z (> 0). [N]
    rolling_radius : float
        Rolling radius r_w (> 0). [m]
    rolling_speed : float
        Rolling speed ω_v = v/r_w the slip is referred to (> 0). [rad/s]
    shape : float
        Shape factor C of the magic formula (1.65 is typical of longitudinal force). [-]
    curvature : float
        Curvature factor E (≤ 1). [-]
    """

    kind: ClassVar[LawKind] = LawKind.SLIP

    slip_stiffness: float
    peak_force: float
    rolling_radius: float
    rolling_speed: float
    shape: float = 1.65
    curvature: float = 0.0

    def pack(self, eps: float = 0.0) -> NDArray:
        """Return the packed parameter row (``eps`` [rad/s] is unused: no dry friction)."""
        row = np.zeros(N_PARAMS)
        row[SLIP_STIFFNESS], row[PEAK] = self.slip_stiffness, self.peak_force
        row[SHAPE], row[CURVATURE] = self.shape, self.curvature
        row[RADIUS], row[ROLLING] = self.rolling_radius, self.rolling_speed
        return row

    def parameters(self) -> dict:
        """Return the parameters as plain data, the SI unit in each key."""
        return {
            "slip_stiffness_N": self.slip_stiffness,
            "peak_force_N": self.peak_force,
            "rolling_radius_m": self.rolling_radius,
            "rolling_speed_rad_per_s": self.rolling_speed,
            "shape": self.shape,
            "curvature": self.curvature,
        }

    @property
    def damping(self) -> float:
        """Viscous coupling of the linear slip stiffness, C_κ·r_w/ω_v = C_κ·r_w²/v. [N·m·s/rad]"""
        return self.slip_stiffness * self.rolling_radius / self.rolling_speed

    def deflection(self, torque: ArrayLike) -> NDArray:
        """Return the quasi-static deflection: none, the tyre carries torque by slip. [rad]"""
        return np.zeros_like(np.asarray(torque, float))

    def at_speed(self, speed: float) -> TyreSlipLaw:
        """Return the law referred to the rolling speed ``speed`` [rad/s] (regularized)."""
        return dataclasses.replace(self, rolling_speed=rolling_speed(speed, self.rolling_radius))

    @property
    def _b(self) -> float:
        """The magic formula's stiffness factor B = C_x/(C·D). [-]"""
        return self.slip_stiffness / (self.shape * self.peak_force)

    def _phi(self, x: float) -> float:
        return x - self.curvature * (x - math.atan(x))

    def _peak_x(self) -> float:
        """Return the B·κ of the peak force (∞ when the curve rises to its asymptote)."""
        if self.shape <= 1.0:
            return math.inf
        target = math.tan(math.pi / (2.0 * self.shape))
        hi = 1.0
        while self._phi(hi) < target:
            hi *= 2.0
            if hi > 1e12:
                return math.inf
        # deferred: scipy loads where a tyre's slip is solved for, not with the model
        from scipy.optimize import brentq

        return brentq(lambda x: self._phi(x) - target, 0.0, hi, xtol=1e-14, rtol=1e-14)

    @property
    def peak_slip(self) -> float:
        """Slip κ at the peak force (∞ when the curve has no peak). [-]"""
        return self._peak_x() / self._b

    @property
    def peak_torque(self) -> float:
        """Largest torque the tyre transmits, r_w·F at the peak (r_w·D when C ≥ 1). [N·m]"""
        if math.isfinite(self._peak_x()):
            return self.rolling_radius * self.peak_force  # C·atan(φ) = π/2 there
        limit = math.inf if self.curvature < 1.0 else math.pi / 2  # φ(∞)
        return self.rolling_radius * self.peak_force * math.sin(self.shape * math.atan(limit))

    def slip_speed(self, torque: float) -> float:
        """Return the steady slip speed δ̇ = κ·ω_v that carries ``torque`` [N·m]. [rad/s]

        The root of r_w·F(δ̇/ω_v) = τ below the peak; a torque at or beyond the peak cannot be
        carried in steady state (the wheel spins up or locks).
        """
        torque = float(torque)
        if torque == 0.0:
            return 0.0
        top = self.peak_torque
        if abs(torque) >= top:
            raise ConfigurationError(
                f"tyre torque {torque:.4g} N·m exceeds the tyre's peak {top:.4g} N·m "
                "(r_w·μ·F_z): the wheel cannot carry it in steady slip"
            )
        x_peak = self._peak_x()
        b = self._b
        hi = x_peak if math.isfinite(x_peak) else 1.0
        force = abs(torque) / self.rolling_radius

        def residual(x: float) -> float:
            return self.peak_force * math.sin(self.shape * math.atan(self._phi(x))) - force

        while residual(hi) < 0.0:
            hi *= 2.0
        # deferred: scipy loads where a tyre's slip is solved for, not with the model
        from scipy.optimize import brentq

        x = brentq(residual, 0.0, hi, xtol=1e-15, rtol=1e-15)
        return math.copysign(x / b * self.rolling_speed, torque)

    def state(self, slip: float) -> str:
        """Return the label of the slip speed ``slip`` [rad/s]: below or beyond the peak."""
        x = abs(self._b * slip / self.rolling_speed)
        beyond = self.shape * math.atan(self._phi(x)) > math.pi / 2
        return "beyond the peak" if beyond else "slipping"
