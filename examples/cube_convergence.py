"""The lid-driven cube against our converged cube, from finished ``sph-jax cube`` runs.

    sph-jax cube --re 100 --nx 12 --t-end 12 --out runs/cube12      # and 16, 20, ...
    python examples/cube_convergence.py runs/cube12 runs/cube16 [--window 6 12] [--out DIR]

Each run's saved frames in the window (L/U) are averaged again and compared with
``references.cube_converged`` (``analysis.converged_cube``): the RMS and largest error of
u(y) on x = z = L/2 and v(x) on y = z = L/2 over the interior stations every L/32, and
the extrema's differences. Prints one row per run (with its steps and run time from its
summary), the observed order between successive runs, and writes
DIR/cube_convergence.json and DIR/cube_convergence.png.
"""

from __future__ import annotations

import argparse
import json
import pathlib

import jax
import numpy as np

from sph_jax.analysis import plotting, references
from sph_jax.analysis.converged_cube import EXTREMA
from sph_jax.analysis.cube import analyse_cube
from sph_jax.driver import read_frames
from sph_jax.engine.core import State
from sph_jax.jobs import base


def reanalyse(run_dir, t0, t1) -> dict:
    """The run's frames with t0 <= t <= t1, averaged and compared (``analyse_cube``)."""
    job, rec = base.load(run_dir)
    if float(job.settings.re) not in references.CUBE_CONVERGED_RES:
        raise ValueError(f"the converged cube is tabulated at Re in "
                         f"{references.CUBE_CONVERGED_RES}; {str(run_dir)!r} ran "
                         f"Re = {job.settings.re:g}")
    scene, state, params = job.build()
    f = read_frames(run_dir)
    sel = [k for k, t in enumerate(f["t"]) if t0 <= t <= t1 + 1e-9]
    if not sel:
        raise ValueError(f"no frames of {str(run_dir)!r} in the window [{t0}, {t1}]")
    dtype = np.asarray(state.x).dtype
    states = [State.create(x=f["x"][k].astype(dtype), v=f["v"][k].astype(dtype),
                           rho=f["rho"][k].astype(dtype), m=f["m"].astype(dtype),
                           kind=f["kind"], p=f["p"][k].astype(dtype)) for k in sel]
    states = [jax.tree_util.tree_map(np.asarray, s) for s in states]
    a = analyse_cube(scene, states, params, re=job.settings.re)
    summary = json.loads((pathlib.Path(run_dir) / "summary.json").read_text())
    row = {"run": str(run_dir), "nx": summary["nx"], "n_fluid": summary["n_fluid"],
           "n_wall": summary["n_wall"], "steps": summary["n_steps"],
           "t_end": summary["t_end"], "run_s": summary["run_s"],
           "compile_s": summary["compile_s"], "steady": summary["steady"],
           "window": [float(f["t"][sel[0]]), float(f["t"][sel[-1]])], "frames": len(sel),
           **{k: a[k] for k in (*EXTREMA, "symmetry_error")},
           **{k: float(v) for k, v in a["errors"].items() if k.startswith("converged_")}}
    return row, a


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+")
    ap.add_argument("--window", type=float, nargs=2, default=(6.0, 12.0))
    ap.add_argument("--out", default=".")
    a = ap.parse_args(argv)
    out = pathlib.Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    rows, curves = [], []
    for run in a.runs:
        row, an = reanalyse(run, *a.window)
        rows.append(row)
        curves.append((f"sph_jax nx = {row['nx']}", an["fine"]))
        print(f"nx {row['nx']:3d} ({row['n_fluid']} + {row['n_wall']}): {row['steps']} steps "
              f"to t = {row['t_end']:.1f}, {row['run_s']:.0f} s (compile {row['compile_s']:.0f}"
              f" s), steady {row['steady']}; window t = {row['window'][0]:.1f}-"
              f"{row['window'][1]:.1f}: u RMS {row['converged_u_rms']:.4f} (max "
              f"{row['converged_u_max']:.4f}), v RMS {row['converged_v_rms']:.4f} (max "
              f"{row['converged_v_max']:.4f}); u_min {row['u_min']:.4f} "
              f"({row['converged_u_min_diff']:+.4f}), v_max {row['v_max']:.4f} "
              f"({row['converged_v_max_diff']:+.4f}), v_min {row['v_min']:.4f} "
              f"({row['converged_v_min_diff']:+.4f}); symmetry {row['symmetry_error']:.3f} U",
              flush=True)
    for lo, hi in zip(rows, rows[1:]):
        r = np.log(hi["nx"] / lo["nx"])
        print(f"observed order nx {lo['nx']} -> {hi['nx']}: u RMS "
              f"{np.log(lo['converged_u_rms'] / hi['converged_u_rms']) / r:.2f}, v RMS "
              f"{np.log(lo['converged_v_rms'] / hi['converged_v_rms']) / r:.2f}")
    (out / "cube_convergence.json").write_text(json.dumps(rows, indent=1))
    ref = references.cube_converged(100.0)
    plotting.plot_cube_convergence(out / "cube_convergence.png", curves, ref)
    print(f"wrote {out / 'cube_convergence.json'} and {out / 'cube_convergence.png'}")


if __name__ == "__main__":
    main()
