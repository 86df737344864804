"""Where a cavity step spends its time (issue 7's profile), per component, after compilation.

    python examples/profile_step.py [--nx 50 100] [--out profile_step.json]

Each component is jitted on its own and timed on the developed flow (1000 spin-up steps,
Re = 100, float32 unless ``JAX_ENABLE_X64=1``), best of 5 repetitions of 200 calls:

* ``step``: the whole step inside ``simulate``'s scan (the number users see);
* ``drift``: kick and drift of the fluid;
* ``verlet_check``: the displacement test that decides whether to rebuild;
* ``build``: a full neighbour-list build (cell sort, 3^d cell candidates, compaction);
* ``rates``: ``evaluate_rates`` (density, wall extrapolation, momentum);
* ``checks``: the per-step status checks (finite, density range, escape).

It also counts the rebuilds in 1000 steps, so ``build`` can be amortised: the per-step
cost of the list is ``verlet_check + build * rebuilds / steps``. The component times do
not add up to ``step`` exactly: inside the scan XLA fuses across their boundaries.
"""

import argparse
import json
import time

import jax
import numpy as np

import sph_jax
from sph_jax.cases import cavity
from sph_jax.engine import neighbours as nbl
from sph_jax.engine.rates import evaluate_rates
from sph_jax.engine.step import check_status, drift
from sph_jax.studies.scaling import with_room


def _best(fn, *args, calls=200, reps=5):
    jax.block_until_ready(fn(*args))  # compile
    best = np.inf
    for _ in range(reps):
        t0 = time.perf_counter()
        for _ in range(calls):
            out = fn(*args)
        jax.block_until_ready(out)
        best = min(best, (time.perf_counter() - t0) / calls)
    return best


def profile(nx, spin_up=1000, window=1000):
    scene, state, params = cavity.setup(re=100.0, nx=nx)
    scene = with_room(scene, state)  # a bare rollout cannot reallocate
    state, _ = sph_jax.simulate(scene, state, params, spin_up)
    nl0 = nbl.build(scene, state.x)
    t_step = np.inf
    for _ in range(3):  # the first call after compilation can be slow: best of 3
        t0 = time.perf_counter()
        out, _ = sph_jax.simulate(scene, state, params, window)
        jax.block_until_ready(out)
        t_step = min(t_step, (time.perf_counter() - t0) / window)
    if int(out.status):
        raise RuntimeError(f"nx = {nx}: {sph_jax.describe_status(int(out.status))}")
    # rebuilds in the window: rerun the scan's own loop with the list carried out
    step = sph_jax.make_step(scene)

    @jax.jit
    def count(state):
        def body(carry, _):
            return step(carry, params), None
        (s, nl), _ = jax.lax.scan(body, (state, nl0), None, length=window)
        return nl.n_builds - nl0.n_builds

    rebuilds = int(count(state))
    mid, _ = drift(scene, state, params)
    comps = {
        "drift": _best(jax.jit(lambda s: drift(scene, s, params)[0]), state),
        "verlet_check": _best(jax.jit(lambda nl, x: nbl.needs_rebuild(scene, nl, x)), nl0, mid.x),
        "build": _best(jax.jit(lambda x: nbl.build(scene, x)), mid.x),
        "rates": _best(jax.jit(lambda s, nl: evaluate_rates(scene, s, nl, params, kick=0.5)),
                       mid, nl0),
        "checks": _best(jax.jit(lambda s, nl: check_status(scene, s, params, nl.status)),
                        mid, nl0),
    }
    row = {"nx": nx, "n_particles": scene.n, "n_fluid": scene.n_fluid,
           "neighbour_capacity": scene.neighbour_capacity, "cell_capacity": scene.cell_capacity,
           "dtype": str(state.x.dtype), "step_ms": 1e3 * t_step, "rebuilds_per_1000": rebuilds,
           **{f"{k}_ms": 1e3 * v for k, v in comps.items()}}
    row["list_per_step_ms"] = row["verlet_check_ms"] + row["build_ms"] * rebuilds / window
    return row


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nx", type=int, nargs="+", default=[50, 100])
    ap.add_argument("--out", default="profile_step.json")
    a = ap.parse_args()
    rows = [profile(nx) for nx in a.nx]
    keys = ["step", "rates", "build", "drift", "verlet_check", "checks", "list_per_step"]
    print("nx    N      " + "  ".join(f"{k:>13}" for k in keys) + "  rebuilds/1000 (ms)")
    for r in rows:
        print(f"{r['nx']:<5d} {r['n_particles']:<6d} "
              + "  ".join(f"{r[k + '_ms']:13.3f}" for k in keys) + f"  {r['rebuilds_per_1000']}")
    with open(a.out, "w") as fh:
        json.dump(rows, fh, indent=1)


if __name__ == "__main__":
    main()
