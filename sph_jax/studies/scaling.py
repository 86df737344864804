"""Scaling: cost per particle-step, memory, set-up and compile time against N.

Run by ``sph-jax bench --scaling`` (or ``python -m sph_jax.studies.scaling``).

``scaling(out_dir)`` sets up a case at each ``nx`` and dtype in a fresh process, so that
each row has its own peak memory and compile time, and writes ``scaling.json``. The cases
(``CASES``): ``"cavity"``, the 2-D cavity at Re = 100 with the modern scheme's defaults
(nx^2 fluid particles and the walls); ``"taylor_green"``, the 2-D periodic vortex at Re = 100
(``cases.taylor_green``: nx^2 particles, no walls; its lattice perturbed by 0.3 dx and not
relaxed, ``relax_steps=0``, so that set-up times the set-up alone); ``"abc3d"``, the 3-D
periodic box of the ABC flow (``cases.periodic``, Re = 100, quintic kernel at h = dx: about
123 neighbours within its support, against the cavity's 29). Per row:

- ``setup_s``: the case's ``setup`` (lattice, walls, neighbour sizing by cell list,
  ``neighbours.cell_counts``, linear in N).
- ``compile_s``: the first call of a 1-step ``simulate`` less its second call (the
  first call of the timed rollout compiles the same scan body again, for its length).
- ``steps_per_s`` and ``particle_steps_per_s`` (fluid and wall particles counted): the best
  of two compiled calls of ``n_steps`` steps after the spin-up call, neighbour rebuilds
  included, with a neighbour list sized 1.3x (1.5x in 3-D) the lattice's count (``NEIGHBOUR_ROOM``).
- ``peak_rss_mb``: the process's peak resident memory (``ru_maxrss``).

Pure timing: the flow is the cavity's first ``3 x n_steps`` steps, not a steady state (the
main job's time to steady state is the benchmark's, ``studies.bench``).
"""

from __future__ import annotations

import argparse
import json
import pathlib
import resource
import sys
import time

from ._child import child_row

__all__ = ["scaling", "flatness", "with_room", "default_nxs", "NXS", "NXS_3D", "QUICK", "CASES"]

NXS = (50, 100, 200, 400)
NXS_3D = (32, 46, 67)  # 33k, 97k and 301k particles
CASES = ("cavity", "taylor_green", "abc3d")
QUICK = {"nxs": (12, 24), "dtypes": ("float32",), "n_steps": 20}
# neighbour_multiplier of the timed rollouts' list (see _one); the ABC flow strains its
# lattice more in the timed steps
NEIGHBOUR_ROOM = {"cavity": 1.3, "taylor_green": 1.3, "abc3d": 1.5}


def default_nxs(case: str) -> tuple:
    """The sizes a scaling run of ``case`` takes by default: ``NXS_3D`` for the 3-D box,
    ``NXS`` for the 2-D cases."""
    return NXS_3D if case == "abc3d" else NXS


def with_room(scene, state, case: str = "cavity"):
    """``scene`` with its neighbour list sized ``NEIGHBOUR_ROOM[case]`` x the count at
    ``state.x``: the lid's start compresses the fluid below it (the lattice's neighbour count
    grows by ~15 % in the first 200 steps, 48 -> 55 at nx = 50). The driver reallocates on
    overflow; a bare, timed rollout cannot, so it needs the room up front."""
    import numpy as np

    from ..engine import neighbours as nbl

    if case not in NEIGHBOUR_ROOM:
        raise ValueError(f"case must be one of {tuple(NEIGHBOUR_ROOM)}, got case={case!r}")
    return nbl.allocate(scene, np.asarray(state.x), neighbour_multiplier=NEIGHBOUR_ROOM[case])


def _build(case: str, nx: int, dtype: str):
    from ..cases import cavity, periodic, taylor_green
    from ..jobs.base import build_in

    if case == "taylor_green":
        return build_in(dtype, taylor_green.setup, re=100.0, nx=nx, relax_steps=0)
    if case == "abc3d":
        return build_in(dtype, periodic.setup, velocity=periodic.abc_flow, dim=3, nx=nx,
                        nu=0.01, pressure=periodic.abc_pressure)
    return build_in(dtype, cavity.setup, re=100.0, nx=nx)


def _one(nx: int, dtype: str, n_steps: int, case: str = "cavity") -> dict:
    """Child process: one row; returns it (printed as JSON on the last line by ``main``)."""
    import jax

    from ..engine.core import describe_status
    from ..engine.rollouts import simulate

    t0 = time.perf_counter()
    scene, state, params = _build(case, nx, dtype)
    setup_s = time.perf_counter() - t0
    scene = with_room(scene, state, case)  # the row's neighbour_capacity

    def timed(st, steps=n_steps):
        t = time.perf_counter()
        out, _ = simulate(scene, st, params, steps)
        jax.block_until_ready(out)
        return out, time.perf_counter() - t

    # compilation: a 1-step rollout's first call less its second (the scan's body is the
    # program; its length only changes a constant), so a long step does not hide it
    _, c1 = timed(state, 1)
    _, c2 = timed(state, 1)
    state, _ = timed(state)  # the n-step program compiles here, and the lid starts the flow
    state, t1 = timed(state)
    state, t2 = timed(state)
    if int(state.status):  # a frozen (failed) state would time a different computation
        raise RuntimeError(f"nx = {nx}: the timed run failed at step {int(state.fail_step)}: "
                           f"{describe_status(int(state.status))}")
    best = min(t1, t2)
    return {"case": case, "dim": scene.dim, "nx": nx, "dtype": dtype, "n_particles": scene.n,
            "n_fluid": scene.n_fluid,
            "n_steps": n_steps, "setup_s": setup_s, "compile_s": c1 - c2,
            "steps_per_s": n_steps / best, "particle_steps_per_s": n_steps * scene.n / best,
            "neighbour_capacity": scene.neighbour_capacity,
            "wall_neighbour_capacity": scene.wall_neighbour_capacity,
            "cell_capacity": scene.cell_capacity,
            "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
            "device": str(jax.devices()[0])}


def scaling(out_dir, *, nxs=NXS, dtypes=("float32", "float64"), n_steps: int = 100,
            quick: bool = False, case: str = "cavity", rounds: int = 1,
            log=print) -> list[dict]:
    """Run every (nx, dtype) of ``case`` in a fresh process; write ``scaling.json`` (kept row
    by row; ``scaling_<case>.json`` for the other cases).

    ``rounds`` > 1 runs the whole set of rows that many times, one size after the other in
    each round, and keeps for each (nx, dtype) the round with the most steps/s (every round's
    rate is kept in ``round_steps_per_s``). This machine's speed drifts by up to 2x between
    minutes, so only rates measured in turn compare across sizes; ``flatness`` gives, per
    dtype, the largest over the smallest best particle-steps/s."""
    if case not in CASES:
        raise ValueError(f"case must be one of {list(CASES)}, got case={case!r}")
    if not (isinstance(rounds, int) and rounds >= 1):
        raise ValueError(f"rounds must be an int >= 1, got rounds={rounds!r}")
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if quick:
        nxs, dtypes, n_steps = QUICK["nxs"], QUICK["dtypes"], QUICK["n_steps"]
    name = "scaling.json" if case == "cavity" else f"scaling_{case}.json"
    best: dict = {}
    for r in range(rounds):
        for dtype in dtypes:
            for nx in nxs:
                row = _child_row(nx, dtype, n_steps, case)
                key = (dtype, nx)
                rates = best[key]["round_steps_per_s"] if key in best else []
                rates.append(row["steps_per_s"])
                if key not in best or row["steps_per_s"] > best[key]["steps_per_s"]:
                    best[key] = row
                best[key]["round_steps_per_s"] = rates
                best[key]["rounds"] = len(rates)
                log(f"{'' if rounds == 1 else f'round {r + 1}/{rounds}: '}nx = {nx:3d} {dtype}: "
                    f"N = {row['n_particles']:6d}, setup {row['setup_s']:5.1f} s,"
                    f" compile {row['compile_s']:5.1f} s, {row['steps_per_s']:7.1f} steps/s "
                    f"({row['particle_steps_per_s'] / 1e6:.2f} M particle-steps/s), peak "
                    f"{row['peak_rss_mb']:.0f} MB")
                (out / name).write_text(json.dumps(list(best.values()), indent=1))
    rows = list(best.values())
    for dtype, ratio in flatness(rows).items():
        log(f"{dtype}: best particle-steps/s varies {ratio:.2f}x across nx = "
            f"{', '.join(str(nx) for nx in nxs)} (largest / smallest)")
    return rows


def flatness(rows: list[dict]) -> dict:
    """dtype -> the largest over the smallest ``particle_steps_per_s`` among ``rows``: 1 is a
    cost per particle-step that does not depend on N (issue 18 asks for at most 1.5)."""
    by: dict = {}
    for row in rows:
        by.setdefault(row["dtype"], []).append(row["particle_steps_per_s"])
    return {d: max(v) / min(v) for d, v in by.items()}


def _child_row(nx: int, dtype: str, n_steps: int, case: str) -> dict:
    """One row, measured in a fresh process (its own peak memory and compile time)."""
    return child_row("sph_jax.studies.scaling", (nx, dtype, n_steps, case),
                     f"scaling: nx = {nx} {dtype}")


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] == "--one":
        nx, dtype, n_steps = int(argv[1]), argv[2], int(argv[3])
        print(json.dumps(_one(nx, dtype, n_steps, *argv[4:5])))
        return 0
    ap = argparse.ArgumentParser(prog="sph-jax bench --scaling",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="bench_out")
    ap.add_argument("--nx", type=int, nargs="+", default=None,
                    help="sizes (default 50 100 200 400; 32 46 67 for abc3d)")
    ap.add_argument("--dtype", nargs="+", default=["float32", "float64"],
                    choices=["float32", "float64"])
    ap.add_argument("--steps", type=int, default=100, help="steps per timed call")
    ap.add_argument("--quick", action="store_true", help="nx 12 and 24, float32, 20 steps (CI)")
    ap.add_argument("--case", default="cavity", choices=CASES)
    ap.add_argument("--rounds", type=int, default=1,
                    help="run every row this many times, sizes in turn; keep each one's best")
    a = ap.parse_args(argv)
    if a.steps < 1:
        ap.error(f"--steps must be >= 1, got --steps={a.steps}")
    if a.nx is not None and min(a.nx) < 4:
        ap.error(f"--nx must be >= 4, got --nx={min(a.nx)}")
    if a.rounds < 1:
        ap.error(f"--rounds must be >= 1, got --rounds={a.rounds}")
    scaling(a.out, nxs=tuple(a.nx or default_nxs(a.case)), dtypes=tuple(a.dtype),
            n_steps=a.steps, quick=a.quick, case=a.case, rounds=a.rounds)
    return 0


if __name__ == "__main__":
    sys.exit(main())
