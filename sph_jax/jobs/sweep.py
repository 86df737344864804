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

Over several processes (``driver.distributed``: ``sph-jax sweep --processes N``, or a
cluster launcher), each process runs its own share of the members (``process_share``) and
writes their run directories and ``out/sweep.process<k>.json``; the summaries are then
gathered, and process 0 writes ``sweep.json`` for all of them. A process that dies loses only
its own members; the others finish theirs and raise ``ProcessLost`` at the gather.
"""

from __future__ import annotations

import time

import numpy as np

from ..analysis import io
from ..driver import MemberSinks, RunDirectory, RunInterrupted, RunResult, distributed, run_sweep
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
    multi = distributed.is_distributed()
    mine = distributed.process_share(len(jobs))  # every member in a single process
    rank = distributed.process_index()
    top = None
    if out is not None and rank == 0:
        top = RunDirectory(out, outputs=("sweep.json", "sweep_table.md", "centrelines.png",
                                         *(f"sweep.process{k}.json"
                                           for k in range(distributed.process_count())),
                                         *names), force=force)
    distributed.barrier("sweep output directory")  # process 0 has taken it over
    prepared = {int(k): prepare(jobs[k], None if out is None else f"{out}/{names[k]}",
                                vtk=vtk, log=log) for k in mine}
    groups: dict = {}  # one compiled program per scene and precision
    for k, p in prepared.items():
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
    if multi:
        combined = _gathered(combined, analyses, mine, out, rank)
        analyses = combined.pop("analyses")
    if top is not None:
        io.write_json(top.file("sweep.json"), combined)
    combined["analyses"] = analyses
    return combined


def _gathered(combined, analyses, mine, out, rank) -> dict:
    """Every process's members in one summary (process ``rank`` ran ``mine``); its own part
    is written first, so that a failed gather loses nothing this process computed."""
    own = {"process": rank, "members": {int(k): combined["members"][k] for k in mine},
           "batches": combined["batches"], "wall_s": combined["wall_s"],
           "interrupted": combined["interrupted"],
           "analyses": {int(k): None if analyses[k] is None else  # what the plot needs
                        {key: analyses[k][key] for key in ("fine", "ghia") if key in analyses[k]}
                        for k in mine}}
    own = io.jsonable(own)
    if out is not None:
        io.write_json(f"{out}/sweep.process{rank}.json", own)
    parts = distributed.allgather_json(own, what="the sweep's member summaries")
    members, shown = list(combined["members"]), [None] * len(combined["members"])
    for part in parts:
        for k, m in part["members"].items():
            members[int(k)] = m
        for k, a in part["analyses"].items():
            shown[int(k)] = a
    return dict(combined, members=members, analyses=shown,
                batches=[dict(b, process=p["process"]) for p in parts for b in p["batches"]],
                wall_s=max(p["wall_s"] for p in parts),
                interrupted=any(p["interrupted"] for p in parts),
                n_processes=len(parts))
