"""Rollouts: the pure ``simulate`` (one ``lax.scan``) and the host driver ``run``.

``simulate`` is jit-able, differentiable and vmappable in ``Params``; it builds the
neighbour list from the state, scans ``n_steps`` steps and returns the final
state and (optionally) frames every ``save_every`` steps. Run-time problems are
reported in ``State.status`` / ``State.fail_step`` and the state is frozen at the
last good step; nothing is raised inside the scan.

``run`` is the host loop users call for long runs: it runs ``simulate`` in chunks
with a progress bar, reallocates the neighbour buffers and reruns a chunk on
overflow, stops with a message naming the step and cause on blow-up, keeps the
frames saved so far, and optionally stops at steady state.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from . import neighbours as nbl
from .core import Params, Scene, State, Status, describe_status
from .corrections import smoothing_length_from_density
from .step import evaluate_rates, make_step
from .validation import check_inputs, check_time_step

__all__ = ["simulate", "fit_capacity", "initialise", "relax", "run", "RunResult", "kinetic_energy",
           "SimulationError"]


class SimulationError(RuntimeError):
    """Raised by ``run(..., throw=True)`` when a run fails; carries the partial result."""

    def __init__(self, message, result):
        super().__init__(message)
        self.result = result


def kinetic_energy(scene: Scene, state: State):
    """Kinetic energy of the fluid, 0.5 sum m |v|^2 [J] (per unit depth in 2-D)."""
    nf = scene.n_fluid
    return 0.5 * jnp.sum(state.m[:nf] * jnp.sum(state.v[:nf] ** 2, axis=-1))


def initialise(scene: Scene, state: State, params: Params):
    """Build the neighbour list and evaluate densities and rates at ``state``.

    A variable smoothing length starts from ``Params.h`` (thesis 5.2) or from
    the initial density (5.1); walls keep ``Params.h``.
    """
    nf = scene.n_fluid
    if scene.smoothing_length != "constant":
        h = jnp.full_like(state.rho, params.h)
        if scene.smoothing_length == "density":
            h = h.at[:nf].set(smoothing_length_from_density(params.h, params.rho0,
                                                            state.rho[:nf], scene.dim))
        state = eqx.tree_at(lambda s: s.h, state, h)
    nl = nbl.build(scene, state.x)
    return evaluate_rates(scene, state, nl, params, state.rho[:nf], kick=0.0), nl


@functools.partial(jax.jit, static_argnames=("scene", "n_steps", "save_every", "save_fn",
                                             "checkpoint", "fresh"))
def simulate(scene: Scene, state: State, params: Params, n_steps: int, *,
             save_every: int | None = None, save_fn: Callable | None = None,
             checkpoint: bool = False, fresh: bool = True):
    """Advance ``state`` by ``n_steps`` steps.

    Args:
      scene: static scene (hashable; a change recompiles).
      state: initial ``State``.
      params: traced ``Params`` (differentiate / vmap here).
      n_steps: number of steps (static).
      save_every: save a frame every this many steps (``n_steps`` must be a
        multiple); ``None`` saves nothing.
      save_fn: ``f(state) -> pytree`` stored per frame (default: the whole state).
      checkpoint: memory of reverse mode. ``False`` / ``None``: store every step's
        residuals (fastest, memory O(n_steps x step)); ``True`` / ``"step"``:
        ``jax.checkpoint`` on the step (stores one carry per step, recomputes the
        step's internals); ``"nested"``: additionally a two-level scan of
        ~sqrt(n_steps) checkpointed chunks (stores ~2 sqrt(n_steps) carries,
        about one more forward pass of work). Forward mode (``jax.jvp``) needs
        none of them. Frames (``save_every``) use the per-step choice only.
      fresh: re-evaluate densities and rates at the start (needed when ``state``
        was made by hand or ``params`` changed); keep True unless continuing.

    Returns:
      ``(final_state, frames)``; ``frames`` is ``None`` or the stacked ``save_fn``
      outputs with a leading axis of ``n_steps // save_every``.
    """
    if checkpoint not in CHECKPOINTS:
        raise ValueError(f"checkpoint must be one of {CHECKPOINTS}, got checkpoint={checkpoint!r}")
    step = make_step(scene)
    if checkpoint:
        step = jax.checkpoint(step)
    if fresh:
        carry = initialise(scene, state, params)
    else:
        carry = (state, nbl.build(scene, state.x))

    if checkpoint == "nested" and save_every is None:
        (final, _), _ = nested_scan_steps(lambda c: step(c, params), carry, n_steps)
        return final, None
    (final, _), frames = scan_steps(lambda c: step(c, params), carry, n_steps,
                                    save_every, save_fn)
    return final, frames


CHECKPOINTS = (False, True, None, "step", "nested")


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


@functools.partial(jax.jit, static_argnames=("scene", "n_steps"))
def relax(scene: Scene, state: State, params: Params, n_steps: int) -> State:
    """Relax fluid positions towards a uniform, isotropic distribution.

    Runs the step with the fluid velocity reset to zero after every step
    (a damped, first-order descent driven by the pressure and background-
    pressure forces of the transport-velocity formulation). A perfect lattice
    is a poor start for strongly straining flows: a uniformly strained lattice
    feels no background-pressure correction (sum_j grad W_ij = 0 by symmetry)
    and eventually buckles. Returns the relaxed state with zero fluid velocity.
    """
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


@dataclasses.dataclass
class RunResult:
    """What ``run`` returns.

    Attributes:
      state: last good state; scene: the scene actually used (capacities may
      have grown); frames: list of saved states (host numpy pytrees);
      times, kinetic_energy: per chunk; n_steps: steps done; steady: whether the
      steady-state criterion was met; failed / message: the cause and step;
      compile_s, run_s: wall time of the first compile and of the run after it.
    """

    state: State
    scene: Scene
    frames: list
    times: list
    kinetic_energy: list
    n_steps: int
    steady: bool
    failed: bool
    message: str
    compile_s: float
    run_s: float
    timed_steps: int = 0
    n_reallocations: int = 0

    @property
    def steps_per_s(self) -> float:
        """Steps per second after compilation (chunks after the first compiled one)."""
        return self.timed_steps / self.run_s if self.run_s > 0 else float("nan")


def run(scene: Scene, state: State, params: Params, *, t_end: float | None = None,
        n_steps: int | None = None, chunk_steps: int = 500, save_every: int | None = None,
        steady_tol: float | None = None, steady_chunks: int = 3, t_min: float = 0.0,
        progress: bool = True, throw: bool = False, on_chunk: Callable | None = None,
        max_reallocations: int = 5) -> RunResult:
    """Host driver: run in chunks of ``chunk_steps`` until ``t_end`` / ``n_steps``.

    Steady state: after each chunk the relative rate of change of the kinetic
    energy between the means of the last ``steady_chunks`` chunks and of the
    ``steady_chunks`` before them, |dE/dt| / E [1/time], is compared with
    ``steady_tol``; below it (and t >= t_min) the run stops.

    Inputs are checked first (``validation.check_inputs``: shapes, particles in
    the box, parameter ranges, h against ``Scene.h_max``, buffers large enough
    for the initial positions; ``ValueError``), and a time step above
    ``stable_dt`` warns (``validation.TimeStepWarning``).

    Frames (every ``save_every`` steps, which must divide ``chunk_steps``; the
    step count is rounded up to a multiple of it) are kept up to a failure.
    On neighbour overflow the scene's capacities grow by 1.5x (on a smoothing
    length past ``h_max``, ``h_max`` grows by 1.25x) and the chunk is rerun from
    its start state (a recompile); any other failure stops the run
    with ``message`` naming the step and the cause (``throw=True`` raises
    ``SimulationError`` carrying the partial result instead).
    """
    if (t_end is None) == (n_steps is None):
        raise ValueError("give exactly one of t_end or n_steps")
    check_inputs(scene, state, params)  # dt > 0 among them
    dt = float(params.dt)
    u_max = max(abs(float(params.lid_velocity)), float(jnp.max(jnp.abs(state.v))))
    check_time_step(scene, params, u_max)
    total = n_steps if n_steps is not None else int(math.ceil(t_end / dt - 1e-9))
    if chunk_steps < 1:
        raise ValueError(f"chunk_steps must be >= 1, got chunk_steps={chunk_steps}")
    if save_every is not None and chunk_steps % save_every:
        raise ValueError(f"save_every={save_every} must divide chunk_steps={chunk_steps}")
    if save_every is not None:  # every chunk, the last included, then saves its frames
        total = int(math.ceil(total / save_every)) * save_every
    bar = _progress(total, progress)
    frames, times, energies = [], [], []
    done, n_realloc = 0, 0
    steady, failed, message = False, False, "completed"
    compile_s, run_s, timed = 0.0, 0.0, 0
    fresh = True
    first = True
    while done < total:
        k = min(chunk_steps, total - done)
        se = save_every
        t0 = time.perf_counter()
        new, fr = simulate(scene, state, params, k, save_every=se, fresh=fresh)
        new = jax.block_until_ready(new)
        elapsed = time.perf_counter() - t0
        if first:
            compile_s, first = elapsed, False
        else:
            run_s += elapsed
            timed += k
        code = int(new.status)
        if code & (Status.NEIGHBOUR_OVERFLOW | Status.CELL_OVERFLOW | Status.SMOOTHING_LENGTH):
            if n_realloc >= max_reallocations:
                failed = True
                message = f"neighbour buffers still overflow after {n_realloc} reallocations"
                break
            scene = _grow(scene, code, state.x)
            n_realloc += 1
            first = True  # a new scene recompiles
            continue  # rerun the chunk from its start state
        if fr is not None:
            keep = np.asarray(fr.status) == 0
            frames.extend(_unstack(jax.device_get(fr), keep))
        if code:
            failed = True
            message = (f"run stopped at step {int(new.fail_step)} "
                       f"(t = {int(new.fail_step) * dt:.6g}): {describe_status(code)}")
            state = new  # frozen at the last good step, status and fail_step set
            break
        state, fresh = new, False
        done += k
        bar.update(k)
        e = float(kinetic_energy(scene, state))
        times.append(float(state.t))
        energies.append(e)
        if on_chunk is not None:
            on_chunk(state)
        if steady_tol is not None:
            rate = _energy_rate(times, energies, steady_chunks)
            if rate is not None and rate < steady_tol and float(state.t) >= t_min:
                steady = True
                message = f"steady state at t = {float(state.t):.6g} (|dE/dt|/E = {rate:.3g})"
                break
    bar.close()
    result = RunResult(state=state, scene=scene, frames=frames, times=times,
                       kinetic_energy=energies, n_steps=int(state.step), steady=steady,
                       failed=failed, message=message, compile_s=compile_s, run_s=run_s,
                       timed_steps=timed, n_reallocations=n_realloc)
    if failed and throw:
        raise SimulationError(message, result)
    return result


def _energy_rate(times, energies, w):
    """|mean E over the last w chunks - mean over the w before| / (mean E * elapsed time).

    Window means make the test insensitive to the chunk-to-chunk noise of SPH.
    """
    if len(energies) < 2 * w:
        return None
    new, old = np.mean(energies[-w:]), np.mean(energies[-2 * w:-w])
    span = np.mean(times[-w:]) - np.mean(times[-2 * w:-w])
    if not new > 0 or not span > 0:
        return None
    return float(abs(new - old) / (new * span))


def fit_capacity(scene: Scene, state: State, params_list, n_steps: int, *,
                 checkpoint=False, max_reallocations: int = 8) -> Scene:
    """Host-side: grow the scene's buffers until ``simulate(..., n_steps)`` does not overflow.

    For differentiating or vmapping ``simulate`` directly (``run`` regrows by
    itself): runs ``n_steps`` forward for each ``Params`` in ``params_list`` (one
    or several, e.g. the ends of a calibration's range) and grows the capacities
    (``_grow``) after an overflow until none is flagged, then adds one more
    neighbour slot of margin for nearby parameters. Raises ``SimulationError``
    on any other failure (naming step and cause).
    """
    if isinstance(params_list, Params):
        params_list = [params_list]
    overflow = Status.NEIGHBOUR_OVERFLOW | Status.CELL_OVERFLOW | Status.SMOOTHING_LENGTH
    for p in params_list:
        check_inputs(scene, state, p, capacity=False)
        for _ in range(max_reallocations + 1):
            final, _ = simulate(scene, state, p, n_steps, checkpoint=checkpoint)
            code = int(final.status)
            if code & ~int(overflow):
                raise SimulationError(f"fit_capacity: {describe_status(code)} at step "
                                      f"{int(final.fail_step)}", final)
            if not code:
                break
            scene = _grow(scene, code, np.asarray(state.x))
        else:
            raise SimulationError(f"fit_capacity: still overflowing after {max_reallocations} "
                                  "reallocations", final)
    return scene.replace(neighbour_capacity=scene.neighbour_capacity + 1)


def _grow(scene: Scene, code: int, x) -> Scene:
    """Larger buffers after an overflow; a smoothing length past ``h_max`` grows
    the grid cut-off by 1.25x and re-sizes the buffers for it at ``x``."""
    if code & Status.SMOOTHING_LENGTH:
        scene = nbl.allocate(scene.replace(h_max=1.25 * scene.h_max), x)
        code &= ~int(Status.SMOOTHING_LENGTH)
    kw = {}
    if code & Status.NEIGHBOUR_OVERFLOW:
        kw["neighbour_capacity"] = int(math.ceil(scene.neighbour_capacity * 1.5)) + 1
    if code & Status.CELL_OVERFLOW:
        kw["cell_capacity"] = int(math.ceil(scene.cell_capacity * 1.5)) + 1
    return scene.replace(**kw)


def _unstack(frames, keep):
    leaves, treedef = jax.tree_util.tree_flatten(frames)
    return [jax.tree_util.tree_unflatten(treedef, [leaf[i] for leaf in leaves])
            for i in range(len(keep)) if keep[i]]


class _NoBar:
    def update(self, k):
        pass

    def close(self):
        pass


def _progress(total, enabled):
    if not enabled:
        return _NoBar()
    try:
        from tqdm.auto import tqdm
    except ImportError:  # pragma: no cover
        return _NoBar()
    return tqdm(total=total, unit="step", mininterval=1.0)
