"""What every job shares: its ``Plan``, the run record, and ``execute`` (one run, start to end).

A job (``jobs.cavity.CavityJob``, ...) knows how to run its case properly: it builds the
case from its ``settings`` (a frozen dataclass of plain values), chooses the ``Plan`` (time
unit, end time, earliest stop, steady-state test, chunks, averaging window, per-regime
options), and analyses and writes the result. ``execute`` is the same for every job:

1. build and plan (bad input raises ``ValueError`` before anything is written),
2. take over the output directory (``driver.output.RunDirectory``: refuses a non-empty one
   unless ``force``), write ``run.json`` (``record``: job settings, Scene, Params, plan,
   package version and git commit, JAX version and device),
3. run with the driver, the directory streaming frames, energies and a partial summary,
4. analyse and write the final summary and the job's files, or, when the run failed or was
   interrupted, a summary that says so (``status``, ``message`` with step and cause, and
   ``partial``) beside what was streamed.

``load(DIR)`` rebuilds the job recorded in ``DIR/run.json`` (``sph-jax cavity --from DIR``).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import pathlib
import platform
import subprocess
import sys
import time
from importlib import metadata

import jax
import numpy as np

from ..analysis import io, plotting
from ..driver import CtrlC, RunDirectory, RunInterrupted, run
from ..driver.steady import SteadyTest
from ..engine.core import Params, Scene

__all__ = ["Plan", "Job", "execute", "run_job", "Finished", "prepare", "finish", "Prepared",
           "record", "load", "JOBS", "register", "exit_code", "params_to_dict",
           "scene_from_dict", "params_from_dict", "cast", "build_in", "check_settings",
           "write_state_and_energy"]

JOBS: dict = {}


def register(cls):
    """Class decorator: make a job loadable by its ``name`` (``load``, ``--from``)."""
    JOBS[cls.name] = cls
    return cls


@dataclasses.dataclass(frozen=True)
class Plan:
    """How a run goes, in the case's own units (seconds, or L/U in nondimensional cases).

    time_unit: the case's time scale T [s]; t_end: longest run [s]; t_min: earliest steady
    stop [s]; chunk_steps, save_every: steps per host chunk and per saved frame;
    steady: the steady-state test (``driver.steady.SteadyTest``, ``None``: run to t_end);
    average: the last ``average`` seconds of frames are averaged for the results (at most
    half the run).
    """

    time_unit: float
    t_end: float
    t_min: float
    chunk_steps: int
    save_every: int | None
    steady: SteadyTest | None
    average: float
    unit_name: str = "L/U"

    @classmethod
    def to_end(cls, time_unit: float, t_end: float, *, save_every: int, chunk_steps: int,
               unit_name: str) -> Plan:
        """A run with no steady state (a decay, a start-up, a dam break): to ``t_end`` [s],
        every frame kept for the analysis."""
        return cls(time_unit=time_unit, t_end=t_end, t_min=t_end, chunk_steps=chunk_steps,
                   save_every=save_every, steady=None, average=t_end, unit_name=unit_name)

    def in_units(self) -> dict:
        """The plan with its times in units of T (what a user reads)."""
        t, st = self.time_unit, self.steady
        steady = None if st is None else {"window": st.window / t,
                                          "energy_rtol": st.energy_rtol,
                                          "profile_atol": st.profile_atol}
        return {"time_unit": t, "unit": self.unit_name, "t_end": self.t_end / t,
                "t_min": self.t_min / t, "average": self.average / t, "steady": steady,
                "chunk_steps": self.chunk_steps, "save_every": self.save_every}


class Job:
    """Base of the jobs: subclasses set ``name``, ``Settings``, ``outputs`` and the methods."""

    name: str = ""
    Settings: type = None
    outputs: tuple = ()

    def __init__(self, settings=None, **kw):
        self.settings = settings if settings is not None else self.Settings(**kw)

    def build(self):
        """``(scene, state, params)`` of the case (``ValueError`` on bad settings)."""
        raise NotImplementedError

    def plan(self, scene: Scene, params: Params) -> Plan:
        raise NotImplementedError

    def describe(self, scene, params) -> str:
        """One line printed before the run starts."""
        return f"{self.name}: {scene.n_fluid} fluid + {scene.n - scene.n_fluid} wall particles"

    def header(self, scene, params, plan) -> dict:
        """The summary fields known before the run (repeated in every partial summary)."""
        head = {"job": self.name, "settings": dataclasses.asdict(self.settings),
                "dt": float(params.dt),
                "n_fluid": scene.n_fluid, "n_wall": scene.n - scene.n_fluid,
                "plan": plan.in_units(), "time_unit": plan.time_unit,
                "time_unit_name": plan.unit_name}
        if hasattr(self.settings, "nx"):
            head["nx"] = self.settings.nx
        return head

    def monitor(self, scene, params):
        """``f(states) -> (len(states), P)``: the profile the steady test watches besides the
        kinetic energy (``None``: energy only)."""
        return None

    def analyse(self, result, scene, params, plan) -> dict:
        """Summary fields computed from a finished run (``result``: ``driver.RunResult``)."""
        return {}

    def write(self, out: RunDirectory, result, analysis, scene, params, plan) -> None:
        """The job's own files (``outputs``) at the end of a run."""

    def report(self, summary: dict) -> None:
        """Print the final numbers."""


def build_in(dtype: str, setup, **kw):
    """``setup(**kw)`` (a case set-up) in ``dtype``: "float64" switches JAX's x64 on (a global
    switch), "float32" in an x64 process gives float32 copies, so that a job gives the same
    numbers in every process."""
    if dtype == "float64" and not jax.config.jax_enable_x64:
        jax.config.update("jax_enable_x64", True)
    scene, state, params = setup(**kw)
    if dtype == "float32" and jax.config.jax_enable_x64:
        state, params = cast(state, "float32"), cast(params, "float32")
    return scene, state, params


def check_settings(settings, *, positive=(), optional=(), dtypes=("float32", "float64")):
    """``ValueError`` naming the field unless ``positive`` fields (and the ``optional`` ones
    that are not None) are finite numbers > 0 and ``settings.dtype`` is in ``dtypes``."""
    for name in (*positive, *optional):
        v = getattr(settings, name)
        if v is None and name in optional:
            continue
        if not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be a finite number > 0, got {name}={v!r}")
    if settings.dtype not in dtypes:
        raise ValueError(f"dtype must be one of {list(dtypes)}, got dtype={settings.dtype!r}")


def write_state_and_energy(out, result, plan, **scalars) -> None:
    """The files every job writes, finished or not: the last good state (with ``scalars``)
    and the kinetic-energy history against t / T."""
    io.save_final_state(out.file("final_state.npz"), result.state, **scalars)
    plotting.plot_kinetic_energy(out.file("kinetic_energy.png"),
                                 np.asarray(result.times) / plan.time_unit,
                                 result.kinetic_energy, unit=plan.unit_name)


def cast(tree, dtype: str):
    """Floating leaves of ``tree`` as ``dtype`` ("float32" / "float64")."""
    import jax.numpy as jnp

    want = jnp.float64 if dtype == "float64" else jnp.float32
    return jax.tree_util.tree_map(
        lambda a: a.astype(want) if jnp.issubdtype(a.dtype, jnp.floating) else a, tree)


def params_to_dict(params: Params) -> dict:
    return {f.name: np.asarray(getattr(params, f.name)).tolist()
            for f in dataclasses.fields(params)}


def params_from_dict(d: dict, dtype: str) -> Params:
    return cast(Params(**{k: np.asarray(v) for k, v in d.items()}), dtype)


def scene_from_dict(d: dict) -> Scene:
    return Scene(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items()})


def _git_commit() -> dict:
    """The git commit of the package's checkout (``None`` when it is not one)."""
    here = pathlib.Path(__file__).resolve().parent
    try:
        sha = subprocess.run(["git", "-C", str(here), "rev-parse", "HEAD"], capture_output=True,
                             text=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(here), "status", "--porcelain", "--", "."],
                               capture_output=True, text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return {"commit": None, "dirty": None}
    return {"commit": sha or None, "dirty": bool(dirty) if sha else None}


def _digest(state) -> str:
    h = hashlib.sha256()
    for name in ("x", "v", "rho", "m", "kind"):
        h.update(np.ascontiguousarray(np.asarray(getattr(state, name))).tobytes())
    return h.hexdigest()[:16]


def record(job: Job, scene: Scene, state, params: Params, plan: Plan) -> dict:
    """Everything that reproduces a run: ``run.json``."""
    def version(pkg):
        try:
            return metadata.version(pkg)
        except metadata.PackageNotFoundError:
            return None

    return {"job": job.name, "settings": dataclasses.asdict(job.settings),
            "scene": dataclasses.asdict(scene), "params": params_to_dict(params),
            "dtype": str(np.asarray(state.x).dtype), "initial_state_sha256": _digest(state),
            "plan": plan.in_units(), "outputs": list(job.outputs),
            "package": {"sph_jax": version("sph_jax"), **_git_commit()},
            "jax": {"jax": version("jax"), "jaxlib": version("jaxlib"),
                    "backend": jax.default_backend(), "device": str(jax.local_devices()[0]),
                    "x64": bool(jax.config.jax_enable_x64),
                    "xla_flags": os.environ.get("XLA_FLAGS", "")},
            "python": platform.python_version(), "platform": platform.platform(),
            "command": sys.argv, "started": time.strftime("%Y-%m-%dT%H:%M:%S%z")}


def load(path) -> tuple[Job, dict]:
    """The job recorded in ``path/run.json`` and the record itself."""
    f = pathlib.Path(path) / "run.json"
    if not f.exists():
        raise ValueError(f"--from must be a run directory with a run.json, got {str(path)!r}")
    rec = json.loads(f.read_text())
    if rec.get("job") not in JOBS:
        raise ValueError(f"run.json names job {rec.get('job')!r}; known jobs: {sorted(JOBS)}")
    cls = JOBS[rec["job"]]
    return cls(cls.Settings(**rec["settings"])), rec


def _recorded(rec, scene, params, state, dtype):
    """Scene and Params of the record where they differ from a fresh build (a code change)."""
    notes = []
    old_scene = scene_from_dict(rec["scene"])
    if old_scene != scene:
        diff = [k for k in rec["scene"] if getattr(old_scene, k) != getattr(scene, k)]
        notes.append(f"Scene fields {diff} differ from this version's build; using the recorded")
    new_p = params_to_dict(params)
    diff = [k for k in rec["params"] if not np.array_equal(rec["params"][k], new_p[k])]
    if diff:
        notes.append(f"Params {diff} differ from this version's build; using the recorded")
    if rec.get("initial_state_sha256") not in (None, _digest(state)):
        notes.append("the initial state differs from the recorded run's (a code change)")
    return old_scene, params_from_dict(rec["params"], dtype), notes


STATUS_EXIT = {"steady": 0, "completed": 0, "failed": 1, "interrupted": 130}


def exit_code(summary: dict) -> int:
    """0 for a run that finished, 1 for one that failed, 130 for Ctrl-C."""
    return STATUS_EXIT.get(summary.get("status"), 1)


@dataclasses.dataclass
class Prepared:
    """A job built, planned and (with ``directory``) given its run directory."""

    job: Job
    scene: Scene
    state: object
    params: Params
    plan: Plan
    head: dict
    directory: RunDirectory | None
    t_start: float


def prepare(job: Job, out=None, *, force: bool = False, vtk: bool = False,
            rerun: dict | None = None, log=print) -> Prepared:
    """Build and plan ``job``; take over ``out`` and write ``run.json`` there."""
    t_start = time.perf_counter()
    scene, state, params = job.build()
    if rerun is not None:
        scene, params, notes = _recorded(rerun, scene, params, state,
                                         str(np.asarray(state.x).dtype))
        for n in notes:
            log(f"note: {n}")
    plan = job.plan(scene, params)
    head = job.header(scene, params, plan)
    directory = None
    if out is not None:
        directory = RunDirectory(out, outputs=job.outputs, summary=head, vtk=vtk, force=force)
        directory.write_json("run.json", record(job, scene, state, params, plan))
        directory.write_summary({"partial": True, "status": "running", "n_steps": 0})
    return Prepared(job, scene, state, params, plan, head, directory, t_start)


def finish(p: Prepared, result, *, interrupted: bool = False) -> dict:
    """Analyse a run (when it finished), write its files and summary.

    Returns ``(summary, analysis)``; ``analysis`` is the job's (``None`` for a run that
    failed or was interrupted: only the streamed files, the last good state and the
    kinetic-energy history are written then)."""
    status = ("interrupted" if interrupted else "failed" if result.failed
              else "steady" if result.steady else "completed")
    summary = {**p.head, "status": status, "partial": interrupted,
               "steady": result.steady, "failed": result.failed, "message": result.message,
               "n_steps": result.n_steps, "t_end": float(result.state.t),
               "compile_s": result.compile_s,
               "compile_note": "wall time of the first chunk, compilation included (and of "
                               "the chunk rerun after each reallocation)",
               "run_s": result.run_s, "steps_per_s": result.steps_per_s,
               "particle_steps_per_s": result.steps_per_s * p.scene.n,
               "n_reallocations": result.n_reallocations,
               "neighbour_capacity": result.scene.neighbour_capacity,
               "wall_neighbour_capacity": result.scene.wall_neighbour_capacity,
               "steady_check": result.steady_check,
               "dtype": str(np.asarray(result.state.x).dtype)}
    analysis = None
    if status in ("steady", "completed"):
        # The run is over: a first Ctrl-C lets the analysis and its files finish (a
        # KeyboardInterrupt raised inside XLA left the summary "running", the final state
        # unwritten, and the process segfaulted); a second stops now, and the run is
        # written as an interrupted one (this function's own path for those).
        try:
            with CtrlC("the run has ended: finishing its analysis and files (Ctrl-C again "
                       "to stop now and keep the run's state and energies without them)"):
                analysis = p.job.analyse(result, p.scene, p.params, p.plan)
                summary.update(analysis.get("summary", {}))
                _write(p, result, analysis, summary)
            return summary, analysis
        except KeyboardInterrupt:
            message = (f"{result.message}; interrupted (Ctrl-C) in the analysis: the run's "
                       "state and energies are kept, not its analysis")
            finish(p, dataclasses.replace(result, message=message), interrupted=True)
            raise RunInterrupted(message, result) from None
    _write(p, result, analysis, summary)
    return summary, analysis


def _write(p: Prepared, result, analysis, summary: dict) -> None:
    """The job's files and the summary (with its wall time) into the run's directory."""
    summary["wall_s"] = time.perf_counter() - p.t_start
    if p.directory is not None:
        p.job.write(p.directory, result, analysis, p.scene, p.params, p.plan)
        p.directory.write_summary(summary)


@dataclasses.dataclass
class Finished:
    """A job's run: its ``summary``, the driver's ``result``, the job's ``analysis`` (``None``
    when the run failed or was interrupted) and what ``prepare`` made (``prepared``)."""

    summary: dict
    result: object
    analysis: dict | None
    prepared: Prepared


def run_job(job: Job, out=None, *, force: bool = False, vtk: bool = False,
            progress: bool = True, rerun: dict | None = None, log=print) -> Finished:
    """``execute`` without the printed table, returning everything (``Finished``)."""
    p = prepare(job, out, force=force, vtk=vtk, rerun=rerun, log=log)
    log(job.describe(p.scene, p.params))
    interrupted = False
    try:
        watch = job.monitor(p.scene, p.params)
        result = run(p.scene, p.state, p.params, t_end=p.plan.t_end,
                     chunk_steps=p.plan.chunk_steps, save_every=p.plan.save_every,
                     steady=p.plan.steady, t_min=p.plan.t_min, progress=progress,
                     monitor=None if watch is None else (lambda k, states: watch(states)),
                     sink=p.directory, keep=p.plan.average)
    except RunInterrupted as exc:
        result, interrupted = exc.result, True
    log(result.message)
    summary, analysis = finish(p, result, interrupted=interrupted)
    if interrupted and out is not None:
        log(f"interrupted: {out} keeps the frames streamed so far, the kinetic-energy history "
            "and a partial summary")
    return Finished(summary, result, analysis, p)


def execute(job: Job, out=None, *, force: bool = False, vtk: bool = False,
            progress: bool = True, rerun: dict | None = None, log=print) -> dict:
    """Run ``job`` (see the module docstring), print its numbers; returns the summary
    (``status``: steady, completed, failed or interrupted). ``out=None`` writes nothing.
    ``rerun``: a run record whose Scene and Params are reused (``load``)."""
    done = run_job(job, out, force=force, vtk=vtk, progress=progress, rerun=rerun, log=log)
    if done.analysis is not None:
        job.report(done.summary)
    return done.summary
