"""Pair interactions and per-particle physics terms on a dense neighbour block.

Layout: ``T`` target particles (rows), each with ``K`` neighbour slots (columns)
from a ``NeighbourList``; empty slots are masked. ``Pairs`` holds the geometry
once per step and every term below consumes it. Neighbour quantities are passed
as arrays gathered to ``(T, K, ...)``.

Sign convention: ``xij = x_i - x_j``, ``grad_w = dW/dr * xij / r`` (gradient of
W_ij with respect to x_i).
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jax import Array

from .kernels import Kernel

__all__ = [
    "Pairs",
    "pair_geometry",
    "density_summation",
    "continuity_density_rate",
    "pressure_acceleration",
    "pressure_acceleration_monaghan",
    "viscous_acceleration_morris",
    "transport_background_acceleration",
    "transport_stress_acceleration",
]


class Pairs(eqx.Module):
    """Geometry of target-neighbour pairs.

    Attributes:
      j: ``(T, K)`` neighbour index (sentinel N where empty).
      mask: ``(T, K)`` True for real pairs.
      xij: ``(T, K, dim)`` x_i - x_j [m] (minimum image on periodic axes).
      r: ``(T, K)`` |xij| [m] (1 in masked slots, never 0: safe to divide).
      w: ``(T, K)`` W(r, h) [1/m^dim], 0 in masked slots.
      dw: ``(T, K)`` dW/dr [1/m^(dim+1)], 0 in masked slots.
      grad_w: ``(T, K, dim)`` nabla_i W_ij.
    """

    j: Array
    mask: Array
    xij: Array
    r: Array
    w: Array
    dw: Array
    grad_w: Array


def pair_geometry(kernel: Kernel, dim: int, h, idx, xij, n: int) -> Pairs:
    """Kernel values for displacements ``xij`` ``(T, K, dim)`` of neighbour block ``idx``.

    NOTE: double-``where`` on r: masked or coincident pairs get r = 1 before the
    square root's derivative is taken, so gradients are finite at r = 0.
    """
    mask = idx < n
    r2 = jnp.sum(xij * xij, axis=-1)
    ok = mask & (r2 > 0)
    r = jnp.sqrt(jnp.where(ok, r2, 1.0))
    w = jnp.where(mask, kernel.w(jnp.where(ok, r, 0.0), h, dim), 0.0)
    dw = jnp.where(ok, kernel.dw_dr(r, h, dim), 0.0)
    grad_w = (dw / r)[..., None] * xij
    return Pairs(j=idx, mask=mask, xij=xij, r=r, w=w, dw=dw, grad_w=grad_w)


def density_summation(pairs: Pairs, m_i, w0):
    """Number-density summation rho_i = m_i (W(0) + sum_j W_ij).

    Adami, Hu & Adams 2013 eq. (7) (Hu & Adams 2006 eq. 5); it equals the classic
    sum_j m_j W_ij (Monaghan 1992 eq. 2.5) for equal masses, and stays correct
    at a free surface-free wall with dummy particles of the fluid's mass.
    Args: m_i ``(T,)`` [kg]; w0 = W(0, h). Returns ``(T,)`` [kg/m^dim].
    """
    return m_i * (w0 + jnp.sum(pairs.w, axis=1))


def continuity_density_rate(pairs: Pairs, v_i, v_j, m_j):
    """drho_i/dt = sum_j m_j (v_i - v_j) . grad_i W_ij (Monaghan 1992 eq. 3.1).

    Args: v_i ``(T, dim)``, v_j ``(T, K, dim)`` [m/s], m_j ``(T, K)`` [kg].
    """
    vij = v_i[:, None, :] - v_j
    return jnp.sum(m_j * jnp.sum(vij * pairs.grad_w, axis=-1), axis=1)


def pressure_acceleration(pairs: Pairs, m_i, rho_i, p_i, m_j, rho_j, p_j):
    """Adami, Hu & Adams 2013 eq. (8), pressure part:

    a_i = -1/m_i sum_j (V_i^2 + V_j^2) p~_ij grad_i W_ij,
    p~_ij = (rho_j p_i + rho_i p_j) / (rho_i + rho_j),  V = m / rho.

    Conserves momentum pairwise; the density-weighted pressure keeps the wall
    term consistent with the extrapolated wall pressure. Returns ``(T, dim)``.
    """
    vi2 = (m_i / rho_i) ** 2
    vj2 = (m_j / rho_j) ** 2
    ri = rho_i[:, None]
    pt = (rho_j * p_i[:, None] + ri * p_j) / (ri + rho_j)
    coef = jnp.where(pairs.mask, (vi2[:, None] + vj2) * pt, 0.0)
    return -jnp.sum(coef[..., None] * pairs.grad_w, axis=1) / m_i[:, None]


def pressure_acceleration_monaghan(pairs: Pairs, rho_i, p_i, m_j, rho_j, p_j):
    """Symmetric form a_i = -sum_j m_j (p_i/rho_i^2 + p_j/rho_j^2) grad_i W_ij.

    Monaghan 1992 ARA&A 30:543 eq. (3.3). Returns ``(T, dim)``.
    """
    coef = m_j * ((p_i / rho_i**2)[:, None] + p_j / rho_j**2)
    coef = jnp.where(pairs.mask, coef, 0.0)
    return -jnp.sum(coef[..., None] * pairs.grad_w, axis=1)


def viscous_acceleration_morris(pairs: Pairs, h, nu, rho_i, v_i, m_j, rho_j, v_j):
    """Laminar viscosity, Morris, Fox & Zhu 1997 JCP 136:214 eq. (8):

    a_i = sum_j m_j (mu_i + mu_j) / (rho_i rho_j) * (x_ij . grad_i W_ij)
          / (r_ij^2 + 0.01 h^2) * (v_i - v_j),  mu = rho nu.

    Walls enter with the mirrored no-slip velocity (Adami 2012 eq. 23) in ``v_j``.
    Returns ``(T, dim)``.
    """
    mu_i = rho_i * nu
    mu_j = rho_j * nu
    xdw = pairs.r * pairs.dw  # x_ij . grad W = r dW/dr
    coef = m_j * (mu_i[:, None] + mu_j) / (rho_i[:, None] * rho_j) * xdw
    coef = coef / (pairs.r**2 + 0.01 * h**2)
    coef = jnp.where(pairs.mask, coef, 0.0)
    vij = v_i[:, None, :] - v_j
    return jnp.sum(coef[..., None] * vij, axis=1)


def transport_background_acceleration(pairs: Pairs, m_i, rho_i, m_j, rho_j, p_background):
    """Background-pressure part of the transport velocity, Adami, Hu & Adams 2013 eq. (13):

    d v~_i / dt - d v_i / dt = -p_b / m_i sum_j (V_i^2 + V_j^2) grad_i W_ij.

    A uniform p_b has no net effect on momentum but pushes particles towards a
    regular distribution. Returns ``(T, dim)``.
    """
    vi2 = (m_i / rho_i) ** 2
    vj2 = (m_j / rho_j) ** 2
    coef = jnp.where(pairs.mask, vi2[:, None] + vj2, 0.0)
    return -p_background * jnp.sum(coef[..., None] * pairs.grad_w, axis=1) / m_i[:, None]


def transport_stress_acceleration(pairs: Pairs, m_i, rho_i, a_i, m_j, rho_j, a_j):
    """Extra stress of the transport-velocity formulation, Adami 2013 eq. (8), A part:

    a_i = 1/m_i sum_j (V_i^2 + V_j^2) 1/2 (A_i + A_j) . grad_i W_ij,
    A = rho v (v~ - v)  (tensor, eq. 4).

    Args: a_i ``(T, dim, dim)``, a_j ``(T, K, dim, dim)`` (zero for walls).
    Returns ``(T, dim)``.
    """
    vi2 = (m_i / rho_i) ** 2
    vj2 = (m_j / rho_j) ** 2
    coef = jnp.where(pairs.mask, vi2[:, None] + vj2, 0.0)
    a_sum = 0.5 * (a_i[:, None] + a_j)
    contrib = jnp.einsum("tkab,tkb->tka", a_sum, pairs.grad_w)
    return jnp.sum(coef[..., None] * contrib, axis=1) / m_i[:, None]
