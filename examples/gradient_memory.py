"""Time and memory of one reverse-mode gradient through a long cavity rollout.

    /usr/bin/time -v python examples/gradient_memory.py [--nx 30] [--steps 2000]
        [--checkpoint nested|step|none] [--x64]

Prints the forward time, the gradient time (d centreline error / d Params, all
leaves) and their ratio, after compiling both; run it under ``/usr/bin/time -v``
for the peak memory ("Maximum resident set size"). The buffers are sized for
the rollout first (``fit_capacity``) and the objective is ``checked``.
"""

import argparse
import time

import jax
from gradient_timing import cavity_objective


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nx", type=int, default=30)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--checkpoint", default="nested", choices=["nested", "step", "adjoint", "none"])
    ap.add_argument("--x64", action="store_true")
    a = ap.parse_args()
    jax.config.update("jax_enable_x64", a.x64)
    scene, _, params, objective = cavity_objective(a.nx, a.steps)
    f = objective(a.checkpoint)
    fj, gj = jax.jit(f), jax.jit(jax.grad(f))
    t0 = time.perf_counter()
    jax.block_until_ready(fj(params))
    t1 = time.perf_counter()
    value = jax.block_until_ready(fj(params))
    t2 = time.perf_counter()
    jax.block_until_ready(gj(params))
    t3 = time.perf_counter()
    g = jax.block_until_ready(gj(params))
    t4 = time.perf_counter()
    print(f"nx = {a.nx}, {scene.n} particles, {a.steps} steps, checkpoint = {a.checkpoint}, "
          f"{'float64' if a.x64 else 'float32'}: error {float(value):.5f}; forward "
          f"{t2 - t1:.2f} s (first call {t1 - t0:.1f} s), gradient {t4 - t3:.2f} s (first call "
          f"{t3 - t2:.1f} s), gradient / forward = {(t4 - t3) / (t2 - t1):.2f}; "
          f"d error / d h = {float(g.h):.5g}, d error / d nu = {float(g.nu):.5g}")


if __name__ == "__main__":
    main()
