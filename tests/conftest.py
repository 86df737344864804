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
# few steps: backend compilation was 195 of 213 s in test_gradients.py (2026-12-25, JAX's
# monitoring events). Two XLA:CPU settings trade run time for compile time, in the tests only:
# * LLVM at level 1 instead of XLA's default (XLA's own HLO passes, fusion included, still
#   run): test_autodiff.py alone 86 s against 105 s; a gradient program compiled in 6.8 s
#   against 7.3 s and a 2000-step rollout ran in 0.73 s against 0.60 s. Level 0 compiles
#   faster still but runs 4-8x slower, which the suite's long runs lose.
# * XLA's older loop emitter for fusions (--xla_cpu_use_fusion_emitters=false) instead of its
#   MLIR fusion emitters: a nx = 10 gradient program's backend compile 10.5 s against 13.8 s;
#   test_gradients.py + test_report.py 167 s against 288 s and test_cavity.py +
#   test_toolbox.py 310 s against 388 s (one process each, back to back); the nx = 50 cavity
#   runs at 369-374 against 529-538 steps/s, which is why the package keeps the default.
# The semantics are IEEE either way (the sums may be added in another order, within the
# tests' tolerances); the benchmarks, the CLI, the notebooks the docs build executes and
# users keep XLA's defaults. SPH_JAX_TEST_FULL_OPT=1 keeps them here too.
_TEST_FLAGS = ("--xla_backend_optimization_level=1", "--xla_cpu_use_fusion_emitters=false")
if not os.environ.get("SPH_JAX_TEST_FULL_OPT"):
    _flags = os.environ.get("XLA_FLAGS", "")
    os.environ["XLA_FLAGS"] = " ".join(
        [_flags] + [f for f in _TEST_FLAGS if f.split("=")[0] not in _flags]).strip()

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
