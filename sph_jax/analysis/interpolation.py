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
jnp function of the state and ``params.h``: differentiable. The sums run over all
particles (no neighbour list): meant for the few hundred points of a profile.
"""

from __future__ import annotations

import functools

import equinox as eqx
import jax
import jax.numpy as jnp

from ..engine.core import Params, Scene, State
from ..engine.neighbours import displacement
from ..engine.rates import SHEPARD_FLOOR, wall_box, wall_velocity
from ..engine.validation import check_params, check_shapes
from ..physics.boundary import linear_wall_velocity, no_slip_velocity, wall_surface
from ..physics.kernels import get_kernel

__all__ = ["sample_velocity", "mirrored_wall_velocity", "extend_walls", "sampler",
           "SAMPLING_ORDERS"]

SAMPLING_ORDERS = (0, 1, 2)


def mirrored_wall_velocity(scene: Scene, state: State, params: Params, *, form="linear"):
    """``(N, dim)`` velocities: fluid as is, dummy walls the fluid's field continued through
    the wall: ``form="linear"`` (default, whatever the solver uses: the linear profile
    through the wall velocity, ``boundary.linear_wall_velocity``, on which the quadratic
    fit's error at the walls depends: 0.0004 U against 0.004 with ``"adami"`` for a
    converged field at nx = 30) or ``"adami"`` (2 v_prescribed - Shepard mean of fluid).

    Virtual walls (``wall_model="virtual"``) sit on the wall line and carry
    their prescribed velocity as they are.
    """
    if form not in ("linear", "adami"):
        raise ValueError(f"form must be 'linear' or 'adami', got form={form!r}")
    kern = get_kernel(scene.kernel)
    nf = scene.n_fluid
    if scene.n == nf:
        return state.v
    if scene.wall_model == "virtual":
        return jnp.concatenate([state.v[:nf], wall_velocity(scene, state.kind[nf:], params)])
    xw, xf = state.x[nf:], state.x[:nf]
    w = kern.w(_dist(scene, xw[:, None], xf[None]), params.h, scene.dim)  # all pairs
    vw = wall_velocity(scene, state.kind[nf:], params)
    floor = SHEPARD_FLOOR * kern.w(jnp.zeros((), state.x.dtype), params.h, scene.dim)
    if form == "linear":
        normal, d_w = wall_surface(xw, *wall_box(scene, xw.dtype))
        d_f = jnp.einsum("wfd,wd->wf", xf[None] - xw[:, None], normal) - d_w[:, None]
        d_min = 0.25 * (state.m[nf:] / params.rho0) ** (1 / scene.dim)
        v_w = linear_wall_velocity(w.sum(1), w @ state.v[:nf], jnp.sum(w * d_f, axis=1), d_w,
                                   vw, d_min=d_min, floor=floor)
    else:
        v_w = no_slip_velocity(w.sum(1), w @ state.v[:nf], vw, floor=floor)
    return jnp.concatenate([state.v[:nf], v_w])


def _dist(scene, a, b):
    d = displacement(scene, a, b)
    r2 = jnp.sum(d * d, -1)
    ok = r2 > 0
    return jnp.where(ok, jnp.sqrt(jnp.where(ok, r2, 1.0)), 0.0)


def extend_walls(scene: Scene, state: State, params: Params) -> State:
    """``state`` with its wall particles' velocity replaced by ``mirrored_wall_velocity``'s,
    for ``sample_velocity(..., extended=True)``: many samples of one frame then pay for
    the wall extension (all wall-fluid pairs) once."""
    return eqx.tree_at(lambda s: s.v, state, mirrored_wall_velocity(scene, state, params))


def sample_velocity(scene: Scene, state: State, params: Params, points, *, walls: bool = True,
                    order: int = 0, extended: bool = False):
    """Velocity at ``points`` ``(M, dim)`` -> ``(M, dim)``: Shepard-interpolated
    (``order=0``) or a moving-least-squares fit of degree ``order`` (module docstring).
    ``extended``: ``state`` comes from ``extend_walls`` (its wall velocities are used as
    they are).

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
    v = mirrored_wall_velocity(scene, state, params) if walls and not extended else state.v
    n = scene.n if walls else scene.n_fluid
    vol = state.m[:n] / state.rho[:n]
    w = kern.w(_dist(scene, points[:, None], state.x[None, :n]), params.h, scene.dim) * vol
    if order == 0:
        return (w @ v[:n]) / jnp.maximum(w.sum(1), 1e-30)[:, None]
    return _mls(scene, w, points, state.x[:n], v[:n], params.h, order)


def _mls(scene, w, points, x, v, h, order):
    """Value at ``points`` of the weighted least-squares polynomial fit of degree ``order``
    in (x_j - point) / h, weights ``w`` ``(M, N)``."""
    d = displacement(scene, x[None], points[:, None]) / h  # (M, N, dim)
    cols = [jnp.ones(d.shape[:2], d.dtype)] + [d[..., a] for a in range(scene.dim)]
    if order == 2:
        cols += [d[..., a] * d[..., b] for a in range(scene.dim) for b in range(a, scene.dim)]
    basis = jnp.stack(cols, -1)  # (M, N, B)
    moments = jnp.einsum("mn,mni,mnj->mij", w, basis, basis)
    rhs = jnp.einsum("mn,mni,nd->mid", w, basis, v)
    return jnp.linalg.solve(moments, rhs)[:, 0, :]


@functools.lru_cache(maxsize=32)
def sampler(scene: Scene, order: int = 0, extended: bool = False):
    """``sample_velocity`` jitted once per (scene, order, extended) for
    ``(state, params, points)``."""
    return jax.jit(lambda s, prm, pts: sample_velocity(scene, s, prm, pts, order=order,
                                                       extended=extended))
