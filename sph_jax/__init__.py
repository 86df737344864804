"""sph_jax: differentiable, vectorised weakly-compressible SPH on JAX."""

from . import _xla

_xla.configure()  # before anything starts a JAX backend

from . import cases, kernels, neighbours, sweeps
from .core import Kind as Kind
from .core import Params as Params
from .core import Scene as Scene
from .core import State as State
from .core import Status as Status
from .core import describe_status as describe_status
from .runner import RunResult as RunResult
from .runner import SimulationError as SimulationError
from .runner import kinetic_energy as kinetic_energy
from .runner import run as run
from .runner import simulate as simulate
from .step import make_step as make_step
from .step import stable_dt as stable_dt
from .sweeps import run_sweep as run_sweep
from .sweeps import sweep as sweep

__all__ = [
    "cases", "kernels", "neighbours", "Kind", "Params", "Scene", "State", "Status",
    "describe_status", "RunResult", "run", "simulate", "SimulationError", "kinetic_energy",
    "make_step", "stable_dt", "sweep", "run_sweep", "sweeps",
]
__version__ = "0.1.0"
