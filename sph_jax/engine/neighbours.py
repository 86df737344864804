"""Fixed-radius neighbour search on a cell grid with fixed-capacity buffers.

Design after jax-md's ``partition.py``:

* ``allocate(scene, x)`` runs on the host, counts the real occupancy with numpy
  by cell list (``cell_counts``: linear in N; the all-pairs count is for tests)
  and returns a ``Scene`` whose ``cell_capacity`` / ``neighbour_capacity`` hold it
  with a safety factor. Capacities are static: a new capacity recompiles.
* ``build(scene, x)`` is jittable and returns a ``NeighbourList`` with fixed shapes.
  Empty slots hold the sentinel index ``N`` (one past the last particle); consumers
  mask with ``idx < N``. Each row's neighbours are packed left (its first slots). Occupancy
  above capacity sets ``Status`` bits, never a silent truncation going unnoticed: the host
  driver reallocates and reruns.
* ``update(scene, nl, x)`` reuses the list while no particle has moved more than
  ``scene.skin / 2`` since the last build (Verlet list), otherwise rebuilds.
* Past ``core.BUILD_BLOCK_THRESHOLD`` candidate slots ``build`` runs over blocks of rows
  (``Scene.build_block``): the same list, with one block's ``(rows, 3^dim C)`` candidate
  fields live at a time (2026-12-21: 60-67 -> 40-48 ms at nx = 100, 215-220 -> 150-190 ms
  at nx = 200; no gain at nx = 50; performance page, "Blocks of rows").
* ``candidates_at(scene, x, points)``: the same 3^dim-cell candidates for any points (the
  velocity sampler of ``analysis.interpolation``).

Pairs between two wall particles are not stored for the generalized wall BC:
its walls only need fluid neighbours (pressure / velocity extrapolation, Adami
et al. 2012 eqs. 22-28). The thesis's virtual walls (``wall_model="virtual"``)
sum their density and strain rate over walls too, so they keep wall-wall pairs.

PROFILE (``examples/profile_step.py`` and ``examples/speed_ablation.py``, cavity Re = 100,
float32, 2 CPU cores, jaxlib 0.10; ms per call). The defaults since issue 16 (h = 1.2 dx,
4 wall layers: K = 65 slots, 9 x 36 candidates per particle), measured 2026-12-18 back to
back with the commit before the two-level count in ``_pack`` (``_slots``):

  ============  ===========  ===========  ===========  =========  =====================
  nx (N)        step         rates        build        rebuilds   list per step
                before/now   before/now   before/now   per 1000   before/now
  ============  ===========  ===========  ===========  =========  =====================
  50 (3364)     3.6 / 2.8    3.2 / 2.3    15.4 / 5.6   142        2.2 / 0.8 (29 % of step)
  100 (11664)   17.2 / 14.2  13.6 / 11.1  75.7 / 21.5  142        10.8 / 3.1 (22 %)
  ============  ===========  ===========  ===========  =========  =====================

(``rates`` is untouched by the change: its drift between the two runs is the machine's.)

* The build was mostly its running count: ``jnp.cumsum`` over a row of 324 candidates is an
  associative scan on XLA:CPU (log2 324 passes over the block, fused into the scatter's
  indices); 4.5 / 17 ms alone at nx = 50 / 100. ``_slots`` counts within each cell's run by a
  product with a triangular matrix of ones and offsets the runs by a cumsum over the 9
  cells (1.4 / 5.4 ms), and the scatter writes flat indices with ``mode="drop"``. Same lists,
  bit for bit; the whole build alone (``jit(build)``, best of 7) went from 13.5 / 87 / 310 ms to
  8.3 / 57 / 165 ms at nx = 50 / 100 / 200 on a slower hour than the table's.
* The Verlet skin (0.3 dx) is worth 2.7-2.8x: a build costs 2.5-4 force evaluations
  and runs on one step in seven or eight; without it (``skin = 0``) the cavity ran at 166 / 50
  steps/s (nx = 50 / 100) instead of 468 / 133 (``speed_ablation.py --repeat 2``, h = dx,
  before the two-level count).
* Tried and not kept (same lists, ms at nx = 50 / 100, h = dx, before the two-level count):
  a per-row ``searchsorted`` gather 5.4 / 22 (against 4.4 / 28), a binary search by
  ``take_along_axis`` 5.8 / 34, ``lax.top_k`` 40 / 150, a per-row stable ``argsort`` 94 / 331
  (2026-12-18); an ``optimization_barrier`` before or after the count: no difference
  resolved.
* Wall-wall pairs cost nothing here: the block is dense and ``K`` is set by the fullest
  fluid row, so keeping them changes no shape (471 / 131 steps/s with them): dropping
  them only empties slots of the wall rows (which mask to fluid neighbours anyway).
  Since 2026-12-23 the wall stage reads only a wall row's first
  ``Scene.wall_neighbour_capacity`` slots (40 of 87 in the cavity; rows are packed left,
  and a fuller wall row sets ``Status.WALL_NEIGHBOUR_OVERFLOW``): docs/performance.md,
  "The wall rows' own capacity".
* Memory order does not matter on this CPU: a fluid randomly permuted at the start runs
  as fast as the lattice order (485 / 124 steps/s; 26.2 steps/s either way at nx = 200,
  N = 43k), since the gathers' working set stays in cache. ``Scene.sort_by_cell``
  costs more than it saves (405 / 127 steps/s: the reordering branch carries the whole
  state through a ``lax.cond``), so it is off by default; it is there for larger N and
  for accelerators, where it has not been measured.
* The displacement check, drift and status checks are 0.02, 0.08 and 0.05 ms.
* The first ``simulate`` call after compilation ran at half speed (4.9 against 2.2 ms
  per step at nx = 50): time the second call.

NOTE: the topology (which pairs interact) is not differentiable; positions are
passed through ``lax.stop_gradient`` before the search. Distances used by the
physics are recomputed from the traced positions, so gradients flow through them.
"""

from __future__ import annotations

import itertools
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from .core import Scene, Status

__all__ = ["NeighbourList", "allocate", "build", "update", "update_sorted", "build_sorted",
           "needs_rebuild", "candidates_at", "gather", "take_rows", "map_row_blocks",
           "cell_order", "permute_rows", "cell_counts", "brute_force_counts",
           "brute_force_pairs", "displacement"]


class NeighbourList(eqx.Module):
    """Dense neighbour block.

    Attributes:
      idx: ``(N, K)`` int32 neighbour indices, sentinel ``N`` in empty slots; each row's
        neighbours packed left (``build``), which ``Scene.wall_neighbour_capacity`` relies on:
        a list made another way goes with a scene whose ``wall_neighbour_capacity`` is None.
      x_ref: ``(N, dim)`` positions at the last build (for the skin check).
      status: int32 ``Status`` bits of the last build (overflow).
      n_builds: int32 number of builds so far (diagnostic).
    """

    idx: Array
    x_ref: Array
    status: Array
    n_builds: Array


def displacement(scene: Scene, xi: Array, xj: Array) -> Array:
    """``xi - xj`` with the minimum-image convention on periodic axes. ``(..., dim)``."""
    d = xi - xj
    if any(scene.periodic):
        length = jnp.asarray(np.subtract(scene.box_hi, scene.box_lo), d.dtype)
        per = jnp.asarray(scene.periodic)
        d = jnp.where(per, d - length * jnp.round(d / length), d)
    return d


def _cell_coords(scene: Scene, x: Array) -> Array:
    shape = np.asarray(scene.grid_shape, np.int32)
    lo = jnp.asarray(scene.box_lo, x.dtype)
    width = jnp.asarray((np.subtract(scene.box_hi, scene.box_lo)) / shape, x.dtype)
    c = jnp.floor((x - lo) / width).astype(jnp.int32)
    per = np.asarray(scene.periodic)
    # periodic axes wrap; walled axes clamp (an escaped particle is flagged elsewhere)
    return jnp.where(per, jnp.mod(c, shape), jnp.clip(c, 0, shape - 1))


def _strides(scene: Scene) -> np.ndarray:
    shape = np.asarray(scene.grid_shape, np.int32)
    return np.cumprod((1,) + tuple(shape[::-1][:-1]))[::-1].astype(np.int32)


class _CellTable(eqx.Module):
    """The particles sorted by row-major cell: ``order`` ``(N,)``, each cell's ``start`` and
    ``count`` ``(n_cells,)``, and ``overflow``, True when a cell holds more than
    ``Scene.cell_capacity``."""

    order: Array
    start: Array
    count: Array
    overflow: Array


def _cell_table(scene: Scene, x: Array) -> _CellTable:
    shape = np.asarray(scene.grid_shape, np.int32)
    flat = (_cell_coords(scene, x) * _strides(scene)).sum(-1)
    order = jnp.argsort(flat).astype(jnp.int32)
    sorted_cells = flat[order]
    cells = jnp.arange(int(np.prod(shape)), dtype=flat.dtype)
    start = jnp.searchsorted(sorted_cells, cells, side="left")
    count = jnp.searchsorted(sorted_cells, cells, side="right") - start
    return _CellTable(order=order, start=start, count=count,
                      overflow=jnp.max(count) > scene.cell_capacity)


def _stencil(scene: Scene, table: _CellTable, points: Array) -> Array:
    """The particles of the 3^dim cells around each of ``points`` ``(M, dim)``:
    ``(M, 3^dim C)``, sentinel ``N``."""
    n = table.order.shape[0]
    shape = np.asarray(scene.grid_shape, np.int32)
    cap = scene.cell_capacity
    c = _cell_coords(scene, points)
    offsets = np.array(list(itertools.product((-1, 0, 1), repeat=scene.dim)), np.int32)
    nc = c[:, None, :] + offsets[None]  # (M, 3^d, d)
    per = np.asarray(scene.periodic)
    valid_cell = jnp.all(per | ((nc >= 0) & (nc < shape)), axis=-1)
    nc = jnp.where(per, jnp.mod(nc, shape), jnp.clip(nc, 0, shape - 1))
    nflat = (nc * _strides(scene)).sum(-1)  # (M, 3^d)
    slot = jnp.arange(cap, dtype=jnp.int32)
    pos = table.start[nflat][..., None] + slot  # (M, 3^d, C)
    ok = valid_cell[..., None] & (slot < table.count[nflat][..., None])
    cand = jnp.where(ok, table.order[jnp.clip(pos, 0, n - 1)], n)
    return cand.reshape(points.shape[0], -1)


def candidates_at(scene: Scene, x: Array, points: Array):
    """Candidate neighbours of ``points`` ``(M, dim)`` among the particles at ``x`` ``(N, dim)``:
    the particles of the 3^dim cells around each point's cell.

    Returns ``(cand, cell_overflow)``: ``cand`` ``(M, 3^dim * C)`` int32 particle indices,
    sentinel ``N`` in empty slots (``C = scene.cell_capacity``), holding every particle
    within ``scene.cutoff`` of each point (the cells are at least that wide); and a bool,
    True when a cell holds more than ``C`` particles (then some are missing). Points outside
    the box fall in its edge cells (walled axes clamp, periodic axes wrap), which still holds
    every particle in reach of them. Not differentiable in ``x`` or ``points`` (integers).
    """
    x, points = jax.lax.stop_gradient(x), jax.lax.stop_gradient(points)
    table = _cell_table(scene, x)
    return _stencil(scene, table, points), table.overflow


def gather(values: Array, idx: Array, *, from_memory: bool = False) -> Array:
    """``values`` ``(N, ...)`` at neighbour indices ``idx`` (any shape); the sentinel ``N``
    reads zeros. ``from_memory``: compute the table into memory first (``materialised``),
    for tables whose producers are dear (sums over neighbours)."""
    pad = jnp.concatenate([values, jnp.zeros((1,) + values.shape[1:], values.dtype)])
    if from_memory:
        pad = materialised(pad, idx.ravel()[0])
    return pad[idx]


@jax.custom_jvp
def materialised(values: Array, token: Array) -> Array:
    """``values``, computed into memory before any consumer reads them (a fusion barrier).

    XLA:CPU fuses the producers of a gathered table into the gather, so every neighbour
    slot recomputes its particle's entries: the momentum stage's packed gather (7 columns
    per slot at nx = 50) re-evaluated the walls' kernel-weighted velocity sum for each slot
    that reads a wall particle, 1/3 of the step with PySPH's method (``docs/performance.md``,
    "The momentum stage's gather from memory"). ``lax.optimization_barrier`` does not stop
    it (XLA:CPU expands it away before fusion), nor does an identity ``cond`` (inlined as a
    select); no fusion crosses a while loop whose trip count XLA cannot know, so the table
    passes once through one: ``token`` is any traced int32 scalar (a constant one lets XLA
    fold the loop away), and the loop runs once whatever its value. Tangents pass through
    unchanged (linear: reverse mode transposes them; the loop is never differentiated).
    Returns ``values``, the same numbers (a -0.0 reads +0.0).
    """
    if not jnp.issubdtype(values.dtype, jnp.inexact):
        return values  # integer tables: cheap producers, and XLA would fold the loop away
    one = (token > jnp.iinfo(jnp.int32).min).astype(jnp.int32)  # 1, unknown to XLA

    def body(c):
        a, i = c
        return a + i.astype(a.dtype) * 0, i + 1  # x * 0.0 is not folded: XLA keeps the loop

    return jax.lax.while_loop(lambda c: c[1] < one, body, (values, jnp.zeros_like(one)))[0]


@materialised.defjvp
def _materialised_jvp(primals, tangents):
    values, token = primals
    return materialised(values, token), tangents[0]


def take_rows(values: Array, rows) -> Array:
    """Rows ``rows = (lo, size)`` of ``values`` ``(N, ...)``: a static slice, or a dynamic one
    when ``lo`` is traced (a block of ``map_row_blocks``)."""
    lo, size = rows
    if isinstance(lo, int):
        return values[lo:lo + size]
    return jax.lax.dynamic_slice_in_dim(values, lo, size)


def map_row_blocks(fn, n_rows: int, block: int):
    """``fn(rows) -> (per_row, extra)`` over rows ``0 .. n_rows`` in blocks of ``block``
    (``rows = (lo, block)``, ``lo`` traced): a ``lax.map``, so that one block's fields are
    live at a time (``Scene.row_block`` / ``build_block``).

    The last block starts at ``n_rows - block`` (it overlaps the one before); its repeated
    rows are dropped, so every row enters the result once (and its gradient is counted
    once). Returns ``per_row`` joined ``(n_rows, ...)`` and ``extra`` stacked per block.
    """
    nb = -(-n_rows // block)
    per_row, extra = jax.lax.map(lambda q: fn((jnp.minimum(q * block, n_rows - block), block)),
                                 jnp.arange(nb, dtype=jnp.int32))
    dup = nb * block - n_rows
    join = lambda a: jnp.concatenate([a[:-1].reshape((-1,) + a.shape[2:]), a[-1, dup:]])  # noqa: E731
    return jax.tree_util.tree_map(join, per_row), extra


def _row_pairs(scene: Scene, x: Array, table: _CellTable, rows):
    """Candidates ``(size, 3^dim C)`` of rows ``rows = (lo, size)`` and which are pairs: within
    the cut-off, no self, no wall-wall pairs unless the scene keeps them."""
    n = x.shape[0]
    lo, size = rows
    xi = take_rows(x, rows)
    cand = _stencil(scene, table, xi)
    d = displacement(scene, xi[:, None, :], x[jnp.clip(cand, 0, n - 1)])
    r2 = jnp.sum(d * d, axis=-1)
    i = lo + jnp.arange(size, dtype=jnp.int32)[:, None]
    mask = (cand < n) & (cand != i) & (r2 < scene.cutoff**2)
    if not scene.wall_wall_pairs:
        mask = mask & ~((i >= scene.n_fluid) & (cand >= scene.n_fluid))
    return cand, mask


def build(scene: Scene, x: Array, n_builds: Array | None = None) -> NeighbourList:
    """Build the neighbour list for positions ``x`` ``(N, dim)`` (jittable).

    Over all rows at once, or (``Scene.build_block``) a ``lax.map`` over blocks of rows, so
    that one block's ``(rows, 3^dim C)`` candidate fields are live at a time; the last block
    starts at ``N - rows`` and its repeated rows are dropped. Same list either way.
    """
    x = jax.lax.stop_gradient(x)
    n = x.shape[0]
    k = scene.neighbour_capacity
    if n * k >= 2**31:  # the flat int32 indices of _pack would wrap
        raise ValueError(f"n_particles x neighbour_capacity must be < 2**31 for the int32 "
                         f"neighbour list, got {n} x {k} = {n * k}")
    table = _cell_table(scene, x)
    block = scene.build_row_block
    if block is None:
        idx, counts = _pack(scene, *_row_pairs(scene, x, table, (0, n)))
    else:
        (idx, counts), _ = map_row_blocks(
            lambda rows: (_pack(scene, *_row_pairs(scene, x, table, rows)), None), n, block)
    status = (jnp.where(jnp.max(counts) > k, int(Status.NEIGHBOUR_OVERFLOW), 0)
              | jnp.where(table.overflow, int(Status.CELL_OVERFLOW), 0)).astype(jnp.int32)
    if scene.wall_neighbour_capacity is not None and n > scene.n_fluid:
        # the wall stage reads a wall row's first wall_slots slots (Scene.wall_neighbour_capacity)
        status = status | jnp.where(jnp.max(counts[scene.n_fluid:]) > scene.wall_slots,
                                    int(Status.WALL_NEIGHBOUR_OVERFLOW), 0).astype(jnp.int32)
    nb0 = jnp.zeros((), jnp.int32) if n_builds is None else n_builds
    return NeighbourList(idx=idx, x_ref=x, status=status, n_builds=nb0 + 1)


def _slots(mask: Array, block: int) -> Array:
    """Inclusive running count of ``mask`` ``(N, M)`` along each row, ``M`` a multiple of ``block``.

    Two levels instead of ``jnp.cumsum``: within each run of ``block`` candidates (one
    cell's slots) a product with an upper-triangular matrix of ones, then the runs' totals
    offset by a cumsum over the ``3^dim`` cells. XLA:CPU lowers a long cumsum to an
    associative scan of ``log2 M`` passes over the block, which fused into the scatter's
    indices was most of a build (neighbours.py profile note). The products sum zeros and
    ones, so they are exact in float32 (HIGHEST precision: no TF32 rounding on a GPU).
    """
    n, m = mask.shape
    runs = mask.reshape(n, m // block, block).astype(jnp.float32)
    tri = jnp.triu(jnp.ones((block, block), jnp.float32))
    within = jnp.einsum("nrc,cd->nrd", runs, tri, precision=jax.lax.Precision.HIGHEST)
    total = within[..., -1]
    before = jnp.cumsum(total, axis=1) - total
    return (within + before[..., None]).reshape(n, m).astype(jnp.int32)


def _pack(scene: Scene, cand: Array, mask: Array):
    """Pack the masked candidates of ``R`` rows left into ``(R, K)`` with sentinel ``N``: a
    scatter of each kept candidate to ``row * K + (its rank in the row)``; ranks past ``K``
    are dropped. Returns ``(idx, counts)``, ``counts`` ``(R,)`` each row's pairs (an
    overflow where it passes ``K``)."""
    r = cand.shape[0]
    k = scene.neighbour_capacity
    count = _slots(mask, scene.cell_capacity)
    slot = count - 1
    flat = jnp.where(mask & (slot < k), jnp.arange(r, dtype=jnp.int32)[:, None] * k + slot, r * k)
    idx = (jnp.full((r * k,), scene.n, jnp.int32)
           .at[flat.ravel()].set(cand.ravel().astype(jnp.int32), mode="drop").reshape(r, k))
    return idx, count[:, -1]


def needs_rebuild(scene: Scene, nl: NeighbourList, x: Array) -> Array:
    """True when some particle moved ``>= skin / 2`` since ``nl`` was built."""
    xs = jax.lax.stop_gradient(x)
    moved = jnp.sum(displacement(scene, xs, nl.x_ref) ** 2, axis=-1)
    return jnp.max(moved) >= (0.5 * scene.skin) ** 2


def update(scene: Scene, nl: NeighbourList, x: Array) -> NeighbourList:
    """Reuse ``nl`` while every particle moved less than ``skin / 2``; else rebuild."""
    return jax.lax.cond(
        needs_rebuild(scene, nl, x),
        lambda: build(scene, x, nl.n_builds),
        lambda: nl,
    )


def cell_order(scene: Scene, x: Array) -> Array:
    """``(N,)`` int32 permutation: fluid rows by row-major grid cell, walls in place.

    The sort is stable, so particles of one cell keep their relative order.
    """
    nf, n = scene.n_fluid, x.shape[0]
    flat = (_cell_coords(scene, jax.lax.stop_gradient(x[:nf])) * _strides(scene)).sum(-1)
    order = jnp.argsort(flat, stable=True).astype(jnp.int32)
    return jnp.concatenate([order, jnp.arange(nf, n, dtype=jnp.int32)])


def permute_rows(scene: Scene, tree, perm: Array):
    """Reorder the particle rows of every array leaf of ``tree`` by ``perm``.

    Leaves with a leading axis of ``N`` take ``perm``, leaves of ``N_fluid`` rows
    (e.g. the continuity scheme's start density) take ``perm[:N_fluid]``; scalars
    and other leaves are unchanged. A gather, so gradients flow through it.
    """
    n, nf = scene.n, scene.n_fluid

    def one(a):
        if not hasattr(a, "ndim") or a.ndim == 0:
            return a
        if a.shape[0] == n:
            return a[perm]
        return a[perm[:nf]] if a.shape[0] == nf else a

    return jax.tree_util.tree_map(one, tree)


def build_sorted(scene: Scene, nl: NeighbourList, x: Array, trees):
    """Sort the fluid by cell and build the list on the sorted positions.

    Returns ``(nl, trees)``: ``x`` and every tree in ``trees`` reordered with
    ``cell_order`` (``permute_rows``), and the list, which indexes the reordered
    trees. ``trees`` must hold the positions ``x`` the caller will use next.
    """
    perm = cell_order(scene, x)
    return build(scene, x[perm], nl.n_builds), permute_rows(scene, trees, perm)


def update_sorted(scene: Scene, nl: NeighbourList, x: Array, trees):
    """``update`` that also sorts the fluid by cell whenever it rebuilds
    (``build_sorted``). Returns ``(nl, trees)``."""
    return jax.lax.cond(needs_rebuild(scene, nl, x),
                        lambda: build_sorted(scene, nl, x, trees), lambda: (nl, trees))


def allocate(scene: Scene, x, *, capacity_multiplier: float = 1.25, extra: int = 4,
             neighbour_multiplier: float = 1.1, neighbour_extra: int = 2) -> Scene:
    """Host-side: size ``cell_capacity`` and ``neighbour_capacity`` for positions ``x``.

    Counts the actual maximum occupancy with numpy (``cell_counts``, linear in N) and returns
    ``scene.replace(cell_capacity=..., neighbour_capacity=..., wall_neighbour_capacity=...)``
    holding ``ceil(occupancy * multiplier) + extra``; the wall rows' capacity (the fullest
    wall or moving row, with the neighbour margin, ``Scene.wall_neighbour_capacity``) is
    ``None`` without such rows. Not jittable. The neighbour margin is small on purpose: every
    slot costs pair arithmetic each step, while an overflow only costs a reallocation and a
    rerun of one chunk.
    """
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 2 or x.shape != (scene.n, scene.dim):
        raise ValueError(f"x must have shape {(scene.n, scene.dim)}, got x.shape={x.shape}")
    cell_occ, counts, _ = cell_counts(scene, x)

    def room(c):
        return max(1, int(math.ceil(int(c) * neighbour_multiplier)) + neighbour_extra)

    k = room(counts.max())
    wall_k = min(room(counts[scene.n_fluid:].max()), k) if scene.n > scene.n_fluid else None
    return scene.replace(cell_capacity=int(math.ceil(cell_occ * capacity_multiplier)) + extra,
                         neighbour_capacity=k, wall_neighbour_capacity=wall_k)


def _host_cells(scene: Scene, x: np.ndarray) -> np.ndarray:
    """``(N, dim)`` int64 cell coordinates, as ``_cell_coords`` (wrap periodic, clamp walled)."""
    shape = np.asarray(scene.grid_shape, np.int64)
    width = np.subtract(scene.box_hi, scene.box_lo) / shape
    c = np.floor((x - np.asarray(scene.box_lo)) / width).astype(np.int64)
    return np.where(scene.periodic, np.mod(c, shape), np.clip(c, 0, shape - 1))


def cell_counts(scene: Scene, x, *, block: int = 8192):
    """Host-side occupancy by cell list: linear in N (the grid's own candidate search).

    Returns ``(max_cell_occupancy, counts, work)``: ``counts`` ``(N,)`` int the interacting
    neighbours of each particle (the pairs ``build`` keeps: within ``scene.cutoff``, no self,
    no wall-wall pairs except for virtual walls; equal to ``brute_force_counts``), and
    ``work`` the number of candidate distances evaluated, ``N x 3^dim x`` the fullest cell's
    occupancy: what a test checks to see that the cost per particle does not grow with N.
    """
    x = np.asarray(x, dtype=np.float64)
    n, dim = x.shape
    shape = np.asarray(scene.grid_shape, np.int64)
    c = _host_cells(scene, x)
    flat = np.ravel_multi_index(c.T, tuple(shape))
    occ = np.bincount(flat, minlength=int(np.prod(shape)))
    cap = int(occ.max())
    # (n_cells, cap) table of each cell's particles, -1 in empty slots
    order = np.argsort(flat, kind="stable")
    start = np.concatenate([[0], np.cumsum(occ)[:-1]])
    rank = np.arange(n) - start[flat[order]]
    table = np.full((len(occ), cap), -1, np.int64)
    table[flat[order], rank] = order
    offsets = np.array(list(itertools.product((-1, 0, 1), repeat=dim)), np.int64)
    length = np.subtract(scene.box_hi, scene.box_lo)
    wall = np.arange(n) >= scene.n_fluid
    counts = np.zeros(n, np.int64)
    work = 0
    for s in range(0, n, block):
        rows = np.arange(s, min(s + block, n))
        nc = c[rows, None, :] + offsets[None]  # (B, 3^d, d)
        valid = np.all(np.asarray(scene.periodic) | ((nc >= 0) & (nc < shape)), axis=-1)
        nc = np.where(scene.periodic, np.mod(nc, shape), np.clip(nc, 0, shape - 1))
        cand = table[np.ravel_multi_index(np.moveaxis(nc, -1, 0), tuple(shape))]
        cand = np.where(valid[..., None], cand, -1).reshape(len(rows), -1)  # (B, 3^d cap)
        work += cand.size
        r2 = np.zeros(cand.shape)
        for ax in range(dim):  # per axis: no (B, 3^d cap, dim) temporaries
            d = x[rows, None, ax] - x[np.maximum(cand, 0), ax]
            if scene.periodic[ax]:
                d -= length[ax] * np.round(d / length[ax])
            r2 += d * d
        ok = (cand >= 0) & (cand != rows[:, None]) & (r2 < scene.cutoff**2)
        if not scene.wall_wall_pairs:
            ok &= ~(wall[rows][:, None] & wall[np.maximum(cand, 0)])
        counts[rows] = ok.sum(1)
    return cap, counts, work


def _brute_force_mask(scene: Scene, x, rows) -> np.ndarray:
    """``(len(rows), N)`` bool: pairs within the cut-off, no self, no wall-wall pairs
    (except for virtual walls)."""
    length = np.subtract(scene.box_hi, scene.box_lo)
    d = x[rows, None, :] - x[None]
    d = np.where(scene.periodic, d - length * np.round(d / length), d)
    ok = (d * d).sum(-1) < scene.cutoff**2
    ok[np.arange(len(rows)), rows] = False
    if scene.wall_wall_pairs:
        return ok
    wall = np.arange(x.shape[0]) >= scene.n_fluid
    return ok & ~(wall[rows][:, None] & wall[None])


def brute_force_counts(scene: Scene, x) -> np.ndarray:
    """Neighbour counts per particle by all pairs (numpy, in row blocks)."""
    x = np.asarray(x, dtype=np.float64)
    n = x.shape[0]
    return np.concatenate([_brute_force_mask(scene, x, np.arange(s, min(s + 1024, n))).sum(1)
                           for s in range(0, n, 1024)])


def brute_force_pairs(scene: Scene, x) -> set:
    """All interacting ``(i, j)`` pairs by exhaustive search (for tests)."""
    x = np.asarray(x, dtype=np.float64)
    return set(zip(*np.nonzero(_brute_force_mask(scene, x, np.arange(x.shape[0])))))
