"""Benchmark plumbing (the runs themselves are in .ci/run as ``sph-jax bench --quick``)."""

import pytest

from sph_jax import bench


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
