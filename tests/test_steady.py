"""The steady-state test (driver.steady) and the cavity job's run rules, on known signals."""

import numpy as np
import pytest

from sph_jax.driver.steady import SteadyTest
from sph_jax.jobs import cavity as job


def _first_pass(test, t, e, p=None, step=10):
    for k in range(step, len(t) + 1, step):
        v = test.check(t[:k], e[:k], None if p is None else p[:k])
        if v is not None and v.passed:
            return t[k - 1], v
    return None, None


def test_an_exponential_approach_passes_once_the_window_change_is_below_the_tolerance():
    tau, w, tol = 5.0, 5.0, 0.0025
    t = np.arange(0.1, 200.0, 0.1)
    e = 1.0 - np.exp(-t / tau)
    ts, v = _first_pass(SteadyTest(window=w, energy_rtol=tol), t, e)
    # analytic: the window means differ by exp(-(t - 2w) / tau) (1 - exp(-w / tau))^2 tau / w
    rel = lambda s: np.exp(-(s - 2 * w) / tau) * (1 - np.exp(-w / tau)) ** 2 * tau / w  # noqa: E731
    expected = t[np.argmax([rel(s) <= tol for s in t])]
    assert ts == pytest.approx(expected, abs=1.05) and v.energy_change <= tol
    assert 1 - e[t <= ts][-1] < 3 * tol  # what is left is of the order of the tolerance


def test_a_steady_rise_never_passes_and_noise_about_a_constant_does():
    t = np.arange(0.1, 100.0, 0.1)
    rising = 1.0 + 0.001 * t  # 0.1 % per unit time: 0.5 % between windows of 5
    assert _first_pass(SteadyTest(window=5.0, energy_rtol=0.0025), t, rising)[0] is None
    rng = np.random.default_rng(0)
    noisy = 1.0 + 0.01 * rng.standard_normal(len(t))  # white: window means scatter 0.14 %
    ts, _ = _first_pass(SteadyTest(window=5.0, energy_rtol=0.0025), t, noisy)
    assert ts is not None and ts < 20


def test_the_profile_tolerance_and_t_min_hold_the_stop_back():
    t = np.arange(0.1, 60.0, 0.1)
    e = np.ones_like(t)
    p = np.stack([np.ones_like(t), np.exp(-t / 8.0)], 1)  # one profile point still moving
    ts, v = _first_pass(SteadyTest(window=5.0, energy_rtol=0.01, profile_atol=0.005), t, e, p)
    assert v.profile_change <= 0.005 and ts > 25
    assert _first_pass(SteadyTest(window=5.0, energy_rtol=0.01), t, e)[0] == pytest.approx(10.0)
    ts, _ = _first_pass(SteadyTest(window=5.0, energy_rtol=0.01, t_min=33.0), t, e)
    assert ts == pytest.approx(33.0, abs=1.0)
    assert SteadyTest(window=5.0, energy_rtol=0.01).check(t[:50], e[:50]) is None  # 2 W > t
    with pytest.raises(ValueError, match="window"):
        SteadyTest(window=0.0, energy_rtol=0.01)


def test_the_cavity_job_plans_each_regime_in_its_own_time_unit():
    # Stokes regime: T = L^2 / nu; at Re = 0.01, nx = 30 the whole run is a few thousand steps
    j = job.CavityJob(re=0.01, nx=30)
    scene, state, params = j.build()
    plan = j.plan(scene, params)
    assert plan.time_unit == pytest.approx(0.01) and plan.unit_name == "L^2/nu"
    assert plan.t_end == pytest.approx(0.6 * 0.01) and plan.steady.window == pytest.approx(1e-3)
    assert plan.t_end / float(params.dt) < 10_000
    assert not scene.transport_velocity  # the per-regime option, as in the report
    for re, w in ((1.0, 1.0), (100.0, 10.0), (1000.0, np.sqrt(1000.0))):
        j = job.CavityJob(re=re, nx=50)
        scene, state, params = j.build()
        plan = j.plan(scene, params)
        assert plan.time_unit == 1.0 and plan.steady.window == pytest.approx(w)
        assert plan.t_end >= plan.t_min + 2 * plan.steady.window and scene.transport_velocity
        assert (plan.steady.energy_rtol, plan.steady.profile_atol) == (0.0025, 0.005)
    assert job.tolerances(25) == (0.005, 0.01) and job.tolerances(100) == (0.0025, 0.005)
    assert job.CavityJob(re=0.0).settings.run_re == job.STOKES_RE
    # float32 holds rho to 6e-8: below Re = 1 the pressure's density variations are smaller
    assert [job.CavitySettings(re=r).precision for r in (0.01, 1.0, 10.0, 100.0)] == \
        ["float64", "float64", "float32", "float32"]
    assert job.CavitySettings(re=0.01, dtype="float32").precision == "float32"
    assert job.CavitySettings(re=100.0, scheme="thesis").precision == "float64"
    with pytest.raises(ValueError, match="re must be"):
        job.CavityJob(re=-1.0)


def test_the_same_case_gives_the_same_answer_through_cavity_sweep_and_report():
    from sph_jax.jobs.base import execute
    from sph_jax.studies import report

    quiet = dict(log=lambda *a: None)
    short = dict(t_end=0.4, t_min=0.2)
    single = execute(job.CavityJob(re=10.0, nx=10, dtype="float64", **short), None,
                     progress=False, **quiet)
    alone = job.sweep([10.0], nx=10, dtype="float64", progress=False, **short, **quiet)
    settings = {**report.run_settings(10.0, "modern", nx=10), "job": short}
    rep = report.run_case(settings)
    assert alone["members"][0]["vortex_centre"] == single["vortex_centre"]  # bit for bit
    assert rep["vortex_centre"] == single["vortex_centre"]
    # up to Re = 1 the default precision is float64 (the sweep below batches by it)
    assert [job.CavitySettings(re=r, nx=24).precision for r in (0.5, 1.0, 10.0)] == [
        "float64", "float64", "float32"]


@pytest.mark.slow  # ~150 s of compilations (four batches of runs)
def test_a_sweep_batches_by_scene_and_precision_and_chunks_by_its_shortest_member():
    from sph_jax.jobs.base import execute

    quiet = dict(log=lambda *a: None)
    short = dict(t_end=0.4, t_min=0.2)
    single = execute(job.CavityJob(re=10.0, nx=10, dtype="float64", **short), None,
                     progress=False, **quiet)
    centre = np.asarray(single["vortex_centre"])
    pair = job.sweep([10.0, 100.0], nx=10, dtype="float64", progress=False, **short, **quiet)
    # the pair's chunks are its shortest member's: the same answer to chunking round-off
    assert pair["members"][0]["n_steps"] == single["n_steps"]
    np.testing.assert_allclose(pair["members"][0]["vortex_centre"], centre, atol=1e-6)
    assert [b["members"] for b in pair["batches"]] == [["re10", "re100"]]
    # below Re = 1 the scene differs (no transport velocity), and up to Re = 1 the default
    # precision (float64): batches by scene and precision, each member by its own rules
    res = (0.5, 1.0, 10.0)
    split = job.sweep(res, nx=24, progress=False, t_end=0.01, **quiet)
    precision = [job.CavitySettings(re=r, nx=24).precision for r in res]
    assert precision == ["float64", "float64", "float32"]
    assert [m["dtype"] for m in split["members"]] == precision
    assert [b["members"] for b in split["batches"]] == [["re0.5"], ["re1"], ["re10"]]
