"""Benchmark the cavity at Re = 100: time against error (same as ``sph-jax bench``).

    python examples/benchmark.py [--out bench_out] [--nx 20 30 40 50 60 80]
        [--dtype float32 float64] [--quick]

Writes ``bench.json`` and ``pareto.png``; see ``sph_jax.studies.bench``.
"""

import sys

from sph_jax.studies.bench import main

if __name__ == "__main__":
    sys.exit(main())
