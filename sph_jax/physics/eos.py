"""Equations of state for weakly-compressible SPH.

Tait (Batchelor 1967; Monaghan 1994 JCP 110:399 eq. 3.3, in the form of
Adami, Hu & Adams 2013 JCP 241:292 eq. 10):

    p = B [ (rho / rho0)^gamma - 1 ] + chi,   B = c0^2 rho0 / gamma.

``gamma = 1`` is the linear form p = c0^2 (rho - rho0) + chi (Morris et al. 1997
use it at low Reynolds number). ``chi`` is ``Params.p_offset``.

Artificial equation of state (Morris, Fox & Zhu 1997 eq. 9 without the
reference density; Liu & Liu 2003 "form 2", used by the seed thesis's code):

    p = c0^2 rho + chi.

It carries a background pressure c0^2 rho0, which the symmetric momentum forms
turn into a weak regularising force.
"""

from __future__ import annotations

import jax.numpy as jnp

__all__ = ["tait_pressure", "tait_density", "artificial_pressure", "artificial_density",
           "pressure", "density_from_pressure", "sound_speed"]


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


def artificial_pressure(rho, c0, p_offset=0.0):
    """p = c0^2 rho + chi [Pa] (Morris et al. 1997; Liu & Liu 2003)."""
    return c0**2 * rho + p_offset


def artificial_density(p, c0, p_offset=0.0):
    """Inverse of ``artificial_pressure``; a wall in suction keeps a positive density."""
    return jnp.maximum((p - p_offset) / c0**2, 0.0)


def pressure(scene, rho, params):
    """The scene's equation of state (``Scene.eos``) applied to ``rho``."""
    if scene.eos == "artificial":
        return artificial_pressure(rho, params.c0, params.p_offset)
    return tait_pressure(rho, params.rho0, params.c0, scene.gamma, params.p_offset)


def density_from_pressure(scene, p, params):
    """Inverse of ``pressure`` (wall densities of the generalized wall BC)."""
    if scene.eos == "artificial":
        return artificial_density(p, params.c0, params.p_offset)
    return tait_density(p, params.rho0, params.c0, scene.gamma, params.p_offset)


def sound_speed(scene, rho, params):
    """c = sqrt(dp/drho): c0 (rho / rho0)^((gamma - 1) / 2) for Tait, c0 otherwise."""
    if scene.eos == "tait" and scene.gamma != 1.0:
        return params.c0 * (rho / params.rho0) ** (0.5 * (scene.gamma - 1.0))
    return jnp.broadcast_to(params.c0, jnp.shape(rho))
