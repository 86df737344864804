"""The seed thesis's scheme on the cavity at Re = 1 and 100, beside its Tables 4 and 9.

    python examples/thesis_cavity.py [--re 1 100] [--nx 40] [--c0-factor C] [--out thesis_out]

Runs the cavity job with ``scheme="thesis"`` to steady state (``sph-jax cavity --scheme thesis``
per Re) and prints the vortex centre next to every row of the thesis's table for that Re, with
the thesis's "% difference" |ref - own| / ref x 100.
"""

import argparse
import os

from sph_jax.analysis.references import seed_vortex_centres
from sph_jax.jobs import cavity


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--re", type=float, nargs="+", default=[1.0, 100.0])
    ap.add_argument("--nx", type=int, default=40)
    ap.add_argument("--c0-factor", type=float, default=None,
                    help="c0 / U (default: cavity.thesis_sound_speed_factor)")
    ap.add_argument("--out", default="thesis_out")
    a = ap.parse_args()
    for re in a.re:
        opts = {} if a.c0_factor is None else {"c0_factor": a.c0_factor}
        s = cavity.run(os.path.join(a.out, f"re{re:g}"), force=True, progress=False, re=re,
                       nx=a.nx, scheme="thesis", options=opts)
        if s["status"] not in ("steady", "completed"):
            print(f"Re = {re:g}: {s['message']}")
            continue
        xc, yc = s["vortex_centre"]
        rows = seed_vortex_centres(re)
        table = rows[0]["table"] if rows else "-"
        print(f"\nRe = {re:g} (thesis Table {table}); ours: {s['n_steps']} steps, "
              f"{s['wall_s']:.0f} s, {s['message']}")
        print(f"{'source':<28}{'x_c':>8}{'y_c':>8}{'|ref - ours|/ref x %':>22}{'y %':>8}")
        print(f"{'sph_jax thesis scheme':<28}{xc:8.4f}{yc:8.4f}")
        for r in rows:
            dx, dy = abs(r["xc"] - xc) / r["xc"] * 100, abs(r["yc"] - yc) / r["yc"] * 100
            print(f"{r['source']:<28}{r['xc']:8.4f}{r['yc']:8.4f}{dx:22.2f}{dy:8.2f}")


if __name__ == "__main__":
    main()
