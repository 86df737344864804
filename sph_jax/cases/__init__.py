"""Ready-made scenes: each module's ``setup(...)`` returns ``(scene, state, params)``."""

from . import cavity, poiseuille, taylor_green

__all__ = ["cavity", "poiseuille", "taylor_green"]
