"""SPH interpolation of the velocity field at arbitrary points.

Field values at arbitrary points come from Shepard-normalised SPH interpolation
(Shepard 1968; Randles & Libersky 1996 eq. 2.3), ``order=0``:

    f(x) = sum_j V_j f_j W(x - x_j, h) / sum_j V_j W(x - x_j, h),   V_j = m_j / rho_j,

or (``order=1, 2``) from a moving-least-squares fit of a polynomial of that degree in
x - x_j with the same weights V_j W (Lancaster & Salkauskas 1981; in SPH, Dilts 1999
IJNME 44:1115), the fit's value at x. Shepard's is a kernel average: on a lattice it
is f + (sigma^2 / 2) lap f, sigma^2 the kernel's second moment, which at h = dx puts a
smoothing bias of ~0.002 U on the cavity's Re = 100 lid boundary layer and makes
psi_min 0.4 % weak; the quadratic fit reproduces quadratics exactly and removes it
(a converged field on the nx = 50 particles: centreline RMS 0.0009 -> 0.00015,
psi_min bias 0.35 % -> 3e-4 %; ``studies.accuracy.sampling_error``).

Dummy wall particles take part with the fluid's velocity continued linearly through the
wall (``mirrored_wall_velocity``), so profiles stay right up to the walls. Everything here is a
jnp function of the state and ``params.h``: differentiable.

The sums run over the particles of the 3^dim grid cells around each point
(``neighbours.candidates_at``, ``search="grid"``): 9 C candidates instead of all N. At the
cavity's nx = 50 (N = 3364, C = 36, a developed flow) a frame's 512-point quadratic fit
takes 16 ms against 194 ms over all particles (2026-12-21). ``search="all"`` sums over
every particle (the reference the tests compare with), as does a grid whose stencil holds no
fewer slots than particles (3^dim C >= N: the lid-driven cube at nx = 8, where the cube job's
test ran in 46 s instead of 96). A grid cell that holds more
particles than ``Scene.cell_capacity``, or an ``h`` past the grid's reach
(``support h > Scene.cutoff``), would drop particles: the samples are
then NaN instead of silently short.
"""

from __future__ import annotations

import functools

import equinox as eqx
import jax
import jax.numpy as jnp

from ..engine.core import Params, Scene, State
from ..engine.neighbours import candidates_at, displacement, gather
from ..engine.rates import SHEPARD_FLOOR, profile_wall_velocity, wall_depth_min, wall_velocity
from ..engine.validation import check_params, check_shapes
from ..physics.boundary import no_slip_velocity
from ..physics.kernels import get_kernel
from ..physics.terms import wall_pair_geometry

__all__ = ["sample_velocity", "mirrored_wall_velocity", "extend_walls", "sampler",
           "SAMPLING_ORDERS", "SEARCHES"]

SAMPLING_ORDERS = (0, 1, 2)
SEARCHES = ("grid", "all")


def _reach(scene: Scene, state: State, params: Params, points, n: int, search: str):
    """The particles ``0..n-1`` that can lie within the kernel's reach of ``points`` ``(M, dim)``.

    Returns ``(j, ok)``: ``j`` ``(M, K)`` int32 indices with sentinel ``n`` (``K = n`` for
    ``search="all"``, ``3^dim C`` for ``"grid"``, or ``n`` where that is no fewer), and
    ``ok``, a bool scalar, False when the grid cannot hold every particle in reach (a cell
    overflow, or ``support h`` past ``Scene.cutoff``).
    """
    if search not in SEARCHES:
        raise ValueError(f"search must be one of {SEARCHES}, got search={search!r}")
    # a stencil of at least n slots (a coarse grid: the lid-driven cube at nx = 8 has 3^3 cells
    # of 274) holds no fewer candidates than all n particles, so it sums over all of them
    if search == "all" or 3**scene.dim * scene.cell_capacity >= n:
        return jnp.broadcast_to(jnp.arange(n, dtype=jnp.int32), (points.shape[0], n)), \
            jnp.ones((), bool)
    cand, overflow = candidates_at(scene, state.x, points)  # sentinel scene.n
    within = scene.support * params.h <= scene.cutoff * (1 + 1e-6)
    return jnp.where(cand < n, cand, n), within & ~overflow


def mirrored_wall_velocity(scene: Scene, state: State, params: Params, *, form="linear",
                           search="grid"):
    """``(N, dim)`` velocities: fluid as is, dummy walls the fluid's field continued through
    the wall: ``form="linear"`` (default, whatever the solver uses: the linear profile
    through the wall velocity, ``boundary.linear_wall_velocity``, on which the quadratic
    fit's error at the walls depends: 0.0004 U against 0.004 with ``"adami"`` for a
    converged field at nx = 30), ``"quadratic"`` (``boundary.quadratic_wall_velocity``, the
    solver's ``Scene.wall_velocity="quadratic"``) or ``"adami"`` (2 v_prescribed - Shepard
    mean of fluid).
    ``search``: the fluid neighbours from the grid (default) or all fluid particles
    (``"all"``); a grid that cannot hold them all gives NaN wall velocities (``_reach``).

    Virtual walls (``wall_model="virtual"``) sit on the wall line and carry
    their prescribed velocity as they are.
    """
    if form not in ("linear", "quadratic", "adami"):
        raise ValueError(f"form must be 'linear', 'quadratic' or 'adami', got form={form!r}")
    kern = get_kernel(scene.kernel)
    nf = scene.n_fluid
    if scene.n == nf:
        return state.v
    if scene.wall_model == "virtual":
        return jnp.concatenate([state.v[:nf], wall_velocity(scene, state.kind[nf:], params)])
    xw = state.x[nf:]
    j, ok = _reach(scene, state, params, xw, nf, search)
    d_wf = displacement(scene, gather(state.x[:nf], j), xw[:, None])  # fluid - wall (Nw, K, dim)
    w = wall_pair_geometry(kern, scene.dim, params.h, j, d_wf, nf).w  # masked to j < nf
    v_f = gather(state.v[:nf], j)
    vw = wall_velocity(scene, state.kind[nf:], params)
    floor = SHEPARD_FLOOR * kern.w(jnp.zeros((), state.x.dtype), params.h, scene.dim)
    if form in ("linear", "quadratic"):
        v_w = profile_wall_velocity(scene, xw, d_wf, w, v_f, vw, floor=floor,
                                    d_min=wall_depth_min(scene, state.m[nf:], params.rho0),
                                    h=params.h, form=form)
    else:
        v_w = no_slip_velocity(w.sum(1), jnp.einsum("wk,wkd->wd", w, v_f), vw, floor=floor)
    return jnp.concatenate([state.v[:nf], jnp.where(ok, v_w, jnp.nan)])


def extend_walls(scene: Scene, state: State, params: Params) -> State:
    """``state`` with its wall particles' velocity replaced by ``mirrored_wall_velocity``'s,
    for ``sample_velocity(..., extended=True)``: many samples of one frame then pay for
    the wall extension (all wall-fluid pairs) once."""
    return eqx.tree_at(lambda s: s.v, state, mirrored_wall_velocity(scene, state, params))


def sample_velocity(scene: Scene, state: State, params: Params, points, *, walls: bool = True,
                    order: int = 0, extended: bool = False, search: str = "grid"):
    """Velocity at ``points`` ``(M, dim)`` -> ``(M, dim)``: Shepard-interpolated
    (``order=0``) or a moving-least-squares fit of degree ``order`` (module docstring).
    ``extended``: ``state`` comes from ``extend_walls`` (its wall velocities are used as
    they are). ``search``: the particles in reach from the grid (default) or all of them
    (``"all"``); NaN where the grid cannot hold them all (``_reach``).

    Concrete parameters and the state's shapes are checked (``ValueError``), so that an
    observable of a bad input says so instead of returning a number.
    """
    if order not in SAMPLING_ORDERS:
        raise ValueError(f"order must be one of {SAMPLING_ORDERS}, got order={order!r}")
    check_shapes(scene, state)
    check_params(params)
    points = jnp.asarray(points)
    if points.ndim != 2 or points.shape[1] != scene.dim:
        raise ValueError(f"points must have shape (M, {scene.dim}), got shape {points.shape}")
    kern = get_kernel(scene.kernel)
    points = jnp.asarray(points, state.x.dtype)
    v = mirrored_wall_velocity(scene, state, params, search=search) \
        if walls and not extended else state.v
    n = scene.n if walls else scene.n_fluid
    j, ok = _reach(scene, state, params, points, n, search)
    d = displacement(scene, gather(state.x[:n], j), points[:, None])  # x_j - x (M, K, dim)
    vol = gather(state.m[:n] / state.rho[:n], j)
    w = wall_pair_geometry(kern, scene.dim, params.h, j, d, n).w * vol  # masked to j < n
    v_j = gather(v[:n], j)
    if order == 0:
        out = jnp.einsum("mk,mkd->md", w, v_j) / jnp.maximum(w.sum(1), 1e-30)[:, None]
    else:
        out = _mls(scene, w, d / params.h, v_j, order)
    return jnp.where(ok, out, jnp.nan)


def _mls(scene, w, d, v, order):
    """Value at the points of the weighted least-squares polynomial fit of degree ``order``
    in ``d`` = (x_j - point) / h ``(M, K, dim)``, weights ``w`` ``(M, K)``, values ``v``
    ``(M, K, dim)``."""
    cols = [jnp.ones(d.shape[:2], d.dtype)] + [d[..., a] for a in range(scene.dim)]
    if order == 2:
        cols += [d[..., a] * d[..., b] for a in range(scene.dim) for b in range(a, scene.dim)]
    basis = jnp.stack(cols, -1)  # (M, K, B)
    # the moment matrix and the right-hand side in one batched product: [basis | v]
    # against w basis (1.6x faster on XLA:CPU than two three-operand einsums)
    nb = basis.shape[-1]
    both = jnp.einsum("mki,mkj->mij", w[..., None] * basis, jnp.concatenate([basis, v], -1))
    return jnp.linalg.solve(both[..., :nb], both[..., nb:])[:, 0, :]


@functools.lru_cache(maxsize=32)
def sampler(scene: Scene, order: int = 0, extended: bool = False, search: str = "grid"):
    """``sample_velocity`` jitted once per (scene, order, extended, search) for
    ``(state, params, points)``."""
    return jax.jit(lambda s, prm, pts: sample_velocity(scene, s, prm, pts, order=order,
                                                       extended=extended, search=search))
