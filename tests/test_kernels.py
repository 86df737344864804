import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sph_jax.physics.kernels import KERNELS, get_kernel

SURFACE = {1: 2.0, 2: 2.0 * math.pi, 3: 4.0 * math.pi}


@pytest.mark.parametrize("name", sorted(KERNELS))
@pytest.mark.parametrize("dim", [1, 2, 3])
@pytest.mark.parametrize("h", [0.37, 1.0])
def test_normalisation(name, dim, h):
    k = KERNELS[name]
    r = np.linspace(0.0, k.support * h, 200001)
    f = np.asarray(k.w(jnp.asarray(r), h, dim)) * SURFACE[dim] * r ** (dim - 1)
    integral = np.trapezoid(f, r)
    assert abs(integral - 1.0) < 1e-3, integral


@pytest.mark.parametrize("name", sorted(KERNELS))
@pytest.mark.parametrize("dim", [1, 2, 3])
def test_compact_support_positive_monotone(name, dim):
    k = KERNELS[name]
    h = 0.5
    r = np.linspace(0.0, 1.5 * k.support * h, 5001)
    w = np.asarray(k.w(jnp.asarray(r), h, dim))
    dw = np.asarray(k.dw_dr(jnp.asarray(r), h, dim))
    outside = r >= k.support * h
    assert np.all(w[outside] == 0.0) and np.all(dw[outside] == 0.0)
    assert w[0] > 0
    if name == "new_quartic":
        return  # the published kernel has a small negative lobe: see the test below
    assert np.all(w >= 0.0)
    assert np.all(dw <= 1e-12)


def test_new_quartic_negative_lobe_is_the_published_kernel():
    # Liu, Liu & Lam 2003: f = 2/3 - 9/8 R^2 + 19/24 R^3 - 5/32 R^4
    #   = (2 - R)^2 (1/6 + R/6 - 5 R^2 / 32), negative for 1.696 < R < 2.
    k = KERNELS["new_quartic"]
    q = np.linspace(0.0, 2.0, 2001)
    f = np.asarray(k.w(jnp.asarray(q), 1.0, 1))  # sigma_1 = 1
    assert abs(f.min() + 0.0015833) < 1e-6 and abs(q[f.argmin()] - 1.8) < 1e-3
    root = (1 / 6 + math.sqrt(1 / 36 + 4 * 5 / 32 / 6)) / (2 * 5 / 32)
    assert np.all(f[q < root - 1e-3] > 0) and np.all(f[(q > root + 1e-3) & (q < 2)] < 0)


@pytest.mark.parametrize("name", sorted(KERNELS))
@pytest.mark.parametrize("dim", [1, 2, 3])
def test_derivative_matches_autodiff(name, dim):
    k = KERNELS[name]
    h = 0.8
    r = jnp.linspace(1e-3, k.support * h * 0.999, 997)
    auto = jax.vmap(jax.grad(lambda rr: k.w(rr, h, dim)))(r)
    np.testing.assert_allclose(k.dw_dr(r, h, dim), auto, rtol=1e-9, atol=1e-9)


def test_gradient_in_h_is_finite_and_matches_fd():
    k = KERNELS["quintic"]
    r = jnp.linspace(0.0, 3.5, 50)
    g = jax.grad(lambda h: jnp.sum(k.w(r, h, 2)))(1.1)
    eps = 1e-6
    fd = (jnp.sum(k.w(r, 1.1 + eps, 2)) - jnp.sum(k.w(r, 1.1 - eps, 2))) / (2 * eps)
    assert np.isfinite(g) and abs(g - fd) < 1e-6 * max(1.0, abs(fd))


def test_unknown_kernel_is_value_error():
    with pytest.raises(ValueError, match="kernel"):
        get_kernel("spline42")


def test_bad_dim_is_value_error():
    with pytest.raises(ValueError, match="dim"):
        KERNELS["cubic"].w(jnp.ones(3), 1.0, 4)
