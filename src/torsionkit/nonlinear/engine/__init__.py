"""The crank-angle resolved engine: kernels, model, controller maps, excitation."""
