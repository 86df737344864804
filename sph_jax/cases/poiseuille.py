"""Body-force driven plane Poiseuille flow, periodic in x (Morris, Fox & Zhu 1997, sec. 4.1).

Channel of width L between fixed walls at y = 0 and y = L, fluid at rest at t = 0,
driven by a body force F in +x. The start-up profile is the series solution of
Morris et al. 1997 eq. (22):

    u(y, t) = F/(2 nu) y (L - y)
              - sum_{n>=0} 4 F L^2 / (nu pi^3 (2n+1)^3) sin(pi y (2n+1) / L)
                           exp(-(2n+1)^2 pi^2 nu t / L^2),

with u_max = F L^2 / (8 nu) at steady state.
"""

from __future__ import annotations

import numpy as np

from ..engine import neighbours as nbl
from ..engine.core import Kind, Params, Scene, State
from ..engine.step import stable_dt
from ..physics.kernels import get_kernel
from ._lattice import grid_points, h_max_for, override, positive, positive_int, wall_layers, with_dt

__all__ = ["setup", "analytic_velocity"]


def analytic_velocity(y, t, *, nu, force, width=1.0, n_terms=200):
    """Morris et al. 1997 eq. (22): u(y, t) for the start-up of Poiseuille flow."""
    y = np.asarray(y, dtype=float)
    u = force / (2 * nu) * y * (width - y)
    for n in range(n_terms):
        k = 2 * n + 1
        u = u - (4 * force * width**2 / (nu * np.pi**3 * k**3) * np.sin(np.pi * y * k / width)
                 * np.exp(-(k**2) * np.pi**2 * nu * t / width**2))
    return u


def setup(nu: float = 1.0, u_max: float = 1.0, nx: int = 20, *, kernel: str = "quintic",
          h_factor: float = 1.0, c0_factor: float = 10.0, cfl: float = 0.9, width: float = 1.0,
          rho0: float = 1.0, length_factor: float = 0.5, transport_velocity: bool = False,
          pb_factor: float = 1.0, density: str = "summation", pressure_form: str = "adami",
          walls: str = "dummy", **scene_options):
    """Scene, state and params of the channel.

    Args:
      nu: kinematic viscosity; u_max: steady centreline speed (sets F = 8 nu u_max / L^2).
      nx: fluid particles across the channel (dx = L / nx).
      length_factor: periodic length / L (at least 3 grid cells are enforced).
      walls: "dummy" (layers of dummy particles covering the support, generalized
        wall BC) or "virtual" (the seed thesis's single layer of virtual particles
        at dx/2 on each wall line, with Lennard-Jones repulsion D = c0^2, r0 = dx/2).
      scene_options: any other ``Scene`` field (e.g. ``viscosity="strain_rate"``).
    """
    if walls not in ("dummy", "virtual"):
        raise ValueError(f"walls must be one of ['dummy', 'virtual'], got walls={walls!r}")
    nu, u_max = positive("nu", nu), positive("u_max", u_max)
    nx = positive_int("nx", nx, minimum=4)
    for name, val in (("h_factor", h_factor), ("c0_factor", c0_factor), ("cfl", cfl),
                      ("width", width), ("rho0", rho0), ("length_factor", length_factor)):
        positive(name, val)
    dx = width / nx
    h = h_factor * dx
    layers = wall_layers(kernel, h, dx)
    cut = get_kernel(kernel).support * h + 0.3 * dx
    nl = max(int(round(length_factor * nx)), int(np.ceil(3 * cut / dx)) + 1)
    fluid = grid_points((nl, nx), dx, (0.0, 0.0))
    if walls == "virtual":
        xs = np.arange(2 * nl) * 0.5 * dx
        bottom = np.stack([xs, np.zeros_like(xs)], axis=1)
        top = np.stack([xs, np.full_like(xs, width)], axis=1)
        layers = 1
    else:
        bottom = grid_points((nl, layers), dx, (0.0, -layers * dx))
        top = grid_points((nl, layers), dx, (0.0, width))
    x = np.concatenate([fluid, bottom, top])
    n = len(x)
    kind = np.concatenate([np.full(len(fluid), Kind.FLUID), np.full(2 * len(bottom), Kind.WALL)])
    force = 8 * nu * u_max / width**2
    c0 = c0_factor * u_max
    skin = 0.3 * dx
    scene = Scene(
        dim=2, n_fluid=len(fluid), n_wall=2 * len(bottom), n_moving=0,
        box_lo=(0.0, -layers * dx), box_hi=(nl * dx, width + layers * dx),
        periodic=(True, False), kernel=kernel, skin=skin,
        h_max=h_max_for(h, kernel=kernel, skin=skin, period=nl * dx),
        viscosity=True, transport_velocity=transport_velocity, body_force=True,
        wall_model="adami", gamma=1.0, fluid_lo=(0.0, 0.0), fluid_hi=(nl * dx, width),
        density=density, pressure_form=pressure_form,
    )
    if walls == "virtual":
        scene = scene.replace(wall_model="virtual", wall_repulsion=True)
    scene = nbl.allocate(override(scene, scene_options, "poiseuille"), x)
    params = Params(h=h, c0=c0, nu=nu, rho0=rho0, lid_velocity=0.0, dt=1.0,
                    body_force=np.array([force, 0.0]),
                    p_background=pb_factor * rho0 * c0**2 if transport_velocity else 0.0,
                    repulsion_strength=c0**2, repulsion_radius=0.5 * dx)
    params = with_dt(params, stable_dt(scene, params, u_max, cfl=cfl))
    state = State.create(x=x, v=np.zeros((n, 2)), rho=np.full(n, rho0),
                         m=np.full(n, rho0 * dx * dx), kind=kind)
    return scene, state, params
