"""Ready-made scenes: each module's ``setup(...)`` returns ``(scene, state, params)``."""

from . import cavity, poiseuille, taylor_green
from ._lattice import H_HEADROOM, h_max_for

__all__ = ["cavity", "poiseuille", "taylor_green", "H_HEADROOM", "h_max_for"]
