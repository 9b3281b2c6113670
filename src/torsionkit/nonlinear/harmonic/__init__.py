"""Harmonic balance: Fourier basis and AFT, continuation, Floquet stability, drivetrain HB."""
