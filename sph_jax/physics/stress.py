"""Viscous stress from the strain-rate tensor, Monaghan artificial viscosity, energy.

The Liu & Liu (2003) method of the seed thesis (chapter 4): the strain-rate
tensor is estimated per particle (thesis 4.27), the viscous stress
tau = mu eps enters the symmetric momentum forms (4.21 / 4.22 term II), and
the internal energy follows 4.7 / 5.12. All functions work on the dense
``(T, K)`` neighbour block of ``terms.Pairs``; per-pair functions return
``(T, K, dim)`` contributions to dv_i/dt, as in ``terms``.

Thesis misprint noted: 5.12 writes -sum m_j (sigma_i/rho_i^2 + sigma_j/rho_j^2
+ Pi_ij) grad W; with sigma = -p I + tau (4.4) the stress term has a plus sign
(as in 4.20-4.22) and only the pressure and Pi_ij carry the minus.
"""

from __future__ import annotations

import jax.numpy as jnp

from .terms import Pairs

__all__ = [
    "strain_rate",
    "tensor_gradient",
    "viscous_strain_rate_pair",
    "artificial_viscosity_monaghan_pair",
    "energy_rate",
    "viscous_heating",
]


def strain_rate(pairs: Pairs, vol_j, v_i, v_j):
    """SPH strain-rate tensor, thesis eq. (4.27) (Liu & Liu 2003 eq. 4.50):

    eps_i^{ab} = sum_j V_j v_ji^b dW_ij/dx_i^a + sum_j V_j v_ji^a dW_ij/dx_i^b
                 - 2/3 (sum_j V_j v_ji . grad_i W_ij) delta^{ab},

    v_ji = v_j - v_i, V_j = m_j / rho_j. Relative velocities make it exact
    for a uniform velocity. The 2/3 is the thesis's (3-D Stokes hypothesis),
    kept in 2-D as Liu & Liu do.
    Args: vol_j ``(T, K)`` [m^dim]; v_i ``(T, dim)``; v_j ``(T, K, dim)`` [m/s].
    Returns ``(T, dim, dim)`` [1/s], symmetric.
    """
    vji = jnp.where(pairs.mask[..., None], v_j - v_i[:, None, :], 0.0)
    # grad[t, b, a] = sum_j V_j v_ji^b dW/dx^a  ~  d v^b / d x^a
    grad = jnp.einsum("tk,tkb,tka->tba", vol_j, vji, pairs.grad_w)
    div = jnp.trace(grad, axis1=1, axis2=2)
    eye = jnp.eye(v_i.shape[-1], dtype=grad.dtype)
    return grad + jnp.swapaxes(grad, 1, 2) - (2.0 / 3.0) * div[:, None, None] * eye


def tensor_gradient(pairs: Pairs, vol_j, t_i, t_j):
    """sum_j V_j (t_j - t_i) (x) grad_i W_ij: the gradient of a tensor field (thesis 3.70's
    numerator; pass pairs with corrected gradients for first-order consistency).
    Args: t_i ``(T, d, d)``, t_j ``(T, K, d, d)``. Returns ``(T, d, d, d)``, last axis d/dx."""
    dt = jnp.where(pairs.mask[..., None, None], t_j - t_i[:, None], 0.0)
    return jnp.einsum("tk,tkab,tkc->tabc", vol_j, dt, pairs.grad_w)


def viscous_strain_rate_pair(pairs: Pairs, nu, m_j, rho_i, rho_j, eps_i, eps_j, *,
                             form: str = "monaghan"):
    """Per-pair viscous acceleration from the stress tau = mu eps, mu = rho nu.

    form "monaghan" (thesis 4.22 term II):
        a_i = sum_j m_j (tau_i / rho_i^2 + tau_j / rho_j^2) . grad_i W_ij
            = nu sum_j m_j (eps_i / rho_i + eps_j / rho_j) . grad_i W_ij;
    form "symmetric" (thesis 4.21 term II):
        a_i = sum_j m_j (tau_i + tau_j) / (rho_i rho_j) . grad_i W_ij
            = nu sum_j m_j (eps_i / rho_j + eps_j / rho_i) . grad_i W_ij.

    Args: eps_i ``(T, dim, dim)``; eps_j ``(T, K, dim, dim)``; rho_i ``(T,)``;
    m_j, rho_j ``(T, K)``. Returns ``(T, K, dim)``.
    """
    ri = rho_i[:, None, None, None]
    rj = rho_j[..., None, None]
    ei = eps_i[:, None]
    if form == "symmetric":
        s = ei / rj + eps_j / ri
    else:
        s = ei / ri + eps_j / rj
    s = jnp.where(pairs.mask[..., None, None], (nu * m_j)[..., None, None] * s, 0.0)
    return jnp.einsum("tkab,tkb->tka", s, pairs.grad_w)


def artificial_viscosity_monaghan_pair(pairs: Pairs, h, alpha, beta, c_i, c_j, rho_i, rho_j,
                                       v_i, v_j, m_j):
    """Per-pair Monaghan artificial viscosity, Monaghan 1992 ARA&A 30:543 eqs. (4.1)-(4.2)
    (thesis 5.12, Pi_ij):

    a_i = -sum_j m_j Pi_ij grad_i W_ij,
    Pi_ij = (-alpha c_ij mu_ij + beta mu_ij^2) / rho_ij  if v_ij . x_ij < 0, else 0,
    mu_ij = h v_ij . x_ij / (r_ij^2 + 0.01 h^2),

    c_ij and rho_ij the pair means. ``alpha`` and ``beta`` are traced; 0 is a
    valid value (the term then vanishes without a Python branch).
    Args: h scalar or ``(T, K)``; c_i, rho_i ``(T,)``; c_j, rho_j, m_j ``(T, K)``;
    v_i ``(T, dim)``; v_j ``(T, K, dim)``. Returns ``(T, K, dim)``.
    """
    vx = jnp.sum((v_i[:, None, :] - v_j) * pairs.xij, axis=-1)
    approaching = pairs.mask & (vx < 0.0)
    mu = h * vx / (pairs.r**2 + 0.01 * h**2)
    c_ij = 0.5 * (c_i[:, None] + c_j)
    rho_ij = 0.5 * (rho_i[:, None] + rho_j)
    pi = jnp.where(approaching, (-alpha * c_ij * mu + beta * mu**2) / rho_ij, 0.0)
    return -(m_j * pi)[..., None] * pairs.grad_w


def energy_rate(v_i, v_j, acc_pairs):
    """de_i/dt = -1/2 sum_j v_ij . a_ij for pairwise momentum-exchanging terms.

    For the pressure and artificial-viscosity terms of the p/rho^2 form this is
    exactly thesis 5.12's 1/2 sum_j m_j (p_i/rho_i^2 + p_j/rho_j^2 + Pi_ij)
    v_ij . grad_i W_ij (Monaghan 1992 eq. 2.23 with 4.1); for the other
    pressure forms it is their pairwise-conservative counterpart (the work
    of each pair force is shared equally).
    Args: v_i ``(T, dim)``, v_j ``(T, K, dim)``, acc_pairs ``(T, K, dim)``. Returns ``(T,)``.
    """
    return -0.5 * jnp.sum((v_i[:, None, :] - v_j) * acc_pairs, axis=(1, 2))


def viscous_heating(nu, eps_i):
    """mu_i / (2 rho_i) eps_i : eps_i = nu / 2 eps_i : eps_i (thesis 4.7, 5.12). ``(T,)``."""
    return 0.5 * nu * jnp.sum(eps_i * eps_i, axis=(1, 2))
