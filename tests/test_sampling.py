"""Post-processing and wall velocity against exact fields: the moving-least-squares sampler
reproduces quadratics (Shepard's average does not), the "linear" wall velocity reproduces a
linear shear through the walls (Adami's does not), and both lower the error they target."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from test_physics import _poiseuille_errors

from sph_jax.analysis.interpolation import mirrored_wall_velocity, sample_velocity
from sph_jax.cases import cavity, periodic
from sph_jax.studies.accuracy import (
    distance_to_walls,
    sampling_error,
    viscous_acceleration,
    wall_consistency,
)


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


def test_quadratic_wall_velocity_continues_a_curved_boundary_layer_through_the_walls():
    """u = y^2: quadratic in the depth behind the bottom wall (u_w = 0) and the lid (U = 1),
    as a boundary layer is. The "quadratic" wall velocity of the two layers within 2 dx is
    the profile's own value at each particle's depth; the "linear" one misses the curvature
    by a fraction of (layer depth)^2 (deeper layers reach too few fluid rows to fix a
    curvature and blend to the linear profile)."""
    errs = {}
    for wv in ("quadratic", "linear"):
        scene, state, params = cavity.setup(re=100.0, nx=24)
        state = _with_velocity(state, scene.n_fluid,
                               lambda x, y: np.stack([y**2, 0.0 * y], 1))
        v = np.asarray(mirrored_wall_velocity(scene, state, params, form=wv))[scene.n_fluid:]
        xw = np.asarray(state.x[scene.n_fluid:])
        depth = np.maximum(-xw[:, 1], xw[:, 1] - 1.0)
        away = (xw[:, 0] > 0.2) & (xw[:, 0] < 0.8) & (depth > 0) & (depth < 2.0 / 24)
        errs[wv] = np.abs(v[away, 0] - xw[away, 1] ** 2).max()
    assert errs["quadratic"] < 1e-5, errs
    assert errs["linear"] > 0.5 * (1.5 / 24) ** 2, errs


def test_wall_depth_floor_bounds_the_ghosts_shear_and_leaves_the_lattice_exact():
    """``Scene.wall_depth_floor``. On the lattice the first fluid row is half a spacing deep,
    so a floor of 0.5 dx leaves the linear and quadratic profiles exact (u = y, u = y^2).
    A fluid particle pressed to 0.07 dx under the lid's corner with u = -0.47 (what the
    failed run at Re = 1000, nx = 50, p_b = 2 rho0 c0^2 had at t = 34.8 L/U) makes the lid's
    deep ghosts see only it: their velocity is v_wall + (v_wall - v_f) d_w / max(d_f, floor
    dx), 10-20 U with a floor of 0.25 dx, and the floor bounds it at d_w / (floor dx)."""
    nx = 24
    dx = 1.0 / nx
    for f, exact in ((lambda x, y: np.stack([y, 0.0 * y], 1), lambda y: y),
                     (lambda x, y: np.stack([y**2, 0.0 * y], 1), lambda y: y**2)):
        scene, state, params = cavity.setup(re=100.0, nx=nx, wall_depth_floor=0.5)
        state = _with_velocity(state, scene.n_fluid, f)
        v = np.asarray(mirrored_wall_velocity(scene, state, params,
                                              form="quadratic"))[scene.n_fluid:]
        xw = np.asarray(state.x[scene.n_fluid:])
        depth = np.maximum(-xw[:, 1], xw[:, 1] - 1.0)
        away = (xw[:, 0] > 0.2) & (xw[:, 0] < 0.8) & (depth > 0) & (depth < 2.0 * dx)
        assert np.abs(v[away, 0] - exact(xw[away, 1])).max() < 1e-5

    worst = {}
    for floor in (0.25, 0.5):
        scene, state, params = cavity.setup(re=1000.0, nx=nx, wall_depth_floor=floor)
        nf = scene.n_fluid
        x = np.array(state.x[:nf])
        corner = int(np.argmin(np.hypot(x[:, 0], x[:, 1] - 1.0)))  # (dx/2, 1 - dx/2)
        u = np.zeros((nf, 2))
        u[:, 0] = 0.1
        u[corner] = [-0.47, 0.47]
        x[corner] = [0.6 * dx, 1.0 - 0.07 * dx]
        state = eqx.tree_at(lambda s: (s.x, s.v), state,
                            (state.x.at[:nf].set(jnp.asarray(x, state.x.dtype)),
                             state.v.at[:nf].set(jnp.asarray(u, state.v.dtype))))
        xw = np.asarray(state.x[nf:])
        lid = (xw[:, 1] > 1.0) & (xw[:, 0] > 0) & (xw[:, 0] < 3 * dx)  # over the corner
        d_w = xw[lid, 1] - 1.0
        for form in ("linear", "quadratic"):
            v = np.asarray(mirrored_wall_velocity(scene, state, params, form=form))[nf:]
            worst[floor, form] = np.abs(v[lid, 0] - 1.0).max()
            if form == "linear":  # |v_wall - v_f| <= 1.47: the profile's slope is bounded
                assert np.all(np.abs(v[lid, 0] - 1.0) <= d_w / (floor * dx) * 1.47 + 1e-4)
    assert worst[0.25, "quadratic"] > 10.0, worst  # the amplified shear the floor is for
    for form in ("linear", "quadratic"):
        assert worst[0.5, form] < 0.65 * worst[0.25, form], worst


def test_quadratic_wall_velocity_has_finite_derivatives_with_fluid_on_the_wall_surface():
    """float32: a wall particle whose only fluid neighbour sits 1.8e-4 d_min in front of the
    wall surface (seen at step 264 of the default cavity at nx = 30) has moments S2 S4 of
    4e-23, whose square underflows: its derivatives in the depths, weights and d_min were
    NaN. The depths then count as all at the surface (``QUADRATIC_SCALE_FLOOR``: the linear
    profile), and a wall whose fluid spreads over several depths keeps the quadratic fit."""
    from sph_jax.physics.boundary import linear_wall_velocity, quadratic_wall_velocity

    f32 = jnp.float32
    v_wall = jnp.zeros((2, 2), f32)
    d_w, d_min = jnp.asarray([0.5, 0.5], f32), f32(0.25)
    v_f = jnp.asarray([[[0.3, 0.0], [0.5, 0.0], [0.7, 0.0]]] * 2, f32)

    def wall(d_f, w, d_min):
        return quadratic_wall_velocity(w, d_f, v_f, d_w, v_wall, d_min=d_min, w_full=f32(6.4),
                                       floor=f32(3e-5))

    d_f = jnp.asarray([[4.6e-5, 1.0, 2.0], [0.5, 1.0, 1.5]], f32)  # row 0: one fluid neighbour
    w = jnp.asarray([[4.4e-3, 0.0, 0.0], [3.0, 2.0, 1.0]], f32)
    grads = jax.grad(lambda *a: jnp.sum(wall(*a) ** 2), argnums=(0, 1, 2))(d_f, w, d_min)
    assert all(np.all(np.isfinite(np.asarray(g))) for g in grads), grads
    v = np.asarray(wall(d_f, w, d_min))
    lin = np.asarray(linear_wall_velocity(w.sum(1), jnp.sum(w[..., None] * v_f, axis=1),
                                          jnp.sum(w * d_f, axis=1), d_w, v_wall, d_min=d_min,
                                          floor=f32(3e-5)))
    np.testing.assert_allclose(v[0], lin[0], rtol=1e-6)  # all at the surface: linear
    # v_f = 0.4 d_f - 0.1 d_f^2 + ... through the three depths: the fit extrapolates it
    assert abs(v[1, 0] - lin[1, 0]) > 1e-3, (v, lin)


def test_mirrored_wall_velocity_has_finite_derivatives_beside_fluid_and_padded_slots():
    """Morris's mirrored wall velocity is evaluated for every neighbour slot and kept for the
    wall ones: a fluid neighbour or a padded slot (x_j = 0, on the box corner) has depth 0
    behind the wall, where sqrt's derivative is infinite; every gradient of the cavity with
    ``wall_velocity="mirror"`` was NaN. The wall slot's derivative matches central
    differences of d_j / d_i (Morris, Fox & Zhu 1997 sec. 3.3)."""
    from sph_jax.physics.boundary import mirror_wall_velocity_pair

    lo, hi, walled = jnp.zeros(2), jnp.ones(2), (True, True)
    x_i = jnp.asarray([0.5, 0.1])
    v_i = jnp.asarray([[0.2, 0.0]])

    def v_mirror(x_i, x_j):  # slots: a wall particle 0.05 below y = 0, a fluid one, padding
        x_j = x_j[None]
        out = mirror_wall_velocity_pair(x_i - x_j, x_j, v_i, jnp.zeros_like(x_j), lo, hi,
                                        walled, d_min=0.025)
        return out[0, :, 0]

    x_j = jnp.asarray([[0.52, -0.05], [0.45, 0.12], [0.0, 0.0]])
    jac, jac_j = (np.asarray(a) for a in jax.jacobian(v_mirror, argnums=(0, 1))(x_i, x_j))
    assert np.all(np.isfinite(jac_j)), jac_j  # NaN in the fluid and padded slots' rows
    # wall slot: v = -0.2 d_j / d_i, d_j = -y_j, d_i = y_i: d/dy_j = 0.2 / d_i = 2
    assert np.all(jac_j[1:] == 0.0) and abs(jac_j[0, 0, 1] - 2.0) < 1e-12, jac_j
    # wall slot: -0.2 d_j / d_i with d_j = 0.05, d_i = 0.1: d/dy_i = 0.2 d_j / d_i^2 = 1.0
    eps = 1e-5
    fd = (v_mirror(x_i + jnp.asarray([0.0, eps]), x_j)[0]
          - v_mirror(x_i - jnp.asarray([0.0, eps]), x_j)[0]) / (2 * eps)
    np.testing.assert_allclose(jac[0, 1], float(fd), rtol=1e-5)
    np.testing.assert_allclose(jac[0, 1], 1.0, rtol=1e-5)
    assert np.all(jac[1:] == 0.0)  # fluid and padded slots keep v_j: no mirrored part


def test_post_processing_error_of_a_converged_field_is_small():
    """The converged field (finite differences, n = 64) on the nx = 30 particles, analysed
    as a run is: the centreline, centre and psi_min errors of the sampling alone."""
    e = sampling_error(100.0, 30, n_fd=64)
    assert e["u_rms"] < 6e-4 and e["v_rms"] < 6e-4, e
    assert abs(e["psi_min_rel"]) < 2e-3 and e["vortex_distance"] < 2e-3, e
    shepard = sampling_error(100.0, 30, n_fd=64, order=0)
    assert shepard["u_rms"] > 2 * e["u_rms"], (shepard, e)


@pytest.mark.parametrize("wv", ["linear", "quadratic", "mirror"])
def test_poiseuille_with_each_wall_velocity(wv):
    """Start-up and steady Poiseuille flow against the series solution with each no-slip
    wall velocity, at least as close as Adami's."""
    errs = _poiseuille_errors(20, [0.1, 1.0], wall_velocity=wv)
    base = _poiseuille_errors(20, [0.1, 1.0])
    assert max(errs) < 0.02, errs
    assert errs[-1] <= base[-1] * 1.05, (errs, base)


def _grid_and_all(scene, state, params, pts, **kw):
    """The grid's and the all-particle samples (jitted: eager op-by-op tracing is slow)."""
    out = []
    for search in ("grid", "all"):
        f = jax.jit(lambda s, p, q, search=search: sample_velocity(scene, s, p, q, search=search,
                                                                   **kw))
        out.append(np.asarray(f(state, params, jnp.asarray(pts, state.x.dtype))))
    return out


def test_grid_sampler_equals_the_all_particle_sums():
    """The sums over the grid cells around each point (the default) equal the sums over all
    particles: in the walled cavity (wall velocities included, points on and beyond the
    walls), in a periodic box (points across the periodic faces) and in 3-D; a disordered
    fluid, so that no lattice symmetry hides a missed particle."""
    rng = np.random.default_rng(3)
    scene, state, params = cavity.setup(re=100.0, nx=20)
    x = state.x.at[:scene.n_fluid].add(jnp.asarray(rng.normal(0, 0.2 / 20, (scene.n_fluid, 2)),
                                                   state.x.dtype))
    state = _with_velocity(eqx.tree_at(lambda s: s.x, state, x), scene.n_fluid,
                           lambda x, y: np.stack([np.sin(3 * x) * y, x * x - y], 1))
    pts = rng.uniform(-0.05, 1.05, (200, 2))
    for order in (0, 2):
        grid, every = _grid_and_all(scene, state, params, pts, order=order)
        assert np.all(np.isfinite(grid))
        np.testing.assert_allclose(grid, every, atol=2e-6, rtol=0)
    for form in ("linear", "adami"):
        g, a = (jax.jit(lambda s, p, search=search: mirrored_wall_velocity(
            scene, s, p, form=form, search=search))(state, params) for search in ("grid", "all"))
        np.testing.assert_allclose(np.asarray(g), np.asarray(a), atol=2e-6, rtol=0)

    for dim, nx in ((2, 16), (3, 16)):  # 3^dim C below N: the grid's own path
        sc, st, pr = periodic.setup(periodic.abc_flow if dim == 3 else periodic.taylor_green_2d,
                                    dim=dim, nx=nx, nu=0.1, perturbation=0.2)
        pts = rng.uniform(-0.1, 1.1, (100, dim))  # beyond the faces: minimum images
        grid, every = _grid_and_all(sc, st, pr, pts, walls=False, order=1)
        assert np.all(np.isfinite(grid))
        np.testing.assert_allclose(grid, every, atol=2e-6, rtol=0)


def test_grid_sampler_is_nan_when_the_grid_cannot_hold_every_particle_in_reach():
    """A cell capacity below the fullest cell's occupancy, or an h whose support passes the
    grid's cut-off, would drop particles from the sums: NaN, not a short sum."""
    scene, state, params = cavity.setup(re=100.0, nx=20)
    pts = jnp.asarray([[0.5, 0.5], [0.1, 0.9]], state.x.dtype)

    def sample(sc, prm, search="grid"):
        return np.asarray(jax.jit(lambda s, p: sample_velocity(sc, s, p, pts, order=2,
                                                               search=search))(state, prm))

    assert np.all(np.isfinite(sample(scene, params)))
    small = scene.replace(cell_capacity=4)
    assert np.all(np.isnan(sample(small, params)))
    walls = jax.jit(lambda s, p: mirrored_wall_velocity(small, s, p))(state, params)
    assert np.all(np.isnan(np.asarray(walls)[scene.n_fluid:]))
    far = eqx.tree_at(lambda p: p.h, params, jnp.asarray(1.5 * scene.cutoff / scene.support,
                                                         params.h.dtype))
    assert np.all(np.isnan(sample(scene, far)))
    assert np.all(np.isfinite(sample(scene, far, "all")))


def test_a_stencil_no_smaller_than_every_particle_sums_over_all_of_them():
    """A coarse grid (the 3-D box at nx = 10: 3^3 cells of 74, 1998 stencil slots for 1000
    particles) gains nothing from the cells: the sampler sums over every particle, so it
    stays exact even with an h past the grid's cut-off, where the grid's own path is NaN."""
    sc, st, pr = periodic.setup(periodic.abc_flow, dim=3, nx=10, nu=0.1, perturbation=0.2)
    assert 27 * sc.cell_capacity >= sc.n
    pts = np.random.default_rng(5).uniform(0.0, 1.0, (50, 3))
    far = eqx.tree_at(lambda p: p.h, pr, jnp.asarray(1.2 * sc.cutoff / sc.support, pr.h.dtype))
    grid, every = _grid_and_all(sc, st, far, pts, walls=False, order=1)
    assert np.all(np.isfinite(grid))
    np.testing.assert_allclose(grid, every, atol=1e-6, rtol=0)


def test_viscous_term_at_the_walls_against_a_converged_field():
    """A priori, the converged Re = 100 field (finite differences, n = 128) on the nx = 40
    particles: along the middle of every face (0.1 to 0.9 L) the SPH viscous acceleration
    summed over the wall's band matches nu lap v of the same field with the quadratic wall
    velocity, and the linear one (the quadratic's fit without its curvature) falls short on
    every face; beyond the walls' reach the Laplacian is the field's."""
    quad = wall_consistency(100.0, 40, n_fd=128, wall_velocity="quadratic")
    lin = wall_consistency(100.0, 40, n_fd=128, wall_velocity="linear")
    for face in ("lid", "bottom", "left", "right"):
        q, li = quad["faces"][face]["middle"], lin["faces"][face]["middle"]
        assert abs(q["sph"] / q["exact"] - 1) < 0.05, (face, q)
        assert li["sph"] / li["exact"] - 1 < -0.08, (face, li)
    assert quad["interior"]["rel_rms"] < 0.06 and abs(quad["interior"]["slope"] - 1) < 0.03


def _interior_laplacian_ratio(**options):
    """SPH viscous acceleration / (nu lap v) of u = 3y^2 - x^2 + xy, v = x^2 + 2y^2 (lap = 4,
    6) on the nx = 40 cavity lattice, at particles beyond one support (plus 2 dx) from every
    wall (``studies.accuracy.viscous_acceleration``). ``(M, 2)``."""
    sc, st, p = cavity.setup(re=100.0, nx=40, **options)
    nf = sc.n_fluid
    st = _with_velocity(st, nf, lambda x, y: np.stack([3 * y**2 - x**2 + x * y,
                                                       x**2 + 2 * y**2], 1))
    st = eqx.tree_at(lambda s: s.vt, st, st.v)
    deep = distance_to_walls(st.x[:nf]) > 2 * p.h + 2 / 40
    return viscous_acceleration(sc, st, p)[deep] / (float(p.nu) * np.array([4.0, 6.0]))


def test_morris_viscosity_of_a_quadratic_field_is_exact_but_for_its_regulariser():
    """The Morris Laplacian (Morris et al. 1997 eq. 8) of a quadratic field is exact but for
    its regulariser eta^2 / (r^2 + eta^2): at the 2-D cavity's Wendland C4, h = 2 dx, Morris's
    eta = 0.1 h (the default) leaves the force about 2 % low at every interior particle (a 2 %
    lower viscosity), eta = 0.1 dx within 1 %, and a tiny eta is exact within the lattice
    sums' 0.3 %. A regulariser <= 0 is refused."""
    morris = _interior_laplacian_ratio()
    assert len(morris) > 500, len(morris)
    assert np.all(morris < 0.985) and np.all(morris > 0.97), (morris.min(), morris.max())
    spacing = _interior_laplacian_ratio(viscous_regulariser=0.0025)
    assert np.all(np.abs(spacing - 1) < 0.01), (spacing.min(), spacing.max())
    tiny = _interior_laplacian_ratio(viscous_regulariser=1e-6)
    assert np.all(np.abs(tiny - 1) < 0.003), (tiny.min(), tiny.max())
    with pytest.raises(ValueError, match="viscous_regulariser"):
        cavity.setup(re=100.0, nx=8, viscous_regulariser=0.0)


def test_accuracy_walls_prints_a_row_per_case_and_wall_velocity(capsys):
    """``sph-jax accuracy walls``: one table row per (case, wall velocity), and a bad case
    is refused with the argument named."""
    from sph_jax.cli import main

    assert main(["accuracy", "walls", "--cases", "100:20", "--n-fd", "32",
                 "--wall-velocities", "linear", "quadratic"]) == 0
    rows = [r for r in capsys.readouterr().out.splitlines() if r.startswith("| 100 | 20 |")]
    assert [r.split("|")[3].strip() for r in rows] == ["linear", "quadratic"], rows
    assert main(["accuracy", "walls", "--cases", "100"]) == 2
    assert "--cases takes RE:NX" in capsys.readouterr().err
