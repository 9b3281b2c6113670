"""Reference problems of the harmonic balance machinery (nondimensional, with closed forms).

- :func:`duffing`: x'' + 2ζx' + x + γx³ = F·cos(Ωt).
- :func:`clearance_oscillator`: Comparin & Singh (1989, J. Sound Vib.),
  x'' + 2ζx' + f(x) = F_m + F_a·cos(Ωτ), f the dead-zone spring of unit half-gap. The unit
  stiffness is kept in the linear part; the law is f(x) − x.

Both have constant mass and damping (the monodromy and Hill's method apply) and the base
frequency as parameter, unless ``omega`` says otherwise (e.g. Ω/2 for period-2 orbits, with the
forcing on harmonic ``forcing_harmonic``).
"""

from __future__ import annotations

import math

import numpy as np

from torsionkit.nonlinear.harmonic.solve import HarmonicProblem, frequency_parameter, second_order


def duffing(zeta: float, gamma: float, force: float) -> HarmonicProblem:
    """Return the Duffing oscillator: damping ratio ``zeta``, cubic ``gamma``, forcing ``force``."""

    def law(x, v):
        return gamma * x**3, 3 * gamma * x**2, np.zeros_like(v)

    def forcing(p, basis):
        f = np.zeros((1, basis.size))
        f[0, 1] = force
        return f, np.zeros_like(f)

    return HarmonicProblem(
        1,
        second_order(1.0, 2 * zeta, 1.0),
        law,
        forcing,
        frequency_parameter,
        mass=np.array([[1.0]]),
        damping=np.array([[2 * zeta]]),
    )


def dead_zone(x, v):
    """Evaluate the clearance oscillator's law f(x) − x (unit half-gap) and its derivatives.

    f(x) − x is −1 beyond the gap (x > 1), +1 below it and −x within: −clip(x, −1, 1).
    """
    inside = np.abs(x) <= 1
    return -np.clip(x, -1.0, 1.0), -inside.astype(float), np.zeros_like(v)


def clearance_oscillator(
    zeta: float, mean: float, amplitude: float, omega=None, forcing_harmonic: int = 1
) -> HarmonicProblem:
    """Return the clearance oscillator: damping ratio ``zeta``, forcing F_m + F_a·cos(Ωτ).

    ``omega(p) -> (base, dbase/dp)`` maps the parameter Ω to the base frequency (default the
    identity); the forcing acts on harmonic ``forcing_harmonic`` of the base.
    """
    omega = omega or frequency_parameter

    def forcing(p, basis):
        f = np.zeros((1, basis.size))
        f[0, 0] = mean
        f[0, 2 * forcing_harmonic - 1] = amplitude
        return f, np.zeros_like(f)

    return HarmonicProblem(
        1,
        second_order(1.0, 2 * zeta, 1.0, omega),
        dead_zone,
        forcing,
        omega,
        mass=np.array([[1.0]]),
        damping=np.array([[2 * zeta]]),
    )


def in_contact_start(zeta: float, mean: float, amplitude: float, omega: float, size: int):
    """Return the coefficients (1, size) of the in-contact (linear) solution at Ω = ``omega``."""
    y = np.zeros((1, size))
    y[0, 0] = 1 + mean
    y[0, 1] = amplitude / math.hypot(1 - omega**2, 2 * zeta * omega)
    return y
