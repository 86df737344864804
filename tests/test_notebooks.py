"""Notebooks run top to bottom (small sizes)."""

import pathlib

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOKS = sorted((pathlib.Path(__file__).parent.parent / "notebooks").glob("*.ipynb"))
# the calibration notebook compiles three reverse-mode rollouts (~250 s here): in the slow
# suite; its optimisers are test_calibration's (the recovery of alpha among them). The dam
# break's (~155 s at its small size) and the Reynolds sweep's (40-60 s: three members and
# their analyses, the code paths of test_cavity's CLI sweep and test_steady's sweep) run in CI
# when the documentation site is built, which executes every notebook.
SLOW = {"calibration.ipynb", "dam_break_calibration.ipynb", "reynolds_sweep.ipynb"}
# shorter runs and fewer optimiser iterations than a reader's defaults: the test checks that
# every cell runs
SMALL = {"calibration.ipynb": {"SPH_JAX_CAL_ITERS_A": "3", "SPH_JAX_CAL_ITERS_AB": "2",
                               "SPH_JAX_CAL_ITERS_B": "1"},
         "dam_break_calibration.ipynb": {"SPH_JAX_DB_NX": "8", "SPH_JAX_DB_T": "1.2",
                                         "SPH_JAX_DB_ITERS": "2"},
         "quickstart.ipynb": {"SPH_JAX_QUICKSTART_T": "1.5"}}


@pytest.mark.parametrize("path", [pytest.param(p, marks=pytest.mark.slow) if p.name in SLOW
                                  else p for p in NOTEBOOKS], ids=lambda p: p.name)
def test_notebook_executes(path, tmp_path, monkeypatch):
    for k, v in SMALL.get(path.name, {}).items():
        monkeypatch.setenv(k, v)  # the kernel inherits the environment
    nb = nbformat.read(path, as_version=4)
    NotebookClient(nb, timeout=600, kernel_name="python3",
                   resources={"metadata": {"path": str(tmp_path)}}).execute()
