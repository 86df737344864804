"""Steps/s of the cavity step with each speed measure switched off in turn (issue 7).

    python examples/speed_ablation.py [--nx 50 100] [--out speed_ablation.json]

Each row runs ``examples/speed.py``'s measurement (1000 spin-up steps, then the best of two
timed 1000-step runs, after compilation) in a fresh process, so that the XLA flag and the
scene options take effect from the start:

* ``default``: everything on.
* ``no_verlet_skin``: ``skin = 0``, the neighbour list rebuilt every step (the Verlet list
  with a 0.3 dx skin and a half-skin displacement check is the default).
* ``ynn_fusions``: ``SPH_JAX_KEEP_XLA_FLAGS=1``, XLA:CPU's YNNPACK fusions left on (they
  force every neighbour sum's pair arrays into memory; see the README's performance notes).

Compute only for particles that move and no wall-wall pairs are structural (fluid rows are
the only targets; wall rows hold only fluid neighbours) and have no switch; the per-commit
change of the gather/TVF/capacity work is ``git show 6b10208`` (150 -> 420 steps/s, nx = 50).
"""

import argparse
import json
import os
import subprocess
import sys

CONFIGS = {"default": ({}, {}), "no_verlet_skin": ({"skin_factor": 0.0}, {}),
           "ynn_fusions": ({}, {"SPH_JAX_KEEP_XLA_FLAGS": "1"})}

CHILD = r"""
import json, sys, time
import jax, sph_jax
from sph_jax.cases import cavity
from sph_jax.runner import fit_capacity
nx, opts = int(sys.argv[1]), json.loads(sys.argv[2])
scene, state, params = cavity.setup(re=100.0, nx=nx, **opts)
scene = fit_capacity(scene, state, [params], 3000)  # without a skin the list is tighter
state, _ = sph_jax.simulate(scene, state, params, 1000)
best = 1e9
for _ in range(2):
    t0 = time.perf_counter()
    state, _ = sph_jax.simulate(scene, state, params, 1000)
    jax.block_until_ready(state)
    best = min(best, time.perf_counter() - t0)
if int(state.status):
    raise SystemExit(f"failed: {sph_jax.describe_status(int(state.status))}")
print(json.dumps({"nx": nx, "n_particles": scene.n, "steps_per_s": 1000 / best,
                  "particle_steps_per_s": 1000 * scene.n / best}))
"""


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nx", type=int, nargs="+", default=[50, 100])
    ap.add_argument("--configs", nargs="+", default=list(CONFIGS), choices=list(CONFIGS))
    ap.add_argument("--out", default="speed_ablation.json")
    a = ap.parse_args()
    rows = []
    for name in a.configs:
        opts, env = CONFIGS[name]
        for nx in a.nx:
            p = subprocess.run([sys.executable, "-c", CHILD, str(nx), json.dumps(opts)],
                               capture_output=True, text=True, env={**os.environ, **env})
            if p.returncode:
                raise RuntimeError(f"{name} nx = {nx}: {p.stderr[-2000:]}")
            row = {"config": name, **json.loads(p.stdout.strip().splitlines()[-1])}
            rows.append(row)
            print(f"{name:>16} nx = {nx:3d}: {row['steps_per_s']:7.1f} steps/s, "
                  f"{row['particle_steps_per_s'] / 1e6:.2f} M particle-steps/s", flush=True)
    with open(a.out, "w") as fh:
        json.dump(rows, fh, indent=1)


if __name__ == "__main__":
    main()
