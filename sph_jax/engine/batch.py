"""Batched parameter sweeps: many ``Params`` in one compiled run, sharded over devices.

``sweep`` is ``simulate`` vmapped over a batch of ``Params`` (any leaf may differ:
nu or lid speed for Re, c0, h, dt, ...). Every member keeps its own dt and its
own ``status``: a member that blows up is frozen at its last good step and the
others go on. The neighbour lists are per member and so is the Verlet rebuild
decision: when some member needs a new list, a ``lax.map`` over the members
builds only those that need one, so each member follows the rebuild schedule
of its own separate run. Under plain ``vmap`` the rebuild ``cond`` would become
a ``select`` and every member would rebuild every step (3.3x slower at
nx = 30); rebuilding all members whenever one needed it cost 10-25 %.

With ``mesh``, the batch axis is split over the mesh's devices (``jax.shard_map``).
The host loop around it (per-member end times, steady-state stops, failure
messages, reallocation) is ``sph_jax.driver.run_sweep``.
"""

from __future__ import annotations

import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, PartitionSpec

from . import neighbours as nbl
from .core import Params, Scene, State
from .rollouts import initialise, scan_steps, steps_up_to
from .step import complete, drift, make_step
from .validation import check_batch, check_params, check_state, check_steps

__all__ = ["batch_params", "stack_params", "batch_size", "sweep", "default_mode", "MODES"]


def batch_params(params: Params, **values) -> Params:
    """A batch of ``Params``: ``params`` broadcast, with the given leaves varying.

    ``batch_params(p, nu=[1.0, 0.1, 0.01])`` gives 3 members that differ in nu.
    All given arrays must have the same length B.
    """
    sizes = {len(np.atleast_1d(v)) for v in values.values()}
    if len(sizes) != 1:
        raise ValueError(f"batched leaves must have one common length, got {sorted(sizes)}")
    (b,) = sizes
    out = jax.tree_util.tree_map(lambda a: jnp.broadcast_to(a, (b,) + a.shape), params)
    for name, v in values.items():
        if not hasattr(params, name):
            raise ValueError(f"Params has no field {name!r}")
        leaf = getattr(params, name)
        arr = jnp.asarray(v, leaf.dtype).reshape((b,) + leaf.shape)
        out = _replace(out, name, arr)
    return out


def stack_params(members) -> Params:
    """Stack a list of ``Params`` into a batch (leading axis)."""
    return jax.tree_util.tree_map(lambda *a: jnp.stack(a), *members)


def batch_size(params_batch: Params) -> int:
    return int(params_batch.h.shape[0])


def _replace(params, name, value):
    return eqx.tree_at(lambda p: getattr(p, name), params, value)


def _batched_step(scene: Scene):
    """One step for a batch; one rebuild decision for all members."""
    v_drift = jax.vmap(lambda s, p: drift(scene, s, p))
    v_need = jax.vmap(lambda nl, x: nbl.needs_rebuild(scene, nl, x))
    v_complete = jax.vmap(lambda s, m, nl, p, r: complete(scene, s, m, nl, p, r))

    def step(carry, params, active):
        states, nls = carry
        mids, rho_half = v_drift(states, params)
        need = v_need(nls, mids.x) & active

        def rebuild():  # member by member, building only the lists that need it
            def one(args):
                nl, x, n = args
                return jax.lax.cond(n, lambda: nbl.build(scene, x, nl.n_builds), lambda: nl)

            return jax.lax.map(one, (nls, mids.x, need))

        def rebuild_sorted():  # the same, and each rebuilt member's fluid sorted by cell
            def one(args):
                nl, trees, n = args
                return jax.lax.cond(n, lambda: nbl.build_sorted(scene, nl, trees[1].x, trees),
                                    lambda: (nl, trees))

            return jax.lax.map(one, (nls, (states, mids, rho_half), need))

        if scene.sort_by_cell:  # the old states too: a failed step falls back to them
            nls, (states, mids, rho_half) = jax.lax.cond(
                jnp.any(need), rebuild_sorted, lambda: (nls, (states, mids, rho_half)))
        else:
            nls = jax.lax.cond(jnp.any(need), rebuild, lambda: nls)
        out = v_complete(states, mids, nls, params, rho_half)
        out = jax.tree_util.tree_map(
            lambda a, b: jnp.where(active.reshape((-1,) + (1,) * (a.ndim - 1)), a, b), out, states)
        return out, nls

    return step


MODES = ("map", "vmap")


def _local_sweep(scene, states, params_batch, active, steps, *, n_steps, save_every, save_fn,
                 fresh, mode):
    """The sweep of the members held by one device (states already batched); member ``b``
    runs ``steps[b]`` of the ``n_steps`` steps."""
    if mode == "map":
        step = make_step(scene)

        def member(args):
            state, params, on, n = args
            carry = initialise(scene, state, params) if fresh else \
                (state, nbl.build(scene, state.x))
            n = jnp.where(on, n, 0)  # dynamic trip count: an inactive member costs nothing
            (final, _), frames = steps_up_to(lambda c: step(c, params), carry, n, n_steps,
                                             save_every, save_fn)
            final = jax.tree_util.tree_map(lambda a, b: jnp.where(on, a, b), final, state)
            return final, frames

        final, frames = jax.lax.map(member, (states, params_batch, active, steps))
        if frames is not None:  # (B, n_frames, ...) -> (n_frames, B, ...)
            frames = jax.tree_util.tree_map(lambda a: jnp.swapaxes(a, 0, 1), frames)
        return final, frames

    if fresh:
        carry = jax.vmap(lambda s, p: initialise(scene, s, p))(states, params_batch)
    else:
        carry = (states, jax.vmap(lambda x: nbl.build(scene, x))(states.x))
    step = _batched_step(scene)

    def counted(c):  # the step count rides with the lists: c[0] stays the states for frames
        st, (nls, i) = c
        st, nls = step((st, nls), params_batch, active & (i < steps))
        return st, (nls, i + 1)

    (final, _), frames = scan_steps(counted, (carry[0], (carry[1], jnp.int32(0))), n_steps,
                                    save_every, save_fn)
    return final, frames


def default_mode() -> str:
    """"map" on CPU (no gain from vectorising, bit-exact), "vmap" elsewhere."""
    return "map" if jax.default_backend() == "cpu" else "vmap"



def sweep(scene: Scene, state: State, params_batch: Params, n_steps: int, *,
          save_every: int | None = None, save_fn=None, active=None, steps=None,
          fresh: bool = True,
          mode: str | None = None, mesh: Mesh | None = None):
    """Advance a batch of members by ``n_steps`` steps (each with its own dt).

    Args:
      scene: static scene shared by all members.
      state: one ``State`` (shared start) or a batch of them (leading axis B).
      params_batch: ``Params`` with a leading batch axis B on every leaf
        (``batch_params`` builds one).
      active: optional ``(B,)`` bool; inactive members are not advanced.
      steps: optional ``(B,)`` ints in [0, n_steps]: member ``b`` stops after ``steps[b]``
        steps (default all ``n_steps``), so that members with different end times share one
        program (frames past a member's last one repeat its final state).
      mode: ``"vmap"`` advances the members in lock step, vectorised (what an
        accelerator needs: one 50 x 50 cavity leaves a GPU idle); ``"map"`` runs
        them one after another inside the same compiled program, bit for bit
        as their separate runs; a finished (inactive) member costs nothing, but
        its loop has a dynamic length, so "map" is forward-only (reverse-mode
        gradients through a sweep need "vmap"). float32 vmap results differ from separate runs
        by round-off (XLA fuses batched ops differently) that SPH's chaotic
        particle dynamics amplifies: 2e-7 after 1 step, 2e-5 after 100, like a
        1-ulp perturbation of a single run. ``None`` (default): "map" on CPU,
        where both cost the same as separate runs (+-10 % timing noise), and
        "vmap" on accelerators.
      mesh: a 1-D ``Mesh`` with axis "batch": members are split over its devices
        with ``jax.shard_map`` (B must be a multiple of the device count).
      save_every, save_fn, fresh: as in ``simulate``.

    Concrete inputs are checked as in ``simulate`` (``ValueError``: every member's
    parameters, a batch axis on every ``Params`` leaf, the step counts); a traced invalid
    member sets its own ``Status`` bit and is frozen while the others go on.

    Returns:
      ``(final_states, frames)`` with a leading batch axis (frames: ``(n_frames, B, ...)``).
    """
    mode = default_mode() if mode is None else mode
    if mode not in MODES:
        raise ValueError(f"mode must be one of {list(MODES)} or None, got mode={mode!r}")
    check_steps(n_steps, save_every)
    b = check_batch(params_batch, state)
    if state.x.ndim == 2:
        check_state(scene, state, margin=scene.escape_margin)
    check_params(params_batch)  # concrete leaves: every member
    if active is not None and np.shape(active) != (b,):
        raise ValueError(f"active must have shape ({b},), got shape {np.shape(active)}")
    if steps is not None:
        s = np.asarray(steps)
        if s.shape != (b,) or not np.issubdtype(s.dtype, np.integer) or np.any(s < 0) \
                or np.any(s > n_steps):
            raise ValueError(f"steps must be ({b},) ints in [0, n_steps = {n_steps}], got "
                             f"steps={steps!r}")
    return _sweep(scene, state, params_batch, n_steps, save_every=save_every, save_fn=save_fn,
                  active=active, steps=steps, fresh=fresh, mode=mode, mesh=mesh)


@functools.partial(jax.jit, static_argnames=("scene", "n_steps", "save_every", "save_fn",
                                             "fresh", "mode", "mesh"))
def _sweep(scene, state, params_batch, n_steps, *, save_every, save_fn, active, steps, fresh,
           mode, mesh):
    b = batch_size(params_batch)
    if state.x.ndim == 2:
        state = jax.tree_util.tree_map(lambda a: jnp.broadcast_to(a, (b,) + a.shape), state)
    active = jnp.ones((b,), bool) if active is None else jnp.asarray(active, bool)
    steps = jnp.full((b,), n_steps, jnp.int32) if steps is None else \
        jnp.asarray(steps, jnp.int32)
    local = functools.partial(_local_sweep, scene, n_steps=n_steps, save_every=save_every,
                              save_fn=save_fn, fresh=fresh, mode=mode)
    if mesh is None or mesh.size == 1:
        return local(state, params_batch, active, steps)
    if b % mesh.size:
        raise ValueError(f"batch size {b} must be a multiple of the {mesh.size} devices")
    spec = PartitionSpec("batch")
    frame_spec = None if save_every is None else PartitionSpec(None, "batch")
    sharded = jax.shard_map(local, mesh=mesh, in_specs=(spec, spec, spec, spec),
                            out_specs=(spec, frame_spec), check_vma=False)
    return sharded(state, params_batch, active, steps)
