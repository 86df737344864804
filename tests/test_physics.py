"""Analytic flows: Poiseuille start-up (Morris et al. 1997) and Taylor-Green decay."""

import jax.numpy as jnp
import numpy as np
import pytest

import sph_jax
from sph_jax.cases import poiseuille, taylor_green


def _poiseuille_errors(nx, times):
    scene, state, params = poiseuille.setup(nu=1.0, u_max=1.0, nx=nx)
    dt = float(params.dt)
    force = float(params.body_force[0])
    errs, fresh, s = [], True, state
    for t in times:
        k = int(round((t - float(s.t)) / dt))
        s, _ = sph_jax.simulate(scene, s, params, k, fresh=fresh)
        fresh = False
        assert int(s.status) == 0
        y = np.asarray(s.x[: scene.n_fluid, 1])
        u = np.asarray(s.v[: scene.n_fluid, 0])
        ua = poiseuille.analytic_velocity(y, float(s.t), nu=1.0, force=force)
        errs.append(np.max(np.abs(u - ua)) / np.max(ua))
    return errs


def test_poiseuille_short():
    errs = _poiseuille_errors(10, [0.05, 0.1])
    assert max(errs) < 0.03, errs


@pytest.mark.slow
def test_poiseuille_three_times_within_2_percent():
    errs = _poiseuille_errors(20, [0.05, 0.1, 1.0])
    assert max(errs) < 0.02, errs


def _tg_decay(nx, t_end, re=100.0):
    scene, state, params = taylor_green.setup(re=re, nx=nx)
    dt = float(params.dt)
    n_out = 10
    n = int(round(t_end / dt / n_out)) * n_out
    s, frames = sph_jax.simulate(
        scene, state, params, n, save_every=n // n_out,
        save_fn=lambda st: (st.t, jnp.max(jnp.linalg.norm(st.v, axis=1))))
    assert int(s.status) == 0
    t, vmax = np.asarray(frames[0]), np.asarray(frames[1])
    return np.abs(vmax / taylor_green.decay_factor(t, re) - 1.0)


def test_taylor_green_short():
    rel = _tg_decay(20, 0.2)
    assert rel.max() < 0.05, rel


@pytest.mark.slow
def test_taylor_green_re100_within_3_percent_to_t1():
    rel = _tg_decay(50, 1.0)
    assert rel.max() < 0.03, rel
