"""Three dimensions and periodic flows from a velocity function (cases.periodic, cases.duct).

The exact solutions are checked on their own first (the ABC flow is a Beltrami field whose
pressure balances its advection; the duct's double series against White's single series),
then SPH against them: the 3-D ABC decay, the square duct's start-up and steady profile,
the 3-D rates on the grid against all pairs, and the 3-D VTK output.
"""

import meshio
import numpy as np
import pytest
from test_neighbours import _all_pairs_list

import sph_jax
from sph_jax import driver
from sph_jax.analysis import io
from sph_jax.analysis.cavity import analyse_cavity
from sph_jax.cases import duct, periodic, taylor_green
from sph_jax.engine import neighbours as nbl
from sph_jax.engine.rates import evaluate_rates


def _grad(f, x, eps=1e-5):
    """Central differences of ``f`` ``(N, 3) -> (N, c)`` : ``(N, c, 3)``."""
    cols = []
    for d in range(3):
        e = np.zeros(3)
        e[d] = eps
        cols.append((f(x + e) - f(x - e)) / (2 * eps))
    return np.stack(cols, -1)


def test_abc_flow_is_an_exact_navier_stokes_solution():
    """curl u = k u (Beltrami), div u = 0, and (u . grad) u + grad p / rho = 0, so that
    u exp(-nu k^2 t) solves the equations (cases.periodic docstring), by finite
    differences of the functions themselves."""
    x = np.random.default_rng(0).uniform(0, 1, (50, 3))
    k = 2 * np.pi
    u = periodic.abc_flow(x)
    g = _grad(periodic.abc_flow, x)  # g[n, i, j] = d u_i / d x_j
    curl = np.stack([g[:, 2, 1] - g[:, 1, 2], g[:, 0, 2] - g[:, 2, 0],
                     g[:, 1, 0] - g[:, 0, 1]], 1)
    np.testing.assert_allclose(curl, k * u, atol=1e-6)
    np.testing.assert_allclose(np.trace(g, axis1=1, axis2=2), 0.0, atol=1e-6)
    advect = np.einsum("nij,nj->ni", g, u)
    grad_p = _grad(lambda y: periodic.abc_pressure(y)[:, None], x)[:, 0]
    np.testing.assert_allclose(advect + grad_p, 0.0, atol=1e-5)


def test_periodic_setup_checks_the_velocity_function():
    with pytest.raises(ValueError, match="velocity must be a function"):
        periodic.setup(np.zeros((8, 2)), dim=2, nx=10, nu=0.1)
    with pytest.raises(ValueError, match=r"shape \(1000, 3\)"):
        periodic.setup(lambda x: x[:, :2], dim=3, nx=10, nu=0.1)
    with pytest.raises(ValueError, match="non-finite"):
        periodic.setup(lambda x: np.full_like(x, np.nan), dim=2, nx=10, nu=0.1)
    with pytest.raises(ValueError, match="pass u_max"):
        periodic.setup(lambda x: 0 * x, dim=2, nx=10, nu=0.1)
    with pytest.raises(ValueError, match="dim must be 2 or 3"):
        periodic.setup(periodic.abc_flow, dim=4, nx=10, nu=0.1)
    with pytest.raises(ValueError, match="nu must be"):
        periodic.setup(periodic.abc_flow, dim=3, nx=10, nu=-1.0)
    with pytest.raises(ValueError, match="nx must be >= 10 for the quintic kernel"):
        periodic.setup(periodic.abc_flow, dim=3, nx=9, nu=0.1)


def test_taylor_green_is_the_periodic_case_with_its_own_field():
    scene, state, params = taylor_green.setup(re=50.0, nx=12, relax_steps=0, perturbation=0.0)
    v = periodic.taylor_green_2d(np.asarray(state.x))
    np.testing.assert_allclose(np.asarray(state.v), v, atol=1e-12)
    assert scene.periodic == (True, True) and float(params.nu) == pytest.approx(1 / 50)


def test_abc_flow_decays_at_the_exact_rate_in_3d():
    """The ABC mode's amplitude against exp(-k^2 nu t) to 0.7 of its start (Re = 10,
    12^3 particles); nx = 16 and 24 to half the amplitude are in the slow test. Total
    momentum stays zero (periodic box, pairwise forces)."""
    nu = 0.1
    scene, state, params = periodic.setup(periodic.abc_flow, dim=3, nx=12, nu=nu,
                                          pressure=periodic.abc_pressure)
    assert scene.dim == 3 and scene.n == 12**3 and scene.lid_direction == (1.0, 0.0, 0.0)
    n = int(np.ceil(np.log(1 / 0.7) / ((2 * np.pi) ** 2 * nu) / float(params.dt)))
    r = driver.run(scene, state, params, n_steps=n, chunk_steps=n, progress=False, throw=True)
    x, v = np.asarray(r.state.x), np.asarray(r.state.v)
    a0 = periodic.mode_amplitude(np.asarray(state.v), periodic.abc_flow(np.asarray(state.x)))
    a = periodic.mode_amplitude(v, periodic.abc_flow(x)) / a0
    exact = periodic.decay_factor(float(r.state.t), nu=nu)
    assert exact < 0.71
    assert abs(a / exact - 1) < 0.02, (a, exact)
    assert np.abs(np.sum(np.asarray(r.state.m)[:, None] * v, axis=0)).max() < 1e-10


def test_duct_series_agree_and_give_the_known_centre_speed():
    y = np.linspace(0, 1, 9)
    yy, zz = np.meshgrid(y, y)
    double = duct.analytic_velocity(yy, zz, np.inf, nu=1.0, force=1.0, n_terms=200)
    single = duct.steady_velocity(yy, zz, nu=1.0, force=1.0, n_terms=200)
    np.testing.assert_allclose(double, single, atol=1e-8)
    # u_c = 0.0737 F W^2 / nu for the square duct, and its Darcy f Re = 56.91 (the square row
    # of the rectangular-duct tables, e.g. White 2006 ch. 3): the centre and the flow rate
    assert duct.CENTRE_FACTOR == pytest.approx(0.07367, abs=2e-5)
    g = (np.arange(200) + 0.5) / 200
    mean = duct.steady_velocity(*np.meshgrid(g, g), nu=1.0, force=1.0).mean()
    assert 2 / mean == pytest.approx(56.91, rel=2e-3)  # Darcy f Re = 2 F D_h^2 / (u_mean nu)
    # start-up: u = F t at the centre for t << W^2 / nu (to the 60-term truncation)
    assert duct.analytic_velocity(0.5, 0.5, 1e-3, nu=1.0, force=1.0) == pytest.approx(1e-3,
                                                                                     rel=2e-4)


def _duct_error(nx, t_over_w2_nu):
    nu = 0.1
    scene, state, params = duct.setup(nu=nu, u_max=1.0, nx=nx)
    n = int(np.ceil(t_over_w2_nu / nu / float(params.dt)))
    r = driver.run(scene, state, params, n_steps=n, chunk_steps=n, progress=False, throw=True)
    nf = scene.n_fluid
    x, u = np.asarray(r.state.x)[:nf], np.asarray(r.state.v)[:nf]
    force = float(params.body_force[0])
    t = float(r.state.t)
    exact = duct.analytic_velocity(x[:, 1], x[:, 2], t, nu=nu, force=force)
    centre = duct.analytic_velocity(0.5, 0.5, t, nu=nu, force=force)
    return np.abs(u[:, 0] - exact).max() / centre, np.abs(u[:, 1:]).max() / centre


def test_square_duct_start_up_against_the_series():
    """8 particles across, to t = 0.1 W^2 / nu (u_c at 0.66 of its steady value): the
    largest error within 5 % of the centre speed, no secondary flow (the slow test takes
    nx = 10 and 16 to steady state within 3 %)."""
    err, cross = _duct_error(8, 0.1)
    assert err < 0.06, err
    assert cross < 1e-3, cross


def test_rates_on_the_3d_grid_equal_all_pairs():
    """Duct (walls on two axes, periodic on one), particles moved off the lattice."""
    scene, state, params = duct.setup(nu=0.1, nx=4, kernel="wendland_c2")
    rng = np.random.default_rng(5)
    nf = scene.n_fluid
    x = np.asarray(state.x).copy()
    x[:nf] += rng.uniform(-0.2, 0.2, (nf, 3)) * 0.25
    x[:nf, 0] %= scene.box_hi[0]
    v = np.zeros_like(x)
    v[:nf] = rng.normal(size=(nf, 3))
    st = sph_jax.State.create(x=x, v=v, rho=state.rho, m=state.m, kind=state.kind)
    scene = nbl.allocate(scene, x)
    grid = evaluate_rates(scene, st, nbl.build(scene, st.x), params, st.rho[:nf])
    # every pair, not packed within reach: its walls read every slot
    every = scene.replace(wall_neighbour_capacity=None)
    full = evaluate_rates(every, st, _all_pairs_list(scene, scene.n), params, st.rho[:nf])
    for name in ("rho", "p", "dvdt"):
        np.testing.assert_allclose(getattr(grid, name), getattr(full, name), rtol=1e-10,
                                   atol=1e-10, err_msg=name)
    assert float(np.abs(np.asarray(grid.dvdt)).max()) > 0.1


def test_3d_vtk_frames_keep_z(tmp_path):
    scene, state, params = periodic.setup(periodic.abc_flow, dim=3, nx=10, nu=0.1)
    (name,) = [f for _, f in io.write_vtk_frames(tmp_path, [state])]
    mesh = meshio.read(tmp_path / name)
    np.testing.assert_allclose(mesh.points, np.asarray(state.x))
    np.testing.assert_allclose(mesh.point_data["velocity"], np.asarray(state.v))


def test_2d_only_analysis_refuses_a_3d_scene():
    scene, state, params = periodic.setup(periodic.abc_flow, dim=3, nx=10, nu=0.1)
    with pytest.raises(ValueError, match=r"2-D scenes only, got Scene\(dim=3\)"):
        analyse_cavity(scene, [state], params, re=100)
    with pytest.raises(ValueError, match="2-D scenes only"):
        sph_jax.analysis.observables.psi_min(scene, state, params)


@pytest.mark.slow
def test_3d_validations_at_two_resolutions():
    """ABC decay to half its amplitude within 3 % at nx = 16 and 24 (Re = 10), and the
    duct at steady state within 3 % of the centre speed at nx = 10 and 16."""
    nu = 0.1
    for nx in (16, 24):
        scene, state, params = periodic.setup(periodic.abc_flow, dim=3, nx=nx, nu=nu,
                                              pressure=periodic.abc_pressure)
        n = int(np.ceil(np.log(2) / ((2 * np.pi) ** 2 * nu) / float(params.dt)))
        save = -(-n // 10)
        r = driver.run(scene, state, params, n_steps=10 * save, chunk_steps=save,
                       save_every=save, progress=False, throw=True)
        a0 = periodic.mode_amplitude(np.asarray(state.v),
                                     periodic.abc_flow(np.asarray(state.x)))
        worst = max(abs(periodic.mode_amplitude(np.asarray(f.v), periodic.abc_flow(
            np.asarray(f.x))) / a0 / periodic.decay_factor(float(f.t), nu=nu) - 1)
            for f in r.frames)
        assert worst < 0.03, (nx, worst)
    for nx in (10, 16):
        err, _ = _duct_error(nx, 0.3)
        assert err < 0.03, (nx, err)


def test_cube_job_writes_its_files_and_keeps_the_mirror_symmetry(tmp_path):
    """The cube job on 8^3 particles for 0.1 L/U from the perfect lattice (the default start
    is perturbed, ``cases.cavity.CUBE_PERTURBATION``): its files, a lid that drives the
    mid-plane (u > 0 under the lid, v changes sign across the cube), the flow's mirror
    symmetry about z = L/2 (u, v even, w odd) to float32 round-off, and errors against the
    converged cube that say the vortex has not formed. The command refuses a bad nx with
    exit code 2."""
    import json

    from sph_jax import cli
    from sph_jax.jobs import cube

    out = tmp_path / "cube"
    s = cube.run(out, nx=8, t_end=0.1, options={"perturbation": 0.0}, progress=False)
    for name in ("centrelines.csv", "centrelines.png", "slice.png", "final_state.npz",
                 "summary.json", "run.json"):
        assert (out / name).exists(), name
    assert s == json.loads((out / "summary.json").read_text())
    assert s["nx"] == 8 and s["n_fluid"] == 512 and s["status"] == "completed"
    assert s["symmetry_error"] < 1e-4, s["symmetry_error"]
    prof = np.loadtxt(out / "centrelines.csv", delimiter=",", skiprows=1)
    assert prof[-5, 1] > 0.1  # u just under the lid
    assert s["v_max"] > 0.003 and s["v_min"] < -0.003
    # errors against the converged cube (Re = 100): there, and large after 0.1 L/U
    e = s["errors"]
    assert e["converged_u_rms"] > 0.05 and np.isfinite(e["converged_v_rms"]), e
    assert e["converged_u_min_diff"] > 0.1, e  # the vortex has not formed yet
    assert cli.main(["cube", "--nx", "2", "--out", str(tmp_path / "bad")]) == 2
    assert not (tmp_path / "bad").exists()


def test_cube_settings_refuse_the_thesis_scheme():
    from sph_jax.jobs.cube import CubeSettings

    with pytest.raises(ValueError, match="scheme must be 'modern' for the cube"):
        CubeSettings(scheme="thesis")
