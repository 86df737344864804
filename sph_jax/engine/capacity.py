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


def grow_buffers(scene: Scene, code: int, x) -> Scene:
    """Larger buffers after an overflow ``code`` (``Status`` bits).

    Neighbour or cell capacity grows by 1.5x (+1); a smoothing length past ``h_max`` grows
    the grid cut-off by 1.25x and re-sizes the buffers for it at positions ``x`` ``(N, dim)``.
    """
    if code & Status.SMOOTHING_LENGTH:
        scene = nbl.allocate(scene.replace(h_max=1.25 * scene.h_max), x)
        code &= ~int(Status.SMOOTHING_LENGTH)
    kw = {}
    if code & Status.NEIGHBOUR_OVERFLOW:
        kw["neighbour_capacity"] = int(math.ceil(scene.neighbour_capacity * 1.5)) + 1
    if code & Status.CELL_OVERFLOW:
        kw["cell_capacity"] = int(math.ceil(scene.cell_capacity * 1.5)) + 1
    return scene.replace(**kw)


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
            scene = grow_buffers(scene, code, np.asarray(state.x))
        else:
            raise SimulationError(f"fit_capacity: still overflowing after {max_reallocations} "
                                  "reallocations", final)
    return scene.replace(neighbour_capacity=scene.neighbour_capacity + 1)
