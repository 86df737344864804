"""Lid-driven cavity at Re = 100 from Python (what `sph-jax cavity` does, step by step)."""

import sys

from sph_jax.cli import run_cavity

if __name__ == "__main__":
    nx = int(sys.argv[1]) if len(sys.argv) > 1 else 50
    out = sys.argv[2] if len(sys.argv) > 2 else f"cavity_re100_nx{nx}"
    summary = run_cavity(re=100.0, nx=nx, out=out)
    print(summary["errors"])
