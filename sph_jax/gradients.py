"""Checking gradients of rollouts: Taylor tests and JVP/VJP consistency.

``taylor_test(f, params, tangent)`` compares the directional derivative of a
scalar ``f(params)`` from forward mode (``jax.jvp``) and reverse mode
(``jax.grad``) with central finite differences at a range of steps eps:
the finite-difference error must fall as O(eps^2) until round-off takes over,
and the best one bounds the AD error. ``direction`` builds a random tangent in
chosen ``Params`` leaves, scaled by their magnitude (a relative perturbation).

What is differentiated: everything that depends on the traced ``Params`` and
positions. The neighbour topology (which pairs are listed) is not: the search
runs on ``lax.stop_gradient`` positions, and a pair entering or leaving the
list contributes nothing at the kernel's edge, so the result is smooth anyway.
h may be differentiated as long as it stays below ``Scene.h_max`` (the grid
cut-off is static; the kernel uses the traced h).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .core import Params

__all__ = ["direction", "taylor_test"]


def direction(params: Params, names, *, seed: int = 0, relative: bool = True) -> Params:
    """A tangent of ``params``: random normal in the leaves ``names``, zero elsewhere.

    With ``relative`` each component is scaled by |value| (or 1 where the value
    is 0), so that every parameter is perturbed by a similar fraction.
    Returns a ``Params`` with the same structure and dtypes, unit norm in the
    scaled coordinates.
    """
    rng = np.random.default_rng(seed)
    r = rng.normal(size=len(names))
    r = r / np.linalg.norm(r)
    zero = jax.tree_util.tree_map(jnp.zeros_like, params)
    out = zero
    for name, ri in zip(names, r):
        if not hasattr(params, name):
            raise ValueError(f"names must be Params fields, got {name!r}")
        value = getattr(params, name)
        scale = jnp.where(jnp.abs(value) > 0, jnp.abs(value), 1.0) if relative else 1.0
        out = eqx.tree_at(lambda p, n=name: getattr(p, n), out,
                          (ri * scale * jnp.ones_like(value)).astype(value.dtype))
    return out


def _axpy(a, x: Params, y: Params) -> Params:
    return jax.tree_util.tree_map(lambda xi, yi: yi + a * xi, x, y)


def _dot(x: Params, y: Params):
    return sum(jnp.vdot(a, b) for a, b in zip(jax.tree_util.tree_leaves(x),
                                              jax.tree_util.tree_leaves(y)))


def taylor_test(f, params: Params, tangent: Params, *,
                eps=(1e-2, 1e-3, 1e-4, 1e-5, 1e-6)) -> dict:
    """Directional derivative of scalar ``f`` at ``params`` along ``tangent``, three ways.

    Returns ``{"jvp", "vjp", "value", "eps", "fd", "rel_err"}``: forward-mode
    <J, t>, reverse-mode <grad f, t>, f(params), and for each eps the central
    difference (f(p + eps t) - f(p - eps t)) / (2 eps) and its relative
    difference to the JVP. Use float64 (``jax_enable_x64``).
    """
    fj = jax.jit(f)
    value, jvp = jax.jvp(fj, (params,), (tangent,))
    grad = jax.grad(fj)(params)
    vjp = _dot(grad, tangent)
    fd = []
    for e in eps:
        fd.append(float((fj(_axpy(e, tangent, params)) - fj(_axpy(-e, tangent, params)))
                        / (2 * e)))
    jvp, vjp = float(jvp), float(vjp)
    rel = [abs(d - jvp) / max(abs(jvp), 1e-300) for d in fd]
    return {"value": float(value), "jvp": jvp, "vjp": vjp, "eps": list(eps), "fd": fd,
            "rel_err": rel}
