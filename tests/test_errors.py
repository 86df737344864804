"""Bad input raises ValueError naming the argument, at build time."""

import numpy as np
import pytest

import sph_jax
from sph_jax.cases import cavity, poiseuille, taylor_green
from sph_jax.core import Scene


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

    bad = eqx.tree_at(lambda p: p.dt, params, params.dt * 40)  # far above the CFL limit
    res = sph_jax.run(scene, state, bad, n_steps=400, chunk_steps=50, save_every=10,
                      progress=False)
    assert res.failed and "step" in res.message
    assert int(res.state.fail_step) > 0
    assert np.all(np.isfinite(np.asarray(res.state.x)))  # last good state kept
    assert all(int(f.status) == 0 for f in res.frames)
    with pytest.raises(sph_jax.SimulationError, match="step"):
        sph_jax.run(scene, state, bad, n_steps=400, chunk_steps=50, progress=False, throw=True)
