"""The three kinds of object: static ``Scene``, traced ``Params``, evolving ``State``.

* ``Scene`` is a frozen, hashable dataclass of Python values (dimension, particle
  counts, box, kernel name, which physics terms are on, neighbour capacities).
  It is closed over by ``make_step``; changing it recompiles.
* ``Params`` is an ``eqx.Module`` whose every field is a JAX array leaf (h, c0, nu,
  ...). It is the only thing ``jax.grad`` and ``jax.vmap`` touch.
* ``State`` is an ``eqx.Module`` pytree carried through ``lax.scan``.

Particles are ordered fluid first, then fixed walls, then moving walls, so that
"targets only" slices such as ``x[:n_fluid]`` are static.
"""

from __future__ import annotations

import dataclasses
import enum
import math

import equinox as eqx
import jax.numpy as jnp
from jax import Array

from ..physics.kernels import get_kernel
from ..physics.terms import MORRIS_REGULARISER
from .ranges import check_params

__all__ = ["Kind", "Status", "OVERFLOW", "CAUSE_ORDER", "COINCIDENT_FRACTION", "ROW_BLOCK_SLOTS",
           "ROW_BLOCK_THRESHOLD", "BUILD_BLOCK_THRESHOLD", "BLOCK_MIN_ROWS", "BLOCK_ALIGN",
           "Scene", "Params",
           "State", "describe_status", "first_cause", "SimulationError"]


class Kind(enum.IntEnum):
    """Particle kinds stored in ``State.kind``."""

    FLUID = 0
    WALL = 1
    MOVING_WALL = 2


class Status(enum.IntFlag):
    """Error bits OR-ed into ``State.status`` during a run (checked on the host).

    A step that sets any bit freezes the state at the last good step (``fail_step``
    records the first bad one). ``describe_status`` and ``first_cause`` read the bits
    in ``CAUSE_ORDER``: bad input first (invalid parameters, time running backwards: they
    make everything after them wrong, NaNs included), then non-finite values and the
    physical blow-ups, buffer overflows last, because a blow-up usually overflows the
    buffers too.
    """

    OK = 0
    NEIGHBOUR_OVERFLOW = 1
    CELL_OVERFLOW = 2
    NONFINITE = 4
    DENSITY_RANGE = 8
    ESCAPED = 16
    SMOOTHING_LENGTH = 32
    INVALID_PARAMS = 64
    TIME_REVERSED = 128
    COINCIDENT = 256
    WALL_NEIGHBOUR_OVERFLOW = 512


_STATUS_TEXT = {
    Status.INVALID_PARAMS: "invalid parameter (non-finite, or outside its valid range: "
                           "engine.ranges.PARAM_RULES)",
    Status.TIME_REVERSED: "time step dt <= 0 (time would stand still or run backwards)",
    Status.NONFINITE: "non-finite value (NaN/inf) in positions, velocities or density",
    Status.DENSITY_RANGE: "density ratio rho/rho0 outside the allowed range",
    Status.COINCIDENT: "two particles stuck together: closer than "
                       "Scene.coincident_fraction x their spacing, and not parting",
    Status.ESCAPED: "fluid particle left the domain (through a wall)",
    Status.SMOOTHING_LENGTH: "smoothing length grew past Scene.h_max (grid cut-off too short)",
    Status.CELL_OVERFLOW: "cell list overflow (more particles in a cell than capacity)",
    Status.NEIGHBOUR_OVERFLOW: "neighbour list overflow (more neighbours than capacity)",
    Status.WALL_NEIGHBOUR_OVERFLOW: "wall rows' neighbour overflow (a wall particle has more "
                                    "neighbours than Scene.wall_neighbour_capacity)",
}

# the fixed priority in which causes are reported (the first is the cause)
CAUSE_ORDER = tuple(_STATUS_TEXT)

# the default Scene.coincident_fraction: a pair closer than this fraction of the particle
# spacing (m / rho)^(1/dim), whose relative velocity would not part it by as much in a step,
# sets Status.COINCIDENT (rates.coincidence). Kernel gradients vanish at r = 0 (every kernel
# here is smooth there), so such a pair feels almost no force apart: two particles acting as
# one. 1e-3 and not 1e-2: in the corners of the thesis cavity (Re = 1, nx = 20, near step
# 676), where the flow stands still, two pairs came within 0.0145 dx and parted again slowly
COINCIDENT_FRACTION = 1e-3

# slots per block of rows in the force evaluation (neighbour slots, Scene.row_block) and in
# the neighbour build (candidate slots, Scene.build_block), and how many slots the rows must
# hold before the default blocks them: measured against the block size at nx = 50 to 200
# (performance page, "Blocks of rows")
ROW_BLOCK_SLOTS = 2**17
ROW_BLOCK_THRESHOLD = 2**18
BUILD_BLOCK_THRESHOLD = 2**21
# the fewest rows of a default block: the 3-D build's 2**17 / (27 x 84) = 57-row blocks ran
# the ABC box at nx = 24 at 0.07 M particle-steps/s against 0.12 unblocked and 0.13 in
# 256-row blocks (performance page)
BLOCK_MIN_ROWS = 256
# a default block's rows are a multiple of this (vector width; see _block)
BLOCK_ALIGN = 16


# the bits the host driver mends by growing buffers (and rerunning the chunk)
OVERFLOW = (Status.NEIGHBOUR_OVERFLOW | Status.CELL_OVERFLOW | Status.SMOOTHING_LENGTH
            | Status.WALL_NEIGHBOUR_OVERFLOW)


class SimulationError(RuntimeError):
    """A run or a capacity fit failed; ``result`` carries what was computed up to the failure."""

    def __init__(self, message, result):
        super().__init__(message)
        self.result = result


def describe_status(code: int) -> str:
    """Human-readable text for a ``Status`` bit mask: the cause first (``CAUSE_ORDER``),
    then the other bits set, e.g. the overflow a blow-up brought with it."""
    code = int(code)
    if code == 0:
        return "ok"
    texts = [t for bit, t in _STATUS_TEXT.items() if code & bit]
    unknown = code & ~sum(int(b) for b in CAUSE_ORDER)
    if unknown:
        texts.append(f"unknown status bits {unknown}")
    return texts[0] + (f" (also set: {'; '.join(texts[1:])})" if len(texts) > 1 else "")


def first_cause(code: int) -> Status:
    """The bit of ``code`` reported as the cause (``CAUSE_ORDER``); ``Status.OK`` for 0."""
    code = int(code)
    return next((bit for bit in CAUSE_ORDER if code & bit), Status.OK)


DENSITY_SCHEMES = ("summation", "continuity", "normalised")
PRESSURE_FORMS = ("adami", "monaghan", "symmetric")
VISCOSITY_FORMS = ("morris", "strain_rate", "none")
WALL_MODELS = ("adami", "virtual", "none")
EQUATIONS_OF_STATE = ("tait", "artificial")
INTEGRATORS = ("kdk", "leapfrog", "euler")
SMOOTHING_LENGTHS = ("constant", "density", "rate")
XSPH_FORMS = ("advection", "velocity")
WALL_VELOCITIES = ("adami", "linear", "quadratic", "mirror")
DENSITY_DIFFUSIONS = ("none", "molteni", "fourtakas")
TRANSPORT_STRESSES = ("conservative", "advective", "none")


@dataclasses.dataclass(frozen=True)
class Scene:
    """Static description of a simulation (hashable; a change recompiles).

    Attributes:
      dim: spatial dimension, 2 or 3.
      n_fluid, n_wall, n_moving: particle counts (fluid first in every array).
      box_lo, box_hi: corners of the domain including wall layers, ``(dim,)`` [m]
        (default: the unit box).
      periodic: per-axis periodicity (default: none).
      kernel: kernel name in ``sph_jax.physics.kernels.KERNELS``.
      h_max: largest smoothing length the run will see [m]; sets the grid cut-off.
      skin: Verlet skin added to the cut-off [m]; the list is rebuilt when a
        particle has moved more than ``skin / 2`` since the last build.
      neighbour_capacity: neighbours stored per particle (static buffer size).
      wall_neighbour_capacity: slots of a wall (or moving) particle's row that the wall
        stage reads (``None``: all ``neighbour_capacity``). Rows are packed left, so the first
        slots hold them all while no wall row has more neighbours; a build that finds more sets
        ``Status.WALL_NEIGHBOUR_OVERFLOW`` (the driver reallocates). ``neighbours.allocate``
        sizes it: a wall particle sees the fluid on one side only (the generalized walls keep
        no wall-wall pairs), at most 33 neighbours where the fluid rows need 73 (cavity,
        nx = 50), and the wall stage's pair arithmetic shrinks with it.
      cell_capacity: particles stored per grid cell.
      sort_by_cell: at every neighbour-list rebuild, reorder the fluid particles by
        grid cell (row-major) so that neighbours sit close in memory (walls never
        move and keep their order). Particle identity then changes with time:
        ``State`` rows are not the same particle from frame to frame. Off by
        default: on 2 CPU cores memory order made no difference up to nx = 200 and
        the reordering cost 4-14 % (neighbours.py profile note).
      row_block: fluid rows per block of the force evaluation (``neighbours.map_row_blocks``):
        ``None`` (default) blocks of about ``ROW_BLOCK_SLOTS / neighbour_capacity`` rows
        (evened out over the blocks, a multiple of ``BLOCK_ALIGN``: ``_block``) once
        the fluid has more than ``ROW_BLOCK_THRESHOLD`` neighbour slots, ``0`` never, ``b``
        blocks of ``b`` rows. A block's stages run over its ``(b, K)`` pair fields alone,
        which stay in the cache where the whole ``(N_fluid, K)`` block does not (the cost
        per slot tripled past ~1.3M slots, performance notes), at the price of each pair's
        geometry computed twice. Not for the CSPM density filter (``kernel_correction``)
        or the strain-rate viscosity: both need every row's new values first; they run
        unblocked.
      build_block: rows per block of the neighbour-list build (``neighbours.build``), as
        ``row_block`` with ``3^dim cell_capacity`` candidate slots per row in place of
        ``neighbour_capacity`` and ``BUILD_BLOCK_THRESHOLD``: ``None`` (default)
        automatic, ``0`` never, ``b`` rows. Same list either way.
      density: "summation" (Adami 2013 eq. 7; thesis 4.8), "continuity"
        (Monaghan 1992 eq. 3.1; thesis 5.12) or "normalised" (Randles & Libersky
        1996; thesis 4.14, CSPM 3.68 applied to the density). NOTE: as in Liu &
        Liu's code the denominator uses the previous step's densities, so it is a
        Shepard filter of the density field and does not respond to compression;
        with it the pressure force comes from the background term of
        ``eos="artificial"`` (p = c0^2 rho), whose p/rho^2 sum is a gradient of
        the number density.
      pressure_form: "adami" (Adami 2013 eq. 8 inter-particle pressure),
        "monaghan" (p/rho^2 form, Monaghan 1992 eq. 3.3; thesis 4.20) or
        "symmetric" ((p_i + p_j) / (rho_i rho_j); thesis 4.17 / 4.21).
      viscosity: "morris" (Morris 1997 eq. 8), "strain_rate" (viscous stress
        from the SPH strain-rate tensor; thesis 4.21-4.27) or "none". ``True`` /
        ``False`` are accepted for "morris" / "none". NOTE: the strain-rate
        operator (two first derivatives) does not damp particle-scale noise; in
        shear it needs a background pressure (``eos="artificial"`` or
        ``Params.p_offset`` > 0, as in the thesis), else an x-dependent mode grows
        at ~30 nu / L^2 in the Poiseuille test (tests/test_physics.py).
      artificial_viscosity: Monaghan 1992 eq. 4.1-4.2 Pi_ij with traced
        ``Params.alpha``, ``Params.beta`` (thesis 5.12).
      energy: integrate the specific internal energy (thesis 4.7 / 5.12); a
        diagnostic with these barotropic equations of state.
      xsph: XSPH velocity smoothing (Monaghan 1989 eq. 2.4) with ``Params.xsph_eps``.
      xsph_form: "advection" (Monaghan 1989: only the particles' advection velocity
        is smoothed, momentum stays with v) or "velocity" (Liu & Liu 2003's code,
        ``time_integration``: ``vx = v_min + dt dvx + av``, the XSPH term is added to
        the velocity itself once a step: a velocity filter, about an extra viscosity
        eps h^2 / (4 dt) with the Gaussian kernel).
      eos: "tait" (B = c0^2 rho0 / gamma; Monaghan 1994 eq. 3.3) or "artificial"
        (p = c0^2 rho; Morris 1997, Liu & Liu 2003's "form 2").
      integrator: "kdk" (kick-drift-kick), "leapfrog" (thesis 5.9-5.15) or
        "euler" (symplectic Euler, thesis 5.5).
      smoothing_length: "constant", "density" (h = h0 (rho0 / rho)^(1/d), thesis
        5.1) or "rate" (dh/dt = -h / (d rho) drho/dt, thesis 5.2). Variable h
        must stay below ``h_max`` (else ``Status.SMOOTHING_LENGTH``; the driver
        grows ``h_max`` and reruns the chunk).
      density_diffusion: delta-SPH density diffusion in the continuity equation
        (``physics.diffusion``): "none", "molteni" (Molteni & Colagrossi 2009) or
        "fourtakas" (the same with the hydrostatic part removed, Fourtakas et al. 2019:
        the form for flows under gravity), with ``Params.delta``; needs
        ``density="continuity"``.
      kernel_correction: CSPM kernel normalisation (Chen, Beraun & Carney 1999;
        thesis 3.68) of the density and wall interpolations.
      gradient_correction: CSPM / Bonet-Lok gradient correction (thesis 3.70, in
        matrix form) of every kernel gradient seen by fluid particles.
      viscous_regulariser: eta^2 / h^2 of the Morris viscosity's denominator
        r^2 + eta^2 (Morris, Fox & Zhu 1997 eq. 8 use 0.01). It only guards r -> 0, where the
        smooth kernels' r dW/dr / r^2 stays bounded anyway, but it also lowers every pair's
        term by eta^2 / r^2: with 0.01 at h = 2 dx the interior Laplacian is 2 % low, with
        0.0025 (eta = 0.1 dx) 0.5 % (the 2-D cavity; docs/validation.md, "Morris's
        regulariser", for why the cavity keeps 0.01). Must be > 0.
      transport_velocity: Adami, Hu & Adams 2013 transport-velocity formulation.
      transport_stress: the momentum term of the particles' drift v~ - v (with
        ``transport_velocity``): "conservative" (Adami 2013 eq. 8, (1/rho) div(rho v (v~ - v))
        = ((v~ - v) . grad) v + (v / rho) div(rho (v~ - v)); conserves momentum), "advective"
        (((v~ - v) . grad) v alone, the ALE convective term of a particle moving at v~, Sun et
        al. 2019 CMAME 348:912 sec. 2: it does not turn the drift's mass flux into momentum;
        with the continuity density that density's rate gains (v~ - v) . grad rho; the 2-D
        cavity's default) or "none".
      body_force: constant body force on/off.
      wall_model: "adami" (generalized wall BC, Adami 2012), "virtual" (the
        thesis's virtual particles: they take part in every sum with their own
        summed density and prescribed velocity; Liu & Liu 2003 sec. 4.4.3) or "none".
      wall_velocity: the wall velocity the Morris viscosity sees (wall model "adami"):
        "adami" (one mirrored velocity per wall particle, 2 v_wall - its Shepard mean
        of the fluid's, Adami 2012 eq. 23), "linear" (one per wall particle, from the
        linear profile through the wall velocity that its fluid neighbours' mean velocity
        and mean distance define, ``boundary.linear_wall_velocity``; also what the
        profiles are sampled with), "quadratic" (one per wall particle, the weighted
        least-squares quadratic through the wall velocity continued to its depth,
        ``boundary.quadratic_wall_velocity``: exact for a curved boundary layer) or
        "mirror" (per pair, the fluid particle's velocity reflected through the wall
        surface at the pair's distances, v_j = v_wall + (v_wall - v_i) d_j / d_i, Morris,
        Fox & Zhu 1997 sec. 3.3: exact for a linear profile; the wall surfaces are the
        faces of the ``fluid_lo``-``fluid_hi`` box on walled axes).
      wall_depth_floor: floor, in particle spacings, of the fluid depth in front of a wall
        that the "linear", "quadratic" and "mirror" wall velocities divide by: a ghost at
        depth d_w gets v_wall + (v_wall - v_f) d_w / max(d_f, floor dx). A fluid particle
        pressed closer to the wall than the floor would otherwise lend the deeper ghosts a
        shear of (v_wall - v_f) / d_f: at the lid's corner of the cavity (Re = 1000,
        nx = 50, twice the background pressure) one at 0.07 dx gave ghosts 7-22 U and the
        transport velocity's convective term then drove fluid through the side wall
        (docs/validation.md, "The lid's corner"). In (0, 1].
      tension: whether a pressure may fall below the reference pressure p(rho0) (the
        ambient pressure at a free surface). ``False`` floors the fluid's density at rho0
        and its pressure and the walls' extrapolated pressure at p(rho0): a free-surface
        liquid does not carry tension or expand below its rest density, it parts (or
        leaves a wall) instead. Without the floors, where a falling column passed a wall,
        the body-force term of Adami 2012 eq. 27 extrapolated a suction onto the wall
        particles above the fluid that pulled particles through the wall (the dam break
        at nx = 40 near T = 1.7, ``Status.ESCAPED``); with the pressure floor alone the
        jet that climbs the far wall thinned into particles of half the rest density
        (continuity density, T = 3.6, ``Status.DENSITY_RANGE``). The free-surface cases
        set it.
      wall_repulsion: Lennard-Jones-type repulsion of fluid by wall particles
        (Monaghan 1994 eq. 4.1; Liu & Liu 2003) with ``Params.repulsion_strength``
        and ``Params.repulsion_radius``.
      gamma: Tait exponent (1 is the linear equation of state).
      lid_direction: unit vector of the moving-wall velocity (default: +x).
      density_bounds: allowed rho/rho0 range; outside it the run is stopped.
      fluid_lo, fluid_hi: region fluid must stay in on walled axes (default: box),
        i.e. the wall surfaces; the initial fluid must lie inside it.
      coincident_fraction: a pair of particles closer than this fraction of their spacing
        (m / rho)^(1/dim), and not parting by as much in a step, sets ``Status.COINCIDENT``
        (default ``COINCIDENT_FRACTION``); 0 switches the check off (not traced).
      escape_margin: how far [m] past ``fluid_lo`` / ``fluid_hi`` a fluid particle
        must be to count as gone through a wall (``Status.ESCAPED``). The cavity
        uses half a spacing: past the first row of wall particles. A particle that
        only grazes the surface comes back (the stress map records the deepest
        excursion: +0.29 dx at c0 = 3 U, nx = 16), and an escape threshold at the
        surface itself stopped such runs (stability.py note).
    """

    dim: int
    n_fluid: int
    n_wall: int = 0
    n_moving: int = 0
    box_lo: tuple | None = None
    box_hi: tuple | None = None
    periodic: tuple | None = None
    kernel: str = "wendland_c2"
    h_max: float = 0.05
    skin: float = 0.0
    neighbour_capacity: int = 32
    wall_neighbour_capacity: int | None = None
    cell_capacity: int = 16
    sort_by_cell: bool = False
    row_block: int | None = None
    build_block: int | None = None
    density: str = "summation"
    pressure_form: str = "adami"
    viscosity: str = "morris"
    artificial_viscosity: bool = False
    energy: bool = False
    xsph: bool = False
    xsph_form: str = "advection"
    eos: str = "tait"
    integrator: str = "kdk"
    smoothing_length: str = "constant"
    density_diffusion: str = "none"
    kernel_correction: bool = False
    gradient_correction: bool = False
    viscous_regulariser: float = MORRIS_REGULARISER
    wall_depth_floor: float = 0.25
    transport_velocity: bool = True
    transport_stress: str = "conservative"
    body_force: bool = False
    wall_model: str = "adami"
    wall_velocity: str = "adami"
    tension: bool = True
    wall_repulsion: bool = False
    gamma: float = 1.0
    lid_direction: tuple | None = None
    density_bounds: tuple = (0.5, 2.0)
    fluid_lo: tuple | None = None
    fluid_hi: tuple | None = None
    escape_margin: float = 0.0
    coincident_fraction: float = COINCIDENT_FRACTION

    def __post_init__(self):
        if self.viscosity is True or self.viscosity is False:  # old boolean spelling
            object.__setattr__(self, "viscosity", "morris" if self.viscosity else "none")
        if self.dim not in (2, 3):
            raise ValueError(f"dim must be 2 or 3, got dim={self.dim!r}")
        # per-axis defaults in the scene's own dimension: the unit box, no periodic axis,
        # a lid moving along x
        for name, default in (("box_lo", 0.0), ("box_hi", 1.0), ("periodic", False),
                              ("lid_direction", 0.0)):
            if getattr(self, name) is None:
                value = (default,) * self.dim
                if name == "lid_direction":
                    value = (1.0,) + value[1:]
                object.__setattr__(self, name, value)
        for name in ("n_fluid", "n_wall", "n_moving"):
            v = getattr(self, name)
            if not isinstance(v, int) or v < 0:
                raise ValueError(f"{name} must be a non-negative int, got {name}={v!r}")
        if self.n_fluid < 1:
            raise ValueError(f"n_fluid must be >= 1, got n_fluid={self.n_fluid}")
        for name in ("box_lo", "box_hi", "periodic", "lid_direction"):
            if len(getattr(self, name)) != self.dim:
                raise ValueError(
                    f"{name} must have dim={self.dim} entries, got {name}={getattr(self, name)!r}"
                )
        if any(hi <= lo for lo, hi in zip(self.box_lo, self.box_hi)):
            raise ValueError(
                f"box_hi must exceed box_lo on every axis, got box_lo={self.box_lo}, "
                f"box_hi={self.box_hi}"
            )
        get_kernel(self.kernel)  # raises ValueError on unknown names
        if not self.h_max > 0:
            raise ValueError(f"h_max must be > 0, got h_max={self.h_max!r}")
        if not self.escape_margin >= 0:
            raise ValueError(
                f"escape_margin must be >= 0, got escape_margin={self.escape_margin!r}")
        if not 0 <= self.coincident_fraction < 1:
            raise ValueError(f"coincident_fraction must be in [0, 1), got "
                             f"coincident_fraction={self.coincident_fraction!r}")
        if not self.viscous_regulariser > 0:
            raise ValueError(f"viscous_regulariser must be > 0 (eta^2 / h^2), got "
                             f"viscous_regulariser={self.viscous_regulariser!r}")
        if not 0 < self.wall_depth_floor <= 1:
            raise ValueError(f"wall_depth_floor must be in (0, 1] (spacings), got "
                             f"wall_depth_floor={self.wall_depth_floor!r}")
        if self.skin < 0:
            raise ValueError(f"skin must be >= 0, got skin={self.skin!r}")
        for name in ("row_block", "build_block"):
            v = getattr(self, name)
            if v is not None and (not isinstance(v, int) or isinstance(v, bool) or v < 0):
                raise ValueError(f"{name} must be None or an int >= 0, got {name}={v!r}")
        for name in ("neighbour_capacity", "cell_capacity"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {name}={getattr(self, name)!r}")
        wk = self.wall_neighbour_capacity
        if wk is not None and (not isinstance(wk, int) or isinstance(wk, bool) or wk < 1):
            raise ValueError(f"wall_neighbour_capacity must be None or an int >= 1, got "
                             f"wall_neighbour_capacity={wk!r}")
        _choice("density", self.density, DENSITY_SCHEMES)
        _choice("pressure_form", self.pressure_form, PRESSURE_FORMS)
        _choice("wall_model", self.wall_model, WALL_MODELS)
        _choice("wall_velocity", self.wall_velocity, WALL_VELOCITIES)
        _choice("viscosity", self.viscosity, VISCOSITY_FORMS)
        _choice("eos", self.eos, EQUATIONS_OF_STATE)
        _choice("integrator", self.integrator, INTEGRATORS)
        _choice("smoothing_length", self.smoothing_length, SMOOTHING_LENGTHS)
        _choice("xsph_form", self.xsph_form, XSPH_FORMS)
        _choice("density_diffusion", self.density_diffusion, DENSITY_DIFFUSIONS)
        _choice("transport_stress", self.transport_stress, TRANSPORT_STRESSES)
        if self.density_diffusion != "none" and self.density != "continuity":
            raise ValueError(f"density_diffusion={self.density_diffusion!r} diffuses the "
                             "continuity equation's density: it needs density='continuity', "
                             f"got density={self.density!r}")
        if self.eos == "artificial" and self.gamma != 1.0:
            raise ValueError(f"gamma applies to eos='tait' only, got gamma={self.gamma!r} "
                             "with eos='artificial'")
        if not self.gamma >= 1.0:
            raise ValueError(f"gamma must be >= 1, got gamma={self.gamma!r}")
        for ax, p in enumerate(self.periodic):
            if p and self.box_hi[ax] - self.box_lo[ax] < 3 * self.cutoff:
                raise ValueError(
                    f"a periodic axis needs at least 3 grid cells: box length on axis {ax} is "
                    f"{self.box_hi[ax] - self.box_lo[ax]}, cut-off is {self.cutoff}"
                )

    @property
    def used_params(self) -> tuple:
        """The ``Params`` leaves this scene's step reads (the others are not traced)."""
        names = ["h", "c0", "nu", "rho0", "lid_velocity", "dt", "p_offset"]
        for on, more in ((self.body_force, ("body_force",)),
                         (self.artificial_viscosity, ("alpha", "beta")),
                         (self.transport_velocity, ("p_background",)),
                         (self.xsph, ("xsph_eps",)),
                         (self.density_diffusion != "none", ("delta",)),
                         (self.wall_repulsion, ("repulsion_strength", "repulsion_radius"))):
            if on:
                names.extend(more)
        return tuple(names)

    @property
    def drift_term(self) -> str:
        """The transport velocity's momentum term the step traces: ``transport_stress``, or
        "none" without ``transport_velocity``."""
        return self.transport_stress if self.transport_velocity else "none"

    @property
    def fluid_bounds(self) -> tuple:
        lo = self.box_lo if self.fluid_lo is None else self.fluid_lo
        hi = self.box_hi if self.fluid_hi is None else self.fluid_hi
        return tuple(lo), tuple(hi)

    @property
    def wall_wall_pairs(self) -> bool:
        """Whether neighbour lists keep wall-wall pairs: virtual walls sum their
        density and strain rate over walls too."""
        return self.wall_model == "virtual"

    @property
    def n(self) -> int:
        return self.n_fluid + self.n_wall + self.n_moving

    @property
    def support(self) -> float:
        return get_kernel(self.kernel).support

    @property
    def fluid_row_block(self) -> int | None:
        """Fluid rows per block of the force evaluation, ``None`` for all at once
        (``row_block``)."""
        if self.kernel_correction or self.viscosity == "strain_rate":
            return None
        return _block(self.row_block, self.n_fluid, self.neighbour_capacity,
                      ROW_BLOCK_THRESHOLD)

    @property
    def build_row_block(self) -> int | None:
        """Rows per block of the neighbour build, ``None`` for all at once (``build_block``)."""
        return _block(self.build_block, self.n, 3**self.dim * self.cell_capacity,
                      BUILD_BLOCK_THRESHOLD)

    @property
    def wall_slots(self) -> int:
        """Slots of a wall row the wall stage reads: ``wall_neighbour_capacity``, at most
        ``neighbour_capacity``."""
        wk = self.wall_neighbour_capacity
        return self.neighbour_capacity if wk is None else min(wk, self.neighbour_capacity)

    @property
    def cutoff(self) -> float:
        """Static interaction radius of the grid: support * h_max + skin [m]."""
        return self.support * self.h_max + self.skin

    @property
    def grid_shape(self) -> tuple:
        """Number of cells per axis (cells at least ``cutoff`` wide)."""
        return tuple(
            max(1, int(math.floor((hi - lo) / self.cutoff)))
            for lo, hi in zip(self.box_lo, self.box_hi)
        )

    def replace(self, **kw) -> Scene:
        return dataclasses.replace(self, **kw)


def _block(choice, rows, slots_per_row, threshold):
    """Rows per block (``Scene.row_block`` / ``build_block``): ``choice``, or with ``None``
    about ``ROW_BLOCK_SLOTS`` slots' worth (at least ``BLOCK_MIN_ROWS`` rows) once the rows hold
    more than ``threshold`` slots, evened out over the blocks that takes; ``None`` for all
    ``rows`` at once.

    Evened: ``neighbours.map_row_blocks`` starts its last block at ``rows - block``, so rows
    past a whole number of blocks are computed twice. Taylor-Green at nx = 100 (10000 rows,
    57 slots) took five blocks of 2299 rows, 1495 of them twice, and ran at 1.22 M
    particle-steps/s against 1.55 M in five blocks of 2000 (performance page, "Blocks of
    rows"). Rounded up to a multiple of ``BLOCK_ALIGN`` rows: the cavity at nx = 100 ran
    blocks of 1429 rows at 0.79 M and of 1432 or 1440 at 1.00 M."""
    b = choice
    if b is None:
        if rows * slots_per_row <= threshold:
            return None
        target = max(BLOCK_MIN_ROWS, ROW_BLOCK_SLOTS // slots_per_row)
        b = -(-rows // -(-rows // target))  # ceil(rows / number of blocks)
        b = -(-b // BLOCK_ALIGN) * BLOCK_ALIGN
    return None if b == 0 or b >= rows else b


def _choice(name, value, options):
    if value not in options:
        raise ValueError(f"{name} must be one of {list(options)}, got {name}={value!r}")


def _as_float(x):
    return jnp.asarray(x, dtype=jnp.result_type(float))


class Params(eqx.Module):
    """Traced physical and numerical parameters (all JAX array leaves).

    SI or nondimensional units, consistently.

    Attributes:
      h: smoothing length [m].
      c0: artificial speed of sound [m/s].
      nu: kinematic viscosity [m^2/s].
      rho0: reference density [kg/m^3].
      lid_velocity: speed of the moving wall along ``Scene.lid_direction`` [m/s].
      dt: time step [s].
      body_force: ``(dim,)`` acceleration applied to fluid [m/s^2].
      alpha, beta: Monaghan artificial-viscosity constants (Monaghan 1992 eq. 4.2).
      p_background: background pressure of the transport-velocity formulation
        (Adami, Hu & Adams 2013, eq. 13) [Pa].
      p_offset: constant added to the equation of state (chi in Adami 2013 eq. 10) [Pa].
      xsph_eps: XSPH constant epsilon (Monaghan 1989; 0.5 typical, Liu & Liu use 0.3).
      repulsion_strength: D of the wall repulsion (Monaghan 1994 eq. 4.1) [m^2/s^2].
      repulsion_radius: r0, its cut-off (the wall particle spacing) [m].
      delta: delta-SPH density-diffusion coefficient (Molteni & Colagrossi 2009; 0.1 usual;
        ``Scene.density_diffusion``).
    """

    h: Array = eqx.field(converter=_as_float)
    c0: Array = eqx.field(converter=_as_float)
    nu: Array = eqx.field(converter=_as_float)
    rho0: Array = eqx.field(converter=_as_float)
    lid_velocity: Array = eqx.field(converter=_as_float)
    dt: Array = eqx.field(converter=_as_float)
    body_force: Array = eqx.field(converter=_as_float)
    alpha: Array = eqx.field(converter=_as_float, default=0.0)
    beta: Array = eqx.field(converter=_as_float, default=0.0)
    p_background: Array = eqx.field(converter=_as_float, default=0.0)
    p_offset: Array = eqx.field(converter=_as_float, default=0.0)
    xsph_eps: Array = eqx.field(converter=_as_float, default=0.5)
    repulsion_strength: Array = eqx.field(converter=_as_float, default=0.0)
    repulsion_radius: Array = eqx.field(converter=_as_float, default=0.0)
    delta: Array = eqx.field(converter=_as_float, default=0.1)

    def __check_init__(self):
        check_params(self)  # ranges of concrete values; tracers pass


class State(eqx.Module):
    """Particle state carried through the scan.

    Attributes:
      x: ``(N, dim)`` positions [m].
      v: ``(N, dim)`` velocities [m/s] (prescribed velocity for walls).
      vt: ``(N, dim)`` transport (advection) velocity [m/s]; equals ``v`` without TVF.
      rho: ``(N,)`` density [kg/m^3].
      p: ``(N,)`` pressure [Pa].
      m: ``(N,)`` mass [kg].
      kind: ``(N,)`` int32 ``Kind`` codes.
      dvdt: ``(N, dim)`` acceleration from the last force evaluation [m/s^2].
      dvtdt: ``(N, dim)`` background-pressure (transport) acceleration [m/s^2].
      drhodt: ``(N,)`` density rate (continuity scheme or ``smoothing_length="rate"``)
        [kg/m^3/s].
      e, dedt: ``(N,)`` specific internal energy [J/kg] and its rate (zero unless
        ``Scene.energy``).
      h: ``(N,)`` per-particle smoothing length [m] (used only with a variable
        ``Scene.smoothing_length``; set from ``Params.h`` by ``initialise``).
      v_xsph: ``(N, dim)`` XSPH correction to the advection velocity [m/s].
      t: scalar time [s]; step: scalar int32 step count.
      status: scalar int32 ``Status`` bits; fail_step: first step with a bit set (-1 if none).
    """

    x: Array
    v: Array
    vt: Array
    rho: Array
    p: Array
    m: Array
    kind: Array
    dvdt: Array
    dvtdt: Array
    drhodt: Array
    e: Array
    dedt: Array
    h: Array
    v_xsph: Array
    t: Array
    step: Array
    status: Array
    fail_step: Array

    @staticmethod
    def create(x, v, rho, m, kind, p=None, e=None) -> State:
        """A state at t = 0 with zero rates; arrays are validated for shape.

        ``h`` is set to zero here and filled from ``Params.h`` by ``initialise``.
        """
        x = _as_float(x)
        n, dim = x.shape
        v = _as_float(v)
        rho = _as_float(rho)
        m = _as_float(m)
        kind = jnp.asarray(kind, dtype=jnp.int32)
        p = jnp.zeros_like(rho) if p is None else _as_float(p)
        e = jnp.zeros_like(rho) if e is None else _as_float(e)
        for name, arr, shape in (("v", v, (n, dim)), ("rho", rho, (n,)), ("m", m, (n,)),
                                 ("kind", kind, (n,)), ("p", p, (n,)), ("e", e, (n,))):
            if arr.shape != shape:
                raise ValueError(
                    f"{name} must have shape {shape} to match x of shape {x.shape}, "
                    f"got {name}.shape={arr.shape}"
                )
        return State(
            x=x, v=v, vt=v, rho=rho, p=p, m=m, kind=kind,
            dvdt=jnp.zeros_like(x), dvtdt=jnp.zeros_like(x), drhodt=jnp.zeros_like(rho),
            e=e, dedt=jnp.zeros_like(rho), h=jnp.zeros_like(rho), v_xsph=jnp.zeros_like(x),
            t=jnp.zeros((), x.dtype), step=jnp.zeros((), jnp.int32),
            status=jnp.zeros((), jnp.int32), fail_step=jnp.full((), -1, jnp.int32),
        )
