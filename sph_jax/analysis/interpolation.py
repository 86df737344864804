"""SPH interpolation of the velocity field at arbitrary points.

Field values at arbitrary points come from Shepard-normalised SPH interpolation
(Shepard 1968; Randles & Libersky 1996 eq. 2.3):

    f(x) = sum_j V_j f_j W(x - x_j, h) / sum_j V_j W(x - x_j, h),   V_j = m_j / rho_j.

Wall particles take part with their mirrored no-slip velocity 2 v_w - <v_f>
(Adami et al. 2012 eq. 23), the same extension of the velocity field the
viscous term sees, so profiles stay right up to the walls. Everything here is a
jnp function of the state and ``params.h``: differentiable. The sums run over all
particles (no neighbour list): meant for the few hundred points of a profile.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

from ..engine.core import Params, Scene, State
from ..engine.neighbours import displacement
from ..engine.rates import SHEPARD_FLOOR, wall_velocity
from ..engine.validation import check_params, check_shapes
from ..physics.boundary import no_slip_velocity
from ..physics.kernels import get_kernel

__all__ = ["sample_velocity", "mirrored_wall_velocity", "sampler"]


def mirrored_wall_velocity(scene: Scene, state: State, params: Params):
    """``(N, dim)`` velocities: fluid as is, walls 2 v_prescribed - Shepard mean of fluid.

    Virtual walls (``wall_model="virtual"``) sit on the wall line and carry
    their prescribed velocity as they are.
    """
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
    return jnp.concatenate([state.v[:nf], no_slip_velocity(w.sum(1), w @ state.v[:nf], vw,
                                                           floor=floor)])


def _dist(scene, a, b):
    d = displacement(scene, a, b)
    r2 = jnp.sum(d * d, -1)
    ok = r2 > 0
    return jnp.where(ok, jnp.sqrt(jnp.where(ok, r2, 1.0)), 0.0)


def sample_velocity(scene: Scene, state: State, params: Params, points, *, walls: bool = True):
    """Shepard-interpolated velocity at ``points`` ``(M, dim)`` -> ``(M, dim)``.

    Concrete parameters and the state's shapes are checked (``ValueError``), so that an
    observable of a bad input says so instead of returning a number.
    """
    check_shapes(scene, state)
    check_params(params)
    points = jnp.asarray(points)
    if points.ndim != 2 or points.shape[1] != scene.dim:
        raise ValueError(f"points must have shape (M, {scene.dim}), got shape {points.shape}")
    kern = get_kernel(scene.kernel)
    points = jnp.asarray(points, state.x.dtype)
    v = mirrored_wall_velocity(scene, state, params) if walls else state.v
    n = scene.n if walls else scene.n_fluid
    vol = state.m[:n] / state.rho[:n]
    w = kern.w(_dist(scene, points[:, None], state.x[None, :n]), params.h, scene.dim) * vol
    return (w @ v[:n]) / jnp.maximum(w.sum(1), 1e-30)[:, None]


@functools.lru_cache(maxsize=32)
def sampler(scene: Scene):
    """``sample_velocity`` jitted once per scene (static) for ``(state, params, points)``."""
    return jax.jit(lambda s, prm, pts: sample_velocity(scene, s, prm, pts))
