"""Fourier basis and alternating frequency-time (AFT) evaluation for harmonic balance.

A periodic signal of the normalized time τ = ω·t (period 2π) is held as its real coefficients
``[c0, a1, b1, a2, b2, …, aH, bH]``: x(τ) = c0 + Σ a_k·cos kτ + b_k·sin kτ. The nonlinear laws are
evaluated at N equally spaced instants of the period and transformed back with the FFT; their
Jacobian with respect to the coefficients is formed from the laws' local derivatives at the same
instants (through the sampling and projection matrices), never by finite differences of the
whole residual, so a piecewise-linear law's kinks are handled exactly at the sample level.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

from torsionkit.toolkit.jit import njit


@dataclass(frozen=True)
class FourierBasis:
    """H harmonics sampled at N instants of the period.

    Parameters
    ----------
    harmonics : int
        Number of harmonics H of the base frequency. [-]
    samples : int
        Time samples N per period of the AFT (N > 2H; of the order of 1024 for H = 15-30 with
        piecewise-linear laws). [-]
    """

    harmonics: int
    samples: int

    def __post_init__(self):
        if self.harmonics < 1:
            raise ValueError(f"harmonics must be >= 1 (got {self.harmonics})")
        if self.samples <= 2 * self.harmonics:
            raise ValueError(
                f"samples ({self.samples}) must exceed twice the harmonics ({self.harmonics})"
            )

    @property
    def size(self) -> int:
        """Coefficients per signal, 2H + 1."""
        return 2 * self.harmonics + 1

    def doubled(self) -> FourierBasis:
        """Return the same harmonics at twice the samples."""
        return basis(self.harmonics, 2 * self.samples)

    def halved(self) -> FourierBasis:
        """Return the same harmonics at half the samples."""
        return basis(self.harmonics, self.samples // 2)

    def multiplication(self, g: NDArray) -> NDArray:
        """Matrices P·diag(g)·T (…, 2H+1, 2H+1) of sampled functions g (…, N), by the FFT.

        With G_n the discrete spectrum of g (n up to ±2H), the product's coefficients are the
        convolution F_k = Σ_j G_{k−j}·X_j, written out for the real basis: cos-cos
        Re(G_{k−j} + G_{k+j}), sin-cos −Im(G_{k−j} + G_{k+j}), cos-sin Im(G_{k−j} − G_{k+j}),
        sin-sin Re(G_{k−j} − G_{k+j}); exactly the sampled product's projection.
        """
        g = np.asarray(g, float)
        spec = np.fft.rfft(g.reshape(-1, g.shape[-1]), axis=-1) / self.samples
        return self.spectrum_multiplication(spec).reshape(*g.shape[:-1], self.size, self.size)

    def spectrum_multiplication(self, spec: NDArray) -> NDArray:
        """Matrices (k, 2H+1, 2H+1) of :meth:`multiplication` from half spectra (k, N/2+1).

        ``spec`` the discrete spectra G_n, n = 0…N/2 (``rfft(g)/N`` of the N samples, or the
        same coefficients corrected, e.g. for a jump located between two samples).
        """
        spec = np.ascontiguousarray(np.atleast_2d(spec), dtype=complex)
        out = np.empty((spec.shape[0], self.size, self.size))
        _convolution(spec, self.harmonics, self.samples, out)
        return out

    @cached_property
    def tau(self) -> NDArray:
        """Sampling instants of the normalized period. [rad]"""
        return 2 * math.pi * np.arange(self.samples) / self.samples

    @cached_property
    def sampling(self) -> NDArray:
        """Matrix T (N × 2H+1): signal samples = T · coefficients."""
        k = np.arange(1, self.harmonics + 1)
        t = np.empty((self.samples, self.size))
        t[:, 0] = 1.0
        t[:, 1::2] = np.cos(np.outer(self.tau, k))
        t[:, 2::2] = np.sin(np.outer(self.tau, k))
        return t

    @cached_property
    def projection(self) -> NDArray:
        """Matrix P (2H+1 × N): coefficients = P · samples (the discrete Fourier projection)."""
        p = self.sampling.T * (2.0 / self.samples)
        p[0] *= 0.5
        return p

    @cached_property
    def derivative(self) -> NDArray:
        """Matrix D (2H+1 × 2H+1) of d/dτ on the coefficients."""
        d = np.zeros((self.size, self.size))
        for k in range(1, self.harmonics + 1):
            d[2 * k - 1, 2 * k] = k  # a'_k = k·b_k
            d[2 * k, 2 * k - 1] = -k  # b'_k = −k·a_k
        return d

    def to_time(self, coefficients: NDArray) -> NDArray:
        """Return samples (…, N) of signals given by coefficients (…, 2H+1)."""
        c = np.asarray(coefficients, float)
        n = self.samples
        spec = np.zeros((*c.shape[:-1], n // 2 + 1), complex)
        spec[..., 0] = c[..., 0] * n
        spec[..., 1 : self.harmonics + 1] = 0.5 * (c[..., 1::2] - 1j * c[..., 2::2]) * n
        return np.fft.irfft(spec, n=n, axis=-1)

    def at(self, coefficients: NDArray, tau: NDArray) -> NDArray:
        """Return the signals of coefficients (…, 2H+1) at phases ``tau`` (n,) [rad], (…, n).

        The Fourier series summed at any τ (not only the N sampling instants).
        """
        c = np.asarray(coefficients, float)
        k = np.arange(1, self.harmonics + 1)
        arg = np.outer(k, np.atleast_1d(np.asarray(tau, float)))
        return c[..., :1] + c[..., 1::2] @ np.cos(arg) + c[..., 2::2] @ np.sin(arg)

    def from_time(self, samples: NDArray) -> NDArray:
        """Coefficients (…, 2H+1) of the first H harmonics of samples (…, N)."""
        h = self.harmonics
        spec = np.fft.rfft(np.asarray(samples, float), axis=-1)[..., : h + 1] / self.samples
        out = np.empty((*spec.shape[:-1], self.size))
        out[..., 0] = spec[..., 0].real
        out[..., 1::2] = 2 * spec[..., 1 : self.harmonics + 1].real
        out[..., 2::2] = -2 * spec[..., 1 : self.harmonics + 1].imag
        return out

    def amplitudes(self, coefficients: NDArray) -> NDArray:
        """0-peak amplitude per harmonic k = 1…H, shape (…, H)."""
        c = np.asarray(coefficients, float)
        return np.hypot(c[..., 1::2], c[..., 2::2])

    def phases(self, coefficients: NDArray) -> NDArray:
        """Phase φ_k of A_k·cos(kτ + φ_k) per harmonic, shape (…, H). [rad]"""
        c = np.asarray(coefficients, float)
        return np.arctan2(-c[..., 2::2], c[..., 1::2])


@functools.lru_cache(maxsize=64)
def basis(harmonics: int, samples: int) -> FourierBasis:
    """Return the (cached) basis of ``harmonics`` harmonics at ``samples`` samples."""
    return FourierBasis(harmonics, samples)


def aft(basis: FourierBasis, law, u: NDArray, omega: float, jacobian: bool = True):
    """Evaluate element-wise nonlinear laws by AFT.

    Parameters
    ----------
    basis : FourierBasis
        The basis.
    law : callable
        ``law(x, v) -> (f, df_dx, df_dv)`` on sample arrays of shape (m, N): the torque of each
        element at its coordinate x and rate v (d/dt), with the local derivatives.
    u : ndarray
        Coefficients of the m coordinates, shape (m, 2H+1).
    omega : float
        Base angular frequency (d/dt = ω·d/dτ). [rad/s]

    Returns
    -------
    forces : ndarray
        Coefficients of the law's output, shape (m, 2H+1).
    jac_x, jac_v : ndarray
        Per element, the Jacobians of the output coefficients with respect to the coordinate's
        coefficients through x and through v = ω·D·u (without the factor ω·D), shape
        (m, 2H+1, 2H+1): d forces_e / d u_e = jac_x[e] + ω·jac_v[e] @ D.
    samples : tuple of ndarray
        (x, v, f) at the sampling instants, shape (m, N).
    """
    d = basis.derivative
    both = basis.to_time(np.concatenate([u, u @ d.T]))
    m = u.shape[0]
    x, v = both[:m], omega * both[m:]
    f, dfdx, dfdv = law(x, v)
    forces = basis.from_time(f)
    if not jacobian:
        return forces, None, None, (x, v, f)
    if np.any(dfdv):
        both = basis.multiplication(np.concatenate([dfdx, dfdv]))
        jac_x, jac_v = both[:m], both[m:]
    else:
        jac_x = basis.multiplication(dfdx)
        jac_v = np.zeros_like(jac_x)
    return forces, jac_x, jac_v, (x, v, f)


def extrema(basis: FourierBasis, coefficients: NDArray) -> tuple[float, float]:
    """Minimum and maximum of a signal over the period, refined on its Fourier series.

    The sample extremes are polished by Newton's method on the derivative of the series, so the
    result does not depend on the sampling (a piecewise-linear law's contact loss is located on
    them).
    """
    c = np.asarray(coefficients, float)
    x = basis.to_time(c)
    rates = c @ basis.derivative.T  # d/dτ, and d²/dτ² below
    both = np.stack([rates, rates @ basis.derivative.T])
    out = []
    for j in (int(np.argmin(x)), int(np.argmax(x))):
        t = basis.tau[j]
        for _ in range(20):
            d1, d2 = basis.at(both, t)[:, 0]
            if d2 == 0.0:
                break
            step = d1 / d2
            t -= step
            if abs(step) < 1e-14:
                break
        out.append(float(basis.at(c, t)[0]))
    return min(out[0], float(x.min())), max(out[1], float(x.max()))


@njit(cache=True)
def _spectrum(spec, n, samples):
    """G_n of a real signal from its half spectrum ``spec`` (aliased, as sampled)."""
    n %= samples
    if n <= samples // 2:
        return spec[n]
    return np.conj(spec[samples - n])


@njit(cache=True)
def _convolution(spec, h, samples, out):
    """Fill ``out`` (k, 2H+1, 2H+1) with the real-basis convolution matrices of ``spec``."""
    for q in range(spec.shape[0]):
        s = spec[q]
        g0 = _spectrum(s, 0, samples)
        out[q, 0, 0] = g0.real
        for k in range(1, h + 1):
            gk = _spectrum(s, k, samples)
            out[q, 2 * k - 1, 0] = 2 * gk.real
            out[q, 2 * k, 0] = -2 * gk.imag
            out[q, 0, 2 * k - 1] = gk.real
            out[q, 0, 2 * k] = -gk.imag
            for j in range(1, h + 1):
                diff = _spectrum(s, k - j, samples)
                summ = _spectrum(s, k + j, samples)
                a = diff + summ
                b = diff - summ
                out[q, 2 * k - 1, 2 * j - 1] = a.real
                out[q, 2 * k, 2 * j - 1] = -a.imag
                out[q, 2 * k - 1, 2 * j] = b.imag
                out[q, 2 * k, 2 * j] = b.real
