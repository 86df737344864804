import jax

# float64 for finite-difference checks and tight comparisons (equinox / diffrax style)
jax.config.update("jax_enable_x64", True)


import pytest  # noqa: E402


@pytest.fixture(autouse=True, scope="module")
def _release_compiled_programs():
    """Drop JAX's compiled programs after each test file: a long pytest process that kept
    every file's programs segfaulted inside an XLA compile near the end of the suite."""
    yield
    jax.clear_caches()
