"""Smoothing kernels W(r, h) and their radial derivatives dW/dr.

Every kernel is a pure function of the distance ``r`` (any shape), the traced
smoothing length ``h`` and the static spatial dimension ``dim`` (1, 2 or 3).
Kernels are radial, ``W = sigma_d / h^d * f(q)`` with ``q = r / h``, and vanish
for ``q >= support``. The normalisation constants ``sigma_d`` are derived so that
``int W dV = 1``; ``tests/test_kernels.py`` checks every one by quadrature.

References (seed thesis equation numbers in brackets; every constant was
re-derived by quadrature, not copied):

* Lucy quartic: Lucy 1977, AJ 82:1013 [thesis 3.37-3.38], support h.
* Cubic B-spline: Monaghan & Lattanzio 1985, A&A 149:135, eq. (21).
* Quintic spline: Morris 1996, PhD thesis (Monash), also Morris, Fox & Zhu
  1997 JCP 136:214, eq. (4) (1-D constant 1/120; 2-D 7/(478 pi); 3-D 1/(120 pi)).
* Wendland C2 / C4: Wendland 1995, Adv. Comput. Math. 4:389; scaling to
  support 2h as in Dehnen & Aly 2012, MNRAS 425:1068, Table 1.
* Gaussian: Gingold & Monaghan 1977, Monaghan 1992 [thesis 3.39-3.41]; truncated
  at 3h and renormalised by the mass outside the cut-off so that the truncated
  kernel integrates to one. The thesis's 3-D constant 1/(16 pi^1.5 h^3) is a
  misprint for 1/(pi^1.5 h^3).
* Quartic spline: Morris 1994, PhD thesis (Monash) [thesis 3.44-3.45], support 2.5h.
* "New quartic": Liu, Liu & Lam 2003, Comput. Struct. 81:1183 [thesis 3.48-3.49],
  support 2h. NOTE: as published it is negative for 1.696 < q < 2 (it equals
  (2 - q)^2 (1/6 + q/6 - 5 q^2 / 32)); kept as published.

Thesis 3.42-3.43 (cubic) and 3.46-3.47 (quintic) are the same kernels as
"cubic" and "quintic" here (cubic: Liu's 2/3 - R^2 + R^3/2 form is 2/3 of the
Monaghan form, with 3/2 of its constant).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import jax.numpy as jnp

__all__ = ["Kernel", "KERNELS", "get_kernel"]


def _check_dim(dim: int) -> None:
    if dim not in (1, 2, 3):
        raise ValueError(f"dim must be 1, 2 or 3, got dim={dim!r}")


def _radial(sigma: dict[int, float], f: Callable, df: Callable, support: float):
    """Build ``w(r, h, dim)`` and ``dw_dr(r, h, dim)`` from a shape function f(q)."""

    def w(r, h, dim):
        _check_dim(dim)
        q = r / h
        inside = q < support
        qs = jnp.where(inside, q, 0.0)  # NOTE: double-where keeps gradients finite outside
        return jnp.where(inside, sigma[dim] / h**dim * f(qs), 0.0)

    def dw_dr(r, h, dim):
        _check_dim(dim)
        q = r / h
        inside = q < support
        qs = jnp.where(inside, q, 0.0)
        return jnp.where(inside, sigma[dim] / h ** (dim + 1) * df(qs), 0.0)

    return w, dw_dr


@dataclasses.dataclass(frozen=True)
class Kernel:
    """A radial SPH kernel.

    Attributes:
      name: registry name.
      w: ``w(r, h, dim)`` -> kernel value [1/length^dim], same shape as ``r``.
      dw_dr: ``dw_dr(r, h, dim)`` -> dW/dr [1/length^(dim+1)] (<= 0).
      support: radius of compact support in units of h.
    """

    name: str
    w: Callable
    dw_dr: Callable
    support: float


# --- cubic B-spline, support 2h (Monaghan & Lattanzio 1985, eq. 21) -----------
def _cubic_f(q):
    return jnp.where(q < 1.0, 1.0 - 1.5 * q**2 + 0.75 * q**3, 0.25 * (2.0 - q) ** 3)


def _cubic_df(q):
    return jnp.where(q < 1.0, -3.0 * q + 2.25 * q**2, -0.75 * (2.0 - q) ** 2)


_CUBIC_SIGMA = {1: 2.0 / 3.0, 2: 10.0 / (7.0 * math.pi), 3: 1.0 / math.pi}


# --- quintic spline, support 3h (Morris 1996; Morris et al. 1997 eq. 4) --------
def _truncated_power_spline(power: int, terms):
    """f(q) = sum_k c_k (a_k - q)_+^power and its derivative, for ``terms`` = ((c_k, a_k), ...):
    the form of Morris's quartic and quintic splines."""

    def f(q):
        return sum(c * jnp.maximum(a - q, 0.0) ** power for c, a in terms)

    def df(q):
        return sum(-power * c * jnp.maximum(a - q, 0.0) ** (power - 1) for c, a in terms)

    return f, df


_quintic_f, _quintic_df = _truncated_power_spline(5, ((1.0, 3.0), (-6.0, 2.0), (15.0, 1.0)))


# NOTE: the 1-D constant is 1/120 (the seed thesis prints 120/h, a misprint).
# NOTE: the exact 3-D constant is 1/(120 pi); the often-quoted 3/(359 pi) is 0.3 % off.
_QUINTIC_SIGMA = {1: 1.0 / 120.0, 2: 7.0 / (478.0 * math.pi), 3: 1.0 / (120.0 * math.pi)}


# --- Wendland C2 and C4, support 2h (Dehnen & Aly 2012, Table 1) ---------------
def _wc2_f(q):
    s = 1.0 - 0.5 * q
    return s**4 * (2.0 * q + 1.0)


def _wc2_df(q):
    s = 1.0 - 0.5 * q
    return -5.0 * q * s**3


# 1-D value integrates the same profile along a line: int_{-2}^{2} f = 4/3.
_WC2_SIGMA = {1: 3.0 / 4.0, 2: 7.0 / (4.0 * math.pi), 3: 21.0 / (16.0 * math.pi)}


def _wc4_f(q):
    s = 1.0 - 0.5 * q
    return s**6 * (35.0 / 12.0 * q**2 + 3.0 * q + 1.0)


def _wc4_df(q):
    s = 1.0 - 0.5 * q
    return -(14.0 / 3.0) * q * (1.0 + 2.5 * q) * s**5


_WC4_SIGMA = {1: 27.0 / 32.0, 2: 9.0 / (4.0 * math.pi), 3: 495.0 / (256.0 * math.pi)}


# --- Gaussian truncated at 3h, renormalised -----------------------------------
_GAUSS_CUT = 3.0
_GAUSS_MASS_INSIDE = {
    1: math.erf(_GAUSS_CUT),
    2: 1.0 - math.exp(-(_GAUSS_CUT**2)),
    3: math.erf(_GAUSS_CUT) - 2.0 * _GAUSS_CUT / math.sqrt(math.pi) * math.exp(-(_GAUSS_CUT**2)),
}
_GAUSS_SIGMA = {d: 1.0 / (math.pi ** (d / 2.0) * _GAUSS_MASS_INSIDE[d]) for d in (1, 2, 3)}


def _gauss_f(q):
    return jnp.exp(-(q**2))


def _gauss_df(q):
    return -2.0 * q * jnp.exp(-(q**2))


# --- Lucy quartic, support h (Lucy 1977; thesis 3.37-3.38) -----------------------
def _lucy_f(q):
    return (1.0 + 3.0 * q) * (1.0 - q) ** 3


def _lucy_df(q):
    return -12.0 * q * (1.0 - q) ** 2


_LUCY_SIGMA = {1: 5.0 / 4.0, 2: 5.0 / math.pi, 3: 105.0 / (16.0 * math.pi)}


# --- quartic spline, support 2.5h (Morris 1994; thesis 3.44-3.45) -----------------
_quartic_f, _quartic_df = _truncated_power_spline(4, ((1.0, 2.5), (-5.0, 1.5), (10.0, 0.5)))


_QUARTIC_SIGMA = {1: 1.0 / 24.0, 2: 96.0 / (1199.0 * math.pi), 3: 1.0 / (20.0 * math.pi)}


# --- "new quartic", support 2h (Liu, Liu & Lam 2003; thesis 3.48-3.49) ------------
def _newq_f(q):
    return 2.0 / 3.0 - 9.0 / 8.0 * q**2 + 19.0 / 24.0 * q**3 - 5.0 / 32.0 * q**4


def _newq_df(q):
    return -9.0 / 4.0 * q + 19.0 / 8.0 * q**2 - 5.0 / 8.0 * q**3


_NEWQ_SIGMA = {1: 1.0, 2: 15.0 / (7.0 * math.pi), 3: 315.0 / (208.0 * math.pi)}


def _make(name, sigma, f, df, support):
    w, dw = _radial(sigma, f, df, support)
    return Kernel(name=name, w=w, dw_dr=dw, support=support)


KERNELS: dict[str, Kernel] = {
    k.name: k
    for k in (
        _make("wendland_c2", _WC2_SIGMA, _wc2_f, _wc2_df, 2.0),
        _make("wendland_c4", _WC4_SIGMA, _wc4_f, _wc4_df, 2.0),
        _make("quintic", _QUINTIC_SIGMA, _quintic_f, _quintic_df, 3.0),
        _make("cubic", _CUBIC_SIGMA, _cubic_f, _cubic_df, 2.0),
        _make("gaussian", _GAUSS_SIGMA, _gauss_f, _gauss_df, _GAUSS_CUT),
        _make("lucy", _LUCY_SIGMA, _lucy_f, _lucy_df, 1.0),
        _make("quartic", _QUARTIC_SIGMA, _quartic_f, _quartic_df, 2.5),
        _make("new_quartic", _NEWQ_SIGMA, _newq_f, _newq_df, 2.0),
    )
}


def get_kernel(name: str) -> Kernel:
    """Look a kernel up by name; unknown names raise ``ValueError``."""
    try:
        return KERNELS[name]
    except KeyError:
        raise ValueError(
            f"kernel must be one of {sorted(KERNELS)}, got kernel={name!r}"
        ) from None
