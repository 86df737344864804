"""Pair interactions and per-particle physics terms on a dense neighbour block.

Layout: ``T`` target particles (rows), each with ``K`` neighbour slots (columns)
from a ``NeighbourList``; empty slots are masked. ``Pairs`` holds the geometry
once per step and every term below consumes it. Neighbour quantities are passed
as arrays gathered to ``(T, K, ...)``.

Momentum terms come in two forms: ``*_pair`` returns the per-pair contribution
``(T, K, dim)`` and ``*_acceleration`` its sum over neighbours ``(T, dim)``. The
step adds the pair contributions of all active terms and reduces once.

NOTE (profile, cavity nx = 50, 2 CPU cores): one reduction per term made XLA
recompute the kernel polynomials inside every reduce fusion; summing pair
contributions first and reducing once cut the force evaluation from ~6.7 ms to
the figure in ``examples/speed.py``.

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
    "wall_pair_geometry",
    "density_summation",
    "density_normalised",
    "shepard_filter",
    "continuity_density_rate",
    "pressure_pair",
    "pressure_monaghan_pair",
    "pressure_symmetric_pair",
    "viscous_morris_pair",
    "MORRIS_REGULARISER",
    "transport_background_pair",
    "transport_stress_pair",
    "transport_advection_pair",
    "transport_density_advection",
    "pressure_acceleration",
    "pressure_acceleration_monaghan",
    "pressure_acceleration_symmetric",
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


def wall_pair_geometry(kernel: Kernel, dim: int, h, idx, xij, n: int) -> Pairs:
    """Like ``pair_geometry`` but kernel values only (wall rows need no gradients)."""
    mask = idx < n
    r2 = jnp.sum(xij * xij, axis=-1)
    ok = mask & (r2 > 0)
    r = jnp.sqrt(jnp.where(ok, r2, 1.0))
    w = jnp.where(mask, kernel.w(jnp.where(ok, r, 0.0), h, dim), 0.0)
    zero = jnp.zeros_like(r)
    return Pairs(j=idx, mask=mask, xij=xij, r=r, w=w, dw=zero, grad_w=jnp.zeros_like(xij))


def density_summation(pairs: Pairs, m_i, w0):
    """Number-density summation rho_i = m_i (W(0) + sum_j W_ij).

    Adami, Hu & Adams 2013 eq. (7) (Hu & Adams 2006 eq. 5); it equals the classic
    sum_j m_j W_ij (Monaghan 1992 eq. 2.5) for equal masses, and stays correct
    at a free surface-free wall with dummy particles of the fluid's mass.
    Args: m_i ``(T,)`` [kg]; w0 = W(0, h). Returns ``(T,)`` [kg/m^dim].
    """
    return m_i * (w0 + jnp.sum(pairs.w, axis=1))


def shepard_filter(pairs: Pairs, w0, f_i, vol_i, f_j, vol_j):
    """CSPM kernel-normalised value of a field, thesis eq. (3.68):

    f_i <- (f_i V_i W_ii + sum_j f_j V_j W_ij) / (V_i W_ii + sum_j V_j W_ij).

    Exact for a constant field whatever the particle distribution, and restores
    the C0 consistency a truncated support loses near a boundary.
    Args: w0 = W(0, h); f_i, vol_i ``(T,)``; f_j, vol_j ``(T, K)``. Returns ``(T,)``.
    """
    wv = jnp.where(pairs.mask, vol_j, 0.0) * pairs.w
    num = f_i * vol_i * w0 + jnp.sum(f_j * wv, axis=1)
    return num / (vol_i * w0 + jnp.sum(wv, axis=1))


def density_normalised(pairs: Pairs, m_i, rho_i, m_j, rho_j, w0):
    """Normalised summation density (Randles & Libersky 1996; thesis 4.14):

    rho_i = sum_j m_j W_ij / sum_j (m_j / rho_j) W_ij, self term included,

    with rho_j of the previous step in the denominator. (Thesis 4.14 prints
    m_j / rho_i there, which would make the right side rho_i identically: a
    misprint; Liu & Liu 2003's code uses rho_j.) The Shepard denominator makes
    a truncated support (a free surface, one layer of virtual wall particles)
    recover rho0 instead of a density deficit.
    Args: m_i, rho_i ``(T,)``; m_j, rho_j ``(T, K)``; w0 = W(0, h) (scalar or ``(T,)``).
    """
    rho_j = jnp.where(pairs.mask, rho_j, 1.0)  # padded slots hold 0: never divide by it
    return shepard_filter(pairs, w0, rho_i, m_i / rho_i, rho_j, m_j / rho_j)


def continuity_density_rate(pairs: Pairs, v_i, v_j, m_j):
    """drho_i/dt = sum_j m_j (v_i - v_j) . grad_i W_ij (Monaghan 1992 eq. 3.1).

    Args: v_i ``(T, dim)``, v_j ``(T, K, dim)`` [m/s], m_j ``(T, K)`` [kg].
    """
    vij = v_i[:, None, :] - v_j
    return jnp.sum(m_j * jnp.sum(vij * pairs.grad_w, axis=-1), axis=1)


def pressure_pair(pairs: Pairs, m_i, rho_i, p_i, vol_i, rho_j, p_j, vol_j):
    """Per-pair pressure acceleration, Adami, Hu & Adams 2013 eq. (8):

    a_i = -1/m_i sum_j (V_i^2 + V_j^2) p~_ij grad_i W_ij,
    p~_ij = (rho_j p_i + rho_i p_j) / (rho_i + rho_j),  V = m / rho.

    Conserves momentum pairwise; the density-weighted pressure keeps the wall
    term consistent with the extrapolated wall pressure.
    Args: per-target ``(T,)`` m, rho, p, volume V; per-pair ``(T, K)`` rho_j, p_j, V_j.
    Returns ``(T, K, dim)``.
    """
    ri = rho_i[:, None]
    pt = (rho_j * p_i[:, None] + ri * p_j) / (ri + rho_j)
    coef = jnp.where(pairs.mask, (vol_i[:, None] ** 2 + vol_j**2) * pt, 0.0)
    return -(coef * (1.0 / m_i)[:, None])[..., None] * pairs.grad_w


def pressure_monaghan_pair(pairs: Pairs, rho_i, p_i, m_j, rho_j, p_j):
    """Per-pair symmetric pressure acceleration, Monaghan 1992 ARA&A 30:543 eq. (3.3)
    (thesis 4.20 / 4.22 term I):

    a_i = -sum_j m_j (p_i/rho_i^2 + p_j/rho_j^2) grad_i W_ij.   Returns ``(T, K, dim)``.
    """
    coef = m_j * ((p_i / rho_i**2)[:, None] + p_j / rho_j**2)
    return -jnp.where(pairs.mask, coef, 0.0)[..., None] * pairs.grad_w


def pressure_symmetric_pair(pairs: Pairs, rho_i, p_i, m_j, rho_j, p_j):
    """Per-pair pressure acceleration of thesis eq. (4.17) / (4.21) term I:

    a_i = -sum_j m_j (p_i + p_j) / (rho_i rho_j) grad_i W_ij.   Returns ``(T, K, dim)``.
    """
    coef = m_j * (p_i[:, None] + p_j) / (rho_i[:, None] * rho_j)
    return -jnp.where(pairs.mask, coef, 0.0)[..., None] * pairs.grad_w


MORRIS_REGULARISER = 0.01  # eta^2 / h^2, Morris, Fox & Zhu 1997 eq. (8)


def viscous_morris_pair(pairs: Pairs, h, nu, rho_i, v_i, m_j, rho_j, v_j, *,
                        regulariser=MORRIS_REGULARISER):
    """Per-pair laminar viscosity, Morris, Fox & Zhu 1997 JCP 136:214 eq. (8):

    a_i = sum_j m_j (mu_i + mu_j) / (rho_i rho_j) * (x_ij . grad_i W_ij)
          / (r_ij^2 + eta^2) * (v_i - v_j),  mu = rho nu,  eta^2 = regulariser h^2

    (Morris's eta^2 = 0.01 h^2, ``MORRIS_REGULARISER``; ``Scene.viscous_regulariser``), written as
    nu m_j (1/rho_i + 1/rho_j) (...) for constant nu. Walls enter with the wall velocity
    of ``Scene.wall_velocity`` in ``v_j``. Returns ``(T, K, dim)``.
    """
    xdw = pairs.r * pairs.dw  # x_ij . grad W = r dW/dr
    coef = nu * m_j * ((1.0 / rho_i)[:, None] + 1.0 / rho_j) * xdw
    coef = jnp.where(pairs.mask, coef / (pairs.r**2 + regulariser * h**2), 0.0)
    return coef[..., None] * (v_i[:, None, :] - v_j)


def transport_background_pair(pairs: Pairs, m_i, vol_i, vol_j, p_background):
    """Per-pair background-pressure part of the transport velocity, Adami 2013 eq. (13):

    d v~_i / dt - d v_i / dt = -p_b / m_i sum_j (V_i^2 + V_j^2) grad_i W_ij.

    A uniform p_b has no net effect on momentum but pushes particles towards a
    regular distribution. Returns ``(T, K, dim)``.
    """
    coef = jnp.where(pairs.mask, vol_i[:, None] ** 2 + vol_j**2, 0.0)
    return -(coef * (p_background / m_i)[:, None])[..., None] * pairs.grad_w


def transport_stress_pair(pairs: Pairs, m_i, rho_i, v_i, dv_i, vol_i, rho_j, v_j, dv_j, vol_j):
    """Per-pair extra stress of the transport-velocity formulation, Adami 2013 eq. (8):

    a_i = 1/m_i sum_j (V_i^2 + V_j^2) 1/2 (A_i + A_j) . grad_i W_ij,
    A = rho v (v~ - v)  (a rank-one tensor, eq. 4).

    Evaluated without forming A: (A . g) = rho v ((v~ - v) . g), so only vectors
    are gathered. Args: v_i, dv_i = v~_i - v_i ``(T, dim)``; v_j, dv_j
    ``(T, K, dim)`` (dv_j = 0 for walls). Returns ``(T, K, dim)``.
    """
    coef = jnp.where(pairs.mask, vol_i[:, None] ** 2 + vol_j**2, 0.0) * (0.5 / m_i)[:, None]
    di = jnp.sum(dv_i[:, None, :] * pairs.grad_w, axis=-1)  # (T, K)
    dj = jnp.sum(dv_j * pairs.grad_w, axis=-1)
    return coef[..., None] * ((rho_i[:, None] * di)[..., None] * v_i[:, None, :]
                              + (rho_j * dj)[..., None] * v_j)


def transport_advection_pair(pairs: Pairs, v_i, dv_i, vol_j, v_j):
    """Per-pair ALE convective term of a particle drifting at v~ = v + dv (Sun et al. 2019
    CMAME 348:912 sec. 2; Lind et al. 2012's Taylor correction as a rate):

    a_i = ((v~_i - v_i) . grad) v_i = sum_j V_j (v_j - v_i) ((v~_i - v_i) . grad_i W_ij).

    The difference form is exact for a uniform velocity, walls included. Args: v_i, dv_i
    ``(T, dim)``; vol_j ``(T, K)``; v_j ``(T, K, dim)``. Returns ``(T, K, dim)``.
    """
    di = jnp.where(pairs.mask, vol_j * jnp.sum(dv_i[:, None, :] * pairs.grad_w, axis=-1), 0.0)
    return di[..., None] * (v_j - v_i[:, None, :])


def transport_density_advection(pairs: Pairs, fluid, rho_i, dv_i, vol_j, rho_j):
    """(v~_i - v_i) . grad rho_i = sum_j V_j (rho_j - rho_i) (v~_i - v_i) . grad_i W_ij over
    the ``fluid`` pairs ``(T, K)``: the continuity density's ALE term (Sun et al. 2019 sec. 2).
    Returns ``(T,)``."""
    di = jnp.sum(dv_i[:, None, :] * pairs.grad_w, axis=-1)
    return jnp.sum(jnp.where(fluid, vol_j * (rho_j - rho_i[:, None]) * di, 0.0), axis=1)


def _summed(pair_fn):
    """Per-particle version ``(T, dim)`` of a per-pair term: sum over neighbours."""

    def per_particle(*args, **kwargs):
        return jnp.sum(pair_fn(*args, **kwargs), axis=1)

    per_particle.__name__ = pair_fn.__name__.replace("_pair", "_acceleration")
    per_particle.__doc__ = (f"Sum over neighbours of ``{pair_fn.__name__}``, ``(T, dim)``.\n\n"
                            + (pair_fn.__doc__ or ""))
    return per_particle


pressure_acceleration = _summed(pressure_pair)
pressure_acceleration_monaghan = _summed(pressure_monaghan_pair)
pressure_acceleration_symmetric = _summed(pressure_symmetric_pair)
viscous_acceleration_morris = _summed(viscous_morris_pair)
transport_background_acceleration = _summed(transport_background_pair)
transport_stress_acceleration = _summed(transport_stress_pair)
