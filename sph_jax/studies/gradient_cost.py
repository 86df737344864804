"""Gradient cost: reverse and forward mode against the forward rollout.

Run by ``sph-jax bench --gradients`` (or ``python -m sph_jax.studies.gradient_cost``).

The objective (``cavity_objective``) is issue 18's: the cavity at Re = 100 (the modern
scheme's defaults), ``n_steps`` steps from the lattice, then the RMS difference of the
centreline profiles from Ghia et al. 1982 (``observables.centreline_error``), a function of
every ``Params`` leaf; the buffers are sized for the rollout (``capacity.fit_capacity``) and
the value is ``gradients.checked`` (NaN if the rollout failed). ``gradient_cost(out_dir)``
measures each row in a fresh process, so that each has its own peak memory, and writes
``gradients.json``. Per row:

- ``mode``: ``"reverse"`` (``jax.grad`` through ``simulate(checkpoint=...)``, the row's
  ``checkpoint``) or ``"forward"`` (``jax.jvp`` through the plain rollout: forward mode needs
  no checkpointing, and ``"adjoint"`` is a ``custom_vjp``, which has no JVP).
- ``forward_s``: the jitted rollout and objective; ``derivative_s``: the gradient (reverse) or
  one tangent, d/dh (forward); ``ratio``: their quotient, the best of ``rounds`` rounds in
  which the two calls alternate (this machine's speed swings between minutes: a ratio of
  calls made far apart would mix two machines). ``round_ratios``: every round's.
- forward rows also: ``tangents`` (h, c0, nu) pushed together (``jax.vmap`` of the JVP),
  ``per_parameter_ratio`` = its time / 3 / ``forward_s``.
- ``compile_s``: both programs' first calls less one timed call each.
- ``peak_rss_mb``: the process's peak resident memory (``ru_maxrss``), the forward run's and
  the derivative's together.
- ``d_error_d_h``: the derivative's h component. The two modes' values are compared in the
  log: they agree to 2e-11 in float64 through 300 steps at nx = 30 and to 4 digits in float32
  through 40 steps (``--quick``), but not through 2000 steps in float32 (-1.14e4 against
  1.19e4): there the particles' chaotic motion has amplified round-off past the derivative
  (docs/gradients.md, "Horizon"), and each mode's program rounds differently. The timing holds
  either way.

Which checkpointing, and why (docs/gradients.md): ``"adjoint"`` keeps one record per step
(the fields a step reads and changes, 53 kB at nx = 30) and a ring of the lists it built,
then replays each step backwards from its record: memory linear in the steps at a small
constant, each step recomputed once. ``"step"`` and ``"nested"`` (``jax.checkpoint`` per step,
or nested scans) recompute more and compile longer.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import resource
import sys
import time

from ._child import child_row

__all__ = ["gradient_cost", "cavity_objective", "CHECKPOINTS", "QUICK"]

CHECKPOINTS = ("adjoint", "step", "nested")
QUICK = {"nx": 10, "n_steps": 40, "rounds": 1}
TANGENTS = ("h", "c0", "nu")  # forward mode's parameters


def cavity_objective(nx: int, n_steps: int, dtype: str = "float32"):
    """``(scene, state, params, objective)``: ``objective(checkpoint)`` is the scalar function
    of ``Params`` above (``checkpoint`` as ``simulate`` takes it; ``False`` the plain scan)."""
    from ..analysis.gradients import checked
    from ..analysis.observables import centreline_error, ghia_reference
    from ..cases import cavity
    from ..engine.capacity import fit_capacity
    from ..engine.rollouts import simulate
    from ..jobs.base import build_in

    scene, state, params = build_in(dtype, cavity.setup, re=100.0, nx=nx)
    scene = fit_capacity(scene, state, params, n_steps)
    ref = ghia_reference(100)

    def objective(checkpoint):
        def f(p):
            s, _ = simulate(scene, state, p, n_steps, checkpoint=checkpoint)
            return checked(centreline_error(scene, s, p, ref), s)
        return f

    return scene, state, params, objective


def _timed(f, arg):
    import jax

    t0 = time.perf_counter()
    out = jax.block_until_ready(f(arg))
    return out, time.perf_counter() - t0


def _one(nx: int, n_steps: int, dtype: str, mode: str, checkpoint: str, rounds: int) -> dict:
    """Child process: one row (printed as JSON on the last line by ``main``)."""
    import equinox as eqx
    import jax
    import jax.numpy as jnp
    import numpy as np

    scene, _, params, objective = cavity_objective(nx, n_steps, dtype)
    forward = jax.jit(objective(False))
    row = {"mode": mode, "checkpoint": checkpoint if mode == "reverse" else None, "nx": nx,
           "n_steps": n_steps, "dtype": dtype, "n_particles": scene.n}

    def tangent(name):
        zero = jax.tree_util.tree_map(jnp.zeros_like, params)
        return eqx.tree_at(lambda q: getattr(q, name), zero, jnp.ones_like(getattr(params, name)))

    if mode == "reverse":
        derivative = jax.jit(jax.grad(objective(checkpoint)))
        h_of = lambda g: g.h  # noqa: E731
    else:
        f = objective(False)
        one = tangent("h")
        derivative = jax.jit(lambda p: jax.jvp(f, (p,), (one,))[1])
        many = jax.tree_util.tree_map(lambda *a: jnp.stack(a), *[tangent(n) for n in TANGENTS])
        pushed = jax.jit(lambda p: jax.vmap(lambda t: jax.jvp(f, (p,), (t,))[1])(many))
        h_of = lambda d: d  # noqa: E731
    _, c_fwd = _timed(forward, params)
    value, _ = _timed(forward, params)
    _, c_der = _timed(derivative, params)
    d, _ = _timed(derivative, params)
    if mode == "forward":
        _timed(pushed, params)
    fwd, der, many_s = [], [], []
    for _ in range(rounds):
        fwd.append(_timed(forward, params)[1])
        der.append(_timed(derivative, params)[1])
        if mode == "forward":
            many_s.append(_timed(pushed, params)[1])
    ratios = [b / a for a, b in zip(fwd, der)]
    best = int(np.argmin(ratios))
    row.update(forward_s=fwd[best], derivative_s=der[best], ratio=ratios[best],
               round_ratios=ratios, compile_s=c_fwd + c_der - fwd[best] - der[best],
               error=float(value), d_error_d_h=float(h_of(d)),
               finite=bool(np.isfinite(float(h_of(d)))))
    if mode == "forward":
        row.update(tangents=list(TANGENTS), tangents_s=many_s[best],
                   per_parameter_ratio=many_s[best] / len(TANGENTS) / fwd[best])
    row["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    row["device"] = str(jax.devices()[0])
    return row


def gradient_cost(out_dir, *, nx: int = 30, n_steps: int = 2000, dtype: str = "float32",
                  checkpoints=("adjoint",), forward_mode: bool = True, rounds: int = 3,
                  quick: bool = False, log=print) -> list[dict]:
    """The rows above, each in a fresh process; ``gradients.json`` in ``out_dir`` (kept row by
    row). ``quick``: nx = 10, 40 steps, one round (CI). Issue 18's aim: the ``"adjoint"``
    row's ``ratio`` at most 4 at nx = 30 through 2000 steps, under 1.5 GB."""
    for name, v, lo in (("nx", nx, 4), ("n_steps", n_steps, 1), ("rounds", rounds, 1)):
        if not (isinstance(v, int) and v >= lo):
            raise ValueError(f"{name} must be an int >= {lo}, got {name}={v!r}")
    bad = [c for c in checkpoints if c not in CHECKPOINTS]
    if bad:
        raise ValueError(f"checkpoints must be among {list(CHECKPOINTS)}, got {bad}")
    if dtype not in ("float32", "float64"):
        raise ValueError(f"dtype must be one of ['float32', 'float64'], got dtype={dtype!r}")
    if quick:
        nx, n_steps, rounds = QUICK["nx"], QUICK["n_steps"], QUICK["rounds"]
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    jobs = [("reverse", c) for c in checkpoints] + ([("forward", "none")] if forward_mode else [])
    rows = []
    for mode, ck in jobs:
        row = _child_row(nx, n_steps, dtype, mode, ck, rounds)
        rows.append(row)
        what = f"reverse mode, checkpoint={ck!r}" if mode == "reverse" else \
            f"forward mode, one tangent; {len(TANGENTS)} tangents " \
            f"{row['per_parameter_ratio']:.2f}x per parameter"
        log(f"nx = {nx}, {row['n_particles']} particles, {n_steps} steps, {dtype}, {what}: "
            f"forward {row['forward_s']:.2f} s, derivative {row['derivative_s']:.2f} s, "
            f"{row['ratio']:.2f}x (rounds " + ", ".join(f"{r:.2f}" for r in row["round_ratios"])
            + f"), compile {row['compile_s']:.1f} s, peak {row['peak_rss_mb']:.0f} MB, "
            f"d error / d h = {row['d_error_d_h']:.4g}")
        (out / "gradients.json").write_text(json.dumps(rows, indent=1))
    ref = [r for r in rows if r["mode"] == "forward"]
    for r in (r for r in rows if r["mode"] == "reverse" and ref):
        # two independent derivatives of one objective: a check of both, not a timing
        f, g = ref[0]["d_error_d_h"], r["d_error_d_h"]
        log(f"d error / d h: reverse mode ({r['checkpoint']}) {g:.6g}, forward mode {f:.6g}, "
            f"relative difference {abs(g - f) / max(abs(f), 1e-30):.1e} (equal within the "
            f"chaotic flow's gradient horizon: past ~2 L/U in float32 both are round-off, "
            f"docs/gradients.md)")
    return rows


def _child_row(nx: int, n_steps: int, dtype: str, mode: str, checkpoint: str,
               rounds: int) -> dict:
    """One row, measured in a fresh process (its own peak memory)."""
    args = (nx, n_steps, dtype, mode, checkpoint, rounds)
    return child_row("sph_jax.studies.gradient_cost", args, f"gradient_cost: {mode} {checkpoint}")


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] == "--one":
        nx, n_steps, dtype, mode, ck, rounds = argv[1:7]
        print(json.dumps(_one(int(nx), int(n_steps), dtype, mode, ck, int(rounds))))
        return 0
    ap = argparse.ArgumentParser(prog="sph-jax bench --gradients",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="bench_out")
    ap.add_argument("--nx", type=int, default=30)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--dtype", default="float32", choices=["float32", "float64"])
    ap.add_argument("--checkpoints", nargs="+", default=["adjoint"], choices=CHECKPOINTS)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="nx 10, 40 steps, one round (CI)")
    a = ap.parse_args(argv)
    try:
        gradient_cost(a.out, nx=a.nx, n_steps=a.steps, dtype=a.dtype,
                      checkpoints=tuple(a.checkpoints), rounds=a.rounds, quick=a.quick)
    except ValueError as e:
        ap.error(str(e))
    return 0


if __name__ == "__main__":
    sys.exit(main())
