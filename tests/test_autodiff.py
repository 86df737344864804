"""grad and vmap over Params through every public run function."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import sph_jax
from sph_jax.analysis import sample_velocity
from sph_jax.cases import cavity, poiseuille, taylor_green

N = 6


def _loss(scene, state):
    pts = jnp.asarray([[0.5, 0.25], [0.5, 0.75], [0.25, 0.5]])

    @jax.jit
    def f(params):
        s, _ = sph_jax.simulate(scene, state, params, N)
        return jnp.sum(sample_velocity(scene, s, params, pts) ** 2) + jnp.sum(s.v[:5] ** 2)

    return f


def test_grad_cavity_every_param_is_finite_and_matches_fd():
    scene, state, params = cavity.setup(re=100.0, nx=8)
    state, _ = sph_jax.simulate(scene, state, params, 60)  # a developed flow to start from
    f = _loss(scene, state)
    g = jax.grad(f)(params)
    for name in ("h", "c0", "nu", "lid_velocity", "p_background", "dt"):
        x0 = getattr(params, name)
        eps = 1e-6 * float(x0)
        up = eqx.tree_at(lambda q: getattr(q, name), params, x0 + eps)
        dn = eqx.tree_at(lambda q: getattr(q, name), params, x0 - eps)
        fd = (f(up) - f(dn)) / (2 * eps)
        assert np.isfinite(getattr(g, name)), name
        assert abs(float(fd)) > 1e-8, name  # the parameter does change the loss
        np.testing.assert_allclose(getattr(g, name), fd, rtol=1e-4, atol=1e-9, err_msg=name)


@pytest.mark.parametrize("case", [
    "taylor_green",  # periodic, no walls: a path the cavity's gradient tests do not take
    # walls with a body force: the cavity's wall paths, checked against finite differences above
    pytest.param("poiseuille", marks=pytest.mark.slow)])
def test_grad_poiseuille_and_taylor_green_smoke(case):
    mod, kw = {"poiseuille": (poiseuille, dict(nu=1.0, u_max=1.0, nx=6)),
               "taylor_green": (taylor_green, dict(re=100.0, nx=12))}[case]
    scene, state, params = mod.setup(**kw)
    g = jax.grad(lambda p: jnp.sum(sph_jax.simulate(scene, state, p, N)[0].v ** 2))(params)
    leaves = jax.tree_util.tree_leaves(g)
    assert all(np.all(np.isfinite(x)) for x in leaves)
    assert abs(float(g.nu)) > 0


def test_vmap_over_params_equals_loop():
    scene, state, params = cavity.setup(re=100.0, nx=8)
    nus = jnp.asarray([0.01, 0.02, 0.05])
    batch = eqx.tree_at(lambda p: p.nu, params, nus)
    axes = eqx.tree_at(lambda p: p.nu, jax.tree_util.tree_map(lambda _: None, params), 0,
                       is_leaf=lambda x: x is None)
    out, _ = jax.vmap(lambda p: sph_jax.simulate(scene, state, p, N), in_axes=(axes,))(batch)
    for k, nu in enumerate(nus):
        single, _ = sph_jax.simulate(scene, state, eqx.tree_at(lambda p: p.nu, params, nu), N)
        np.testing.assert_allclose(out.v[k], single.v, rtol=1e-10, atol=1e-12)


def test_frames_and_checkpoint_agree_with_plain_scan():
    scene, state, params = cavity.setup(re=100.0, nx=8)
    a, frames = sph_jax.simulate(scene, state, params, 6, save_every=2)
    b, _ = sph_jax.simulate(scene, state, params, 6, checkpoint=True)
    np.testing.assert_allclose(a.x, b.x, atol=1e-14)
    assert frames.x.shape == (3,) + state.x.shape
    np.testing.assert_allclose(frames.x[-1], a.x)
    # the checkpointed gradients against the plain one: test_gradients's
    # test_nested_and_step_checkpointing_give_the_plain_gradient


def test_grad_and_vmap_of_step_and_relax():
    scene, state, params = taylor_green.setup(re=100.0, nx=12, relax_steps=0)
    carry = sph_jax.engine.rollouts.initialise(scene, state, params)
    step = sph_jax.make_step(scene)

    def one_step(p):
        return jnp.sum(step(carry, p)[0].v ** 2)

    def relaxed(p):
        return jnp.sum(sph_jax.relax(scene, state, p, 5).x ** 2)

    one_step, relaxed = jax.jit(one_step), jax.jit(relaxed)  # eager dispatch took most of the time
    for f in (one_step, relaxed):
        g = jax.jit(jax.grad(f))(params)
        assert all(np.all(np.isfinite(x)) for x in jax.tree_util.tree_leaves(g))
    hs = jnp.asarray([0.9, 1.0, 1.04]) * params.h  # inside the 5 % headroom of h_max
    axes = eqx.tree_at(lambda p: p.h, jax.tree_util.tree_map(lambda _: None, params), 0,
                       is_leaf=lambda x: x is None)
    batch = eqx.tree_at(lambda p: p.h, params, hs)
    for f in (one_step, relaxed):
        out = jax.vmap(f, in_axes=(axes,))(batch)
        ref = [f(eqx.tree_at(lambda p: p.h, params, h)) for h in hs]
        np.testing.assert_allclose(out, ref, rtol=1e-10)
