"""Static buffer sizes chosen outside ``jit``: growth after an overflow, and a fit for a rollout.

jax-md's allocate/update pattern (``partition.py``): capacities are static ``Scene`` fields,
so a kernel with too small a buffer cannot grow it; it sets ``Status`` bits
(``core.OVERFLOW``) and freezes. On the host, ``grow_buffers`` gives a scene with larger
buffers (the driver reruns the chunk with it, a recompile), and ``fit_capacity`` grows them
until a whole ``simulate`` rollout fits (for differentiating or vmapping ``simulate``
directly, where no host loop can rerun anything).
"""

from __future__ import annotations

import math

import numpy as np

from . import neighbours as nbl
from .core import OVERFLOW, Params, Scene, SimulationError, State, Status, describe_status
from .rollouts import simulate
from .validation import check_inputs

__all__ = ["grow_buffers", "fit_capacity"]


# the least growth of a capacity per reallocation: a bound on how many a run can need
MIN_GROWTH = 1.1


# each overflow bit and the capacity it grows
_FIELDS = {Status.NEIGHBOUR_OVERFLOW: "neighbour_capacity", Status.CELL_OVERFLOW: "cell_capacity",
           Status.WALL_NEIGHBOUR_OVERFLOW: "wall_neighbour_capacity"}
_GROWN = OVERFLOW & ~Status.SMOOTHING_LENGTH  # the bits of _FIELDS


def _largest(scenes, field):
    """The largest ``field`` of ``scenes`` (None where every one has None)."""
    values = [getattr(s, field) for s in scenes if getattr(s, field) is not None]
    return max(values) if values else None


def grow_buffers(scene: Scene, code: int, x) -> Scene:
    """Larger buffers after an overflow ``code`` (``Status`` bits), sized where it happened.

    ``x``: ``(N, dim)`` positions at which the buffers overflowed (a failed state is frozen
    at its last good step, whose list build overflowed), or ``(B, N, dim)`` for several
    members (the largest need of them). An overflowing capacity becomes ``allocate``'s rule
    at ``x`` (the counts there, times its small margin; jax-md's reallocation at the current
    positions), and at least ``MIN_GROWTH`` x its old value + 1. Before, it grew by 1.5x
    blindly: the cavity at nx = 50 overflowed once as its particles left the lattice (55 slots
    for 56 neighbours) and then ran with 84 slots, each one pair arithmetic every step, where
    its developed flow has at most 57 neighbours (63 slots with this rule; the cavity now
    starts with room for its disorder, ``cases.cavity.DISORDER_MARGIN``). A smoothing length past
    ``h_max`` grows the grid cut-off by 1.25x and re-sizes the buffers for it at ``x``.
    """
    x = np.asarray(x)
    xs = x.reshape((-1,) + x.shape[-2:])
    if code & Status.SMOOTHING_LENGTH:
        sized = [nbl.allocate(scene.replace(h_max=1.25 * scene.h_max), xb) for xb in xs]
        scene = sized[0].replace(**{f: _largest(sized, f) for f in _FIELDS.values()})
        code &= ~int(Status.SMOOTHING_LENGTH)
    if not code & _GROWN:
        return scene
    need = [nbl.allocate(scene, xb) for xb in xs]
    kw = {}
    for bit, field in _FIELDS.items():
        old = getattr(scene, field)
        if code & bit and old is not None:
            kw[field] = max(int(math.ceil(old * MIN_GROWTH)) + 1, _largest(need, field))
    scene = scene.replace(**kw)
    if scene.wall_neighbour_capacity is not None:  # a wall row never holds more than K
        scene = scene.replace(wall_neighbour_capacity=scene.wall_slots)
    return scene


def fit_capacity(scene: Scene, state: State, params_list, n_steps: int, *,
                 checkpoint=False, max_reallocations: int = 8) -> Scene:
    """Grow the scene's buffers until ``simulate(..., n_steps)`` does not overflow.

    Runs ``n_steps`` forward for each ``Params`` in ``params_list`` (one or several,
    e.g. the ends of a calibration's range), grows the capacities (``grow_buffers``)
    after an overflow until none is flagged, then adds one more neighbour slot of
    margin for nearby parameters. Raises ``SimulationError`` on any other failure
    (naming step and cause) or when the buffers still overflow.
    """
    if isinstance(params_list, Params):
        params_list = [params_list]
    for p in params_list:
        check_inputs(scene, state, p, capacity=False)
        for _ in range(max_reallocations + 1):
            final, _ = simulate(scene, state, p, n_steps, checkpoint=checkpoint)
            code = int(final.status)
            if code & ~int(OVERFLOW):
                raise SimulationError(f"fit_capacity: {describe_status(code)} at step "
                                      f"{int(final.fail_step)}", final)
            if not code:
                break
            scene = grow_buffers(scene, code, np.asarray(final.x))  # where it overflowed
        else:
            raise SimulationError(f"fit_capacity: still overflowing after {max_reallocations} "
                                  "reallocations", final)
    wall_k = scene.wall_neighbour_capacity
    return scene.replace(neighbour_capacity=scene.neighbour_capacity + 1,
                         wall_neighbour_capacity=None if wall_k is None else wall_k + 1)
