"""Poiseuille start-up (Morris et al. 1997) and Taylor-Green decay against their exact solutions.

Usage: python examples/validate_analytic.py [--nx-poiseuille 20] [--nx-tg 50] [--thesis]
Runs the two jobs (``sph-jax poiseuille`` and ``sph-jax taylor-green``: their time units, end
times and analyses), prints the errors and writes analytic_validation.json. ``--thesis`` adds
Poiseuille with the seed thesis's ingredients (strain-rate viscosity; with its virtual walls,
and with dummy walls).
"""

import argparse
import json

from sph_jax.jobs import poiseuille, taylor_green

THESIS_INGREDIENTS = {
    "thesis: strain-rate viscosity, virtual walls": dict(
        walls="virtual", kernel="gaussian", density="normalised", pressure_form="monaghan",
        viscosity="strain_rate", eos="artificial", integrator="leapfrog"),
    "strain-rate viscosity, dummy walls, p = c0^2 rho": dict(
        viscosity="strain_rate", eos="artificial"),
}


def _show(name, s):
    print(f"{name}: {s['status']}, {s['n_steps']} steps, {s['wall_s']:.1f} s")
    for k, v in s.get("errors", {}).items():
        print(f"  {k:<32}{v:>10.4f}")


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--nx-poiseuille", type=int, default=20)
    ap.add_argument("--nx-tg", type=int, default=50)
    ap.add_argument("--thesis", action="store_true")
    a = ap.parse_args()
    quiet = dict(progress=False)
    out = {"poiseuille": poiseuille.run(None, nx=a.nx_poiseuille, dtype="float64", **quiet),
           "taylor_green": taylor_green.run(None, nx=a.nx_tg, dtype="float64", **quiet)}
    if a.thesis:
        for name, opts in THESIS_INGREDIENTS.items():
            out[name] = poiseuille.run(None, nx=a.nx_poiseuille, dtype="float64", options=opts,
                                       **quiet)
    for name, s in out.items():
        _show(name, s)
    with open("analytic_validation.json", "w") as fh:
        json.dump(out, fh, indent=2, default=float)
