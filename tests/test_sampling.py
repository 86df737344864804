"""Post-processing and wall velocity against exact fields: the moving-least-squares sampler
reproduces quadratics (Shepard's average does not), the "linear" wall velocity reproduces a
linear shear through the walls (Adami's does not), and both lower the error they target."""

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest
from test_physics import _poiseuille_errors

from sph_jax.analysis.interpolation import mirrored_wall_velocity, sample_velocity
from sph_jax.cases import cavity
from sph_jax.studies.accuracy import sampling_error


def _with_velocity(state, n, f):
    x = np.asarray(state.x[:n])
    return eqx.tree_at(lambda s: s.v, state,
                       state.v.at[:n].set(jnp.asarray(f(x[:, 0], x[:, 1]), state.v.dtype)))


def test_quadratic_fit_reproduces_a_quadratic_field_and_shepard_is_biased():
    """f = (x^2 - 2xy + 3y^2 + x, ...): MLS-2 exact at interior points; Shepard off by
    about (sigma^2 / 2) lap f (lap f = 8 here) in the first component."""
    scene, state, params = cavity.setup(re=100.0, nx=24)
    f = lambda x, y: np.stack([x**2 - 2 * x * y + 3 * y**2 + x, 0.5 * x * y - y**2], 1)  # noqa: E731
    state = _with_velocity(state, scene.n_fluid, f)
    pts = np.array([[0.5, 0.5], [0.31, 0.62], [0.7, 0.27]])
    exact = f(pts[:, 0], pts[:, 1])
    fit = np.asarray(sample_velocity(scene, state, params, pts, walls=False, order=2))
    shep = np.asarray(sample_velocity(scene, state, params, pts, walls=False, order=0))
    np.testing.assert_allclose(fit, exact, atol=2e-5)
    bias = shep[:, 0] - exact[:, 0]
    h = float(params.h)
    assert np.all(bias > 0.1 * h**2) and np.all(bias < 10 * h**2)  # (sigma^2/2) * 8, sigma ~ h


def test_linear_wall_velocity_continues_a_linear_shear_through_the_walls():
    """u = y (Couette flow under the lid at U = 1): the "linear" wall velocity of every
    bottom-wall and lid particle in the fluid's reach, away from the side walls, is u = y_w,
    its own depth's
    value; Adami's 2 v_w - <v_f> is not (it mirrors at the fluid's mean depth)."""
    errs = {}
    for wv in ("linear", "adami"):
        scene, state, params = cavity.setup(re=100.0, nx=24)
        state = _with_velocity(state, scene.n_fluid,
                               lambda x, y: np.stack([y, 0.0 * y], 1))
        v = np.asarray(mirrored_wall_velocity(scene, state, params, form=wv))[scene.n_fluid:]
        xw = np.asarray(state.x[scene.n_fluid:])
        depth = np.maximum(-xw[:, 1], xw[:, 1] - 1.0)  # behind the bottom wall or the lid
        # (the third layer, 2.5 dx deep, is out of every fluid particle's 3 h reach)
        away = (xw[:, 0] > 0.2) & (xw[:, 0] < 0.8) & (depth > 0) & (depth < 2.0 / 24)
        errs[wv] = np.abs(v[away, 0] - xw[away, 1]).max()
    assert errs["linear"] < 1e-5, errs
    assert errs["adami"] > 0.2 / 24, errs  # a fraction of a spacing's worth of shear


def test_post_processing_error_of_a_converged_field_is_small():
    """The converged field (finite differences, n = 64) on the nx = 30 particles, analysed
    as a run is: the centreline, centre and psi_min errors of the sampling alone."""
    e = sampling_error(100.0, 30, n_fd=64)
    assert e["u_rms"] < 6e-4 and e["v_rms"] < 6e-4, e
    assert abs(e["psi_min_rel"]) < 2e-3 and e["vortex_distance"] < 2e-3, e
    shepard = sampling_error(100.0, 30, n_fd=64, order=0)
    assert shepard["u_rms"] > 2 * e["u_rms"], (shepard, e)


@pytest.mark.parametrize("wv", ["linear", "mirror"])
def test_poiseuille_with_each_wall_velocity(wv):
    """Start-up and steady Poiseuille flow against the series solution with each no-slip
    wall velocity, at least as close as Adami's."""
    errs = _poiseuille_errors(20, [0.1, 1.0], wall_velocity=wv)
    base = _poiseuille_errors(20, [0.1, 1.0])
    assert max(errs) < 0.02, errs
    assert errs[-1] <= base[-1] * 1.05, (errs, base)
