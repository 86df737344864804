"""No silently wrong result: bad input raises where it enters, traced bad input sets a status
bit and freezes the member, and the causes of a failure are reported in a fixed order.

Runs under JAX's strict dtype promotion (no implicit int/float or float32/float64 mixing), in
float32, the precision the CLI runs the modern cavity in.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import sph_jax
from sph_jax.analysis.gradients import checked, direction, taylor_test
from sph_jax.analysis.observables import centreline_error, ghia_reference, kinetic_energy, psi_min
from sph_jax.cases import H_HEADROOM, cavity, poiseuille, taylor_green
from sph_jax.engine.batch import batch_params, sweep
from sph_jax.engine.core import COINCIDENT_FRACTION, Status, describe_status, first_cause
from sph_jax.engine.rollouts import relax
from sph_jax.jobs.base import cast

NX = 8


@pytest.fixture(autouse=True)
def _strict_promotion():
    with jax.numpy_dtype_promotion("strict"):
        yield


@pytest.fixture(scope="module")
def case():
    scene, state, params = cavity.setup(re=100.0, nx=NX)
    return scene, cast(state, "float32"), cast(params, "float32")


@pytest.fixture(scope="module")
def traced_run(case):
    """``params -> final state`` of 10 steps, jitted once: params arrive traced."""
    scene, state, _ = case
    return jax.jit(lambda p: sph_jax.simulate(scene, state, p, 10)[0])


def _set(params, name, value):
    leaf = getattr(params, name)
    return eqx.tree_at(lambda p: getattr(p, name), params, jnp.asarray(value, leaf.dtype))


def _with_x(state, x):
    return eqx.tree_at(lambda s: s.x, state, jnp.asarray(x, state.x.dtype))


# --- concrete input is checked wherever it enters -------------------------------------------

@pytest.mark.parametrize("name, value, words", [
    ("nu", -0.1, ">= 0"), ("c0", -1.0, "> 0"), ("dt", -1e-4, "> 0"), ("h", np.nan, "finite"),
    ("lid_velocity", np.inf, "finite"), ("alpha", -1.0, ">= 0"),
])
def test_simulate_rejects_params_changed_with_tree_at(case, name, value, words):
    # eqx.tree_at skips Params.__check_init__: simulate must check again
    scene, state, params = case
    with pytest.raises(ValueError, match=f"Params.{name} must be {words}"):
        sph_jax.simulate(scene, state, _set(params, name, value), 5)


@pytest.mark.parametrize("kw, match", [
    (dict(n_steps=-5), "n_steps must be an int >= 0"),
    (dict(n_steps=2.5), "n_steps must be an int >= 0"),
    (dict(n_steps=6, save_every=0), "save_every must be None or an int >= 1"),
])
def test_simulate_rejects_bad_step_counts(case, kw, match):
    scene, state, params = case
    n = kw.pop("n_steps")
    with pytest.raises(ValueError, match=match):
        sph_jax.simulate(scene, state, params, n, **kw)
    with pytest.raises(ValueError, match="n_steps"):
        relax(scene, state, params, -1)


def test_simulate_rejects_a_state_outside_the_box(case):
    scene, state, params = case
    x = np.asarray(state.x).copy()
    x[0] = [0.5, 2.0]  # a fluid particle above the lid's wall layers
    with pytest.raises(ValueError, match="state.x must lie inside the box"):
        sph_jax.simulate(scene, _with_x(state, x), params, 5)


def test_sweep_rejects_a_leaf_without_a_batch_axis_or_a_bad_member(case):
    scene, state, params = case
    b = batch_params(params, nu=[0.01, 0.02])
    with pytest.raises(ValueError, match="Params.h of shape"):
        sweep(scene, state, eqx.tree_at(lambda p: p.h, b, params.h), 5)
    with pytest.raises(ValueError, match="one batch size"):
        sweep(scene, state, eqx.tree_at(lambda p: p.h, b, jnp.stack([params.h] * 3)), 5)
    with pytest.raises(ValueError, match="Params.dt must be > 0"):
        sweep(scene, state, _set(b, "dt", [1e-3, -1e-3]), 5)
    with pytest.raises(ValueError, match="n_steps"):
        sweep(scene, state, b, -3)


def test_observables_reject_bad_concrete_input(case):
    scene, state, params = case
    ref = ghia_reference(100)
    with pytest.raises(ValueError, match="Params.h must be > 0"):
        centreline_error(scene, state, _set(params, "h", -1.0), ref)
    with pytest.raises(ValueError, match="velocity scale"):
        psi_min(scene, state, _set(params, "lid_velocity", 0.0))
    other = cavity.setup(re=100.0, nx=NX + 1)[1]
    with pytest.raises(ValueError, match="state.x must end in shape"):
        kinetic_energy(scene, other)


# --- traced input: a status bit, the member frozen ------------------------------------------

@pytest.mark.parametrize("name, value, bit", [
    ("nu", -0.1, Status.INVALID_PARAMS), ("c0", -1.0, Status.INVALID_PARAMS),
    ("h", np.nan, Status.INVALID_PARAMS), ("rho0", 0.0, Status.INVALID_PARAMS),
    ("dt", -1e-4, Status.TIME_REVERSED), ("dt", 0.0, Status.TIME_REVERSED),
])
def test_traced_invalid_params_set_a_bit_and_freeze_the_state(case, traced_run, name, value,
                                                                bit):
    scene, state, params = case
    out = traced_run(_set(params, name, value))
    assert int(out.status) & bit, describe_status(int(out.status))
    assert first_cause(int(out.status)) == bit
    assert float(out.t) == 0.0 and int(out.fail_step) == 0  # time did not run (backwards)
    np.testing.assert_array_equal(np.asarray(out.x), np.asarray(state.x))


def test_a_traced_invalid_member_is_frozen_alone(case):
    scene, state, params = case
    run = jax.vmap(lambda nu: sph_jax.simulate(scene, state, _set(params, "nu", nu), 10)[0])
    out = run(jnp.asarray([float(params.nu), -float(params.nu)], params.nu.dtype))
    assert [int(s) for s in out.status] == [0, int(Status.INVALID_PARAMS)]
    assert float(out.t[0]) > 0 and float(out.t[1]) == 0.0


@pytest.mark.parametrize("gap", [0.0, 1e-5, 0.5 * COINCIDENT_FRACTION])
def test_coincident_particles_are_flagged(case, gap):
    scene, state, params = case
    dx = 1.0 / NX
    x = np.asarray(state.x).copy()
    x[1] = x[0] + [gap * dx, 0.0]  # fluid particle 1 onto (or next to) particle 0
    out, _ = sph_jax.simulate(scene, _with_x(state, x), params, 10)
    assert int(out.status) & Status.COINCIDENT, describe_status(int(out.status))
    assert int(out.fail_step) == 0


@pytest.mark.parametrize("parting", [False, True])
def test_a_pair_moving_together_is_flagged_and_one_passing_by_is_not(case, parting):
    scene, state, params = case
    dx, dt = 1.0 / NX, float(params.dt)
    x, v = np.asarray(state.x).copy(), np.asarray(state.v).copy()
    x[1] = x[0] + [0.5 * COINCIDENT_FRACTION * dx, 0.0]
    v[0] = v[1] = [0.0, 0.3]  # the pair moves as one particle ...
    if parting:  # ... or passes by: 0.02 dx apart after one step
        v[1] = [0.02 * dx / dt, 0.3]
    moving = eqx.tree_at(lambda s: (s.x, s.v), state,
                         (jnp.asarray(x, state.x.dtype), jnp.asarray(v, state.v.dtype)))
    out, _ = sph_jax.simulate(scene, moving, params, 5)
    assert bool(int(out.status) & Status.COINCIDENT) == (not parting), \
        describe_status(int(out.status))


def test_a_perturbed_lattice_is_not_flagged(case):
    scene, state, params = case
    x = np.asarray(state.x).copy()
    rng = np.random.default_rng(1)
    x[: scene.n_fluid] += rng.uniform(-0.2, 0.2, (scene.n_fluid, 2)) / NX
    out, _ = sph_jax.simulate(scene, _with_x(state, x), params, 20)
    assert int(out.status) == 0, describe_status(int(out.status))


# --- the cause of a failure, in a fixed order -----------------------------------------------

def test_a_blow_up_is_named_before_the_overflow_it_brings():
    code = int(Status.NEIGHBOUR_OVERFLOW | Status.CELL_OVERFLOW | Status.NONFINITE)
    assert first_cause(code) == Status.NONFINITE
    assert describe_status(code).startswith("non-finite value")
    assert "also set: cell list overflow" in describe_status(code)
    assert first_cause(int(Status.ESCAPED | Status.SMOOTHING_LENGTH)) == Status.ESCAPED
    assert first_cause(int(Status.DENSITY_RANGE | Status.ESCAPED)) == Status.DENSITY_RANGE
    assert first_cause(0) == Status.OK


def test_run_with_one_reallocation_reports_the_blow_up(case):
    scene, state, params = case
    bad = _set(params, "dt", 40 * float(params.dt))  # far past the CFL limit: a blow-up
    with pytest.warns(sph_jax.engine.validation.TimeStepWarning):
        res = sph_jax.run(scene, state, bad, n_steps=400, chunk_steps=50, progress=False,
                          max_reallocations=1)
    code = int(res.state.status)
    assert res.failed and code & ~int(sph_jax.engine.core.OVERFLOW), describe_status(code)
    assert "buffers still overflow" not in res.message
    assert describe_status(code).split(" (also")[0] in res.message


# --- headroom for differentiating h ---------------------------------------------------------

@pytest.mark.parametrize("setup", [lambda: cavity.setup(re=100.0, nx=NX),
                                   lambda: cavity.setup(re=1.0, nx=NX, scheme="thesis"),
                                   lambda: taylor_green.setup(nx=12, relax_steps=0),
                                   lambda: poiseuille.setup(nx=8)],
                         ids=["cavity", "thesis", "taylor_green", "poiseuille"])
def test_the_cases_leave_headroom_for_h(setup):
    scene, state, params = setup()
    h = float(params.h)
    assert scene.h_max >= (1 + H_HEADROOM) * h * (1 - 1e-9)
    grown = _set(params, "h", h * (1 + 0.9 * H_HEADROOM))
    out, _ = jax.jit(lambda p: sph_jax.simulate(scene, state, p, 3))(grown)
    assert int(out.status) == 0, describe_status(int(out.status))


def test_a_finite_difference_in_h_on_the_default_cavity_matches_ad():
    # on main the +eps run froze at once (Scene.h_max = h): a derivative of a frozen state
    with jax.numpy_dtype_promotion("standard"):  # float64 (conftest), plain promotion
        scene, state, params = cavity.setup(re=100.0, nx=NX)
        tangent = direction(params, ["h"])

        @jax.jit
        def f(p):
            s, _ = sph_jax.simulate(scene, state, p, 10)
            return checked(kinetic_energy(scene, s), s)

        _, jvp = jax.jvp(f, (params,), (tangent,))
        eps = 1e-5
        shifted = [jax.tree_util.tree_map(lambda a, t, e=e: a + e * t, params, tangent)
                   for e in (eps, -eps)]
        fd = (float(f(shifted[0])) - float(f(shifted[1]))) / (2 * eps)
    assert np.isfinite(fd) and abs(fd - float(jvp)) < 1e-6 * abs(float(jvp)), (fd, float(jvp))


def test_taylor_test_refuses_a_rollout_that_froze():
    with jax.numpy_dtype_promotion("standard"):  # float64 (conftest), plain promotion
        scene, state, params = cavity.setup(re=100.0, nx=NX)

        def f(p):
            s, _ = sph_jax.simulate(scene, state, p, 5)
            return checked(kinetic_energy(scene, s), s)

        past = _set(params, "h", float(params.h) * (1 + H_HEADROOM) * 1.01)  # past h_max
        with pytest.raises(ValueError, match="froze"):
            taylor_test(f, past, direction(params, ["h"]), eps=(1e-4,))
