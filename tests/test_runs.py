"""How a run ends: a failure exits non-zero with its cause, Ctrl-C keeps what was computed,
a rerun into the same directory never mixes two runs' files, and ``--from`` reruns a run."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from sph_jax.cli import main
from sph_jax.driver import read_frames


def _summary(d):
    return json.loads((d / "summary.json").read_text())


def test_a_failing_run_exits_non_zero_with_step_and_cause(tmp_path, capsys):
    out = tmp_path / "fail"
    rc = main(["cavity", "--c0-factor", "2", "--nx", "10", "--t-end", "5", "--out", str(out),
               "--no-progress"])
    assert rc == 1
    s = _summary(out)
    assert s["status"] == "failed" and s["failed"] and not s["partial"]
    assert "stopped at step" in s["message"] and "wall" in s["message"], s["message"]
    assert s["n_steps"] > 0 and "vortex_centre" not in s  # no analysis of a failed run
    assert "stopped at step" in capsys.readouterr().out
    energy = np.loadtxt(out / "energy.csv", delimiter=",", skiprows=1, ndmin=2)
    assert len(energy) >= 1 and (out / "final_state.npz").exists()
    z = np.load(out / "final_state.npz")  # the last good state, with the cause's bits
    assert z["status"] & 16 and int(z["step"]) == s["n_steps"]  # Status.ESCAPED


def test_ctrl_c_while_compiling_is_not_lost(tmp_path):
    """Ctrl-C during the first chunk (XLA compiling): the run stops at the end of that chunk
    with exit 130. A KeyboardInterrupt raised inside the compile had landed in a garbage-
    collector callback, been printed as "Exception ignored" and dropped: the run went on."""
    out = tmp_path / "early"
    env = dict(os.environ, JAX_ENABLE_X64="0")
    p = subprocess.Popen([sys.executable, "-m", "sph_jax.cli", "dam-break", "--nx", "10",
                          "--out", str(out), "--no-progress"],
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
    first = p.stdout.readline()  # the job's description: printed just before the run starts
    assert "dam break" in first, first
    time.sleep(1.0)
    p.send_signal(signal.SIGINT)
    text = first + p.communicate(timeout=300)[0]
    assert p.returncode == 130, text
    assert "stopping at the end of this chunk" in text
    s = _summary(out)
    assert s["status"] == "interrupted" and s["partial"], s
    assert s["n_steps"] < 1968  # the run to T = 4 takes 1968 steps: it stopped early


def test_ctrl_c_keeps_frames_energies_and_a_partial_summary(tmp_path):
    out = tmp_path / "long"
    env = dict(os.environ, JAX_ENABLE_X64="0")
    p = subprocess.Popen([sys.executable, "-m", "sph_jax.cli", "cavity", "--nx", "10",
                          "--t-end", "1000", "--t-min", "900", "--out", str(out),
                          "--no-progress"],  # no steady stop: a starved test still interrupts it
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
    deadline = time.time() + 300
    while time.time() < deadline and len(list((out / "frames").glob("chunk_*.npz"))) < 2:
        assert p.poll() is None, p.stdout.read()
        time.sleep(0.5)
    p.send_signal(signal.SIGINT)
    text = p.communicate(timeout=300)[0]
    assert p.returncode == 130, text
    s = _summary(out)
    assert s["status"] == "interrupted" and s["partial"], s
    assert "interrupted" in s["message"] and s["n_steps"] > 0
    frames = read_frames(out)
    assert len(frames["t"]) >= 10 and np.all(np.diff(frames["t"]) > 0)
    assert frames["x"].shape[1:] == (s["n_fluid"] + s["n_wall"], 2)
    energy = np.loadtxt(out / "energy.csv", delimiter=",", skiprows=1, ndmin=2)
    assert len(energy) >= 2 and energy[-1, 0] <= s["t_end"] + 1e-6
    assert (out / "kinetic_energy.png").exists() and (out / "final_state.npz").exists()
    assert (out / "run.json").exists()


def _files(d):
    return sorted(str(p.relative_to(d)) for p in d.rglob("*") if p.is_file())


def test_a_rerun_into_the_same_directory_refuses_or_replaces_it_whole(tmp_path, capsys):
    out = tmp_path / "cav"
    base = ["cavity", "--re", "100", "--nx", "10", "--out", str(out), "--no-progress"]
    assert main(base + ["--t-end", "0.4", "--t-min", "0.2", "--vtk"]) == 0
    first = _files(out)
    n_vtu = len([f for f in first if f.endswith(".vtu")])
    assert n_vtu > 10 and "vtk/frame.pvd" in first
    pvd = (out / "vtk" / "frame.pvd").read_text()
    assert pvd.count("<DataSet") == n_vtu  # the series lists every file it wrote
    capsys.readouterr()
    assert main(base + ["--t-end", "0.2"]) == 2  # not empty: refused, nothing touched
    assert "not empty" in capsys.readouterr().err and _files(out) == first
    (out / "notes.txt").write_text("mine")  # a file the runs did not write stays
    assert main(base + ["--t-end", "0.2", "--t-min", "0.1", "--force"]) == 0
    second = _files(out)
    assert not any(f.startswith("vtk/") for f in second)  # no stale series of the first run
    assert "notes.txt" in second
    frames, s = read_frames(out), _summary(out)
    assert frames["t"].max() == pytest.approx(s["t_end"]) and s["t_end"] < 0.25
    assert len(frames["t"]) < n_vtu and s["plan"]["t_end"] == 0.2
    rec = json.loads((out / "run.json").read_text())
    assert rec["settings"]["t_end"] == 0.2


def test_from_dir_reruns_the_recorded_run(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    assert main(["cavity", "--re", "50", "--nx", "10", "--t-end", "0.6", "--t-min", "0.3",
                 "--out", str(a), "--no-progress"]) == 0
    rec = json.loads((a / "run.json").read_text())
    for key in ("settings", "scene", "params", "plan", "package", "jax", "dtype"):
        assert key in rec, key
    assert rec["jax"]["device"] and rec["package"]["sph_jax"]
    assert main(["cavity", "--from", str(a), "--out", str(b), "--no-progress"]) == 0
    sa, sb = _summary(a), _summary(b)
    assert sb["settings"] == sa["settings"] and sb["n_steps"] == sa["n_steps"]
    assert sb["vortex_centre"] == sa["vortex_centre"]  # same process, same program: bitwise
    assert (a / "centrelines.csv").read_text() == (b / "centrelines.csv").read_text()
    with pytest.raises(SystemExit):
        main(["cavity", "--from"])
    assert main(["cavity", "--from", str(a), "--re", "10", "--out", str(tmp_path / "c")]) == 2


def test_a_sweep_with_a_failing_member_exits_non_zero(tmp_path):
    out = tmp_path / "sw"
    rc = main(["sweep", "--re", "100", "--nx", "10", "--c0-factor", "2", "--t-end", "5",
               "--out", str(out), "--no-progress"])
    assert rc == 1
    s = json.loads((out / "sweep.json").read_text())
    m = s["members"][0]
    assert m["status"] == "failed" and "stopped at step" in m["message"]
    assert _summary(out / "re100")["status"] == "failed"


def test_ctrl_c_in_the_last_chunk_keeps_a_finished_run_finished():
    """Ctrl-C that lands in the chunk that finishes the run (here, every member reached its
    step count; at a steady stop the same) leaves a complete result, not an interrupted one:
    it used to raise RunInterrupted, and the job wrote status "interrupted" over a finished
    run."""
    import threading

    from sph_jax.cases import cavity
    from sph_jax.driver.runs import run

    if threading.current_thread() is not threading.main_thread():
        pytest.skip("SIGINT handlers are only installed in the main thread")
    scene, state, params = cavity.setup(re=100.0, nx=6)

    class LastChunkCtrlC:  # SIGINT to this process as the last chunk is reported
        def on_chunk(self, report):
            if report.n_steps >= 20:
                os.kill(os.getpid(), signal.SIGINT)

    r = run(scene, state, params, n_steps=20, chunk_steps=10, progress=False,
            sink=LastChunkCtrlC())
    assert not r.interrupted and not r.failed and r.n_steps == 20, r.message
    assert r.message == "completed"


@pytest.mark.parametrize("presses", [1, 2])
def test_ctrl_c_in_the_analysis_keeps_the_run(tmp_path, monkeypatch, presses):
    """Ctrl-C after the run ended, while the job analyses it: once, the analysis and its
    files finish (exit 0, a complete summary); twice, the job stops at once with exit 130,
    the final state and energies written and the summary "interrupted". A KeyboardInterrupt
    there used to leave the summary "running" and no final state (and the process, raised
    inside XLA, segfaulted)."""
    import threading

    from sph_jax.jobs.cavity import CavityJob

    if threading.current_thread() is not threading.main_thread():
        pytest.skip("SIGINT handlers are only installed in the main thread")
    analyse = CavityJob.analyse

    def pressed(self, *args):
        for _ in range(presses):
            os.kill(os.getpid(), signal.SIGINT)  # the handler runs before os.kill returns
        return analyse(self, *args)

    monkeypatch.setattr(CavityJob, "analyse", pressed)
    out = tmp_path / "run"
    rc = main(["cavity", "--nx", "8", "--t-end", "0.5", "--t-min", "0.5", "--out", str(out),
               "--no-progress"])
    s = _summary(out)
    z = np.load(out / "final_state.npz")
    assert int(z["step"]) == s["n_steps"] > 0 and (out / "energy.csv").exists()
    if presses == 1:
        assert rc == 0 and s["status"] == "completed" and not s["partial"], s
        assert "errors" in s and (out / "centrelines.csv").exists()
    else:
        assert rc == 130 and s["status"] == "interrupted" and s["partial"], s
        assert "in the analysis" in s["message"] and "errors" not in s
        assert not (out / "centrelines.csv").exists()
