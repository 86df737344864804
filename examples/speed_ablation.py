"""Steps/s of the cavity step with each speed measure switched off in turn (issue 7).

    python examples/speed_ablation.py [--nx 50 100] [--out speed_ablation.json]

Each row runs ``examples/speed.py``'s measurement (1000 spin-up steps, then the best of two
timed 1000-step runs, after compilation) in a fresh process, so that the XLA flag and the
scene options take effect from the start:

* ``default``: everything on.
* ``no_verlet_skin``: ``skin = 0``, the neighbour list rebuilt every step (the Verlet list
  with a 0.3 dx skin and a half-skin displacement check is the default).
* ``ynn_fusions``: ``SPH_JAX_KEEP_XLA_FLAGS=1``, XLA:CPU's YNNPACK fusions left on (they
  force every neighbour sum's pair arrays into memory; see ``sph_jax/_xla.py``).
* ``wall_wall_pairs``: the neighbour list keeps wall-wall pairs (``Scene.wall_wall_pairs``
  patched to True; the generalized wall BC masks them out, so the physics is unchanged and
  only their cost is measured).
* ``sort_by_cell``: ``Scene.sort_by_cell=True``, the fluid reordered by cell at each rebuild.
* ``shuffled``: the fluid rows randomly permuted at the start, the worst memory order
  (what a long, mixed run would reach without sorting).
* ``host_loop``: the jitted step called from Python once per step (Verlet list kept), with
  the status read back each step: a per-step host round trip instead of one ``lax.scan``.

Computing accelerations only for fluid rows is structural (wall rows only get the wall
extrapolation) and has no switch. The per-commit history is ``examples/speed_history.py``.
"""

import argparse
import json
import os
import subprocess
import sys

CONFIGS = {"default": ({}, {}), "no_verlet_skin": ({"skin_factor": 0.0, "_fit": True}, {}),
           "ynn_fusions": ({}, {"SPH_JAX_KEEP_XLA_FLAGS": "1"}),
           "wall_wall_pairs": ({"_wall_wall_pairs": True}, {}),
           "sort_by_cell": ({"sort_by_cell": True}, {}),
           "shuffled": ({"_shuffle": True}, {}),
           "host_loop": ({"_host_loop": True}, {})}

# the timed part, shared with speed_history.py (whose children run earlier commits' code, so
# it uses only cavity.setup and simulate): 1000 spin-up steps, best of two 1000-step runs
TIMED = r"""
state, _ = sph_jax.simulate(scene, state, params, 1000)
best = 1e9
for _ in range(2):
    t0 = time.perf_counter()
    state, _ = sph_jax.simulate(scene, state, params, 1000)
    jax.block_until_ready(state)
    best = min(best, time.perf_counter() - t0)
if int(state.status):
    raise SystemExit(f"failed: {sph_jax.describe_status(int(state.status))}")
"""

CHILD = r"""
import json, sys, time
import jax, sph_jax
from sph_jax.cases import cavity
from sph_jax.engine.capacity import fit_capacity
import numpy as np
nx, opts = int(sys.argv[1]), json.loads(sys.argv[2])
shuffle, fit = opts.pop("_shuffle", False), opts.pop("_fit", False)
host_loop = opts.pop("_host_loop", False)
if opts.pop("_wall_wall_pairs", False):
    sph_jax.Scene.wall_wall_pairs = property(lambda self: True)
scene, state, params = cavity.setup(re=100.0, nx=nx, **opts)
if shuffle:
    nf = scene.n_fluid
    perm = np.concatenate([np.random.default_rng(0).permutation(nf), np.arange(nf, scene.n)])
    state = sph_jax.engine.neighbours.permute_rows(scene, state, perm)
if fit:  # without a skin the list is tighter: size it for the whole timed run
    scene = fit_capacity(scene, state, [params], 3000)
if host_loop:  # the jitted step called from Python, Verlet list kept, status read each step
    step = sph_jax.make_step(scene)
    init = jax.jit(sph_jax.engine.rollouts.initialise, static_argnums=0)

    def host_loop(scene, state, params, n):
        carry = init(scene, state, params)
        for _ in range(n):
            carry = step(carry, params)
            if int(carry[0].status):
                break
        return carry[0], None
    sph_jax.simulate = host_loop
""" + TIMED + r"""print(json.dumps({"nx": nx, "n_particles": scene.n, "steps_per_s": 1000 / best,
                  "neighbour_capacity": scene.neighbour_capacity,
                  "particle_steps_per_s": 1000 * scene.n / best}))
"""


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nx", type=int, nargs="+", default=[50, 100])
    ap.add_argument("--configs", nargs="+", default=list(CONFIGS), choices=list(CONFIGS))
    ap.add_argument("--repeat", type=int, default=1,
                    help="rounds over all configurations; each row keeps its best round")
    ap.add_argument("--out", default="speed_ablation.json")
    a = ap.parse_args()
    rows = {}
    for name, nx in [(c, n) for _ in range(a.repeat) for c in a.configs for n in a.nx]:
        opts, env = CONFIGS[name]
        p = subprocess.run([sys.executable, "-c", CHILD, str(nx), json.dumps(opts)],
                           capture_output=True, text=True, env={**os.environ, **env})
        if p.returncode:
            raise RuntimeError(f"{name} nx = {nx}: {p.stderr[-2000:]}")
        row = {"config": name, **json.loads(p.stdout.strip().splitlines()[-1])}
        old = rows.get((name, nx))
        rows[(name, nx)] = row if old is None or row["steps_per_s"] > old["steps_per_s"] \
            else old
        print(f"{name:>16} nx = {nx:3d}: {row['steps_per_s']:7.1f} steps/s, "
              f"{row['particle_steps_per_s'] / 1e6:.2f} M particle-steps/s", flush=True)
    with open(a.out, "w") as fh:
        json.dump(list(rows.values()), fh, indent=1)
    print("best of", a.repeat, "round(s):")
    for (name, nx), row in rows.items():
        print(f"{name:>16} nx = {nx:3d}: {row['steps_per_s']:7.1f} steps/s")


if __name__ == "__main__":
    main()
