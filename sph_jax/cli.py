"""Command line: ``sph-jax cavity --re 100 --nx 50 --out DIR`` (also ``taylor-green``,
``poiseuille``, ``dam-break``, ``sweep``, ``report``, ``bench``, ``stress``, ``accuracy``).
Argument parsing only: the run rules are the jobs' (``sph_jax.jobs``); every case takes
``--from DIR`` to rerun a run.

Exit codes: 0 the run finished (steady, or at its end time), 1 it failed (the message names
the step and the cause; ``summary.json`` has them), 2 bad input (an argument out of range, an
output directory that is not empty without ``--force``), 130 interrupted (Ctrl-C; what was
computed is kept and ``summary.json`` says it is partial).
"""

from __future__ import annotations

import argparse
import pathlib
import sys

__all__ = ["main"]


def _cavity_parser(sub, name="cavity"):
    cube = name == "cube"
    c = sub.add_parser(name, help="the lid-driven cube (3-D) to steady state: mid-plane "
                       "centrelines, slice, VTK" if cube else
                       "lid-driven cavity to steady state, plots and errors")
    c.add_argument("--re", type=float, default=None,
                   help="Reynolds number (default 100; 0 is Stokes flow, run at Re = 1e-3)")
    c.add_argument("--nx", type=int, default=None,
                   help="fluid particles per side (default: 20)" if cube else
                   "fluid particles per side (default: 50 modern, 40 thesis)")
    c.add_argument("--out", default=None, help=f"output directory (default {name}_out, or "
                   "DIR_rerun with --from DIR)")
    if cube:
        c.set_defaults(scheme=None)
    else:
        c.add_argument("--scheme", default=None, choices=["modern", "thesis"],
                       help="method preset: modern (default) or the seed thesis's (Liu & Liu "
                       "2003)")
    c.add_argument("--kernel", default=None, help="kernel name (default: the scheme's)")
    c.add_argument("--h-factor", type=float, default=None,
                   help="h / dx (default: the scheme's, or cases.cavity.KERNEL_H_FACTORS "
                        "for a --kernel)")
    c.add_argument("--c0-factor", type=float, default=None, help="c0 / U")
    c.add_argument("--t-end", type=float, default=None,
                   help="longest run, in units of T = min(L/U, L^2/nu) (default: the job's "
                   "rule, sph_jax.jobs.cavity)")
    c.add_argument("--t-min", type=float, default=None,
                   help="earliest steady stop, in units of T (default: the job's rule)")
    c.add_argument("--window", type=float, default=None,
                   help="the steady test's window W, in T (default sqrt(Re) L/U, "
                   "0.1 L^2/nu below Re = 1)")
    c.add_argument("--energy-tol", type=float, default=None,
                   help="steady when the mean kinetic energy of two windows differs by less "
                   "than this, relative (default 0.0025, x 50 / nx below nx = 50)")
    c.add_argument("--profile-tol", type=float, default=None,
                   help="... and the mean centreline profiles by less than this, in U "
                   "(default 0.005, x 50 / nx below nx = 50)")
    c.add_argument("--average-time", type=float, default=None,
                   help="window of saved frames averaged for the results, in T (default 2 W)")
    c.add_argument("--x64", action="store_true", default=None, help="run in float64")
    _run_options(c, rerun=True)


def _taylor_green_parser(sub):
    c = sub.add_parser("taylor-green", help="the decaying Taylor-Green vortex against its "
                       "exact decay")
    c.add_argument("--re", type=float, default=None, help="Reynolds number (default 100)")
    c.add_argument("--nx", type=int, default=None, help="particles per side (default 50)")
    c.add_argument("--t-end", type=float, default=None,
                   help="run length in units of T = min(L/U, L^2/nu) (default 1)")
    c.add_argument("--x64", action="store_true", default=None, help="run in float64")
    c.add_argument("--out", default=None, help="output directory (default taylor_green_out)")
    _run_options(c, rerun=True)


def _poiseuille_parser(sub):
    c = sub.add_parser("poiseuille", help="Poiseuille start-up against the series solution")
    c.add_argument("--nx", type=int, default=None, help="particles across (default 20)")
    c.add_argument("--nu", type=float, default=None, help="viscosity (default 1)")
    c.add_argument("--t-end", type=float, default=None,
                   help="run length in units of T = W^2/nu (default 1)")
    c.add_argument("--x64", action="store_true", default=None, help="run in float64")
    c.add_argument("--out", default=None, help="output directory (default poiseuille_out)")
    _run_options(c, rerun=True)


def _dam_break_parser(sub):
    c = sub.add_parser("dam-break", help="the collapsing water column against Koshizuka & Oka's "
                       "experiment (front, column height, energy, pressure snapshots)")
    c.add_argument("--nx", type=int, default=None,
                   help="particles across the column width L (default 40)")
    c.add_argument("--t-end", type=float, default=None,
                   help="run length in T = t sqrt(2 g / L) (default 4)")
    c.add_argument("--x64", action="store_true", default=None, help="run in float64")
    c.add_argument("--out", default=None, help="output directory (default dam_break_out)")
    _run_options(c, rerun=True)


def _run_options(p, rerun=False):
    p.add_argument("--vtk", action="store_true", help="stream a ParaView series (vtk/frame.pvd)")
    p.add_argument("--force", action="store_true",
                   help="take over a non-empty output directory (its earlier run's files go)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    if rerun:
        p.add_argument("--from", dest="from_dir", default=None, metavar="DIR",
                       help="rerun the run recorded in DIR/run.json (settings, Scene, Params)")


def _cavity_settings(a) -> dict:
    options = {k: v for k, v in (("kernel", a.kernel), ("h_factor", a.h_factor),
                                 ("c0_factor", a.c0_factor)) if v is not None}
    given = {k: v for k, v in (("re", a.re), ("nx", a.nx), ("scheme", a.scheme),
                               ("t_end", a.t_end), ("t_min", a.t_min), ("window", a.window),
                               ("energy_rtol", a.energy_tol), ("profile_atol", a.profile_tol),
                               ("average_time", a.average_time),
                               ("dtype", "float64" if a.x64 else None)) if v is not None}
    return {**given, **({"options": options} if options else {})}


def _execute(a, name, job_class, settings) -> int:
    """Run a job from its settings, or (``--from DIR``) the one DIR/run.json records."""
    from .jobs import base

    rerun = None
    if a.from_dir is not None:
        if settings:
            raise ValueError(f"--from {a.from_dir} takes the case from its run.json; drop "
                             f"{sorted(settings)}")
        job, rerun = base.load(a.from_dir)
        if job.name != job_class.name:
            raise ValueError(f"--from {a.from_dir} holds a {job.name!r} run, not a "
                             f"{job_class.name!r} one")
        out = a.out or a.from_dir.rstrip("/") + "_rerun"
    else:
        job, out = job_class(**settings), a.out or f"{name}_out"
    s = base.execute(job, out, force=a.force, vtk=a.vtk, progress=not a.no_progress,
                     rerun=rerun)
    return base.exit_code(s)


def _given(a, names) -> dict:
    out = {k: getattr(a, k) for k in names if getattr(a, k) is not None}
    if getattr(a, "x64", None):
        out["dtype"] = "float64"
    return out


def _cavity(a) -> int:
    from .jobs.cavity import CavityJob

    return _execute(a, "cavity", CavityJob, _cavity_settings(a))


def _cube(a) -> int:
    from .jobs.cube import CubeJob

    return _execute(a, "cube", CubeJob, _cavity_settings(a))


def _taylor_green(a) -> int:
    from .jobs.taylor_green import TaylorGreenJob

    return _execute(a, "taylor_green", TaylorGreenJob, _given(a, ("re", "nx", "t_end")))


def _poiseuille(a) -> int:
    from .jobs.poiseuille import PoiseuilleJob

    return _execute(a, "poiseuille", PoiseuilleJob, _given(a, ("nx", "nu", "t_end")))


def _dam_break(a) -> int:
    from .jobs.dam_break import DamBreakJob

    return _execute(a, "dam_break", DamBreakJob, _given(a, ("nx", "t_end")))


def _sweep(a) -> int:
    from .driver import distributed

    if a.distributed or a.processes is not None:
        distributed.initialize(a.coordinator, a.processes, a.process_id,
                               heartbeat_timeout_s=a.heartbeat_timeout)
    from .jobs import cavity

    options = {} if a.c0_factor is None else {"c0_factor": a.c0_factor}
    try:
        c = cavity.sweep(tuple(a.re), nx=a.nx, out=a.out, scheme=a.scheme,
                         dtype="float64" if a.x64 else None, t_end=a.t_end, t_min=a.t_min,
                         mode=a.mode, force=a.force, progress=not a.no_progress, **options)
    except distributed.ProcessLost as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    statuses = [m.get("status") for m in c["members"]]
    return 130 if c["interrupted"] else (1 if any(s == "failed" for s in statuses) else 0)


def _report(a) -> int:
    import jax

    jax.config.update("jax_enable_x64", True)  # the thesis's SI units need float64
    from .studies.report import report, rewrite_report

    if a.rewrite:
        rewrite_report(a.out)
        print(f"rewrote {a.out}/report.md from report.json")
        return 0
    nx = {k: v for k, v in (("thesis", a.nx_thesis), ("modern", a.nx_modern)) if v}
    rep = report(a.out, res=a.re, schemes=tuple(a.schemes), quick=a.quick,
                 sampling=a.sampling, nx=nx)
    print(f"wrote {a.out}/report.md ({rep['wall_s']:.0f} s)")
    return 1 if any(c["failed"] for per in rep["cases"].values() for c in per.values()) else 0


def _bench(a) -> int:
    from .studies import bench, gradient_cost, scaling

    if a.nx is not None and min(a.nx) < 4:
        raise SystemExit(f"sph-jax bench: --nx must be >= 4, got --nx={min(a.nx)}")
    if a.rounds is not None and a.rounds < 1:
        raise SystemExit(f"sph-jax bench: --rounds must be >= 1, got --rounds={a.rounds}")
    if a.scaling and a.gradients:
        raise SystemExit("sph-jax bench: --scaling and --gradients are two runs: give one")
    stray = [f"--{k}" for k, on in (("steps", a.steps is not None),
                                    ("checkpoints", a.checkpoints != ["adjoint"])) if on]
    if stray and not a.gradients:
        raise SystemExit(f"sph-jax bench: {' and '.join(stray)} only with --gradients")
    if a.case != "cavity" and not a.scaling:
        raise SystemExit(f"sph-jax bench: --case {a.case} only with --scaling")
    dtypes = tuple(a.dtype or (("float32",) if a.gradients else ("float32", "float64")))
    if a.gradients:
        if a.nx is not None and len(a.nx) > 1:
            raise SystemExit(f"sph-jax bench: --gradients takes one --nx, got --nx={a.nx}")
        if a.steps is not None and a.steps < 1:
            raise SystemExit(f"sph-jax bench: --steps must be >= 1, got --steps={a.steps}")
        for dtype in dtypes:
            gradient_cost.gradient_cost(
                pathlib.Path(a.out) / dtype if len(dtypes) > 1 else a.out,
                nx=a.nx[0] if a.nx else 30, n_steps=a.steps or 2000, dtype=dtype,
                checkpoints=tuple(a.checkpoints), rounds=a.rounds or 3, quick=a.quick)
        print(f"wrote {a.out}/gradients.json" if len(dtypes) == 1 else
              "wrote " + ", ".join(f"{a.out}/{d}/gradients.json" for d in dtypes))
        return 0
    if a.scaling:
        scaling.scaling(a.out, nxs=tuple(a.nx or scaling.default_nxs(a.case)), dtypes=dtypes,
                        quick=a.quick, case=a.case, rounds=a.rounds or 1)
        print(f"wrote {a.out}/" + ("scaling.json" if a.case == "cavity"
                                   else f"scaling_{a.case}.json"))
        return 0
    bench.bench(a.out, nxs=tuple(a.nx or bench.NXS), dtypes=dtypes, quick=a.quick,
                pysph=a.pysph, pysph_nx=a.pysph_nx)
    print(f"wrote {a.out}/bench.json and {a.out}/pareto.png")
    return 0


def _stress(a) -> int:
    import jax

    jax.config.update("jax_enable_x64", True)  # the float64 runs; float32 ones are cast
    from .studies.stability import stress_test

    s = stress_test(a.out, quick=a.quick, max_steps=a.max_steps)["summary"]
    print(f"{s['runs']} runs, {s['unstable']} unstable, defaults stable: "
          f"{s['defaults_stable']}, {s['seconds']:.0f} s; wrote {a.out}/stability.json "
          f"and stability.png")
    return 0 if s["defaults_stable"] else 1


def _case(text: str) -> tuple[float, int]:
    """``RE:NX`` of ``--cases`` as (re, nx)."""
    try:
        re, nx = text.split(":")
        return float(re), int(nx)
    except ValueError:
        raise ValueError(f"--cases takes RE:NX pairs such as 100:50, got {text!r}") from None


def _accuracy(a) -> int:
    from .studies import accuracy

    if a.study == "budget":
        accuracy.budget(a.out, variants=a.variants)
        print(f"wrote {a.out}/budget.json and budget.md")
    elif a.study == "convergence":
        cases = None if a.cases is None else [_case(c) for c in a.cases]
        accuracy.convergence(a.out, configs=a.configs, **({"cases": cases} if cases else {}))
        print(f"wrote {a.out}/convergence.json, convergence.md and error_vs_time.png")
    elif a.study == "effective-re":
        if not a.runs:
            raise ValueError("effective-re needs --runs DIR [DIR ...], got none")
        for run in a.runs:
            f = accuracy.effective_reynolds_of_run(run, a.res and accuracy.re_range(*a.res))
            print(f"{run}: Re {f['re']:g}, effective Re {f['re_eff']:.1f} (excess viscosity "
                  f"{f['nu_num']:.3g} U L); residual at Re {f['re_nearest']:.4g}: u RMS "
                  f"{f['u_rms']:.4f}, v RMS {f['v_rms']:.4f}")
    elif a.study == "walls":
        cases = [_case(c) for c in a.cases or ("100:50", "1000:100")]
        print(accuracy.wall_consistency_table(cases, a.wall_velocities, n_fd=a.n_fd), end="")
    else:
        from .analysis import converged

        converged.main(["--grids", *map(str, a.grids), "--out", a.table])
    return 0


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="sph-jax", description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="command", required=True)
    _cavity_parser(sub)
    _cavity_parser(sub, "cube")
    _taylor_green_parser(sub)
    _poiseuille_parser(sub)
    _dam_break_parser(sub)
    w = sub.add_parser("sweep", help="the cavity at several Reynolds numbers in batched runs")
    w.add_argument("--re", type=float, nargs="+", default=[0.1, 1.0, 10.0, 100.0])
    w.add_argument("--nx", type=int, default=40)
    w.add_argument("--out", default="sweep_out")
    w.add_argument("--scheme", default="modern", choices=["modern", "thesis"])
    w.add_argument("--mode", default=None, choices=["vmap", "map"],
                   help="batching: map (default on CPU, bit-exact) or vmap (accelerators)")
    w.add_argument("--t-end", type=float, default=None, help="in units of T (default: rule)")
    w.add_argument("--t-min", type=float, default=None, help="in units of T (default: rule)")
    w.add_argument("--c0-factor", type=float, default=None, help="c0 / U (default: the rule)")
    w.add_argument("--x64", action="store_true", help="run in float64")
    w.add_argument("--distributed", action="store_true",
                   help="one of several processes (jax.distributed), set up from a cluster "
                        "launcher's environment (SLURM, Open MPI) or JAX_COORDINATOR_ADDRESS, "
                        "JAX_NUM_PROCESSES, JAX_PROCESS_ID; each runs its share of the members")
    w.add_argument("--processes", type=int, default=None,
                   help="number of processes (implies --distributed)")
    w.add_argument("--process-id", type=int, default=None, help="this process's index")
    w.add_argument("--coordinator", default=None, help="HOST:PORT of process 0")
    w.add_argument("--heartbeat-timeout", type=int, default=100,
                   help="seconds before a silent process counts as lost (default 100)")
    _run_options(w)
    st = sub.add_parser("stress", help="stability map: cavity and Taylor-Green over c0, CFL, Re, "
                        "resolution, initial disorder, float32/float64")
    st.add_argument("--out", default="stress_out")
    st.add_argument("--quick", action="store_true", help="3 values per axis, float32 (CI)")
    st.add_argument("--max-steps", type=int, default=20000)
    b = sub.add_parser("bench", help="time against error at Re = 100 over resolutions, float32 "
                       "and float64: bench.json, pareto.png")
    b.add_argument("--out", default="bench_out")
    b.add_argument("--nx", type=int, nargs="+", default=None,
                   help="resolutions (default 20 30 40 50 60 80; with --scaling 50 100 200 400)")
    b.add_argument("--dtype", nargs="+", default=None, choices=["float32", "float64"],
                   help="default float32 and float64; with --gradients float32")
    b.add_argument("--quick", action="store_true",
                   help="nx 12 and 16, float32, 3 L/U (CI); with --scaling nx 12 and 24, 20 "
                        "steps; with --gradients nx 10, 40 steps, one round")
    b.add_argument("--pysph", default=None,
                   help="path of a pysph executable: time PySPH's cavity example beside ours")
    b.add_argument("--pysph-nx", type=int, default=50)
    b.add_argument("--scaling", action="store_true",
                   help="cost per particle-step, memory, set-up and compile time against N "
                        "(studies.scaling): scaling.json")
    b.add_argument("--case", default="cavity", choices=["cavity", "taylor_green", "abc3d"],
                   help="with --scaling: the 2-D cavity, the 2-D periodic Taylor-Green "
                        "vortex, or the 3-D periodic ABC flow (default nx 32 46 67: 33k to "
                        "301k particles)")
    b.add_argument("--rounds", type=int, default=None,
                   help="with --scaling: every row this many times, the sizes in turn, each "
                        "row's best kept (default 1; this machine's speed drifts between "
                        "minutes); with --gradients: rounds of the forward run and its "
                        "derivative in turn, the best ratio kept (default 3)")
    b.add_argument("--gradients", action="store_true",
                   help="reverse and forward mode's cost against the forward run, cavity "
                        "nx = 30, 2000 steps (studies.gradient_cost): gradients.json")
    b.add_argument("--steps", type=int, default=None,
                   help="with --gradients: the rollout's steps (default 2000)")
    b.add_argument("--checkpoints", nargs="+", default=["adjoint"],
                   choices=["adjoint", "step", "nested"],
                   help="with --gradients: the reverse passes timed (default adjoint)")
    r = sub.add_parser("report", help="the thesis's validation chapter: 9 Re x 2 schemes, "
                       "vortex tables, centreline figures, deviation tables (report.md)")
    r.add_argument("--out", default="report_out")
    r.add_argument("--quick", action="store_true", help="Re 0, 10, 100 at nx = 12 (tests)")
    r.add_argument("--re", type=float, nargs="+", default=None,
                   help="subset of the thesis's Re (default all nine)")
    r.add_argument("--schemes", nargs="+", default=["thesis", "modern"],
                   choices=["thesis", "modern"])
    r.add_argument("--sampling", default="sph", choices=["sph", "strip"],
                   help="centreline values: SPH interpolation (default) or the thesis's strip "
                   "and least-squares polynomial (its section 6.2)")
    r.add_argument("--nx-thesis", type=int, default=None, help="default 40 (12 with --quick)")
    r.add_argument("--nx-modern", type=int, default=None, help="default 50 (12 with --quick)")
    r.add_argument("--rewrite", action="store_true",
                   help="re-render report.md and the figures from OUT/report.json, no runs")
    acc = sub.add_parser("accuracy", help="errors against the converged solution: the error "
                         "budget, convergence, the reference table, the walls a priori")
    acc.add_argument("study", choices=["budget", "convergence", "reference", "effective-re",
                                       "walls"])
    acc.add_argument("--out", default="accuracy_out")
    acc.add_argument("--variants", nargs="+", default=None,
                     help="budget: names in sph_jax.studies.accuracy.BUDGET (default all)")
    acc.add_argument("--configs", nargs="+", default=None,
                     help="convergence: names in sph_jax.studies.accuracy.CONFIGS")
    acc.add_argument("--cases", nargs="+", default=None, metavar="RE:NX",
                     help="convergence, walls: e.g. 100:25 100:50 (default accuracy.CASES, "
                          "walls 100:50 1000:100)")
    acc.add_argument("--wall-velocities", nargs="+", default=["linear", "quadratic"],
                     help="walls: Scene.wall_velocity values to check a priori")
    acc.add_argument("--n-fd", type=int, default=256, help="walls: the FD grid's cells per side")
    acc.add_argument("--grids", type=int, nargs=3, default=[128, 256, 512],
                     help="reference: the three finite-difference grids (cells per side)")
    acc.add_argument("--table", default="cavity_converged.csv",
                     help="reference: where to write the table")
    acc.add_argument("--runs", nargs="+", default=None, metavar="DIR",
                     help="effective-re: cavity output directories (their centrelines.csv)")
    acc.add_argument("--res", type=float, nargs=3, default=None, metavar=("FROM", "TO", "STEP"),
                     help="effective-re: the Reynolds numbers to fit, FROM to TO by STEP "
                          "(default 0.7 Re to 1.05 Re of each run, 15 values)")
    return ap


COMMANDS = {"cavity": _cavity, "cube": _cube, "taylor-green": _taylor_green,
            "poiseuille": _poiseuille, "dam-break": _dam_break,
            "sweep": _sweep, "report": _report, "bench": _bench,
            "stress": _stress, "accuracy": _accuracy}


def main(argv=None) -> int:
    args = parser().parse_args(argv)
    try:
        return COMMANDS[args.command](args)
    except (ValueError, FileExistsError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
