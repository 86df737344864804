"""The force evaluation: densities, pressures and rates at given positions.

``evaluate_rates`` composes the terms chosen in the ``Scene`` in named stages
(``fluid_density``, ``wall_fields``, ``strain_rates``, ``momentum``, ``energy``); a term
that is off is not traced. Rows are targets, columns neighbour slots (see ``terms``).
Only fluid rows get accelerations; wall rows get what the wall model needs
(extrapolated pressure and no-slip velocity for the generalized wall BC,
summed density and strain rate for the thesis's virtual particles).
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp

from ..physics import eos
from ..physics.boundary import (
    QUADRATIC_WEIGHT,
    extrapolate_wall_pressure,
    extrapolate_wall_tensor,
    extrapolate_wall_velocity,
    face_interior,
    linear_wall_velocity,
    mirror_wall_velocity_pair,
    quadratic_wall_velocity,
    wall_surface,
)
from ..physics.corrections import (
    correct_gradients,
    gradient_correction_matrix,
    shepard_filter,
    wall_repulsion_pair,
    xsph_velocity,
)
from ..physics.diffusion import density_diffusion_rate, hydrostatic_density_difference
from ..physics.kernels import get_kernel
from ..physics.stress import (
    artificial_viscosity_monaghan_pair,
    energy_rate,
    strain_rate,
    tensor_gradient,
    viscous_heating,
    viscous_strain_rate_pair,
)
from ..physics.terms import (
    continuity_density_rate,
    density_normalised,
    density_summation,
    pair_geometry,
    pressure_monaghan_pair,
    pressure_pair,
    pressure_symmetric_pair,
    transport_advection_pair,
    transport_background_pair,
    transport_density_advection,
    transport_stress_pair,
    viscous_morris_pair,
    wall_pair_geometry,
)
from . import neighbours as nbl
from .core import Kind, Params, Scene, State, Status

__all__ = ["evaluate_rates", "fluid_density", "wall_fields", "strain_rates", "momentum", "energy",
           "wall_velocity", "wall_box", "coincidence", "profile_wall_velocity", "wall_depth_min",
           "SHEPARD_FLOOR"]

SHEPARD_FLOOR = 1e-6  # wall extrapolations' reference weight, in units of W(0, h)


def wall_velocity(scene: Scene, kind, params: Params):
    """Prescribed velocity of wall particles ``(Nw, dim)``: lid speed on moving walls."""
    direction = jnp.asarray(scene.lid_direction, params.lid_velocity.dtype)
    moving = (kind == Kind.MOVING_WALL)[:, None]
    return jnp.where(moving, params.lid_velocity * direction, 0.0)


def wall_box(scene: Scene, dtype):
    """(lo, hi, walled): the wall surfaces as the faces of the fluid box on walled axes."""
    lo = jnp.asarray(scene.fluid_lo if scene.fluid_lo is not None else scene.box_lo, dtype)
    hi = jnp.asarray(scene.fluid_hi if scene.fluid_hi is not None else scene.box_hi, dtype)
    return lo, hi, tuple(not p for p in scene.periodic)


def wall_depth_min(scene: Scene, m_w, rho0):
    """The floor of the fluid's depth in front of wall particles of mass ``m_w`` ``(Nw,)``:
    ``Scene.wall_depth_floor`` of their spacing (m_w / rho0)^(1/dim) [m]."""
    return scene.wall_depth_floor * (m_w / rho0) ** (1 / scene.dim)


def profile_wall_velocity(scene, x_w, d_wf, w, v_f, v_wall, *, floor, d_min, h,
                          form="linear"):
    """Wall particles' no-slip velocity from the fluid's profile through the wall velocity:
    ``form`` "linear" (``boundary.linear_wall_velocity``) or "quadratic"
    (``boundary.quadratic_wall_velocity``, blended to linear near a face's edges).

    x_w ``(Tw, dim)``; d_wf ``(Tw, K, dim)`` fluid minus wall displacements; w ``(Tw, K)``
    weights, 0 for non-fluid slots; v_f ``(Tw, K, dim)``; v_wall ``(Tw, dim)``. The solver
    (``Scene.wall_velocity``) and the analysis (``interpolation.mirrored_wall_velocity``)
    both call it. Returns ``(Tw, dim)``.
    """
    box = wall_box(scene, x_w.dtype)
    normal, d_w = wall_surface(x_w, *box)
    d_f = jnp.einsum("tkd,td->tk", d_wf, normal) - d_w[:, None]  # fluid's depth in front
    if form == "quadratic":
        kern = get_kernel(scene.kernel)
        w_full = QUADRATIC_WEIGHT * kern.w(jnp.zeros_like(h), h, scene.dim)
        return quadratic_wall_velocity(w, d_f, v_f, d_w, v_wall, d_min=d_min, floor=floor,
                                       w_full=w_full,
                                       interior=face_interior(x_w, *box, kern.support * h))
    return linear_wall_velocity(w.sum(1), jnp.einsum("tk,tkd->td", w, v_f),
                                jnp.sum(w * d_f, axis=1), d_w, v_wall, d_min=d_min, floor=floor)


def _mirrored(scene: Scene, state: State, params: Params, pf, v_f, v_j, rows):
    """``v_j`` with the wall neighbours' velocity mirrored per pair (``Scene.wall_velocity``
    "mirror", ``boundary.mirror_wall_velocity_pair``); d_i floored at ``Scene.wall_depth_floor``
    spacings."""
    nf = scene.n_fluid
    wall = pf.mask & (pf.j >= nf)
    x_j = _gather(state.x, pf.j)
    vw = jnp.concatenate([jnp.zeros((nf, scene.dim), v_f.dtype),
                          wall_velocity(scene, state.kind[nf:], params)])
    lo, hi, walled = wall_box(scene, v_f.dtype)
    spacing = (_take(state.m, rows) / _take(state.rho, rows)) ** (1.0 / scene.dim)
    mirrored = mirror_wall_velocity_pair(pf.xij, x_j, v_f, _gather(vw, pf.j), lo, hi, walled,
                                         d_min=scene.wall_depth_floor * spacing[:, None])
    return jnp.where(wall[..., None], mirrored, v_j)


def _density_diffusion(scene: Scene, state: State, params: Params, pf, h, m_j, rows):
    """delta-SPH term of the fluid rows (``physics.diffusion``), from the densities the
    continuity equation carries (``state.rho``); fluid-fluid pairs only."""
    nf = scene.n_fluid
    fluid = pf.mask & (pf.j < nf)
    rho_j = jnp.where(fluid, _gather(state.rho, pf.j), 1.0)
    hydro = None
    if scene.density_diffusion == "fourtakas":
        g = params.body_force if scene.body_force else jnp.zeros((scene.dim,), state.x.dtype)
        rho_i = _take(state.rho, rows)
        hydro = hydrostatic_density_difference(
            pf.xij, g, params.rho0, lambda p: eos.density_from_pressure(scene, p, params),
            eos.pressure(scene, rho_i, params), rho_i)
    return density_diffusion_rate(pf, fluid, params.delta, h, params.c0, _take(state.rho, rows),
                                  rho_j, jnp.where(fluid, m_j / rho_j, 0.0), hydro)


_gather = nbl.gather
_take = nbl.take_rows


def _rows(scene: Scene, kern, state: State, params: Params, nl, rows, gradients: bool,
          slots: int | None = None):
    """Pair geometry of the target rows ``rows = (lo, size)`` (their first ``slots``
    neighbour slots, default all), the pair smoothing length and W(0, h_i)."""
    x, n = state.x, scene.n
    idx = _take(nl.idx, rows)
    if slots is not None and slots < idx.shape[1]:
        idx = idx[:, :slots]  # rows are packed left (Scene.wall_neighbour_capacity)
    xij = nbl.displacement(scene, _take(x, rows)[:, None, :], _gather(x, idx))
    if scene.smoothing_length == "constant":
        h, h_self = params.h, params.h
    else:  # pair smoothing length h_ij = (h_i + h_j) / 2 (Liu & Liu 2003 eq. 4.84)
        h_self = _take(state.h, rows)
        h = jnp.where(idx < n, 0.5 * (h_self[:, None] + _gather(state.h, idx)), h_self[:, None])
    geom = pair_geometry if gradients else wall_pair_geometry
    pairs = geom(kern, scene.dim, h, idx, xij, n)
    return pairs, h, kern.w(jnp.zeros((), x.dtype), h_self, scene.dim)


def _wall_strain_rate(pf, pw, eps_f, vol, nf, floor):
    """Strain rate of dummy walls: first-order extrapolation of the fluid's
    (``boundary.extrapolate_wall_tensor``), with the fluid's strain-rate gradient
    from fluid neighbours only, gradient-corrected for the one-sided support."""
    dim = eps_f.shape[-1]
    fluid = pf.mask & (pf.j < nf)
    pff = eqx.tree_at(lambda q: (q.mask, q.grad_w), pf,
                      (fluid, jnp.where(fluid[..., None], pf.grad_w, 0.0)))
    vol_j = jnp.where(fluid, _gather(vol, pf.j), 0.0)
    pff = correct_gradients(pff, gradient_correction_matrix(pff, vol_j))
    jf = jnp.where(fluid, pf.j, nf)
    grad = tensor_gradient(pff, vol_j, eps_f, _gather(eps_f, jf))
    wf = pw.j < nf
    jw = jnp.where(wf, pw.j, nf)
    return extrapolate_wall_tensor(pw, wf, _gather(eps_f, jw), _gather(grad, jw),
                                   floor=floor).reshape(-1, dim, dim)


class _Fluid(eqx.Module):
    """The fluid rows after the density stage: pairs, densities, pressures, velocities."""

    pairs: object  # terms.Pairs of the fluid rows
    h: object      # pair smoothing length (scalar or (Nf, K))
    w0: object     # W(0, h_i)
    m_j: object    # (Nf, K) neighbour masses
    rho: object    # (Nf,) new density
    drho: object   # (Nf,) density rate
    p: object      # (Nf,) pressure
    v: object      # (Nf, dim) velocity the rates see


class _Walls(eqx.Module):
    """Every particle's density, pressure, volume and the velocity its neighbours see."""

    pairs: object  # terms.Pairs of the wall rows, or None
    rho: object    # (N,)
    p: object      # (N,)
    vol: object    # (N,) m / rho
    v_eff: object  # (N, dim): fluid velocity, mirrored no-slip (Adami) or prescribed walls
    v_w: object    # (Nw, dim)
    floor: object  # the wall extrapolations' reference weight


def fluid_density(scene: Scene, state: State, nl, params: Params, rho_start=None, *,
                  kick: float = 0.5, v_eval=None, rho_eval=None, rows=None,
                  v_all=None) -> _Fluid:
    """Stage 1: fluid pairs (gradient-corrected, thesis 3.70), density by the scene's scheme
    (summation Adami 2013 eq. 7 / thesis 4.8, normalised thesis 4.14, continuity Monaghan 1992
    eq. 3.1 / thesis 5.12; CSPM filter thesis 3.68) and pressure (``physics.eos``).

    ``rows = (lo, size)``: the target fluid rows (default all); ``rho_start``, ``v_eval`` and
    ``rho_eval`` are then those rows', and ``v_all`` every fluid particle's velocity the
    neighbours carry (default ``v_eval``)."""
    kern = get_kernel(scene.kernel)
    nf = scene.n_fluid
    rows = (0, nf) if rows is None else rows
    m, dt = state.m, params.dt
    v_wall = wall_velocity(scene, state.kind[nf:], params)
    v_f = _take(state.v, rows) if v_eval is None else v_eval
    m_f, rho_prev = _take(m, rows), state.rho

    pf, h_f, w0_f = _rows(scene, kern, state, params, nl, rows, True)
    if scene.gradient_correction:  # volumes of the previous step: densities come next
        inv_m = gradient_correction_matrix(pf, _gather(m / rho_prev, pf.j))
        pf = correct_gradients(pf, inv_m)
    m_j = _gather(m, pf.j)

    drho = jnp.zeros((rows[1],), state.x.dtype)
    if scene.density == "continuity" or scene.smoothing_length == "rate":
        v_fj = v_f if v_all is None else v_all
        drho = continuity_density_rate(pf, v_f, _gather(jnp.concatenate([v_fj, v_wall]), pf.j),
                                       m_j)
    if scene.density_diffusion != "none":
        drho = drho + _density_diffusion(scene, state, params, pf, h_f, m_j, rows)
    if scene.density == "continuity" and scene.drift_term == "advective":  # ALE drift
        fluid = pf.mask & (pf.j < nf)
        rho_j = jnp.where(fluid, _gather(rho_prev, pf.j), 1.0)
        dv_f = _take(state.vt[:nf] - state.v[:nf], rows)
        drho = drho + transport_density_advection(pf, fluid, _take(rho_prev, rows), dv_f,
                                                  jnp.where(fluid, m_j / rho_j, 0.0), rho_j)
    if scene.density == "summation":
        rho_f = density_summation(pf, m_f, w0_f)
    elif scene.density == "normalised":
        rho_f = density_normalised(pf, m_f, _take(rho_prev, rows), m_j, _gather(rho_prev, pf.j),
                                   w0_f)
    else:
        rho_f = rho_start + kick * dt * drho
    if scene.kernel_correction:  # Shepard / CSPM filter of the density (thesis 3.68)
        # every fluid row's new density: never blocked (Scene.row_block)
        rho_c = jnp.concatenate([rho_f, rho_prev[nf:]])
        rho_f = shepard_filter(pf, w0_f, rho_f, m_f / rho_f, _gather(rho_c, pf.j),
                               _gather(m / rho_c, pf.j))
    rho_p = rho_f if rho_eval is None else rho_eval
    if not scene.tension:  # Scene.tension: a liquid at rest density parts, it does not expand
        # both equations of state increase with rho: p(max(rho, rho0)) >= p(rho0), no tension
        rho_f, rho_p = jnp.maximum(rho_f, params.rho0), jnp.maximum(rho_p, params.rho0)
    p_f = eos.pressure(scene, rho_p, params)
    return _Fluid(pairs=pf, h=h_f, w0=w0_f, m_j=m_j, rho=rho_f, drho=drho, p=p_f, v=v_f)


def wall_fields(scene: Scene, state: State, nl, params: Params, f: _Fluid) -> _Walls:
    """Stage 2: what the wall particles carry for the fluid.

    "adami": pressure and no-slip velocity extrapolated from the fluid neighbours
    (Adami 2012 eqs. 22-28; walls out of the fluid's reach keep p(rho0) and v_wall, the
    floor weight making the switch continuous, boundary.py note); "virtual": their own
    summed density and the prescribed velocity (Liu & Liu 2003 sec. 4.4.3); "none": rho0.
    """
    kern = get_kernel(scene.kernel)
    n, nf, dim = scene.n, scene.n_fluid, scene.dim
    nw = n - nf
    x, m, rho_prev = state.x, state.m, state.rho
    v_wall = wall_velocity(scene, state.kind[nf:], params)
    pw = None
    if nw and scene.wall_model != "none":
        pw, _, w0_w = _rows(scene, kern, state, params, nl, (nf, nw),
                            scene.viscosity == "strain_rate",
                            slots=scene.wall_neighbour_capacity)
    floor = SHEPARD_FLOOR * kern.w(jnp.zeros((), x.dtype), params.h, dim)
    if pw is not None and scene.wall_model == "adami":
        fluid_mask = pw.j < nf  # extrapolate from the fluid neighbours only
        feats = jnp.concatenate([f.p[:, None], f.rho[:, None], f.v], axis=1)
        g = _gather(feats, jnp.where(fluid_mask, pw.j, nf))
        g_minus_a = params.body_force if scene.body_force else jnp.zeros((dim,), x.dtype)
        p_ref = eos.pressure(scene, params.rho0, params)
        p_w = extrapolate_wall_pressure(pw, fluid_mask, g[..., 0], g[..., 1], g_minus_a,
                                        p_ref=p_ref, floor=floor)
        if not scene.tension:  # Scene.tension: walls do not pull on the fluid
            p_w = jnp.maximum(p_w, p_ref)
        rho_w = eos.density_from_pressure(scene, p_w, params)
        if scene.wall_velocity in ("linear", "quadratic"):
            v_w = profile_wall_velocity(scene, x[nf:], -pw.xij, jnp.where(fluid_mask, pw.w, 0.0),
                                        g[..., 2:], v_wall, floor=floor,
                                        d_min=wall_depth_min(scene, m[nf:], params.rho0),
                                        h=params.h, form=scene.wall_velocity)
        else:
            v_w = extrapolate_wall_velocity(pw, fluid_mask, g[..., 2:], v_wall, floor=floor)
    elif pw is not None:  # virtual particles: own summed density, prescribed velocity
        m_wj = _gather(m, pw.j)
        if scene.density == "summation":
            rho_w = density_summation(pw, m[nf:], w0_w)
        else:
            rho_w = density_normalised(pw, m[nf:], rho_prev[nf:], m_wj,
                                       _gather(rho_prev, pw.j), w0_w)
        p_w = eos.pressure(scene, rho_w, params)
        v_w = v_wall
    else:
        rho_w = jnp.broadcast_to(params.rho0, (nw,)).astype(x.dtype)
        p_w = eos.pressure(scene, rho_w, params)
        v_w = v_wall
    rho = jnp.concatenate([f.rho, rho_w])
    return _Walls(pairs=pw, rho=rho, p=jnp.concatenate([f.p, p_w]), vol=m / rho,
                  v_eff=jnp.concatenate([f.v, v_w]), v_w=v_w, floor=floor)


def strain_rates(scene: Scene, f: _Fluid, w: _Walls):
    """Stage 3 (viscosity "strain_rate"): the SPH strain-rate tensor (thesis 4.27) of every
    particle a fluid particle can see, ``(N, dim, dim)``; dummy walls extrapolate the fluid's
    (``_wall_strain_rate``), virtual walls sum their own."""
    n, nf, dim = scene.n, scene.n_fluid, scene.dim
    pf, pw = f.pairs, w.pairs
    eps_f = strain_rate(pf, _gather(w.vol, pf.j), f.v, _gather(w.v_eff, pf.j))
    if pw is not None and scene.wall_model == "adami":
        eps_w = _wall_strain_rate(pf, pw, eps_f, w.vol, nf, w.floor)
    elif pw is not None:  # virtual walls: own sum over fluid and wall neighbours
        eps_w = strain_rate(pw, _gather(w.vol, pw.j), w.v_w, _gather(w.v_eff, pw.j))
    else:
        eps_w = jnp.zeros((n - nf, dim, dim), f.rho.dtype)
    return jnp.concatenate([eps_f, eps_w])


def momentum(scene: Scene, state: State, params: Params, f: _Fluid, w: _Walls, eps,
             rows=None):
    """Stage 4: the fluid's accelerations.

    Pressure (Adami 2013 eq. 8, Monaghan 1992 eq. 3.3 / thesis 4.20, or thesis 4.17),
    Monaghan artificial viscosity (Monaghan 1992 eq. 4.2), viscosity (Morris 1997 eq. 8, or
    the strain-rate stress of thesis 4.21-4.22), transport-velocity stress and background
    pressure (Adami 2013 eqs. 13-15), wall repulsion (Monaghan 1994 eq. 4.1) and the body
    force. Returns ``(dvdt, dvtdt, cons, visc, v_j, rho_j)``: ``cons`` / ``visc`` the per-pair
    conservative and viscous parts ``(Nf, K, dim)`` the energy equation needs, ``v_j`` and
    ``rho_j`` the neighbours' velocity and density (padded slots: 0 and 1). ``rows``: the
    target fluid rows ``(lo, size)`` of ``f`` (default all).
    """
    n, nf, dim = scene.n, scene.n_fluid, scene.dim
    nw = n - nf
    rows = (0, nf) if rows is None else rows
    pf, m_f = f.pairs, _take(state.m, rows)
    rho_f, p_f, v_f, m_j = f.rho, f.p, f.v, f.m_j
    dtype = state.x.dtype
    # Per-particle columns gathered once; V = m / rho gathered rather than divided
    # per pair (divisions dominated the pair arithmetic, see terms.py).
    cols = [w.rho[:, None], w.p[:, None], w.vol[:, None], w.v_eff]
    if scene.transport_velocity:
        dv_all = state.vt[:nf] - state.v[:nf]  # v~ - v; zero on walls, so their A vanishes
        dv_f = _take(dv_all, rows)
    if scene.drift_term == "conservative":  # the neighbours' A needs their drift
        cols.append(jnp.concatenate([dv_all, jnp.zeros((nw, dim), dtype)]))
    if scene.artificial_viscosity:
        c_all = eos.sound_speed(scene, w.rho, params)
        cols.append(c_all[:, None])
    if eps is not None:
        cols.append(eps.reshape(n, dim * dim))
    feats = _gather(jnp.concatenate(cols, axis=1), pf.j, from_memory=True)
    rho_j = jnp.where(pf.mask, feats[..., 0], 1.0)  # never divide by a padded zero
    p_j, vol_j, v_j = feats[..., 1], feats[..., 2], feats[..., 3:3 + dim]
    c = 3 + dim
    vol_f = _take(w.vol, rows)

    if scene.pressure_form == "adami":
        cons = pressure_pair(pf, m_f, rho_f, p_f, vol_f, rho_j, p_j, vol_j)
    elif scene.pressure_form == "monaghan":
        cons = pressure_monaghan_pair(pf, rho_f, p_f, m_j, rho_j, p_j)
    else:
        cons = pressure_symmetric_pair(pf, rho_f, p_f, m_j, rho_j, p_j)
    if scene.drift_term == "conservative":
        dv_j = feats[..., c:c + dim]
        c += dim
    if scene.artificial_viscosity:
        cons = cons + artificial_viscosity_monaghan_pair(
            pf, f.h, params.alpha, params.beta, _take(c_all, rows), feats[..., c], rho_f, rho_j,
            v_f, v_j, m_j)
        c += 1
    visc = None
    if scene.viscosity == "morris":
        v_jv = v_j
        if nw and scene.wall_model == "adami" and scene.wall_velocity == "mirror":
            v_jv = _mirrored(scene, state, params, pf, v_f, v_j, rows)
        visc = viscous_morris_pair(pf, f.h, params.nu, rho_f, v_f, m_j, rho_j, v_jv,
                                   regulariser=scene.viscous_regulariser)
    elif scene.viscosity == "strain_rate":
        eps_j = feats[..., c:c + dim * dim].reshape(feats.shape[:2] + (dim, dim))
        form = "symmetric" if scene.pressure_form == "symmetric" else "monaghan"
        visc = viscous_strain_rate_pair(pf, params.nu, m_j, rho_f, rho_j, eps[:nf], eps_j,
                                        form=form)
    acc = cons if visc is None else cons + visc
    if scene.drift_term == "conservative":
        acc = acc + transport_stress_pair(pf, m_f, rho_f, v_f, dv_f, vol_f, rho_j, v_j, dv_j,
                                          vol_j)
    elif scene.drift_term == "advective":
        acc = acc + transport_advection_pair(pf, v_f, dv_f, vol_j, v_j)
    if scene.transport_velocity:
        dvtdt = jnp.sum(transport_background_pair(pf, m_f, vol_f, vol_j, params.p_background),
                        axis=1)
    else:
        dvtdt = jnp.zeros((rows[1], dim), dtype)
    if scene.wall_repulsion:
        acc = acc + wall_repulsion_pair(pf, pf.j >= nf, params.repulsion_strength,
                                        params.repulsion_radius)
    dvdt = jnp.sum(acc, axis=1)
    if scene.body_force:
        dvdt = dvdt + params.body_force
    return dvdt, dvtdt, cons, visc, v_j, rho_j


def energy(scene: Scene, params: Params, f: _Fluid, eps, cons, visc, v_j):
    """Stage 5 (``Scene.energy``): de/dt of the fluid (thesis 4.7 / 5.12), ``(Nf,)``."""
    nf = scene.n_fluid
    dedt = energy_rate(f.v, v_j, cons)
    if scene.viscosity == "morris":
        dedt = dedt + energy_rate(f.v, v_j, visc)
    elif scene.viscosity == "strain_rate":
        dedt = dedt + viscous_heating(params.nu, eps[:nf])
    return dedt


def coincidence(scene: Scene, f: _Fluid, m_f, v_j, dt):
    """``Status.COINCIDENT`` (int32 scalar) when a fluid particle and a neighbour (fluid or
    wall) are stuck together: closer than ``Scene.coincident_fraction`` x the spacing
    (m_i / rho_i)^(1/dim), and with a relative velocity that moves them apart by less than
    that in a step.

    Kernel gradients vanish at r = 0 (``terms.pair_geometry`` gives coincident pairs none),
    so such a pair feels no force apart: it moves as one particle for ever, a silently
    wrong discretisation rather than a blow-up. Pairs that only pass close by (they do, in
    a disordered or a buckling lattice: 1e-3 dx in Taylor-Green from the perfect lattice at
    nx = 10, 0.015 dx in the thesis cavity at Re = 1) have a relative velocity that parts
    them again, and are not flagged.
    """
    if not scene.coincident_fraction:
        return jnp.zeros((), jnp.int32)
    limit2 = scene.coincident_fraction**2 * (m_f / f.rho) ** (2.0 / scene.dim)
    r2 = jnp.sum(f.pairs.xij * f.pairs.xij, axis=-1)
    dv = f.v[:, None, :] - v_j
    stuck = jnp.sum(dv * dv, axis=-1) * dt**2 < limit2[:, None]
    close = f.pairs.mask & (r2 < limit2[:, None]) & stuck
    return jnp.where(jnp.any(close), int(Status.COINCIDENT), 0).astype(jnp.int32)


def evaluate_rates(scene: Scene, state: State, nl, params: Params, rho_start=None, *,
                   kick: float = 0.5, v_eval=None, rho_eval=None) -> State:
    """Densities, pressures and rates at ``state.x``: the stages above, in order.

    Args:
      state: positions at the new time; ``state.v`` / ``state.vt`` the fluid's
        (half-step) velocities.
      nl: a neighbour list valid for ``state.x``.
      rho_start: continuity scheme: fluid density at the start of the final
        kick; the new density is ``rho_start + kick dt drho/dt``.
      v_eval: fluid velocity the rates see, ``(Nf, dim)`` (default ``state.v``;
        the leap-frog passes its predicted v(t), thesis 5.14).
      rho_eval: fluid density for the pressure (leap-frog prediction), default
        the new density.
    Returns the state with ``rho, p, dvdt, dvtdt, drhodt, dedt, v_xsph`` (and
    the walls' velocity) updated, and ``Status.COINCIDENT`` OR-ed into ``status``.
    """
    n, nf, dim = scene.n, scene.n_fluid, scene.dim
    nw = n - nf
    dtype = state.x.dtype
    if scene.fluid_row_block is None:
        f = fluid_density(scene, state, nl, params, rho_start, kick=kick, v_eval=v_eval,
                          rho_eval=rho_eval)
        w = wall_fields(scene, state, nl, params, f)
        eps = strain_rates(scene, f, w) if scene.viscosity == "strain_rate" else None
        (dvdt, dvtdt, dedt, v_xsph_f), bits = _fluid_rates(scene, state, nl, params, f, w, eps,
                                                           (0, nf))
        drho = f.drho
    else:
        w, drho, (dvdt, dvtdt, dedt, v_xsph_f), bits = _blocked_rates(
            scene, state, nl, params, rho_start, kick, v_eval, rho_eval)
    v_xsph = state.v_xsph
    if scene.xsph:
        v_xsph = jnp.concatenate([v_xsph_f, jnp.zeros((nw, dim), dtype)])
    v_wall = wall_velocity(scene, state.kind[nf:], params)
    zw, zw1 = jnp.zeros((nw, dim), dtype), jnp.zeros((nw,), dtype)
    return State(
        x=state.x, v=jnp.concatenate([state.v[:nf], v_wall]),
        vt=jnp.concatenate([state.vt[:nf], v_wall]),
        rho=w.rho, p=w.p, m=state.m, kind=state.kind,
        dvdt=jnp.concatenate([dvdt, zw]), dvtdt=jnp.concatenate([dvtdt, zw]),
        drhodt=jnp.concatenate([drho, zw1]), e=state.e, dedt=jnp.concatenate([dedt, zw1]),
        h=state.h, v_xsph=v_xsph,
        t=state.t, step=state.step, fail_step=state.fail_step,
        status=state.status | bits,
    )


def _fluid_rates(scene: Scene, state: State, nl, params: Params, f: _Fluid, w: _Walls, eps,
                 rows):
    """Stages 4-5 of the fluid rows ``rows`` of ``f``: ``((dvdt, dvtdt, dedt, v_xsph), bits)``,
    ``v_xsph`` ``None`` without XSPH, ``bits`` the ``coincidence`` status."""
    dvdt, dvtdt, cons, visc, v_j, rho_j = momentum(scene, state, params, f, w, eps, rows)
    dedt = energy(scene, params, f, eps, cons, visc, v_j) if scene.energy \
        else jnp.zeros((rows[1],), state.x.dtype)
    v_xsph = (xsph_velocity(f.pairs, params.xsph_eps, f.rho, f.v, f.m_j, rho_j, v_j)
              if scene.xsph else None)
    return (dvdt, dvtdt, dedt, v_xsph), coincidence(scene, f, _take(state.m, rows), v_j, params.dt)


def _blocked_rates(scene: Scene, state: State, nl, params: Params, rho_start, kick, v_eval,
                   rho_eval):
    """``evaluate_rates``'s stages over blocks of fluid rows (``Scene.row_block``): stage 1 per
    block for every fluid density and pressure, stage 2 (walls) at once, then stage 1 again
    per block for its pairs and stages 4-5. Recomputing a block's pairs costs less than
    carrying every row's ``(N_fluid, K)`` pair fields out of the cache (``Scene.row_block``).
    Returns ``(walls, drho, (dvdt, dvtdt, dedt, v_xsph), bits)``."""
    nf = scene.n_fluid
    v_all = state.v[:nf] if v_eval is None else v_eval

    def density(rows):
        part = lambda a: None if a is None else _take(a, rows)  # noqa: E731
        return fluid_density(scene, state, nl, params, part(rho_start), kick=kick,
                             v_eval=part(v_eval), rho_eval=part(rho_eval), rows=rows,
                             v_all=v_all)

    def stage1(rows):
        f = density(rows)
        return (f.rho, f.drho, f.p), None

    block = scene.fluid_row_block
    (rho_f, drho, p_f), _ = nbl.map_row_blocks(stage1, nf, block)
    w = wall_fields(scene, state, nl, params, _Fluid(pairs=None, h=None, w0=None, m_j=None,
                                                      rho=rho_f, drho=drho, p=p_f, v=v_all))
    rates, bits = nbl.map_row_blocks(
        lambda rows: _fluid_rates(scene, state, nl, params, density(rows), w, None, rows), nf,
        block)
    return w, drho, rates, jnp.max(bits)
