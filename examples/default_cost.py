"""Cost of the modern cavity's defaults of issue 16 (h = 1.2 dx, linear wall velocity) against
h = dx and Adami's wall velocity, back to back at nx = 50, float32.

Steps/s of 300-step ``simulate`` calls (best of two after a 300-step spin-up; the neighbour
list sized 1.3x the lattice's count, as ``studies.scaling``), every configuration in turn,
two rounds. Usage: python examples/default_cost.py
"""

import time

import jax

import sph_jax
from sph_jax.cases import cavity
from sph_jax.studies.scaling import with_room

CONFIGS = {"default (h 1.2 dx, linear walls)": {},
           "h = dx, linear walls": {"h_factor": 1.0},
           "h 1.2 dx, Adami walls": {"wall_velocity": "adami"},
           "h = dx, Adami walls (before issue 16)": {"h_factor": 1.0, "wall_velocity": "adami"}}
STEPS = 300


def timed(scene, state, params):
    t = time.perf_counter()
    out, _ = sph_jax.simulate(scene, state, params, STEPS)
    jax.block_until_ready(out)
    return out, time.perf_counter() - t


if __name__ == "__main__":
    for rnd in range(2):
        for name, kw in CONFIGS.items():
            scene, state, params = cavity.setup(re=100.0, nx=50, **kw)
            scene = with_room(scene, state)  # a bare rollout cannot reallocate
            st, _ = timed(scene, state, params)
            st, t1 = timed(scene, st, params)
            st, t2 = timed(scene, st, params)
            if int(st.status):
                raise RuntimeError(f"{name}: {sph_jax.describe_status(int(st.status))}")
            sps = STEPS / min(t1, t2)
            print(f"round {rnd}: {name}: {sps:.0f} steps/s, K = {scene.neighbour_capacity}, "
                  f"N = {scene.n}, dt = {float(params.dt):.3g}, L/U per s "
                  f"{sps * float(params.dt):.4f}", flush=True)
