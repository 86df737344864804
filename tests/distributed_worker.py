"""One process of the multi-process tests (``tests/test_distributed.py``): the gradient of a
loss summed over members, each process taking its share (``driver.distributed``).

``python distributed_worker.py OUT NPROC PID PORT``: with NPROC = 1 no runtime is started.
Writes ``OUT/grad<PID>.json``: the summed gradient in h, c0 and nu, and the loss.
"""

import json
import sys

from sph_jax.driver import distributed

out, nproc, pid, port = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
if nproc > 1:
    distributed.initialize(f"localhost:{port}", nproc, pid, heartbeat_timeout_s=20,
                           initialization_timeout_s=120)

import equinox as eqx  # noqa: E402
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import sph_jax  # noqa: E402
from sph_jax.analysis import references  # noqa: E402
from sph_jax.analysis.observables import centreline_error  # noqa: E402
from sph_jax.cases import cavity  # noqa: E402

RES = (25.0, 50.0, 100.0, 200.0)  # the members: one scene, nu = U L / Re
N_STEPS = 30

scene, state, params = cavity.setup(re=100.0, nx=8)
scene = sph_jax.fit_capacity(scene, state, params, N_STEPS)
reference = references.converged(100)


def member_loss(p, re):
    p = eqx.tree_at(lambda q: q.nu, p, p.nu * (100.0 / re))
    s, _ = sph_jax.simulate(scene, state, p, N_STEPS)
    return centreline_error(scene, s, p, reference)


grad = jax.jit(jax.value_and_grad(member_loss))  # re traced: one program for every member
total, g = 0.0, {"h": 0.0, "c0": 0.0, "nu": 0.0}
for k in distributed.process_share(len(RES)):
    value, gk = grad(params, jnp.asarray(RES[k], params.nu.dtype))
    total += float(value)
    for name in g:
        g[name] += float(getattr(gk, name))
summed = distributed.allreduce_sum({k: np.float64(v) for k, v in dict(g, loss=total).items()})
with open(f"{out}/grad{pid}.json", "w") as fh:
    json.dump({k: float(v) for k, v in summed.items()}, fh)
