"""Rollouts: the pure, differentiable ``simulate`` (one ``lax.scan``) and ``relax``.

``simulate`` is jit-able, differentiable and vmappable in ``Params``; it builds the
neighbour list from the state, scans ``n_steps`` steps and returns the final
state and (optionally) frames every ``save_every`` steps. Run-time problems are
reported in ``State.status`` / ``State.fail_step`` and the state is frozen at the
last good step; nothing is raised inside the scan.

The host loop around it (chunks, progress, reallocation, blow-up and steady-state
stops, streaming output) is ``sph_jax.driver``; buffer sizing for a direct
``simulate`` is ``engine.capacity.fit_capacity``.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..physics.corrections import smoothing_length_from_density
from . import neighbours as nbl
from .core import Params, Scene, State
from .rates import evaluate_rates
from .step import make_replay, make_step, param_bits, read_and_changed, set_fields
from .validation import check_rollout

__all__ = ["simulate", "initialise", "initialised", "advance_chunk", "relax", "scan_steps",
           "steps_up_to", "nested_scan_steps", "adjoint_scan_steps", "carry_storage",
           "CarryStorage", "FULL_CARRY", "CHECKPOINTS", "ADJOINT_LIST_BYTES"]


def initialise(scene: Scene, state: State, params: Params):
    """Build the neighbour list and evaluate densities and rates at ``state``.

    A variable smoothing length starts from ``Params.h`` (thesis 5.2) or from
    the initial density (5.1); walls keep ``Params.h``. Coincident particles and
    invalid parameters set their ``Status`` bits here, with ``fail_step`` the
    state's own step.
    """
    nf = scene.n_fluid
    if scene.smoothing_length != "constant":
        h = jnp.full_like(state.rho, params.h)
        if scene.smoothing_length == "density":
            h = h.at[:nf].set(smoothing_length_from_density(params.h, params.rho0,
                                                            state.rho[:nf], scene.dim))
        state = eqx.tree_at(lambda s: s.h, state, h)
    nl = nbl.build(scene, state.x)
    out = evaluate_rates(scene, state, nl, params, state.rho[:nf], kick=0.0)
    # what is wrong from the start (coincident particles, invalid parameters) fails at the
    # state's own step: the first step then keeps it frozen
    bits = (out.status & ~state.status) | param_bits(scene, params)
    fail_step = jnp.where((state.fail_step < 0) & (bits != 0), state.step, state.fail_step)
    return eqx.tree_at(lambda s: (s.status, s.fail_step), out,
                       (state.status | bits, fail_step)), nl


def simulate(scene: Scene, state: State, params: Params, n_steps: int, *,
             save_every: int | None = None, save_fn: Callable | None = None,
             checkpoint: bool = False, fresh: bool = True):
    """Advance ``state`` by ``n_steps`` steps.

    Concrete inputs are checked first (``validation.check_rollout``: a ``ValueError``
    naming the argument, its value and the valid range, also for a ``Params`` changed
    with ``eqx.tree_at``, which skips ``Params.__check_init__``). Traced inputs (under
    ``jit``, ``grad``, ``vmap``) cannot be: an invalid one sets a ``Status`` bit and
    freezes the state (``State.status``; look at it, or wrap the objective in
    ``analysis.gradients.checked``).

    Args:
      scene: static scene (hashable; a change recompiles).
      state: initial ``State``.
      params: traced ``Params`` (differentiate / vmap here).
      n_steps: number of steps (static).
      save_every: save a frame every this many steps (``n_steps`` must be a
        multiple); ``None`` saves nothing.
      save_fn: ``f(state) -> pytree`` stored per frame (default: the whole state).
      checkpoint: memory of reverse mode. ``False`` / ``None``: store every step's
        residuals (memory O(n_steps x step), ~11 MB a step at nx = 30, and on XLA:CPU
        the slowest: 19x a forward run over 200 steps there); ``True`` / ``"step"``:
        ``jax.checkpoint`` on the step (stores one carry per step, recomputes the
        step's internals); ``"nested"``: additionally a two-level scan of
        ~sqrt(n_steps) checkpointed chunks (stores ~2 sqrt(n_steps) carries,
        about one more forward pass of work); ``"adjoint"``: ``adjoint_scan_steps``, the
        reverse pass written out, storing of each step the rows it reads and changes
        and the lists it built in a ring (``carry_storage``), each step replayed
        without its list update and checks: the work of ``"step"`` less what has no
        derivative (0.84x the time of the reverse pass before the replay, 2026-12-23) in
        about the memory of ``"nested"`` (2000 steps at nx = 30: 1.4 GB; ``"step"``
        2.3 GB), reverse mode only. Forward mode (``jax.jvp``) needs none of them. Frames
        (``save_every``) use the per-step choice only (``"adjoint"`` is then ``"step"``).
      fresh: re-evaluate densities and rates at the start (needed when ``state``
        was made by hand or ``params`` changed); keep True unless continuing.

    Returns:
      ``(final_state, frames)``; ``frames`` is ``None`` or the stacked ``save_fn``
      outputs with a leading axis of ``n_steps // save_every``.
    """
    if checkpoint not in CHECKPOINTS:
        raise ValueError(f"checkpoint must be one of {CHECKPOINTS}, got checkpoint={checkpoint!r}")
    check_rollout(scene, state, params, n_steps, save_every)
    return _simulate(scene, state, params, n_steps, save_every=save_every, save_fn=save_fn,
                     checkpoint=checkpoint, fresh=fresh)


@functools.partial(jax.jit, static_argnames=("scene", "n_steps", "save_every", "save_fn",
                                             "checkpoint", "fresh"))
def _simulate(scene, state, params, n_steps, *, save_every, save_fn, checkpoint, fresh):
    step = make_step(scene)
    adjoint = checkpoint == "adjoint" and save_every is None
    if checkpoint and not adjoint:  # the adjoint's VJPs recompute one step each
        step = jax.checkpoint(step)
    if fresh:
        carry = initialise(scene, state, params)
    else:
        carry = (state, nbl.build(scene, state.x))

    if adjoint:
        (final, _), _ = adjoint_scan_steps(step, carry, params, n_steps,
                                           carry_storage(scene, n_steps))
        return final, None
    if checkpoint == "nested" and save_every is None:
        (final, _), _ = nested_scan_steps(lambda c: step(c, params), carry, n_steps)
        return final, None
    (final, _), frames = scan_steps(lambda c: step(c, params), carry, n_steps,
                                    save_every, save_fn)
    return final, frames


CHECKPOINTS = (False, True, None, "step", "nested", "adjoint")


@functools.partial(jax.jit, static_argnames=("scene",))
def initialised(scene: Scene, state: State, params: Params) -> State:
    """``initialise``'s state, compiled on its own: what the driver starts a run from, so that
    its chunks (``advance_chunk``) are one program whether they start a run or continue one."""
    return initialise(scene, state, params)[0]


def advance_chunk(scene: Scene, state: State, params: Params, n, *, length: int,
                  save_every: int | None = None, save_fn: Callable | None = None):
    """``n`` steps (0 <= n <= ``length``; traced) from a state whose rates are current
    (``initialised``, or the end of a chunk), compiled once per ``length``: a driver's chunks,
    its shorter last one included, run one program (``simulate`` compiles one per step count).
    Forward only: the trip count is dynamic, so there is no reverse mode.

    Frames (``save_every`` divides ``length``): ``length // save_every`` of them, the first
    ``n // save_every`` those of the steps run, the rest the final state again.
    Returns ``(final_state, frames or None)``.
    """
    check_rollout(scene, state, params, length, save_every)
    if isinstance(n, (int, np.integer)) and not 0 <= n <= length:
        raise ValueError(f"n must be in [0, length = {length}], got n={n}")
    return _advance_chunk(scene, state, params, jnp.asarray(n, jnp.int32), length=length,
                          save_every=save_every, save_fn=save_fn)


@functools.partial(jax.jit, static_argnames=("scene", "length", "save_every", "save_fn"))
def _advance_chunk(scene, state, params, n, *, length, save_every, save_fn):
    step = make_step(scene)
    (final, _), frames = steps_up_to(lambda c: step(c, params),
                                     (state, nbl.build(scene, state.x)), n, length, save_every,
                                     save_fn)
    return final, frames


def steps_up_to(step, carry, n, length: int, save_every: int | None = None, save_fn=None):
    """``carry = step(carry)`` ``n`` times (traced, 0 <= n <= ``length``): one program for
    every ``n``, forward only (a dynamic trip count). With ``save_every`` (dividing
    ``length``), ``length // save_every`` frames of ``save_fn(carry[0])``, those past
    ``n // save_every`` the final one again. Returns ``(final_carry, frames or None)``."""
    def body(_, c):
        return step(c)

    if save_every is None:
        return jax.lax.fori_loop(0, n, body, carry), None
    fn = save_fn if save_fn is not None else (lambda s: s)

    def frame(c, f):
        c = jax.lax.fori_loop(0, jnp.clip(n - f * save_every, 0, save_every), body, c)
        return c, fn(c[0])

    return jax.lax.scan(frame, carry, jnp.arange(length // save_every))


class CarryStorage(NamedTuple):
    """What ``adjoint_scan_steps`` stores of each step's carry, and how it gets it back:
    ``store(carry) -> stored``; ``load(stored, cache, kept) -> (carry, cache)``, run from the
    last step to the first; ``start(final_carry, kept) -> cache``; ``kept``: what ``keep``
    gathered over the forward pass (by default nothing: ``None``). ``replay``: ``None`` (the
    reverse pass differentiates ``step`` itself), or ``replay(carry, params, cache) -> carry``, the
    step as the reverse pass may differentiate it given ``cache`` from the step after: the
    same floating outputs as ``step``, at less cost."""

    store: Callable
    load: Callable
    start: Callable
    replay: Callable | None = None
    keep: Callable = lambda kept, carry: kept  # -> kept: a buffer the forward pass fills
    kept: Callable = lambda carry: None  # first carry -> what keep starts from; start and
    #   load get what it ends with (carry_storage's: the first state and the lists' ring)


FULL_CARRY = CarryStorage(store=lambda c: c, load=lambda s, cache, kept: (s, cache),
                          start=lambda final, kept: None)

# The bytes of neighbour lists the adjoint keeps from its forward pass (``carry_storage``):
# 2**26 holds 264 of the 275 lists of 2000 steps at nx = 30 (1444 x 88 int16 slots each),
# 0.6x what the 2000 steps' records take (106 MB)
ADJOINT_LIST_BYTES = 2**26


def carry_storage(scene: Scene, n_steps: int | None = None, *,
                  list_bytes: int = ADJOINT_LIST_BYTES) -> CarryStorage:
    """``CarryStorage`` of a ``(State, NeighbourList)`` carry that records of each step only
    the rows of the arrays the step reads and changes (``step.read_and_changed``: the
    fluid's positions, velocities and rates, every density) and its list's ``x_ref``; the
    rest (wall rows, masses, kinds, the fields of terms the scene has not got, and the
    neighbour indices: K = 65 to 91 slots a particle) the step keeps or overwrites unread,
    so the reverse pass takes it from the first carry (53 against 127 kB a step at nx = 30).

    The forward pass keeps the lists it built in a ring of ``list_bytes`` (int16 indices
    where N < 2**15; lists for at most ``n_steps + 1`` builds): the reverse pass reads a
    list back where the ring still holds it and otherwise rebuilds it from the stored
    ``x_ref``, as ``neighbours.build`` of its own ``x_ref`` is what a Verlet list is (the
    same function of the same positions: the same list up to a pair at the cut-off, which
    the Verlet skin keeps beyond the kernel's support). A build costs about two force
    evaluations (nx = 30), and one step in seven rebuilds. The reverse pass carries the list
    it is at and the next step's status, with which each step is replayed
    (``step.make_replay``: no list update, no checks) rather than differentiated whole: the
    rebuild inside the step would otherwise run again. Scenes that reorder their rows at a
    build (``Scene.sort_by_cell``) store the whole carry.
    """
    if scene.sort_by_cell:
        return FULL_CARRY
    replay_step = make_replay(scene)
    rows = read_and_changed(scene)
    k = scene.neighbour_capacity
    dtype = jnp.int16 if scene.n < 2**15 - 1 else jnp.int32
    ring = max(0, list_bytes // (scene.n * k * np.dtype(dtype).itemsize))
    if n_steps is not None:
        ring = min(ring, n_steps + 1)

    if ring:  # the lists the forward pass built, ring slot n_builds % ring
        def empty():
            return jnp.zeros((ring, scene.n, k), dtype)

        def write(lists, nl):
            return jax.lax.dynamic_update_index_in_dim(lists, nl.idx.astype(dtype),
                                                       nl.n_builds % ring, 0)

        def read(lists, n_builds, last, x_ref):  # in the ring unless a later list took its slot
            return jax.lax.cond(
                n_builds > last - ring,
                lambda: jax.lax.dynamic_index_in_dim(lists, n_builds % ring, 0,
                                                     keepdims=False).astype(jnp.int32),
                lambda: nbl.build(scene, x_ref).idx)
    else:  # no room for one list: every list is rebuilt
        def empty():
            return None

        def write(lists, nl):
            return lists

        def read(lists, n_builds, last, x_ref):
            return nbl.build(scene, x_ref).idx

    def store(c):
        state, nl = c
        return _record(state, rows), (nl.x_ref, nl.status, nl.n_builds)

    def kept(c):  # the first state, and the lists
        return c[0], empty()

    def keep(kept, c):
        return kept[0], write(kept[1], c[1])

    def start(final, kept):
        return final[1], final[0].status, final[1].n_builds

    def load(stored, cache, kept):
        nl, _, last = cache
        first, lists = kept
        record, (x_ref, status, n_builds) = stored
        idx = jax.lax.cond(n_builds != nl.n_builds,
                           lambda: read(lists, n_builds, last, x_ref), lambda: nl.idx)
        nl = nbl.NeighbourList(idx=idx, x_ref=x_ref, status=status, n_builds=n_builds)
        state = _restored(record, first)
        return (state, nl), (nl, state.status, last)

    def replay(c, params, cache):
        nl_next, status_next, _ = cache
        return replay_step(c, params, nl_next, status_next)

    return CarryStorage(store=store, load=load, start=start, replay=replay, keep=keep,
                        kept=kept)


def _record(state: State, rows: dict) -> dict:
    """What ``carry_storage`` records of ``state``: its scalars, and the leading ``rows[name]``
    rows (``None``: all) of each array named in ``rows``."""
    out = {}
    for f in dataclasses.fields(state):
        a = getattr(state, f.name)
        if a.ndim == 0 or f.name in rows:
            out[f.name] = a if a.ndim == 0 or rows[f.name] is None else a[:rows[f.name]]
    return out


def _restored(record: dict, first: State) -> State:
    """``first`` with the rows ``_record`` recorded put back."""
    return set_fields(first, **{
        name: part if part.shape == getattr(first, name).shape
        else jnp.concatenate([part, getattr(first, name)[part.shape[0]:]])
        for name, part in record.items()})


def _inexact(x) -> bool:
    return jnp.issubdtype(jnp.result_type(x), jnp.inexact)


def _float_part(ct, like):
    """The cotangent leaves of ``ct`` whose primal leaves in ``like`` are floating (a list)."""
    return [c for c, x in zip(jax.tree_util.tree_leaves(ct), jax.tree_util.tree_leaves(like))
            if _inexact(x)]


def _full_cotangent(floats, like):
    """``floats`` (``_float_part``) back into the structure of ``like``, float0 zeros for its
    integer leaves."""
    leaves, tree = jax.tree_util.tree_flatten(like)
    it = iter(floats)
    return tree.unflatten([next(it) if _inexact(x) else np.zeros(np.shape(x), jax.dtypes.float0)
                           for x in leaves])


@functools.partial(jax.custom_vjp, nondiff_argnums=(0, 3, 4))
def adjoint_scan_steps(step, carry, params, n_steps: int, storage=FULL_CARRY):
    """``carry = step(carry, params)`` ``n_steps`` times, with a hand-written reverse pass.

    The forward scan stores every step's input carry (``storage``, a ``CarryStorage``: all
    of it, or ``carry_storage(scene)``'s less); the backward scan runs, from the last step to the
    first, one ``jax.vjp`` of ``step`` (or of ``storage.replay``, which skips what has no
    derivative) at its stored carry: the step recomputed and transposed, the work of
    ``jax.checkpoint`` on the step; what it gains is what it need not store (2026-12-21,
    nx = 30, ``examples/gradient_cost.py``: 5.7x the forward time against 6.1x for
    ``"step"``, at 1.32 GB against 2.3 GB over 2000 steps) and recompute. Reverse mode
    only (a ``custom_vjp``: no ``jax.jvp``).
    Returns ``(final_carry, None)``.
    """
    return jax.lax.scan(lambda c, _: (step(c, params), None), carry, None, length=n_steps)[0], None


def _adjoint_fwd(step, carry, params, n_steps, storage):
    def body(ck, _):
        c, kept = ck
        return (step(c, params), storage.keep(kept, c)), storage.store(c)

    (final, kept), stored = jax.lax.scan(body, (carry, storage.kept(carry)), None,
                                         length=n_steps)
    return (final, None), (stored, kept, params, final)


def _adjoint_bwd(step, n_steps, storage, res, ct):
    stored, kept, params, final = res
    ct_final, _ = ct

    def back(acc, s):
        ct_c, ct_p, after = acc
        c_in, cache = storage.load(s, after, kept)
        f = step if storage.replay is None else functools.partial(storage.replay, cache=after)
        out, vjp = jax.vjp(f, c_in, params)
        g_c, g_p = vjp(_full_cotangent(ct_c, out))
        return (_float_part(g_c, c_in), jax.tree_util.tree_map(jnp.add, ct_p, g_p), cache), None

    zero_p = jax.tree_util.tree_map(jnp.zeros_like, params)
    (ct_c, ct_p, _), _ = jax.lax.scan(
        back, (_float_part(ct_final, final), zero_p, storage.start(final, kept)), stored,
        reverse=True)
    return _full_cotangent(ct_c, final), ct_p


adjoint_scan_steps.defvjp(_adjoint_fwd, _adjoint_bwd)


def nested_scan_steps(step, carry, n_steps: int):
    """``carry = step(carry)`` ``n_steps`` times as ~sqrt(n) checkpointed chunks.

    Reverse mode stores the carry at each chunk boundary and recomputes one
    chunk at a time (two-level checkpointing, Griewank & Walther 2000 ch. 12):
    memory ~ (n / k + k) carries for chunks of k = ceil(sqrt(n)) steps.
    Returns ``(final_carry, None)``.
    """
    k = max(1, int(math.ceil(math.sqrt(n_steps))))
    n_outer, rest = divmod(n_steps, k)

    def body(c, _):
        return step(c), None

    @jax.checkpoint
    def chunk(c):
        return jax.lax.scan(body, c, None, length=k)[0]

    carry, _ = jax.lax.scan(lambda c, _: (chunk(c), None), carry, None, length=n_outer)
    if rest:
        carry, _ = jax.lax.scan(body, carry, None, length=rest)
    return carry, None


def scan_steps(step, carry, n_steps: int, save_every: int | None, save_fn=None):
    """``lax.scan`` of ``carry = step(carry)`` over ``n_steps`` steps.

    With ``save_every``, an outer scan stores ``save_fn(carry[0])`` (default: the
    state itself) every ``save_every`` steps (jax-cfd's ``trajectory`` of
    ``repeated``). Returns ``(final_carry, frames or None)``.
    """
    def body(c, _):
        return step(c), None

    if save_every is None:
        final, _ = jax.lax.scan(body, carry, None, length=n_steps)
        return final, None
    if save_every < 1 or n_steps % save_every:
        raise ValueError(
            f"save_every must divide n_steps, got save_every={save_every}, n_steps={n_steps}"
        )
    fn = save_fn if save_fn is not None else (lambda s: s)

    def outer(c, _):
        c, _ = jax.lax.scan(body, c, None, length=save_every)
        return c, fn(c[0])

    return jax.lax.scan(outer, carry, None, length=n_steps // save_every)


def relax(scene: Scene, state: State, params: Params, n_steps: int) -> State:
    """Relax fluid positions towards a uniform, isotropic distribution.

    Runs the step with the fluid velocity reset to zero after every step
    (a damped, first-order descent driven by the pressure and background-
    pressure forces of the transport-velocity formulation). A perfect lattice
    is a poor start for strongly straining flows: a uniformly strained lattice
    feels no background-pressure correction (sum_j grad W_ij = 0 by symmetry)
    and eventually buckles. Returns the relaxed state with zero fluid velocity.
    Concrete inputs are checked as in ``simulate``.
    """
    check_rollout(scene, state, params, n_steps)
    return _relax(scene, state, params, n_steps)


@functools.partial(jax.jit, static_argnames=("scene", "n_steps"))
def _relax(scene, state, params, n_steps):
    nf = scene.n_fluid
    step = make_step(scene)

    def still(s):
        z = s.v.at[:nf].set(0.0)  # keep the rates: they drive the next shift
        return eqx.tree_at(lambda q: (q.v, q.vt), s, (z, z))

    def damped(c):
        s, nl = step(c, params)
        return still(s), nl

    (final, _), _ = scan_steps(damped, initialise(scene, still(state), params), n_steps, None)
    return eqx.tree_at(lambda q: (q.t, q.step), final,
                       (jnp.zeros_like(final.t), jnp.zeros_like(final.step)))
