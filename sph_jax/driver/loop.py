"""The host loop: one rollout or a batch of them, in chunks, to an end time or a steady state.

``drive`` is the only host loop of the package; ``run`` (one member,
``engine.rollouts.advance_chunk``) and ``run_sweep`` (a batch, ``engine.batch.sweep``) are
thin wrappers that say how a chunk is advanced. Per chunk it

1. advances every active member by its own number of steps: ``chunk_steps``, or what it
   still needs to its end time (none runs past it). The count is traced, so that every
   chunk is one compiled program: a run compiles its start (``rollouts.initialised``) and
   one chunk, where a static count compiled a first chunk with its start, the chunks after
   it and a shorter last one (three programs: the suite's cavity runs spent half their time
   compiling),
2. on a buffer overflow (``core.OVERFLOW``) of a member that has no other problem, grows
   the buffers (``engine.capacity.grow_buffers``) and reruns the chunk from its start
   states (a recompile); a member with any other status bit has failed: it is frozen at its
   last good step, and its message names the step, the time and the cause,
3. keeps the frames (``keep``) and hands them, with the kinetic energy and the steady-state
   test's verdict, to the ``sink`` (``driver.output``), which streams them to disk,
4. stops a member at its end time or when its steady-state test (``driver.steady``) passes.

Ctrl-C ends the loop: the sink is told, and ``RunInterrupted`` (a ``KeyboardInterrupt``)
is raised with the partial result attached. In the main thread the first Ctrl-C is caught
by ``CtrlC`` and the loop stops at the end of the chunk it is in; a second one interrupts at
once. A ``KeyboardInterrupt`` raised at a random point was unreliable: one that arrived
while XLA was compiling (the first chunk, minutes at nx = 80) landed in a garbage-collector
callback, was printed as "Exception ignored" and dropped, and the run went on to its end.
"""

from __future__ import annotations

import dataclasses
import math
import signal
import sys
import threading
import time
from collections.abc import Callable

import jax
import numpy as np

from ..engine.capacity import grow_buffers
from ..engine.core import OVERFLOW, describe_status
from .output import ChunkReport, NullSink

__all__ = ["drive", "Members", "Outcome", "RunInterrupted", "CtrlC"]


class RunInterrupted(KeyboardInterrupt):
    """Ctrl-C during a run; ``result`` holds what was computed (frames, energies, last state)."""

    def __init__(self, message, result):
        super().__init__(message)
        self.result = result


class CtrlC:
    """Context: the first SIGINT sets ``requested`` and prints ``notice`` (the loop stops
    after its chunk), the second raises ``KeyboardInterrupt``; the previous handler is
    restored on exit. Outside the main thread (where Python cannot install handlers) it does
    nothing."""

    def __init__(self, notice="stopping at the end of this chunk (Ctrl-C again to stop now)"):
        self.requested = False
        self.notice = notice
        self._old = None

    def _handler(self, signum, frame):
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True
        print(f"Ctrl-C: {self.notice}", file=sys.stderr, flush=True)

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            self._old = signal.signal(signal.SIGINT, self._handler)
        return self

    def __exit__(self, *exc):
        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)
        return False


@dataclasses.dataclass
class Members:
    """Per-member run settings (arrays of length B, the padded batch size).

    ``stop_step``: steps to run (rounded up to a multiple of ``save_every``); ``dt`` [s];
    ``steady``: a ``steady.SteadyTest`` or ``None`` per member; ``monitor``:
    ``monitor(member, states) -> (len(states), P)`` array, the profile the steady test
    watches besides the kinetic energy (``None``: energy only); ``real``: how many of the
    B members are real (the rest pad the batch to a multiple of the device count).
    """

    stop_step: np.ndarray
    dt: np.ndarray
    steady: list
    real: int
    monitor: Callable | None = None


@dataclasses.dataclass
class Outcome:
    """What ``drive`` returns, per member (lists of length ``real``) and for the batch."""

    states: object  # batched final states (device arrays), frozen at the last good step
    scene: object
    frames: list
    times: list     # per member: the time of each record (saved frame, or chunk end)
    energies: list  # per member: the kinetic energy of each record
    steady: np.ndarray
    failed: np.ndarray
    messages: list
    verdicts: list  # per member: the last steady-state verdict (``steady.Verdict`` or None)
    compile_s: float
    run_s: float
    timed_steps: int
    n_reallocations: int
    interrupted: bool = False


def kinetic_energies(scene, states) -> np.ndarray:
    """0.5 sum m |v|^2 of each state's fluid (leading axis), in float64 on the host [J]."""
    nf = scene.n_fluid
    m = np.asarray(states.m, np.float64)[:, :nf]
    v = np.asarray(states.v, np.float64)[:, :nf]
    return 0.5 * np.sum(m * np.sum(v * v, axis=-1), axis=-1)


def _stack(frames):
    return jax.tree_util.tree_map(lambda *a: np.stack(a), *frames)


@dataclasses.dataclass
class _Track:
    """One member's history in the loop: frames kept, records (time, kinetic energy, watched
    profile), the last steady-state verdict, and how it ended."""

    frames: list = dataclasses.field(default_factory=list)
    times: list = dataclasses.field(default_factory=list)
    energies: list = dataclasses.field(default_factory=list)
    profiles: list = dataclasses.field(default_factory=list)
    verdict: object = None
    done: int = 0
    steady: bool = False
    failed: bool = False
    message: str = ""

    def record(self, scene, recs, watch) -> tuple[list, list]:
        """Add the records of ``recs`` (host states); returns their times and energies."""
        if not recs:
            return [], []
        new_t = [float(f.t) for f in recs]
        new_e = kinetic_energies(scene, _stack(recs)).tolist()
        self.times += new_t
        self.energies += new_e
        if watch is not None:
            self.profiles += list(np.asarray(watch(recs)))
        return new_t, new_e

    def check(self, test, t_start) -> None:
        """Run the steady-state test on the records so far."""
        if test is None:
            return
        v = test.check(self.times, self.energies, self.profiles or None, t_start=t_start)
        self.verdict = v if v is not None else self.verdict
        if v is not None and v.passed:
            self.steady, self.message = True, v.message()


def _member_frames(host, m, n_frames) -> list:
    """Member ``m``'s good frames of a chunk, of its first ``n_frames`` (``host``:
    ``(n_frames_max, B, ...)`` on the host; later ones repeat its final state)."""
    if host is None:
        return []
    ok = np.asarray(host.status)[:n_frames, m] == 0
    return [jax.tree_util.tree_map(lambda a, f=f: a[f, m], host) for f in np.nonzero(ok)[0]]


def drive(scene, states, advance: Callable, members: Members, *, chunk_steps: int,
          save_every: int | None, single: bool, progress: bool = True,
          max_reallocations: int = 5, sink=None, keep: float | None = None) -> Outcome:
    """Run the batched ``states`` with ``advance(scene, states, active, steps, fresh)``.

    ``advance`` runs member ``b`` ``steps[b]`` (at most ``chunk_steps``) steps, a program of
    ``chunk_steps`` steps whatever the count (one compile for every chunk, a shorter last one
    and members with different end times included), and returns ``(new_states, frames)``
    with a leading member axis (frames: ``(chunk_steps // save_every, B, ...)`` or
    ``None``). ``keep``: keep in memory only the frames of the
    last ``keep`` seconds of each member (default: all). ``single`` only changes the wording
    of the messages. Returns an ``Outcome``; raises ``RunInterrupted`` on Ctrl-C.
    """
    sink = NullSink() if sink is None else sink
    bp, b = len(members.dt), members.real
    tracks = [_Track() for _ in range(bp)]
    t_start = np.asarray(states.t, float)
    compile_s = run_s = 0.0
    timed = n_realloc = 0
    first = fresh = True
    bar = _progress(int(members.stop_step[:b].max()), progress)

    def outcome(interrupted=False):
        ts = tracks[:b]
        return Outcome(states=states, scene=scene, frames=[t.frames for t in ts],
                       times=[t.times for t in ts], energies=[t.energies for t in ts],
                       steady=np.array([t.steady for t in ts]),
                       failed=np.array([t.failed for t in ts]),
                       messages=[t.message for t in ts], verdicts=[t.verdict for t in ts],
                       compile_s=compile_s, run_s=run_s, timed_steps=timed,
                       n_reallocations=n_realloc, interrupted=interrupted)

    with CtrlC() as ctrl_c:
        try:
            while True:
                active = _running(tracks, members, b)
                if not active.any():
                    break
                # each member its own remaining steps: none runs past its end time
                done = np.array([t.done for t in tracks])
                n_run = np.where(active, np.minimum(chunk_steps, members.stop_step - done), 0)
                k = int(n_run.max())
                t0 = time.perf_counter()
                new, fr = advance(scene, states, active, n_run, fresh)
                new = jax.block_until_ready(new)
                elapsed = time.perf_counter() - t0
                if first:  # compiles: the first chunk, and each rerun after a reallocation
                    compile_s, first = compile_s + elapsed, False
                else:
                    run_s, timed = run_s + elapsed, timed + k
                codes = np.where(active, np.asarray(new.status), 0).astype(np.int64)
                grow = (codes & int(OVERFLOW)).astype(bool) & ~(codes & ~int(OVERFLOW)).astype(bool)
                if grow.any() and n_realloc < max_reallocations:
                    code = int(np.bitwise_or.reduce(codes[grow]))
                    # sized at the growing members' frozen states, where their lists overflowed
                    scene = grow_buffers(scene, code, np.asarray(new.x)[grow])
                    n_realloc, first = n_realloc + 1, True  # a new scene recompiles
                    continue  # rerun the chunk for the whole batch from its start states
                host = None if fr is None else jax.device_get(fr)
                states, fresh = new, False
                t_now = np.asarray(states.t, float)
                fail_steps, steps = np.asarray(states.fail_step), np.asarray(states.step)
                for m in np.nonzero(active)[0]:
                    tr = tracks[m]
                    new_frames = _member_frames(host, m,
                                                None if save_every is None
                                                else int(n_run[m]) // save_every)
                    tr.frames.extend(new_frames)
                    if keep is not None:
                        tr.frames = [f for f in tr.frames if float(f.t) >= t_now[m] - keep]
                    # records: every saved frame, or the chunk's end state when none is saved
                    recs = new_frames if host is not None else (
                        [] if codes[m] else [jax.tree_util.tree_map(lambda a: np.asarray(a[m]),
                                                                    states)])
                    watch = None if members.monitor is None or members.steady[m] is None else \
                        (lambda r, m=m: members.monitor(int(m), r))
                    new_t, new_e = tr.record(scene, recs, watch)
                    if codes[m]:
                        tr.failed = True
                        tr.message = _failure(m, codes[m], int(fail_steps[m]), members.dt[m],
                                              single, n_realloc if grow[m] else None)
                    else:
                        tr.done += int(n_run[m])
                        tr.check(members.steady[m], t_start[m])
                    sink.on_chunk(ChunkReport(member=int(m), frames=new_frames, times=new_t,
                                              energies=new_e, t=float(t_now[m]),
                                              n_steps=int(steps[m]), failed=tr.failed,
                                              steady=tr.steady, message=tr.message))
                bar.update(k)
                if ctrl_c.requested:
                    if _running(tracks, members, b).any():
                        raise KeyboardInterrupt
                    # the chunk it landed in finished every member: nothing left to stop
                    print("Ctrl-C came as the run finished: its results are complete",
                          file=sys.stderr, flush=True)
        except KeyboardInterrupt as exc:
            bar.close()
            steps, t = np.asarray(states.step), np.asarray(states.t, float)
            where = ", ".join(f"step {int(steps[m])} (t = {t[m]:.6g})" for m in range(b))
            for tr in tracks[:b]:
                if not (tr.failed or tr.steady):
                    tr.message = f"interrupted (Ctrl-C) after {where}"
            raise RunInterrupted(f"interrupted (Ctrl-C) after {where}", outcome(True)) from exc
    bar.close()
    return outcome()


def _running(tracks, members: Members, b: int) -> np.ndarray:
    """``(B,)`` bool: the members still to run (short of their step count, neither steady nor
    failed); the padding past the ``b`` real members never runs."""
    active = np.array([t.done < stop and not (t.steady or t.failed)
                       for t, stop in zip(tracks, members.stop_step)])
    active[b:] = False
    return active


def _failure(m, code, fail_step, dt, single, reallocations) -> str:
    """The message of a failed member: step, time, cause."""
    who = "run" if single else f"member {m}"
    extra = (f" (the buffers still overflow after {reallocations} reallocations)"
             if reallocations is not None else "")
    return (f"{who} stopped at step {fail_step} (t = {fail_step * dt:.6g}): "
            f"{describe_status(code)}{extra}")


def steps_for(t_end, dt, save_every) -> int:
    """Steps to reach ``t_end`` at ``dt``, rounded up to a multiple of ``save_every``."""
    n = int(math.ceil(t_end / dt - 1e-9))
    return n if save_every is None else int(math.ceil(n / save_every)) * save_every


class _NoBar:
    def update(self, k):
        pass

    def close(self):
        pass


def _progress(total, enabled):
    if not enabled:
        return _NoBar()
    from tqdm.auto import tqdm

    return tqdm(total=total, unit="step", mininterval=1.0)
