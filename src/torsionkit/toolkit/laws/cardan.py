"""Kinematics of a Cardan (Hooke) joint: the angle its shaft end leads or lags the shaft it joins.

A joint bent by the working angle β turns its output at the angle φ with
tan φ = cos β·tan θ, θ the input yoke's angle from the plane of the bend, so that the output
speed ratio is

    ω₂/ω₁ = cos β / (1 − sin²β·sin²θ),

a mean of 1 with a fluctuation at twice the shaft speed. Referred to the yoke on the shaft it
drives (its output yoke, 90° from the input yoke), the same joint reads tan(φ − ψ) =
tan(θ − ψ)/cos β, ψ the shaft angle at which that yoke lies in the plane of the bend; and, seen
from a joint at the shaft's far end whose input yoke is the shaft's own yoke, the shaft end
φ_d relates to the output θ_d by the same formula. So both ends of a propshaft lead the shaft
they join by the one function

    s(x) = φ − θ = atan(t·sin 2x / (1 − t·cos 2x)) = Σ_{n≥1} tⁿ/n · sin 2nx,
    t = tan²(β/2),   x = θ − ψ,

whose order-2 amplitude (in the joined shaft's angle) is t = tan²(β/2) ≈ β²/4 and whose slope
1 + s′(x) = cos β/(1 − sin²β·cos²x) is the speed ratio. Two equal joints at the ends of a
rigid shaft with their yokes on it in phase (equal ψ) cancel exactly.

The compiled functions are what the simulator's right-hand side calls; the Fourier series gives
the linear order response's kinematic excitation.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from torsionkit.toolkit.jit import njit


def lead_parameter(working_angle: float) -> float:
    """Return t = tan²(β/2) of a joint of working angle β [rad]. [-]"""
    return math.tan(0.5 * working_angle) ** 2


@njit(cache=True, inline="always")
def lead(x, t):
    """Return (s, s′) of the shaft end's lead s(x) over the joined shaft. [rad], [-]

    Parameters
    ----------
    x : float
        Angle of the joined shaft from the shaft angle at which the shaft's own yoke lies in the
        plane of the bend, θ − ψ. [rad]
    t : float
        tan²(β/2) of the working angle β. [-]
    """
    s2, c2 = math.sin(2.0 * x), math.cos(2.0 * x)
    den = 1.0 - 2.0 * t * c2 + t * t
    value = math.atan2(t * s2, 1.0 - t * c2)
    slope = 2.0 * t * (c2 - t) / den
    return value, slope


def output_angle(input_angle: ArrayLike, working_angle: float) -> NDArray:
    """Return the joint's output angle φ, tan φ = cos β·tan θ, continuous in θ. [rad]

    Parameters
    ----------
    input_angle : array_like
        Input yoke angle θ from the plane of the bend. [rad]
    working_angle : float
        Working angle β of the joint. [rad]
    """
    theta = np.asarray(input_angle, float)
    return theta + np.arctan2(
        (math.cos(working_angle) - 1.0) * np.sin(theta) * np.cos(theta),
        np.cos(theta) ** 2 + math.cos(working_angle) * np.sin(theta) ** 2,
    )


def speed_ratio(input_angle: ArrayLike, working_angle: float) -> NDArray:
    """Return the output speed ratio ω₂/ω₁ = cos β/(1 − sin²β·sin²θ). [-]

    Parameters
    ----------
    input_angle : array_like
        Input yoke angle θ from the plane of the bend. [rad]
    working_angle : float
        Working angle β of the joint. [rad]
    """
    theta = np.asarray(input_angle, float)
    return math.cos(working_angle) / (1.0 - math.sin(working_angle) ** 2 * np.sin(theta) ** 2)


def lead_harmonics(working_angle: float, count: int) -> NDArray:
    """Return the sine amplitudes tⁿ/n of s(x) at the shaft orders 2n, n = 1 … ``count``. [rad]

    Parameters
    ----------
    working_angle : float
        Working angle β of the joint. [rad]
    count : int
        Number of harmonics. [-]
    """
    t = lead_parameter(working_angle)
    n = np.arange(1, count + 1)
    return t**n / n


__all__ = ["lead", "lead_harmonics", "lead_parameter", "output_angle", "speed_ratio"]
