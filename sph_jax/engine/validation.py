"""Build-time checks of a (scene, state, params) triple: a clear ``ValueError``, not NaNs later.

``check_params`` runs when a ``Params`` is constructed with concrete values
(``Params.__check_init__``); ``check_inputs`` and ``check_time_step`` are
called by ``run`` (and ``check_inputs`` by ``fit_capacity``) before anything
is compiled. Every message names the argument, its value and the valid range.
Traced values (inside ``jit``, ``grad``, ``vmap``) cannot be checked here: the
step's status bits report what goes wrong there (an h past ``Scene.h_max``
included), and ``gradients.checked`` makes an objective NaN.
"""

from __future__ import annotations

import warnings

import numpy as np

from .neighbours import allocate
from .ranges import check_params, concrete
from .step import stable_dt

__all__ = ["check_params", "check_state", "check_inputs", "check_time_step", "check_steps",
           "check_batch", "check_rollout", "check_shapes", "check_dim", "TimeStepWarning"]


class TimeStepWarning(UserWarning):
    """``Params.dt`` is above the stable time step (``stable_dt``)."""


def check_state(scene, state, *, margin: float = 0.0) -> None:
    """Shapes consistent with the scene; particles inside the box (and the fluid
    inside its bounds, widened by ``margin`` [m]); finite positions, velocities and
    positive density and mass."""
    n, dim = scene.n, scene.dim
    for name, shape in (("x", (n, dim)), ("v", (n, dim)), ("rho", (n,)), ("m", (n,)),
                        ("kind", (n,))):
        got = tuple(getattr(state, name).shape)
        if got != shape:
            raise ValueError(f"state.{name} must have shape {shape} for this scene "
                             f"(n = {n} particles, dim = {dim}), got state.{name}.shape={got}")
    if not all(concrete(getattr(state, k)) for k in ("x", "v", "rho", "m")):
        return
    x = np.asarray(state.x)
    for name in ("x", "v"):
        a = np.asarray(getattr(state, name))
        if not np.all(np.isfinite(a)):
            i = int(np.argwhere(~np.isfinite(a))[0, 0])
            raise ValueError(f"state.{name} must be finite, got state.{name}[{i}]={a[i]}")
    for name in ("rho", "m"):
        a = np.asarray(getattr(state, name))
        if not np.all(a > 0):
            i = int(np.argmin(a))
            raise ValueError(f"state.{name} must be > 0, got state.{name}[{i}]={a[i]!r}")
    closed = ~np.asarray(scene.periodic)
    for what, pts, (lo, hi) in (
            ("state.x must lie inside the box [box_lo, box_hi]", x, (scene.box_lo, scene.box_hi)),
            ("fluid particles must lie inside the fluid bounds", x[: scene.n_fluid],
             (np.subtract(scene.fluid_bounds[0], margin), np.add(scene.fluid_bounds[1], margin)))):
        out = np.any(((pts < np.asarray(lo)) | (pts > np.asarray(hi))) & closed, axis=1)
        if out.any():
            i = int(np.argmax(out))
            raise ValueError(f"{what} = [{tuple(lo)}, {tuple(hi)}] on non-periodic axes, got "
                             f"state.x[{i}]={pts[i]} ({int(out.sum())} particles outside)")


def check_inputs(scene, state, params, *, capacity: bool = True) -> None:
    """``check_state``, ``check_params``, h against the static grid, and (with
    ``capacity``) the neighbour and cell buffers against the initial positions."""
    check_state(scene, state)
    check_params(params)
    _check_h(scene, params)
    if capacity and concrete(state.x):
        sized = allocate(scene, np.asarray(state.x), capacity_multiplier=1.0, extra=0,
                             neighbour_multiplier=1.0, neighbour_extra=0)
        for name in ("neighbour_capacity", "cell_capacity", "wall_neighbour_capacity"):
            need, have = getattr(sized, name), getattr(scene, name)
            if have is not None and need is not None and need > have:
                raise ValueError(
                    f"Scene.{name} must be >= {need} (what the initial positions already need), "
                    f"got {name}={have}; size it with neighbours.allocate(scene, state.x)")


def check_shapes(scene, state) -> None:
    """``state``'s arrays fit the scene: ``x``/``v`` ``(..., n, dim)``, ``rho``/``m`` ``(..., n)``
    (a leading frame or batch axis allowed). For observables, which may see frames."""
    n, dim = scene.n, scene.dim
    for name, tail in (("x", (n, dim)), ("v", (n, dim)), ("rho", (n,)), ("m", (n,))):
        got = tuple(getattr(state, name).shape)
        if got[len(got) - len(tail):] != tail or len(got) < len(tail):
            raise ValueError(f"state.{name} must end in shape {tail} for this scene (n = {n} "
                             f"particles, dim = {dim}), got state.{name}.shape={got}")


def check_steps(n_steps, save_every=None) -> None:
    """``n_steps`` a non-negative int; ``save_every`` None or a positive int dividing it."""
    if isinstance(n_steps, bool) or not isinstance(n_steps, (int, np.integer)) or n_steps < 0:
        raise ValueError(f"n_steps must be an int >= 0, got n_steps={n_steps!r}")
    if save_every is not None and (isinstance(save_every, bool)
                                   or not isinstance(save_every, (int, np.integer))
                                   or save_every < 1 or n_steps % save_every):
        raise ValueError(f"save_every must be None or an int >= 1 dividing n_steps = {n_steps}, "
                         f"got save_every={save_every!r}")


def check_rollout(scene, state, params, n_steps, save_every=None) -> None:
    """What ``simulate`` checks of concrete inputs (traced ones pass: the status bits
    report them): the step counts, the state (fluid within ``Scene.escape_margin`` of its
    bounds, as a continued run may be), the parameters, and h against the grid."""
    check_steps(n_steps, save_every)
    check_state(scene, state, margin=scene.escape_margin)
    check_params(params)
    _check_h(scene, params)


def check_batch(params_batch, state=None, n=None) -> int:
    """Every ``Params`` leaf has the same leading batch axis B >= 1 (``body_force``:
    ``(B, dim)``); a batched ``state`` has it too. Returns B."""
    sizes = {}
    for name in params_batch.__dataclass_fields__:
        leaf = getattr(params_batch, name)
        unbatched = 1 if name == "body_force" else 0
        if leaf.ndim != unbatched + 1:
            raise ValueError(
                f"every Params leaf needs a leading batch axis (use batch_params or "
                f"stack_params), got Params.{name} of shape {tuple(leaf.shape)}")
        sizes[name] = int(leaf.shape[0])
    if len(set(sizes.values())) != 1 or min(sizes.values()) < 1:
        raise ValueError(f"the Params leaves must share one batch size B >= 1, got {sizes}")
    b = sizes["h"]
    if state is not None and state.x.ndim == 3 and state.x.shape[0] != b:
        raise ValueError(f"a batched state must have the batch size B = {b} of the Params, "
                         f"got state.x.shape={tuple(state.x.shape)}")
    return b


def _check_h(scene, params) -> None:
    if concrete(params.h):
        h = float(np.max(np.asarray(params.h)))
        if h > scene.h_max * (1 + 1e-6):  # float32 rounding of h itself
            raise ValueError(
                f"Params.h must be <= Scene.h_max = {scene.h_max} (the grid's cells are "
                f"cut-off = support x h_max + skin = {scene.cutoff:.4g} wide, so a kernel of "
                f"support {scene.support} x h = {scene.support * h:.4g} would miss neighbours), "
                f"got h={h}; raise h_max and call neighbours.allocate")


def check_dim(scene, what: str, dims=(2,)) -> None:
    """``ValueError`` unless ``scene.dim`` is in ``dims``: ``what`` (a function or case that
    is written for those dimensions only) names itself in the message."""
    if scene.dim not in dims:
        raise ValueError(f"{what} works on {' or '.join(f'{d}-D' for d in dims)} scenes only, "
                         f"got Scene(dim={scene.dim})")


def check_time_step(scene, params, u_max: float, *, rule: str = "cfl") -> float:
    """Warn (``TimeStepWarning``) when ``params.dt`` exceeds ``stable_dt``; return the limit."""
    limit = stable_dt(scene, params, u_max, rule=rule)
    dt = float(np.max(np.asarray(params.dt)))
    if dt > limit * (1 + 1e-6):
        warnings.warn(f"Params.dt = {dt:.4g} is {dt / limit:.2f}x the stable time step "
                      f"{limit:.4g} (stable_dt, rule={rule!r}, u_max={u_max:.3g}); expect a "
                      "blow-up", TimeStepWarning, stacklevel=3)
    return limit
