"""Lid-driven cavity at Re = 100 from Python: what `sph-jax cavity` does (the cavity job)."""

import sys

from sph_jax.jobs import cavity

if __name__ == "__main__":
    nx = int(sys.argv[1]) if len(sys.argv) > 1 else 50
    out = sys.argv[2] if len(sys.argv) > 2 else f"cavity_re100_nx{nx}"
    summary = cavity.run(out, re=100.0, nx=nx)
    print(summary["status"], summary["errors"])
