"""The module paths from before the package was grouped into layers (0.1), kept as aliases.

``import sph_jax.runner`` (or ``from sph_jax.step import stable_dt``) still works: it warns
(``FutureWarning``) and gives a module that resolves each name in the module(s) it moved to.
``MOVED`` is the map; the aliases go away in a later release.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.util
import sys
import types
import warnings

MOVED = {
    "sph_jax.kernels": ("sph_jax.physics.kernels",),
    "sph_jax.eos": ("sph_jax.physics.eos",),
    "sph_jax.terms": ("sph_jax.physics.terms",),
    "sph_jax.stress": ("sph_jax.physics.stress",),
    "sph_jax.boundary": ("sph_jax.physics.boundary",),
    "sph_jax.corrections": ("sph_jax.physics.corrections",),
    "sph_jax.core": ("sph_jax.engine.core",),
    "sph_jax.validation": ("sph_jax.engine.validation",),
    "sph_jax.neighbours": ("sph_jax.engine.neighbours",),
    "sph_jax.rates": ("sph_jax.engine.rates",),
    "sph_jax.step": ("sph_jax.engine.step",),
    "sph_jax.runner": ("sph_jax.engine.rollouts", "sph_jax.engine.capacity", "sph_jax.driver",
                       "sph_jax.analysis.observables", "sph_jax.engine.core"),
    "sph_jax.sweeps": ("sph_jax.engine.batch", "sph_jax.driver"),
    "sph_jax.observables": ("sph_jax.analysis.observables",),
    "sph_jax.gradients": ("sph_jax.analysis.gradients",),
    "sph_jax.references": ("sph_jax.analysis.references",),
    "sph_jax.io": ("sph_jax.analysis.io",),
    "sph_jax.plotting": ("sph_jax.analysis.plotting",),
    "sph_jax.report": ("sph_jax.studies.report",),
    "sph_jax.report_write": ("sph_jax.studies.report_write",),
    "sph_jax.bench": ("sph_jax.studies.bench",),
    "sph_jax.bench_pysph": ("sph_jax.studies.bench_pysph",),
    "sph_jax.stability": ("sph_jax.studies.stability",),
    "sph_jax.calibration": ("sph_jax.studies.calibration",),
}


class _Alias(importlib.abc.Loader):
    def create_module(self, spec):
        return types.ModuleType(spec.name)

    def exec_module(self, module):
        targets = MOVED[module.__name__]
        warnings.warn(f"{module.__name__} moved to {' and '.join(targets)}; import it from "
                      "there (the old path goes away in a later release)", FutureWarning,
                      stacklevel=2)
        mods = [importlib.import_module(t) for t in targets]
        if len(mods) == 1:  # the same module object: patching and identity keep working
            sys.modules[module.__name__] = mods[0]
            return

        def __getattr__(name):
            for m in mods:
                if hasattr(m, name):
                    return getattr(m, name)
            raise AttributeError(f"module {module.__name__!r} (moved to "
                                 f"{' and '.join(targets)}) has no attribute {name!r}")

        module.__getattr__ = __getattr__
        module.__all__ = sorted({n for m in mods for n in getattr(m, "__all__", ())})


class _Finder(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path, target=None):
        if name in MOVED:
            return importlib.util.spec_from_loader(name, _Alias())
        return None


def install() -> None:
    """Serve the old module paths (once per process)."""
    if not any(isinstance(f, _Finder) for f in sys.meta_path):
        sys.meta_path.append(_Finder())
