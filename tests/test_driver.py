"""The host loop (sph_jax.driver): what it hands to a sink, what it keeps, how it fails, and the
old module paths."""

import warnings

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest

import sph_jax
from sph_jax import Status
from sph_jax.cases import cavity
from sph_jax.engine.batch import stack_params


class ListSink:
    def __init__(self):
        self.reports = []

    def on_chunk(self, report):
        self.reports.append(report)


def test_the_sink_gets_every_frame_and_energy_and_keep_trims_memory():
    scene, state, params = cavity.setup(re=100.0, nx=8)
    sink = ListSink()
    res = sph_jax.run(scene, state, params, n_steps=200, chunk_steps=50, save_every=10,
                      progress=False, sink=sink, keep=25 * float(params.dt))
    assert len(sink.reports) == 4 and [r.n_steps for r in sink.reports] == [50, 100, 150, 200]
    streamed = [f for r in sink.reports for f in r.frames]
    assert len(streamed) == 20 and np.all(np.diff([float(f.t) for f in streamed]) > 0)
    times = np.concatenate([r.times for r in sink.reports])
    assert np.allclose(times, res.times) and len(res.kinetic_energy) == 20
    # the energies are 0.5 sum m |v|^2 of the frames' fluid, computed independently here
    nf = scene.n_fluid
    e = [0.5 * np.sum(np.asarray(f.m[:nf]) * np.sum(np.asarray(f.v[:nf]) ** 2, -1))
         for f in streamed]
    np.testing.assert_allclose(np.concatenate([r.energies for r in sink.reports]), e, rtol=1e-12)
    assert len(res.frames) == 3  # keep: the last 25 dt (frames at 180, 190, 200)


def test_a_run_compiles_one_chunk_program_and_gives_the_steps_of_simulate():
    """Every chunk of a run (its first, its shorter last) is one program of ``chunk_steps``
    steps with a dynamic count; the states are those of ``simulate``'s own scans, bit for bit,
    and the frames past a short chunk's last one are its final state again."""
    from sph_jax.engine import rollouts

    scene, state, params = cavity.setup(re=100.0, nx=8)
    start = rollouts.initialised(scene, state, params)
    size = rollouts._advance_chunk._cache_size()
    for n in (50, 17, 0):
        out, _ = rollouts.advance_chunk(scene, start, params, n, length=50)
        ref, _ = sph_jax.simulate(scene, start, params, n, fresh=False)
        np.testing.assert_array_equal(np.asarray(out.x), np.asarray(ref.x))
        assert int(out.step) == n
    assert rollouts._advance_chunk._cache_size() == size + 1  # one program for the three counts
    out, frames = rollouts.advance_chunk(scene, start, params, 20, length=50, save_every=10)
    assert frames.x.shape[0] == 5 and list(np.asarray(frames.step)) == [10, 20, 20, 20, 20]
    np.testing.assert_array_equal(np.asarray(frames.x[-1]), np.asarray(out.x))
    with pytest.raises(ValueError, match="n must be in"):
        rollouts.advance_chunk(scene, start, params, 51, length=50)
    # a run whose last chunk is shorter: its steps and its start are simulate's
    res = sph_jax.run(scene, state, params, n_steps=130, chunk_steps=50, progress=False)
    ref, _ = sph_jax.simulate(scene, state, params, 130)
    assert res.n_steps == 130
    np.testing.assert_allclose(np.asarray(res.state.x), np.asarray(ref.x), rtol=0, atol=1e-12)


def test_buffers_that_still_overflow_fail_with_the_bits_set():
    # the quintic: Wendland C4's support (4 dx) reaches most of an nx = 8 box from the start
    scene, state, params = cavity.setup(re=100.0, nx=8, kernel="quintic")
    # buffers exactly as full as the start needs: the first distortion of the lattice overflows
    tight = sph_jax.engine.neighbours.allocate(scene, np.asarray(state.x), capacity_multiplier=1.0,
                                               extra=0, neighbour_multiplier=1.0,
                                               neighbour_extra=0)
    res = sph_jax.run(tight, state, params, n_steps=600, chunk_steps=100, progress=False,
                      max_reallocations=0)
    assert res.failed and "still overflow after 0 reallocations" in res.message, res.message
    assert int(res.state.status) & int(Status.NEIGHBOUR_OVERFLOW | Status.CELL_OVERFLOW)
    assert "stopped at step" in res.message and res.n_steps < 600
    grown = sph_jax.run(tight, state, params, n_steps=600, chunk_steps=100, progress=False)
    assert not grown.failed and grown.n_reallocations >= 1 and grown.n_steps == 600


def test_run_sweep_checks_every_member_before_it_starts():
    scene, state, p = cavity.setup(re=100.0, nx=8)
    bad = eqx.tree_at(lambda q: q.dt, p, jnp.asarray(jnp.nan))
    with pytest.raises(ValueError, match="dt"):
        sph_jax.run_sweep(scene, state, stack_params([p, bad]), t_end=0.01, progress=False)


def test_the_old_module_paths_warn_and_give_the_new_objects():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        import sph_jax.step as old_step
        from sph_jax.runner import fit_capacity, run, simulate  # noqa: F401
    assert any(issubclass(w.category, FutureWarning) and "sph_jax.engine.step" in
               str(w.message) for w in caught)
    assert simulate is sph_jax.simulate and run is sph_jax.run
    assert fit_capacity is sph_jax.fit_capacity and old_step is sph_jax.engine.step
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        assert sph_jax.sweeps.run_sweep is sph_jax.run_sweep  # an attribute of 0.1 too
    with pytest.raises(AttributeError, match="jobs.cavity.run_times"):
        cavity.run_times(100.0)
