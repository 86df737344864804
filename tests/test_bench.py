"""Benchmark plumbing (the runs themselves are in .ci/run as ``sph-jax bench --quick``)."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from sph_jax.studies import bench


def _row(nx, dtype, t, u):
    return {"nx": nx, "dtype": dtype, "time_to_solution_s": t, "u_rms": u, "v_rms": u / 2}


def test_pareto_plot_from_rows(tmp_path):
    rows = [_row(20, "float32", 10.0, 0.02), _row(40, "float32", 40.0, 0.008),
            _row(20, "float64", 15.0, 0.02)]
    bench.plot_pareto(rows, tmp_path / "p.png")
    assert (tmp_path / "p.png").stat().st_size > 1000


def test_failed_child_is_reported(tmp_path):
    with pytest.raises(RuntimeError, match="nx = 3 float32 failed"):
        bench.bench(tmp_path, nxs=(3,), dtypes=("float32",), log=lambda s: None)


def _fake_pysph(tmp_path, run_s="2.5", rc=0):
    exe = tmp_path / "pysph"
    exe.write_text("#!/bin/sh\necho 'Lid driven cavity :: Re = 100, dt = 0.000454545'\n"
                   f"echo 'Run took: {run_s} secs'\nexit {rc}\n")
    exe.chmod(0o755)
    return str(exe)


def test_pysph_timings_are_parsed_from_its_log(tmp_path):
    from sph_jax.studies.bench_pysph import pysph_bench

    rows = pysph_bench(_fake_pysph(tmp_path), str(tmp_path / "o"), nx=50, tf=1.0,
                       configs=("serial", "openmp+cache"), tf_full=10.0, log=lambda s: None)
    assert [r["config"] for r in rows] == ["serial", "openmp+cache", "serial"]
    r = rows[0]
    assert r["n_steps"] == 2200 and r["n_particles"] == 62 * 62  # as the example builds it
    assert r["steps_per_s"] == pytest.approx(2200 / 2.5)
    assert rows[-1]["time_to_solution"] and rows[-1]["n_steps"] == 22000


def test_a_failed_pysph_run_raises(tmp_path):
    from sph_jax.studies.bench_pysph import pysph_cavity

    with pytest.raises(RuntimeError, match="failed"):
        pysph_cavity(_fake_pysph(tmp_path, rc=1), str(tmp_path / "o"))


def test_scaling_row_counts_what_it_times(tmp_path):
    """One scaling row in a child process: its counts are the scene's, its rates consistent."""
    from sph_jax.studies import scaling

    (row,) = scaling.scaling(tmp_path, nxs=(8,), dtypes=("float32",), n_steps=5,
                             log=lambda s: None)
    assert row["n_particles"] == 8 * 8 + 4 * 4 * (8 + 4)  # 8 x 8 fluid, 4 wall layers
    assert row["particle_steps_per_s"] == pytest.approx(row["steps_per_s"] * row["n_particles"])
    assert row["setup_s"] > 0 and row["compile_s"] > 0 and row["peak_rss_mb"] > 50
    assert (tmp_path / "scaling.json").exists()
    with pytest.raises(RuntimeError, match="nx = 3 float32 failed"):
        scaling.scaling(tmp_path, nxs=(3,), dtypes=("float32",), n_steps=5, log=lambda s: None)


def test_scaling_rounds_keep_each_rows_best_and_measure_flatness(tmp_path, monkeypatch):
    """Rounds run the sizes in turn and keep each size's fastest round (the bookkeeping, with
    the child process replaced by a table of rates)."""
    from sph_jax.studies import scaling

    rates = iter([100.0, 10.0, 150.0, 8.0, 120.0, 12.0])  # (nx 8, nx 16) x 3 rounds, in order
    order = []

    def fake(nx, dtype, n_steps, case):
        order.append(nx)
        n = nx * nx
        sps = next(rates)
        return {"nx": nx, "dtype": dtype, "n_particles": n, "steps_per_s": sps,
                "particle_steps_per_s": sps * n, "setup_s": 0.1, "compile_s": 1.0,
                "peak_rss_mb": 1.0}

    monkeypatch.setattr(scaling, "_child_row", fake)
    rows = scaling.scaling(tmp_path, nxs=(8, 16), dtypes=("float32",), rounds=3,
                           log=lambda s: None)
    assert order == [8, 16, 8, 16, 8, 16]
    by = {r["nx"]: r for r in rows}
    assert by[8]["steps_per_s"] == 150.0 and by[8]["round_steps_per_s"] == [100.0, 150.0, 120.0]
    assert by[16]["steps_per_s"] == 12.0 and by[16]["rounds"] == 3
    # 150 x 64 = 9600 against 12 x 256 = 3072 particle-steps/s
    assert scaling.flatness(rows) == {"float32": pytest.approx(9600 / 3072)}
    with pytest.raises(ValueError, match="rounds must be an int >= 1"):
        scaling.scaling(tmp_path, rounds=0, log=lambda s: None)


def test_scaling_rows_of_the_periodic_cases(tmp_path):
    """The 3-D periodic ABC box's row (nx^3 particles) and the 2-D Taylor-Green vortex's (nx^2,
    no walls), each in its own file; an unknown case raises."""
    from sph_jax.studies import scaling

    (row,) = scaling.scaling(tmp_path, nxs=(10,), dtypes=("float32",), n_steps=2,
                             case="abc3d", log=lambda s: None)
    assert row["dim"] == 3 and row["n_particles"] == 10**3 and row["case"] == "abc3d"
    assert (tmp_path / "scaling_abc3d.json").exists()
    (row,) = scaling.scaling(tmp_path, nxs=(10,), dtypes=("float32",), n_steps=2,
                             case="taylor_green", log=lambda s: None)
    assert row["dim"] == 2 and row["n_particles"] == row["n_fluid"] == 10**2
    assert json.loads((tmp_path / "scaling_taylor_green.json").read_text())[0]["nx"] == 10
    # the default sizes, one rule for the CLI and ``python -m sph_jax.studies.scaling``
    assert scaling.default_nxs("abc3d") == scaling.NXS_3D
    assert scaling.default_nxs("taylor_green") == scaling.default_nxs("cavity") == scaling.NXS
    with pytest.raises(ValueError, match="case must be one of"):
        scaling.scaling(tmp_path, case="cube", log=lambda s: None)


def test_speed_example_times_a_run_that_did_not_fail(tmp_path):
    # examples/speed.py is the README's timing command: it must run (it once passed the whole
    # NEIGHBOUR_ROOM table as a multiplier) and time a rollout that fits its buffers
    script = Path(__file__).resolve().parents[1] / "examples" / "speed.py"
    out = subprocess.run([sys.executable, str(script), "8"], cwd=tmp_path, capture_output=True,
                         text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    row = json.loads((tmp_path / "speed.json").read_text())[0]
    assert row["nx"] == 8 and row["steps"] == 1000 and row["steps_per_s"] > 0


def test_gradient_cost_rows_compare_the_two_modes_and_check_their_input(tmp_path, monkeypatch):
    """The gradient study's bookkeeping, with the child process replaced by fixed rows: one
    row per reverse pass and one for forward mode, kept in gradients.json, and the two modes'
    d error / d h compared in the log; bad input raises naming the argument."""
    from sph_jax.studies import gradient_cost as gc

    calls = []

    def fake(nx, n_steps, dtype, mode, checkpoint, rounds):
        calls.append((nx, n_steps, dtype, mode, checkpoint, rounds))
        row = {"mode": mode, "checkpoint": None if mode == "forward" else checkpoint,
               "n_particles": 5, "forward_s": 1.0, "derivative_s": 3.0, "ratio": 3.0,
               "round_ratios": [3.5, 3.0], "compile_s": 2.0, "peak_rss_mb": 900.0,
               "d_error_d_h": 2.0 if mode == "forward" else 2.002}
        if mode == "forward":
            row["per_parameter_ratio"] = 1.5
        return row

    monkeypatch.setattr(gc, "_child_row", fake)
    lines = []
    rows = gc.gradient_cost(tmp_path, nx=12, n_steps=30, checkpoints=("adjoint", "step"),
                            rounds=2, log=lines.append)
    assert calls == [(12, 30, "float32", "reverse", "adjoint", 2),
                     (12, 30, "float32", "reverse", "step", 2),
                     (12, 30, "float32", "forward", "none", 2)]
    assert json.loads((tmp_path / "gradients.json").read_text()) == rows
    assert "relative difference 1.0e-03" in lines[-1] and "(step)" in lines[-1]
    gc.gradient_cost(tmp_path, quick=True, forward_mode=False, log=lambda s: None)
    assert calls[-1] == (gc.QUICK["nx"], gc.QUICK["n_steps"], "float32", "reverse", "adjoint",
                         gc.QUICK["rounds"])
    for kw, match in (({"nx": 3}, "nx must be an int >= 4, got nx=3"),
                      ({"n_steps": 0}, "n_steps must be an int >= 1"),
                      ({"rounds": 0}, "rounds must be an int >= 1"),
                      ({"checkpoints": ("none",)}, "checkpoints must be among"),
                      ({"dtype": "float16"}, "dtype must be one of")):
        with pytest.raises(ValueError, match=match):
            gc.gradient_cost(tmp_path, log=lambda s: None, **kw)


@pytest.mark.slow
def test_gradient_cost_quick_run_reverse_and_forward_mode_agree(tmp_path):
    """``sph-jax bench --gradients --quick`` for real (about a minute: four programs compile):
    the adjoint's d error / d h equals forward mode's through the plain rollout, two
    independent derivatives of the study's objective, and both cost more than the run."""
    from sph_jax.studies import gradient_cost as gc

    rev, fwd = gc.gradient_cost(tmp_path, quick=True, log=lambda s: None)
    assert rev["mode"] == "reverse" and rev["checkpoint"] == "adjoint" and fwd["mode"] == "forward"
    assert rev["finite"] and fwd["finite"]
    assert rev["d_error_d_h"] == pytest.approx(fwd["d_error_d_h"], rel=1e-3)
    assert rev["ratio"] > 1 and fwd["ratio"] > 1 and fwd["per_parameter_ratio"] > 0


def test_bench_command_line_refuses_options_of_another_run():
    """An option of another study (``--steps`` of ``--gradients``, ``--case`` of ``--scaling``)
    is refused, naming it, instead of being silently ignored."""
    from sph_jax import cli

    for argv, match in ((["--steps", "5"], "--steps only with --gradients"),
                        (["--checkpoints", "step"], "--checkpoints only with --gradients"),
                        (["--case", "abc3d"], "--case abc3d only with --scaling"),
                        (["--gradients", "--scaling"], "two runs"),
                        (["--gradients", "--nx", "10", "20"], "takes one --nx"),
                        (["--gradients", "--steps", "0"], "--steps must be >= 1"),
                        (["--rounds", "0"], "--rounds must be >= 1")):
        with pytest.raises(SystemExit, match=match):
            cli.main(["bench", *argv])
