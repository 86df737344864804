"""Analytic flows: Poiseuille start-up (Morris et al. 1997) and Taylor-Green decay."""

import numpy as np
import pytest

import sph_jax
from sph_jax.cases import poiseuille, taylor_green


def _poiseuille_errors(nx, times, **kw):
    scene, state, params = poiseuille.setup(nu=1.0, u_max=1.0, nx=nx, **kw)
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


def test_poiseuille_three_times_within_2_percent():
    errs = _poiseuille_errors(20, [0.05, 0.1, 1.0])  # start-up, mid-way, steady
    assert max(errs) < 0.02, errs


@pytest.mark.parametrize("kw", [dict(density="continuity"), dict(pressure_form="monaghan"),
                                dict(transport_velocity=True)], ids=str)
def test_poiseuille_other_scheme_options(kw):
    errs = _poiseuille_errors(20, [0.1, 1.0], **kw)
    assert max(errs) < 0.02, errs


@pytest.mark.parametrize("kw", [
    dict(viscosity="strain_rate", eos="artificial"),
    dict(viscosity="strain_rate", eos="artificial", pressure_form="symmetric"),
    dict(viscosity="strain_rate", eos="artificial", integrator="leapfrog"),
], ids=str)
def test_poiseuille_strain_rate_viscosity(kw):
    # thesis 4.21-4.27 with dummy walls (their strain rate extrapolated to first
    # order); the background pressure of p = c0^2 rho regularises the particles
    errs = _poiseuille_errors(20, [0.1, 1.0], **kw)
    assert max(errs) < 0.03, errs


def test_strain_rate_viscosity_without_background_pressure_is_unstable_in_shear():
    # documents the known limit: the two-pass strain-rate operator does not damp
    # particle-scale noise; with p = c0^2 (rho - rho0) the Poiseuille flow grows an
    # x-dependent v_y mode at ~30 nu / L^2 from round-off and particles leave through
    # a wall (t ~ 0.6 in float32, ~1.5 in float64); the background pressure of
    # p = c0^2 rho keeps the same run stable
    for eos, breaks in (("tait", True), ("artificial", False)):
        scene, state, params = poiseuille.setup(nu=1.0, u_max=1.0, nx=20, viscosity="strain_rate",
                                                eos=eos)
        s, _ = sph_jax.simulate(scene, state, params, int(round(1.8 / float(params.dt))))
        assert bool(int(s.status) & int(sph_jax.Status.ESCAPED)) == breaks, eos
        if breaks:
            assert 0.8 < int(s.fail_step) * float(params.dt) < 1.8


@pytest.mark.slow
def test_poiseuille_converges():
    errs = _poiseuille_errors(40, [0.05, 0.1, 1.0])
    assert max(errs) < 0.01, errs


def _tg_decay(nx, t_end, re=100.0, **kw):
    scene, state, params = taylor_green.setup(re=re, nx=nx, **kw)
    dt = float(params.dt)
    n_out = 10
    n = int(round(t_end / dt / n_out)) * n_out
    s, frames = sph_jax.simulate(
        scene, state, params, n, save_every=n // n_out,
        save_fn=lambda st: (st.t, taylor_green.decay_diagnostics(scene, st, params)))
    assert int(s.status) == 0
    exact = taylor_green.decay_factor(np.asarray(frames[0]), re)
    return {k: np.abs(np.asarray(v) / exact - 1.0) for k, v in frames[1].items()}


def test_taylor_green_short():
    rel = _tg_decay(30, 0.3, relax_steps=300)
    # nx = 30 errors: field max <= 3.2 %, mode <= 4.4 % (halving per doubling of nx)
    assert rel["field_max"].max() < 0.05 and rel["mode_amplitude"].max() < 0.06, rel


def test_taylor_green_lattice_start_buckles():
    # documents why the default start is relaxed: from the perfect lattice the
    # amplitude collapses near t = 0.15 (see cases/taylor_green.py)
    rel = _tg_decay(20, 0.3, perturbation=0.0, relax_steps=0)
    assert rel["mode_amplitude"].max() > 0.15


@pytest.mark.slow
def test_taylor_green_re100_within_3_percent_to_t1():
    rel = _tg_decay(100, 1.0)
    assert rel["field_max"].max() < 0.03 and rel["mode_amplitude"].max() < 0.03, rel
