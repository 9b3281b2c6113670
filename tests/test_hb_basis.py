"""The Fourier basis's series at any phase and its multiplication from a spectrum."""

import math

import numpy as np

from torsionkit.nonlinear.harmonic.basis import FourierBasis


def test_the_series_at_any_phase():
    # At the sampling instants the series is the inverse FFT's samples (to rounding, 1e-13);
    # between them it is the closed form of the signal the coefficients hold:
    # 0.3 + cos τ − 0.5·sin 3τ at τ = 0.1234.
    b = FourierBasis(5, 64)
    rng = np.random.default_rng(1)
    c = rng.normal(size=(3, b.size))
    np.testing.assert_allclose(b.at(c, b.tau), b.to_time(c), atol=1e-13)
    one = np.zeros(b.size)
    one[0], one[1], one[6] = 0.3, 1.0, -0.5
    tau = 0.1234
    closed = 0.3 + math.cos(tau) - 0.5 * math.sin(3 * tau)
    assert abs(b.at(one, [tau])[0] - closed) <= 1e-15


def test_multiplication_from_the_spectrum():
    # The product matrices from the half spectra rfft(g)/N are those from the samples, and
    # applied to coefficients they give the coefficients of the sampled product (exact for
    # the band-limited product, to rounding).
    b = FourierBasis(4, 32)
    rng = np.random.default_rng(2)
    g = rng.normal(size=(2, b.samples))
    spec = np.fft.rfft(g, axis=-1) / b.samples
    np.testing.assert_array_equal(b.spectrum_multiplication(spec), b.multiplication(g))
    x = np.zeros(b.size)
    x[1] = 1.0  # cos τ
    smooth = 1.0 + 0.5 * np.cos(b.tau)  # (1 + 0.5 cos τ)·cos τ = 0.25 + cos τ + 0.25 cos 2τ
    prod = b.multiplication(smooth[None])[0] @ x
    np.testing.assert_allclose(prod, b.from_time(smooth * b.to_time(x)), atol=1e-14)
    np.testing.assert_allclose(prod[:4], [0.25, 1.0, 0.0, 0.25], atol=1e-14)
