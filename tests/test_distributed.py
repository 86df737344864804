"""Sweeps over two processes on this machine (``driver.distributed``, CPU, gloo collectives,
a localhost coordinator): the same member results as one process, a killed process reported
by the survivor, and a gradient summed over processes."""

import json
import os
import pathlib
import signal
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

from sph_jax.driver import distributed

HERE = pathlib.Path(__file__).parent
SWEEP = ["--re", "50", "100", "--nx", "8", "--mode", "map", "--no-progress"]


def _port() -> int:
    with socket.socket() as s:
        s.bind(("localhost", 0))
        return s.getsockname()[1]


def _sweep_cmd(out, *extra):
    return [sys.executable, "-m", "sph_jax.cli", "sweep", *SWEEP, "--out", str(out), *extra]


def _two(out, *extra, timeout=600):
    """Start both processes of a two-process sweep; returns the Popen objects."""
    port = _port()
    return [subprocess.Popen(_sweep_cmd(out, "--processes", "2", "--process-id", str(k),
                                        "--coordinator", f"localhost:{port}",
                                        "--heartbeat-timeout", "20", *extra),
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
            for k in range(2)]


def test_process_share_splits_members_in_order():
    shares = [distributed.process_share(7, index=k, count=3) for k in range(3)]
    assert [s.tolist() for s in shares] == [[0, 1, 2], [3, 4], [5, 6]]
    assert distributed.process_share(2, index=0, count=1).tolist() == [0, 1]
    with pytest.raises(ValueError, match="index"):
        distributed.process_share(4, index=2, count=2)


def test_two_process_sweep_equals_one_process_sweep_bitwise(tmp_path):
    one = subprocess.run(_sweep_cmd(tmp_path / "one", "--t-end", "0.3", "--t-min", "0.1"),
                         capture_output=True, text=True, timeout=600)
    assert one.returncode == 0, one.stdout + one.stderr
    procs = _two(tmp_path / "two", "--t-end", "0.3", "--t-min", "0.1")
    outs = [p.communicate(timeout=600)[0] for p in procs]
    assert [p.returncode for p in procs] == [0, 0], outs
    gathered = json.loads((tmp_path / "two" / "sweep.json").read_text())
    assert gathered["n_processes"] == 2
    assert [b["process"] for b in gathered["batches"]] == [0, 1]  # one member each
    single = json.loads((tmp_path / "one" / "sweep.json").read_text())
    for m1, m2 in zip(single["members"], gathered["members"]):
        assert (m1["name"], m1["status"], m1["n_steps"]) == (m2["name"], m2["status"],
                                                             m2["n_steps"])
        assert m1["vortex_centre"] == m2["vortex_centre"]
        a = np.load(tmp_path / "one" / m1["name"] / "final_state.npz")
        b = np.load(tmp_path / "two" / m2["name"] / "final_state.npz")
        for key in ("x", "v", "rho"):
            np.testing.assert_array_equal(a[key], b[key])
    for k in range(2):  # each process's own record
        part = json.loads((tmp_path / "two" / f"sweep.process{k}.json").read_text())
        assert list(part["members"]) == [str(k)]


def test_a_killed_process_is_reported_by_the_survivor(tmp_path):
    out = tmp_path / "kill"
    procs = _two(out, "--t-end", "3", "--t-min", "3")
    partial = out / "re100" / "summary.json"  # process 1's member: running once it exists
    t0 = time.time()
    while time.time() - t0 < 300 and not (partial.exists() and
                                          '"n_steps": 0' not in partial.read_text()):
        time.sleep(0.5)
    assert partial.exists(), "process 1 never started its member"
    procs[1].send_signal(signal.SIGKILL)
    t_kill = time.time()
    text = procs[0].communicate(timeout=300)[0]
    waited = time.time() - t_kill
    procs[1].communicate()
    assert procs[0].returncode == 1, text
    assert "process(es) [1] died or were killed" in text and "process 0 of 2" in text, text
    # the survivor finished and wrote its own member and its own record
    own = json.loads((out / "re50" / "summary.json").read_text())
    assert own["status"] in ("steady", "completed")
    assert json.loads((out / "sweep.process0.json").read_text())["members"]["0"]["status"] \
        == own["status"]
    print(f"survivor reported the lost process {waited:.1f} s after the kill")
    assert waited < 120


@pytest.mark.slow  # ~90 s: three processes each compile a reverse-mode rollout
def test_gradient_summed_over_processes_equals_one_process(tmp_path):
    worker = str(HERE / "distributed_worker.py")
    env = dict(os.environ)
    one = subprocess.run([sys.executable, worker, str(tmp_path), "1", "0", "0"],
                         capture_output=True, text=True, timeout=600, env=env)
    assert one.returncode == 0, one.stderr
    port = str(_port())
    (tmp_path / "two").mkdir()
    procs = [subprocess.Popen([sys.executable, worker, str(tmp_path / "two"), "2", str(k), port],
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
             for k in range(2)]
    outs = [p.communicate(timeout=600)[0] for p in procs]
    assert [p.returncode for p in procs] == [0, 0], outs
    single = json.loads((tmp_path / "grad0.json").read_text())
    for k in range(2):
        multi = json.loads((tmp_path / "two" / f"grad{k}.json").read_text())
        for name in ("loss", "h", "c0", "nu"):
            assert single[name] != 0.0
            rel = abs(multi[name] - single[name]) / abs(single[name])
            print(f"{name}: one process {single[name]:.9g}, two {multi[name]:.9g}, rel {rel:.2e}")
            assert rel < 1e-6, name
