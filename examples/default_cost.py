"""Cost per step of the modern cavity's defaults (Wendland C4 at h = 2 dx, quadratic wall
velocity, since 2026-12-22) against the earlier ones (the quintic at h = 1.2 dx, linear wall
velocity; h = dx and Adami's wall velocity before issue 16), back to back at nx = 50, float32.
(The defaults' time step is longer: compare per unit of simulated time with dt.)

Steps/s of 300-step ``simulate`` calls (best of two after a 300-step spin-up; the neighbour
list sized 1.3x the lattice's count, as ``studies.scaling``), every configuration in turn,
two rounds. Usage: python examples/default_cost.py
"""

import time

import jax

import sph_jax
from sph_jax.cases import cavity
from sph_jax.studies.scaling import with_room

_QUINTIC = {"kernel": "quintic", "h_factor": 1.2}
CONFIGS = {"default (Wendland C4, h 2 dx, quadratic walls)": {},
           "quintic h 1.2 dx, linear walls (until 2026-12-22)": {**_QUINTIC,
                                                                 "wall_velocity": "linear"},
           "quintic h = dx, linear walls": {**_QUINTIC, "h_factor": 1.0,
                                            "wall_velocity": "linear"},
           "quintic h = dx, Adami walls (before issue 16)": {**_QUINTIC, "h_factor": 1.0,
                                                             "wall_velocity": "adami"}}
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
