"""Ready-made scenes: each module's ``setup(...)`` returns ``(scene, state, params)``."""

from . import cavity

__all__ = ["cavity"]
