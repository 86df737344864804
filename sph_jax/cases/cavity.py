"""Lid-driven (shear-driven) square cavity.

The unit square [0, L]^2 filled with fluid on a cell-centred lattice of
``nx x nx`` particles, surrounded by ``n_layers`` of dummy wall particles
(Adami et al. 2012). The wall particles above y = L form the lid, moving at
``U`` in +x. Nondimensional units U = L = rho0 = 1 by default, Re = U L / nu.

Default method ("modern"): Wendland C4 with h = 2 dx in 2-D (``MODERN_DEFAULTS``; support
4 dx, 4 wall layers; the quintic spline at h = 1.2 dx in 3-D), summation density, linear
equation of state with c0 = 10 U, Morris viscosity with the walls' velocity continued
through the wall along the quadratic that fits the fluid's velocities
(``Scene.wall_velocity="quadratic"``; in 3-D the linear profile, "linear", which against
the converged solution at Re = 100, nx = 50 took the centreline RMS u 0.0075 -> 0.0055, v
0.0045 -> 0.0040 and the vortex centre 0.0028 -> 0.0017 from Adami 2012's mirror, at the
same cost; ``studies.accuracy``), transport-velocity formulation with p_b = rho0 c0^2 and,
in 2-D, the drift's advective term ((v~ - v) . grad) v in place of Adami's stress
(``Scene.transport_stress="advective"``: at Re = 400, nx = 50 and Re = 1000, nx = 100 every
centreline error smaller, psi_min 0.78 -> 0.28 % and 1.75 -> 0.46 % strong; docs/validation.md),
in 2-D the fluid's depth before a wall that the wall velocity divides by floored at dx / 2
(``Scene.wall_depth_floor``: the first row's depth on the lattice, where 0.25 dx let a
particle pressed under the lid's corner give the ghosts an unresolved shear),
kick-drift-kick at 0.9 of the stable dt (notes in ``docs/physics-notes.md``).

``scheme="thesis"`` is the seed thesis's set-up (chapter 5.3, after Liu & Liu
2003 sec. 4.5): L = 1e-3 m, water, 40 x 40 fluid particles and one layer of
8 nx = 320 virtual particles at dx/2 on the walls, Gaussian kernel with h = dx,
normalised summation density, p/rho^2 momentum form with the strain-rate
viscous stress, artificial equation of state p = c0^2 rho (c0 from
``thesis_sound_speed_factor``), Lennard-Jones wall repulsion, leap-frog with
dt = 5e-5 s (or the stable dt where that is smaller), and below Re = 1 the XSPH
velocity filter of Liu & Liu's code. Any ``Scene`` field can be overridden with
``scene_options`` to mix the two methods.

Why the thesis scheme failed in Stokes flow, and what it needs there
(Re = 0.01, nx = 40, float64, leap-frog at dt = 5e-5 s unless stated; vortex
centre and psi_min averaged over the job's last 0.2 L^2/nu; Stokes flow:
(0.5, 0.765), psi_min -0.100):

==========================================  ======  ================  ========
c0 / U, repulsion D, XSPH                   t_end    centre            psi_min
==========================================  ======  ================  ========
10 (c0 = 10 U, old rule), D = c0^2          0.6      (0.973, 0.662)    -0.008
100 (Morris 1997's c0^2 = nu U / (L 0.01))  0.6      (0.983, 0.040)    -0.527
1000 (Liu & Liu's c = 0.01 m/s), D = c0^2   2.0      (0.373, 0.803)    -0.049
1000, D = 0.01 m^2/s^2 (Liu), dt 2.25e-5    0.6      (0.413, 0.775)    -0.066
100, XSPH velocity filter eps = 0.3         1.0      (0.976, 0.047)    -0.229
1000, XSPH velocity filter eps = 0.3        0.6      (0.462, 0.767)    -0.075
==========================================  ======  ================  ========

Two of our choices differed from the Fortran code the thesis ran (Liu & Liu
2003's, which the thesis used with only the lid speed changed per Re):

1. The sound speed. With normalised summation density the density stays rho0
   (rho_i = sum m_j W_ij / sum (m_j / rho_j) W_ij maps a uniform rho0 onto
   itself), so p = c0^2 rho is a uniform background pressure and its only force
   is -2 c0^2 / rho0 sum_j V_j grad W_ij: a number-density pressure, which is
   also what holds the fluid ~1.3 dx off the single wall layer (the gap). That
   arrangement relaxes by viscous drift at ~ kappa c0^2 dx / nu (kappa ~ 0.1, the
   kernel deficit), i.e. in ~ nu / (kappa c0^2): with c0 = 10 U at Re = 0.01 that
   is 1e3 L^2/nu, and the fluid, far too compressible (nu U / (L c0^2) = 1), piles
   up against the right wall (first row); with Morris's c0 = 100 U it is still
   10 L^2/nu, and the run is a breathing transient of ~1.4 U (second and fifth
   rows). Liu & Liu's c = 0.01 m/s is c0 = 10 nu / L (nu / L = 1e-3 m/s): the
   arrangement relaxes in ~0.1 L^2/nu (measured: the gap is 1.32 dx by 0.05
   L^2/nu and stays) and the flow is incompressible to nu U / (L c0^2) = 1e-4.
   Rule: c0 = 10 max(U, nu / L), Mach 0.1 on the larger of the advective and
   the viscous velocity scales; it is Liu & Liu's c at every Re <= 1 of the
   thesis's set-up (the thesis only changes U).
2. Liu & Liu's code adds the XSPH term to the velocity, not only to the
   advection (``time_integration``: ``vx = v_min + dt dvx + av``,
   ``average_velocity = .true.``, eps = 0.3): a filter of particle-scale
   velocity noise, which the strain-rate viscosity (two first derivatives) does
   not damp. With c0 = 1000 U the lattice's own motions, of order c0 times its
   disorder, are 1e3 times the flow's: without the filter the kinetic energy
   bursts to 30-70 x the Stokes flow's at t = 1.0 and 1.7 L^2/nu (third row);
   with it the transient is gone by 0.2 L^2/nu (last row). The filter is an
   extra viscosity of about eps h^2 / (4 dt) = 0.94 nu at dt = 5e-5 s; Stokes flow
   does not depend on the viscosity, so it costs nothing there, while at Re >= 1
   (c0 = 10 U, noise at the level the method holds without it) it would lower
   the effective Re: the preset switches it on below Re = 1 only.

Left as the thesis has it: the virtual particles' mass rho0 dx^2 at dx/2
spacing and the one layer (they make the gap), the repulsion's cut-off dx/2
(inactive once the gap has formed), p = c0^2 rho. The vortex is 25 % weak
(psi_min -0.075) through the gap's slip under the lid; its centre is where
Stokes flow puts it.
"""

from __future__ import annotations

import numpy as np

from ..engine import neighbours as nbl
from ..engine.core import Kind, Params, Scene, State
from ..engine.step import stable_dt
from ._lattice import (
    grid_points,
    h_max_for,
    override,
    perturbed,
    positive,
    positive_int,
    wall_layers,
    with_dt,
)

__all__ = ["setup", "setup_thesis", "MODERN_H_FACTOR", "MODERN_DEFAULTS", "modern_kernel",
           "KERNEL_H_FACTORS",
           "sound_speed_factor",
           "thesis_sound_speed_factor",
           "GHIA_VORTEX_RE100", "SCHEMES", "CUBE_PERTURBATION", "DISORDER_MARGIN"]

SCHEMES = ("modern", "thesis")
# Kernel, h / dx and wall velocity of the modern scheme, by dimension (``modern_kernel``).
# 2-D: Wendland C4 at h = 2 dx (support 4 dx, ~50 neighbours, 4 wall layers) with the
# quadratic wall velocity (``Scene.wall_velocity="quadratic"``). SPH's particle noise drains
# the mean flow like an excess viscosity and the wider kernel's smoother sums lower it, but
# under the lid the linear wall velocity's error grows with the support (it misses the
# boundary layer's curvature): the two together. Re = 400, nx = 50, t = 40 L/U (averages
# over the last 20), against the converged solution (u RMS, v RMS, centre, psi_min; the
# effective Re of ``studies.accuracy.effective_reynolds``): quintic, h = 1.2 dx, linear walls
# 0.0176, 0.0199, 0.0115, 1.68 % weak, Re_eff 349; Wendland C4, h = 2 dx, linear walls
# 0.0161, 0.0157, 0.0077, 1.16 % weak, Re_eff 370; with quadratic walls see
# docs/validation.md ("Numerical dissipation"). 3-D keeps the quintic at h = 1.2 dx and the
# linear wall velocity (not measured with the new ones).
# 2-D: the wall-depth floor at dx / 2 (docs/validation.md, "A floor of half a spacing");
# 3-D: ``Scene``'s own (not measured there).
MODERN_DEFAULTS = {2: {"kernel": "wendland_c4", "wall_velocity": "quadratic",
                       "transport_stress": "advective", "wall_depth_floor": 0.5},
                   3: {"kernel": "quintic", "wall_velocity": "linear",
                       "transport_stress": "conservative",
                       "wall_depth_floor": Scene.wall_depth_floor}}
# h / dx of each kernel the modern scheme has a default for (the defaults' own included): the
# ones measured in docs/validation.md (the quintic pairs at h = 1.5 dx; the Wendlands do not).
KERNEL_H_FACTORS = {"quintic": 1.2, "wendland_c2": 2.0, "wendland_c4": 2.0}
MODERN_H_FACTOR = KERNEL_H_FACTORS[MODERN_DEFAULTS[2]["kernel"]]  # the 2-D default's
CUBE_PERTURBATION = 0.1  # the cube's random start off the lattice, in dx (setup_modern)
# The modern scheme's neighbour list over a lattice start: its particles leave the lattice
# within the first L/U, and the fullest row of the disordered flow then holds up to 1.21x the
# lattice's count (48 -> 56-58 at nx = 12-50, Re = 0.01-1000, every fiftieth of a run to
# t = 4-6; the main job 57). allocate's own 1.1x + 2 (55 slots) overflowed in every such run,
# which cost a reallocation and a second compile of the chunk; 1.25x + 2 is 62 slots. (The
# thesis scheme's particles stay within 1.02x of the lattice's count. Measured with the
# quintic at h = 1.2 dx; Wendland C4 at h = 2 dx gets 87 slots, and its Re = 100 and 400 jobs
# at nx = 25 and 50 ran without a reallocation.)
DISORDER_MARGIN = 1.25
# The modern scheme's Verlet skin, in units of h. The time step is 0.25 h / (c0 + U)
# (stable_dt), so a particle's travel per step scales with h, and a skin in units of h keeps
# the steps between list rebuilds the same for every kernel and h / dx. 0.25 h is the 0.3 dx
# the quintic at h = 1.2 dx always had (3-D unchanged); Wendland C4 at h = 2 dx had kept
# 0.3 dx = 0.15 h and rebuilt its list on one step in four (250 per 1000 steps at nx = 50,
# profile_step.py): a build costs about two force evaluations, so the list was a third of a
# step. At 0.25 h = 0.5 dx: docs/performance.md ("The Verlet skin in units of h").
SKIN_PER_H = 0.25

GHIA_VORTEX_RE100 = (0.6172, 0.7344)


def sound_speed_factor(re: float, nx: int, *, h_factor: float = 1.0, c0_min: float = 10.0,
                       delta: float = 0.01) -> float:
    """c0 / U for the cavity: max(c0_min, sqrt(nu U / (dx delta)) / U, 2 nu / (h U)).

    * c0_min = 10: Mach 0.1, density variation ~1 % (Monaghan 1994).
    * sqrt(nu U / (dx delta)): Morris, Fox & Zhu 1997's viscous condition
      c0^2 >~ nu U / (L delta), with the particle spacing dx in place of L: the shear
      at the lid corners varies over the first rows of particles. With c0 = 10 U fluid
      crossed the wall surface at Re = 10 (nx = 40: +0.15 dx by step 3000) and Re = 1
      (nx = 12, 40); with this rule it did not (nx = 30, 40, 50; at Re = 10 it stays
      0.23 dx inside). Those were measured at h = dx; the rule had h there until
      2026-12-22, and with Wendland C4 at h = 2 dx its 14 U let fluid leave the box at
      Re = 10 (nx = 40, t = 0.47 L/U) and cross the lid by 0.02 dx at Re = 1 (44.7 U,
      t = 0.7); with dx (20 U and 63 U) it stays 0.05 and 0.15 dx inside.
    * 2 nu / h: at low Re the time step is viscous-limited (0.125 h^2 / nu);
      raising c0 until the acoustic limit 0.25 h / c0 meets it costs nothing.

    Nondimensional: nu / (U L) = 1 / Re, dx / L = 1 / nx, h / L = h_factor / nx.
    """
    nu, h, dx = 1.0 / re, h_factor / nx, 1.0 / nx
    return float(max(c0_min, (nu / (dx * delta)) ** 0.5, 2.0 * nu / h))


def thesis_sound_speed_factor(re: float, nx: int, *, mach_limit: float = 0.1,
                              artefact_limit: float = 25.0) -> float:
    """c0 / U of the thesis scheme: max(1, 1 / Re) / mach_limit, capped above Re = 1 at
    sqrt(artefact_limit nx / Re).

    * Below Re = 1, c0 = 10 nu / L (Mach 0.1 on the viscous velocity scale nu / L): the
      number-density pressure must relax the particle arrangement in a fraction of the
      diffusion time, ~ nu / (kappa c0^2) << L^2 / nu (module docstring, with the
      measurements). In the thesis's SI set-up this is Liu & Liu's c = 0.01 m/s at every
      Re <= 1; at Re = 1 both branches give Liu & Liu's 10 U.
    * Above Re = 1, Mach 0.1 (c0 = 10 U), until the wall artefact outweighs the viscous
      coupling to the lid: one layer of virtual particles under p = c0^2 rho pushes the
      fluid off the walls with ~0.8 c0^2 / dx, against ~nu U / dx^2 from the lid, a ratio
      (c0/U)^2 Re / nx (2.5 in Liu & Liu's case, Re = 1, nx = 40). At Re = 100 with
      c0 = 10 U (ratio 250) the lid barely drives the fluid, the vortex centre went to
      (0.41, 0.87) (float32) or (0.31, 0.85) (float64); holding the ratio at 25 gives
      c0 = 3.2 U there (Mach 0.32); the scan at Re = 100, nx = 40 gave (x_c, y_c) = (0.58,
      0.74), (0.54, 0.74), (0.50, 0.74), (0.41, 0.87) for c0/U = 2, 3, 4, 10, and the
      thesis's Table 9 is (0.544, 0.745). NOTE: the limit of 25 is calibrated on that
      scan, the one constant of the preset that is not derived. In Stokes flow the cap
      does not apply: inertia cannot press fluid into the gap, whose width (1.32 dx) does
      not depend on c0 once relaxed, and the lid's coupling across it does not depend on
      Re.

    Nondimensional: U = 1 and nu / (U L) = 1 / Re.
    """
    re = positive("re", re)
    if re < 1.0:
        return float(1.0 / (mach_limit * re))
    return float(min(1.0 / mach_limit, (artefact_limit * nx / re) ** 0.5))


def setup(re: float = 100.0, nx: int | None = None, *, scheme: str = "modern", **options):
    """Scene, initial state and parameters of the cavity for a method preset.

    ``scheme="modern"`` (default, ``nx`` = 50): ``setup_modern``;
    ``scheme="thesis"`` (``nx`` = 40): ``setup_thesis``. ``options`` go to that
    function. Returns ``(scene, state, params)``.
    """
    if scheme not in SCHEMES:
        raise ValueError(f"scheme must be one of {list(SCHEMES)}, got scheme={scheme!r}")
    if scheme == "thesis":
        return setup_thesis(re, 40 if nx is None else nx, **options)
    return setup_modern(re, 50 if nx is None else nx, **options)


def modern_kernel(dim: int = 2, kernel: str | None = None,
                  h_factor: float | None = None) -> tuple[str, float]:
    """The modern scheme's (kernel name, h / dx) in ``dim`` dimensions: the defaults, or
    ``kernel`` with its ``KERNEL_H_FACTORS`` entry where ``h_factor`` is None."""
    if dim not in MODERN_DEFAULTS:
        raise ValueError(f"dim must be one of {list(MODERN_DEFAULTS)}, got dim={dim!r}")
    kernel = MODERN_DEFAULTS[dim]["kernel"] if kernel is None else kernel
    if h_factor is not None:
        return kernel, h_factor
    if kernel not in KERNEL_H_FACTORS:
        raise ValueError(f"h_factor must be given (> 0) with kernel={kernel!r}: only "
                         f"{sorted(KERNEL_H_FACTORS)} have a default h / dx")
    return kernel, KERNEL_H_FACTORS[kernel]


def setup_modern(re: float = 100.0, nx: int = 50, *, kernel: str | None = None,
          h_factor: float | None = None, c0_factor: float | None = None, pb_factor: float = 1.0,
          cfl: float = 0.9, length: float = 1.0, lid_velocity: float = 1.0,
          rho0: float = 1.0, density: str = "summation", transport_velocity: bool = True,
          pressure_form: str = "adami", gamma: float = 1.0,
          skin_factor: float | None = None, dim: int = 2, perturbation: float | None = None,
          seed: int = 0, **scene_options):
    """Scene, initial state and parameters of the cavity, modern method.

    Args:
      re: Reynolds number U L / nu (> 0).
      nx: fluid particles per side (dx = L / nx).
      dim: 2, the square cavity, or 3, the lid-driven cube: the lid is the face y = L moving
        along +x in both, z the spanwise axis of the cube (nx^3 fluid particles).
      perturbation: random displacement of the fluid lattice, in units of dx (seeded by
        ``seed``); None: 0 in 2-D, ``CUBE_PERTURBATION`` in 3-D. NOTE: the cube's flow is
        mirror-symmetric about z = L/2, and so is a perfect lattice, to round-off: where the
        secondary flow converges on the mid-plane, mirror pairs of particles met head-on,
        where the kernel's gradient (and so their repulsion) vanishes, and stuck together
        (nx = 12, Re = 100: ``Status.COINCIDENT`` at t = 6.5 L/U, a pair 0.009 dx apart on
        z = L/2). A start off the lattice breaks the pairing.
      kernel, h_factor: kernel name and h / dx; None: ``modern_kernel(dim)`` (Wendland C4
        at h = 2 dx in 2-D, the quintic spline at h = 1.2 dx in 3-D). A kernel given without
        ``h_factor`` takes its ``KERNEL_H_FACTORS`` entry (any other kernel needs h_factor).
      c0_factor: c0 / U; ``None`` (default) applies ``sound_speed_factor``
        (10 at Re = 100 up to nx = 100, more at low Re).
      pb_factor: transport-velocity background pressure / (rho0 c0^2).
      cfl: fraction of the stable time step (``stable_dt``).
      length, lid_velocity, rho0: physical scales (1, 1, 1 is nondimensional;
        e.g. 1e-3 m, 0.1 m/s, 1000 kg/m^3 for water at Re = 100).
      skin_factor: Verlet skin / dx; None: ``SKIN_PER_H`` x h / dx (0.5 dx for the 2-D
        default, 0.3 dx for the quintic at h = 1.2 dx).
      scene_options: any other ``Scene`` field (e.g. ``viscosity="strain_rate"``).
    Returns:
      ``(scene, state, params)``.
    """
    re = positive("re", re)
    nx = positive_int("nx", nx, minimum=4)
    kernel, h_factor = modern_kernel(dim, kernel, h_factor)
    for name, val in (("h_factor", h_factor), ("cfl", cfl), ("length", length),
                      ("lid_velocity", lid_velocity), ("rho0", rho0)):
        positive(name, val)
    if skin_factor is None:
        skin_factor = SKIN_PER_H * h_factor
    if skin_factor < 0:
        raise ValueError(f"skin_factor must be >= 0 (Verlet skin / dx), got "
                         f"skin_factor={skin_factor!r}")
    if c0_factor is None:
        c0_factor = sound_speed_factor(re, nx, h_factor=h_factor)
    positive("c0_factor", c0_factor)
    if pb_factor < 0:
        raise ValueError(f"pb_factor must be >= 0, got pb_factor={pb_factor!r}")
    if dim not in (2, 3):
        raise ValueError(f"dim must be 2 or 3, got dim={dim!r}")
    dx = length / nx
    h = h_factor * dx
    layers = wall_layers(kernel, h, dx)
    fluid = grid_points((nx,) * dim, dx, (0.0,) * dim)
    if perturbation is None:
        perturbation = CUBE_PERTURBATION if dim == 3 else 0.0
    fluid = perturbed(fluid, perturbation, dx, seed)
    full = grid_points((nx + 2 * layers,) * dim, dx, (-layers * dx,) * dim)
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
        dim=dim, n_fluid=len(fluid), n_wall=n_wall, n_moving=n_moving,
        box_lo=(lo,) * dim, box_hi=(hi,) * dim, periodic=(False,) * dim, kernel=kernel,
        h_max=h_max_for(h), skin=skin_factor * dx, density=density, pressure_form=pressure_form,
        viscosity=True, transport_velocity=transport_velocity, body_force=False,
        wall_model="adami", wall_velocity=MODERN_DEFAULTS[dim]["wall_velocity"], gamma=gamma,
        transport_stress=MODERN_DEFAULTS[dim]["transport_stress"],
        wall_depth_floor=MODERN_DEFAULTS[dim]["wall_depth_floor"],
        lid_direction=(1.0,) + (0.0,) * (dim - 1),
        fluid_lo=(0.0,) * dim, fluid_hi=(length,) * dim,
        escape_margin=0.5 * dx,  # through the wall: past its first particle row
    )
    # a perturbed start is disordered already: allocate's own margin covers it
    room = {"neighbour_multiplier": DISORDER_MARGIN} if perturbation == 0 else {}
    scene = nbl.allocate(override(scene, scene_options, "cavity"), x, **room)
    params = Params(
        h=h, c0=c0, nu=nu, rho0=rho0, lid_velocity=lid_velocity, dt=1.0,
        body_force=np.zeros(dim), p_background=pb_factor * rho0 * c0**2,
    )
    params = with_dt(params, stable_dt(scene, params, lid_velocity, cfl=cfl))
    state = State.create(x=x, v=np.zeros((n, dim)), rho=np.full(n, rho0),
                         m=np.full(n, rho0 * dx**dim), kind=kind)
    return scene, state, params


def virtual_wall_points(nx: int, length: float):
    """The thesis's virtual particles (Liu & Liu 2003's ``virt_part``): one layer at
    dx/2 spacing on the four walls, 8 nx in all. Returns ``(fixed, lid)`` arrays:
    the lid row y = L has 2 nx + 1 points corners included, the bottom 2 nx + 1,
    each side wall 2 nx - 1."""
    s = np.arange(2 * nx + 1) * (0.5 * length / nx)
    inner = s[1:-1]
    lid = np.stack([s, np.full_like(s, length)], axis=1)
    bottom = np.stack([s, np.zeros_like(s)], axis=1)
    left = np.stack([np.zeros_like(inner), inner], axis=1)
    right = np.stack([np.full_like(inner, length), inner], axis=1)
    return np.concatenate([bottom, left, right]), lid


def setup_thesis(re: float = 1.0, nx: int = 40, *, kernel: str = "gaussian",
                 h_factor: float = 1.0, c0_factor: float | None = None, cfl: float = 0.9,
                 dt_max: float = 5e-5, length: float = 1e-3, rho0: float = 1000.0,
                 nu: float = 1e-6, xsph: bool | None = None, xsph_eps: float = 0.3,
                 xsph_form: str = "velocity",
                 repulsion_factor: float = 1.0, skin_factor: float = 0.3, **scene_options):
    """The seed thesis's cavity (chapter 5.3; Liu & Liu 2003 sec. 4.5), SI units.

    Args:
      re: Reynolds number; the lid speed is U = re nu / L (thesis 5.3).
      nx: fluid particles per side (thesis: 40); 8 nx virtual wall particles.
      kernel, h_factor: thesis: Gaussian, h = dx.
      c0_factor: c0 / U of the artificial equation of state p = c0^2 rho. The
        thesis does not state it; ``None`` applies ``thesis_sound_speed_factor``
        (10 / Re below Re = 1: Liu & Liu's c = 0.01 m/s = 10 nu / L; 10 up to
        Re = 16 at nx = 40; 3.2 at Re = 100). The modern rule (``sound_speed_factor``)
        does not fit this method: at Re = 1 it gives c0 = 80 U, and without the XSPH
        filter the vortex centre went to (0.26, 0.86).
      dt_max: the thesis's time step 5e-5 s, used where it is stable; at higher
        Re the CFL rule (``stable_dt`` at ``cfl``) is smaller and is used.
      xsph, xsph_eps, xsph_form: XSPH (Liu & Liu's code: on, eps = 0.3, added to the
        velocity, ``Scene.xsph_form = "velocity"``; the thesis does not mention it).
        ``None`` (default): on below Re = 1, where it damps the particle-scale noise of
        c0 = 10 nu / L and its extra viscosity (~0.94 nu at dt = 5e-5 s) leaves Stokes
        flow unchanged; off from Re = 1 (module docstring).
      repulsion_factor: Lennard-Jones strength D = factor * c0^2 with the cut-off
        r0 = dx / 2 (the virtual spacing, Liu & Liu's rr0). D ~ c0^2 keeps the
        repulsion's stiffness inside the acoustic time-step limit; Liu & Liu's
        D = 0.01 m^2/s^2 at U = 1e-3 m/s is 1.6x this at Re = 1.
      scene_options: any ``Scene`` field to override (mix with modern parts).
    Returns ``(scene, state, params)``.
    """
    re = positive("re", re)
    nx = positive_int("nx", nx, minimum=4)
    for name, val in (("h_factor", h_factor), ("cfl", cfl), ("dt_max", dt_max),
                      ("length", length), ("rho0", rho0), ("nu", nu),
                      ("repulsion_factor", repulsion_factor)):
        positive(name, val)
    dx = length / nx
    h = h_factor * dx
    lid_velocity = re * nu / length
    if c0_factor is None:
        c0_factor = thesis_sound_speed_factor(re, nx)
    positive("c0_factor", c0_factor)
    c0 = c0_factor * lid_velocity
    if xsph is None:
        xsph = re < 1.0
    fluid = grid_points((nx, nx), dx, (0.0, 0.0))
    fixed, lid = virtual_wall_points(nx, length)
    x = np.concatenate([fluid, fixed, lid])
    kind = np.concatenate([np.full(len(fluid), Kind.FLUID), np.full(len(fixed), Kind.WALL),
                           np.full(len(lid), Kind.MOVING_WALL)])
    n = len(x)
    pad = dx
    scene = Scene(
        dim=2, n_fluid=len(fluid), n_wall=len(fixed), n_moving=len(lid),
        box_lo=(-pad, -pad), box_hi=(length + pad, length + pad), periodic=(False, False),
        kernel=kernel, h_max=h_max_for(h), skin=skin_factor * dx, density="normalised",
        pressure_form="monaghan", viscosity="strain_rate", eos="artificial",
        integrator="leapfrog", transport_velocity=False, wall_model="virtual",
        wall_repulsion=True, xsph=bool(xsph), xsph_form=xsph_form, lid_direction=(1.0, 0.0),
        fluid_lo=(0.0, 0.0), fluid_hi=(length, length),  # virtual particles on the surface
    )
    scene = nbl.allocate(override(scene, scene_options, "cavity"), x)
    params = Params(
        h=h, c0=c0, nu=nu, rho0=rho0, lid_velocity=lid_velocity, dt=1.0,
        body_force=np.zeros(2), xsph_eps=xsph_eps,
        repulsion_strength=repulsion_factor * c0**2, repulsion_radius=0.5 * dx,
    )
    params = with_dt(params, min(dt_max, stable_dt(scene, params, lid_velocity, cfl=cfl)))
    state = State.create(x=x, v=np.zeros((n, 2)), rho=np.full(n, rho0),
                         m=np.full(n, rho0 * dx * dx), kind=kind)
    return scene, state, params


def __getattr__(name):
    if name == "run_times":  # moved in 0.2: run rules are the job's, not the set-up's
        raise AttributeError("cases.cavity.run_times moved to sph_jax.jobs.cavity.run_times "
                             "(in units of the time unit T = min(L/U, L^2/nu)); a cavity run "
                             "with every rule is sph_jax.jobs.cavity.run(out, re=..., nx=...)")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
