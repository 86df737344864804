"""Equations of state for weakly-compressible SPH.

Tait (Batchelor 1967; Monaghan 1994 JCP 110:399 eq. 3.3, in the form of
Adami, Hu & Adams 2013 JCP 241:292 eq. 10):

    p = B [ (rho / rho0)^gamma - 1 ] + chi,   B = c0^2 rho0 / gamma.

``gamma = 1`` is the linear form p = c0^2 (rho - rho0) + chi (Morris et al. 1997
use it at low Reynolds number). ``chi`` is ``Params.p_offset``.
"""

from __future__ import annotations

import jax.numpy as jnp

__all__ = ["tait_pressure", "tait_density"]


def tait_pressure(rho, rho0, c0, gamma: float, p_offset=0.0):
    """Pressure from density. ``rho``: any shape [kg/m^3] -> same shape [Pa]."""
    b = c0**2 * rho0 / gamma
    if gamma == 1.0:
        return b * (rho / rho0 - 1.0) + p_offset
    return b * ((rho / rho0) ** gamma - 1.0) + p_offset


def tait_density(p, rho0, c0, gamma: float, p_offset=0.0):
    """Inverse of ``tait_pressure`` (Adami, Hu & Adams 2012 eq. 28)."""
    b = c0**2 * rho0 / gamma
    ratio = (p - p_offset) / b + 1.0
    if gamma == 1.0:
        return rho0 * ratio
    # a wall in strong suction must not produce a NaN density
    return rho0 * jnp.maximum(ratio, 1e-6) ** (1.0 / gamma)
