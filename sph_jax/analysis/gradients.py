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
cut-off is static; the kernel uses the traced h). The neighbour buffers are
static too: size them for the whole rollout with ``engine.capacity.fit_capacity`` and
guard the objective with ``checked``, or a rollout that overflowed (frozen at
that step) is differentiated without a word.

Which mode, and how far (measured on the nx = 10 cavity at Re = 100, float64,
``examples/gradient_horizon.py``, ``examples/gradient_memory.py``):

* A handful of parameters: forward mode (``jax.jvp`` / ``jax.jacfwd``), one
  pass per direction, no stored trajectory, the same cost as ~2 forward runs.
* Many parameters or a vector-valued calibration: reverse mode
  (``jax.grad``) with ``simulate(..., checkpoint="adjoint")``: 2000 steps at
  nx = 30 in float32 peak at 1.3 GB (``"nested"`` 1.3-1.4 GB, ``"step"`` 2.3 GB,
  none 23 GB) and cost 5.7x a forward run (``"step"`` 6.1x, ``"nested"`` 7.0x;
  ``examples/gradient_cost.py``, 2026-12-21).
* Horizon: SPH particle motion is chaotic. The tangent d x / d log p grows like
  exp(lambda t) with lambda ~ 2-3 U/L here (max |dx/dlog h| / dx = 0.6 after
  200 steps = 0.4 L/U, 130 after 2 L/U, 9e3 after 4 L/U, 3e8 after 8 L/U).
  AD stays the exact derivative of the discrete map, but beyond a few L/U it
  describes one chaotic trajectory, not the flow's statistics: finite
  differences agree to 1e-8 up to ~2 L/U and to 1e-4 at 4 L/U, and not at
  all at 8 L/U. A shorter dt does not help or hurt: 2000 steps at dt / 4
  (1 L/U) check to <= 4e-5. For an objective of a statistically steady flow,
  differentiate short windows (``calibration.calibrate`` with a carry).
* Monaghan's artificial viscosity switches off for separating pairs (v.r >= 0),
  a kink: with it on, finite differences at large eps fall erratically rather
  than as eps^2 (a pair changing sides between the +eps and -eps runs).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..engine.core import Params

__all__ = ["direction", "taylor_test", "checked"]


def checked(value, state):
    """``value`` where the rollout that made ``state`` succeeded, NaN where it failed.

    ``simulate`` never raises inside jit: an overflow or blow-up only sets
    ``State.status`` and freezes the state, whose observables (and gradients)
    would then silently belong to an earlier step. Wrap an objective in this
    so the failure shows (``calibration.calibrate`` stops on a NaN loss); size
    the buffers with ``engine.capacity.fit_capacity`` first. The derivative is
    unchanged where the run succeeded.
    """
    return jnp.where(state.status == 0, value, jnp.nan)


def _finite(what, value):
    if not np.isfinite(float(value)):
        raise ValueError(f"taylor_test: {what} is {float(value)}: the rollout froze or failed "
                         "(checked() makes a failed rollout NaN; look at State.status)")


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

    Raises ``ValueError`` when ``f`` or a derivative is not finite at ``params`` or at
    a perturbed point: wrap the objective in ``checked`` so that a rollout that froze
    (an overflow, h past ``Scene.h_max``, a blow-up) shows as NaN here rather than as a
    derivative of an earlier step.
    """
    fj = jax.jit(f)
    value = fj(params)  # first, so that a run that froze is refused before any derivative
    _finite("f(params)", value)
    _, jvp = jax.jvp(fj, (params,), (tangent,))
    _finite("the JVP", jvp)
    vjp = _dot(jax.grad(fj)(params), tangent)
    _finite("the gradient", vjp)
    fd = []
    for e in eps:
        plus, minus = fj(_axpy(e, tangent, params)), fj(_axpy(-e, tangent, params))
        _finite(f"f(params + {e:g} tangent)", plus)
        _finite(f"f(params - {e:g} tangent)", minus)
        fd.append(float((plus - minus) / (2 * e)))
    jvp, vjp = float(jvp), float(vjp)
    rel = [abs(d - jvp) / max(abs(jvp), 1e-300) for d in fd]
    return {"value": float(value), "jvp": jvp, "vjp": vjp, "eps": list(eps), "fd": fd,
            "rel_err": rel}
