"""Poiseuille start-up (Morris et al. 1997) and Taylor-Green decay against their exact solutions.

Usage: python examples/validate_analytic.py [--nx-poiseuille 20] [--nx-tg 50]
Prints the errors and writes analytic_validation.json.
"""

import argparse
import json
import time

import numpy as np

import sph_jax
from sph_jax.cases import poiseuille, taylor_green


def poiseuille_errors(nx, times=(0.05, 0.1, 1.0), nu=1.0, u_max=1.0):
    scene, state, params = poiseuille.setup(nu=nu, u_max=u_max, nx=nx)
    dt, force = float(params.dt), float(params.body_force[0])
    rows, fresh, s = [], True, state
    for t in times:
        k = int(round((t - float(s.t)) / dt))
        s, _ = sph_jax.simulate(scene, s, params, k, fresh=fresh)
        fresh = False
        y = np.asarray(s.x[: scene.n_fluid, 1])
        u = np.asarray(s.v[: scene.n_fluid, 0])
        ua = poiseuille.analytic_velocity(y, float(s.t), nu=nu, force=force)
        rows.append({"t": float(s.t), "max_abs_err_over_umax": float(np.max(np.abs(u - ua))
                                                                      / np.max(ua))})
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
    a = ap.parse_args()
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
        json.dump({"poiseuille": pois, "taylor_green": tg}, fh, indent=2)
