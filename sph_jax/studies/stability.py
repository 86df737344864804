"""Stability stress tests: sweep the cavity and Taylor-Green over the method's knobs.

``stress_runs(quick=False)`` lists the runs; ``stress_test(out_dir)`` runs them,
classifies each as stable or unstable with the detected cause and the step it
happened at, and writes ``stability.json`` and ``stability.png``.

Axes (one at a time around the documented defaults, plus a c0 x CFL map of the
cavity): sound speed c0/U 2-40, CFL factor 0.1-3 of ``stable_dt``,
Re 0.01-1000, resolution, random initial displacement 0-0.3 dx, float32 and
float64. The horizon is 2 min(L/U, L^2/nu) (two flow-through or diffusion
times), capped at ``max_steps``.

Causes: the run's status bits (non-finite values, density ratio outside
``Scene.density_bounds``, fluid through a wall, neighbour overflow after the
reallocations) and kinetic-energy growth: above 0.5 M U^2 in the cavity (the
whole fluid moving at the lid speed), or above 1.1 x its initial value in the
decaying Taylor-Green vortex.

"Through a wall" is a fluid particle past the wall's first particle row
(``Scene.escape_margin`` = dx / 2 in the cavity), and every run also records the
deepest excursion past the wall surface itself (``wall_excursion_dx``, frames
every 25 steps; negative: the closest approach). With the threshold at the
surface, 34 of 224 runs (c0 <= 7 U, and c0 = 15 U at dt = 0.1 stable) were
stopped by a particle that grazed the lid: at c0 = 7 U, nx = 16 a particle
crossed y = L at t = 1.09 with v_y = 0.68 U and, with the run allowed to go on,
came back (no particle passed the first row; the run ended stable). With the
first-row threshold only c0 = 2 U fails; c0 = 3 U reaches +0.29 dx and comes
back, and the defaults stay 0.08 dx inside the surface.
"""

from __future__ import annotations

import dataclasses
import json
import math
import pathlib
import time
import warnings

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from ..analysis.observables import kinetic_energy
from ..driver import run
from ..engine import neighbours as nbl
from ..engine.validation import TimeStepWarning
from ..jobs.base import cast
from ..jobs.cavity import CavityJob
from ..jobs.taylor_green import TaylorGreenJob

__all__ = ["StressRun", "stress_runs", "run_one", "stress_test", "wall_excursion", "DEFAULTS"]

# c0_factor None: the case's documented default (the cavity's sound_speed_factor rule, which
# raises c0 at low Re; 10 for Taylor-Green)
DEFAULTS = {"cavity": dict(nx=16, re=100.0, c0_factor=None, cfl=0.9, perturbation=0.0),
            "taylor_green": dict(nx=16, re=100.0, c0_factor=None, cfl=0.9, perturbation=0.0)}
C0_FACTORS = (2.0, 3.0, 5.0, 7.0, 10.0, 15.0, 20.0, 30.0, 40.0)
CFLS = (0.1, 0.25, 0.5, 0.75, 0.9, 1.0, 1.1, 1.25, 1.5, 2.0, 3.0)
RES = (0.01, 0.1, 1.0, 10.0, 50.0, 100.0, 400.0, 1000.0)
NXS = (10, 16, 24, 32)
PERTURBATIONS = (0.0, 0.025, 0.05, 0.1, 0.15, 0.2, 0.3)


@dataclasses.dataclass(frozen=True)
class StressRun:
    case: str
    dtype: str
    nx: int
    re: float
    c0_factor: float | None
    cfl: float
    perturbation: float
    axis: str  # its sweep: "default", "c0", "cfl", "re", "nx", "perturbation" or "map"


def stress_runs(quick: bool = False) -> list[StressRun]:
    """The run list: per case and dtype one sweep per axis around ``DEFAULTS``, plus
    the cavity's c0 x CFL map in float32. ``quick``: 3 values per axis, float32."""
    def pick(values):
        return (values[0], values[len(values) // 2], values[-1]) if quick else values

    runs = []
    for case, base in DEFAULTS.items():
        for dtype in (("float32",) if quick else ("float32", "float64")):
            runs.append(StressRun(case, dtype, axis="default", **base))
            for axis, key, values in (("c0", "c0_factor", C0_FACTORS), ("cfl", "cfl", CFLS),
                                      ("re", "re", RES), ("nx", "nx", NXS),
                                      ("perturbation", "perturbation", PERTURBATIONS)):
                for v in pick(values):
                    if v != base[key]:
                        runs.append(StressRun(case, dtype, axis=axis, **{**base, key: v}))
    if not quick:
        base = DEFAULTS["cavity"]
        for c0 in C0_FACTORS:
            for cfl in CFLS:
                if c0 != 10.0 and cfl != base["cfl"]:
                    runs.append(StressRun("cavity", "float32", axis="map",
                                          **{**base, "c0_factor": c0, "cfl": cfl}))
    return runs


def _setup(r: StressRun):
    """The case as its job builds it (the cavity's per-regime options included), with the
    run's c0, CFL factor and initial disorder. Returns ``(scene, state, params, T)``."""
    c0 = {} if r.c0_factor is None else {"c0_factor": r.c0_factor}
    if r.case == "cavity":
        job = CavityJob(re=r.re, nx=r.nx, dtype="float64", options={"cfl": r.cfl, **c0})
        scene, state, params = job.build()
        t_unit = job.plan(scene, params).time_unit
        if r.perturbation:  # uniform in [-p, p] dx per axis, kept inside the walls
            nf, dx = scene.n_fluid, 1.0 / r.nx
            x = np.asarray(state.x).copy()
            x[:nf] += r.perturbation * dx * np.random.default_rng(0).uniform(-1, 1, (nf, 2))
            x[:nf] = np.clip(x[:nf], 0.05 * dx, 1.0 - 0.05 * dx)
            state = eqx.tree_at(lambda s: s.x, state, jnp.asarray(x, state.x.dtype))
            scene = nbl.allocate(scene, x)
        return scene, state, params, t_unit
    job = TaylorGreenJob(re=r.re, nx=r.nx, dtype="float64",
                         options={"cfl": r.cfl, "perturbation": r.perturbation,
                                  "relax_steps": 200, **c0})
    scene, state, params = job.build()
    return scene, state, params, job.plan(scene, params).time_unit


def wall_excursion(scene, frames) -> float:
    """Deepest excursion of a fluid particle past a wall surface (``Scene.fluid_lo`` /
    ``fluid_hi``) over ``frames`` [m]; negative: the closest approach. NaN without
    walls or frames."""
    closed = ~np.asarray(scene.periodic)
    if not frames or not closed.any():
        return float("nan")
    lo, hi = (np.asarray(b)[closed] for b in scene.fluid_bounds)
    x = np.stack([np.asarray(f.x[: scene.n_fluid])[:, closed] for f in frames])
    return float(np.max(np.maximum(lo - x, x - hi)))


def run_one(r: StressRun, *, max_steps: int = 20000) -> dict:
    """Run one configuration; returns its row with ``stable``, ``cause``, ``step``."""
    t0 = time.perf_counter()
    scene, state, params, t_unit = _setup(r)
    state, params = cast(state, r.dtype), cast(params, r.dtype)
    t_end = 2.0 * t_unit  # two flow-through or diffusion times
    chunk = 250  # one compiled chunk per scene and dtype, whatever dt
    n_steps = chunk * max(1, min(max_steps // chunk, math.ceil(t_end / float(params.dt) / chunk)))
    with warnings.catch_warnings():  # dt above stable_dt is what the CFL axis is for
        warnings.simplefilter("ignore", TimeStepWarning)
        res = run(scene, state, params, n_steps=n_steps, chunk_steps=chunk, progress=False,
                  save_every=25)
    e0 = float(kinetic_energy(scene, state))
    mass = float(jnp.sum(state.m[: scene.n_fluid]))
    cause, step = None, None
    if res.failed:
        cause = res.message
        step = int(res.state.fail_step) if int(res.state.fail_step) >= 0 else res.n_steps
    else:
        energies = np.asarray(res.kinetic_energy)
        bound = 0.5 * mass * 1.0 if r.case == "cavity" else 1.1 * e0
        bad = np.nonzero(energies > bound)[0]
        if len(bad):
            cause = f"kinetic-energy growth: {energies[bad[0]]:.3g} > {bound:.3g}"
            step = int(round(res.times[bad[0]] / float(params.dt)))
    return {**dataclasses.asdict(r), "stable": cause is None, "cause": cause, "step": step,
            "wall_excursion_dx": wall_excursion(scene, res.frames) * r.nx,
            "n_steps": n_steps, "t_end": n_steps * float(params.dt), "dt": float(params.dt),
            "c0_used": float(params.c0),  # U = 1
            "seconds": time.perf_counter() - t0}


def stress_test(out_dir, *, quick: bool = False, max_steps: int = 20000, log=print) -> dict:
    """Run ``stress_runs(quick)``; write ``stability.json`` and ``stability.png``."""
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for k, r in enumerate(stress_runs(quick)):
        row = run_one(r, max_steps=max_steps)
        rows.append(row)
        c0 = "rule" if r.c0_factor is None else f"{r.c0_factor:g}"
        log(f"[{k + 1:3d}] {r.case:12s} {r.dtype} nx={r.nx:3d} Re={r.re:<7g} c0/U={c0:<4s} "
            f"cfl={r.cfl:<4g} perturbation={r.perturbation:<4g} dx: "
            + ("stable" if row["stable"] else f"UNSTABLE at step {row['step']}: {row['cause']}")
            + (f", deepest wall excursion {row['wall_excursion_dx']:+.3f} dx"
               if np.isfinite(row["wall_excursion_dx"])
               else ", no wall excursion measured (no walls, or no frames)")
            + f" ({row['seconds']:.1f} s)")
    summary = {"runs": len(rows), "unstable": sum(not r["stable"] for r in rows),
               "defaults_stable": all(r["stable"] for r in rows if r["axis"] == "default"),
               "defaults_wall_excursion_dx": max(
                   (r["wall_excursion_dx"] for r in rows if r["axis"] == "default"
                    and r["case"] == "cavity"), default=float("nan")),
               "seconds": sum(r["seconds"] for r in rows)}
    (out / "stability.json").write_text(json.dumps({"summary": summary, "rows": rows}, indent=1))
    plot_stability(rows, out / "stability.png")
    return {"summary": summary, "rows": rows}


def plot_stability(rows, path):
    """One panel per axis (x: the swept value, y: case/dtype), plus the c0 x CFL map."""
    import matplotlib
    import matplotlib.ticker

    from ..analysis.plotting import subplots

    axes = [("c0", "c0_used", "c0 / U", True), ("cfl", "cfl", "dt / stable dt", False),
            ("re", "re", "Re", True), ("nx", "nx", "nx", False),
            ("perturbation", "perturbation", "initial displacement / dx", False)]
    fig, ax = subplots(2, 3, figsize=(15, 7.5))
    ax = ax.ravel()
    labels = sorted({(r["case"], r["dtype"]) for r in rows})
    for k, (axis, key, title, log) in enumerate(axes):
        for j, lab in enumerate(labels):
            sel = [r for r in rows if (r["case"], r["dtype"]) == lab
                   and r["axis"] in (axis, "default")]
            for r in sel:
                ax[k].scatter(r[key], j, marker="o" if r["stable"] else "x", s=40,
                              c="tab:green" if r["stable"] else "tab:red")
        ax[k].set_yticks(range(len(labels)), [f"{c} {d}" for c, d in labels])
        ax[k].set_xscale("log" if log else "linear")
        ax[k].set_title(title + "  (o stable, x unstable)")
    sel = [r for r in rows if r["case"] == "cavity" and r["dtype"] == "float32"
           and r["axis"] in ("map", "c0", "cfl", "default")]
    for r in sel:
        ax[5].scatter(r["c0_used"], r["cfl"], marker="o" if r["stable"] else "x", s=50,
                      c="tab:green" if r["stable"] else "tab:red")
    ax[5].set(xscale="log", xlabel="c0 / U", ylabel="dt / stable dt",
              title="cavity float32: c0 x CFL")
    for a in ax:  # a log axis spanning less than a decade labels its minor ticks: overlapping
        a.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    fig.tight_layout()
    fig.savefig(path, dpi=100)
