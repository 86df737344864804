"""The force evaluation over blocks of fluid rows (``Scene.row_block``) gives the rates of the
evaluation over all rows at once, for every term it can block, and the same gradients."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from sph_jax.cases import cavity, dam_break, periodic
from sph_jax.engine import neighbours as nbl
from sph_jax.engine import rates
from sph_jax.engine.core import BLOCK_ALIGN, ROW_BLOCK_SLOTS, ROW_BLOCK_THRESHOLD, Scene

FIELDS = ("rho", "p", "dvdt", "dvtdt", "drhodt", "dedt", "v_xsph", "status")


def _disordered(scene, state, seed=0, amount=0.15):
    """The fluid moved off its lattice by ``amount`` spacings and given a shear, so that no
    symmetry hides a row that is missed or counted twice."""
    rng = np.random.default_rng(seed)
    nf = scene.n_fluid
    dx = float(np.asarray(state.m[0] / state.rho[0]) ** (1 / scene.dim))
    x = state.x.at[:nf].add(jnp.asarray(rng.normal(0, amount * dx, (nf, scene.dim)),
                                        state.x.dtype))
    v = state.v.at[:nf].add(jnp.asarray(rng.normal(0, 0.1, (nf, scene.dim)), state.v.dtype))
    return eqx.tree_at(lambda s: (s.x, s.v, s.vt), state, (x, v, v))


def _rates(scene, state, params, block):
    sc = scene.replace(row_block=block)
    nl = nbl.build(sc, state.x)
    # rho_start: the continuity scheme's density at the start of the kick
    return jax.jit(lambda s, p: rates.evaluate_rates(sc, s, nl, p, s.rho[:sc.n_fluid]))(
        state, params)


def _scenes():
    sc, st, pr = cavity.setup(re=100.0, nx=20)
    yield "cavity (modern)", sc, st, pr
    yield "cavity, mirror wall velocity", sc.replace(wall_velocity="mirror"), st, pr
    sc, st, pr = cavity.setup(re=100.0, nx=20, scheme="thesis", kernel_correction=False,
                              viscosity="morris", energy=True, artificial_viscosity=True,
                              xsph=True)
    yield "virtual walls, artificial viscosity, energy, XSPH", sc, st, pr
    sc, st, pr = dam_break.setup(nx=16)
    yield "dam break (continuity, delta-SPH, gravity)", sc, st, pr
    sc, st, pr = periodic.setup(periodic.abc_flow, dim=3, nx=10, nu=0.1)
    yield "3-D periodic", sc, st, pr


@pytest.mark.parametrize("case", range(5))
def test_blocked_rates_equal_the_rates_of_all_rows(case):
    name, scene, state, params = list(_scenes())[case]
    state = _disordered(scene, state, seed=case)
    nf = scene.n_fluid
    block = nf // 3 + 7  # blocks that do not divide the rows: the last one overlaps
    assert scene.replace(row_block=block).fluid_row_block == block
    whole, blocked = _rates(scene, state, params, 0), _rates(scene, state, params, block)
    for field in FIELDS:
        a, b = np.asarray(getattr(whole, field)), np.asarray(getattr(blocked, field))
        scale = max(np.abs(a).max(), 1e-30)
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-6 * scale, err_msg=f"{name}: {field}")


def test_blocked_rates_have_the_gradients_of_the_unblocked_ones():
    """d/d(h, c0, nu, x) of a weighted sum of the rates, blocks overlapping at the end: a row
    counted twice would double its share of the gradient, a dropped one lose it."""
    scene, state, params = cavity.setup(re=100.0, nx=16)
    state = _disordered(scene, state)
    rng = np.random.default_rng(1)
    wa = jnp.asarray(rng.normal(size=state.dvdt.shape), state.x.dtype)
    wr = jnp.asarray(rng.normal(size=state.rho.shape), state.x.dtype)
    nl = nbl.build(scene, state.x)

    def grads(block):
        sc = scene.replace(row_block=block)

        def loss(p, x):
            out = rates.evaluate_rates(sc, eqx.tree_at(lambda s: s.x, state, x), nl, p)
            return jnp.sum(out.dvdt * wa) + jnp.sum(out.rho * wr)
        return jax.jit(jax.grad(loss, argnums=(0, 1)))(params, state.x)

    (pw, xw), (pb, xb) = grads(0), grads(scene.n_fluid // 2 + 5)
    for name in ("h", "c0", "nu"):
        a, b = float(getattr(pw, name)), float(getattr(pb, name))
        assert abs(b - a) <= 1e-4 * abs(a), (name, a, b)
    np.testing.assert_allclose(np.asarray(xb), np.asarray(xw), rtol=0,
                               atol=1e-5 * float(np.abs(np.asarray(xw)).max()))


def test_row_block_choice_and_validation():
    scene, _, _ = cavity.setup(re=100.0, nx=20)
    assert scene.fluid_row_block is None  # small: all rows at once
    big = scene.replace(n_fluid=2 * ROW_BLOCK_THRESHOLD // scene.neighbour_capacity)
    target = ROW_BLOCK_SLOTS // scene.neighbour_capacity
    # about ROW_BLOCK_SLOTS slots a block, evened out: no row past the last whole block (the
    # last block starts at n_fluid - block, so those rows would be computed twice)
    # and a multiple of BLOCK_ALIGN rows (blocks of 1429 rows ran 1.25x slower than of 1432)
    n_blocks = -(-big.n_fluid // big.fluid_row_block)
    assert n_blocks == -(-big.n_fluid // target)
    assert big.fluid_row_block % BLOCK_ALIGN == 0
    assert 0 <= n_blocks * big.fluid_row_block - big.n_fluid < n_blocks * BLOCK_ALIGN
    odd = scene.replace(n_fluid=10000, neighbour_capacity=57)  # Taylor-Green's nx = 100
    assert odd.fluid_row_block == 2000  # five blocks of 2000, not of 2299 (1495 rows twice)
    assert odd.replace(neighbour_capacity=91).fluid_row_block == 1440  # 7 x 1429, aligned
    assert odd.replace(row_block=1429).fluid_row_block == 1429  # a block asked for is kept
    assert big.replace(row_block=0).fluid_row_block is None
    assert scene.replace(row_block=10 ** 6).fluid_row_block is None  # one block: all rows
    # the CSPM density filter and the strain-rate stress need every row first
    assert scene.replace(row_block=50, kernel_correction=True).fluid_row_block is None
    assert scene.replace(row_block=50, viscosity="strain_rate").fluid_row_block is None
    for name in ("row_block", "build_block"):
        for bad in (-1, 2.5, True):
            with pytest.raises(ValueError, match=name):
                Scene(dim=2, n_fluid=10, **{name: bad})


@pytest.mark.parametrize("case", [0, 4])
def test_blocked_build_gives_the_same_list_and_flags(case):
    """The neighbour build over blocks of rows (``Scene.build_block``) gives the list of the
    build over all rows, slot for slot, and the same overflow bits: with the capacity one
    below the fullest row's count (the overflowing row may sit in any block) and with a
    cell capacity below the fullest cell's."""
    name, scene, state, params = list(_scenes())[case]
    state = _disordered(scene, state, seed=case)
    block = scene.n // 3 + 5
    assert scene.replace(build_block=block).build_row_block == block
    fullest = int(nbl.cell_counts(scene, np.asarray(state.x))[1].max())
    for sc in (scene, scene.replace(neighbour_capacity=fullest - 1),
               scene.replace(cell_capacity=3)):
        whole = nbl.build(sc.replace(build_block=0), state.x)
        blocked = nbl.build(sc.replace(build_block=block), state.x)
        np.testing.assert_array_equal(np.asarray(blocked.idx), np.asarray(whole.idx),
                                      err_msg=name)
        assert int(blocked.status) == int(whole.status), name
    assert int(nbl.build(scene.replace(neighbour_capacity=fullest - 1), state.x).status) != 0
