import atexit
import os
import shutil
import tempfile

# One persistent XLA compilation cache for the whole run, shared by both xdist workers and
# by the subprocesses the tests start (CLI runs, notebook kernels): many tests compile the
# same small cavity programs. The controller makes a fresh directory (a warm cache from an
# earlier run would hide the suite's real time) and removes it at exit; the workers inherit
# the variable. Set JAX_COMPILATION_CACHE_DIR yourself to keep one between runs.
if "JAX_COMPILATION_CACHE_DIR" not in os.environ:
    _cache = tempfile.mkdtemp(prefix="sph_jax_test_xla_cache_")
    os.environ["JAX_COMPILATION_CACHE_DIR"] = _cache
    atexit.register(shutil.rmtree, _cache, ignore_errors=True)
# every program, however quick to compile: test_autodiff.py on a warm cache took 16 s with
# them against 25 s with those over 0.5 s only (70-74 s cold either way)
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")
# The suite compiles thousands of programs (1741 in two files) and runs most of them for a
# few steps; backend compilation was 199 of 246 s in test_autodiff.py and test_gradients.py
# (2026-12-25). LLVM at level 1 instead of XLA's default (XLA's own HLO passes, fusion
# included, still run): test_autodiff.py alone 86 s against 105 s; a gradient program
# compiled in 6.8 s against 7.3 s and a 2000-step rollout ran in 0.73 s against 0.60 s.
# Level 0 compiles faster still but runs 4-8x slower, which the suite's long runs lose. The
# semantics are IEEE either way; the benchmarks, the CLI and users keep XLA's default.
# SPH_JAX_TEST_FULL_OPT=1 keeps it here too.
if not os.environ.get("SPH_JAX_TEST_FULL_OPT") and \
        "xla_backend_optimization_level" not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "")
                               + " --xla_backend_optimization_level=1").strip()

import jax  # noqa: E402

# float64 for finite-difference checks and tight comparisons (equinox / diffrax style)
jax.config.update("jax_enable_x64", True)


import pytest  # noqa: E402


@pytest.fixture(autouse=True, scope="module")
def _release_compiled_programs():
    """Drop JAX's compiled programs after each test file: a long pytest process that kept
    every file's programs segfaulted inside an XLA compile near the end of the suite."""
    yield
    jax.clear_caches()
