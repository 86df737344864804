"""sph_jax against PySPH's cavity example, back to back, in alternating rounds (issue 18).

    python examples/versus_pysph.py /path/to/venv/bin/pysph [--rounds 3] [--out versus_pysph.json]

Each round times, one after the other on this machine:

* PySPH 1.0b2's ``pysph run cavity --openmp --cache-nnps`` (2 threads; quintic spline at
  h = dx, c0 = 10 U, 5 wall layers; its own ``Run took`` to t = 1 L/U, after a warm-up run
  that compiles its generated code), via ``studies.bench_pysph``;
* sph_jax with PySPH's method: the quintic at h = dx with Adami's wall velocity, 3 wall
  layers (what PySPH's example computes, so steps/s compare like with like);
* sph_jax's default (Wendland C4 at h = 2 dx, quadratic wall velocity): a dearer step with
  a 1.67x longer time step, so compare it by simulated time per second (L/U per s).

sph_jax: float32, ``cases.cavity.setup(re=100, nx=50)``, the list sized as the timed
rollouts are (``studies.scaling.with_room``), 1000 spin-up steps, then one 1000-step
``simulate`` call per round (compiled before the first round). Particle-steps count every
particle, walls included, for both codes. The best of the rounds is reported.
"""

import argparse
import json
import os
import tempfile
import time

import jax

import sph_jax
from sph_jax.cases import cavity
from sph_jax.studies.bench_pysph import PYSPH_METHOD, pysph_cavity
from sph_jax.studies.scaling import with_room

CONFIGS = {"sph_jax, PySPH's method (quintic, h = dx, Adami walls)": PYSPH_METHOD,
           "sph_jax default (Wendland C4, h = 2 dx, quadratic walls)": {}}


def _prepare(options, nx, spin_up):
    scene, state, params = cavity.setup(re=100.0, nx=nx, **options)
    scene = with_room(scene, state)
    state, _ = sph_jax.simulate(scene, state, params, spin_up)
    jax.block_until_ready(sph_jax.simulate(scene, state, params, spin_up)[0])  # compile + warm
    return scene, state, params


def _time(scene, state, params, n_steps):
    t0 = time.perf_counter()
    out, _ = sph_jax.simulate(scene, state, params, n_steps)
    jax.block_until_ready(out)
    t = time.perf_counter() - t0
    if int(out.status):
        raise RuntimeError(sph_jax.describe_status(int(out.status)))
    dt = float(params.dt)
    return {"n_particles": scene.n, "n_fluid": scene.n_fluid, "dt": dt, "steps": n_steps,
            "run_s": t, "steps_per_s": n_steps / t, "particle_steps_per_s": n_steps * scene.n / t,
            "sim_time_per_s": n_steps * dt / t, "neighbour_capacity": scene.neighbour_capacity}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("pysph", help="a pysph executable (PySPH 1.0b2)")
    ap.add_argument("--nx", type=int, default=50)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--out", default="versus_pysph.json")
    a = ap.parse_args(argv)
    work = tempfile.mkdtemp(prefix="versus_pysph_")
    pysph_cavity(a.pysph, os.path.join(work, "warmup"), nx=a.nx, tf=0.01, config="openmp+cache")
    ready = {name: _prepare(opts, a.nx, a.steps) for name, opts in CONFIGS.items()}
    ref = "PySPH --openmp --cache-nnps (2 threads)"
    rounds = []
    for r in range(a.rounds):
        row = {ref: pysph_cavity(a.pysph, os.path.join(work, f"round{r}"), nx=a.nx, tf=1.0,
                                 config="openmp+cache")}
        for name, (scene, state, params) in ready.items():
            row[name] = _time(scene, state, params, a.steps)
        for name, m in row.items():
            print(f"round {r + 1}  {name:58s} {m['steps_per_s']:7.1f} steps/s  "
                  f"{m['particle_steps_per_s'] / 1e6:5.2f} M particle-steps/s  "
                  f"{m['sim_time_per_s']:.3f} L/U per s  ({m['n_particles']} particles)",
                  flush=True)
        rounds.append(row)
    best = {name: max(rd[name]["particle_steps_per_s"] for rd in rounds) for name in rounds[0]}
    best_t = {name: max(rd[name]["sim_time_per_s"] for rd in rounds) for name in rounds[0]}
    print(f"best of {a.rounds} rounds, against {ref}:")
    for name in best:
        print(f"  {name:58s} {best[name] / 1e6:5.2f} M particle-steps/s "
              f"({best[name] / best[ref]:.2f}x), {best_t[name]:.3f} L/U per s "
              f"({best_t[name] / best_t[ref]:.2f}x)")
    with open(a.out, "w") as fh:
        json.dump({"rounds": rounds, "best_particle_steps_per_s": best,
                   "best_sim_time_per_s": best_t, "device": str(jax.devices()[0])}, fh, indent=2)


if __name__ == "__main__":
    main()
