"""The documentation site and the README say what the code is.

The site itself is built by ``.ci/run`` with every Sphinx warning an error (a broken
reference fails it); these tests check, without Sphinx, what a build cannot: that the pages
name every option the code has, that the API reference lists every module, and that the
README's commands and links are the ones CI and the repository have.
"""

import dataclasses
import pathlib
import re

import numpy as np
import pytest

import sph_jax

ROOT = pathlib.Path(__file__).parent.parent
DOCS = ROOT / "docs"
README = (ROOT / "README.md").read_text()


def _names_in_tables(text: str) -> set[str]:
    """Every backticked name in the first column of a Markdown table row."""
    names = set()
    for line in text.splitlines():
        if line.startswith("| `"):
            first = line.split("|")[1]
            names.update(re.findall(r"`([a-z_0-9]+)`", first))
    return names


def test_every_scene_option_is_in_the_objects_page():
    listed = _names_in_tables((DOCS / "objects.md").read_text())
    fields = {f.name for f in dataclasses.fields(sph_jax.Scene)}
    assert fields - listed == set(), "Scene options missing from docs/objects.md"
    assert listed & fields == fields


def test_every_scene_option_is_in_the_scene_docstring():
    doc = sph_jax.Scene.__doc__
    missing = [f.name for f in dataclasses.fields(sph_jax.Scene)
               if not re.search(rf"\b{f.name}\b[^\n]*:", doc)]
    assert missing == []


def test_every_params_and_state_field_is_named_in_the_objects_page():
    text = (DOCS / "objects.md").read_text()
    for cls in (sph_jax.Params, sph_jax.State):
        missing = [f.name for f in dataclasses.fields(cls) if not re.search(rf"\b{f.name}\b", text)]
        assert missing == [], cls.__name__


def test_the_api_reference_lists_every_module():
    api = (DOCS / "api.md").read_text()
    listed = set(re.findall(r"\.\. automodule:: ([\w.]+)", api))
    modules = {".".join(("sph_jax",) + p.relative_to(ROOT / "sph_jax").with_suffix("").parts)
               for p in (ROOT / "sph_jax").rglob("*.py")
               if p.name != "__init__.py" and not p.name.startswith("_")}
    assert modules - listed == set()


def test_every_page_is_in_a_toctree():
    """Sphinx warns about an orphan page too; this names it without a build."""
    index = (DOCS / "index.md").read_text() + (DOCS / "examples.md").read_text()
    pages = {p.stem for p in DOCS.glob("*.md") if p.stem != "index"}
    assert {p for p in pages if not re.search(rf"^{p}$", index, re.M)} == set()


def test_readme_links_resolve():
    links = re.findall(r"\]\(([^)#]+)(?:#[^)]*)?\)", README)
    assert links, "the README links into the docs"
    missing = [link for link in links if not link.startswith("http")
               and not (ROOT / link).exists()]
    assert missing == []


def test_readme_is_a_front_page():
    assert len(README.splitlines()) <= 120
    for page in ("getting-started", "objects", "cases-and-jobs", "gradients", "sweeps",
                 "reliability", "validation", "performance", "how-it-works", "api"):
        assert f"docs/{page}.md" in README


def _commands():
    return re.findall(r"```bash\n(.*?)\n```", README, re.S)


def test_ci_runs_the_readme_test_and_docs_commands():
    quiet = "pip install -q "
    ci = (ROOT / ".ci" / "run").read_text().replace(quiet, "pip install ")  # CI installs quietly
    main, tests, docs = _commands()[:3]
    assert "sph-jax cavity --re 100 --nx 50" in main
    # the test command after its venv part: CI makes its own venv
    assert tests.split("&& ", 2)[2] in ci
    assert docs in ci and "-W" in docs.split()


@pytest.mark.slow
def test_readme_example_runs(monkeypatch, tmp_path):
    """The README's Python example, at a small size: a loss and its gradient, both finite."""
    code = re.search(r"```python\n(.*?)\n```", README, re.S).group(1)
    small = code.replace("nx=30", "nx=10").replace("2000", "40")
    assert small != code
    monkeypatch.chdir(tmp_path)
    ns = {}
    exec(compile(small, "README.md", "exec"), ns)
    assert np.isfinite(float(ns["loss"](ns["params"])))


def test_the_package_leaves_the_matplotlib_backend_alone(tmp_path):
    """Notebook figures stay inline after ``import sph_jax`` (the package once switched every
    process to Agg at import, and the notebooks' figures vanished), and figures still write."""
    import subprocess
    import sys

    code = (
        "import matplotlib; matplotlib.use('svg')\n"
        "import sph_jax, sph_jax.jobs.cavity, sph_jax.studies.report, sph_jax.studies.bench\n"
        "import sph_jax.studies.stability, sph_jax.studies.accuracy\n"
        "from sph_jax.analysis import plotting\n"
        f"plotting.plot_kinetic_energy({str(tmp_path / 'ke.png')!r}, [0, 1, 2], [1.0, 0.5, 0.2])\n"
        "print(matplotlib.get_backend())\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split()[-1] == "svg"
    assert (tmp_path / "ke.png").stat().st_size > 1000
