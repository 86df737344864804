"""Taylor-Green vortex in the periodic unit square (Taylor & Green 1937).

    u = -U cos(2 pi x) sin(2 pi y) e^{-8 pi^2 t / Re},
    v =  U sin(2 pi x) cos(2 pi y) e^{-8 pi^2 t / Re},
    p = rho0 U^2 / 4 (cos 4 pi x + cos 4 pi y) e^{-16 pi^2 t / Re},

with Re = U L / nu, L = 1. The maximum speed decays as exp(-8 pi^2 t / Re),
the test of Adami, Hu & Adams 2013 sec. 3.2. No walls.
"""

from __future__ import annotations

import numpy as np

from .. import neighbours as nbl
from ..core import Kind, Params, Scene, State
from ..step import stable_dt
from ._lattice import grid_points, positive, positive_int
from .cavity import _with_dt

__all__ = ["setup", "analytic_velocity", "analytic_pressure", "decay_factor"]


def decay_factor(t, re):
    """exp(-8 pi^2 t / Re): analytic decay of the velocity amplitude."""
    return np.exp(-8.0 * np.pi**2 * np.asarray(t) / re)


def analytic_pressure(x, t, re, u0=1.0, rho0=1.0):
    """Exact pressure (zero mean) at positions ``x`` ``(N, 2)`` and time t."""
    x = np.asarray(x)
    f = decay_factor(t, re) ** 2 * rho0 * u0**2
    return -0.25 * f * (np.cos(4 * np.pi * x[:, 0]) + np.cos(4 * np.pi * x[:, 1]))


def analytic_velocity(x, t, re, u0=1.0):
    """Exact velocity ``(N, 2)`` at positions ``x`` ``(N, 2)`` and time t."""
    x = np.asarray(x)
    f = decay_factor(t, re) * u0
    u = -np.cos(2 * np.pi * x[:, 0]) * np.sin(2 * np.pi * x[:, 1])
    v = np.sin(2 * np.pi * x[:, 0]) * np.cos(2 * np.pi * x[:, 1])
    return f * np.stack([u, v], 1)


def setup(re: float = 100.0, nx: int = 50, *, kernel: str = "quintic", h_factor: float = 1.0,
          c0_factor: float = 10.0, pb_factor: float = 1.0, cfl: float = 0.9,
          rho0: float = 1.0, u0: float = 1.0, transport_velocity: bool = True,
          density: str = "summation", perturbation: float = 0.0, seed: int = 0):
    """Scene, state and params of the periodic Taylor-Green vortex.

    Args:
      re: Reynolds number u0 L / nu; nx: particles per side.
      perturbation: random displacement of the initial lattice, in units of dx.
    """
    re = positive("re", re)
    nx = positive_int("nx", nx, minimum=4)
    for name, val in (("h_factor", h_factor), ("c0_factor", c0_factor), ("cfl", cfl),
                      ("rho0", rho0), ("u0", u0)):
        positive(name, val)
    dx = 1.0 / nx
    h = h_factor * dx
    x = grid_points((nx, nx), dx, (0.0, 0.0))
    if perturbation:
        x = np.mod(x + perturbation * dx * np.random.default_rng(seed).uniform(-1, 1, x.shape),
                   1.0)
    n = len(x)
    c0 = c0_factor * u0
    scene = Scene(dim=2, n_fluid=n, box_lo=(0.0, 0.0), box_hi=(1.0, 1.0), periodic=(True, True),
                  kernel=kernel, h_max=h, skin=0.3 * dx, viscosity=True,
                  transport_velocity=transport_velocity, body_force=False, wall_model="none",
                  density=density)
    scene = nbl.allocate(scene, x)
    params = Params(h=h, c0=c0, nu=u0 / re, rho0=rho0, lid_velocity=0.0, dt=1.0,
                    body_force=np.zeros(2), p_background=pb_factor * rho0 * c0**2)
    params = _with_dt(params, stable_dt(scene, params, u0, cfl=cfl))
    v = analytic_velocity(x, 0.0, re, u0)
    # exact pressure through the linear EOS (used as is by the continuity scheme)
    p = analytic_pressure(x, 0.0, re, u0, rho0)
    state = State.create(x=x, v=v, rho=rho0 + p / c0**2, m=np.full(n, rho0 * dx * dx),
                         kind=np.full(n, Kind.FLUID), p=p)
    return scene, state, params
