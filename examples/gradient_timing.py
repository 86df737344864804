"""What the gradient-timing examples share (imported by them; not a script).

``cavity_objective``: the rollout they differentiate - the cavity at Re = 100, buffers
sized for the rollout (``fit_capacity``), the centreline error against Ghia, ``checked``.
``alternated_rounds``: timed calls of several compiled programs, alternated, since this
machine's speed swings between minutes (compare programs of one round, one call).
"""

import time

import jax


def cavity_objective(nx: int, steps: int):
    """``(scene, state, params, objective)``; ``objective(checkpoint)`` is the scalar
    function of ``Params`` (``checkpoint`` as ``simulate`` takes it, or ``"none"``)."""
    import sph_jax  # here, so that a caller can set jax_enable_x64 first
    from sph_jax.analysis.gradients import checked
    from sph_jax.analysis.observables import centreline_error, ghia_reference
    from sph_jax.cases import cavity
    from sph_jax.engine.capacity import fit_capacity

    scene, state, params = cavity.setup(re=100.0, nx=nx)
    scene = fit_capacity(scene, state, params, steps)
    ref = ghia_reference(100)

    def objective(checkpoint):
        ck = False if checkpoint == "none" else checkpoint

        def f(p):
            s, _ = sph_jax.simulate(scene, state, p, steps, checkpoint=ck)
            return checked(centreline_error(scene, s, p, ref), s)
        return f

    return scene, state, params, objective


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
