"""``run`` (one rollout) and ``run_sweep`` (a batch): the host loop ``drive`` with its advance.

Both check their inputs first (``engine.validation``: shapes, particles in the box, parameter
ranges of every member, h against ``Scene.h_max``, buffers large enough for the initial
positions; ``ValueError``), warn when a time step is above ``stable_dt``
(``TimeStepWarning``), then hand the chunks to ``loop.drive``.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from ..engine.batch import batch_size, default_mode, sweep
from ..engine.core import Params, Scene, SimulationError, State
from ..engine.rollouts import advance_chunk, initialised
from ..engine.validation import check_inputs, check_time_step
from .loop import Members, RunInterrupted, drive, steps_for
from .steady import SteadyTest

__all__ = ["run", "RunResult", "run_sweep", "SweepResult", "SimulationError", "RunInterrupted"]


@dataclasses.dataclass
class RunResult:
    """What ``run`` returns.

    Attributes:
      state: last good state; scene: the scene actually used (capacities may
      have grown); frames: list of saved states (host numpy pytrees; with ``keep``
      only those of the last ``keep`` seconds); times, kinetic_energy: per record
      (every saved frame, or every chunk's end when no frame is saved);
      n_steps: steps done; steady: whether the steady-state criterion was met;
      failed / message: the cause and step; compile_s, run_s: wall time of the
      chunks that compiled (the first, and the rerun after each reallocation) and of the
      others; interrupted: stopped by Ctrl-C;
      steady_check: the last steady-state verdict (``steady.Verdict`` as a dict, or None).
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
    interrupted: bool = False
    steady_check: dict | None = None

    @property
    def steps_per_s(self) -> float:
        """Steps per second after compilation (chunks after the first compiled one)."""
        return self.timed_steps / self.run_s if self.run_s > 0 else float("nan")


def _check_chunks(chunk_steps, save_every):
    if chunk_steps < 1:
        raise ValueError(f"chunk_steps must be >= 1, got chunk_steps={chunk_steps}")
    if save_every is not None and (save_every < 1 or chunk_steps % save_every):
        raise ValueError(f"save_every={save_every} must divide chunk_steps={chunk_steps}")


def _steady_test(steady, steady_tol, steady_chunks, t_min, chunk_time):
    """The member's ``SteadyTest``: ``steady`` itself, or the one ``steady_tol`` [1/s] asks
    for: windows of ``steady_chunks`` chunks whose mean energy changes by less than
    ``steady_tol`` times the window (a rate |dE/dt| / E)."""
    if steady is not None:
        return steady if t_min <= steady.t_min else dataclasses.replace(steady, t_min=t_min)
    if steady_tol is None or not np.isfinite(steady_tol):
        return None
    window = steady_chunks * chunk_time
    return SteadyTest(window=window, energy_rtol=float(steady_tol) * window, t_min=t_min)


def _u_max(state, params) -> float:
    return max(float(np.max(np.abs(np.asarray(params.lid_velocity)))),
               float(jnp.max(jnp.abs(state.v))))


def run(scene: Scene, state: State, params: Params, *, t_end: float | None = None,
        n_steps: int | None = None, chunk_steps: int = 500, save_every: int | None = None,
        steady_tol: float | None = None, steady_chunks: int = 3, t_min: float = 0.0,
        steady: SteadyTest | None = None, monitor=None, progress: bool = True,
        throw: bool = False, max_reallocations: int = 5, sink=None,
        keep: float | None = None) -> RunResult:
    """Run ``state`` in chunks of ``chunk_steps`` until ``t_end`` [s] or ``n_steps``.

    Steady state (``driver.steady``): after each chunk, ``steady`` (a ``SteadyTest``)
    compares the mean kinetic energy (and the mean of ``monitor(0, states)``, a profile
    per saved state) over its last two windows; ``steady_tol`` [1/s] is the short form:
    windows of ``steady_chunks`` chunks whose mean energy changes by less than
    ``steady_tol`` x window. No stop before ``t_min``.

    Frames (every ``save_every`` steps, which must divide ``chunk_steps``; the
    step count is rounded up to a multiple of it) are kept up to a failure
    (``keep``: only those of the last ``keep`` seconds) and handed to ``sink``
    (``driver.output``) as they come. On neighbour overflow the buffers grow and
    the chunk is rerun; any other failure stops the run with ``message`` naming
    the step and the cause (``throw=True`` raises ``SimulationError`` carrying
    the result instead). Ctrl-C raises ``RunInterrupted`` with the partial result.
    """
    if (t_end is None) == (n_steps is None):
        raise ValueError("give exactly one of t_end or n_steps")
    check_inputs(scene, state, params)  # dt > 0 among them
    check_time_step(scene, params, _u_max(state, params))
    _check_chunks(chunk_steps, save_every)
    dt = float(params.dt)
    total = n_steps if n_steps is not None else steps_for(t_end, dt, None)
    if save_every is not None:  # every chunk, the last included, then saves its frames
        total = -(-total // save_every) * save_every
    test = _steady_test(steady, steady_tol, steady_chunks, t_min, chunk_steps * dt)
    members = Members(stop_step=np.array([total]), dt=np.array([dt]), steady=[test], real=1,
                      monitor=monitor)

    def advance(sc, states, active, steps, fresh):
        s = jax.tree_util.tree_map(lambda a: a[0], states)
        if fresh:
            s = initialised(sc, s, params)
        new, fr = advance_chunk(sc, s, params, int(steps[0]), length=chunk_steps,
                                save_every=save_every)
        return (jax.tree_util.tree_map(lambda a: a[None], new),
                None if fr is None else jax.tree_util.tree_map(lambda a: a[:, None], fr))

    batched = jax.tree_util.tree_map(lambda a: a[None], state)
    try:
        out = drive(scene, batched, advance, members, chunk_steps=chunk_steps,
                    save_every=save_every, single=True, progress=progress,
                    max_reallocations=max_reallocations, sink=sink, keep=keep)
    except RunInterrupted as exc:
        exc.result = _run_result(exc.result)
        raise
    result = _run_result(out)
    if result.failed and throw:
        raise SimulationError(result.message, result)
    return result


def _run_result(out) -> RunResult:
    state = jax.tree_util.tree_map(lambda a: a[0], out.states)
    return RunResult(state=state, scene=out.scene, frames=out.frames[0], times=out.times[0],
                     kinetic_energy=out.energies[0], n_steps=int(state.step),
                     steady=bool(out.steady[0]), failed=bool(out.failed[0]),
                     message=out.messages[0] or "completed", compile_s=out.compile_s,
                     run_s=out.run_s, timed_steps=out.timed_steps,
                     n_reallocations=out.n_reallocations, interrupted=out.interrupted,
                     steady_check=_verdict(out.verdicts[0]))


def _verdict(v):
    return None if v is None else dataclasses.asdict(v)


@dataclasses.dataclass
class SweepResult:
    """What ``run_sweep`` returns.

    Attributes:
      states: final states, leading batch axis (frozen at the last good step).
      scene: scene actually used (capacities may have grown).
      members: per member: ``status``, ``failed``, ``steady``, ``message``,
        ``n_steps``, ``t``, ``steady_check`` (the last steady-state verdict).
      frames: per member, a list of saved single states (while it was active).
      times, kinetic_energy: per member, per chunk.
      compile_s, run_s, timed_steps, n_devices, n_reallocations, interrupted.
    """

    states: State
    scene: Scene
    members: list
    frames: list
    times: list
    kinetic_energy: list
    compile_s: float
    run_s: float
    timed_steps: int
    n_devices: int
    n_reallocations: int = 0
    interrupted: bool = False

    def member_state(self, k: int) -> State:
        return jax.tree_util.tree_map(lambda a: a[k], self.states)


def _shard(tree, sharding):
    return jax.tree_util.tree_map(lambda a: jax.device_put(a, sharding), tree)


def run_sweep(scene: Scene, state: State, params_batch: Params, *, t_end, chunk_steps: int = 500,
              save_every: int | None = None, steady_tol=None, steady_chunks: int = 3,
              t_min=0.0, steady=None, monitor=None, devices=None, mode: str | None = None,
              progress: bool = True, max_reallocations: int = 5, sink=None,
              keep: float | None = None) -> SweepResult:
    """Run every member of a batch to its ``t_end`` [s] or steady state.

    ``t_end``, ``t_min`` and ``steady_tol`` are scalars or ``(B,)`` arrays, ``steady``
    one ``SteadyTest`` or a list of them (per member: a low-Re member settles on its own,
    much shorter, time scale); ``monitor(k, states)``: member ``k``'s watched profile.
    ``state`` is one start shared by all members or a batch of them. The batch
    axis is sharded over ``devices`` (default: this process's devices) and padded
    with inactive copies to a multiple of the device count. ``mode``: as in
    ``engine.batch.sweep``. Finished members are masked, not removed. ``sink``
    gets one report per member and chunk (``ChunkReport.member``).
    """
    b = batch_size(params_batch)
    _check_chunks(chunk_steps, save_every)
    shared = state.x.ndim == 2
    for k in range(b):
        pk = jax.tree_util.tree_map(lambda a: a[k], params_batch)
        sk = state if shared else jax.tree_util.tree_map(lambda a: a[k], state)
        check_inputs(scene, sk, pk, capacity=k == 0 or not shared)
        check_time_step(scene, pk, _u_max(sk, pk))
    # this process's devices: over several processes each runs its own members (distributed.py)
    devices = list(jax.local_devices() if devices is None else devices)
    n_dev = len(devices)
    pad = (-b) % n_dev
    idx = np.concatenate([np.arange(b), np.full(pad, b - 1)]).astype(int)
    params_p = jax.tree_util.tree_map(lambda a: a[idx], params_batch)
    dts = np.asarray(params_p.dt, float)
    t_end = np.broadcast_to(np.asarray(t_end, float), (b,))[idx]
    t_min = np.broadcast_to(np.asarray(t_min, float), (b,))[idx]
    tols = [None] * (b + pad) if steady_tol is None else \
        np.broadcast_to(np.asarray(steady_tol, float), (b,))[idx]
    tests = steady if isinstance(steady, (list, tuple)) else [steady] * b
    if len(tests) != b:
        raise ValueError(f"steady must be one SteadyTest or one per member ({b}), got "
                         f"{len(tests)}")
    tests = [_steady_test(tests[i], tols[k], steady_chunks, t_min[k], chunk_steps * dts[k])
             for k, i in enumerate(idx)]
    members = Members(stop_step=np.array([steps_for(t, d, save_every)
                                          for t, d in zip(t_end, dts)]),
                      dt=dts, steady=tests, real=b, monitor=monitor)
    mesh = Mesh(np.array(devices), ("batch",))
    sharding = NamedSharding(mesh, PartitionSpec("batch"))
    states = jax.tree_util.tree_map(lambda a: jnp.broadcast_to(a, (b + pad,) + a.shape), state) \
        if shared else jax.tree_util.tree_map(lambda a: a[idx], state)
    states, params_p = _shard(states, sharding), _shard(params_p, sharding)
    mesh = mesh if n_dev > 1 else None
    mode = default_mode() if mode is None else mode

    def advance(sc, st, active, steps, fresh):
        return sweep(sc, st, params_p, chunk_steps, save_every=save_every,
                     active=_shard(jnp.asarray(active), sharding),
                     steps=_shard(jnp.asarray(steps, jnp.int32), sharding), fresh=fresh,
                     mode=mode, mesh=mesh)

    try:
        out = drive(scene, states, advance, members, chunk_steps=chunk_steps,
                    save_every=save_every, single=False, progress=progress,
                    max_reallocations=max_reallocations, sink=sink, keep=keep)
    except RunInterrupted as exc:
        exc.result = _sweep_result(exc.result, b, n_dev)
        raise
    return _sweep_result(out, b, n_dev)


def _sweep_result(out, b, n_dev) -> SweepResult:
    final = jax.tree_util.tree_map(lambda a: np.asarray(a)[:b], jax.device_get(out.states))
    members = []
    for k in range(b):
        t = float(final.t[k])
        members.append({"status": int(final.status[k]), "failed": bool(out.failed[k]),
                        "steady": bool(out.steady[k]),
                        "message": out.messages[k] or f"completed to t = {t:.6g}",
                        "n_steps": int(final.step[k]), "t": t,
                        "steady_check": _verdict(out.verdicts[k])})
    return SweepResult(states=final, scene=out.scene, members=members, frames=out.frames,
                       times=out.times, kinetic_energy=out.energies, compile_s=out.compile_s,
                       run_s=out.run_s, timed_steps=out.timed_steps, n_devices=n_dev,
                       n_reallocations=out.n_reallocations, interrupted=out.interrupted)
