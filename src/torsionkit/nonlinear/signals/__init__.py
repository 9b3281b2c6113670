"""Signal processing shared by simulations and measurements: Fourier, orders, encoders."""
