"""One time step of weakly-compressible SPH: force evaluation and kick-drift-kick.

``make_step(scene)`` returns ``step(carry, params) -> carry`` with
``carry = (State, NeighbourList)``. Only the terms switched on in ``scene`` are
traced. Only fluid particles are integrated (walls never move; their velocity is
prescribed), and accelerations are computed for fluid rows only.

Integrator: kick-drift-kick velocity Verlet with the transport velocity of
Adami, Hu & Adams 2013 (JCP 241:292, section 2.4):

    v^{n+1/2}  = v^n + dt/2 a^n
    v~^{n+1/2} = v^{n+1/2} + dt/2 a_b^n           (background pressure, eq. 13)
    x^{n+1}    = x^n + dt v~^{n+1/2}
    rho^{n+1}, p^{n+1}, a^{n+1}, a_b^{n+1} from x^{n+1}
    v^{n+1}    = v^{n+1/2} + dt/2 a^{n+1}

With ``transport_velocity=False`` it is plain velocity Verlet (v~ = v).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from . import neighbours as nbl
from .boundary import extrapolate_wall_pressure, extrapolate_wall_velocity
from .core import Kind, Params, Scene, State, Status
from .eos import tait_density, tait_pressure
from .kernels import get_kernel
from .terms import (
    continuity_density_rate,
    density_summation,
    pair_geometry,
    pressure_monaghan_pair,
    pressure_pair,
    transport_background_pair,
    transport_stress_pair,
    viscous_morris_pair,
    wall_pair_geometry,
)

__all__ = ["make_step", "drift", "complete", "evaluate_rates", "stable_dt", "wall_velocity",
           "check_status"]


def stable_dt(scene: Scene, params: Params, u_max: float, *, cfl: float = 1.0) -> float:
    """Largest stable time step (host-side, concrete values), times ``cfl``.

    Acoustic dt <= 0.25 h / (c0 + u_max) (Adami 2013 eq. 14; Monaghan 1992),
    viscous dt <= 0.125 h^2 / nu (Morris et al. 1997 eq. 11),
    body force dt <= 0.25 sqrt(h / |g|) (Monaghan 1992).
    """
    h = float(params.h)
    limits = [0.25 * h / (float(params.c0) + u_max)]
    if scene.viscosity and float(params.nu) > 0:
        limits.append(0.125 * h**2 / float(params.nu))
    g = float(np.linalg.norm(np.asarray(params.body_force)))
    if scene.body_force and g > 0:
        limits.append(0.25 * np.sqrt(h / g))
    return cfl * min(limits)


def wall_velocity(scene: Scene, kind, params: Params):
    """Prescribed velocity of wall particles ``(Nw, dim)``: lid speed on moving walls."""
    direction = jnp.asarray(scene.lid_direction, params.lid_velocity.dtype)
    moving = (kind == Kind.MOVING_WALL)[:, None]
    return jnp.where(moving, params.lid_velocity * direction, 0.0)


def _gather(values, idx):
    """values ``(N, F)`` gathered at ``idx`` ``(T, K)``; sentinel rows read zeros."""
    pad = jnp.concatenate([values, jnp.zeros((1,) + values.shape[1:], values.dtype)])
    return pad[idx]


def evaluate_rates(scene: Scene, state: State, nl, params: Params, rho_half=None) -> State:
    """Densities, pressures and rates at the current positions.

    ``state.v`` / ``state.vt`` are the (half-step) fluid velocities. For the
    continuity scheme ``rho_half`` is the half-step fluid density.
    Returns the state with ``rho, p, dvdt, dvtdt, drhodt`` (and wall v) updated.
    """
    kern = get_kernel(scene.kernel)
    n, nf, dim = scene.n, scene.n_fluid, scene.dim
    h = params.h
    x, m = state.x, state.m
    idx_f = nl.idx[:nf]
    xij_f = nbl.displacement(scene, x[:nf, None, :], _gather(x, idx_f))
    pf = pair_geometry(kern, dim, h, idx_f, xij_f, n)
    v_wall = wall_velocity(scene, state.kind[nf:], params)
    m_f = m[:nf]

    # --- density -----------------------------------------------------------------
    drho = jnp.zeros((nf,), x.dtype)
    if scene.density == "summation":
        rho_f = density_summation(pf, m_f, kern.w(jnp.zeros(()), h, dim))
    else:
        v_all = jnp.concatenate([state.v[:nf], v_wall])
        drho = continuity_density_rate(pf, v_all[:nf], _gather(v_all, pf.j), _gather(m, pf.j))
        rho_f = rho_half + 0.5 * params.dt * drho
    p_f = tait_pressure(rho_f, params.rho0, params.c0, scene.gamma, params.p_offset)

    # --- walls: extrapolated pressure, density and no-slip velocity --------------
    nw = n - nf
    if nw and scene.wall_model == "adami":
        idx_w = nl.idx[nf:]
        fluid_mask = idx_w < nf  # walls only ever list fluid neighbours
        xij_w = nbl.displacement(scene, x[nf:, None, :], _gather(x, idx_w))
        pw = wall_pair_geometry(kern, dim, h, idx_w, xij_w, n)
        feats = jnp.concatenate([p_f[:, None], rho_f[:, None], state.v[:nf]], axis=1)
        g = _gather(feats, jnp.where(fluid_mask, pw.j, nf))
        g_minus_a = params.body_force if scene.body_force else jnp.zeros((dim,), x.dtype)
        p_w = extrapolate_wall_pressure(pw, fluid_mask, g[..., 0], g[..., 1], g_minus_a)
        rho_w = tait_density(p_w, params.rho0, params.c0, scene.gamma, params.p_offset)
        v_visc_w = extrapolate_wall_velocity(pw, fluid_mask, g[..., 2:], v_wall)
    else:
        p_w = jnp.zeros((nw,), x.dtype) + params.p_offset
        rho_w = jnp.zeros((nw,), x.dtype) + params.rho0
        v_visc_w = v_wall
    rho = jnp.concatenate([rho_f, rho_w])
    p = jnp.concatenate([p_f, p_w])

    # --- momentum for fluid targets ----------------------------------------------
    # Per-particle columns gathered once; the volume V = m / rho is gathered rather
    # than divided per pair (divisions dominated the pair arithmetic).
    v_f = state.v[:nf]
    vol = m / rho
    cols = [rho[:, None], p[:, None], m[:, None], vol[:, None],
            jnp.concatenate([v_f, v_visc_w])]
    if scene.transport_velocity:
        dv_f = state.vt[:nf] - v_f  # v~ - v; zero on walls, so their A vanishes
        cols.append(jnp.concatenate([dv_f, jnp.zeros((nw, dim), x.dtype)]))
    feats = _gather(jnp.concatenate(cols, axis=1), pf.j)
    rho_j = jnp.where(pf.mask, feats[..., 0], 1.0)  # never divide by a padded zero
    p_j, m_j, vol_j, v_j = feats[..., 1], feats[..., 2], feats[..., 3], feats[..., 4:4 + dim]
    vol_f = vol[:nf]

    # per-pair contributions of every active term, reduced once per output
    if scene.pressure_form == "adami":
        acc = pressure_pair(pf, m_f, rho_f, p_f, vol_f, rho_j, p_j, vol_j)
    else:
        acc = pressure_monaghan_pair(pf, rho_f, p_f, m_j, rho_j, p_j)
    if scene.viscosity:
        acc = acc + viscous_morris_pair(pf, h, params.nu, rho_f, v_f, m_j, rho_j, v_j)
    if scene.transport_velocity:
        dv_j = feats[..., 4 + dim:4 + 2 * dim]
        acc = acc + transport_stress_pair(pf, m_f, rho_f, v_f, dv_f, vol_f, rho_j, v_j, dv_j,
                                          vol_j)
        dvtdt = jnp.sum(transport_background_pair(pf, m_f, vol_f, vol_j, params.p_background),
                        axis=1)
    dvdt = jnp.sum(acc, axis=1)
    if not scene.transport_velocity:
        dvtdt = jnp.zeros_like(dvdt)
    if scene.body_force:
        dvdt = dvdt + params.body_force

    zw = jnp.zeros((nw, dim), x.dtype)
    return State(
        x=x, v=jnp.concatenate([v_f, v_wall]), vt=jnp.concatenate([state.vt[:nf], v_wall]),
        rho=rho, p=p, m=m, kind=state.kind,
        dvdt=jnp.concatenate([dvdt, zw]), dvtdt=jnp.concatenate([dvtdt, zw]),
        drhodt=jnp.concatenate([drho, jnp.zeros((nw,), x.dtype)]),
        t=state.t, step=state.step, status=state.status, fail_step=state.fail_step,
    )


def check_status(scene: Scene, state: State, params: Params, nl_status):
    """Status bits of a fresh state: non-finite values, density range, escape, overflow."""
    nf = scene.n_fluid
    x, v, rho = state.x[:nf], state.v[:nf], state.rho[:nf]
    finite = jnp.all(jnp.isfinite(x)) & jnp.all(jnp.isfinite(v)) & jnp.all(jnp.isfinite(rho))
    ratio = rho / params.rho0
    lo_b, hi_b = scene.density_bounds
    dens_bad = jnp.any((ratio < lo_b) | (ratio > hi_b))
    lo, hi = scene.fluid_bounds
    walled = ~np.asarray(scene.periodic)
    outside = (x < jnp.asarray(lo, x.dtype)) | (x > jnp.asarray(hi, x.dtype))
    escaped = jnp.any(outside & walled)
    bits = (nl_status
            | jnp.where(finite, 0, int(Status.NONFINITE))
            | jnp.where(dens_bad & finite, int(Status.DENSITY_RANGE), 0)
            | jnp.where(escaped & finite, int(Status.ESCAPED), 0))
    return bits.astype(jnp.int32)


def _wrap(scene: Scene, x):
    if not any(scene.periodic):
        return x
    lo = jnp.asarray(scene.box_lo, x.dtype)
    length = jnp.asarray(np.subtract(scene.box_hi, scene.box_lo), x.dtype)
    return jnp.where(np.asarray(scene.periodic), lo + jnp.mod(x - lo, length), x)


def drift(scene: Scene, state: State, params: Params):
    """First half of a step: half kick, transport velocity, drift of the fluid.

    Returns ``(mid, rho_half)``: the state at the new positions with half-step
    velocities, and the half-step fluid density (``None`` for summation).
    """
    nf = scene.n_fluid
    dt = params.dt
    v_half = state.v[:nf] + 0.5 * dt * state.dvdt[:nf]
    if scene.transport_velocity:
        vt_half = v_half + 0.5 * dt * state.dvtdt[:nf]
    else:
        vt_half = v_half
    x_f = _wrap(scene, state.x[:nf] + dt * vt_half)
    rho_half = None
    if scene.density == "continuity":
        rho_half = state.rho[:nf] + 0.5 * dt * state.drhodt[:nf]
    mid = _set(state, x=jnp.concatenate([x_f, state.x[nf:]]), v=state.v.at[:nf].set(v_half),
               vt=state.vt.at[:nf].set(vt_half))
    return mid, rho_half


def complete(scene: Scene, state: State, mid: State, nl, params: Params, rho_half=None):
    """Second half of a step: rates at the new positions, final kick, checks.

    ``nl`` must already be valid for ``mid.x``. A state whose checks fail is
    frozen at ``state`` (the last good one) with the cause in ``status`` and the
    step in ``fail_step``.
    """
    nf = scene.n_fluid
    dt = params.dt
    new = evaluate_rates(scene, mid, nl, params, rho_half)
    v_new = new.v.at[:nf].add(0.5 * dt * new.dvdt[:nf])
    new = _set(new, v=v_new, t=state.t + dt, step=state.step + 1)
    bits = check_status(scene, new, params, nl.status)
    failed = (state.status != 0) | (bits != 0)
    out = jax.tree_util.tree_map(lambda a, b: jnp.where(failed, a, b), state, new)
    fail_step = jnp.where((state.fail_step < 0) & (bits != 0), state.step + 1, state.fail_step)
    return _set(out, status=state.status | bits, fail_step=fail_step)


def make_step(scene: Scene):
    """``step((state, nl), params) -> (state, nl)`` (jitted); a failed state is frozen.

    The returned function is pure: differentiate or vmap it in ``params``. It is
    ``drift``, a Verlet-list update, then ``complete``; batched runs
    (``sph_jax.sweep``) compose the same parts with one rebuild decision for
    the whole batch.
    """

    def step(carry, params: Params):
        state, nl = carry
        mid, rho_half = drift(scene, state, params)
        new_nl = nbl.update(scene, nl, mid.x)
        return complete(scene, state, mid, new_nl, params, rho_half), new_nl

    # NOTE: jitted so that eager use (e.g. jax.vmap(step) outside jit) runs as one
    # program: op-by-op vmap of this step segfaults in jaxlib 0.10.2 on CPU.
    # Inside simulate's scan the nested jit is inlined.
    return jax.jit(step)


def _set(state: State, **kw) -> State:
    names = tuple(kw)
    return eqx.tree_at(lambda s: tuple(getattr(s, k) for k in names), state,
                       tuple(kw[k] for k in names))
