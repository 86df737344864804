"""The validation report (issue 4): thesis tables, rules, sampling and a quick end-to-end run."""

import os
import pathlib
import re as regex
import subprocess
import sys

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest

from sph_jax.analysis import strip_profile
from sph_jax.analysis.references import seed_centrelines, seed_vortex_centres
from sph_jax.cases import cavity
from sph_jax.studies import report as rp


def test_percent_difference_reproduces_the_thesis_table_9():
    # thesis Table 9: own (0.5442, 0.7450) against Ghia (0.6172, 0.7344): 11.83 % and 1.44 %
    assert rp.percent_difference(0.6172, 0.5442) == pytest.approx(11.83, abs=0.005)
    assert rp.percent_difference(0.7344, 0.7450) == pytest.approx(1.44, abs=0.005)


def test_the_thesis_tables_are_complete_and_consistent():
    res = {r["re"] for r in seed_vortex_centres()}
    assert sorted(res) == list(rp.REPORT_RES)
    for re in rp.REPORT_RES:
        assert sum(r["source"] == rp.THESIS_ROW for r in seed_vortex_centres(re)) == 1
    tables = seed_centrelines()
    assert [t["table"] for t in tables] == list(range(10, 22))
    slips = []  # the thesis's printed deviation is not |thesis - reference| at these points
    for t in tables:
        dev = np.abs(t["thesis_value"] - t["reference_value"])
        slips += [(t["table"], i + 1) for i in np.where(np.abs(dev - t["thesis_abs_deviation"])
                                                         > 2e-5)[0]]
    assert slips == rp.THESIS_DEVIATION_SLIPS


def test_run_settings_follow_the_documented_rules():
    s0 = rp.run_settings(0.0, "modern")
    assert s0["run_re"] == rp.STOKES_RE and s0["t_unit"] == rp.STOKES_RE
    assert (s0["t_end"], s0["t_min"], s0["nx"]) == (0.6, 0.4, 50)
    # the thesis scheme's lattice creeps at ~5e-4 nu / L: its Stokes case runs at Re = 0.1
    assert rp.run_settings(0.0, "thesis")["run_re"] == rp.THESIS_STOKES_RE == 0.1
    s100 = rp.run_settings(100.0, "thesis")
    # the cavity job's rules: t_end = t_min + 8 W, W = sqrt(Re) L/U
    assert (s100["t_unit"], s100["t_end"], s100["t_min"], s100["nx"]) == (1.0, 90.0, 10.0, 40)
    assert s100["window"] == 10.0 and s100["job"] == {}
    assert rp.run_settings(10.0, "modern", quick=True)["nx"] == 12
    with pytest.raises(ValueError, match="scheme"):
        rp.run_settings(1.0, "sph")
    with pytest.raises(ValueError, match="re must be >= 0"):
        rp.run_settings(-1.0, "modern")
    with pytest.raises(ValueError, match="no thesis table"):
        rp.report("unused", res=(2.0,))


def test_the_modern_scheme_drops_the_transport_velocity_below_re_1():
    assert rp.run_settings(0.1, "modern")["options"] == {"transport_velocity": False}
    assert rp.run_settings(1.0, "modern")["options"] == {}
    assert rp.run_settings(0.1, "thesis")["options"] == {}


def test_strip_profile_recovers_a_polynomial_profile():
    scene, state, params = cavity.setup(re=100.0, nx=20)
    x = np.asarray(state.x)
    # a quartic u(y) and a cubic v(x); the strip holds the two columns / rows at L/2 +- dx/2
    v = np.stack([1 - 3 * x[:, 1] ** 2 + x[:, 1] ** 4, x[:, 0] * (1 - x[:, 0]) * (2 * x[:, 0] - 1)],
                 1)
    state = eqx.tree_at(lambda st: st.v, state, jnp.asarray(v, state.v.dtype))
    s = np.linspace(0.1, 0.9, 7)
    u, n = strip_profile(scene, state, params, s, component="u", dx=0.05, degree=6)
    np.testing.assert_allclose(u, 1 - 3 * s**2 + s**4, atol=1e-10)
    assert n == 40  # two columns of 20 at x = 0.475 and 0.525
    w, _ = strip_profile(scene, state, params, s, component="v", dx=0.05, degree=4)
    np.testing.assert_allclose(w, s * (1 - s) * (2 * s - 1), atol=1e-10)
    with pytest.raises(ValueError, match="strip of width"):
        strip_profile(scene, state, params, s, component="u", dx=0.05, width=0.1)


@pytest.fixture(scope="module")
def quick_report(tmp_path_factory):
    # `sph-jax report --quick` end to end at Re = 0 and 100 (the quick set's Re = 10 adds
    # run time, not a code path), in its own process: its compilations stay out of the test
    # process (an XLA compile there crashed once the suite had accumulated them)
    out = str(tmp_path_factory.mktemp("report"))
    p = subprocess.run([sys.executable, "-m", "sph_jax.cli", "report", "--quick", "--re", "0",
                        "100", "--out", out],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-2000:]
    return out, rp.load_report(os.path.join(out, "report.json"))


def test_quick_report_writes_every_table_and_figure(quick_report):
    out, rep = quick_report
    md = pathlib.Path(out, "report.md").read_text()
    assert len(regex.findall(r"\*\*Table [1-9] \(Re", md)) == 2      # vortex tables
    assert len(regex.findall(r"\*\*Table 1\d|\*\*Table 2\d", md)) == 4  # deviation tables
    for re in (0, 100):
        assert os.path.exists(os.path.join(out, f"centrelines_re{re}.png"))
    assert os.path.exists(os.path.join(out, "report.json"))
    assert len(rep["summary"]) == 6  # 2 Re x (published thesis + 2 schemes)


def test_quick_report_physics(quick_report):
    _, rep = quick_report
    rows = {(r["re"], r["label"]): r for r in rep["summary"]}
    assert not any(c["failed"] for per in rep["cases"].values() for c in per.values())
    # Stokes symmetry, even at nx = 12
    assert abs(rows[0.0, "sph_jax modern"]["vortex_centre"][0] - 0.5) < 0.01
    # the modern scheme's vortex centre beats the published thesis at Re = 100 in x
    assert rows[100.0, "sph_jax modern"]["vortex_pct_x"] < rows[100.0, "thesis (published)"][
        "vortex_pct_x"]


def test_the_references_own_errors_are_measured():
    # Marques & Doricio (3) at Re = 100 lies ~0.017 off Ghia; at Re = 0.1, 0.024 off Stokes in u
    checks = {c["table"]: c for c in rp.reference_check(100.0) + rp.reference_check(0.1)}
    assert 0.012 < checks[20]["mean"] < 0.025 and 0.012 < checks[21]["mean"] < 0.025
    assert 0.015 < checks[15]["mean"] < 0.035
    assert rp.reference_check(50.0) == []
    # the local cubic is exact on cubics
    x = np.linspace(0, 1, 9)
    np.testing.assert_allclose(rp.local_cubic(x, x**3 - x, [0.33, 0.71]),
                               np.array([0.33, 0.71]) ** 3 - [0.33, 0.71], atol=1e-12)


def test_the_report_re_renders_from_its_json(quick_report):
    out, rep = quick_report
    os.remove(os.path.join(out, "report.md"))
    again = rp.rewrite_report(out)
    md = pathlib.Path(out, "report.md").read_text()
    assert "## Re = 100" in md
    assert [r["label"] for r in again["summary"]] == [r["label"] for r in rep["summary"]]
    assert [r["vortex_pct_x"] for r in again["summary"]] == pytest.approx(
        [r["vortex_pct_x"] for r in rep["summary"]])
    assert os.path.exists(os.path.join(out, "report.html"))
