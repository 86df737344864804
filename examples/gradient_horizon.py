"""How long a rollout can be before its gradient stops being checkable (float64).

    python examples/gradient_horizon.py [--nx 10] [--steps 20 200 1000 2000 4000]

For each horizon n (steps) and each of h, c0, nu, alpha, beta, prints
  * the forward-mode directional derivative d f / d log(p) of the centreline
    error against Ghia (Re = 100) after n steps,
  * the central finite differences at eps = 1e-2 ... 1e-6 and their relative
    difference to it (the best eps and error),
  * the tangent growth G = max_i |d x_i / d log p| / dx: how far a unit
    relative change of p moves the particles, in particle spacings.
The finite-difference error is truncation C3 eps^2 plus round-off
~1e-16 |f| G / eps; both grow with G, which grows with the horizon as the
particles' trajectories separate (SPH particle motion is chaotic), while the AD
derivative stays the exact derivative of the discrete map.
Writes the table to ``--out`` (JSON) as well.
"""

import argparse
import json
import time

import jax

jax.config.update("jax_enable_x64", True)

import equinox as eqx  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import sph_jax  # noqa: E402
from sph_jax.analysis.gradients import checked, direction  # noqa: E402
from sph_jax.analysis.observables import centreline_error, ghia_reference  # noqa: E402
from sph_jax.cases import cavity  # noqa: E402
from sph_jax.engine import neighbours as nbl  # noqa: E402
from sph_jax.engine.capacity import fit_capacity  # noqa: E402

NAMES = ("h", "c0", "nu", "alpha", "beta")
EPS = (1e-2, 3e-3, 1e-3, 3e-4, 1e-4, 3e-5, 1e-5, 1e-6)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nx", type=int, default=10)
    ap.add_argument("--steps", type=int, nargs="+", default=[20, 200, 1000, 2000, 4000])
    ap.add_argument("--out", default="gradient_horizon.json")
    ap.add_argument("--dt-scale", type=float, default=1.0,
                    help="time step / the default (0.9 of the stable one); < 1 shortens the "
                         "physical horizon of a given step count")
    ap.add_argument("--no-av", action="store_true",
                    help="without Monaghan artificial viscosity (its switch on v.r < 0 is a kink)")
    a = ap.parse_args()
    scene, state, params = cavity.setup(re=100.0, nx=a.nx, artificial_viscosity=not a.no_av)
    names = NAMES[:3] if a.no_av else NAMES
    scene = nbl.allocate(scene.replace(h_max=1.2 * scene.h_max), np.asarray(state.x))
    params = eqx.tree_at(lambda p: (p.alpha, p.beta), params,
                         (jnp.asarray(0.1), jnp.asarray(0.2)))
    params = eqx.tree_at(lambda p: p.dt, params, params.dt * a.dt_scale)
    ref = ghia_reference(100)
    dx = 1.0 / a.nx
    # the buffers are static under jit: size them for the longest rollout (with margin)
    scene = fit_capacity(scene, state, params, max(a.steps))
    print(f"nx = {a.nx}, {scene.n_fluid} fluid particles, neighbour capacity "
          f"{scene.neighbour_capacity}, dt = {float(params.dt):.3g} L/U")
    rows = []
    for n in a.steps:
        def final(p, n=n):
            return sph_jax.simulate(scene, state, p, n)[0]

        def f(p):
            s = final(p)
            return checked(centreline_error(scene, s, p, ref), s)

        fj = jax.jit(f)
        jvp_state = jax.jit(lambda p, t: jax.jvp(final, (p,), (t,))[1].x)
        jvp_f = jax.jit(lambda p, t: jax.jvp(f, (p,), (t,)))
        for name in names:
            t0 = time.perf_counter()
            t = direction(params, (name,), seed=0)
            sign = float(np.sign(getattr(t, name)))
            t = jax.tree_util.tree_map(lambda x, s=sign: s * x, t)  # d/d log p, +1
            value, jvp = jvp_f(params, t)
            growth = float(jnp.max(jnp.linalg.norm(jvp_state(params, t)[: scene.n_fluid],
                                                   axis=1))) / dx
            fd = [float((fj(jax.tree_util.tree_map(lambda x, d, e=e: x + e * d, params, t))
                         - fj(jax.tree_util.tree_map(lambda x, d, e=e: x - e * d, params, t)))
                        / (2 * e)) for e in EPS]
            rel = [abs(d - float(jvp)) / abs(float(jvp)) for d in fd]
            k = int(np.nanargmin(rel))
            rows.append({"steps": n, "param": name, "f": float(value), "jvp": float(jvp),
                         "growth": growth, "eps": list(EPS), "fd": fd, "rel_err": rel,
                         "best_eps": EPS[k], "best_rel_err": rel[k],
                         "seconds": time.perf_counter() - t0})
            print(f"n = {n:5d} {name:<6} f = {float(value):.6f} df/dlog = {float(jvp):+.6e}"
                  f"  G = {growth:9.3g}  FD rel.err " + " ".join(f"{r:.0e}" for r in rel)
                  + f"  best {rel[k]:.1e} at eps {EPS[k]:.0e}", flush=True)
    with open(a.out, "w") as fh:
        json.dump({"nx": a.nx, "artificial_viscosity": not a.no_av, "dt_scale": a.dt_scale,
                   "dt": float(params.dt), "rows": rows}, fh, indent=1)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
