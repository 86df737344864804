"""XLA:CPU configuration applied when ``sph_jax`` is imported.

NOTE (profile, cavity nx = 50 on 2 CPU cores, jaxlib 0.10): XLA:CPU hands every
reduction to YNNPACK as a custom fusion. Its inputs must then be materialised,
so each ``(targets, neighbours)`` intermediate of the pair arithmetic was
written to memory: 55 MB of traffic per force evaluation. Turning that fusion
pass off (``--xla_cpu_experimental_ynn_fusion_type=``) lets XLA fuse the pair
arithmetic into the neighbour sums: force evaluation 5.4 -> 1.9 ms, neighbour
build 11 -> 4.7 ms, whole step 150 -> 320 steps/s.

XLA reads ``XLA_FLAGS`` once, when the first backend starts, so this only takes
effect if ``sph_jax`` is imported before JAX has run anything. Set
``SPH_JAX_KEEP_XLA_FLAGS=1`` to leave ``XLA_FLAGS`` untouched.
"""

from __future__ import annotations

import os
import warnings
from importlib import metadata

_FLAG = "--xla_cpu_experimental_ynn_fusion_type="


def _jaxlib_has_flag() -> bool:
    try:
        major, minor = (int(p) for p in metadata.version("jaxlib").split(".")[:2])
    except (metadata.PackageNotFoundError, ValueError):
        return False
    # the flag exists from jaxlib 0.10; an unknown flag would abort XLA
    return (major, minor) >= (0, 10)


def configure() -> bool:
    """Add the flag to ``XLA_FLAGS`` if allowed; True when it will take effect."""
    if os.environ.get("SPH_JAX_KEEP_XLA_FLAGS") or not _jaxlib_has_flag():
        return False
    flags = os.environ.get("XLA_FLAGS", "")
    if "xla_cpu_experimental_ynn_fusion_type" in flags:
        return True
    try:
        from jax._src import xla_bridge

        started = xla_bridge.backends_are_initialized()
    except Exception:  # private API moved: assume not started
        started = False
    if started:
        warnings.warn(
            "sph_jax was imported after JAX started its backend, so the XLA:CPU flag "
            f"{_FLAG!r} (3x faster pair sums on CPU) is not active; import sph_jax first "
            "or set XLA_FLAGS yourself.", stacklevel=3)
        return False
    os.environ["XLA_FLAGS"] = (flags + " " + _FLAG).strip()
    return True
