"""Gradient-based calibration of ``Params`` leaves with optax, and their identifiability.

``calibrate(loss, params, names)`` minimises a scalar ``loss(params)`` over the
leaves ``names`` (e.g. ``("alpha", "beta")``) with an optax optimiser (Adam by
default), in unconstrained coordinates theta that keep them positive:
``p = exp(theta)`` (``transform="log"``) or ``p = softplus(theta)``
(``"softplus"``). Each iteration is one ``jax.value_and_grad`` of the loss (a
rollout and its reverse pass), so use a checkpointed ``simulate`` inside it.

``gauss_newton(residuals, params, names)`` is the curvature of the
least-squares loss 0.5 |r(theta)|^2 at a zero-residual point (where it equals
the Hessian): J^T J with J = d r / d theta by forward mode (one JVP per
name, no stored trajectory). Its eigenvalues say which combinations of the
parameters the data can identify: a relative change delta in theta_k changes
the RMS residual by about sqrt(lambda_k / M) delta (M residuals).
"""

from __future__ import annotations

import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax

from ..cases import cavity
from ..engine.core import Params
from ..engine.rollouts import simulate
from ..engine.step import stable_dt

__all__ = ["to_unconstrained", "from_unconstrained", "calibrate", "gauss_newton"]

TRANSFORMS = ("log", "softplus")


def _check(params: Params, names, transform: str):
    if transform not in TRANSFORMS:
        raise ValueError(f"transform must be one of {list(TRANSFORMS)}, "
                         f"got transform={transform!r}")
    names = tuple(names)
    if not names:
        raise ValueError("names must name at least one Params field, got names=()")
    for n in names:
        if not hasattr(params, n):
            raise ValueError(f"names must be Params fields, got {n!r}")
        if not float(getattr(params, n)) > 0:
            raise ValueError(f"{n} must be > 0 to be calibrated in {transform} coordinates, "
                             f"got {n}={float(getattr(params, n))!r}")
    return names


def to_unconstrained(params: Params, names, transform: str = "log") -> jax.Array:
    """theta ``(len(names),)``: log p or softplus^-1 p = log(expm1 p) of the named leaves."""
    names = _check(params, names, transform)
    p = jnp.stack([jnp.asarray(getattr(params, n)) for n in names])
    return jnp.log(p) if transform == "log" else jnp.log(jnp.expm1(p))


def _constrain(theta, transform: str):
    return jnp.exp(theta) if transform == "log" else jax.nn.softplus(theta)


def from_unconstrained(theta, params: Params, names, transform: str = "log") -> Params:
    """``params`` with the named leaves set to exp(theta) or softplus(theta) (traceable)."""
    p = _constrain(theta, transform)
    vals = tuple(p[k].astype(jnp.asarray(getattr(params, n)).dtype)
                 for k, n in enumerate(names))
    return eqx.tree_at(lambda q: tuple(getattr(q, n) for n in names), params, vals)


def calibrate(loss, params: Params, names, *, n_iter: int = 100, optimizer=None,
              transform: str = "log", rtol: float | None = None, callback=None,
              carry=None) -> dict:
    """Minimise ``loss(params)`` over the leaves ``names`` with optax.

    Args:
      loss: ``Params -> scalar``, differentiable (e.g. the centreline error of a
        ``simulate`` rollout); with ``carry``, ``(Params, carry) -> (scalar,
        new_carry)``: the carry (e.g. the ``State`` a rollout window ended at)
        is passed to the next iteration and not differentiated.
      params: the starting point (the named leaves must be > 0).
      n_iter: at most this many optimiser steps (>= 1).
      optimizer: an ``optax.GradientTransformation`` acting on theta
        (default ``optax.adam(0.1)``: steps of ~10 % in the parameters).
      transform: ``"log"`` or ``"softplus"`` (positivity).
      rtol: stop when every named parameter changed by less than ``rtol``
        (relative) over the last 5 steps; ``None`` runs all ``n_iter``.
      callback: ``callback(k, loss, values)`` after each step (host side).
      carry: the first carry, or ``None`` (a plain loss).
    Returns ``{"params", "names", "loss", "values", "grad", "seconds", "carry"}``: the
    final ``Params``, and per evaluated iterate (the start included) the loss,
    the named values ``(n, len(names))``, d loss / d theta and the wall time
    since the start.
    """
    names = _check(params, names, transform)
    if int(n_iter) < 1:
        raise ValueError(f"n_iter must be >= 1, got n_iter={n_iter!r}")
    opt = optax.adam(0.1) if optimizer is None else optimizer

    with_carry = carry is not None

    @jax.jit
    def value_and_grad(theta, c):
        def f(t):
            p = from_unconstrained(t, params, names, transform)
            return loss(p, c) if with_carry else (loss(p), c)

        return jax.value_and_grad(f, has_aux=True)(theta)

    @jax.jit
    def update(theta, state, g):
        upd, state = opt.update(g, state, theta)
        return optax.apply_updates(theta, upd), state

    theta = to_unconstrained(params, names, transform)
    state = opt.init(theta)
    hist = {"loss": [], "values": [], "grad": [], "seconds": []}
    t0 = time.perf_counter()
    for k in range(int(n_iter) + 1):
        (val, new_carry), g = value_and_grad(theta, carry)
        vals = np.asarray(_constrain(theta, transform))
        for key, x in (("loss", float(val)), ("values", vals), ("grad", np.asarray(g)),
                       ("seconds", time.perf_counter() - t0)):
            hist[key].append(x)
        if not np.isfinite(float(val)) or not np.all(np.isfinite(np.asarray(g))):
            raise FloatingPointError(f"calibrate: loss or gradient not finite at iteration {k} "
                                     f"({dict(zip(names, vals.tolist()))}, loss={float(val)})")
        if callback is not None:
            callback(k, float(val), dict(zip(names, vals.tolist())))
        if k == int(n_iter):
            break
        if rtol is not None and k >= 5:
            recent = np.asarray(hist["values"][-6:])
            if np.all(np.abs(recent - recent[-1]) <= rtol * np.abs(recent[-1])):
                break
        theta, state = update(theta, state, g)
        carry = new_carry
    return {"params": from_unconstrained(theta, params, names, transform), "names": names,
            "carry": new_carry if with_carry else None,
            "loss": np.asarray(hist["loss"]), "values": np.asarray(hist["values"]),
            "grad": np.asarray(hist["grad"]), "seconds": np.asarray(hist["seconds"])}


def gauss_newton(residuals, params: Params, names, *, transform: str = "log") -> dict:
    """Gauss-Newton curvature J^T J of 0.5 |residuals(params)|^2 in theta coordinates.

    ``residuals``: ``Params -> (M,)``. J = d r / d theta is built column by
    column with ``jax.jvp`` (forward mode). Returns ``{"jac" (M, n), "matrix"
    (n, n), "eigenvalues" (ascending), "eigenvectors" (columns), "names"}``.
    """
    names = _check(params, names, transform)
    theta = to_unconstrained(params, names, transform)
    fn = jax.jit(lambda t: residuals(from_unconstrained(t, params, names, transform)))
    cols = []
    for k in range(len(names)):
        e = jnp.zeros_like(theta).at[k].set(1.0)
        cols.append(np.asarray(jax.jvp(fn, (theta,), (e,))[1]))
    jac = np.stack(cols, axis=1)
    mat = jac.T @ jac
    lam, vec = np.linalg.eigh(mat)
    return {"jac": jac, "matrix": mat, "eigenvalues": lam, "eigenvectors": vec, "names": names}


def cavity_av_problem(re: float = 100.0, nx: int = 20, *, t_end: float = 10.0,
                      alpha: float = 1.0, beta: float = 0.0, alpha_max: float = 1.0,
                      checkpoint="adjoint", **options):
    """The cavity with Monaghan artificial viscosity as its only dissipation.

    The modern scheme (``cavity.setup``) with ``viscosity="none"`` and
    ``artificial_viscosity=True``: the viscous stress is Monaghan's Pi_ij alone,
    whose continuum limit in 2-D is a viscosity nu ~ alpha h c0 / 8 (Monaghan
    2005 Rep. Prog. Phys. 68:1703 eq. 4.8, for pairs without the v.r < 0
    switch). ``re`` only sets c0 (``sound_speed_factor``) and the Ghia case to
    compare with; the time step is fixed for every alpha <= ``alpha_max`` (and
    beta <= alpha_max), so the step count is static across a calibration.

    Returns ``(scene, state, params, n_steps, rollout)`` with
    ``rollout(params) -> final State`` after ``n_steps`` steps to ``t_end`` (L/U)
    (``simulate`` with ``checkpoint``: by default ``"adjoint"``, the package's own reverse
    pass, which is reverse mode only; give ``checkpoint=False`` for ``jax.jvp``, e.g.
    ``gauss_newton``, which needs no checkpointing).
    """
    scene, state, params = cavity.setup(re=re, nx=nx, viscosity="none",
                                        artificial_viscosity=True, **options)
    if not 0 <= alpha <= alpha_max or not 0 <= beta <= alpha_max:
        raise ValueError(f"alpha and beta must be in [0, alpha_max={alpha_max}], got "
                         f"alpha={alpha!r}, beta={beta!r}")
    # beta's own limit is 1.2 beta max|mu| (Monaghan 1992 sec. 10), with |mu| ~ h |grad v|
    # << c0 at low Mach: stable_dt's c0 (1 + 1.2 (alpha + beta)) would overcharge it.
    worst = eqx.tree_at(lambda p: p.alpha, params, jnp.asarray(alpha_max, params.h.dtype))
    dt = 0.9 * stable_dt(scene, worst, float(params.lid_velocity))
    params = eqx.tree_at(lambda p: (p.alpha, p.beta, p.dt), params,
                         tuple(jnp.asarray(v, params.h.dtype) for v in (alpha, beta, dt)))
    n_steps = int(np.ceil(t_end / dt))

    def rollout(p):
        return simulate(scene, state, p, n_steps, checkpoint=checkpoint)[0]

    return scene, state, params, n_steps, rollout
