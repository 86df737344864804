"""Steps/s of the cavity step at earlier commits, back to back (issue 7's before/after table).

    python examples/speed_history.py [--commits 77b527e 6b10208 HEAD] [--nx 50 100]
        [--method default|pysph]

For each commit, ``git worktree add`` checks it out in a temporary folder and a fresh
process times it from there (``PYTHONPATH``), with the same protocol as
``examples/speed_ablation.py``: ``cavity.setup(re=100, nx)`` with that commit's defaults,
1000 spin-up steps, best of two timed 1000-step runs, float32; the neighbour list sized
``--room`` (1.3) times the lattice's count, as ``studies.scaling`` does (rows measured
before 2026-12-18 used each commit's own sizing, ``--room 0``). Only the public API every
commit has (``cavity.setup``, ``simulate``) is used. The commits are looked up in the
repository that holds this script. ``--method pysph`` times PySPH's method instead of the
default (the quintic at h = dx with Adami's wall velocity, as ``examples/versus_pysph.py``;
``cavity.setup`` options that commits since 2026-12-22 have).
"""

import argparse
import json
import os
import pathlib
import subprocess
import sys
import tempfile

from speed_ablation import TIMED  # examples/ is on sys.path when run as a script

from sph_jax.studies.bench_pysph import PYSPH_METHOD

CHILD = r"""
import json, sys, time
import jax, sph_jax
from sph_jax.cases import cavity
nx = int(sys.argv[1])
scene, state, params = cavity.setup(re=100.0, nx=nx, **json.loads(sys.argv[3]))
room = float(sys.argv[2])
if room:  # a bare rollout cannot reallocate: room for the lid's start
    try:
        from sph_jax.engine import neighbours as nbl
    except ImportError:  # commits before the engine/ folder
        from sph_jax import neighbours as nbl
    import numpy as np
    scene = nbl.allocate(scene, np.asarray(state.x), neighbour_multiplier=room)
""" + TIMED + r"""print(json.dumps({"nx": nx, "n_particles": scene.n, "steps_per_s": 1000 / best,
                  "sph_jax": sph_jax.__file__}))
"""


METHODS = {"default": {}, "pysph": PYSPH_METHOD}


def _git(*args, cwd=None):
    return subprocess.run(["git", *args], cwd=cwd, check=True, capture_output=True,
                          text=True).stdout.strip()


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--commits", nargs="+", default=["77b527e", "6b10208", "HEAD"])
    ap.add_argument("--nx", type=int, nargs="+", default=[50, 100])
    ap.add_argument("--method", choices=sorted(METHODS), default="default")
    ap.add_argument("--out", default="speed_history.json")
    ap.add_argument("--room", type=float, default=1.3,
                    help="neighbour list sized this times the lattice's count (0: the "
                         "commit's own sizing; the defaults since issue 16 overflow it)")
    a = ap.parse_args()
    root = _git("rev-parse", "--show-toplevel", cwd=pathlib.Path(__file__).resolve().parent)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for commit in a.commits:
            sha = _git("rev-parse", "--short", commit, cwd=root)
            tree = pathlib.Path(tmp) / sha
            _git("worktree", "add", "--detach", str(tree), sha, cwd=root)
            try:
                subject = _git("log", "-1", "--format=%s", sha, cwd=root)
                env = {**os.environ, "PYTHONPATH": str(tree)}
                for nx in a.nx:
                    p = subprocess.run([sys.executable, "-c", CHILD, str(nx), str(a.room),
                                        json.dumps(METHODS[a.method])],
                                       cwd=tmp, env=env, capture_output=True, text=True)
                    if p.returncode:
                        raise RuntimeError(f"{sha} nx = {nx}: {p.stderr[-2000:]}")
                    row = {"commit": sha, "subject": subject[:80], "method": a.method,
                           **json.loads(p.stdout.strip().splitlines()[-1])}
                    if not row.pop("sph_jax").startswith(str(tree)):
                        raise RuntimeError(f"{sha}: imported sph_jax from outside its worktree")
                    rows.append(row)
                    print(f"{sha} nx = {nx:3d}: {row['steps_per_s']:7.1f} steps/s  "
                          f"({subject[:60]})", flush=True)
            finally:
                _git("worktree", "remove", "--force", str(tree), cwd=root)
    with open(a.out, "w") as fh:
        json.dump(rows, fh, indent=1)


if __name__ == "__main__":
    main()
