"""Generalized wall boundary condition (Adami, Hu & Adams 2012, JCP 231:7057).

Walls are several layers of dummy particles covering the kernel support. Each
wall particle ``w`` gets, from its fluid neighbours ``f`` only:

* a pressure extrapolated from the fluid (eq. 27)
      p_w = [sum_f p_f W_wf + (g - a_w) . sum_f rho_f x_wf W_wf] / sum_f W_wf,
* a density from the inverse equation of state (eq. 28),
* for the viscous term, a mirrored velocity that enforces no-slip at the wall
  surface (eqs. 22-23):  v_w = 2 v_prescribed - sum_f v_f W_wf / sum_f W_wf.

A moving lid is a wall whose prescribed velocity is ``Params.lid_velocity`` along
``Scene.lid_direction``; the lid's acceleration a_w is zero (steady belt).
"""

from __future__ import annotations

import jax.numpy as jnp

from .terms import Pairs

__all__ = ["extrapolate_wall_pressure", "extrapolate_wall_velocity", "no_slip_velocity",
           "extrapolate_wall_tensor"]


def _shepard(pairs: Pairs, fluid_mask):
    w = jnp.where(fluid_mask, pairs.w, 0.0)
    total = jnp.sum(w, axis=1)
    has = total > 0
    return w, total, has


def extrapolate_wall_pressure(pairs: Pairs, fluid_mask, p_f, rho_f, g_minus_a):
    """Adami 2012 eq. (27).

    Args:
      pairs: wall-row pairs ``(Tw, K)``.
      fluid_mask: ``(Tw, K)`` True where the neighbour is a fluid particle.
      p_f, rho_f: ``(Tw, K)`` neighbour pressure [Pa] and density.
      g_minus_a: ``(dim,)`` body force minus wall acceleration [m/s^2].
    Returns ``(Tw,)`` wall pressure (0 for a wall with no fluid neighbour).
    """
    w, total, has = _shepard(pairs, fluid_mask)
    hydro = jnp.sum((rho_f * w)[..., None] * pairs.xij, axis=1) @ g_minus_a
    num = jnp.sum(p_f * w, axis=1) + hydro
    return jnp.where(has, num / jnp.where(has, total, 1.0), 0.0)


def extrapolate_wall_velocity(pairs: Pairs, fluid_mask, v_f, v_wall):
    """Adami 2012 eqs. (22)-(23): mirrored no-slip velocity of the wall particles.

    Args: v_f ``(Tw, K, dim)`` neighbour velocities; v_wall ``(Tw, dim)`` prescribed.
    Returns ``(Tw, dim)``: 2 v_wall - <v_f>, or v_wall where no fluid is near.
    """
    w, total, _ = _shepard(pairs, fluid_mask)
    return no_slip_velocity(total, jnp.sum(w[..., None] * v_f, axis=1), v_wall)


def no_slip_velocity(w_sum, wv_sum, v_wall):
    """2 v_wall - sum_f W v_f / sum_f W (Adami 2012 eq. 23), v_wall where sum_f W = 0.

    Args: w_sum ``(Tw,)`` kernel sums over fluid neighbours; wv_sum ``(Tw, dim)``
    the kernel-weighted fluid velocity sums; v_wall ``(Tw, dim)`` prescribed.
    """
    has = w_sum > 0
    mean = wv_sum / jnp.where(has, w_sum, 1.0)[:, None]
    return jnp.where(has[:, None], 2.0 * v_wall - mean, v_wall)


def extrapolate_wall_tensor(pairs: Pairs, fluid_mask, t_f, grad_t_f):
    """First-order extrapolation of a fluid tensor field to wall particles:

    t_w = sum_f W_wf [t_f + grad t_f . (x_w - x_f)] / sum_f W_wf,

    used for the strain rate of dummy walls under the strain-rate viscosity. (The
    mirrored no-slip velocity of eq. 23 is odd across the wall, so the strain rate
    computed from it is even: the stress would have zero slope at the wall and the
    wall shear would be lost; a Shepard mean has the same defect.)
    Args: t_f ``(Tw, K, d, d)`` neighbour tensors; grad_t_f ``(Tw, K, d, d, d)``
    (last axis the derivative). Returns ``(Tw, d, d)``, zero where no fluid is near.
    """
    w, total, has = _shepard(pairs, fluid_mask)
    taylor = t_f + jnp.einsum("tkabc,tkc->tkab", grad_t_f, pairs.xij)
    num = jnp.sum(w[..., None, None] * taylor, axis=1)
    return jnp.where(has[:, None, None], num / jnp.where(has, total, 1.0)[:, None, None], 0.0)
