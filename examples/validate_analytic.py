"""Poiseuille start-up (Morris et al. 1997) and Taylor-Green decay against their exact solutions.

Usage: python examples/validate_analytic.py [--nx-poiseuille 20] [--nx-tg 50] [--thesis]
Prints the errors and writes analytic_validation.json. ``--thesis`` adds Poiseuille with the
seed thesis's ingredients (strain-rate viscosity; with its virtual walls, and with dummy walls).
"""

import argparse
import json
import time

import numpy as np

import sph_jax
from sph_jax.cases import poiseuille, taylor_green

THESIS_INGREDIENTS = {
    "thesis: strain-rate viscosity, virtual walls": dict(
        walls="virtual", kernel="gaussian", density="normalised", pressure_form="monaghan",
        viscosity="strain_rate", eos="artificial", integrator="leapfrog"),
    "strain-rate viscosity, dummy walls, p = c0^2 rho": dict(
        viscosity="strain_rate", eos="artificial"),
}


def poiseuille_errors(nx, times=(0.05, 0.1, 1.0), nu=1.0, u_max=1.0, **options):
    scene, state, params = poiseuille.setup(nu=nu, u_max=u_max, nx=nx, **options)
    dt, force = float(params.dt), float(params.body_force[0])
    rows, fresh, s = [], True, state
    for t in times:
        k = int(round((t - float(s.t)) / dt))
        s, _ = sph_jax.simulate(scene, s, params, k, fresh=fresh)
        fresh = False
        y = np.asarray(s.x[: scene.n_fluid, 1])
        u = np.asarray(s.v[: scene.n_fluid, 0])
        ua = poiseuille.analytic_velocity(y, float(s.t), nu=nu, force=force)
        centre = np.abs(y - 0.5) < 0.05
        rows.append({"t": float(s.t), "status": int(s.status),
                     "max_abs_err_over_umax": float(np.max(np.abs(u - ua)) / np.max(ua)),
                     "centre_err_over_umax": float(abs(u[centre].mean() - ua[centre].mean())
                                                   / np.max(ua)),
                     "wall_gap_dx": float(min(y.min(), 1.0 - y.max()) * nx)})
    return rows


def taylor_green_errors(nx, t_end=1.0, re=100.0, **options):
    scene, state, params = taylor_green.setup(re=re, nx=nx, **options)
    n_out = 10
    n = int(round(t_end / float(params.dt) / n_out)) * n_out
    s, fr = sph_jax.simulate(scene, state, params, n, save_every=n // n_out,
                             save_fn=lambda st: (st.t, taylor_green.decay_diagnostics(
                                 scene, st, params)))
    t = np.asarray(fr[0])
    exact = taylor_green.decay_factor(t, re)
    out = {"t": t.tolist(), "status": int(s.status)}
    for k, v in fr[1].items():
        out[k + "_rel_err"] = (np.asarray(v) / exact - 1.0).tolist()
    return out


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--nx-poiseuille", type=int, default=20)
    ap.add_argument("--nx-tg", type=int, default=50)
    ap.add_argument("--thesis", action="store_true")
    a = ap.parse_args()
    out = {}
    if a.thesis:
        for name, opts in THESIS_INGREDIENTS.items():
            t0 = time.perf_counter()
            rows = poiseuille_errors(a.nx_poiseuille, **opts)
            out[name] = rows
            for r in rows:
                print(f"Poiseuille nx={a.nx_poiseuille} [{name}] t={r['t']:.3f}: max|u-u_exact|"
                      f"/u_max = {r['max_abs_err_over_umax']:.4f}, centre "
                      f"{r['centre_err_over_umax']:.4f}, first row at {r['wall_gap_dx']:.2f} dx"
                      f" from the wall, status {r['status']}")
            print(f"  ({time.perf_counter() - t0:.1f} s)")
    t0 = time.perf_counter()
    pois = poiseuille_errors(a.nx_poiseuille)
    t1 = time.perf_counter()
    tg = taylor_green_errors(a.nx_tg)
    t2 = time.perf_counter()
    for r in pois:
        print(f"Poiseuille nx={a.nx_poiseuille} t={r['t']:.3f}: "
              f"max|u-u_exact|/u_max = {r['max_abs_err_over_umax']:.4f}")
    print(f"  ({t1 - t0:.1f} s)")
    for k in ("particle_max", "field_max", "mode_amplitude"):
        e = np.abs(tg[k + "_rel_err"])
        print(f"Taylor-Green nx={a.nx_tg} Re=100, {k:<15} max rel. error to t=1: {e.max():.4f}")
    print(f"  ({t2 - t1:.1f} s)")
    with open("analytic_validation.json", "w") as fh:
        json.dump({"poiseuille": pois, "taylor_green": tg, "poiseuille_thesis": out}, fh,
                  indent=2)
