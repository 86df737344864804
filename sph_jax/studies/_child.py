"""One benchmark row measured in a fresh Python process (its own peak memory and compiles)."""

from __future__ import annotations

import json
import subprocess
import sys

__all__ = ["child_row"]


def child_row(module: str, args, what: str) -> dict:
    """Run ``python -m module --one *args``; return the JSON row its last stdout line holds.
    Raises ``RuntimeError`` naming ``what`` with the end of the child's stderr if it failed."""
    cmd = [sys.executable, "-m", module, "--one", *map(str, args)]
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode != 0:
        raise RuntimeError(f"{what} failed:\n{p.stderr[-2000:]}")
    return json.loads(p.stdout.strip().splitlines()[-1])
