"""sph_jax: differentiable, vectorised weakly-compressible SPH on JAX.

The package in layers, each importing only from those below it:

* ``physics``: kernels and one function per SPH term, on arrays;
* ``engine``: ``Scene`` / ``Params`` / ``State``, neighbour grid, force evaluation, step,
  the pure rollouts ``simulate`` / ``sweep``, input checks, buffer sizing;
* ``analysis``: post-processing, differentiable observables, references, output files;
* ``cases``: ready-made set-ups (``cases.cavity.setup(...)`` -> scene, state, params);
* ``driver``: the host loop ``run`` / ``run_sweep`` (chunks, reallocation, blow-up and
  steady-state stops, streaming output);
* ``jobs``: how to run each case properly (time unit, end, steady test, options per regime);
* ``studies``: the validation report, benchmark, stability map, calibration;
* ``cli``: the ``sph-jax`` command.
"""

from . import _xla

_xla.configure()  # before anything starts a JAX backend

from . import _deprecated  # noqa: E402

_deprecated.install()  # the module paths of 0.1 (sph_jax.runner, sph_jax.step, ...)

from . import analysis, cases, driver, engine, physics  # noqa: E402
from .analysis.observables import kinetic_energy as kinetic_energy  # noqa: E402
from .driver import RunInterrupted as RunInterrupted  # noqa: E402
from .driver import RunResult as RunResult  # noqa: E402
from .driver import SweepResult as SweepResult  # noqa: E402
from .driver import run as run  # noqa: E402
from .driver import run_sweep as run_sweep  # noqa: E402
from .engine.batch import sweep as sweep  # noqa: E402
from .engine.capacity import fit_capacity as fit_capacity  # noqa: E402
from .engine.core import Kind as Kind  # noqa: E402
from .engine.core import Params as Params  # noqa: E402
from .engine.core import Scene as Scene  # noqa: E402
from .engine.core import SimulationError as SimulationError  # noqa: E402
from .engine.core import State as State  # noqa: E402
from .engine.core import Status as Status  # noqa: E402
from .engine.core import describe_status as describe_status  # noqa: E402
from .engine.rollouts import relax as relax  # noqa: E402
from .engine.rollouts import simulate as simulate  # noqa: E402
from .engine.step import make_step as make_step  # noqa: E402
from .engine.step import stable_dt as stable_dt  # noqa: E402

__all__ = [
    "analysis", "cases", "driver", "engine", "physics", "Kind", "Params", "Scene", "State",
    "Status", "describe_status", "RunResult", "SweepResult", "RunInterrupted", "run",
    "run_sweep", "simulate", "relax", "sweep", "fit_capacity", "SimulationError",
    "kinetic_energy", "make_step", "stable_dt",
]
__version__ = "0.1.0"


def __getattr__(name):  # sph_jax.sweeps, sph_jax.kernels, ... of 0.1 as attributes too
    if f"{__name__}.{name}" in _deprecated.MOVED:
        import importlib

        return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
