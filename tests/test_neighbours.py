import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import sph_jax
from sph_jax.engine import neighbours as nbl
from sph_jax.engine.core import Scene, Status
from sph_jax.engine.step import evaluate_rates


def _scene(dim, periodic, n_fluid, n_wall=0, h=0.1):
    return Scene(dim=dim, n_fluid=n_fluid, n_wall=n_wall, box_lo=(0.0,) * dim,
                 box_hi=(1.0,) * dim, periodic=(periodic,) * dim, kernel="wendland_c2",
                 h_max=h, skin=0.02, wall_model="none", lid_direction=(1.0,) + (0.0,) * (dim - 1))


def _pairs(nl, n):
    idx = np.asarray(nl.idx)
    return {(i, int(j)) for i in range(idx.shape[0]) for j in idx[i] if j < n}


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("periodic", [False, True])
def test_grid_equals_brute_force(dim, periodic):
    rng = np.random.default_rng(dim + 10 * periodic)
    n = 400 if dim == 2 else 600
    x = rng.uniform(0.0, 1.0, (n, dim))
    scene = nbl.allocate(_scene(dim, periodic, n_fluid=n - 50, n_wall=50), x)
    nl = jax.jit(lambda x: nbl.build(scene, x))(jnp.asarray(x))
    assert int(nl.status) == 0
    assert _pairs(nl, n) == nbl.brute_force_pairs(scene, x)
    # no wall-wall pairs, no self pairs, sentinel N in the empty slots
    idx = np.asarray(nl.idx)
    assert np.all(idx[n - 50:][idx[n - 50:] < n] < n - 50)
    assert not np.any(idx == np.arange(n)[:, None])
    assert np.all((idx <= n) & (idx >= 0))


def test_overflow_is_flagged_and_reallocation_clears_it():
    rng = np.random.default_rng(0)
    x = rng.uniform(0.0, 1.0, (300, 2))
    scene = nbl.allocate(_scene(2, False, 300), x)
    small = scene.replace(neighbour_capacity=3)
    nl = nbl.build(small, jnp.asarray(x))
    assert int(nl.status) & Status.NEIGHBOUR_OVERFLOW
    crowd = scene.replace(cell_capacity=2)
    assert int(nbl.build(crowd, jnp.asarray(x)).status) & Status.CELL_OVERFLOW
    fixed = nbl.allocate(small, x)
    assert int(nbl.build(fixed, jnp.asarray(x)).status) == 0


def test_capacity_at_the_fullest_row_holds_every_pair_and_one_less_flags_it():
    # the compaction's edge: ranks up to K - 1 are stored, the K-th is dropped and flagged;
    # a dropped candidate must not land in another row or leave a wrong index behind
    rng = np.random.default_rng(3)
    x = rng.uniform(0.0, 1.0, (500, 2))
    scene = nbl.allocate(_scene(2, False, 450, n_wall=50), x)
    full = int(nbl.brute_force_counts(scene, x).max())
    exact = nbl.build(scene.replace(neighbour_capacity=full), jnp.asarray(x))
    assert int(exact.status) == 0
    assert _pairs(exact, 500) == nbl.brute_force_pairs(scene, x)
    short = nbl.build(scene.replace(neighbour_capacity=full - 1), jnp.asarray(x))
    assert int(short.status) & Status.NEIGHBOUR_OVERFLOW
    kept = _pairs(short, 500)
    assert kept <= nbl.brute_force_pairs(scene, x)
    assert len(kept) == int(np.minimum(nbl.brute_force_counts(scene, x), full - 1).sum())


def test_verlet_update_rebuilds_only_after_half_skin():
    rng = np.random.default_rng(1)
    x = jnp.asarray(rng.uniform(0.0, 1.0, (200, 2)))
    scene = nbl.allocate(_scene(2, True, 200), np.asarray(x))
    nl = nbl.build(scene, x)
    same = nbl.update(scene, nl, x + 0.4 * scene.skin / 2)
    assert int(same.n_builds) == int(nl.n_builds)
    moved = nbl.update(scene, nl, x.at[0].add(0.6 * scene.skin))
    assert int(moved.n_builds) == int(nl.n_builds) + 1


def _all_pairs_list(scene, n):
    """Neighbour list holding every pair (brute force), for comparison."""
    idx = np.array([[j for j in range(n) if j != i and not (i >= scene.n_fluid
                     and j >= scene.n_fluid)] + [n] * 0 for i in range(n)], dtype=object)
    k = max(len(r) for r in idx)
    full = np.full((n, k), n, np.int32)
    for i, r in enumerate(idx):
        full[i, :len(r)] = r
    return nbl.NeighbourList(idx=jnp.asarray(full), x_ref=jnp.zeros((n, scene.dim)),
                             status=jnp.zeros((), jnp.int32), n_builds=jnp.zeros((), jnp.int32))


def test_rates_on_grid_equal_all_pairs():
    scene, state, params = sph_jax.cases.cavity.setup(re=100.0, nx=10)
    rng = np.random.default_rng(3)
    nf = scene.n_fluid
    x = np.asarray(state.x).copy()
    x[:nf] += rng.uniform(-0.2, 0.2, (nf, 2)) * 0.1
    v = np.zeros_like(x)
    v[:nf] = rng.normal(size=(nf, 2)) * 0.1
    st = sph_jax.State.create(x=x, v=v, rho=state.rho, m=state.m, kind=state.kind)
    scene = nbl.allocate(scene, x)
    assert scene.wall_slots < scene.neighbour_capacity  # the walls read fewer slots
    grid = evaluate_rates(scene, st, nbl.build(scene, st.x), params, st.rho[:nf])
    # every pair, out of reach included, and not packed within reach: its walls read every slot
    every = scene.replace(wall_neighbour_capacity=None)
    full = evaluate_rates(every, st, _all_pairs_list(scene, scene.n), params, st.rho[:nf])
    for name in ("rho", "p", "dvdt", "dvtdt"):
        np.testing.assert_allclose(getattr(grid, name), getattr(full, name), rtol=1e-10,
                                   atol=1e-10, err_msg=name)
    assert float(jnp.max(jnp.abs(grid.dvdt))) > 0.1  # non-trivial forces were compared
    assert float(jnp.max(jnp.abs(grid.p[nf:] - grid.p[nf:].min()))) > 0.1  # and wall pressures


def test_runner_reallocates_on_overflow_and_gives_the_same_result():
    scene, state, params = sph_jax.cases.cavity.setup(re=100.0, nx=10)
    spin = sph_jax.run(scene, state, params, n_steps=200, chunk_steps=200, progress=False)
    scene, state = spin.scene, spin.state  # a moving flow, so that neighbour counts change
    ref = sph_jax.run(scene, state, params, n_steps=200, chunk_steps=50, progress=False)
    # exactly what the start needs (run refuses less): it overflows once the particles move
    tight = nbl.allocate(scene, state.x, capacity_multiplier=1.0, extra=0,
                         neighbour_multiplier=1.0, neighbour_extra=0)
    res = sph_jax.run(tight, state, params, n_steps=200, chunk_steps=50, progress=False)
    assert res.n_reallocations >= 1 and not res.failed
    assert (res.scene.neighbour_capacity, res.scene.cell_capacity) != (
        tight.neighbour_capacity, tight.cell_capacity)
    np.testing.assert_allclose(res.state.x, ref.state.x, atol=1e-12)


def test_walls_read_only_their_rows_slots_and_a_fuller_wall_row_grows_them():
    """A wall row holds fluid neighbours on one side only: the wall stage reads its first
    ``wall_neighbour_capacity`` slots. A wall row with more sets its own bit, which grows that
    capacity alone (allocate's rule at the positions), and the rates then equal those that
    read every slot."""
    from sph_jax.engine.capacity import grow_buffers

    scene, state, params = sph_jax.cases.cavity.setup(re=100.0, nx=10)
    nf, k = scene.n_fluid, scene.neighbour_capacity
    assert scene.wall_neighbour_capacity < k / 2  # 40 of 87 slots
    x = np.asarray(state.x, np.float64)
    start_need = int(nbl.cell_counts(scene, x)[1][nf:].max())
    scene = scene.replace(wall_neighbour_capacity=start_need)  # no margin
    squeezed = x.copy()
    squeezed[:nf, 1] *= 0.9  # the fluid pushed 10 % towards the bottom wall (y = 0)
    counts = nbl.brute_force_counts(scene, squeezed)
    need = int(counts[nf:].max())
    assert need > scene.wall_neighbour_capacity and counts.max() <= k
    nl = nbl.build(scene, jnp.asarray(squeezed))
    assert int(nl.status) == int(Status.WALL_NEIGHBOUR_OVERFLOW)  # not the fluid rows' bit
    grown = grow_buffers(scene, int(nl.status), squeezed)
    assert grown.wall_neighbour_capacity == int(np.ceil(need * 1.1)) + 2
    assert (grown.neighbour_capacity, grown.cell_capacity) == (k, scene.cell_capacity)
    nl = nbl.build(grown, jnp.asarray(squeezed))
    assert int(nl.status) == 0
    st = sph_jax.State.create(x=squeezed, v=np.zeros_like(squeezed), rho=state.rho, m=state.m,
                              kind=state.kind)
    some = evaluate_rates(grown, st, nl, params, st.rho[:nf])
    every = evaluate_rates(grown.replace(wall_neighbour_capacity=None), st, nl, params,
                           st.rho[:nf])
    for name in ("rho", "p", "dvdt"):
        np.testing.assert_allclose(getattr(some, name), getattr(every, name), rtol=1e-12,
                                   atol=1e-12, err_msg=name)
    assert float(jnp.ptp(some.p[nf:])) > 1.0  # the walls carry the squeezed fluid's pressure
    # a run that starts with exactly the walls' need reallocates as the flow moves and ends
    # where a run whose walls read every slot does
    res = sph_jax.run(scene, state, params, n_steps=400, chunk_steps=50, progress=False)
    ref = sph_jax.run(scene.replace(wall_neighbour_capacity=None), state, params, n_steps=400,
                      chunk_steps=50, progress=False)
    assert res.n_reallocations >= 1 and ref.n_reallocations == 0 and not res.failed
    assert res.scene.wall_neighbour_capacity > start_need
    np.testing.assert_allclose(res.state.x, ref.state.x, rtol=0, atol=1e-12)


def _match_rows(a, b):
    """Index ``m`` with ``b[m]`` nearest to ``a`` row by row, and the largest distance."""
    d = np.linalg.norm(a[:, None, :] - b[None], axis=-1)
    m = np.argmin(d, axis=1)
    return m, float(d[np.arange(len(a)), m].max())


def test_cell_order_sorts_fluid_by_cell_and_keeps_walls():
    scene, state, _ = sph_jax.cases.cavity.setup(re=100.0, nx=12)
    rng = np.random.default_rng(4)
    nf = scene.n_fluid
    perm0 = np.concatenate([rng.permutation(nf), np.arange(nf, scene.n)])
    shuffled = nbl.permute_rows(scene, state, jnp.asarray(perm0))
    perm = np.asarray(nbl.cell_order(scene, shuffled.x))
    assert sorted(perm.tolist()) == list(range(scene.n))
    assert np.array_equal(perm[nf:], np.arange(nf, scene.n))
    x = np.asarray(shuffled.x)[perm[:nf]]
    width = (np.subtract(scene.box_hi, scene.box_lo)) / np.asarray(scene.grid_shape)
    c = np.floor((x - np.asarray(scene.box_lo)) / width).astype(int)
    flat = c[:, 0] * scene.grid_shape[1] + c[:, 1]
    assert np.all(np.diff(flat) >= 0) and not np.all(np.diff(np.asarray(perm0[:nf])) > 0)
    # the list built on the sorted positions is the brute-force one
    xs = np.asarray(shuffled.x)[perm]
    assert _pairs(nbl.build(scene, jnp.asarray(xs)), scene.n) == nbl.brute_force_pairs(scene, xs)


def test_sort_by_cell_changes_order_not_physics():
    scene, state, params = sph_jax.cases.cavity.setup(re=100.0, nx=10)
    scene = sph_jax.fit_capacity(scene, state, [params], 400)
    ref, _ = sph_jax.simulate(scene, state, params, 400)
    srt, _ = sph_jax.simulate(scene.replace(sort_by_cell=True), state, params, 400)
    assert int(ref.status) == 0 and int(srt.status) == 0
    # rows were reordered (the lattice start is sorted already; the flow mixes it) ...
    assert not np.allclose(np.asarray(srt.x), np.asarray(ref.x))
    assert np.array_equal(np.asarray(srt.kind), np.asarray(ref.kind))
    # ... but the particles are the same ones (summation order: round-off only)
    nf = scene.n_fluid
    m, dist = _match_rows(np.asarray(ref.x[:nf]), np.asarray(srt.x[:nf]))
    assert len(set(m.tolist())) == nf and dist < 1e-9
    np.testing.assert_allclose(np.asarray(srt.v[:nf])[m], ref.v[:nf], atol=1e-9)
    np.testing.assert_allclose(np.asarray(srt.rho[:nf])[m], ref.rho[:nf], rtol=1e-10)


@pytest.mark.slow  # 86 s; the default suite's check is test_sort_by_cell_changes_order_not_physics
def test_sort_by_cell_in_a_vmapped_sweep_and_under_grad():
    from sph_jax.engine.batch import stack_params, sweep

    scene, state, params = sph_jax.cases.cavity.setup(re=100.0, nx=8)
    members = [params, sph_jax.cases.cavity.setup(re=10.0, nx=8)[2]]
    scene = sph_jax.fit_capacity(scene, state, members, 300)
    s_on = scene.replace(sort_by_cell=True)
    out, _ = sweep(s_on, state, stack_params(members), 300, mode="vmap")
    for k, p in enumerate(members):
        ref, _ = sph_jax.simulate(scene, state, p, 300)
        m, dist = _match_rows(np.asarray(ref.x[:scene.n_fluid]),
                              np.asarray(out.x[k][:scene.n_fluid]))
        assert dist < 1e-9 and int(out.status[k]) == 0

    def energy(c0, sc):
        p = eqx.tree_at(lambda q: q.c0, params, c0)
        return sph_jax.kinetic_energy(sc, sph_jax.simulate(sc, state, p, 300)[0])

    g_ref = jax.grad(energy)(params.c0, scene)
    g_srt = jax.grad(energy)(params.c0, s_on)
    assert np.isfinite(float(g_ref)) and abs(float(g_ref)) > 0
    np.testing.assert_allclose(float(g_srt), float(g_ref), rtol=1e-6)


@pytest.mark.parametrize("dim,periodic,wall_model", [(2, False, "none"), (2, True, "none"),
                                                     (3, True, "none"), (2, False, "virtual")])
def test_cell_counts_equal_brute_force(dim, periodic, wall_model):
    """The host-side sizing by cell list counts exactly the pairs of the all-pairs search."""
    rng = np.random.default_rng(3 + dim)
    n = 500
    x = rng.uniform(-0.02, 1.02, (n, dim))  # some outside the box: clamped to edge cells
    scene = _scene(dim, periodic, n_fluid=n - 80, n_wall=80).replace(wall_model=wall_model)
    if periodic:
        x = np.mod(x, 1.0)
    cap, counts, _ = nbl.cell_counts(scene, x, block=97)  # several row blocks
    np.testing.assert_array_equal(counts, nbl.brute_force_counts(scene, x))
    flat = np.ravel_multi_index(nbl._host_cells(scene, x).T, scene.grid_shape)
    assert cap == np.bincount(flat).max()


def test_allocate_work_is_linear_in_n():
    """Sizing a cavity 16x larger costs the same work per particle (no all-pairs count)."""
    from sph_jax.cases import cavity

    per_particle = []
    for nx in (20, 80):
        scene, state, _ = cavity.setup(re=100.0, nx=nx)
        _, counts, work = nbl.cell_counts(scene, np.asarray(state.x))
        per_particle.append(work / scene.n)
        assert counts.max() + 2 <= scene.neighbour_capacity
    assert per_particle[1] <= 1.5 * per_particle[0], per_particle
    # the all-pairs count would have cost N per particle: far more at nx = 80
    assert per_particle[1] < 0.05 * scene.n


def test_grow_buffers_sizes_the_list_where_it_overflowed():
    """After an overflow the list is sized by the counts at the positions where it overflowed
    (allocate's margin: 1.1x + 2), not by a blind factor; at least 1.1x + 1 its old size."""
    from sph_jax.engine.capacity import MIN_GROWTH, grow_buffers

    # the quintic at h = 1.2 dx: 10 % compression overflows its 62 slots (Wendland C4 at
    # h = 2 dx has 87 and needs 74 there)
    scene, state, _ = sph_jax.cases.cavity.setup(re=100.0, nx=10, kernel="quintic")
    x = np.asarray(state.x, np.float64)
    nf, old = scene.n_fluid, scene.neighbour_capacity
    centre = 0.5 * (np.asarray(scene.fluid_lo) + np.asarray(scene.fluid_hi))
    squeezed = x.copy()
    squeezed[:nf] = centre + 0.9 * (x[:nf] - centre)  # the fluid compressed by 10 % per side
    need = int(nbl.brute_force_counts(scene, squeezed).max())
    assert need > old  # its list would overflow there
    grown = grow_buffers(scene, int(Status.NEIGHBOUR_OVERFLOW), squeezed)
    assert grown.neighbour_capacity == int(np.ceil(need * 1.1)) + 2
    assert grown.cell_capacity == scene.cell_capacity  # only the buffer that overflowed
    nl = nbl.build(grown, jnp.asarray(squeezed))
    assert int(nl.status) == 0
    # barely over (the counts at x fit): the least growth, which bounds the reallocations
    assert grow_buffers(scene, int(Status.NEIGHBOUR_OVERFLOW), x).neighbour_capacity == (
        int(np.ceil(old * MIN_GROWTH)) + 1)
    # several members (B, N, dim): the largest need of them
    both = grow_buffers(scene, int(Status.NEIGHBOUR_OVERFLOW), np.stack([x, squeezed]))
    assert both.neighbour_capacity == grown.neighbour_capacity


def test_gather_from_memory_is_the_plain_gather_in_value_derivatives_and_vmap():
    """``gather(..., from_memory=True)`` passes its table through ``materialised``: the same
    values, forward and reverse derivatives and batching as the plain gather (independent
    reference: numpy indexing and the analytic derivative of sin), and its while loop, the
    fusion barrier, survives XLA's optimisation (it is what makes the gather read memory:
    docs/performance.md, "The momentum stage's gather from memory")."""
    rng = np.random.default_rng(0)
    x = jnp.asarray(rng.normal(size=(30, 3)))
    idx = jnp.asarray(rng.integers(0, 31, (20, 7)), jnp.int32)  # 30: the sentinel

    def f(x, from_memory):
        return nbl.gather(jnp.sin(x), idx, from_memory=from_memory)

    expected = np.concatenate([np.sin(np.asarray(x)), np.zeros((1, 3))])[np.asarray(idx)]
    np.testing.assert_array_equal(np.asarray(f(x, True)), expected)
    w = jnp.asarray(rng.normal(size=(20, 7, 3)))
    loss = lambda x, fm: jnp.sum(w * f(x, fm))  # noqa: E731
    g = jax.grad(loss)(x, True)
    g_ref = np.zeros((31, 3))
    np.add.at(g_ref, np.asarray(idx), np.asarray(w))
    np.testing.assert_allclose(np.asarray(g), g_ref[:30] * np.cos(np.asarray(x)), rtol=1e-12)
    t = jnp.asarray(rng.normal(size=x.shape))
    _, jv = jax.jvp(lambda x: loss(x, True), (x,), (t,))
    np.testing.assert_allclose(float(jv), float(jnp.sum(g * t)), rtol=1e-12)
    xs = jnp.stack([x, 2 * x])
    np.testing.assert_array_equal(np.asarray(jax.vmap(lambda x: f(x, True))(xs)),
                                  np.asarray(jax.vmap(lambda x: f(x, False))(xs)))
    # with the indices traced, as the neighbour list always is (constant ones fold the loop)
    hlo = jax.jit(lambda x, i: nbl.gather(jnp.sin(x), i, from_memory=True)).lower(x, idx)
    assert " while(" in hlo.compile().as_text()
