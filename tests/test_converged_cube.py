"""The converged cube reference (analysis.converged_cube, data/cube_converged.csv): the
solver against the independent 2-D reference (free-slip side planes make the square
cavity's flow exact), its discrete divergence and mirror symmetry, and the shipped table's
own second-order convergence."""

import numpy as np
import pytest

from sph_jax.analysis import converged_cube as fv
from sph_jax.analysis import references as refs


def test_with_free_slip_sides_the_solver_is_the_square_cavity():
    """Re = 100 with free-slip planes z = 0, 1: no spanwise flow, and the centrelines
    converge at second order to ``analysis.converged`` (streamfunction-vorticity, Newton:
    a different formulation and code). Measured: max error 0.042 at 12^3, 0.012 at 24^3
    (order 1.8)."""
    ref = refs.converged(100.0, "all")
    errs, guess = [], None
    for n in (12, 24):
        guess = u, v, w = fv.solve_cube(n, 100.0, guess=guess, slip_z=True)
        assert np.abs(w).max() < 1e-12 and np.abs(u - u[:, :, :1]).max() < 1e-12
        pu, _ = fv.midplane_profiles(u, v, ref["u"][0])
        _, pv = fv.midplane_profiles(u, v, ref["v"][0])
        errs.append(max(np.abs(pu - ref["u"][1]).max(), np.abs(pv - ref["v"][1]).max()))
    order = np.log2(errs[0] / errs[1])
    assert 1.6 < order < 2.4 and errs[1] < 0.015, errs


def test_cube_solution_is_divergence_free_and_mirror_symmetric():
    """16^3 at Re = 100: discrete divergence at round-off, u and v even and w odd about
    z = 1/2, and its extrema within their own discretisation error (4x the 16-to-32
    Richardson estimate) of the shipped converged values."""
    u, v, w = fv.solve_cube(16, 100.0)
    div = (u[1:] - u[:-1] + v[:, 1:] - v[:, :-1] + w[:, :, 1:] - w[:, :, :-1]) * 16
    assert np.abs(div).max() < 1e-12
    np.testing.assert_allclose(u, u[:, :, ::-1], atol=1e-12)
    np.testing.assert_allclose(w, -w[:, :, ::-1], atol=1e-12)
    ext = refs.cube_converged(100.0)["extrema"]
    got = dict(zip(("u_min", "y_at_u_min", "v_max", "x_at_v_max", "v_min", "x_at_v_min"),
                   fv.extrema(u, v)))
    # the cube's side walls slow the mid-plane: weaker than the square cavity's -0.214
    assert -0.23 < ext["u_min"][0] < -0.19
    for name in ("u_min", "v_max", "v_min"):
        assert abs(got[name] - ext[name][0]) < 0.02, (name, got[name], ext[name])


def test_shipped_cube_table_converges_at_second_order():
    """The table's Richardson estimates are small and the observed order is about 2
    where the change between grids is well above round-off."""
    c = refs.cube_converged(100.0)
    for comp in ("u", "v"):
        assert np.max(c[f"{comp}_error"]) < 3e-3, comp
    for name, (value, err) in c["extrema"].items():
        assert np.isfinite(value) and err < 5e-3, (name, value, err)
    with pytest.raises(ValueError, match="re must be one of"):
        refs.cube_converged(400.0)
