"""The analysis layer: pure post-processing of states, published references and output files.

``interpolation`` (SPH interpolation of the velocity at points), ``cavity`` (centrelines,
streamfunction, vortex centre, errors against the references), ``observables``
(differentiable objectives: centreline error, kinetic energy, psi_min), ``gradients``
(Taylor tests, ``checked``), ``references`` (Ghia, Botella & Peyret, the seed thesis's
tables, our converged references), ``converged`` and ``converged_cube`` (those references'
own solvers: the square cavity and the cube), ``cube`` (the cube's mid-plane), ``io``
(npz, csv, VTK, json), ``plotting`` (figures).

The cavity post-processing is importable from here too (``from sph_jax.analysis import
analyse_cavity``), as before ``analysis`` became a folder.
"""

from .cavity import (
    analyse_cavity,
    centrelines,
    profile_errors,
    sample_centreline,
    stagnation_point,
    streamfunction,
    strip_profile,
    velocity_grid,
    vortex_centre,
)
from .interpolation import mirrored_wall_velocity, sample_velocity

__all__ = ["analyse_cavity", "centrelines", "profile_errors", "sample_centreline",
           "stagnation_point", "streamfunction", "strip_profile", "velocity_grid",
           "vortex_centre", "mirrored_wall_velocity", "sample_velocity"]
