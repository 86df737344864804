"""PySPH's lid-driven cavity example timed on this machine, beside ``sph-jax bench`` (issue 7).

    sph-jax bench --pysph /path/to/venv/bin/pysph --nx 50 --out DIR

PySPH (Ramachandran et al. 2021, ``pip install pysph``) ships the cavity as
``pysph run cavity``: the transport-velocity formulation (Adami et al. 2013), quintic spline,
h = dx, c0 = 10 U, Re = 100, dt = 0.25 h / (c0 + U), 5 layers of wall particles, to t = 10 L/U.
That is the method of ``scheme="modern"``, so steps/s compare like with like. PySPH
generates and compiles its kernels on the first run (cached in ``~/.pysph``); a short warm-up
run pays that, and ``Run took`` of the timed run (PySPH's own log line) excludes it.

Configurations: serial; OpenMP on ``threads`` threads (``--openmp``); either with the
neighbour list cached between the two stages of the integrator (``--cache-nnps``).
"""

from __future__ import annotations

import math
import os
import re
import subprocess
import time

__all__ = ["PYSPH_CONFIGS", "PYSPH_METHOD", "pysph_cavity", "pysph_bench"]

# ``cases.cavity.setup`` options for the method of PySPH's cavity example, which sph_jax's
# rows timed against it use: the quintic spline at h = dx with Adami's wall velocity
PYSPH_METHOD = {"kernel": "quintic", "h_factor": 1.0, "wall_velocity": "adami"}

PYSPH_CONFIGS = {"serial": [], "serial+cache": ["--cache-nnps"], "openmp": ["--openmp"],
                 "openmp+cache": ["--openmp", "--cache-nnps"]}


def _particles(nx: int) -> tuple[int, int]:
    """Fluid and wall particles of PySPH's cavity example (ghost extent 5 dx)."""
    import numpy as np

    dx = 1.0 / nx
    s = np.arange(-5 * dx - dx / 2, 1.0 + 5 * dx + dx / 2, dx)
    return nx * nx, len(s) ** 2 - nx * nx


def pysph_cavity(pysph: str, out_dir: str, *, nx: int = 50, tf: float = 1.0, config="openmp",
                 threads: int = 2, timeout: float = 3600.0) -> dict:
    """One ``pysph run cavity`` at Re = 100; returns its timings (parsed from PySPH's log)."""
    flags = PYSPH_CONFIGS[config]
    cmd = [pysph, "run", "cavity", "--nx", str(nx), "--re", "100", "--tf", str(tf),
           "--pfreq", "1000000", "-d", out_dir] + flags
    env = {**os.environ, "OMP_NUM_THREADS": str(threads)}
    t0 = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=timeout)
    wall = time.perf_counter() - t0
    text = p.stdout + p.stderr
    runs = re.findall(r"Run took: ([0-9.]+) secs", text)
    if not runs and os.path.isdir(out_dir):  # PySPH's own log (appended to across runs)
        for name in sorted(os.listdir(out_dir)):
            if name.endswith(".log"):
                with open(os.path.join(out_dir, name)) as fh:
                    runs = re.findall(r"Run took: ([0-9.]+) secs", fh.read())
    dt = re.search(r"dt = ([0-9.eE+-]+)", text)
    if p.returncode or not runs or dt is None:
        raise RuntimeError(f"pysph run cavity ({config}) failed (rc {p.returncode}):\n"
                           f"{text[-3000:]}")
    n_steps = int(math.ceil(tf / float(dt[1]) * (1 - 1e-5)))  # dt is printed with %g
    nf, nw = _particles(nx)
    run_s = float(runs[-1])
    return {"code": "pysph", "config": config, "threads": threads if "--openmp" in flags else 1,
            "nx": nx, "n_particles": nf + nw, "n_fluid": nf, "dt": float(dt[1]), "tf": tf,
            "n_steps": n_steps, "run_s": run_s, "wall_s": wall, "steps_per_s": n_steps / run_s,
            "sim_time_per_s": tf / run_s,  # L/U of simulated time per second
            "particle_steps_per_s": n_steps * (nf + nw) / run_s,
            "fluid_particle_steps_per_s": n_steps * nf / run_s, "command": " ".join(cmd)}


def pysph_bench(pysph: str, out_dir: str, *, nx: int = 50, tf: float = 1.0,
                configs=tuple(PYSPH_CONFIGS), tf_full: float | None = 10.0, log=print) -> list:
    """Every configuration for ``tf``; the fastest also to ``tf_full`` (time to solution)."""
    os.makedirs(out_dir, exist_ok=True)
    rows = []
    for config in configs:  # warm-up: PySPH compiles each configuration's code once
        pysph_cavity(pysph, os.path.join(out_dir, "warmup"), nx=nx, tf=0.01, config=config)
        r = pysph_cavity(pysph, os.path.join(out_dir, config), nx=nx, tf=tf, config=config)
        log(f"pysph {config}: {r['steps_per_s']:.0f} steps/s "
            f"({r['particle_steps_per_s'] / 1e6:.2f} M particle-steps/s, "
            f"{r['n_particles']} particles)")
        rows.append(r)
    if tf_full:
        best = max(rows, key=lambda r: r["steps_per_s"])["config"]
        r = pysph_cavity(pysph, os.path.join(out_dir, best + "_full"), nx=nx, tf=tf_full,
                         config=best)
        r["time_to_solution"] = True
        log(f"pysph {best} to t = {tf_full:g}: {r['run_s']:.0f} s ({r['steps_per_s']:.0f} "
            "steps/s)")
        rows.append(r)
    return rows
