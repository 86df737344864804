"""sph_jax: differentiable, vectorised weakly-compressible SPH on JAX."""

from . import _xla

_xla.configure()  # before anything starts a JAX backend  # noqa: E402

from . import cases, kernels, neighbours  # noqa: E402
from .core import Kind as Kind, Params as Params, Scene as Scene, State as State
from .core import Status as Status, describe_status as describe_status
from .runner import RunResult as RunResult, run as run, simulate as simulate
from .runner import SimulationError as SimulationError, kinetic_energy as kinetic_energy
from .step import make_step as make_step, stable_dt as stable_dt

__all__ = [
    "cases", "kernels", "neighbours", "Kind", "Params", "Scene", "State", "Status",
    "describe_status", "RunResult", "run", "simulate", "SimulationError", "kinetic_energy",
    "make_step", "stable_dt",
]
__version__ = "0.1.0"
