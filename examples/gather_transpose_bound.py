"""An upper bound on what a faster transpose of the neighbour gathers could save in a gradient.

    python examples/gather_transpose_bound.py [--nx 30] [--steps 1000] [--rounds 5]

Reverse mode transposes every neighbour gather ``values[idx]`` (``engine.neighbours.gather``)
into a scatter-add over the ``(N, K)`` slots. This compiles, in one process, three programs
and times them in alternated rounds (best of ``--rounds`` and each round's ratio; this
machine's speed swings between minutes, so compare within one call only):

* ``forward``: the rollout of ``gradient_timing.cavity_objective`` (the one that
  ``examples/gradient_memory.py`` differentiates);
* ``grad``: ``jax.grad`` of it with ``checkpoint="adjoint"``;
* ``grad, free transpose``: the same with every gather of ``engine.rates`` (the step's
  only neighbour gathers) that is not ``from_memory`` given a ``custom_vjp`` whose
  cotangent is a broadcast mean (no scatter): **wrong values**, the cost of a reverse pass
  whose gathers transpose for (almost) nothing - what any reverse-list gather or sorted
  segment sum could at best achieve.
"""

import argparse

import jax
import jax.numpy as jnp
import numpy as np
from gradient_timing import alternated_rounds, cavity_objective


def free_transpose(gather):
    """``gather`` with a cotangent that costs one reduction and a broadcast."""

    def cheap(values, idx, *, from_memory=False):
        if from_memory:
            return gather(values, idx, from_memory=True)
        axes = tuple(range(idx.ndim))

        @jax.custom_vjp
        def g(v, i):
            return gather(v, i)

        def fwd(v, i):
            return gather(v, i), i

        def bwd(i, ct):
            # scaled so that 1000 steps of wrong cotangents stay finite (NaN could time apart)
            s = ct.mean(axis=axes) * 1e-3
            return (jnp.broadcast_to(s, values.shape).astype(values.dtype),
                    np.zeros(i.shape, jax.dtypes.float0))

        g.defvjp(fwd, bwd)
        return g(values, idx)

    return cheap


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nx", type=int, default=30)
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--rounds", type=int, default=5)
    a = ap.parse_args()
    import sph_jax.engine.rates as rates

    scene, _, params, objective = cavity_objective(a.nx, a.steps)
    f = objective("adjoint")
    programs = {"forward": jax.jit(f).lower(params).compile(),
                "grad": jax.jit(jax.grad(f)).lower(params).compile()}
    jax.clear_caches()  # else the inner jitted step is reused, traced with the true gather
    gather, rates._gather = rates._gather, free_transpose(rates._gather)
    try:
        programs["grad, free transpose"] = jax.jit(jax.grad(f)).lower(params).compile()
    finally:
        rates._gather = gather
    for name, fn in programs.items():
        out = jax.block_until_ready(fn(params))
        print(f"{name}: " + (f"error {float(out):.6f}" if name == "forward"
                             else f"d error / d h = {float(out.h):.6g}"))
    best = dict.fromkeys(programs, np.inf)
    for r, took in enumerate(alternated_rounds(programs, params, a.rounds)):
        best = {k: min(v, took[k]) for k, v in best.items()}
        print(f"round {r}: " + ", ".join(f"{k} {v:.2f} s" for k, v in took.items())
              + f"; free / true {took['grad, free transpose'] / took['grad']:.2f}", flush=True)
    print(f"nx = {a.nx}, {scene.n} particles, {a.steps} steps, best of {a.rounds}: "
          + ", ".join(f"{k} {v:.2f} s ({v / best['forward']:.2f}x forward)"
                      for k, v in best.items()))


if __name__ == "__main__":
    main()
