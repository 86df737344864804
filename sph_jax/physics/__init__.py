"""The physics layer: kernels and one function per SPH term, on arrays (no scene, no state).

``kernels`` (smoothing kernels), ``terms`` (pair geometry, density, pressure, viscosity,
transport velocity), ``stress`` (strain rate, viscous stress, artificial viscosity, energy),
``boundary`` (wall extrapolations), ``corrections`` (kernel and gradient corrections,
XSPH, wall repulsion, variable h), ``eos`` (equations of state).
"""
