"""What the gradient-timing examples share (imported by them; not a script).

``cavity_objective``: the rollout they differentiate - ``studies.gradient_cost``'s (the cavity
at Re = 100, buffers sized for the rollout, the centreline error against Ghia, ``checked``).
``alternated_rounds``: timed calls of several compiled programs, alternated, since this
machine's speed swings between minutes (compare programs of one round, one call).
"""

import time

import jax


def cavity_objective(nx: int, steps: int):
    """``(scene, state, params, objective)``; ``objective(checkpoint)`` is the scalar
    function of ``Params`` (``checkpoint`` as ``simulate`` takes it, or ``"none"``): the
    objective of ``sph-jax bench --gradients`` (``studies.gradient_cost``), in float64 when
    the caller has switched x64 on."""
    import sph_jax  # noqa: F401  (here, so that a caller can set jax_enable_x64 first)
    from sph_jax.studies.gradient_cost import cavity_objective as study_objective

    dtype = "float64" if jax.config.jax_enable_x64 else "float32"
    scene, state, params, objective = study_objective(nx, steps, dtype)
    return scene, state, params, lambda ck: objective(False if ck == "none" else ck)


def alternated_rounds(fns: dict, arg, rounds: int):
    """Yields, per round, ``{name: seconds}`` of one call of each of ``fns`` on ``arg``, in
    turn (compile and warm them first)."""
    for _ in range(rounds):
        took = {}
        for name, f in fns.items():
            t0 = time.perf_counter()
            jax.block_until_ready(f(arg))
            took[name] = time.perf_counter() - t0
        yield took
