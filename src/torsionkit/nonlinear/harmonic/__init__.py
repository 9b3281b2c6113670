"""Harmonic balance: Fourier basis and AFT, continuation, Hill stability, drivetrain HB."""
