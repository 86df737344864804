"""Lid-driven (shear-driven) square cavity.

The unit square [0, L]^2 filled with fluid on a cell-centred lattice of
``nx x nx`` particles, surrounded by ``n_layers`` of dummy wall particles
(Adami et al. 2012). The wall particles above y = L form the lid, moving at
``U`` in +x. Nondimensional units U = L = rho0 = 1 by default, Re = U L / nu.

Default method ("modern"): quintic spline with h = dx (support 3 dx,
3 wall layers), summation density, linear equation of state with c0 = 10 U,
Morris viscosity, transport-velocity formulation with p_b = rho0 c0^2, kick-
drift-kick at 0.9 of the stable dt (notes in ``docs/physics-notes.md``).
"""

from __future__ import annotations

import numpy as np

from .. import neighbours as nbl
from ..core import Kind, Params, Scene, State
from ..step import stable_dt
from ._lattice import grid_points, positive, positive_int, wall_layers, with_dt

__all__ = ["setup", "sound_speed_factor", "run_times", "GHIA_VORTEX_RE100"]

GHIA_VORTEX_RE100 = (0.6172, 0.7344)


def sound_speed_factor(re: float, nx: int, *, h_factor: float = 1.0, c0_min: float = 10.0,
                       delta: float = 0.01) -> float:
    """c0 / U for the cavity: max(c0_min, sqrt(nu U / (h delta)) / U, 2 nu / (h U)).

    * c0_min = 10: Mach 0.1, density variation ~1 % (Monaghan 1994).
    * sqrt(nu U / (h delta)): Morris, Fox & Zhu 1997's viscous condition
      c0^2 >~ nu U / (L delta), with the kernel scale h in place of L: the shear
      at the lid corners varies over h. With c0 = 10 U fluid went through the
      walls at Re = 10 (nx = 40) and Re = 1 (nx = 12, 40); with this rule it
      did not (nx = 30, 40, 50).
    * 2 nu / h: at low Re the time step is viscous-limited (0.125 h^2 / nu);
      raising c0 until the acoustic limit 0.25 h / c0 meets it costs nothing.
    Nondimensional: nu / (U L) = 1 / Re, h / L = h_factor / nx.
    """
    nu, h = 1.0 / re, h_factor / nx
    return float(max(c0_min, (nu / (h * delta)) ** 0.5, 2.0 * nu / h))


def run_times(re: float, *, t_end: float = 40.0, t_min: float = 10.0):
    """(t_end, t_min) in L/U: the flow settles in about a diffusion time Re L / U at
    low Re and by t ~ 10-20 L / U at Re = 100: t_end = min(t_end, 2 Re + 1),
    t_min = min(t_min, Re / 2)."""
    return min(t_end, 2.0 * re + 1.0), min(t_min, 0.5 * re)


def setup(re: float = 100.0, nx: int = 50, *, kernel: str = "quintic",
          h_factor: float = 1.0, c0_factor: float | None = None, pb_factor: float = 1.0,
          cfl: float = 0.9, length: float = 1.0, lid_velocity: float = 1.0,
          rho0: float = 1.0, density: str = "summation", transport_velocity: bool = True,
          pressure_form: str = "adami", gamma: float = 1.0, skin_factor: float = 0.3,
          scheme: str = "modern"):
    """Scene, initial state and parameters of the cavity.

    Args:
      re: Reynolds number U L / nu (> 0).
      nx: fluid particles per side (dx = L / nx).
      kernel, h_factor: kernel name and h / dx.
      c0_factor: c0 / U; ``None`` (default) applies ``sound_speed_factor``
        (10 at Re = 100 up to nx = 100, more at low Re).
      pb_factor: transport-velocity background pressure / (rho0 c0^2).
      cfl: fraction of the stable time step (``stable_dt``).
      length, lid_velocity, rho0: physical scales (1, 1, 1 is nondimensional;
        e.g. 1e-3 m, 0.1 m/s, 1000 kg/m^3 for water at Re = 100).
      skin_factor: Verlet skin / dx.
      scheme: "modern" (only scheme so far).
    Returns:
      ``(scene, state, params)``.
    """
    if scheme != "modern":
        raise ValueError(f"scheme must be one of ['modern'], got scheme={scheme!r}")
    re = positive("re", re)
    nx = positive_int("nx", nx, minimum=4)
    for name, val in (("h_factor", h_factor), ("cfl", cfl), ("length", length),
                      ("lid_velocity", lid_velocity), ("rho0", rho0)):
        positive(name, val)
    if c0_factor is None:
        c0_factor = sound_speed_factor(re, nx, h_factor=h_factor)
    positive("c0_factor", c0_factor)
    if pb_factor < 0:
        raise ValueError(f"pb_factor must be >= 0, got pb_factor={pb_factor!r}")
    dx = length / nx
    h = h_factor * dx
    layers = wall_layers(kernel, h, dx)
    fluid = grid_points((nx, nx), dx, (0.0, 0.0))
    full = grid_points((nx + 2 * layers,) * 2, dx, (-layers * dx,) * 2)
    inside = np.all((full > 0) & (full < length), axis=1)
    walls = full[~inside]
    lid = walls[:, 1] > length
    walls = np.concatenate([walls[~lid], walls[lid]])
    n_wall, n_moving = int((~lid).sum()), int(lid.sum())
    x = np.concatenate([fluid, walls])
    kind = np.concatenate([np.full(len(fluid), Kind.FLUID), np.full(n_wall, Kind.WALL),
                           np.full(n_moving, Kind.MOVING_WALL)])
    n = len(x)
    c0 = c0_factor * lid_velocity
    nu = lid_velocity * length / re
    lo, hi = -layers * dx, length + layers * dx
    scene = Scene(
        dim=2, n_fluid=len(fluid), n_wall=n_wall, n_moving=n_moving,
        box_lo=(lo, lo), box_hi=(hi, hi), periodic=(False, False), kernel=kernel,
        h_max=h, skin=skin_factor * dx, density=density, pressure_form=pressure_form,
        viscosity=True, transport_velocity=transport_velocity, body_force=False,
        wall_model="adami", gamma=gamma, lid_direction=(1.0, 0.0),
        fluid_lo=(0.0, 0.0), fluid_hi=(length, length),
    )
    scene = nbl.allocate(scene, x)
    params = Params(
        h=h, c0=c0, nu=nu, rho0=rho0, lid_velocity=lid_velocity, dt=1.0,
        body_force=np.zeros(2), p_background=pb_factor * rho0 * c0**2,
    )
    params = with_dt(params, stable_dt(scene, params, lid_velocity, cfl=cfl))
    state = State.create(x=x, v=np.zeros((n, 2)), rho=np.full(n, rho0),
                         m=np.full(n, rho0 * dx * dx), kind=kind)
    return scene, state, params
