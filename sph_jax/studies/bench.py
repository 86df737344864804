"""Benchmark: time against error for the cavity at Re = 100 (``sph-jax bench``).

``bench(out_dir)`` runs the main job (``jobs.cavity``: steady state, then
the profiles averaged over its window, against the converged solution) for every
resolution and dtype, each in its own process, so that each configuration has
its own peak memory (``ru_maxrss``) and compile time. It writes ``bench.json``
and ``pareto.png``: the centreline error against the time to solution, with
one point per resolution and dtype.

Per row:

- ``compile_s``: the first chunk's wall time, compilation included.
- ``steps_per_s`` and ``particle_steps_per_s``: after compilation.
- ``time_to_solution_s``: the whole run to steady state, analysis included.
- ``t_steady``: the time in L/U at which the steady test passed.
- ``peak_rss_mb``.
- the errors against the converged reference (``analysis.converged``): u and v RMS and max
  at Ghia's stations, the vortex-centre distance, psi_min's relative error; Ghia's u and v
  RMS and vortex-centre distance beside (``ghia_*``).

With ``pysph=PATH`` (a ``pysph`` executable) the same file also holds PySPH's cavity
example at ``pysph_nx`` in each of its configurations (``studies.bench_pysph``), rows with
``"code": "pysph"``, measured in the same call, back to back.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import resource
import sys
import time

from ..jobs import cavity
from ._child import child_row
from .bench_pysph import pysph_bench

__all__ = ["bench", "plot_pareto", "NXS", "QUICK"]

NXS = (20, 30, 40, 50, 60, 80)
# error keys of a row, each against the converged reference (``errors["converged_" + key]``)
ERRORS = ("u_rms", "u_max", "v_rms", "v_max", "vortex_distance", "psi_min_rel")
QUICK = {"nxs": (12, 16), "dtypes": ("float32",), "t_end": 3.0, "t_min": 1.0}


def _one(nx: int, dtype: str, out: str, t_end, t_min) -> dict:
    """Child process: one main-job run; prints its row as JSON on the last line."""
    t0 = time.perf_counter()
    s = cavity.run(out, force=True, progress=False, re=100.0, nx=nx, t_end=t_end, t_min=t_min,
                   dtype=dtype)
    if s["status"] not in ("steady", "completed"):
        raise RuntimeError(f"bench: nx = {nx} {dtype}: {s['message']}")
    wall = time.perf_counter() - t0
    e = s["errors"]
    return {"nx": nx, "dtype": dtype, "n_particles": s["n_fluid"] + s["n_wall"],
            "n_steps": s["n_steps"], "dt": s["dt"], "compile_s": s["compile_s"],
            "steps_per_s": s["steps_per_s"], "particle_steps_per_s": s["particle_steps_per_s"],
            "time_to_solution_s": wall, "t_steady": s["t_end"], "steady": s["steady"],
            "failed": s["failed"],
            "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
            # against the converged reference first (analysis.converged), Ghia's beside
            **{k: e[f"converged_{k}"] for k in ERRORS},
            "ghia_u_rms": e["ghia_u_rms"], "ghia_v_rms": e["ghia_v_rms"],
            "ghia_vortex_distance": e["vortex_distance"],
            "vortex_centre": s["vortex_centre"], "psi_min": s["psi_min"]}


def bench(out_dir, *, nxs=NXS, dtypes=("float32", "float64"), quick: bool = False,
          t_end=None, t_min=None, pysph: str | None = None, pysph_nx: int = 50,
          log=print) -> list[dict]:
    """Run every (nx, dtype) in a fresh process; write ``bench.json`` and ``pareto.png``.

    ``pysph``: path of a ``pysph`` executable; its cavity example at ``pysph_nx`` is timed
    after ours and added to ``bench.json``.
    """
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if quick:
        nxs, dtypes = QUICK["nxs"], QUICK["dtypes"]
        t_end, t_min = QUICK["t_end"], QUICK["t_min"]
    rows = []
    for dtype in dtypes:
        for nx in nxs:
            run_dir = out / f"nx{nx}_{dtype}"
            args = (nx, dtype, run_dir, "none" if t_end is None else t_end,
                    "none" if t_min is None else t_min)
            row = {"code": "sph_jax", **child_row("sph_jax.studies.bench", args,
                                                  f"bench: nx = {nx} {dtype}")}
            rows.append(row)
            log(f"nx = {nx:3d} {dtype}: {row['n_particles']} particles, compile "
                f"{row['compile_s']:.1f} s, {row['steps_per_s']:.0f} steps/s "
                f"({row['particle_steps_per_s'] / 1e6:.2f} M particle-steps/s), "
                f"{'steady' if row['steady'] else 'not steady'} at "
                f"t = {row['t_steady']:.1f} after {row['time_to_solution_s']:.0f} s, peak "
                f"{row['peak_rss_mb']:.0f} MB; against the converged solution u RMS "
                f"{row['u_rms']:.4f}, v RMS {row['v_rms']:.4f}, centre "
                f"{row['vortex_distance']:.4f}, psi_min {100 * row['psi_min_rel']:+.1f} % "
                f"(Ghia u {row['ghia_u_rms']:.4f}, v {row['ghia_v_rms']:.4f})")
            (out / "bench.json").write_text(json.dumps(rows, indent=1))  # keep what is done
    if pysph:
        rows += pysph_bench(pysph, str(out / "pysph"), nx=pysph_nx, log=log)
        (out / "bench.json").write_text(json.dumps(rows, indent=1))
    plot_pareto([r for r in rows if r["code"] == "sph_jax"], out / "pareto.png")
    return rows


def plot_pareto(rows, path):
    """u and v RMS error against the time to solution, one point per (nx, dtype)."""

    from ..analysis.plotting import subplots

    fig, ax = subplots(figsize=(6.5, 4.5))
    for dtype, marker in (("float32", "o"), ("float64", "s")):
        sel = sorted((r for r in rows if r["dtype"] == dtype), key=lambda r: r["nx"])
        if not sel:
            continue
        t = [r["time_to_solution_s"] for r in sel]
        for key, colour in (("u_rms", "tab:blue"), ("v_rms", "tab:orange")):
            ax.loglog(t, [r[key] for r in sel], marker=marker, color=colour,
                      ls="-" if dtype == "float32" else "--", label=f"{key[0]} RMS, {dtype}")
        for r in sel:
            ax.annotate(f"{r['nx']}", (r["time_to_solution_s"], r["u_rms"]), fontsize=7,
                        textcoords="offset points", xytext=(3, 3))
    ax.set(xlabel="time to steady solution [s] (this machine)",
           ylabel="centreline RMS error vs the converged solution",
           title="cavity Re = 100: error against time")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main(argv=None):
    if argv is None:
        argv = sys.argv[1:]
    if argv and argv[0] == "--one":
        nx, dtype, out, t_end, t_min = argv[1:6]
        f = (lambda v: None if v == "none" else float(v))
        import contextlib
        import io

        with contextlib.redirect_stdout(io.StringIO()):  # the JSON row is the only output
            row = _one(int(nx), dtype, out, f(t_end), f(t_min))
        print(json.dumps(row))
        return 0
    ap = argparse.ArgumentParser(prog="sph-jax bench", description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="bench_out")
    ap.add_argument("--nx", type=int, nargs="+", default=list(NXS))
    ap.add_argument("--dtype", nargs="+", default=["float32", "float64"],
                    choices=["float32", "float64"])
    ap.add_argument("--quick", action="store_true", help="nx 12 and 16, float32, 3 L/U (CI)")
    ap.add_argument("--pysph", default=None, help="a pysph executable: time its cavity too")
    ap.add_argument("--pysph-nx", type=int, default=50)
    a = ap.parse_args(argv)
    bench(a.out, nxs=tuple(a.nx), dtypes=tuple(a.dtype), quick=a.quick, pysph=a.pysph,
          pysph_nx=a.pysph_nx)
    print(f"wrote {a.out}/bench.json and {a.out}/pareto.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
