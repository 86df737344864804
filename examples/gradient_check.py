"""Taylor test of a cavity rollout's gradient (float64): AD against central differences.

    python examples/gradient_check.py [--steps 20] [--nx 10] [--checkpoint nested]

For h, c0, nu, alpha, beta and a random direction in all five, prints the
objective (centreline RMS error against Ghia at Re = 100), the directional
derivative by forward mode and by reverse mode, and the relative difference of
central differences at eps = 1e-2 ... 1e-6 to it (O(eps^2) until round-off).
"""

import argparse
import time

import jax

jax.config.update("jax_enable_x64", True)

import equinox as eqx  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import sph_jax  # noqa: E402
from sph_jax.analysis.gradients import direction, taylor_test  # noqa: E402
from sph_jax.analysis.observables import centreline_error, ghia_reference  # noqa: E402
from sph_jax.cases import cavity  # noqa: E402
from sph_jax.engine import neighbours as nbl  # noqa: E402

NAMES = ("h", "c0", "nu", "alpha", "beta")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--nx", type=int, default=10)
    ap.add_argument("--checkpoint", default="nested", choices=["none", "step", "nested"])
    a = ap.parse_args()
    ck = False if a.checkpoint == "none" else a.checkpoint
    scene, state, params = cavity.setup(re=100.0, nx=a.nx, artificial_viscosity=True)
    scene = nbl.allocate(scene.replace(h_max=1.2 * scene.h_max), np.asarray(state.x))
    params = eqx.tree_at(lambda p: (p.alpha, p.beta), params,
                         (jnp.asarray(0.1), jnp.asarray(0.2)))
    ref = ghia_reference(100)

    def f(p):
        s, _ = sph_jax.simulate(scene, state, p, a.steps, checkpoint=ck)
        return centreline_error(scene, s, p, ref)

    for name in NAMES + ("all",):
        t0 = time.perf_counter()
        r = taylor_test(f, params, direction(params, NAMES if name == "all" else (name,), seed=1))
        jv = abs(r["jvp"] - r["vjp"]) / abs(r["jvp"])
        errs = " ".join(f"{e:.1e}" for e in r["rel_err"])
        dt = time.perf_counter() - t0
        print(f"{name:<6} f = {r['value']:.6g}  jvp = {r['jvp']:.10g}  |jvp - vjp|/|jvp| = "
              f"{jv:.1e}  FD rel. err. (eps 1e-2..1e-6): {errs}  ({dt:.1f} s)")


if __name__ == "__main__":
    main()
