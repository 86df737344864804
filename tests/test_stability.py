"""Stress-test harness: classification of stable / unstable runs with cause and step."""

import json

import jax
import jax.numpy as jnp
import numpy as np

from sph_jax.cases import cavity
from sph_jax.engine.validation import check_inputs
from sph_jax.studies import stability


def test_run_list_covers_every_axis_and_the_defaults():
    runs = stability.stress_runs()
    assert len(runs) >= 200
    assert {r.axis for r in runs} == {"default", "c0", "cfl", "re", "nx", "perturbation", "map"}
    assert {(r.case, r.dtype) for r in runs if r.axis == "default"} == {
        (c, d) for c in ("cavity", "taylor_green") for d in ("float32", "float64")}
    assert len(stability.stress_runs(quick=True)) < 40


def test_default_is_stable_and_a_slow_sound_speed_is_caught_with_its_cause(tmp_path):
    base = dict(stability.DEFAULTS["cavity"], nx=10)
    ok = stability.run_one(stability.StressRun("cavity", "float32", axis="default", **base),
                           max_steps=500)
    assert ok["stable"] and ok["cause"] is None and ok["n_steps"] == 500
    bad = stability.run_one(stability.StressRun("cavity", "float32", axis="c0",
                                                **{**base, "c0_factor": 2.0}), max_steps=500)
    assert not bad["stable"] and "wall" in bad["cause"] and 0 < bad["step"] < 500
    stability.plot_stability([ok, bad], tmp_path / "s.png")
    assert (tmp_path / "s.png").stat().st_size > 1000
    json.dumps([ok, bad])  # rows are plain JSON


def test_float32_h_of_an_unrepresentable_dx_passes_the_h_max_check():
    scene, state, params = cavity.setup(re=100.0, nx=30)  # h = 1/30 rounds up in float32

    def cast(t):
        return jax.tree_util.tree_map(
            lambda a: a.astype(jnp.float32) if jnp.issubdtype(a.dtype, jnp.floating) else a, t)

    assert float(cast(params).h) > float(np.float64(1 / 30))
    check_inputs(scene, cast(state), cast(params))


def test_through_a_wall_means_past_its_first_particle_row():
    import equinox as eqx

    from sph_jax import Status
    from sph_jax.engine.step import check_status

    for scheme, margin in (("modern", 0.5), ("thesis", 0.0)):
        scene, state, params = cavity.setup(re=100.0, nx=10, scheme=scheme)
        length = float(scene.fluid_hi[1])  # the thesis's cavity is in SI units
        dx = length / 10
        k = int(np.argmax(np.asarray(state.x[: scene.n_fluid, 1])))  # a top-row particle
        for depth in (0.3, 0.6):  # past the lid surface y = L, in dx
            moved = eqx.tree_at(lambda s: s.x, state, state.x.at[k, 1].set(length + depth * dx))
            bits = int(check_status(scene, moved, params, jnp.zeros((), jnp.int32)))
            assert bool(bits & Status.ESCAPED) == (depth > margin), (scheme, depth)
            frames = [state, moved]
            np.testing.assert_allclose(stability.wall_excursion(scene, frames), depth * dx,
                                       rtol=1e-6)
    assert stability.wall_excursion(scene, [state]) < 0  # the lattice sits inside
