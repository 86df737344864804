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

NOTE: every Shepard mean here takes a ``floor`` weight for the wall's own
reference value (p(rho0), the prescribed velocity, zero stress):
(sum_f W f + floor f_ref) / (sum_f W + floor). Without it a wall particle that a
fluid particle's kernel tail just reaches jumps from f_ref to the fluid's value,
which makes the rollout discontinuous in h and in positions (a Taylor test saw
jumps of 1e-3 in the summed density). The step uses floor = 1e-6 W(0, h).
"""

from __future__ import annotations

import jax.numpy as jnp

from .terms import Pairs

__all__ = ["extrapolate_wall_pressure", "extrapolate_wall_velocity", "no_slip_velocity",
           "extrapolate_wall_tensor", "mirror_wall_velocity_pair", "wall_surface",
           "linear_wall_velocity", "quadratic_wall_velocity", "QUADRATIC_SPREAD",
           "QUADRATIC_WEIGHT", "QUADRATIC_SPREAD_FLOOR", "QUADRATIC_REACH_FLOOR",
           "QUADRATIC_SCALE_FLOOR",
           "face_interior"]

# Below this spread of its fluid neighbours' depths, 1 - S3^2 / (S2 S4) (0: all at one
# depth), a wall particle's curvature is undetermined and quadratic_wall_velocity blends to
# the linear profile (fully linear at 0, fully quadratic from QUADRATIC_SPREAD up).
QUADRATIC_SPREAD = 0.1
# The spread from which the blend starts (0 below it, linear up to 1 at QUADRATIC_SPREAD):
# the normal equations' determinant is then at least this fraction of S2 S4, so the fit's
# derivatives (1 / det^2) stay bounded. Without it a rounding-level spread (1e-16) of two
# fluid particles at one depth, far out in the kernel's tail (weights of 1e-70), made the
# determinant 1e-164 and its square 0: a NaN derivative in h (float64, nx = 12, 3 steps).
QUADRATIC_SPREAD_FLOOR = 1e-3
# The weight sum, in units of w_full, below which a wall particle counts as out of the fluid's
# reach (the moments are normalised by the weight sum, whose square must not underflow).
QUADRATIC_REACH_FLOOR = 1e-6
# S2 S4 (weights over their sum, depths in units of d_min) below which the depths count as
# all at the wall surface (fluid within about 1e-2 d_min of it): the spread is then taken as
# 0 (linear profile). Its derivative has (S2 S4)^2 in the denominator, which underflows in
# float32 below ~1e-19: a single fluid neighbour at 1.8e-4 d_min in front of a wall particle
# gave S2 S4 = 4e-23 and a NaN gradient (the default cavity, nx = 30, step 264 of a
# 2000-step reverse-mode gradient).
QUADRATIC_SCALE_FLOOR = 1e-12
# The weight sum sum_f W_wf, in units of W(0, h), from which the quadratic fit counts fully
# (below it in proportion).
QUADRATIC_WEIGHT = 0.2


def _shepard(pairs: Pairs, fluid_mask):
    w = jnp.where(fluid_mask, pairs.w, 0.0)
    total = jnp.sum(w, axis=1)
    return w, total, total > 0


def _mean(num, total, ref, floor):
    """(num + floor ref) / (total + floor), ``ref`` where both vanish."""
    den = total + floor
    ok = den > 0
    ok_b = ok.reshape(ok.shape + (1,) * (num.ndim - ok.ndim))
    safe = jnp.where(ok, den, 1.0).reshape(ok_b.shape)
    return jnp.where(ok_b, (num + floor * ref) / safe, ref)


def extrapolate_wall_pressure(pairs: Pairs, fluid_mask, p_f, rho_f, g_minus_a, *,
                              p_ref=0.0, floor=0.0):
    """Adami 2012 eq. (27).

    Args:
      pairs: wall-row pairs ``(Tw, K)``.
      fluid_mask: ``(Tw, K)`` True where the neighbour is a fluid particle.
      p_f, rho_f: ``(Tw, K)`` neighbour pressure [Pa] and density.
      g_minus_a: ``(dim,)`` body force minus wall acceleration [m/s^2].
      p_ref, floor: reference pressure and its Shepard weight (module note).
    Returns ``(Tw,)`` wall pressure (``p_ref`` for a wall with no fluid neighbour).
    """
    w, total, _ = _shepard(pairs, fluid_mask)
    hydro = jnp.sum((rho_f * w)[..., None] * pairs.xij, axis=1) @ g_minus_a
    num = jnp.sum(p_f * w, axis=1) + hydro
    return _mean(num, total, jnp.broadcast_to(p_ref, num.shape), floor)


def extrapolate_wall_velocity(pairs: Pairs, fluid_mask, v_f, v_wall, *, floor=0.0):
    """Adami 2012 eqs. (22)-(23): mirrored no-slip velocity of the wall particles.

    Args: v_f ``(Tw, K, dim)`` neighbour velocities; v_wall ``(Tw, dim)`` prescribed.
    Returns ``(Tw, dim)``: 2 v_wall - <v_f>, or v_wall where no fluid is near.
    """
    w, total, _ = _shepard(pairs, fluid_mask)
    return no_slip_velocity(total, jnp.sum(w[..., None] * v_f, axis=1), v_wall, floor=floor)


def no_slip_velocity(w_sum, wv_sum, v_wall, *, floor=0.0):
    """2 v_wall - sum_f W v_f / sum_f W (Adami 2012 eq. 23), v_wall where sum_f W = 0.

    Args: w_sum ``(Tw,)`` kernel sums over fluid neighbours; wv_sum ``(Tw, dim)``
    the kernel-weighted fluid velocity sums; v_wall ``(Tw, dim)`` prescribed;
    floor: Shepard weight of v_wall itself (module note).
    """
    return 2.0 * v_wall - _mean(wv_sum, w_sum, v_wall, floor)


def extrapolate_wall_tensor(pairs: Pairs, fluid_mask, t_f, grad_t_f, *, floor=0.0):
    """First-order extrapolation of a fluid tensor field to wall particles:

    t_w = sum_f W_wf [t_f + grad t_f . (x_w - x_f)] / sum_f W_wf,

    used for the strain rate of dummy walls under the strain-rate viscosity. (The
    mirrored no-slip velocity of eq. 23 is odd across the wall, so the strain rate
    computed from it is even: the stress would have zero slope at the wall and the
    wall shear would be lost; a Shepard mean has the same defect.)
    Args: t_f ``(Tw, K, d, d)`` neighbour tensors; grad_t_f ``(Tw, K, d, d, d)``
    (last axis the derivative). Returns ``(Tw, d, d)``, zero where no fluid is near.
    """
    w, total, _ = _shepard(pairs, fluid_mask)
    taylor = t_f + jnp.einsum("tkabc,tkc->tkab", grad_t_f, pairs.xij)
    num = jnp.sum(w[..., None, None] * taylor, axis=1)
    return _mean(num, total, jnp.zeros_like(num), floor)


def mirror_wall_velocity_pair(xij, x_j, v_i, v_wall_j, lo, hi, walled, *, d_min):
    """Per-pair mirrored wall velocity, Morris, Fox & Zhu 1997 JCP 136:214 sec. 3.3::

        v_j = v_wall + (v_wall - v_i) d_j / d_i,

    d_j the wall particle's distance behind the wall surface, d_i the fluid
    particle's distance in front of the same surface, so that v_i - v_j =
    (1 + d_j / d_i)(v_i - v_wall): a linear profile through v_wall at the surface,
    sampled at both particles. Adami's one velocity per wall particle (eq. 23) is
    the same only for the wall particle whose distance matches its fluid
    neighbours' kernel-weighted mean distance.

    The surface is the nearest point q_j of the box [lo, hi] (walled axes) to the
    wall particle; its normal (q_j - x_j) / d_j (diagonal behind a corner).

    Args:
      xij: ``(T, K, dim)``, x_i - x_j.
      x_j: ``(T, K, dim)``.
      v_i: ``(T, dim)``.
      v_wall_j: ``(T, K, dim)``, the prescribed wall velocities.
      lo, hi: ``(dim,)``.
      walled: per-axis bools (periodic axes have no wall).
      d_min: floor of d_i (a fluid particle grazing the surface would make the ratio
        unbounded).

    Returns:
      ``(T, K, dim)``.
    """
    normal, d_j = wall_surface(x_j, lo, hi, walled)
    d_i = jnp.sum(xij * normal, axis=-1) - d_j  # (x_i - q_j) . n_j
    ratio = jnp.where(d_j > 0, d_j / jnp.maximum(d_i, d_min), 0.0)
    return v_wall_j + ratio[..., None] * (v_wall_j - v_i[:, None, :])


def wall_surface(x_w, lo, hi, walled):
    """Inward unit normal ``(..., dim)`` and depth ``(...,)`` of wall particles behind the
    faces of the box [lo, hi] on ``walled`` axes: the nearest box point q_w,
    n_w = (q_w - x_w) / |q_w - x_w| (diagonal behind a corner), d_w = |q_w - x_w|."""
    q = jnp.where(jnp.asarray(walled), jnp.clip(x_w, lo, hi), x_w)
    delta = q - x_w
    d2 = jnp.sum(delta * delta, axis=-1)
    # on or inside the box (a fluid neighbour, a padded slot, a particle on the surface)
    # the depth is 0: sqrt's derivative there is infinite, so take it of 1 instead, else
    # its zero cotangent times infinity makes every gradient NaN
    inside = d2 == 0
    safe = jnp.sqrt(jnp.where(inside, 1.0, d2))
    return delta / safe[..., None], jnp.where(inside, 0.0, safe)


def linear_wall_velocity(w_sum, wv_sum, wd_sum, d_w, v_wall, *, d_min, floor=0.0):
    """No-slip velocity of wall particles from a linear profile through the wall:

        v_w = v_wall + (v_wall - <v_f>) d_w / <d_f>,

    <.> Shepard means over the fluid neighbours (weights W_wf), d_f their distance in front
    of the wall surface, d_w the wall particle's behind it. For v = v_wall + G d it gives
    v_wall - G d_w exactly, the mirror image at the wall particle's own depth; Adami 2012's
    2 v_wall - <v_f> (eq. 23) takes the mirror at <d_f> instead, whatever the wall
    particle's depth (too little shear from the deeper layers, too much from the first).
    Args: w_sum ``(Tw,)``, wv_sum ``(Tw, dim)``, wd_sum ``(Tw,)`` sums of W, W v_f, W d_f;
    d_w ``(Tw,)``; v_wall ``(Tw, dim)``; d_min: floor of <d_f>; floor: module note.
    """
    v_mean = _mean(wv_sum, w_sum, v_wall, floor)
    d_mean = _mean(wd_sum, w_sum, d_w, floor)
    return v_wall + (d_w / jnp.maximum(d_mean, d_min))[:, None] * (v_wall - v_mean)


def face_interior(x_w, lo, hi, walled, radius):
    """``(Tw,)`` in [0, 1]: how far wall particles are from the edges of their wall face, in
    units of ``radius`` (0 behind a corner or on a face's edge, 1 from ``radius`` inwards).

    A wall particle's face is the one it lies behind (the axis on which it is outside the box
    [lo, hi] furthest); its distance to the face's edges is the smallest distance, along the
    face's other walled axes, to the box's bounds (negative outside them: behind a corner).
    """
    walled = jnp.asarray(walled)
    out = jnp.where(walled, jnp.maximum(lo - x_w, x_w - hi), -jnp.inf)  # > 0 outside
    face = jnp.argmax(out, axis=-1)
    inside = jnp.where(walled, jnp.minimum(x_w - lo, hi - x_w), jnp.inf)  # < 0 outside
    inside = jnp.where(jnp.arange(x_w.shape[-1]) == face[..., None], jnp.inf, inside)
    return jnp.clip(jnp.min(inside, axis=-1) / radius, 0.0, 1.0)


def quadratic_wall_velocity(w, d_f, v_f, d_w, v_wall, *, d_min, w_full, floor=0.0,
                            interior=1.0):
    """No-slip velocity of wall particles from a quadratic profile through the wall velocity.

    The fluid neighbours' velocities are fitted, weighted by W_wf, by
    v = v_wall + G d + C d^2 (least squares through v_wall at the wall surface, d the depth in
    front of it), and the profile is continued to the wall particle's depth behind it:

        v_w = v_wall - G d_w + C d_w^2,

    exact for any quadratic profile (``linear_wall_velocity`` is exact for a linear one: on a
    curved boundary layer, e.g. under a lid, its error grows with d_w times the support, so
    it under-drives the flow more the wider the kernel). Where the depths are too alike to
    fix C (spread below ``QUADRATIC_SPREAD``: deep layers that reach one fluid row, a wall
    out of reach) it blends to the linear profile, and with no fluid neighbour to v_wall;
    the fit is trusted in proportion to sum_f W / ``w_full`` up to 1 (deep layers that only
    the kernel tails of a few fluid particles reach keep the linear profile); ``interior``
    (``face_interior``, 0 to 1) blends it to the linear profile near a face's
    edges: there the flow also varies along the wall (at the lid's corners it is singular),
    and a fit in the depth alone takes that variation for curvature (at Re = 100, nx = 50
    the side walls' deeper layers under the lid got ghost velocities of 30-70 U, and fluid
    left the box at t = 0.4 L/U).
    Moments ``S_k = sum_f W d^k``, normal equations [S2 S3; S3 S4] [G; C] = [R1; R2],
    ``R_k = sum_f W d^k (v_f - v_wall)`` (e.g. Lancaster & Salkauskas 1981, MLS), solved with
    the weights over their sum and the depths in units of ``d_min`` (the same G d and C d^2;
    the moments of order 1, so their derivatives do not underflow in float32).

    Args: w ``(Tw, K)`` weights (0 for non-fluid slots); d_f ``(Tw, K)`` fluid depths;
    v_f ``(Tw, K, dim)``; d_w ``(Tw,)``; v_wall ``(Tw, dim)``; d_min: floor of the mean
    depth, scalar or ``(Tw,)``; w_full: the weight sum from which the fit counts fully;
    floor: the module note's Shepard floor; interior: scalar or ``(Tw,)``.
    Returns ``(Tw, dim)``.
    """
    w_sum = jnp.sum(w, axis=1)
    reached = w_sum > QUADRATIC_REACH_FLOOR * w_full
    wn = jnp.where(reached[:, None], w / jnp.where(reached, w_sum, 1.0)[:, None], 0.0)
    unit = jnp.broadcast_to(jnp.asarray(d_min, d_f.dtype), d_w.shape)
    dn, dwn = d_f / unit[:, None], d_w / unit
    dv = v_f - v_wall[:, None, :]
    s2, s3, s4 = (jnp.sum(wn * dn**k, axis=1) for k in (2, 3, 4))
    r1 = jnp.einsum("tk,tkd->td", wn * dn, dv)
    r2 = jnp.einsum("tk,tkd->td", wn * dn**2, dv)
    det = s2 * s4 - s3**2
    scale = s2 * s4
    fits = scale > QUADRATIC_SCALE_FLOOR  # depths not all at the surface
    spread = jnp.where(fits, det / jnp.where(fits, scale, 1.0), 0.0)
    ramp = (spread - QUADRATIC_SPREAD_FLOOR) / (QUADRATIC_SPREAD - QUADRATIC_SPREAD_FLOOR)
    blend = jnp.where(reached, jnp.clip(ramp, 0.0, 1.0) * interior
                      * jnp.clip(w_sum / w_full, 0.0, 1.0), 0.0)
    safe = jnp.where(blend > 0, det, 1.0)[:, None]
    g_q = (s4[:, None] * r1 - s3[:, None] * r2) / safe
    c_q = (s2[:, None] * r2 - s3[:, None] * r1) / safe
    quad = v_wall - g_q * dwn[:, None] + c_q * (dwn**2)[:, None]
    s1 = jnp.sum(w * d_f, axis=1)
    lin = linear_wall_velocity(w_sum, jnp.einsum("tk,tkd->td", w, v_f), s1, d_w,
                               v_wall, d_min=d_min, floor=floor)
    b = blend[:, None]
    return jnp.where(b > 0, b * quad + (1.0 - b) * lin, lin)
