"""One time step of weakly-compressible SPH: the integrators around ``evaluate_rates``.

``make_step(scene)`` returns ``step(carry, params) -> carry`` with
``carry = (State, NeighbourList)``. Only the terms switched on in ``scene`` are
traced. Only fluid particles are integrated (walls never move; their velocity is
prescribed), and accelerations are computed for fluid rows only.

``Scene.integrator`` (each step is ``drift``, a Verlet-list update, ``complete``):

* "kdk": kick-drift-kick velocity Verlet with the transport velocity of
  Adami, Hu & Adams 2013 (JCP 241:292, section 2.4):

      v^{n+1/2}  = v^n + dt/2 a^n
      v~^{n+1/2} = v^{n+1/2} + dt/2 a_b^n           (background pressure, eq. 13)
      x^{n+1}    = x^n + dt (v~^{n+1/2} + v_xsph^n)
      rho^{n+1}, p^{n+1}, a^{n+1}, a_b^{n+1} from x^{n+1} and v^{n+1/2}
      v^{n+1}    = v^{n+1/2} + dt/2 a^{n+1}

  With ``transport_velocity=False`` it is plain velocity Verlet (v~ = v).
* "leapfrog": the seed thesis's leap-frog (5.9, 5.11, 5.13-5.15; Liu & Liu 2003
  sec. 4.6). It stores v at t - dt/2 and starts with the half step 5.13; the
  rates at t use the predicted v(t) = v(t - dt/2) + dt/2 a(t - dt) and
  rho(t) = rho(t - dt/2) + dt/2 drho/dt(t - dt) (5.14), then
  v(t + dt/2) = v(t - dt/2) + dt a(t) (5.15). Positions and half-step
  velocities are those of "kdk"; only the velocity the rates see differs. The
  stored ``State.v`` is v(t) = [v(t + dt/2) + v(t - dt/2)] / 2 (5.10; the
  thesis prints a minus sign, a misprint).
* "euler": symplectic Euler (thesis 5.5): v^{n+1} = v^n + dt a^n,
  x^{n+1} = x^n + dt v^{n+1}; first order.

The continuity density, the internal energy and a variable h follow the
same pattern as the velocity.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..physics.corrections import smoothing_length_from_density, smoothing_length_rate
from . import neighbours as nbl
from .core import Params, Scene, State, Status
from .ranges import traced_violations
from .rates import evaluate_rates, wall_velocity

__all__ = ["make_step", "make_replay", "drift", "advance", "complete", "evaluate_rates",
           "stable_dt", "wall_velocity", "check_status", "param_bits", "read_and_changed",
           "set_fields"]


def stable_dt(scene: Scene, params: Params, u_max: float, *, cfl: float = 1.0,
              rule: str = "cfl") -> float:
    """Largest stable time step (host-side, concrete values), times ``cfl``.

    rule "cfl":
      acoustic dt <= 0.25 h / (c0 + u_max) (Adami 2013 eq. 14; Monaghan 1992),
      viscous dt <= 0.125 h^2 / nu (Morris et al. 1997 eq. 11),
      body force dt <= 0.25 sqrt(h / |g|) (Monaghan 1992);
      with artificial viscosity the acoustic limit uses c0 (1 + 1.2 (alpha + beta))
      (Monaghan 1992 sec. 10);
      wall repulsion dt <= 0.2 r0 / sqrt(D): its stiffness at r0 is 8 D / r0^2 and
      grows to ~35 D / r0^2 at r = 0.9 r0, so omega dt stays near 1 (a D = c0^2
      repulsion inside the acoustic limit alone sent fluid through a wall).
    rule "thesis": dt = min_i h_i / c (thesis 5.16), which ignores the flow speed
      and viscosity and sits 4x above the acoustic limit above: use with ``cfl``.
    """
    h = float(params.h)
    if rule not in ("cfl", "thesis"):
        raise ValueError(f"rule must be one of ['cfl', 'thesis'], got rule={rule!r}")
    if rule == "thesis":
        return cfl * h / float(params.c0)
    c = float(params.c0)
    if scene.artificial_viscosity:
        c *= 1.0 + 1.2 * (float(params.alpha) + float(params.beta))
    limits = [0.25 * h / (c + u_max)]
    if scene.viscosity != "none" and float(params.nu) > 0:
        limits.append(0.125 * h**2 / float(params.nu))
    d, r0 = float(params.repulsion_strength), float(params.repulsion_radius)
    if scene.wall_repulsion and d > 0 and r0 > 0:
        limits.append(0.2 * r0 / np.sqrt(d))
    g = float(np.linalg.norm(np.asarray(params.body_force)))
    if scene.body_force and g > 0:
        limits.append(0.25 * np.sqrt(h / g))
    return cfl * min(limits)


def param_bits(scene: Scene, params: Params):
    """``Status.INVALID_PARAMS`` / ``TIME_REVERSED`` (int32) of the parameters the scene uses
    (``ranges.traced_violations``)."""
    invalid, backwards = traced_violations(params, scene.used_params)
    return (jnp.where(invalid, int(Status.INVALID_PARAMS), 0)
            | jnp.where(backwards, int(Status.TIME_REVERSED), 0)).astype(jnp.int32)


def check_status(scene: Scene, state: State, params: Params, nl_status):
    """Status bits of a fresh state: non-finite values, invalid parameters, dt <= 0, density
    range, escape, h past the grid, overflow (``Status.COINCIDENT`` comes from the rates,
    which have the pair distances)."""
    nf = scene.n_fluid
    x, v, rho = state.x[:nf], state.v[:nf], state.rho[:nf]
    finite = jnp.all(jnp.isfinite(x)) & jnp.all(jnp.isfinite(v)) & jnp.all(jnp.isfinite(rho))
    ratio = rho / params.rho0
    lo_b, hi_b = scene.density_bounds
    dens_bad = jnp.any((ratio < lo_b) | (ratio > hi_b))
    lo, hi = scene.fluid_bounds
    walled = ~np.asarray(scene.periodic)
    lo, hi = np.subtract(lo, scene.escape_margin), np.add(hi, scene.escape_margin)
    outside = (x < jnp.asarray(lo, x.dtype)) | (x > jnp.asarray(hi, x.dtype))
    escaped = jnp.any(outside & walled)
    # h past the grid's h_max would silently miss neighbours (a traced Params.h under
    # grad / vmap cannot be checked at build time)
    h_top = jnp.max(state.h[:nf]) if scene.smoothing_length != "constant" else params.h
    too_long = h_top > scene.h_max * (1.0 + 1e-6)
    nl_status = nl_status | jnp.where(too_long & finite, int(Status.SMOOTHING_LENGTH), 0)
    bits = (nl_status | param_bits(scene, params)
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


def _kicks(scene: Scene):
    """(drift kick, final kick) fractions of dt: 1/2 + 1/2, or 1 + 0 for Euler."""
    return (1.0, 0.0) if scene.integrator == "euler" else (0.5, 0.5)


def drift(scene: Scene, state: State, params: Params):
    """First half of a step: kick, transport / XSPH velocity, drift of the fluid.

    Returns ``(mid, rho_start)``: the state at the new positions with the kicked
    (half-step, or new for Euler) velocities, and the fluid density the final
    kick starts from (``None`` unless the continuity scheme is used).
    """
    nf, dim = scene.n_fluid, scene.dim
    dt = params.dt
    kd, _ = _kicks(scene)
    v_new = state.v[:nf] + kd * dt * state.dvdt[:nf]
    if scene.xsph and scene.xsph_form == "velocity":  # Liu & Liu 2003's code: vx += av
        v_new = v_new + state.v_xsph[:nf]
    vt_new = v_new + kd * dt * state.dvtdt[:nf] if scene.transport_velocity else v_new
    advect = vt_new + state.v_xsph[:nf] if scene.xsph and scene.xsph_form == "advection" \
        else vt_new
    x_f = _wrap(scene, state.x[:nf] + dt * advect)
    rho_start = None
    if scene.density == "continuity":
        rho_start = state.rho[:nf] + kd * dt * state.drhodt[:nf]
    kw = {}
    if scene.energy:
        kw["e"] = state.e.at[:nf].add(kd * dt * state.dedt[:nf])
    if scene.smoothing_length == "density":  # thesis 5.1 from the last density
        h_f = smoothing_length_from_density(params.h, params.rho0, state.rho[:nf], dim)
        kw["h"] = state.h.at[:nf].set(h_f)
    elif scene.smoothing_length == "rate":  # thesis 5.2
        dh = smoothing_length_rate(state.h[:nf], state.rho[:nf], state.drhodt[:nf], dim)
        kw["h"] = state.h.at[:nf].add(dt * dh)
    mid = set_fields(state, x=jnp.concatenate([x_f, state.x[nf:]]), v=state.v.at[:nf].set(v_new),
               vt=state.vt.at[:nf].set(vt_new), **kw)
    return mid, rho_start


def advance(scene: Scene, mid: State, nl, params: Params, rho_start=None) -> State:
    """The rates at the new positions and the final kick, without the checks: ``complete``
    less its status bits and freeze, the differentiable part of a step's second half
    (``make_replay``). ``nl`` must be valid for ``mid.x``."""
    nf = scene.n_fluid
    dt = params.dt
    _, kc = _kicks(scene)
    v_eval = rho_eval = None
    if scene.integrator == "leapfrog":  # thesis 5.14: predicted v(t), rho(t)
        v_eval = mid.v[:nf] + 0.5 * dt * mid.dvdt[:nf]
        if rho_start is not None:
            rho_eval = rho_start + 0.5 * dt * mid.drhodt[:nf]
    new = evaluate_rates(scene, mid, nl, params, rho_start, kick=kc, v_eval=v_eval,
                         rho_eval=rho_eval)
    kw = {}
    if kc:
        kw["v"] = new.v.at[:nf].add(kc * dt * new.dvdt[:nf])
        if scene.energy:
            kw["e"] = new.e.at[:nf].add(kc * dt * new.dedt[:nf])
    return set_fields(new, t=mid.t + dt, step=mid.step + 1, **kw)


def _frozen(failed, state: State, new: State) -> State:
    """``state`` where the step ``failed``, else ``new`` (every leaf)."""
    return jax.tree_util.tree_map(lambda a, b: jnp.where(failed, a, b), state, new)


def complete(scene: Scene, state: State, mid: State, nl, params: Params, rho_start=None):
    """Second half of a step: rates at the new positions, final kick, checks.

    ``nl`` must already be valid for ``mid.x``. A state whose checks fail is
    frozen at ``state`` (the last good one) with the cause in ``status`` and the
    step in ``fail_step``.
    """
    new = advance(scene, mid, nl, params, rho_start)
    bits = check_status(scene, new, params, nl.status) | (new.status & ~state.status)
    failed = (state.status != 0) | (bits != 0)
    out = _frozen(failed, state, new)
    fail_step = jnp.where((state.fail_step < 0) & (bits != 0), state.step + 1, state.fail_step)
    return set_fields(out, status=state.status | bits, fail_step=fail_step)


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
        if scene.sort_by_cell:  # reorder the old state too: a failed step falls back to it
            new_nl, (state, mid, rho_half) = nbl.update_sorted(scene, nl, mid.x,
                                                               (state, mid, rho_half))
        else:
            new_nl = nbl.update(scene, nl, mid.x)
        return complete(scene, state, mid, new_nl, params, rho_half), new_nl

    # NOTE: jitted so that eager use (e.g. jax.vmap(step) outside jit) runs as one
    # program: op-by-op vmap of this step segfaults in jaxlib 0.10.2 on CPU.
    # Inside simulate's scan the nested jit is inlined.
    return jax.jit(step)


def read_and_changed(scene: Scene) -> dict:
    """The ``State`` arrays a step reads and changes, each with the rows it changes
    (``n_fluid``: the fluid's; ``None``: all): what a reverse pass must record of every
    step (``rollouts.carry_storage``), besides the scalars (t, step, status, fail_step).

    Every other array the step either keeps as it was (masses, kinds, the walls' positions
    and smoothing lengths: walls are not integrated; the fields of terms the scene has not
    got) or writes without reading it (pressures; the walls' velocities, prescribed, and
    their rates, zero; the rates and fields only the terms a scene has not got read).
    ``drift`` reads v, dv/dt, x and the terms' fields below; ``evaluate_rates`` the
    positions, the densities of the step before (gradient correction, normalised density,
    the thesis's virtual walls: all rows), masses, kinds and h.
    ``tests/test_gradients.py`` checks this for three methods, the rest given stale values.
    """
    nf = scene.n_fluid
    rows = {"x": nf, "v": nf, "dvdt": nf, "rho": None}
    if scene.transport_velocity:
        rows.update(vt=nf, dvtdt=nf)
    if scene.density == "continuity" or scene.smoothing_length == "rate":
        rows["drhodt"] = nf
    if scene.energy:
        rows.update(e=nf, dedt=nf)
    if scene.smoothing_length != "constant":
        rows["h"] = nf
    if scene.xsph:
        rows["v_xsph"] = nf
    return rows


def make_replay(scene: Scene):
    """``replay((state, nl), params, nl_next, status_next) -> (state, nl_next)``: a step
    replayed in a reverse pass that already knows its outcome, for ``jax.vjp``.

    ``nl_next`` is the list the step had built or kept (valid for the new positions) and
    ``status_next`` its output status. The floating leaves of the result are those of
    ``step``'s (the same ``drift`` and ``advance``, frozen where ``status_next`` is set,
    which is ``complete``'s ``failed``); its status is ``status_next`` and its
    ``fail_step`` the input's. What it leaves out has no derivative: the Verlet-list update
    (a rebuild costs 1.6-1.9 steps at nx = 30; the reverse pass holds the list already), the
    checks and the status bits. Not for ``Scene.sort_by_cell`` (a rebuild reorders rows).
    """
    if scene.sort_by_cell:
        raise ValueError("make_replay: scene.sort_by_cell must be False (a rebuild reorders "
                         "the rows the reverse pass would replay), got True")

    def replay(carry, params: Params, nl_next, status_next):
        state, _ = carry
        mid, rho_half = drift(scene, state, params)
        out = _frozen(status_next != 0, state, advance(scene, mid, nl_next, params, rho_half))
        return set_fields(out, status=status_next, fail_step=state.fail_step), nl_next

    return replay


def set_fields(state: State, **kw) -> State:
    """``state`` with the named fields replaced (``eqx.tree_at``)."""
    names = tuple(kw)
    return eqx.tree_at(lambda s: tuple(getattr(s, k) for k in names), state,
                       tuple(kw[k] for k in names))
