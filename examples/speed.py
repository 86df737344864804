"""Steps/s and particle-steps/s of the cavity step after compilation.

Usage: python examples/speed.py [nx ...]   (default 50). Prints one line per nx and
writes speed.json in the working directory.
"""

import json
import sys
import time

import jax

import sph_jax
from sph_jax.cases import cavity
from sph_jax.studies.scaling import with_room


def measure(nx, n_steps=1000, re=100.0):
    scene, state, params = cavity.setup(re=re, nx=nx)
    scene = with_room(scene, state)  # a bare rollout cannot reallocate
    # spin up so the timed run sees a developed flow (neighbour rebuilds included)
    state, _ = sph_jax.simulate(scene, state, params, n_steps)
    t0 = time.perf_counter()
    out, _ = sph_jax.simulate(scene, state, params, n_steps)
    jax.block_until_ready(out)
    t_first = time.perf_counter() - t0  # same shapes: no recompilation
    t0 = time.perf_counter()
    out, _ = sph_jax.simulate(scene, out, params, n_steps)
    jax.block_until_ready(out)
    t = min(t_first, time.perf_counter() - t0)
    if int(out.status):  # a frozen (failed) state would time a different computation
        raise RuntimeError(f"nx = {nx}: the timed run failed at step {int(out.fail_step)}: "
                           f"{sph_jax.describe_status(int(out.status))}")
    return {"nx": nx, "n_particles": scene.n, "n_fluid": scene.n_fluid, "steps": n_steps,
            "seconds": t, "steps_per_s": n_steps / t, "particle_steps_per_s": n_steps * scene.n / t,
            "fluid_particle_steps_per_s": n_steps * scene.n_fluid / t,
            "device": str(jax.devices()[0]), "dtype": str(out.x.dtype)}


if __name__ == "__main__":
    sizes = [int(a) for a in sys.argv[1:]] or [50]
    rows = [measure(nx) for nx in sizes]
    for r in rows:
        print(f"nx = {r['nx']:4d}  N = {r['n_particles']:6d}  {r['steps_per_s']:8.1f} steps/s  "
              f"{r['particle_steps_per_s'] / 1e6:6.3f} M particle-steps/s "
              f"({r['fluid_particle_steps_per_s'] / 1e6:.3f} M fluid) "
              f"[{r['device']}, {r['dtype']}]")
    with open("speed.json", "w") as fh:
        json.dump(rows, fh, indent=2)
