"""Calibrate Monaghan artificial-viscosity constants with optax (float64).

    python examples/calibrate_viscosity.py [--nx 12] [--nx-ghia 16] [--quick] [--out calibration]

The scene is the lid-driven cavity whose only dissipation is Monaghan's
artificial viscosity (``calibration.cavity_av_problem``: no physical viscous
term, c0 = 10 U).

Part A, identifiability: a target profile (u on x = L/2, v on y = L/2 at
Ghia's points) is made with known (alpha*, beta*) after a short rollout; Adam
on log alpha recovers alpha* from a start 2.5x off; the Gauss-Newton curvature
J^T J in (log alpha, log beta) at the truth shows how much weaker beta is
determined, and a joint fit shows what that means.

Part B, the real use: calibrate alpha (beta = 0) so that the cavity matches
Ghia et al. 1982 at Re = 100, starting from the continuum estimate
alpha = 8 nu / (h c0) (nu = U L / Re; Monaghan 2005 eq. 4.8). A gradient
through the ~10 L/U spin-up is useless (the particle dynamics is chaotic: the
tangents grow by orders of magnitude, see ``gradient_horizon.py``), so each
iteration differentiates a window of ``--window`` L/U continuing from the
state the previous window left (truncated back-propagation; the flow keeps
relaxing towards the steady state of the current alpha). The result is
checked by runs from rest at a few alphas.

Writes ``calibration.json`` and ``calibration.png`` (loss and parameters per
iteration, centreline profiles) into ``--out``.
"""

import argparse
import json
import pathlib
import time

import jax

jax.config.update("jax_enable_x64", True)

import equinox as eqx  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import optax  # noqa: E402

import sph_jax  # noqa: E402
from sph_jax.analysis.gradients import checked  # noqa: E402
from sph_jax.analysis.observables import (  # noqa: E402
    averaged_centreline_error,
    centreline_error,
    centreline_profile,
    centreline_residuals,
    ghia_reference,
)
from sph_jax.engine.capacity import fit_capacity  # noqa: E402
from sph_jax.studies import calibration as cal  # noqa: E402


def with_values(params, **values):
    names = tuple(values)
    return eqx.tree_at(lambda p: tuple(getattr(p, n) for n in names), params,
                       tuple(jnp.asarray(v, params.h.dtype) for v in values.values()))


def profile_of(scene, state, params, ref):
    """Another run's centreline values at ``ref``'s positions, as a reference table."""
    return {c: (pos, np.asarray(centreline_profile(scene, state, params, pos, component=c)
                                / params.lid_velocity)) for c, (pos, _) in ref.items()}


def part_a(nx, t_end, alpha_true, beta_true, n_iter):
    ghia = ghia_reference(100)
    scene, state, params, n_steps, _ = cal.cavity_av_problem(
        nx=nx, t_end=t_end, alpha=alpha_true, beta=beta_true)
    scene = fit_capacity(scene, state, [with_values(params, alpha=a) for a in (0.1, 1.0)],
                         n_steps)
    roll = _rollout(scene, state, n_steps)
    truth = params
    target = profile_of(scene, roll(truth), truth, ghia)

    def loss(p):
        s = roll(p)
        return checked(centreline_error(scene, s, p, target), s)

    def residuals(p):
        return centreline_residuals(scene, roll(p, False), p, target)

    t0 = time.perf_counter()
    gn = cal.gauss_newton(residuals, truth, ("alpha", "beta"))
    t_gn = time.perf_counter() - t0
    m = gn["jac"].shape[0]
    sens = np.sqrt(np.diag(gn["matrix"]) / m)  # RMS change per unit log change
    print(f"[A] nx = {nx}, {n_steps} steps to t = {t_end} L/U; truth alpha = {alpha_true}, "
          f"beta = {beta_true}")
    lam = gn["eigenvalues"]
    print(f"[A] Gauss-Newton J^T J in (log alpha, log beta): diag {np.diag(gn['matrix'])}, "
          f"eigenvalues {lam}, condition {lam[-1] / lam[0]:.3g}"
          f"; d RMS / d log: alpha {sens[0]:.3g}, beta {sens[1]:.3g} ({t_gn:.1f} s)")

    start = with_values(truth, alpha=alpha_true / 2.5)
    t0 = time.perf_counter()
    fit_alpha = cal.calibrate(loss, start, ("alpha",), n_iter=n_iter, rtol=1e-4,
                              optimizer=optax.adam(optax.exponential_decay(0.2, 25, 0.3)))
    t_alpha = time.perf_counter() - t0
    a_fit = float(fit_alpha["values"][-1, 0])
    print(f"[A] alpha alone: {a_fit:.5f} after {len(fit_alpha['loss']) - 1} iterations "
          f"({100 * abs(a_fit / alpha_true - 1):.3f} % off, loss {fit_alpha['loss'][-1]:.2e}, "
          f"{t_alpha:.0f} s)")

    start2 = with_values(truth, alpha=alpha_true / 2.5, beta=beta_true * 3.0)
    t0 = time.perf_counter()
    fit_both = cal.calibrate(loss, start2, ("alpha", "beta"), n_iter=n_iter, rtol=1e-4,
                             optimizer=optax.adam(optax.exponential_decay(0.2, 25, 0.3)))
    t_both = time.perf_counter() - t0
    ab = fit_both["values"][-1]
    print(f"[A] alpha and beta: alpha {ab[0]:.5f} ({100 * abs(ab[0] / alpha_true - 1):.3f} % "
          f"off), beta {ab[1]:.4f} (truth {beta_true}, start {beta_true * 3.0}) after "
          f"{len(fit_both['loss']) - 1} iterations, loss {fit_both['loss'][-1]:.2e} "
          f"({t_both:.0f} s)")
    return {"nx": nx, "t_end": t_end, "n_steps": n_steps, "alpha_true": alpha_true,
            "beta_true": beta_true, "gauss_newton": {"matrix": gn["matrix"].tolist(),
                                                     "eigenvalues": gn["eigenvalues"].tolist(),
                                                     "d_rms_d_log": sens.tolist()},
            "alpha_only": _hist(fit_alpha, t_alpha), "alpha_beta": _hist(fit_both, t_both)}


def _rollout(scene, state, n_steps):
    # reverse mode (the fits) through the package's own reverse pass; forward mode (the
    # Gauss-Newton matrix) needs no checkpointing, and "adjoint" has none
    def roll(p, checkpoint="adjoint"):
        return sph_jax.simulate(scene, state, p, n_steps, checkpoint=checkpoint)[0]

    return roll


def _hist(fit, seconds):
    return {"names": list(fit["names"]), "loss": fit["loss"].tolist(),
            "values": fit["values"].tolist(), "seconds": seconds}


def mean_profiles(scene, frames, params, ref):
    """The time-averaged centreline profiles of stacked ``frames`` at ``ref``'s points."""
    return {c: np.asarray(jnp.mean(jax.vmap(lambda s, c=c, pos=pos: centreline_profile(
        scene, s, params, pos, component=c))(frames), axis=0) / params.lid_velocity)
        for c, (pos, _) in ref.items()}


def part_b(nx, spin_up, window, n_iter, scan, average=5.0, n_frames=10):
    ghia = ghia_reference(100)
    scene, state, params, n_win, _ = cal.cavity_av_problem(nx=nx, t_end=window, alpha=0.1,
                                                           alpha_max=2.0)
    n_win = int(np.ceil(n_win / n_frames)) * n_frames
    nu = 1.0 / 100.0
    alpha0 = 8.0 * nu / (float(params.h) * float(params.c0))
    params = with_values(params, alpha=alpha0)
    t0 = time.perf_counter()
    res = sph_jax.run(scene, state, params, t_end=spin_up, progress=False, throw=True)
    scene, warm = res.scene, res.state
    t_spin = time.perf_counter() - t0
    scene = fit_capacity(scene, warm, [with_values(params, alpha=a) for a in (alpha0, 2.0)],
                         n_win)
    e0 = float(centreline_error(scene, warm, params, ghia))
    print(f"[B] nx = {nx}: alpha0 = 8 nu / (h c0) = {alpha0:.4f}; spin-up {spin_up} L/U "
          f"({res.n_steps} steps, {t_spin:.0f} s), error {e0:.4f}")

    def loss(p, s0):
        # the window's time-averaged profile: the flow fluctuates, a snapshot is noisy
        s, frames = sph_jax.simulate(scene, s0, p, n_win, checkpoint="step",
                                     save_every=n_win // n_frames)
        return (checked(averaged_centreline_error(scene, frames, p, ghia), s),
                jax.lax.stop_gradient(s))

    t0 = time.perf_counter()
    fit = cal.calibrate(loss, params, ("alpha",), n_iter=n_iter, carry=warm,
                        optimizer=optax.adam(optax.exponential_decay(0.2, 20, 0.3)),
                        callback=lambda k, v, d: print(f"[B]  {k:3d} loss {v:.5f} alpha "
                                                       f"{d['alpha']:.4f}", flush=True))
    t_fit = time.perf_counter() - t0
    a_fit = float(fit["values"][-1, 0])
    print(f"[B] calibrated alpha = {a_fit:.4f} = {a_fit / alpha0:.2f} x 8 nu / (h c0), "
          f"{len(fit['loss']) - 1} iterations of {n_win} steps, {t_fit:.0f} s")

    checks = []
    n_avg = int(round(average / float(params.dt) / n_frames))
    for a in sorted(set([alpha0, a_fit] + list(scan))):
        p = with_values(params, alpha=a)
        t0 = time.perf_counter()
        r = sph_jax.run(scene, state, p, t_end=spin_up, progress=False, throw=True)
        r2 = sph_jax.run(r.scene, r.state, p, n_steps=n_avg * n_frames, chunk_steps=n_avg,
                         save_every=n_avg, progress=False, throw=True)
        frames = jax.tree_util.tree_map(lambda *x: jnp.stack(x), *r2.frames)
        e = {c: float(averaged_centreline_error(r2.scene, frames, p, ghia, components=(c,)))
             for c in ("u", "v")}
        e["rms"] = float(averaged_centreline_error(r2.scene, frames, p, ghia))
        prof = mean_profiles(r2.scene, frames, p, ghia)
        checks.append({"alpha": a, "seconds": time.perf_counter() - t0, **e,
                       "profile": {c: v.tolist() for c, v in prof.items()}})
        print(f"[B] from rest, averaged over {spin_up}-{spin_up + average} L/U, alpha = {a:.4f}: "
              f"RMS vs Ghia u {e['u']:.4f}, v {e['v']:.4f}, both {e['rms']:.4f} "
              f"({checks[-1]['seconds']:.0f} s)", flush=True)
    return {"nx": nx, "spin_up": spin_up, "window": window, "window_steps": n_win,
            "average": average, "alpha0": alpha0, "alpha_fit": a_fit, "ratio": a_fit / alpha0,
            "fit": _hist(fit, t_fit), "checks": checks}


def part_c(nx, nu=0.1, t_end=25.0):
    """The switched artificial viscosity's effective viscosity in Poiseuille flow:
    steady centreline speed F L^2 / (8 nu_eff) with alpha = 8 nu / (h c0)."""
    from sph_jax.cases import poiseuille
    from sph_jax.engine.step import stable_dt

    scene, state, params = poiseuille.setup(nu=nu, u_max=1.0, nx=nx, viscosity="none",
                                            artificial_viscosity=True)
    alpha = 8 * nu / (float(params.h) * float(params.c0))
    params = with_values(params, alpha=alpha)
    params = with_values(params, dt=0.9 * stable_dt(scene, params, 5.0))
    t0 = time.perf_counter()
    r = sph_jax.run(scene, state, params, t_end=t_end, progress=False, throw=True)
    y = np.asarray(r.state.x[: scene.n_fluid, 1])
    u = np.asarray(r.state.v[: scene.n_fluid, 0])
    u_c = float(u[np.abs(y - 0.5) < 0.6 / nx].mean())
    ratio = 1.0 / u_c  # nu_eff / nu, since u_max(nu) = 1
    print(f"[C] Poiseuille, nx = {nx}, alpha = 8 nu / (h c0) = {alpha:.3f}: centreline "
          f"{u_c:.3f} x the viscous one, so nu_eff = {ratio:.3f} alpha h c0 / 8 "
          f"({time.perf_counter() - t0:.0f} s)")
    return {"nx": nx, "nu": nu, "t_end": t_end, "alpha": alpha, "u_centre": u_c,
            "nu_eff_over_alpha_h_c0_8": ratio}


def plot(out, a, b):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 4, figsize=(17, 3.8))
    for key, style in (("alpha_only", "-"), ("alpha_beta", "--")):
        h = a[key]
        ax[0].semilogy(h["loss"], style, label=f"A: fit {', '.join(h['names'])}")
        vals = np.asarray(h["values"])
        ax[1].plot(vals[:, 0] / a["alpha_true"], style, label=f"A ({key}): alpha / alpha*")
        if vals.shape[1] > 1:
            ax[1].plot(vals[:, 1] / a["beta_true"], style, label="A: beta / beta*")
    ax[0].semilogy(b["fit"]["loss"], ":", label="B: window loss vs Ghia")
    ax[0].set(xlabel="iteration", ylabel="centreline RMS", title="loss")
    ax[1].axhline(1.0, color="k", lw=0.5)
    ax[1].set(xlabel="iteration", title="part A: parameters / truth")
    ax[2].plot(np.asarray(b["fit"]["values"])[:, 0], label="alpha")
    ax[2].axhline(b["alpha0"], color="k", lw=0.5, label="8 nu / (h c0)")
    ax[2].set(xlabel="iteration", title="part B: alpha (vs Ghia, Re = 100)")
    ghia = ghia_reference(100)
    y, u = ghia["u"]
    ax[3].plot(u, y, "ko", ms=3, label="Ghia")
    for c in b["checks"]:
        if c["alpha"] in (b["alpha0"], b["alpha_fit"]):
            ax[3].plot(c["profile"]["u"], y, label=f"alpha = {c['alpha']:.3f}")
    ax[3].set(xlabel="u / U at x = L/2", ylabel="y / L", title="part B: centreline")
    for x in ax:
        x.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "calibration.png", dpi=110)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nx", type=int, default=12, help="part A resolution")
    ap.add_argument("--t-a", type=float, default=0.5, help="part A horizon, L/U")
    ap.add_argument("--nx-ghia", type=int, default=16, help="part B resolution")
    ap.add_argument("--spin-up", type=float, default=10.0, help="part B spin-up, L/U")
    ap.add_argument("--window", type=float, default=1.0, help="part B window, L/U")
    ap.add_argument("--iters", type=int, default=100, help="at most this many (part A)")
    ap.add_argument("--iters-b", type=int, default=30)
    ap.add_argument("--quick", action="store_true", help="tiny sizes (a smoke test)")
    ap.add_argument("--parts", default="ABC", help="which parts to (re)run, e.g. B; the "
                    "others are kept from an earlier calibration.json in --out")
    ap.add_argument("--out", default="calibration")
    a = ap.parse_args()
    if a.quick:
        a.nx, a.t_a, a.nx_ghia, a.spin_up, a.window, a.iters, a.iters_b = 8, 0.1, 8, 0.5, 0.1, 10, 3
    out = pathlib.Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    res = {}
    old = out / "calibration.json"
    if old.exists() and a.parts != "ABC":
        res = json.loads(old.read_text())
    if "A" in a.parts:
        res["A"] = part_a(a.nx, a.t_a, 0.5, 1.0, a.iters)
    if "C" in a.parts:
        res["C"] = part_c(a.nx_ghia, t_end=2.5 if a.quick else 25.0)
    if "B" in a.parts:
        res["B"] = part_b(a.nx_ghia, a.spin_up, a.window, a.iters_b, scan=(0.3, 1.0),
                          average=0.2 if a.quick else 5.0)
    total = time.perf_counter() - t0
    res["seconds_" + a.parts] = total
    old.write_text(json.dumps(res, indent=1))
    if "A" in res and "B" in res:
        plot(out, res["A"], res["B"])
    print(f"wrote {out / 'calibration.json'} and {out / 'calibration.png'} ({total:.0f} s)")


if __name__ == "__main__":
    main()
