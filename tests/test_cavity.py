"""Cavity: short runs in CI, the Re = 100 accuracy targets as slow tests."""

import json
import os

import jax
import numpy as np
import pytest

import sph_jax
from sph_jax.analysis import analyse_cavity, streamfunction, vortex_centre
from sph_jax.cases import cavity
from sph_jax.cli import main


def test_setup_counts_and_kinds():
    scene, state, params = cavity.setup(re=100.0, nx=20)
    assert scene.n_fluid == 400
    # 4 layers for Wendland C4's support 2 h = 4 dx (h = 2 dx); 3 for the quintic's
    # 3 h = 3 dx at h = dx
    assert scene.kernel == "wendland_c4" and scene.wall_velocity == "quadratic"
    assert scene.n_wall + scene.n_moving == 28 * 28 - 400
    s1, _, _ = cavity.setup(re=100.0, nx=20, kernel="quintic", h_factor=1.0)
    assert s1.n_wall + s1.n_moving == 26 * 26 - 400
    # a kernel given alone takes its own h / dx (the quintic pairs at 2 dx), not the default's
    _, _, p2 = cavity.setup(re=100.0, nx=20, kernel="quintic")
    assert abs(float(p2.h) - 1.2 / 20) < 1e-7
    with pytest.raises(ValueError, match="h_factor"):
        cavity.setup(re=100.0, nx=20, kernel="cubic")
    kind = np.asarray(state.kind)
    x = np.asarray(state.x)
    assert np.all(x[kind == 2][:, 1] > 1.0) and np.all(kind[: scene.n_fluid] == 0)
    assert abs(float(params.nu) - 0.01) < 1e-15
    assert float(params.dt) <= 0.25 * float(params.h) / (float(params.c0) + 1.0)


def test_short_run_develops_a_clockwise_vortex():
    scene, state, params = cavity.setup(re=100.0, nx=16)
    res = sph_jax.run(scene, state, params, t_end=2.0, chunk_steps=500, save_every=100,
                      progress=False)
    assert not res.failed, res.message
    a = analyse_cavity(res.scene, res.frames[-3:], params, re=100.0, n_grid=41)
    assert a["psi_min"] < -0.05  # clockwise primary vortex (psi < 0)
    xc, yc = a["vortex_centre"]
    assert 0.5 < xc < 0.8 and 0.6 < yc < 0.9
    assert a["errors"]["ghia_u_rms"] < 0.1


def test_streamfunction_of_solid_rotation():
    g = np.linspace(0, 1, 81)
    xx, yy = np.meshgrid(g, g, indexing="ij")
    # psi = sin(pi x) sin(pi y): u = dpsi/dy, v = -dpsi/dx, extremum at the centre
    u = np.pi * np.sin(np.pi * xx) * np.cos(np.pi * yy)
    v = -np.pi * np.cos(np.pi * xx) * np.sin(np.pi * yy)
    psi = streamfunction(g, -u, -v)
    (xc, yc), pmin = vortex_centre(g, psi)
    assert abs(xc - 0.5) < 1e-6 and abs(yc - 0.5) < 1e-6 and abs(pmin + 1.0) < 1e-3


def test_cli_writes_every_output(tmp_path):
    out = tmp_path / "cav"
    rc = main(["cavity", "--re", "100", "--nx", "12", "--out", str(out), "--t-end", "1",
               "--t-min", "0.5", "--no-progress", "--vtk"])
    assert rc == 0
    for f in ("summary.json", "final_state.npz", "centrelines.csv", "centrelines.png",
              "flow.png", "kinetic_energy.png", "vtk/frame.pvd"):
        assert (out / f).exists(), f
    # the profiles' header names the sampling they were made with (the quadratic fit)
    assert "fit of degree 2" in (out / "centrelines.csv").read_text().splitlines()[0]
    s = json.loads((out / "summary.json").read_text())
    for key in ("re", "nx", "scheme", "n_fluid", "n_wall", "dt", "n_steps", "t_end",
                "compile_s", "run_s", "steady", "vortex_centre", "psi_min"):
        assert key in s, key
    for key in ("ghia_u_rms", "ghia_u_max", "ghia_v_rms", "ghia_v_max", "vortex_distance"):
        assert np.isfinite(s["errors"][key]), key
    z = np.load(out / "final_state.npz")
    assert z["x"].shape == (s["n_fluid"] + s["n_wall"], 2)
    assert set(np.unique(z["kind"])) == {0, 1, 2}
    for k in ("h", "dx", "length", "lid_velocity", "re"):
        assert z[k].shape == ()
    import meshio

    first = sorted(f for f in os.listdir(out / "vtk") if f.endswith(".vtu"))[0]
    m = meshio.read(out / "vtk" / first)
    assert m.points.shape[0] == z["x"].shape[0] and "velocity" in m.point_data


def test_cli_bad_argument_is_a_clear_error(capsys):
    assert main(["cavity", "--nx", "0", "--no-progress"]) == 2
    assert "nx" in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.parametrize("nx", [50])
def test_cavity_re100_against_the_converged_solution(nx, tmp_path):
    from sph_jax.jobs import cavity as job

    s = job.run(str(tmp_path), re=100.0, nx=nx, progress=False)
    e = s["errors"]
    # measured (issue 16): converged u RMS 0.0038, v 0.0020, centre 0.0004, psi_min 1.1 %
    # weak; a run's averages scatter by ~0.001
    assert e["converged_u_rms"] <= 0.005 and e["converged_v_rms"] <= 0.003, e
    assert e["converged_vortex_distance"] <= 0.003 and e["converged_psi_min_rel"] < 0.02, e
    assert e["ghia_u_rms"] <= 0.008 and e["ghia_v_rms"] <= 0.010, e


def test_cavity_re100_nx20_reaches_steady_state_near_the_converged_solution(tmp_path):
    """The main job's accuracy in the default suite: Re = 100 at nx = 20 (float32, the job's
    own rules) to its steady stop. Against the converged solution, with the default of issue
    16 (2026-12-22, three runs that differ only in round-off: this suite's, a plain process's
    and one compiled with LLVM -O1): u RMS 0.0049 / 0.0049 / 0.0049, v RMS 0.0027 / 0.0031 /
    0.0042, vortex centre 0.0045 / 0.0039 / 0.0034 L off, psi_min 0.2-0.9 % weak (Ghia: u
    0.0049-0.0053, v 0.0031-0.0037). The bounds are about 1.3x the largest of those: the
    centre's scatter is +-0.0005 L from round-off alone (a bound of 0.0043 failed under -O1). A
    broken term (viscosity, pressure, the walls' no-slip) moves these by far more; nx = 50
    divides the profile errors by 2-7."""
    from sph_jax.jobs import cavity as job

    s = job.run(str(tmp_path), re=100.0, nx=20, progress=False)
    assert s["steady"] and not s["failed"] and s["dtype"] == "float32", s
    e = s["errors"]
    assert e["converged_u_rms"] <= 0.0065 and e["converged_v_rms"] <= 0.0055, e
    assert e["converged_vortex_distance"] <= 0.006, e
    assert abs(e["converged_psi_min_rel"]) <= 0.015, e
    assert e["ghia_u_rms"] <= 0.007 and e["ghia_v_rms"] <= 0.005, e


def test_physical_units_are_dynamically_similar():
    """Water in a 1 mm cavity at U = 0.1 m/s (Re = 100) is the unit cavity, rescaled."""
    sc1, st1, p1 = cavity.setup(re=100.0, nx=10)
    sc2, st2, p2 = cavity.setup(re=100.0, nx=10, length=1e-3, lid_velocity=0.1, rho0=1000.0)
    assert abs(float(p2.nu) - 1e-6) < 1e-18
    a, _ = sph_jax.simulate(sc1, st1, p1, 50)
    b, _ = sph_jax.simulate(sc2, st2, p2, 50)
    np.testing.assert_allclose(np.asarray(b.x) / 1e-3, a.x, atol=1e-9)
    np.testing.assert_allclose(np.asarray(b.v) / 0.1, a.v, atol=1e-8)
    np.testing.assert_allclose(np.asarray(b.p) / (1000.0 * 0.1**2), a.p, atol=1e-8)


def test_reference_data():
    from sph_jax.analysis import references

    g = references.ghia(3200)
    y, u = g["u"]
    assert np.isnan(u[np.isclose(y, 0.4531)]).all()  # misprint masked
    assert np.isnan(references.ghia(10000)["u"][1][np.isclose(y, 0.5)]).all()
    assert np.isfinite(references.ghia(100)["u"][1]).all()
    bp = references.botella_peyret(1000)
    assert bp["u"][0][0] == 0.0 and bp["u"][1][-1] == 1.0
    assert list(references.reference_profiles(1000)) == ["converged", "ghia", "botella"]
    with pytest.raises(ValueError, match="re"):
        references.ghia(150)


def test_cli_sweep_writes_members_table_and_figure(tmp_path):
    out = tmp_path / "sw"
    rc = main(["sweep", "--re", "1", "100", "--nx", "10", "--t-end", "0.2", "--t-min", "0.1",
               "--out", str(out), "--no-progress"])
    assert rc == 0
    for f in ("sweep.json", "sweep_table.md", "centrelines.png", "re1/summary.json",
              "re100/summary.json", "re100/run.json", "re100/frames/particles.npz"):
        assert (out / f).exists(), f
    s = json.loads((out / "sweep.json").read_text())
    assert [m["re"] for m in s["members"]] == [1.0, 100.0]
    assert not any(m["failed"] for m in s["members"])
    assert "ghia_u_rms" in s["members"][1]["errors"]


@pytest.mark.parametrize("options", [{}, {"kernel": "quintic", "h_factor": 1.0}],
                         ids=["default", "quintic_h_dx"])
def test_low_reynolds_sound_speed_rule_keeps_fluid_inside(options):
    # with c0 = 10 U a particle crosses the lid surface by step 97 at h = dx (+0.08 dx by step
    # 300, +0.15 dx by 3000; it stays short of the first wall row, Scene.escape_margin), and
    # leaves the box with the default's Wendland C4 at h = 2 dx; the rule's length is dx (with
    # h in its place, 14 U at h = 2 dx, fluid left the box at t = 0.47 L/U)
    from sph_jax.studies.stability import wall_excursion

    assert cavity.sound_speed_factor(10.0, 40) == pytest.approx(20.0)
    assert cavity.sound_speed_factor(10.0, 40, h_factor=2.0) == pytest.approx(20.0)
    assert cavity.sound_speed_factor(100.0, 50) == 10.0
    for c0, inside in ((None, True), (10.0, False)):
        scene, state, params = cavity.setup(re=10.0, nx=40, **options,
                                            **({} if c0 is None else {"c0_factor": c0}))
        res = sph_jax.run(scene, state, params, n_steps=300, chunk_steps=300, save_every=5,
                          progress=False)
        depth = wall_excursion(scene, res.frames) * 40  # past the wall surface, in dx
        if inside:
            assert not res.failed and depth < -0.05, (res.message, depth)
        else:
            assert res.failed or depth > 0.02, (c0, depth)


def test_verlet_skin_in_units_of_h_keeps_rebuilds_per_step_and_the_list_exact():
    """The time step is 0.25 h / (c0 + U), so a skin of ``SKIN_PER_H`` h rebuilds the list
    every as many steps whatever the kernel's h / dx (the default's 2 dx, the quintic's
    1.2 dx; at the old 0.3 dx the Wendland kernel rebuilt 2x as often: 60 against 30 builds
    here). The Verlet list still holds every pair within the kernel's support at the end
    (brute force), and the run is the one with the old skin (float64): a skin only decides
    when the list is rebuilt, never which pairs interact."""
    from sph_jax.engine import neighbours as nbl
    from sph_jax.engine.rollouts import initialise
    from sph_jax.engine.step import make_step

    builds, finals = {}, {}
    for kernel, skin in ((None, None), ("quintic", None), (None, 0.3)):
        scene, state, params = cavity.setup(re=100.0, nx=12, kernel=kernel, skin_factor=skin)
        if skin is None:
            assert scene.skin == pytest.approx(cavity.SKIN_PER_H * float(params.h))
        step = make_step(scene)
        carry = initialise(scene, state, params)
        start = int(carry[1].n_builds)
        run = jax.jit(lambda c, step=step, params=params: jax.lax.scan(
            lambda c, _: (step(c, params), None), c, None, length=400)[0])
        final, nl = run(carry)
        assert int(final.status) == 0
        builds[kernel, skin], finals[kernel, skin] = int(nl.n_builds) - start, final
        x, idx, n = np.asarray(final.x), np.asarray(nl.idx), scene.n
        listed = {(i, int(j)) for i in range(n) for j in idx[i] if j < n}
        exact = scene.replace(skin=0.0, h_max=float(params.h))  # cut-off: support x h
        assert nbl.brute_force_pairs(exact, x) <= listed
    ratio = builds[None, None] / builds["quintic", None]
    assert builds[None, None] >= 10 and 0.75 < ratio < 1.33, builds
    assert builds[None, 0.3] > 1.5 * builds[None, None], builds
    dx = 1.0 / 12
    np.testing.assert_allclose(np.asarray(finals[None, None].x), np.asarray(finals[None, 0.3].x),
                               rtol=0, atol=1e-8 * dx)
