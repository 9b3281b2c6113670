"""Reference problems of the harmonic balance machinery (nondimensional, with closed forms).

- :func:`duffing`: x'' + 2ζx' + x + γx³ = F·cos(Ωt).
- :func:`clearance_oscillator`: Comparin & Singh (1989, J. Sound Vib.),
  x'' + 2ζx' + f(x) = F_m + F_a·cos(Ωτ), f the dead-zone spring of unit half-gap. The unit
  stiffness is kept in the linear part; the law is f(x) − x.
- :func:`contact_two_dof`: two unit masses in a chain, ground–x1–x2–ground, unit springs,
  the second mass against a unilateral spring k_c·max(x2 − g, 0), the first forced.
- :func:`twin_well_duffing`: x'' + δx' − x + x³ = F·cos(Ωt) (Holmes 1979), a period-doubling
  cascade in each well.

All have constant mass and damping (the monodromy and Hill's method apply) and the base
frequency as parameter, unless ``omega`` says otherwise (e.g. Ω/2 for period-2 orbits, with the
forcing on harmonic ``forcing_harmonic``).
"""

from __future__ import annotations

import math

import numpy as np

from torsionkit.nonlinear.harmonic.basis import basis as fourier_basis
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


def contact_two_dof(
    contact: float = 20.0, gap: float = 0.5, force: float = 0.2, damping: float = 0.01
) -> HarmonicProblem:
    """Return the two-DOF chain with a unilateral spring on the second mass (nondimensional).

    M = I, K = [[2, −1], [−1, 2]], C = ``damping``·(K + I); the law k_c·max(x2 − g, 0)
    (``contact`` k_c, ``gap`` g) on the force direction x2; the forcing ``force``·cos(Ωt) on
    x1; the parameter Ω.
    """
    stiffness = np.array([[2.0, -1.0], [-1.0, 2.0]])

    def law(x, v):
        on = x > gap
        return np.where(on, contact * (x - gap), 0.0), np.where(on, contact, 0.0), np.zeros_like(v)

    def forcing(p, basis):
        f = np.zeros((2, basis.size))
        f[0, 1] = force
        return f, np.zeros_like(f)

    structure = second_order(np.eye(2), damping * (stiffness + np.eye(2)), stiffness)
    return HarmonicProblem(
        2, structure, law, forcing, frequency_parameter, directions=np.array([[0.0, 1.0]])
    )


def linear_start(problem: HarmonicProblem, p: float, size: int):
    """Return the coefficients (m, size) of the linear structure's response at parameter ``p``.

    The first harmonic of the forcing through Z(ω) alone (the laws left out).
    """
    f, _ = problem.forcing(p, fourier_basis((size - 1) // 2, 4 * size))
    z, _ = problem.stiffness(p, 1)
    x = np.linalg.solve(np.atleast_2d(z), f[:, 1] - 1j * f[:, 2])
    y = np.zeros((problem.m, size))
    y[:, 1], y[:, 2] = x.real, -x.imag
    return y


def twin_well_duffing(delta: float, force: float) -> HarmonicProblem:
    """Return the twin-well Duffing oscillator x'' + δ·x' − x + x³ = F·cos(Ωt).

    ``delta`` δ, ``force`` F (nondimensional; Holmes 1979: δ = 0.25, F = 0.3 is chaotic at
    Ω = 1). The linear part K = −1, the law x³; the parameter Ω.
    """

    def law(x, v):
        return x**3, 3 * x**2, np.zeros_like(v)

    def forcing(p, basis):
        f = np.zeros((1, basis.size))
        f[0, 1] = force
        return f, np.zeros_like(f)

    return HarmonicProblem(1, second_order(1.0, delta, -1.0), law, forcing, frequency_parameter)
