"""optax calibration, Gauss-Newton identifiability, buffer sizing for differentiated rollouts."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

import sph_jax
from sph_jax.analysis.gradients import checked
from sph_jax.analysis.observables import (
    averaged_centreline_error,
    centreline_error,
    centreline_profile,
    centreline_residuals,
    ghia_reference,
)
from sph_jax.cases import cavity
from sph_jax.engine.capacity import fit_capacity
from sph_jax.studies import calibration as cal


def _params(**values):
    _, _, p = cavity.setup(re=100.0, nx=6)
    return eqx.tree_at(lambda q: tuple(getattr(q, n) for n in values), p,
                       tuple(jnp.asarray(v, p.h.dtype) for v in values.values()))


@pytest.mark.parametrize("transform", ["log", "softplus"])
def test_unconstrained_round_trip(transform):
    p = _params(alpha=0.3, beta=2.0)
    theta = cal.to_unconstrained(p, ("alpha", "beta"), transform)
    q = cal.from_unconstrained(theta, p, ("alpha", "beta"), transform)
    assert float(q.alpha) == pytest.approx(0.3, rel=1e-12)
    assert float(q.beta) == pytest.approx(2.0, rel=1e-12)


def test_calibrate_recovers_a_known_minimum_and_passes_the_carry():
    p = _params(alpha=1.0, beta=1.0)

    def loss(q, count):
        return (jnp.log(q.alpha / 0.2) ** 2 + 3.0 * jnp.log(q.beta / 4.0) ** 2), count + 1

    fit = cal.calibrate(loss, p, ("alpha", "beta"), n_iter=300, carry=jnp.asarray(0),
                        optimizer=optax.adam(optax.exponential_decay(0.1, 100, 0.3)))
    assert float(fit["params"].alpha) == pytest.approx(0.2, rel=1e-3)
    assert float(fit["params"].beta) == pytest.approx(4.0, rel=1e-3)
    assert int(fit["carry"]) == len(fit["loss"])  # one loss evaluation per recorded iterate
    assert fit["loss"][-1] < 1e-6 * fit["loss"][0]


def test_calibrate_rejects_bad_input():
    p = _params(alpha=0.0)
    with pytest.raises(ValueError, match="alpha must be > 0"):
        cal.calibrate(lambda q: q.alpha, p, ("alpha",))
    with pytest.raises(ValueError, match="names must be Params fields"):
        cal.calibrate(lambda q: q.h, p, ("gamma_x",))
    with pytest.raises(ValueError, match="transform"):
        cal.calibrate(lambda q: q.h, p, ("h",), transform="exp")
    with pytest.raises(FloatingPointError, match="iteration 0"):
        cal.calibrate(lambda q: jnp.nan * q.h, p, ("h",))


def test_gauss_newton_of_a_linear_residual():
    p = _params(alpha=0.5, beta=2.0)
    a = np.array([[1.0, 2.0], [0.0, 3.0], [4.0, -1.0]])

    def residuals(q):  # linear in theta = (log alpha, log beta)
        return jnp.asarray(a) @ jnp.stack([jnp.log(q.alpha), jnp.log(q.beta)])

    gn = cal.gauss_newton(residuals, p, ("alpha", "beta"))
    np.testing.assert_allclose(gn["matrix"], a.T @ a, rtol=1e-10)
    np.testing.assert_allclose(gn["eigenvalues"], np.linalg.eigvalsh(a.T @ a), rtol=1e-10)


def test_fit_capacity_and_checked_catch_a_silent_overflow():
    """An allocation for the initial lattice (with room for a 20 % larger h)
    overflows within 700 steps at nx = 10: simulate freezes the state,
    ``checked`` turns the objective into NaN, and after ``fit_capacity`` the
    same rollout succeeds."""
    # the configuration before issue 16 (h = dx, Adami walls and stress, skin 0.3 dx), whose lattice
    # overflows here
    scene, state, params = cavity.setup(re=100.0, nx=10, kernel="quintic", h_factor=1.0,
                                        wall_velocity="adami", skin_factor=0.3,
                                        transport_stress="conservative")
    scene = sph_jax.engine.neighbours.allocate(scene.replace(h_max=1.2 * float(params.h)),
                                        np.asarray(state.x))
    ref = ghia_reference(100)

    def objective(sc):
        s, _ = sph_jax.simulate(sc, state, params, 700)
        return checked(centreline_error(sc, s, params, ref), s), int(s.status)

    value, status = objective(scene)
    assert status & sph_jax.Status.NEIGHBOUR_OVERFLOW and np.isnan(float(value))
    fitted = fit_capacity(scene, state, params, 700)
    assert fitted.neighbour_capacity > scene.neighbour_capacity
    value, status = objective(fitted)
    assert status == 0 and np.isfinite(float(value))


def test_alpha_is_recovered_from_a_target_profile():
    """Short version of examples/calibrate_viscosity.py part A: a profile made with
    alpha* = 0.5 after 40 steps, Adam on log alpha from 0.2, within 2 %."""
    scene, state, params, n, _ = cal.cavity_av_problem(nx=8, t_end=0.05, alpha=0.5, beta=1.0)
    scene = fit_capacity(scene, state, params, n)

    # the fit in reverse mode through the package's own reverse pass; the Gauss-Newton
    # matrix in forward mode, which needs no checkpointing ("adjoint" has no JVP)
    def roll(p, checkpoint="adjoint"):
        return sph_jax.simulate(scene, state, p, n, checkpoint=checkpoint)[0]

    ref = ghia_reference(100)
    s = roll(params)
    target = {c: (pos, np.asarray(centreline_profile(scene, s, params, pos, component=c)))
              for c, (pos, _) in ref.items()}
    start = eqx.tree_at(lambda p: p.alpha, params, jnp.asarray(0.2, params.h.dtype))
    fit = cal.calibrate(lambda p: centreline_error(scene, roll(p), p, target), start,
                        ("alpha",), n_iter=60, rtol=1e-4,
                        optimizer=optax.adam(optax.exponential_decay(0.2, 25, 0.3)))
    assert float(fit["params"].alpha) == pytest.approx(0.5, rel=0.02), fit["values"][-5:]
    # beta is far less visible than alpha in the same data (low Mach: beta mu^2 << alpha c mu)
    gn = cal.gauss_newton(lambda p: centreline_residuals(scene, roll(p, False), p, target),
                          params, ("alpha", "beta"))
    assert gn["matrix"][1, 1] < 0.1 * gn["matrix"][0, 0]


def test_averaged_centreline_error_of_repeated_frames_is_the_snapshot_error():
    scene, state, params = cavity.setup(re=100.0, nx=8)
    s, frames = sph_jax.simulate(scene, state, params, 40, save_every=20)
    ref = ghia_reference(100)
    last = jax.tree_util.tree_map(lambda x: x[-1], frames)
    stacked = jax.tree_util.tree_map(lambda x: jnp.stack([x, x, x]), last)
    assert float(averaged_centreline_error(scene, stacked, params, ref)) == pytest.approx(
        float(centreline_error(scene, s, params, ref)), rel=1e-12)
    # the mean of two different frames is not the mean of their errors
    two = float(averaged_centreline_error(scene, frames, params, ref))
    each = [float(centreline_error(scene, jax.tree_util.tree_map(lambda x, k=k: x[k], frames),
                                   params, ref)) for k in range(2)]
    assert two != pytest.approx(np.mean(each), rel=1e-6)
