"""Where a reverse-mode gradient's time goes: per step, in one process, alternated.

    python examples/gradient_cost.py [--nx 30] [--steps 1000] [--checkpoints step,nested]
        [--rounds 3]

Times, in ms per step and as a multiple of the forward rollout (best of ``--rounds``
alternated rounds, after compiling everything; this machine's speed swings between minutes,
so compare rows of one call only):

* ``forward``: the rollout that ``examples/gradient_memory.py`` differentiates (cavity
  Re = 100, buffers from ``fit_capacity``, the centreline error, ``checked``);
* ``grad <checkpoint>``: ``jax.grad`` of it, for each ``simulate(checkpoint=...)`` option
  (``none`` stores every step's residuals: about 11 MB a step at nx = 30, so keep
  ``--steps`` small with it);
* ``jvp``: forward mode, one tangent (d/dh) through the plain rollout: the cost of one
  parameter's derivative (``jax.jacfwd`` of k parameters is k of them, batched);
* ``step vjp``: one step's VJP (its forward included) on a fixed carry, scanned ``--steps``
  times with cotangents that depend on the loop (so that XLA can neither hoist nor fold
  them): a lower bound of a backward step, since what depends on the fixed positions alone
  (the list, the pair geometry) is hoisted out of the loop (single calls on a moving carry:
  about 4x the forward step, docs/performance.md).
"""

import argparse
import time

import equinox as eqx
import jax
import jax.numpy as jnp
from gradient_timing import alternated_rounds, cavity_objective


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nx", type=int, default=30)
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--checkpoints", default="step,nested")
    ap.add_argument("--rounds", type=int, default=3)
    a = ap.parse_args()
    from sph_jax.engine.rollouts import initialise
    from sph_jax.engine.step import make_step

    scene, state, params, objective = cavity_objective(a.nx, a.steps)
    fns = {"forward": jax.jit(objective(False))}
    for ck in a.checkpoints.split(","):
        fns[f"grad {ck}"] = jax.jit(jax.grad(objective(ck)))

    tangent = jax.tree_util.tree_map(jnp.zeros_like, params)
    tangent = eqx.tree_at(lambda q: q.h, tangent, jnp.ones_like(params.h))
    fns["jvp"] = jax.jit(lambda p: jax.jvp(objective(False), (p,), (tangent,)))

    step, carry = make_step(scene), initialise(scene, state, params)

    def cotangent(x, acc):
        if jnp.issubdtype(x.dtype, jnp.floating):
            return (jnp.ones_like(x) + 0.0 * acc).astype(x.dtype)
        return jnp.zeros(x.shape, jax.dtypes.float0)

    def step_vjps(p):
        def body(acc, _):
            q = eqx.tree_at(lambda r: r.h, p, p.h + 0.0 * acc)
            out, back = jax.vjp(step, carry, q)
            _, g = back(jax.tree_util.tree_map(lambda x: cotangent(x, acc), out))
            return acc + g.h, None
        return jax.lax.scan(body, jnp.zeros_like(p.h), None, length=a.steps)[0]

    fns["step vjp"] = jax.jit(step_vjps)
    for name, f in fns.items():
        t0 = time.perf_counter()
        jax.block_until_ready(f(params))
        print(f"{name}: compiled and ran once in {time.perf_counter() - t0:.1f} s", flush=True)
    best = {name: float("inf") for name in fns}
    for r, took in enumerate(alternated_rounds(fns, params, a.rounds)):
        row = []
        for name, s in took.items():
            ms = s / a.steps * 1e3
            best[name] = min(best[name], ms)
            row.append(f"{name} {ms:.3f}")
        print(f"round {r + 1}, ms per step: " + ", ".join(row), flush=True)
    print(f"nx = {a.nx}, {scene.n} particles, {a.steps} steps, best of {a.rounds}: " + ", ".join(
        f"{name} {ms:.3f} ms ({ms / best['forward']:.2f}x)" for name, ms in best.items()))


if __name__ == "__main__":
    main()
