"""Exact slider-crank kinematics, pure functions of the crank angle.

θ is the crank angle from TDC [rad], r the crank radius [m], λ = r/l the rod ratio [-].
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray


def piston_travel(theta: ArrayLike, r: float, rod_ratio: float, offset: float = 0.0) -> NDArray:
    """Piston travel from TDC, x = r(1 − cos θ) + l(1 − √(1 − λ² sin² θ)) without pin offset. [m]

    With a pin offset e [m]: x = √((l + r)² − e²) − (r cos θ + √(l² − (r sin θ − e)²)).
    """
    theta = np.asarray(theta, float)
    lam = rod_ratio
    if offset:
        rod = r / lam
        u = r * np.sin(theta) - offset
        return np.sqrt((rod + r) ** 2 - offset**2) - (r * np.cos(theta) + np.sqrt(rod**2 - u**2))
    return r * (1 - np.cos(theta)) + (r / lam) * (1 - np.sqrt(1 - (lam * np.sin(theta)) ** 2))


def piston_lever(theta: ArrayLike, r: float, rod_ratio: float, offset: float = 0.0) -> NDArray:
    """Kinematic lever dx/dθ = r sin θ (1 + λ cos θ/√(1 − λ² sin² θ)) (pin offset e [m]). [m/rad]"""
    theta = np.asarray(theta, float)
    lam = rod_ratio
    s = np.sin(theta)
    if offset:
        u = r * s - offset
        return r * s + u * r * np.cos(theta) / np.sqrt((r / lam) ** 2 - u**2)
    return r * s * (1 + lam * np.cos(theta) / np.sqrt(1 - (lam * s) ** 2))


def piston_lever_derivative(
    theta: ArrayLike, r: float, rod_ratio: float, offset: float = 0.0
) -> NDArray:
    """d²x/dθ² = r(cos θ + λ(cos 2θ + λ² sin⁴ θ)/(1 − λ² sin² θ)^{3/2}) (offset e [m]). [m/rad²]"""
    theta = np.asarray(theta, float)
    lam = rod_ratio
    s = np.sin(theta)
    if offset:
        c = np.cos(theta)
        u = r * s - offset
        root = np.sqrt((r / lam) ** 2 - u**2)
        return r * c + (r * r * c * c - u * r * s) / root + u * u * r * r * c * c / root**3
    return r * (
        np.cos(theta) + lam * (np.cos(2 * theta) + lam**2 * s**4) / (1 - (lam * s) ** 2) ** 1.5
    )


def mean_oscillating_inertia(mass: float, r: float, rod_ratio: float, samples: int = 3600) -> float:
    """Cycle mean of m·(dx/dθ)² for one cylinder (trapezoid over one revolution). [kg·m²]

    Close to m r²(½ + λ²/8); the periodic trapezoid rule is spectrally accurate here.
    """
    theta = np.linspace(0.0, 2 * np.pi, samples, endpoint=False)
    return float(mass * np.mean(piston_lever(theta, r, rod_ratio) ** 2))
