"""Command line: ``sph-jax cavity --re 100 --nx 50 --out DIR`` (also ``sweep``,
``stress``, ``bench``, ``report``).

Runs the lid-driven cavity to steady state and writes ``summary.json``,
``final_state.npz``, ``centrelines.csv``, ``centrelines.png``, ``flow.png``,
``kinetic_energy.png`` (and a VTK series with ``--vtk``).
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import jax

__all__ = ["main", "run_cavity", "run_cavity_sweep"]


def run_cavity(*, re=100.0, nx=None, out="cavity_out", t_end=None, t_min=None, steady_tol=0.01,
               average_time=5.0, vtk=False, progress=True, x64=False, scheme="modern",
               **setup_options):
    """Run the cavity, analyse it, write every output; returns the summary dict.

    Times are in L/U; ``t_end`` / ``t_min`` default to ``cavity.run_times(re)``
    (40 and 10 at Re = 100, about a diffusion time at low Re). ``nx`` defaults
    to the scheme's (50 modern, 40 thesis).
    """
    import jax

    if x64:
        jax.config.update("jax_enable_x64", True)
    import numpy as np

    from . import io, plotting
    from .analysis import analyse_cavity
    from .cases import cavity
    from .runner import run

    scene, state, params = cavity.setup(re=re, nx=nx, scheme=scheme, **setup_options)
    length, lid = float(scene.fluid_hi[0]), float(params.lid_velocity)
    nx = int(round(scene.n_fluid ** 0.5))
    t_end_d, t_min_d = cavity.run_times(re)
    t_end = t_end_d if t_end is None else t_end
    t_min = t_min_d if t_min is None else t_min
    os.makedirs(out, exist_ok=True)  # only once the input is known to be valid
    dt = float(params.dt)
    t_unit = length / lid
    # one L/U per chunk, or t_end / 20 for short (low-Re) runs: the steady test
    # needs 6 chunks of history
    chunk = max(10, int(round(min(t_unit, t_end * t_unit / 20) / dt / 10)) * 10)
    save_every = chunk // 10
    print(f"cavity Re = {re:g}, nx = {nx}, scheme {scheme}: {scene.n_fluid} fluid + "
          f"{scene.n_wall + scene.n_moving} wall particles, dt = {dt:.4g}, "
          f"kernel {scene.kernel}, h = {float(params.h):.4g}, c0 = {float(params.c0):.4g}")
    t0 = time.perf_counter()
    res = run(scene, state, params, t_end=t_end * t_unit, chunk_steps=chunk,
              save_every=save_every, steady_tol=steady_tol / t_unit, steady_chunks=3,
              t_min=t_min * t_unit, progress=progress)
    wall = time.perf_counter() - t0
    print(res.message)
    t_last = float(res.state.t)
    frames = [f for f in res.frames if float(f.t) >= t_last - average_time * t_unit]
    frames = frames or [res.state]
    a = analyse_cavity(res.scene, frames, params, re=re, length=length, lid_velocity=lid)
    n_steps = int(res.state.step)
    summary = {
        "re": re, "nx": nx, "scheme": scheme, "kernel": scene.kernel,
        "n_fluid": scene.n_fluid, "n_wall": scene.n_wall + scene.n_moving,
        "dt": dt, "n_steps": n_steps, "t_end": t_last, "compile_s": res.compile_s,
        "compile_note": "wall time of the first chunk, compilation included",
        "run_s": res.run_s, "wall_s": wall,
        "steps_per_s": res.steps_per_s,
        "steady": res.steady, "failed": res.failed, "message": res.message,
        "averaged_frames": len(frames), "average_time": average_time,
        "final_energy_rate": _final_rate(res, t_unit),
        "vortex_centre": list(a["vortex_centre"]), "psi_min": a["psi_min"],
        "errors": a["errors"], "dtype": str(np.asarray(res.state.x).dtype),
    }
    summary["particle_steps_per_s"] = summary["steps_per_s"] * scene.n
    io.write_json(os.path.join(out, "summary.json"), summary)
    io.save_final_state(os.path.join(out, "final_state.npz"), res.state, h=float(params.h),
                        dx=length / nx, length=length, lid_velocity=lid, re=re)
    io.write_centrelines_csv(os.path.join(out, "centrelines.csv"), a)
    plotting.plot_centrelines(os.path.join(out, "centrelines.png"), a, re=re)
    plotting.plot_flow(os.path.join(out, "flow.png"), a)
    plotting.plot_kinetic_energy(os.path.join(out, "kinetic_energy.png"),
                                 np.asarray(res.times) / t_unit, res.kinetic_energy)
    if vtk:
        io.write_vtk_series(os.path.join(out, "vtk"), res.frames)
    _print_table(summary)
    return summary


def run_cavity_sweep(*, res=(0.1, 1.0, 10.0, 100.0), nx=40, out="sweep_out", t_end=40.0,
                     t_min=10.0, steady_tol=0.01, average_time=5.0, mode=None,
                     progress=True, **setup_options):
    """One batched run of the cavity at several Reynolds numbers; writes every output."""
    import numpy as np

    from . import io, plotting
    from .analysis import analyse_cavity
    from .cases import cavity
    from .sweeps import default_mode, run_sweep, stack_params

    mode = default_mode() if mode is None else mode
    members = []
    for re in res:  # c0 per member from cavity.sound_speed_factor (setup's default)
        members.append(cavity.setup(re=re, nx=nx, **setup_options))
    os.makedirs(out, exist_ok=True)
    scene, state = members[0][0], members[0][1]
    params = stack_params([m[2] for m in members])
    dts = np.asarray(params.dt)
    times = [cavity.run_times(re, t_end=t_end, t_min=t_min) for re in res]
    # one chunk ~ a tenth of the shortest member's run, frames every chunk / 10
    chunk = int(max(100, min(2000, round(min(t for t, _ in times) / dts.max() / 10 / 10) * 10)))
    save_every = chunk // 10
    print(f"cavity sweep Re = {list(res)}, nx = {nx}: {len(res)} members, "
          f"{scene.n} particles each, dt = {[f'{d:.3g}' for d in dts]}, mode {mode}")
    t0 = time.perf_counter()
    r = run_sweep(scene, state, params, t_end=[t for t, _ in times],
                  t_min=[m for _, m in times], chunk_steps=chunk, save_every=save_every,
                  steady_tol=[steady_tol / min(1.0, re) for re in res], mode=mode,
                  progress=progress)
    wall = time.perf_counter() - t0
    rows, analyses = [], []
    for k, re in enumerate(res):
        pk = jax.tree_util.tree_map(lambda a: a[k], params)
        info = r.members[k]
        frames = [f for f in r.frames[k] if float(f.t) >= info["t"] - min(average_time,
                                                                             0.5 * info["t"])]
        frames = frames or [r.member_state(k)]
        a = analyse_cavity(r.scene, frames, pk, re=re, n_grid=81)
        analyses.append(a)
        row = {"re": re, "c0": float(pk.c0), "dt": float(pk.dt), "n_steps": info["n_steps"],
               "t_end": info["t"], "steady": info["steady"], "failed": info["failed"],
               "message": info["message"], "vortex_centre": list(a["vortex_centre"]),
               "psi_min": a["psi_min"], "errors": a["errors"]}
        rows.append(row)
        io.write_json(os.path.join(out, f"summary_re{re:g}.json"), row)
    combined = {"nx": nx, "mode": mode, "n_devices": r.n_devices, "compile_s": r.compile_s,
                "run_s": r.run_s, "wall_s": wall, "batch_steps": r.timed_steps, "members": rows}
    io.write_json(os.path.join(out, "sweep.json"), combined)
    with open(os.path.join(out, "sweep_table.md"), "w") as fh:
        fh.write("| Re | c0 | dt | steps | t_end | steady | failed | x_c | y_c | psi_min | "
                 "ghia u RMS | ghia v RMS | botella u RMS | botella v RMS |\n")
        fh.write("|" + "---|" * 14 + "\n")
        for w in rows:
            e = w["errors"]
            cells = [f"{e[k]:.4f}" if k in e else "-" for k in
                     ("ghia_u_rms", "ghia_v_rms", "botella_u_rms", "botella_v_rms")]
            fh.write(f"| {w['re']:g} | {w['c0']:.3g} | {w['dt']:.3g} | {w['n_steps']} | "
                     f"{w['t_end']:.4g} | {w['steady']} | {w['failed']} | "
                     f"{w['vortex_centre'][0]:.4f} | "
                     f"{w['vortex_centre'][1]:.4f} | {w['psi_min']:.5f} | "
                     + " | ".join(cells) + " |\n")
    plotting.plot_sweep_centrelines(os.path.join(out, "centrelines.png"), analyses, res)
    print(open(os.path.join(out, "sweep_table.md")).read())
    for w in rows:
        if w["failed"]:
            print(f"Re = {w['re']:g}: {w['message']}")
    print(f"batch: compile {r.compile_s:.1f} s, run {r.run_s:.1f} s, wall {wall:.1f} s, "
          f"{r.n_devices} device(s)")
    return combined


def _final_rate(res, t_unit):
    """|dE/dt| / E per L/U between the last two 3-chunk windows (the steady test)."""
    from .runner import _energy_rate

    rate = _energy_rate(res.times, res.kinetic_energy, 3)
    return None if rate is None else rate * t_unit


def _print_table(s):
    e = s["errors"]
    print(f"\n{'quantity':<28}{'value':>12}")
    print(f"{'-' * 40}")
    rows = [("vortex centre x", s["vortex_centre"][0]), ("vortex centre y", s["vortex_centre"][1]),
            ("psi_min", s["psi_min"])]
    rows += [(k, v) for k, v in e.items() if isinstance(v, float)]
    rows += [("steps", s["n_steps"]), ("t_end", s["t_end"]), ("compile s", s["compile_s"]),
             ("run s", s["run_s"]), ("steps/s", s["steps_per_s"]),
             ("particle-steps/s", s["particle_steps_per_s"])]
    for k, v in rows:
        print(f"{k:<28}{v:>12.5g}")


def main(argv=None):
    parser = argparse.ArgumentParser(prog="sph-jax", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    c = sub.add_parser("cavity", help="lid-driven cavity to steady state, plots and errors")
    c.add_argument("--re", type=float, default=100.0, help="Reynolds number (default 100)")
    c.add_argument("--nx", type=int, default=None,
                   help="fluid particles per side (default: 50 modern, 40 thesis)")
    c.add_argument("--out", default="cavity_out", help="output directory")
    c.add_argument("--scheme", default="modern", choices=["modern", "thesis"],
                   help="method preset: modern (default) or the seed thesis's (Liu & Liu 2003)")
    c.add_argument("--kernel", default=None, help="kernel name (default: the scheme's)")
    c.add_argument("--h-factor", type=float, default=None, help="h / dx")
    c.add_argument("--c0-factor", type=float, default=None, help="c0 / U")
    c.add_argument("--t-end", type=float, default=None,
                   help="max time in L/U (default min(40, 2 Re + 1))")
    c.add_argument("--t-min", type=float, default=None,
                   help="earliest steady stop in L/U (default min(10, Re / 2), at least 3 "
                   "for Re >= 1)")
    c.add_argument("--steady-tol", type=float, default=0.01,
                   help="steady when |dE/dt| / E < tol (per L/U) between 3-chunk window means")
    c.add_argument("--average-time", type=float, default=5.0,
                   help="time window (L/U) of saved frames averaged for the profiles")
    c.add_argument("--vtk", action="store_true", help="write a ParaView series (vtk/frame.pvd)")
    c.add_argument("--x64", action="store_true", help="run in float64")
    c.add_argument("--no-progress", action="store_true", help="no progress bar")
    w = sub.add_parser("sweep", help="several Reynolds numbers in one batched run")
    w.add_argument("--re", type=float, nargs="+", default=[0.1, 1.0, 10.0, 100.0])
    w.add_argument("--nx", type=int, default=40)
    w.add_argument("--out", default="sweep_out")
    w.add_argument("--mode", default=None, choices=["vmap", "map"],
                   help="batching: map (default on CPU, bit-exact) or vmap (accelerators)")
    w.add_argument("--t-end", type=float, default=40.0)
    w.add_argument("--t-min", type=float, default=10.0)
    w.add_argument("--no-progress", action="store_true")
    st = sub.add_parser("stress", help="stability map: cavity and Taylor-Green over c0, CFL, Re, "
                        "resolution, initial disorder, float32/float64")
    st.add_argument("--out", default="stress_out")
    st.add_argument("--quick", action="store_true", help="3 values per axis, float32 (CI)")
    st.add_argument("--max-steps", type=int, default=20000)
    b = sub.add_parser("bench", help="time against error at Re = 100 over resolutions, float32 "
                       "and float64: bench.json, pareto.png")
    b.add_argument("--out", default="bench_out")
    b.add_argument("--nx", type=int, nargs="+", default=[20, 30, 40, 50, 60, 80])
    b.add_argument("--dtype", nargs="+", default=["float32", "float64"],
                   choices=["float32", "float64"])
    b.add_argument("--quick", action="store_true", help="nx 12 and 16, float32, 3 L/U (CI)")
    b.add_argument("--pysph", default=None,
                   help="path of a pysph executable: time PySPH's cavity example beside ours")
    b.add_argument("--pysph-nx", type=int, default=50)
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
    args = parser.parse_args(argv)
    if args.command == "report":
        jax.config.update("jax_enable_x64", True)  # the thesis's SI units need float64
        from .report import report, rewrite_report

        if args.rewrite:
            rewrite_report(args.out)
            print(f"rewrote {args.out}/report.md from report.json")
            return 0
        nx = {k: v for k, v in (("thesis", args.nx_thesis), ("modern", args.nx_modern)) if v}
        try:
            rep = report(args.out, res=args.re, schemes=tuple(args.schemes), quick=args.quick,
                         sampling=args.sampling, nx=nx)
        except ValueError as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
        print(f"wrote {args.out}/report.md ({rep['wall_s']:.0f} s)")
        return 1 if any(c["failed"] for per in rep["cases"].values() for c in per.values()) else 0
    if args.command == "bench":
        from .bench import bench

        bench(args.out, nxs=tuple(args.nx), dtypes=tuple(args.dtype), quick=args.quick,
              pysph=args.pysph, pysph_nx=args.pysph_nx)
        print(f"wrote {args.out}/bench.json and {args.out}/pareto.png")
        return 0
    if args.command == "stress":
        jax.config.update("jax_enable_x64", True)  # the float64 runs; float32 ones are cast
        from .stability import stress_test

        s = stress_test(args.out, quick=args.quick, max_steps=args.max_steps)["summary"]
        print(f"{s['runs']} runs, {s['unstable']} unstable, defaults stable: "
              f"{s['defaults_stable']}, {s['seconds']:.0f} s; wrote {args.out}/stability.json "
              f"and stability.png")
        return 0 if s["defaults_stable"] else 1
    if args.command == "sweep":
        try:
            run_cavity_sweep(res=tuple(args.re), nx=args.nx, out=args.out, t_end=args.t_end,
                             t_min=args.t_min, mode=args.mode, progress=not args.no_progress)
        except ValueError as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
        return 0
    if args.command == "cavity":
        opts = {k: v for k, v in (("kernel", args.kernel), ("h_factor", args.h_factor),
                                  ("c0_factor", args.c0_factor)) if v is not None}
        try:
            run_cavity(re=args.re, nx=args.nx, out=args.out, t_end=args.t_end, t_min=args.t_min,
                       steady_tol=args.steady_tol, average_time=args.average_time, vtk=args.vtk,
                       progress=not args.no_progress, x64=args.x64, scheme=args.scheme, **opts)
        except ValueError as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
