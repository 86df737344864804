"""Several runs of one case in batched programs: each member run by its own job's rules.

``run_jobs(jobs, out)`` builds and plans every job, groups the members whose ``Scene`` and
precision are the same (a batch shares one compiled program; the cavity below Re = 1 has no
transport velocity, and up to Re = 1 it runs in float64, so a sweep across Re = 1 runs as
several batches), and runs each group with
``driver.run_sweep``: every member keeps its own dt, end time, earliest stop, steady-state
test and averaging window, exactly as its single run (``jobs.base.execute``) would; only the
chunk, the shortest member's, is common. Each member gets its run directory
``out/<name>/`` (the same files as a single run, ``--from`` included); ``out/sweep.json``
and ``out/sweep_table.md`` collect them.
"""

from __future__ import annotations

import time

import numpy as np

from ..analysis import io
from ..driver import MemberSinks, RunDirectory, RunInterrupted, RunResult, run_sweep
from ..driver.output import NullSink
from ..engine.batch import default_mode, stack_params
from .base import finish, prepare

__all__ = ["run_jobs", "member_result"]


def member_result(r, k: int) -> RunResult:
    """Member ``k`` of a ``driver.SweepResult`` as the ``RunResult`` of a single run."""
    m = r.members[k]
    return RunResult(state=r.member_state(k), scene=r.scene, frames=r.frames[k],
                     times=r.times[k], kinetic_energy=r.kinetic_energy[k],
                     n_steps=m["n_steps"], steady=m["steady"], failed=m["failed"],
                     message=m["message"], compile_s=r.compile_s, run_s=r.run_s,
                     timed_steps=r.timed_steps, n_reallocations=r.n_reallocations,
                     interrupted=r.interrupted, steady_check=m["steady_check"])


def run_jobs(jobs, out=None, *, names=None, mode=None, force=False, vtk=False, progress=True,
             log=print) -> dict:
    """Run ``jobs`` in batches of equal scenes; returns ``{"members": [summary], ...}``.

    ``names``: each member's subdirectory of ``out`` (default ``m0``, ``m1``, ...).
    """
    names = [f"m{k}" for k in range(len(jobs))] if names is None else list(names)
    if len(set(names)) != len(names):
        raise ValueError(f"names must be distinct, got names={names}")
    mode = default_mode() if mode is None else mode
    top = None
    if out is not None:
        top = RunDirectory(out, outputs=("sweep.json", "sweep_table.md", "centrelines.png",
                                         *names), force=force)
    prepared = [prepare(j, None if top is None else top.file(n), vtk=vtk, log=log)
                for j, n in zip(jobs, names)]
    groups: dict = {}  # one compiled program per scene and precision
    for k, p in enumerate(prepared):
        groups.setdefault((p.scene, str(np.asarray(p.state.x).dtype)), []).append(k)
    summaries, analyses = [None] * len(jobs), [None] * len(jobs)
    batches = []
    t0 = time.perf_counter()
    interrupted = False
    for (scene, _), ks in groups.items():
        ps = [prepared[k] for k in ks]
        chunk = min(p.plan.chunk_steps for p in ps)
        save = max(1, chunk // 10)
        chunk = save * (chunk // save)
        params = stack_params([p.params for p in ps])
        log(f"batch of {len(ks)}: " + "; ".join(p.job.describe(p.scene, p.params) for p in ps)
            + f"; mode {mode}, chunks of {chunk} steps")
        sinks = MemberSinks([p.directory or NullSink() for p in ps])
        watches = [p.job.monitor(p.scene, p.params) for p in ps]
        monitor = None if all(w is None for w in watches) else \
            (lambda k, states: watches[k](states))
        try:
            r = run_sweep(scene, ps[0].state, params, t_end=[p.plan.t_end for p in ps],
                          t_min=[p.plan.t_min for p in ps], steady=[p.plan.steady for p in ps],
                          monitor=monitor, chunk_steps=chunk, save_every=save, mode=mode,
                          progress=progress, sink=sinks, keep=max(p.plan.average for p in ps))
        except RunInterrupted as exc:
            r, interrupted = exc.result, True
        batches.append({"members": [names[k] for k in ks], "chunk_steps": chunk,
                        "n_devices": r.n_devices, "compile_s": r.compile_s,
                        "run_s": r.run_s, "batch_steps": r.timed_steps})
        for i, k in enumerate(ks):
            summaries[k], a = finish(ps[i], member_result(r, i), interrupted=interrupted)
            analyses[k] = None if a is None else a.get("analysis")
        if interrupted:
            break
    combined = {"mode": mode, "wall_s": time.perf_counter() - t0, "batches": batches,
                "interrupted": interrupted,
                "members": [dict(s, name=n) if s else {"name": n, "status": "not run"}
                            for s, n in zip(summaries, names)]}
    if top is not None:
        io.write_json(top.file("sweep.json"), combined)
    combined["analyses"] = analyses
    return combined
