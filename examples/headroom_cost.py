"""Step cost of the 5 % h headroom of the default scenes (``sph_jax.cases.H_HEADROOM``).

The cavity at nx = 50, Re = 100, float32, with ``Scene.h_max = h`` and ``= 1.05 h``, buffers
fitted to a 3000-step rollout, timed in interleaved rounds (best of three):

    python examples/headroom_cost.py
"""

import time

import jax
import numpy as np

import sph_jax
from sph_jax.cases import cavity
from sph_jax.engine import neighbours as nbl
from sph_jax.engine.capacity import fit_capacity
from sph_jax.jobs.base import cast

N_STEPS, ROUNDS = 3000, 3


def main():
    scene0, state, params = cavity.setup(re=100.0, nx=50)
    state, params = cast(state, "float32"), cast(params, "float32")
    h = float(params.h)
    scenes = {}
    for name, h_max in (("h_max = h", h), ("h_max = 1.05 h", 1.05 * h)):
        sc = nbl.allocate(scene0.replace(h_max=h_max), np.asarray(state.x))
        scenes[name] = sc = fit_capacity(sc, state, params, N_STEPS)
        print(f"{name}: neighbour capacity {sc.neighbour_capacity}, cut-off "
              f"{sc.cutoff * 50:.2f} dx", flush=True)
    for sc in scenes.values():  # compile
        jax.block_until_ready(sph_jax.simulate(sc, state, params, N_STEPS)[0].x)
    rates = {k: [] for k in scenes}
    for _ in range(ROUNDS):
        for name, sc in scenes.items():
            t = time.perf_counter()
            jax.block_until_ready(sph_jax.simulate(sc, state, params, N_STEPS)[0].x)
            rates[name].append(N_STEPS / (time.perf_counter() - t))
    for name, r in rates.items():
        print(f"{name}: best {max(r):.1f} steps/s, rounds {[round(x) for x in r]}")


if __name__ == "__main__":
    main()
