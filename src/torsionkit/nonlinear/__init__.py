"""Nonlinear analysis: engine excitation, harmonic balance and the time-domain simulator."""
