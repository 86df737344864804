"""Batched sweeps: equal to separate runs, per-member failure, sharded over 2 CPU devices."""

import json
import os
import subprocess
import sys

import equinox as eqx
import numpy as np
import pytest

import sph_jax
from sph_jax.cases import cavity
from sph_jax.driver import run_sweep
from sph_jax.engine.batch import batch_params, stack_params, sweep

RES = (0.1, 1.0, 10.0, 100.0)
N = 40


def _members(nx=10):
    # h = dx: the capacities and end times of these mechanism tests were sized for it (the
    # modern default is 1.2 dx since issue 16)
    scene, state, _ = cavity.setup(re=100.0, nx=nx, h_factor=1.0)
    return scene, state, [cavity.setup(re=re, nx=nx, h_factor=1.0)[2] for re in RES]


@pytest.mark.parametrize("mode, tol", [("map", 0.0), ("vmap", 1e-10)])
def test_batch_equals_separate_runs(mode, tol):
    scene, state, members = _members()
    out, _ = sweep(scene, state, stack_params(members), N, mode=mode)
    assert len(set(float(p.dt) for p in members)) == 3  # each member keeps its own dt
    for k, p in enumerate(members):
        ref, _ = sph_jax.simulate(scene, state, p, N)
        assert np.max(np.abs(np.asarray(out.x[k]) - np.asarray(ref.x))) <= tol
        assert np.max(np.abs(np.asarray(out.v[k]) - np.asarray(ref.v))) <= max(tol, 1e-12)


def test_batch_params_and_bad_mode():
    _, _, members = _members()
    b = batch_params(members[0], nu=[1.0, 0.1])
    assert b.nu.shape == (2,) and b.h.shape == (2,) and b.body_force.shape == (2, 2)
    with pytest.raises(ValueError, match="nope"):
        batch_params(members[0], nope=[1.0])
    scene, state, _ = _members()
    with pytest.raises(ValueError, match="mode"):
        sweep(scene, state, b, 2, mode="loop")
    for bad in ([3, 0], [1], [-1, 2], [0.5, 1.0]):  # above n_steps, one short, < 0, not ints
        with pytest.raises(ValueError, match=r"steps must be \(2,\) ints in \[0, n_steps = 2\]"):
            sweep(scene, state, b, 2, steps=bad)


def test_unstable_member_is_reported_and_others_intact():
    scene, state, members = _members()
    bad = eqx.tree_at(lambda p: p.c0, members[3], members[3].c0 * 0.05)  # c0 far too low
    batch = stack_params(members[:3] + [bad])
    res = run_sweep(scene, state, batch, t_end=[0.01, 0.05, 2.0, 2.0], chunk_steps=100,
                    progress=False)
    m = res.members
    assert m[3]["failed"] and "step" in m[3]["message"], m[3]
    assert not any(x["failed"] for x in m[:3]), m
    assert np.all(np.isfinite(res.states.x[3]))  # frozen at its last good step
    for k in range(3):  # the others ran to their own end times, as separate runs
        n = m[k]["n_steps"]
        ref, _ = sph_jax.simulate(scene, state, members[k], n)
        np.testing.assert_allclose(res.states.x[k], ref.x, atol=1e-10)


@pytest.mark.parametrize("mode", ["map", "vmap"])
def test_run_sweep_mixed_reynolds_stops_members_at_their_own_times(mode):
    scene, state, members = _members()
    res = run_sweep(scene, state, stack_params(members[:2]), t_end=[0.004, 0.02],
                    chunk_steps=50, progress=False, mode=mode)
    assert not any(x["failed"] for x in res.members)
    for m, p, t_end in zip(res.members, members[:2], (0.004, 0.02)):
        # each member stops at the first step at or past its own end time, not at the end
        # of the chunk the later member needs (the chunks of 50 steps overshot by up to 49)
        n = int(np.ceil(t_end / float(p.dt) - 1e-9))
        assert m["n_steps"] == n and m["t"] == pytest.approx(n * float(p.dt), rel=1e-12), m
        assert n % 50, "a member whose end is not on a chunk boundary"


_TWO_DEVICES = r"""
import json, sys, jax
jax.config.update("jax_enable_x64", True)
import numpy as np, sph_jax
from sph_jax.cases import cavity
from sph_jax.driver import run_sweep
from sph_jax.engine.batch import stack_params
scene, state, _ = cavity.setup(re=100.0, nx=10)
members = [cavity.setup(re=re, nx=10)[2] for re in (1.0, 10.0, 100.0)]
out = {"n_devices": len(jax.devices())}
for mode in ("map", "vmap"):
    res = run_sweep(scene, state, stack_params(members), t_end=[0.005, 0.02, 0.02],
                    chunk_steps=20, mode=mode, progress=False)
    out[mode] = {"x": np.asarray(res.states.x).tolist(), "devices": res.n_devices}
print(json.dumps(out))
"""


def _run_devices(n):
    env = dict(os.environ, XLA_FLAGS=(os.environ.get("XLA_FLAGS", "")
                                       + f" --xla_force_host_platform_device_count={n}"))
    p = subprocess.run([sys.executable, "-c", _TWO_DEVICES], capture_output=True, text=True,
                       env=env, timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    return json.loads(p.stdout.strip().splitlines()[-1])


def test_two_cpu_devices_match_one_device():
    one, two = _run_devices(1), _run_devices(2)
    assert one["n_devices"] == 1 and two["n_devices"] == 2
    for mode in ("map", "vmap"):
        assert two[mode]["devices"] == 2  # 3 members padded to 4, 2 per device
        np.testing.assert_allclose(np.asarray(two[mode]["x"]), np.asarray(one[mode]["x"]),
                                   atol=1e-12)
