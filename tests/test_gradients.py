"""End-to-end gradients of a cavity observable: Taylor tests, JVP = VJP, checkpointing."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import sph_jax
from sph_jax.analysis import analyse_cavity
from sph_jax.analysis.cavity import SAMPLING_ORDER
from sph_jax.analysis.gradients import checked, direction, taylor_test
from sph_jax.analysis.observables import centreline_error, ghia_reference, psi_min
from sph_jax.cases import cavity
from sph_jax.engine import neighbours as nbl
from sph_jax.engine.rollouts import (
    ADJOINT_LIST_BYTES,
    adjoint_scan_steps,
    carry_storage,
    initialise,
)
from sph_jax.engine.step import make_replay, make_step, read_and_changed

NAMES = ("h", "c0", "nu", "alpha", "beta")


@pytest.fixture(scope="module")
def problem():
    scene, state, params = cavity.setup(re=100.0, nx=10, artificial_viscosity=True)
    # room for h to be perturbed: the grid cut-off is static, the kernel uses the traced h
    scene = nbl.allocate(scene.replace(h_max=1.2 * scene.h_max), np.asarray(state.x))
    params = eqx.tree_at(lambda p: (p.alpha, p.beta), params,
                         (jnp.asarray(0.1), jnp.asarray(0.2)))
    return scene, state, params, ghia_reference(100)


def _objective(problem, n_steps, checkpoint="nested"):
    scene, state, _, ref = problem

    def f(p):
        s, _ = sph_jax.simulate(scene, state, p, n_steps, checkpoint=checkpoint)
        return checked(centreline_error(scene, s, p, ref), s)

    return f


def _check(r):
    err = np.asarray(r["rel_err"])
    assert err.min() <= 1e-6, r
    assert abs(r["jvp"] - r["vjp"]) <= 1e-10 * abs(r["jvp"]), r
    # central differences: the error falls ~100x per decade of eps until round-off
    # (unless the largest eps is already at the floor)
    best = int(np.argmin(err))
    assert err[0] < 1e-6 or (best > 0 and np.max(err[:best] / err[1:best + 1]) > 30), r


@pytest.mark.parametrize("name", ("h", "all"))
def test_taylor_20_steps(problem, name):
    params = problem[2]
    t = direction(params, NAMES if name == "all" else (name,), seed=1)
    _check(taylor_test(_objective(problem, 20), params, t))


@pytest.mark.slow
@pytest.mark.parametrize("name", ("c0", "nu", "alpha", "beta"))
def test_taylor_20_steps_each_parameter(problem, name):
    params = problem[2]
    _check(taylor_test(_objective(problem, 20), params, direction(params, (name,), seed=1)))


@pytest.mark.parametrize("checkpoints", [
    ("adjoint",),  # the package's own reverse pass (replay, ring of lists): in the default suite
    # the library's checkpoints (``jax.checkpoint`` per step and nested) are checked against
    # finite differences by the Taylor tests; against plain reverse mode across rebuilds here
    pytest.param(("step", "nested"), marks=pytest.mark.slow)])
def test_every_checkpointing_gives_the_plain_gradient_across_neighbour_rebuilds(problem,
                                                                               checkpoints):
    """``"step"``, ``"nested"`` and ``"adjoint"`` give the gradient of plain reverse mode
    (which stores everything), every leaf, in a rollout whose neighbour list is rebuilt: with
    a skin of 2 % of the default (and the grid's own cut-off, no room for h) the list is
    rebuilt 9 times in 30 steps and its pairs change 3 times, inside ``"nested"``'s chunks
    and across them. ``"adjoint"`` stores of each step's carry the rows the step reads and changes,
    keeps the lists it built in a ring and reads them back, or rebuilds those the ring no
    longer holds: walking back from the end, every step gets the very list it had going
    forward, whatever the ring holds."""
    _, state, params, ref = problem  # the fixture's start and parameters (alpha, beta on)
    scene = cavity.setup(re=100.0, nx=10, artificial_viscosity=True)[0]  # its own cut-off
    small = nbl.allocate(scene.replace(skin=0.02 * scene.skin), np.asarray(state.x))
    step, carry = jax.jit(make_step(small)), initialise(small, state, params)
    carries = []
    for _ in range(30):
        carries.append(carry)
        carry = step(carry, params)
    assert int(carry[0].status) == 0 and int(carry[1].n_builds) >= 5
    assert not np.array_equal(np.asarray(carry[1].idx), np.asarray(carries[0][1].idx))
    one_list = small.n * small.neighbour_capacity * 2  # int16 indices
    rings = ((0, 0), (3, 3 * one_list), (31, ADJOINT_LIST_BYTES))
    for ring, list_bytes in rings if "adjoint" in checkpoints else ():
        # the lists kept by the forward pass: none (every one rebuilt), the last 3 (the
        # earlier ones rebuilt), or all
        storage = carry_storage(small, 30, list_bytes=list_bytes)
        kept = storage.kept(carries[0])
        assert (kept[1] is None) if ring == 0 else kept[1].shape[0] == ring
        for c in carries:
            kept = storage.keep(kept, c)
        load = jax.jit(storage.load)
        cache = storage.start(carry, kept)
        for c in reversed(carries):
            (_, nl), cache = load(storage.store(c), cache, kept)
            np.testing.assert_array_equal(np.asarray(nl.idx), np.asarray(c[1].idx))
        if ring:  # and they are read from the ring: an emptied ring gives wrong lists
            cache, wrong = storage.start(carry, kept), 0
            for c in reversed(carries):
                (_, nl), cache = load(storage.store(c), cache,
                                      (kept[0], jnp.zeros_like(kept[1])))
                wrong += not np.array_equal(np.asarray(nl.idx), np.asarray(c[1].idx))
            assert wrong >= min(ring - 1, 5), (ring, wrong)  # not the last: the cache has it

    def f(p, ck):
        s, _ = sph_jax.simulate(small, state, p, 30, checkpoint=ck)
        return checked(centreline_error(small, s, p, ref), s)

    plain, *others = (jax.jit(jax.grad(lambda p, ck=ck: f(p, ck)))(params)
                      for ck in (False, *checkpoints))
    for g in others:
        for a, b in zip(jax.tree_util.tree_leaves(plain), jax.tree_util.tree_leaves(g)):
            np.testing.assert_allclose(np.asarray(b), np.asarray(a), rtol=1e-10, atol=1e-14)
    assert all(abs(float(getattr(plain, name))) > 0 for name in NAMES)


def _floats(tree):
    return [np.asarray(x) for x in jax.tree_util.tree_leaves(tree)
            if jnp.issubdtype(jnp.result_type(x), jnp.inexact)]


def test_replay_is_the_step_in_every_floating_output_at_rebuilds_and_at_a_failure(problem):
    """The adjoint's reverse pass differentiates ``make_replay`` (no list update, no checks)
    given the list and status the step ended with: it must give the step's floating outputs,
    bit for bit, at steps that rebuild the list and at steps that keep it, and the frozen
    input where the step fails (a NaN velocity, which ``check_status`` flags)."""
    _, state, params, _ = problem
    scene = cavity.setup(re=100.0, nx=10, artificial_viscosity=True)[0]
    small = nbl.allocate(scene.replace(skin=0.02 * scene.skin), np.asarray(state.x))
    step, replay = jax.jit(make_step(small)), jax.jit(make_replay(small))
    carry, rebuilt = initialise(small, state, params), 0
    for _ in range(20):
        out = step(carry, params)
        again = replay(carry, params, out[1], out[0].status)
        rebuilt += int(out[1].n_builds != carry[1].n_builds)
        for a, b in zip(_floats(out), _floats(again)):
            np.testing.assert_array_equal(b, a)
        carry = out
    assert rebuilt >= 3 and int(carry[0].status) == 0
    bad = (eqx.tree_at(lambda s: s.v, carry[0], carry[0].v.at[0, 0].set(jnp.nan)), carry[1])
    out = step(bad, params)
    assert int(out[0].status) != 0 and int(out[0].fail_step) == int(bad[0].step) + 1
    again = replay(bad, params, out[1], out[0].status)
    for a, b, c in zip(_floats(out), _floats(again), _floats(bad)):
        np.testing.assert_array_equal(b, a)
        np.testing.assert_array_equal(b, c)  # frozen at the input
    with pytest.raises(ValueError, match="sort_by_cell"):
        make_replay(small.replace(sort_by_cell=True))


# methods whose steps read different arrays (``step.read_and_changed``)
RECORD_METHODS = {
    "modern": dict(re=100.0, nx=8, artificial_viscosity=True),
    "continuity, delta-SPH, energy, mirror walls, gradient correction": dict(
        re=100.0, nx=8, density="continuity", density_diffusion="molteni", energy=True,
        wall_velocity="mirror", gradient_correction=True, artificial_viscosity=True),
    "thesis: leap-frog, virtual walls, XSPH, h from the density rate": dict(
        re=0.5, nx=8, scheme="thesis", density="continuity", smoothing_length="rate",
        energy=True),
}


@pytest.mark.parametrize("method", [
    # the default's arrays are a subset of the next method's (which has the transport
    # velocity too): slow only
    pytest.param(m, marks=pytest.mark.slow) if m == "modern" else m for m in RECORD_METHODS])
def test_adjoint_record_holds_every_array_the_step_reads_and_changes(method):
    """``carry_storage`` records of each step only ``step.read_and_changed``'s rows and takes
    the rest from the first carry. Every row it does not record is given a stale value in
    the first carry (finite, far from any it takes), but for what cannot change (masses,
    kinds, the walls' positions and smoothing lengths: walls are not integrated): the
    forward run and the adjoint's gradient, every ``Params`` leaf, must still be plain
    reverse mode's from the clean carry (float64, 1e-10). A step that read a stale row
    would give another value or gradient."""
    opts = dict(RECORD_METHODS[method])
    scene, state, params = cavity.setup(opts.pop("re"), opts.pop("nx"), **opts)
    scene = scene.replace(h_max=1.1 * scene.h_max)
    scene = nbl.allocate(scene, np.asarray(state.x))
    n_steps, step, nf = 12, make_step(scene), scene.n_fluid
    carry = initialise(scene, state, params)
    rows = read_and_changed(scene)
    constant = {"x": nf, "h": nf}  # rows from which on the array cannot change
    stale, n_stale = {}, 0
    for name in ("x", "v", "vt", "rho", "p", "dvdt", "dvtdt", "drhodt", "e", "dedt", "h",
                 "v_xsph"):
        a0 = np.asarray(getattr(carry[0], name))
        lo = 0 if name not in rows else rows[name] or a0.shape[0]  # unrecorded from lo on
        hi = constant.get(name, a0.shape[0])
        a = a0.copy()
        a[lo:hi] = a0[lo:hi] + 0.37 * np.max(np.abs(a0)) + 1.0
        n_stale += max(0, hi - lo)
        stale[name] = a
    assert n_stale >= scene.n  # the walls' rows at least
    bad = (eqx.tree_at(lambda s: tuple(getattr(s, k) for k in stale), carry[0],
                       tuple(stale.values())), carry[1])
    ref = ghia_reference(100)

    def loss(p, c, storage):
        if storage is None:
            s = jax.lax.scan(lambda c, _: (step(c, p), None), c, None, length=n_steps)[0][0]
        else:
            s = adjoint_scan_steps(step, c, p, n_steps, storage)[0][0]
        return checked(centreline_error(scene, s, p, ref), s)

    storage = carry_storage(scene, n_steps)
    plain = jax.jit(jax.value_and_grad(lambda p: loss(p, carry, None)))(params)
    recorded = jax.jit(jax.value_and_grad(lambda p: loss(p, bad, storage)))(params)
    assert np.isfinite(float(plain[0])) and float(recorded[0]) == float(plain[0])
    for name in scene.used_params:
        a, b = np.asarray(getattr(plain[1], name)), np.asarray(getattr(recorded[1], name))
        assert np.all(np.isfinite(b)), (name, b)
        np.testing.assert_allclose(b, a, rtol=1e-10, atol=1e-14 * np.max(np.abs(a)) + 1e-300)


def test_bad_checkpoint_option():
    scene, state, params = cavity.setup(re=100.0, nx=6)
    with pytest.raises(ValueError, match="checkpoint"):
        sph_jax.simulate(scene, state, params, 2, checkpoint="binomial")


def test_observables_agree_with_the_analysis():
    scene, state, params = cavity.setup(re=100.0, nx=12)
    s, _ = sph_jax.simulate(scene, state, params, 400)
    a = analyse_cavity(scene, [s], params, re=100, n_grid=33)
    ref = ghia_reference(100)
    e_u = float(centreline_error(scene, s, params, ref, components=("u",),
                                 order=SAMPLING_ORDER))
    assert e_u == pytest.approx(a["errors"]["ghia_u_rms"], rel=1e-6)
    # same grid and paths (Shepard); the analysis refines the minimum by a quadratic fit
    assert float(psi_min(scene, s, params)) == pytest.approx(a["psi_min_grid"], rel=0.03)
    g = jax.grad(lambda p: psi_min(scene, s, p))(params)
    eps = 1e-6 * float(params.h)  # d psi_min / d h (the interpolation's kernel width)
    fd = [float(psi_min(scene, s, eqx.tree_at(lambda p: p.h, params, params.h + e)))
          for e in (eps, -eps)]
    assert float(g.h) == pytest.approx((fd[0] - fd[1]) / (2 * eps), rel=1e-5)
    assert abs(float(g.h)) > 1e-3 * abs(a["psi_min"]) / float(params.h)  # not a zero


@pytest.mark.slow
def test_taylor_2000_steps(problem):
    """2000 steps at a quarter of the default dt (t = 1 L/U, about 2 Lyapunov times
    of this flow): the step count is not what limits a check of the gradient, the
    physical horizon is (examples/gradient_horizon.py: at the default dt, 2000
    steps = 4 L/U and the tangents have grown 1e3-1e4 fold)."""
    scene, state, params, ref = problem
    params = eqx.tree_at(lambda p: p.dt, params, 0.25 * params.dt)
    scene = sph_jax.fit_capacity(scene, state, params, 2000)
    t = direction(params, NAMES, seed=2)
    r = taylor_test(_objective((scene, state, params, ref), 2000), params, t,
                    eps=(1e-3, 1e-4, 1e-5, 1e-6))
    assert min(r["rel_err"]) <= 1e-4, r
