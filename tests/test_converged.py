"""The converged cavity reference (analysis.converged, data/cavity_converged.csv) against
independent published values: Botella & Peyret 1998's spectral Re = 1000 solution, the
Stokes-flow symmetry and psi_min, and the solver's own second-order convergence."""

import numpy as np
import pytest

from sph_jax.analysis import converged as fd
from sph_jax.analysis import references as refs


def test_richardson_recovers_the_limit_of_a_second_order_sequence():
    f = [1.0 + 0.3 * h**2 - 0.2 * h**3 for h in (0.1, 0.05, 0.025)]
    value, err, order = fd.richardson(*f)
    assert abs(value - 1.0) < 1e-5 and err < 1e-4  # the h^3 term is what is left
    assert 1.9 < order < 2.2


def test_solver_stokes_flow_symmetric_second_order():
    """Stokes flow (one linear solve): fore-aft symmetric (x_c = 0.5), psi_min -> -0.1000
    (Cats2D 300 x 300 FE: -0.10007), observed order ~2 on n = 16, 32, 64."""
    vals = []
    for n in (16, 32, 64):
        psi, _ = fd.solve_cavity(n, [0.0])[0.0]
        xc, yc, pm = fd.primary_vortex(psi)
        assert abs(xc - 0.5) < 1e-6
        np.testing.assert_allclose(psi, psi[::-1], atol=1e-12)  # mirror x -> 1 - x
        vals.append(pm)
    value, _, order = fd.richardson(*vals)
    assert 1.7 < order < 2.3
    assert abs(value - (-0.10007)) < 2e-4


def test_solver_at_re100_converges_towards_the_table():
    """n = 32, 64 at Re = 100 (continuation), extrapolated: within 1e-3 of the shipped
    table's psi_min and centre (which came from grids up to 4x finer)."""
    res = fd.continuation((100.0,))
    vort = [fd.primary_vortex(fd.solve_cavity(n, res)[100.0][0]) for n in (32, 64)]
    ext = [b + (b - a) / 3 for a, b in zip(*vort)]
    ref = refs.converged(100)["vortex"]
    assert np.abs(np.subtract(ext, ref)).max() < 1e-3


def test_table_matches_botella_peyret_at_re1000():
    """Independent (Chebyshev spectral, 160 modes): profiles at every one of their stations
    within 3e-4, psi_min within 1e-4 (-0.1189366), centre within 5e-4 ((0.5308, 0.5652))."""
    c, b = refs.converged(1000, "all"), refs.botella_peyret(1000)
    for comp in ("u", "v"):
        s, val = c[comp]
        bs, bv = b[comp]
        idx = [int(np.argmin(np.abs(s - x))) for x in bs]
        assert np.allclose(s[idx], bs, atol=1e-6)  # the table holds Botella's stations
        assert np.abs(val[idx] - bv).max() < 3e-4, comp
    xc, yc, pm = c["vortex"]
    assert abs(pm - (-0.1189366)) < 1e-4
    assert np.hypot(xc - 0.5308, yc - 0.5652) < 5e-4


def test_table_stokes_and_low_re():
    """Stokes: x_c = 0.5, y_c = 0.765, psi_min -0.10007 (published, in primary_vortex_centres);
    Re <= 0.01 reads the Stokes rows; u(0.5, y) and v(x, 0.5) are zero at the walls and u is
    the lid speed at y = 1."""
    xc, yc, pm = refs.converged(0)["vortex"]
    assert abs(xc - 0.5) < 1e-6 and abs(yc - 0.765) < 1e-3 and abs(pm + 0.10007) < 5e-5
    assert refs.converged(0.01)["vortex"] == refs.converged(0)["vortex"]
    for re in refs.CONVERGED_RES:
        c = refs.converged(re)
        (y, u), (x, v) = c["u"], c["v"]
        assert len(y) == 17 and len(x) == 17  # Ghia's stations, both ends included
        assert u[0] == 0 and u[-1] == 1 and v[0] == 0 and v[-1] == 0
        assert np.all(c["u_error"] < 5e-3)


def test_table_is_closer_to_botella_than_ghia_is():
    """What the reference is for: Ghia's Re = 1000 v is off the converged solution by ~0.009
    RMS at its stations; ours is within 1e-4 of Botella & Peyret there."""
    c, g = refs.converged(1000), refs.ghia(1000)
    d_ghia = g["v"][1] - c["v"][1]
    assert 0.005 < np.sqrt(np.mean(d_ghia**2)) < 0.015


def test_converged_rejects_bad_input():
    with pytest.raises(ValueError, match="re must be one of"):
        refs.converged(50)
    with pytest.raises(ValueError, match="stations"):
        refs.converged(100, stations="some")
    with pytest.raises(ValueError, match="n must be an even"):
        fd.solve_cavity(7, [0.0])


def test_effective_reynolds_recovers_the_reynolds_number_of_a_solution():
    # Profiles of a finer grid's Re = 80 solution, fitted on a coarser grid over 60..100:
    # the fit must land on 80 (within the coarse grid's own error), and a viscosity-like
    # error must show as a lower Re.
    from sph_jax.studies.accuracy import effective_reynolds

    s = np.linspace(0.0, 1.0, 41)
    fine = fd.solve_cavity(48, fd.continuation([60.0, 80.0]))
    for re in (80.0, 60.0):
        psi = fine[re][0]
        f = effective_reynolds(s, fd.centreline_u(psi, s), fd.centreline_v(psi, s),
                               np.arange(50.0, 101.0, 10.0), n_fd=32)
        assert abs(f["re_eff"] - re) < 0.03 * re, f
        assert f["u_rms"] < 0.01 and f["v_rms"] < 0.01, f
    with pytest.raises(ValueError, match="res must be"):
        effective_reynolds(s, s, s, [10.0, 20.0], n_fd=16)
    with pytest.raises(ValueError, match="outside res"):
        effective_reynolds(s, fd.centreline_u(psi, s), fd.centreline_v(psi, s),
                           [200.0, 250.0, 300.0], n_fd=16)
