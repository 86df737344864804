"""Whole cavity steps with the row blocks on (the defaults) against off, in one process.

    python examples/row_blocks.py NX STEPS ROUNDS      (e.g. 200 60 3)

``Scene.row_block`` / ``Scene.build_block`` = 0 (off) against the default (blocked above
their thresholds), on the same developed state (a ``STEPS``-step spin-up), alternated
``ROUNDS`` times: M particle-steps/s, best and each round, and whether the final sums agree.
Alternating in one process is the only comparison this machine's drift allows.
"""

import sys
import time

import jax

import sph_jax
from sph_jax.cases import cavity
from sph_jax.studies.scaling import with_room


def main(nx, n, rounds):
    scene, state, params = cavity.setup(re=100.0, nx=nx)
    scene = with_room(scene, state)  # a bare rollout cannot reallocate
    off = scene.replace(row_block=0, build_block=0)
    state, _ = sph_jax.simulate(off, state, params, n)  # spin-up, compiles `off`
    jax.block_until_ready(sph_jax.simulate(scene, state, params, n)[0])  # compiles `on`
    res, sums = {"off": [], "default": []}, {}
    for _ in range(rounds):
        for name, sc in (("off", off), ("default", scene)):
            t0 = time.perf_counter()
            out, _ = sph_jax.simulate(sc, state, params, n)
            jax.block_until_ready(out)
            res[name].append(n * scene.n / (time.perf_counter() - t0) / 1e6)
            sums[name] = (float(out.x.sum()), float(out.v.sum()), int(out.status))
    print(f"nx {nx} N {scene.n}: rows per block {scene.fluid_row_block}, build rows per block "
          f"{scene.build_row_block}")
    for name, v in res.items():
        print(f"  {name:8s} best {max(v):.3f} M particle-steps/s, rounds "
              + ", ".join(f"{x:.3f}" for x in v) + f"; sums of x, v, status {sums[name]}")


if __name__ == "__main__":
    main(*(int(a) for a in sys.argv[1:4]))
