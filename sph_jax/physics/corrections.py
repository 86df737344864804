"""Corrections and auxiliary terms of the seed thesis's toolbox.

* CSPM kernel normalisation (Chen, Beraun & Carney 1999; thesis 3.68) as a
  Shepard filter of a field, and the gradient correction (thesis 3.70) in its
  matrix form (Bonet & Lok 1999 eq. 45; Randles & Libersky 1996).
* XSPH velocity smoothing (Monaghan 1989, JCP 82:1, eq. 2.4).
* Lennard-Jones-type wall repulsion (Monaghan 1994, JCP 110:399, eq. 4.1, with
  the exponents 12 and 4 and the cut-off of Liu & Liu 2003's code).
* Variable smoothing length (thesis 5.1, 5.2; Liu & Liu 2003 eqs. 4.80-4.81).

Layout as in ``terms``: ``(T, K)`` neighbour blocks of ``terms.Pairs``.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp

from .terms import Pairs, shepard_filter

__all__ = [
    "shepard_filter",
    "gradient_correction_matrix",
    "correct_gradients",
    "xsph_velocity",
    "wall_repulsion_pair",
    "smoothing_length_from_density",
    "smoothing_length_rate",
]


def gradient_correction_matrix(pairs: Pairs, vol_j, *, min_det: float = 0.1):
    """Inverse of M_i = sum_j V_j grad_i W_ij (x) (x_j - x_i), thesis eq. (3.70) in matrix form.

    With grad~_i W_ij = M_i^{-1} grad_i W_ij, sum_j V_j (f_j - f_i) grad~_i W_ij is
    the exact gradient of every linear field f (first-order consistency), near
    walls and in disordered particles too. On a full, regular support M = I.
    Where |det M| < ``min_det`` (too few neighbours to define a gradient) the
    identity is used instead of an ill-conditioned inverse.
    Args: vol_j ``(T, K)``. Returns ``(T, dim, dim)``.
    """
    vol = jnp.where(pairs.mask, vol_j, 0.0)
    # x_j - x_i = -x_ij
    m = -jnp.einsum("tk,tka,tkb->tab", vol, pairs.grad_w, pairs.xij)
    dim = m.shape[-1]
    eye = jnp.broadcast_to(jnp.eye(dim, dtype=m.dtype), m.shape)
    ok = jnp.abs(jnp.linalg.det(m)) > min_det
    safe = jnp.where(ok[:, None, None], m, eye)  # NOTE: double-where, no NaN gradients
    return jnp.where(ok[:, None, None], jnp.linalg.inv(safe), eye)


def correct_gradients(pairs: Pairs, inv_m) -> Pairs:
    """``pairs`` with grad_w replaced by M_i^{-1} grad_w (``inv_m`` ``(T, dim, dim)``)."""
    g = jnp.einsum("tab,tkb->tka", inv_m, pairs.grad_w)
    return eqx.tree_at(lambda p: p.grad_w, pairs, g)


def xsph_velocity(pairs: Pairs, eps, rho_i, v_i, m_j, rho_j, v_j):
    """XSPH correction to the advection velocity, Monaghan 1989 eq. (2.4):

    dx_i/dt = v_i + eps sum_j m_j / rho_ij (v_j - v_i) W_ij,  rho_ij = (rho_i + rho_j) / 2.

    Returns the correction ``(T, dim)`` [m/s]; momentum is still carried by v.
    """
    coef = jnp.where(pairs.mask, m_j / (0.5 * (rho_i[:, None] + rho_j)), 0.0) * pairs.w
    return eps * jnp.sum(coef[..., None] * (v_j - v_i[:, None, :]), axis=1)


def wall_repulsion_pair(pairs: Pairs, is_wall_j, strength, r0):
    """Per-pair repulsion of a fluid particle by wall particles (Monaghan 1994 eq. 4.1):

    a_i = D [(r0 / r)^12 - (r0 / r)^4] x_ij / r^2   for r < r0, else 0,

    the form and exponents of Liu & Liu 2003's code (thesis chapter 5's
    virtual particles), with D = ``strength`` [m^2/s^2] and r0 = ``radius``.
    Args: is_wall_j ``(T, K)`` bool. Returns ``(T, K, dim)``.
    """
    close = pairs.mask & is_wall_j & (pairs.r < r0)
    r = jnp.where(close, pairs.r, r0)  # NOTE: double-where keeps r > 0 in the powers
    q = r0 / r
    f = jnp.where(close, strength * (q**12 - q**4) / r**2, 0.0)
    return f[..., None] * pairs.xij


def smoothing_length_from_density(h0, rho0, rho, dim: int):
    """h = h0 (rho0 / rho)^(1/d), thesis eq. (5.1)."""
    return h0 * (rho0 / rho) ** (1.0 / dim)


def smoothing_length_rate(h, rho, drhodt, dim: int):
    """dh/dt = -(1/d) (h / rho) drho/dt, thesis eq. (5.2)."""
    return -(1.0 / dim) * h / rho * drhodt
