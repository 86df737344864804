"""Bad input raises ValueError naming the argument, at build time."""

import numpy as np
import pytest

import sph_jax
from sph_jax.cases import cavity, poiseuille, taylor_green
from sph_jax.engine.core import Scene


@pytest.mark.parametrize("kw, name", [
    (dict(nx=0), "nx"), (dict(nx=2.5), "nx"), (dict(re=-1.0), "re"), (dict(re=0.0), "re"),
    (dict(h_factor=0.0), "h_factor"), (dict(c0_factor=-3.0), "c0_factor"),
    (dict(kernel="nope"), "kernel"), (dict(scheme="ancient"), "scheme"),
    (dict(density="guess"), "density"), (dict(cfl=float("nan")), "cfl"),
])
def test_cavity_setup_rejects(kw, name):
    with pytest.raises(ValueError, match=name):
        cavity.setup(**kw)


def test_other_cases_reject():
    with pytest.raises(ValueError, match="nu"):
        poiseuille.setup(nu=0.0)
    with pytest.raises(ValueError, match="re"):
        taylor_green.setup(re=-5.0)


def test_scene_validation():
    with pytest.raises(ValueError, match="dim"):
        Scene(dim=4, n_fluid=1)
    with pytest.raises(ValueError, match="box_hi"):
        Scene(dim=2, n_fluid=1, box_lo=(0.0, 0.0), box_hi=(1.0, -1.0))
    with pytest.raises(ValueError, match="neighbour_capacity"):
        Scene(dim=2, n_fluid=1, neighbour_capacity=0)
    for bad in (0, 2.5, True):
        with pytest.raises(ValueError, match="wall_neighbour_capacity must be None or an int >= 1"):
            Scene(dim=2, n_fluid=1, wall_neighbour_capacity=bad)


@pytest.mark.parametrize("name, value", [
    ("viscosity", "sticky"), ("eos", "ideal_gas"), ("integrator", "rk4"),
    ("smoothing_length", "adaptive"), ("wall_model", "mirror"), ("pressure_form", "weird"),
])
def test_scene_rejects_unknown_toolbox_options(name, value):
    with pytest.raises(ValueError, match=name):
        Scene(dim=2, n_fluid=1, **{name: value})


def test_artificial_eos_has_no_gamma():
    with pytest.raises(ValueError, match="gamma"):
        Scene(dim=2, n_fluid=1, eos="artificial", gamma=7.0)


@pytest.mark.parametrize("kw, name", [
    (dict(re=-1.0), "re"), (dict(nx=3), "nx"), (dict(c0_factor=0.0), "c0_factor"),
    (dict(dt_max=-1.0), "dt_max"), (dict(viscosity="sticky"), "viscosity"),
    (dict(colour="red"), "colour"),
])
def test_thesis_setup_rejects(kw, name):
    with pytest.raises(ValueError, match=name):
        cavity.setup(scheme="thesis", **kw)


def test_state_shape_mismatch():
    with pytest.raises(ValueError, match="rho"):
        sph_jax.State.create(x=np.zeros((4, 2)), v=np.zeros((4, 2)), rho=np.ones(3),
                             m=np.ones(4), kind=np.zeros(4))


def test_run_blow_up_reports_step_and_cause():
    scene, state, params = cavity.setup(re=100.0, nx=10)
    import equinox as eqx

    from sph_jax.engine.validation import TimeStepWarning

    bad = eqx.tree_at(lambda p: p.dt, params, params.dt * 40)  # far above the CFL limit
    with pytest.warns(TimeStepWarning):
        res = sph_jax.run(scene, state, bad, n_steps=400, chunk_steps=50, save_every=10,
                          progress=False)
    assert res.failed and "step" in res.message
    assert int(res.state.fail_step) > 0
    assert np.all(np.isfinite(np.asarray(res.state.x)))  # last good state kept
    assert all(int(f.status) == 0 for f in res.frames)
    with pytest.raises(sph_jax.SimulationError, match="step"), pytest.warns(TimeStepWarning):
        sph_jax.run(scene, state, bad, n_steps=400, chunk_steps=50, progress=False, throw=True)


# --- issue 7: bad input at build time ------------------------------------------------------

def _small():
    return cavity.setup(re=100.0, nx=6)


@pytest.mark.parametrize("name, value, words", [
    ("h", 0.0, "> 0"), ("h", -0.1, "> 0"), ("c0", 0.0, "> 0"), ("nu", -1e-3, ">= 0"),
    ("dt", 0.0, "> 0"), ("rho0", -1.0, "> 0"), ("alpha", -0.5, ">= 0"),
    ("xsph_eps", 1.5, "in \\[0, 1\\]"), ("h", float("nan"), "finite"),
])
def test_params_reject_out_of_range_values(name, value, words):
    kw = dict(h=0.1, c0=10.0, nu=0.01, rho0=1.0, lid_velocity=1.0, dt=1e-3,
              body_force=np.zeros(2))
    kw[name] = value
    with pytest.raises(ValueError, match=f"Params.{name} must be {words}"):
        sph_jax.Params(**kw)


def test_params_under_vmap_are_not_checked_eagerly():
    import jax
    import jax.numpy as jnp

    _, _, params = _small()
    out = jax.vmap(lambda h: sph_jax.Params(h=h, c0=params.c0, nu=params.nu, rho0=1.0,
                                             lid_velocity=1.0, dt=params.dt,
                                             body_force=jnp.zeros(2)).h)(jnp.array([0.1, 0.2]))
    assert out.shape == (2,)


def test_time_step_above_the_stable_one_warns_with_the_limit():
    import equinox as eqx

    from sph_jax.engine.validation import TimeStepWarning

    scene, state, params = _small()
    bad = eqx.tree_at(lambda p: p.dt, params, params.dt * 3)
    with pytest.warns(TimeStepWarning, match="stable time step"):
        sph_jax.run(scene, state, bad, n_steps=2, progress=False)


def test_h_above_the_grid_cut_off_is_rejected():
    import equinox as eqx

    scene, state, params = _small()
    big = eqx.tree_at(lambda p: p.h, params, params.h * 1.5)
    with pytest.raises(ValueError, match="Params.h must be <= Scene.h_max"):
        sph_jax.run(scene, state, big, n_steps=2, progress=False)


def test_traced_h_above_the_cut_off_sets_a_status_bit():
    import equinox as eqx
    import jax

    scene, state, params = _small()
    big = eqx.tree_at(lambda p: p.h, params, params.h * 1.5)
    out, _ = jax.jit(lambda p: sph_jax.simulate(scene, state, p, 2))(big)
    assert int(out.status) & sph_jax.Status.SMOOTHING_LENGTH


def test_particles_outside_the_box_are_rejected():
    import equinox as eqx

    scene, state, params = _small()
    x = np.asarray(state.x).copy()
    x[3] = [scene.box_hi[0] + 0.5, 0.5]
    with pytest.raises(ValueError, match="state.x must lie inside the box"):
        sph_jax.run(scene, eqx.tree_at(lambda s: s.x, state, x), params, n_steps=2,
                    progress=False)
    x = np.asarray(state.x).copy()
    x[0] = [-0.01, 0.5]  # in the wall layers, but a fluid particle
    with pytest.raises(ValueError, match="fluid particles must lie inside the fluid bounds"):
        sph_jax.run(scene, eqx.tree_at(lambda s: s.x, state, x), params, n_steps=2,
                    progress=False)


def test_state_of_another_scene_is_rejected():
    scene, _, params = _small()
    _, other, _ = cavity.setup(re=100.0, nx=7)
    with pytest.raises(ValueError, match="state.x must have shape"):
        sph_jax.run(scene, other, params, n_steps=2, progress=False)


def test_bad_state_values_are_rejected():
    import equinox as eqx

    scene, state, params = _small()
    rho = np.asarray(state.rho).copy()
    rho[5] = -1.0
    with pytest.raises(ValueError, match="state.rho must be > 0"):
        sph_jax.run(scene, eqx.tree_at(lambda s: s.rho, state, rho), params, n_steps=2,
                    progress=False)
    v = np.asarray(state.v).copy()
    v[2, 1] = np.nan
    with pytest.raises(ValueError, match="state.v must be finite"):
        sph_jax.run(scene, eqx.tree_at(lambda s: s.v, state, v), params, n_steps=2,
                    progress=False)


@pytest.mark.parametrize("name", ["neighbour_capacity", "cell_capacity",
                                  "wall_neighbour_capacity"])
def test_buffers_too_small_for_the_start_are_rejected(name):
    scene, state, params = _small()
    with pytest.raises(ValueError, match=f"Scene.{name} must be >= "):
        sph_jax.run(scene.replace(**{name: 2}), state, params, n_steps=2, progress=False)
